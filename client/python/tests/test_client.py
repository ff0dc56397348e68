"""dynamem.Client against the real dynamemd: sessions, options, the model's and the agent's
answers (checked against the linear system's truth), errors, snapshots."""

from __future__ import annotations

import math
import re
import socket
import unittest

import grpc
import numpy as np

import dynamem
import linear
from daemon import DaemonTest


class SessionTest(DaemonTest):
    def test_create_get_list_delete(self) -> None:
        options = linear.options()
        created = self.client.create_session("a", options)
        self.assertEqual(created.name, "a")
        self.assertGreater(created.id, 0)
        self.assertGreater(created.created_unix_micros, 0)
        self.assertEqual(self.client.get_session("a").id, created.id)
        self.client.create_session("b", options)
        self.assertEqual([s.name for s in self.client.list_sessions()], ["a", "b"])

        with self.assertRaises(dynamem.Error) as taken:
            self.client.create_session("a", options)
        self.assertEqual(taken.exception.code, grpc.StatusCode.ALREADY_EXISTS)

        self.client.delete_session("a")
        self.assertEqual([s.name for s in self.client.list_sessions()], ["b"])
        with self.assertRaises(dynamem.Error) as gone:
            self.client.get_session("a")
        self.assertEqual(gone.exception.code, grpc.StatusCode.NOT_FOUND)
        self.assertIn("a", gone.exception.message)

    def test_every_option_round_trips(self) -> None:
        options = (
            dynamem.SessionOptions()
            .state("theta", -math.pi, math.pi, periodic=True)
            .state("", -2.5, 4)
            .actions([1, -1], [0.5, 0.25])
            .goal([-0.1, -0.2], [0.1, 0.2])
            .model(
                k=7,
                norm="l2",
                state_scales=[1, 0.5],
                action_scales=[2, 2],
                confidence=0.9,
                interval_limit=[0.3, math.inf],
                reward_interval_limit=5,
                reject_outliers=True,
                outlier_threshold=2.5,
                capacity=1000,
                learn_termination=False,
                clamp_reward=False,
                termination_interval_limit=0.25,
            )
            .agent(
                "ladyna",
                rule="q_learning",
                alpha=0.5,
                gamma=0.9,
                seed=42,
                exploration={"initial": 0.2, "decay": 0.95, "minimum": 0.01},
                tile_coding={"tiles": [8, 6], "tilings": 4, "displacement": "uniform", "hash_size": 4096,
                             "init_low": -1, "init_high": 0},
                planning={"model_steps": 5, "time_us": 250.0},
                prioritized_sweeping={"queue_capacity": 50, "min_priority": 0.01},
                planning_start="uniform",
                planning_perturbation=0.25,
            )
        )
        options.add_goal([0.05, -math.inf], [math.inf, math.inf]).add_goal([-1, -1], [-0.5, -0.5])
        options.safe([-math.inf, -2], [math.inf, 3]).constant_reward(-1.0, goal=0.0, failure=-5.0)
        self.client.create_session("full", options)
        got = self.client.get_session("full").options
        self.assertEqual(got, options.proto())
        self.assertEqual(len(got.goals), 2)
        self.assertEqual(list(got.goals[0].upper), [math.inf, math.inf])
        self.assertEqual(got.reward.constant.step, -1.0)
        self.assertEqual((got.reward.goal_reward, got.reward.failure_reward), (0.0, -5.0))
        quadratic = linear.options().quadratic_cost([1, 0.5], [0.25])
        self.client.create_session("quadratic", quadratic)
        self.assertEqual(self.client.get_session("quadratic").options.reward, quadratic.proto().reward)
        self.assertFalse(self.client.get_session("quadratic").options.reward.HasField("goal_reward"))
        self.assertEqual(got.model.norm, dynamem.v1.NORM_L2)
        self.assertEqual(got.agent.algorithm, dynamem.v1.ALGORITHM_LOOK_AHEAD_DYNA)
        self.assertEqual(got.agent.tile_coding.displacement, dynamem.v1.TILE_DISPLACEMENT_UNIFORM)
        self.assertEqual(list(got.model.interval_limit), [0.3, math.inf])

        # Unset fields come back as the values the daemon chose for them; given ones as given.
        self.client.create_session("sparse", linear.options().model(k=9))
        sparse = self.client.get_session("sparse").options
        self.assertEqual(sparse.model.k, 9)
        self.assertEqual(sparse.model.confidence, 0.95)
        self.assertEqual(sparse.model.capacity, 100000)  # dynamemd --default_capacity
        self.assertEqual(sparse.agent.alpha, 0.8)  # SARSA's
        self.assertTrue(sparse.model.learn_termination)
        self.assertEqual(sparse.agent.planning_start, dynamem.v1.PLANNING_START_VISITED)

    def test_builder_rejects_what_cannot_be_sent(self) -> None:
        cases = [
            (lambda o: o.model(kk=3), "model has no field 'kk'"),
            (lambda o: o.model(k="5"), "model.k must be an integer"),
            (lambda o: o.model(k=-1), "model.k must be >= 0"),
            (lambda o: o.model(norm="l7"), "model.norm must be one of l1, l2, linf"),
            (lambda o: o.agent("greedy"), "agent.algorithm must be one of"),
            (lambda o: o.agent("ps", planning=3), "agent.planning must be a dict"),
            (lambda o: o.agent("ps", planning={"steps": 3}), "agent.planning has no field 'steps'"),
            (lambda o: o.state("x", 1, 1), "lower must be < upper"),
            (lambda o: o.state("x", 0, math.nan), "state.upper must be finite"),
            (lambda o: o.actions([]), "actions[0] must hold at least one value"),
            (lambda o: o.goal([0], [1, 2]), "goal: lower has 1 entries, upper 2"),
            (lambda o: o.add_goal([0], [1, 2]), "goals[0]: lower has 1 entries, upper 2"),
            (lambda o: o.add_goal([1, 0], [0, 1]), "goals[0].lower[0] must be <= upper[0]"),
            (lambda o: o.safe([math.nan], [1]), "safe.lower[0] must be <= upper[0] (not NaN)"),
            (lambda o: o.safe(["a"], [1]), "safe: bounds must be numbers"),
            (lambda o: o.constant_reward(math.inf), "reward.constant.step must be finite"),
            (lambda o: o.constant_reward(0, failure=math.nan), "reward.failure_reward must be finite"),
            (lambda o: o.quadratic_cost([1, -1], [0]), "reward.quadratic.state_weights[1] must be >= 0"),
        ]
        for build, message in cases:
            with self.subTest(message=message), self.assertRaisesRegex(ValueError, re.escape(message)):
                build(dynamem.SessionOptions())


class ModelTest(DaemonTest):
    def setUp(self) -> None:
        super().setUp()
        self.client.create_session("lin", linear.options())
        with self.client.control_loop("lin", "filler") as loop:
            self.sent = linear.drive(loop, episodes=60, steps=3, seed=7)

    def test_predict_matches_the_linear_truth(self) -> None:
        rng = np.random.default_rng(3)
        states = rng.uniform(-4, 4, size=(6, 2))
        actions = np.array([0, 1, 0, 1, 1, 0])
        answer = self.client.predict("lin", states, actions)
        self.assertEqual(answer.next_state.shape, (6, 2))
        self.assertEqual(answer.next_state_interval.shape, (6, 2))
        for field in ("reward", "reward_interval", "accepted", "verdict", "k", "dof", "outliers"):
            self.assertEqual(getattr(answer, field).shape, (6,), field)
        self.assertEqual(len(answer.reason), 6)
        self.assertTrue(answer.accepted.all(), answer.reason)
        self.assertTrue((answer.verdict == dynamem.v1.VERDICT_ACCEPTED).all())
        self.assertTrue((answer.k == 8).all())  # the default 2 (d + a + 1) for d = 2, a = 1
        truth = np.array([linear.next_state(s, a) for s, a in zip(states, actions)])
        np.testing.assert_allclose(answer.next_state, truth, atol=1e-9)

        # Nothing ends an episode of the linear system; the reward planning uses is the learned
        # one, inside the range of the rewards seen.
        self.assertEqual(answer.termination_probability.shape, (6,))
        np.testing.assert_array_equal(answer.termination_probability, 0.0)
        rewards = [r for _, _, r, _ in self.sent]
        np.testing.assert_array_equal(answer.planning_reward,
                                      np.clip(answer.reward, min(rewards), max(rewards)))

        one = self.client.predict("lin", states[0], int(actions[0]))
        self.assertEqual(one.next_state.shape, (2,))
        self.assertEqual(one.reward.shape, ())
        np.testing.assert_array_equal(one.next_state, answer.next_state[0])

    def test_lead_in_leads_to_the_target(self) -> None:
        target = np.array([1.0, 0.5])
        lead = self.client.lead_in("lin", target)
        self.assertEqual(lead.state.shape, (2, 2))
        self.assertEqual(lead.state_interval.shape, (2, 2))
        self.assertEqual(lead.action.tolist(), [0, 1])
        self.assertTrue(lead.accepted.all(), lead.reason)
        for action, state in zip(lead.action, lead.state):
            np.testing.assert_allclose(linear.next_state(state, action), target, atol=1e-9)
        # The lead-in transition's learned reward, clamped to the rewards seen.
        self.assertTrue(lead.reward_answered.all())
        rewards = [r for _, _, r, _ in self.sent]
        self.assertTrue(((lead.reward >= min(rewards)) & (lead.reward <= max(rewards))).all())
        self.assertEqual(lead.reward_interval.shape, (2,))
        np.testing.assert_array_equal(lead.termination_probability, 0.0)

    def test_a_declared_reward_is_what_planning_uses(self) -> None:
        # -(1 x'^2 + 0.5 y'^2 + 2 u^2): the closed form on the predicted next state.
        self.client.create_session("quad", linear.options("dyna").quadratic_cost([1, 0.5], [2]))
        with self.client.control_loop("quad", "filler") as loop:
            linear.drive(loop, episodes=30, steps=3, seed=9)
        states = np.array([[1.0, 2.0], [-3.0, 0.5]])
        actions = np.array([0, 1])
        answer = self.client.predict("quad", states, actions)
        self.assertTrue(answer.accepted.all(), answer.reason)
        u = np.array([linear.ACTIONS[a] for a in actions])
        expected = -(answer.next_state[:, 0] ** 2 + 0.5 * answer.next_state[:, 1] ** 2 + 2 * u ** 2)
        np.testing.assert_allclose(answer.planning_reward, expected, rtol=1e-12)
        # A lead-in's transition ends in the target: the cost of the target and the action.
        target = np.array([0.5, -1.0])
        lead = self.client.lead_in("quad", target)
        self.assertTrue(lead.reward_answered.all())
        u = np.array(linear.ACTIONS)
        np.testing.assert_allclose(lead.reward, -(0.5 ** 2 + 0.5 * 1.0 + 2 * u ** 2), rtol=1e-12)
        np.testing.assert_array_equal(lead.reward_interval, 0.0)

    def test_act_answers_one_q_value_per_action(self) -> None:
        result = self.client.act("lin", [0.5, -0.5])
        self.assertIn(result.action, (0, 1))
        self.assertEqual(result.q_values.shape, (2,))
        self.assertEqual(result.action, int(np.argmax(result.q_values)))  # greedy

    def test_stats_count_what_was_sent(self) -> None:
        stats = self.client.stats("lin")
        self.assertEqual(stats.steps, len(self.sent))
        self.assertEqual(stats.episodes, 60)
        self.assertEqual(stats.logged_transitions, len(self.sent))
        state = self.client.get_client("lin", "filler")
        self.assertEqual(state.control_last_step, 60 * 4)
        self.assertEqual(state.control_durable_step, 60 * 4)


class ErrorTest(DaemonTest):
    def test_a_bad_field_is_invalid_argument_naming_it(self) -> None:
        with self.assertRaises(dynamem.Error) as bad:
            self.client.create_session("k", linear.options().model(k=1))
        error = bad.exception
        self.assertEqual(error.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("options.model.k", error.message)
        self.assertIn("options.model.k", str(error))
        # The details trailer: a stable reason and the refused field's path.
        self.assertEqual(error.reason, "INVALID_FIELD")
        self.assertEqual(error.domain, "dynamem.v1")
        self.assertEqual([v.field for v in error.field_violations], ["options.model.k"])
        self.assertIsNone(error.retry_delay)

        self.client.create_session("lin", linear.options())
        with self.assertRaises(dynamem.Error) as wrong:
            self.client.predict("lin", [[1.0, 2.0, 3.0]], [0])
        self.assertEqual(wrong.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("queries[0].state", wrong.exception.message)
        self.assertEqual([v.field for v in wrong.exception.field_violations], ["queries[0].state"])

    def test_model_only_session_has_no_agent(self) -> None:
        self.client.create_session("model", linear.options("none"))
        with self.assertRaises(dynamem.Error) as e:
            self.client.act("model", [0.0, 0.0])
        self.assertEqual(e.exception.code, grpc.StatusCode.FAILED_PRECONDITION)

    def test_arguments_that_make_no_request_are_value_errors(self) -> None:
        self.client.create_session("lin", linear.options())
        with self.assertRaisesRegex(ValueError, r"states must be \(dims,\) or \(n, dims\)"):
            self.client.predict("lin", np.zeros((2, 2, 2)), [0, 0])
        with self.assertRaisesRegex(ValueError, "2 states but 3 actions"):
            self.client.predict("lin", np.zeros((2, 2)), [0, 0, 1])
        with self.assertRaisesRegex(ValueError, "actions must be an index"):
            self.client.predict("lin", np.zeros((1, 2)), [0.5])
        with self.assertRaisesRegex(ValueError, "state must be numbers"):
            self.client.act("lin", ["a", "b"])
        with self.assertRaisesRegex(ValueError, "session is not valid UTF-8"):
            self.client.stats("bad\udc80")
        with self.assertRaisesRegex(ValueError, "exactly one of new_session and replace"):
            self.client.restore_snapshot("s")

    def test_no_daemon_is_unavailable_naming_the_address(self) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        with self.assertRaises(dynamem.Error) as e:
            dynamem.Client(f"127.0.0.1:{port}", timeout=0.5)
        self.assertEqual(e.exception.code, grpc.StatusCode.UNAVAILABLE)
        self.assertIn(f"127.0.0.1:{port}", e.exception.message)


class SnapshotTest(DaemonTest):
    def test_create_list_restore_delete(self) -> None:
        self.client.create_session("lin", linear.options())
        with self.client.control_loop("lin", "robot") as loop:
            first = linear.drive(loop, episodes=5, steps=4, seed=1)
        snapshot = self.client.create_snapshot("lin", "five")
        self.assertEqual((snapshot.name, snapshot.session_name, snapshot.logged_transitions), ("five", "lin", len(first)))
        self.assertEqual([s.name for s in self.client.list_snapshots()], ["five"])

        with self.client.control_loop("lin", "robot") as loop:
            linear.drive(loop, episodes=5, steps=4, seed=2)
        self.assertEqual(self.client.stats("lin").memory_samples, 2 * len(first))

        copy = self.client.restore_snapshot("five", new_session="copy")
        self.assertEqual(copy.name, "copy")
        self.assertEqual(copy.options, self.client.get_session("lin").options)
        self.assertEqual(self.client.stats("copy").memory_samples, len(first))

        self.client.restore_snapshot("five", replace="lin")
        self.assertEqual(self.client.stats("lin").memory_samples, len(first))

        self.client.delete_snapshot("five")
        self.assertEqual(self.client.list_snapshots(), [])
        with self.assertRaises(dynamem.Error) as e:
            self.client.delete_snapshot("five")
        self.assertEqual(e.exception.code, grpc.StatusCode.NOT_FOUND)


if __name__ == "__main__":
    unittest.main()
