"""dynamem.ControlLoop and remote_agent against the real dynamemd: step numbering, misuse,
refused steps, a hung daemon, and resending after the daemon is SIGKILLed and restarted on the
same database (no step lost or stored twice)."""

from __future__ import annotations

import time
import unittest

import grpc
import numpy as np

import dynamem
import linear
from daemon import DaemonTest


def reconnect_within(loop: dynamem.ControlLoop, seconds: float) -> int:
    """reconnect() until the restarted daemon takes the stream."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            return loop.reconnect()
        except dynamem.Error as e:
            if not dynamem.is_stream_break(e) or time.monotonic() > deadline:
                raise
            time.sleep(0.05)


class NumberingTest(DaemonTest):
    def setUp(self) -> None:
        super().setUp()
        self.client.create_session("lin", linear.options())

    def test_steps_go_on_where_the_client_id_stopped(self) -> None:
        with self.client.control_loop("lin", "robot") as loop:
            self.assertEqual(loop.last_step, 0)
            linear.drive(loop, episodes=2, steps=3, seed=1)  # 2 x (start + 3)
            self.assertEqual(loop.last_step, 8)
            self.assertFalse(loop.in_episode)
        self.assertEqual((loop.durable_step, loop.unacknowledged), (8, 0))
        state = self.client.get_client("lin", "robot")
        self.assertEqual((state.control_last_step, state.control_durable_step), (8, 8))

        with self.client.control_loop("lin", "robot") as again:
            again.start([0.0, 0.0])
            self.assertEqual(again.last_response.step, 9)
            again.end([0.5, 0.0], -0.25, terminal=False)
        with self.client.control_loop("lin", "other", first_step=100) as other:
            other.start([0.0, 0.0])
            self.assertEqual(other.last_response.step, 100)
            other.step([0.5, 0.0], -0.25, truncated=True)
        self.assertEqual(self.client.get_client("lin", "robot").control_last_step, 10)
        self.assertEqual(self.client.stats("lin").steps, 6 + 1 + 1)

    def test_the_model_keeps_how_each_episode_ended(self) -> None:
        # One-step episodes from x in [-2, 2]: those that start left of 0 fail, the others reach
        # a goal. Every neighbour said how it ended; most of those near -1.8 failed, most of
        # those near 1.8 reached the goal.
        with self.client.control_loop("lin", "robot") as loop:
            for x in np.linspace(-2, 2, 41):
                state = np.array([x, 0.0])
                action = loop.start(state)
                following = linear.next_state(state, action)
                loop.end(following, linear.reward(following), terminal=True,
                         ending="failure" if x < 0 else "goal")
        answer = self.client.predict("lin", [[-1.8, 0.0], [1.8, 0.0]], [0, 1])
        self.assertTrue(answer.accepted.all(), answer.reason)
        np.testing.assert_allclose(answer.termination_probability, [1.0, 1.0])
        np.testing.assert_allclose(answer.failure_share + answer.goal_share, [1.0, 1.0])
        self.assertGreater(answer.failure_share[0], 0.5)
        self.assertGreater(answer.goal_share[1], 0.5)

    def test_misuse_is_refused_before_anything_is_sent(self) -> None:
        with self.client.control_loop("lin", "robot") as loop:
            with self.assertRaises(dynamem.Error) as outside:
                loop.step([0.0, 0.0], 1.0)
            self.assertEqual(outside.exception.code, grpc.StatusCode.FAILED_PRECONDITION)
            loop.start([0.0, 0.0])
            with self.assertRaises(dynamem.Error) as twice:
                loop.start([0.0, 0.0])
            self.assertEqual(twice.exception.code, grpc.StatusCode.FAILED_PRECONDITION)
            with self.assertRaisesRegex(ValueError, "either terminal or truncated"):
                loop.step([0.0, 0.0], 1.0, terminal=True, truncated=True)
            with self.assertRaisesRegex(ValueError, "state must be 1-D"):
                loop.step([[0.0, 0.0]], 1.0)
            with self.assertRaisesRegex(ValueError, "reward must be a number"):
                loop.step([0.0, 0.0], "high")
            with self.assertRaisesRegex(ValueError, "ending must be 'goal' or 'failure' with terminal"):
                loop.step([0.0, 0.0], 1.0, truncated=True, ending="failure")
            with self.assertRaisesRegex(ValueError, "ending must be 'goal' or 'failure'"):
                loop.step([0.0, 0.0], 1.0, terminal=True, ending="crash")
            self.assertEqual(loop.last_step, 1)
            loop.end([0.5, 0.0], -0.25, terminal=True)
        with self.assertRaisesRegex(ValueError, "client_id must be non-empty"):
            self.client.control_loop("lin", "")
        with self.assertRaisesRegex(ValueError, "first_step must be an integer >= 0"):
            self.client.control_loop("lin", "robot", first_step=-1)
        with self.assertRaises(dynamem.Error) as unknown:
            self.client.control_loop("no-such-session", "robot")
        self.assertEqual(unknown.exception.code, grpc.StatusCode.NOT_FOUND)

    def test_a_refused_step_is_dropped_and_the_loop_reconnects(self) -> None:
        loop = self.client.control_loop("lin", "robot")
        with self.assertRaises(dynamem.Error) as refused:
            loop.start([0.0, 0.0, 0.0])
        self.assertEqual(refused.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("state", refused.exception.message)
        self.assertFalse(dynamem.is_stream_break(refused.exception))
        self.assertEqual((loop.unacknowledged, loop.in_episode), (0, False))
        with self.assertRaises(dynamem.Error) as broken:
            loop.start([0.0, 0.0])
        self.assertEqual(broken.exception.code, grpc.StatusCode.FAILED_PRECONDITION)
        self.assertIn("reconnect()", broken.exception.message)
        self.assertEqual(loop.reconnect(), -1)  # nothing to resend
        linear.drive(loop, episodes=1, steps=2, seed=3)
        loop.close()
        self.assertEqual(self.client.stats("lin").logged_transitions, 2)

    def test_a_hung_daemon_is_a_deadline_per_step(self) -> None:
        client = dynamem.Client(self.daemon.address, timeout=1.0)
        self.addCleanup(client.close)
        loop = client.control_loop("lin", "robot")
        loop.start([0.0, 0.0])
        self.daemon.pause()
        try:
            began = time.monotonic()
            with self.assertRaises(dynamem.Error) as hung:
                loop.step([0.5, 0.0], -0.25)
            self.assertLess(time.monotonic() - began, 5.0)
        finally:
            self.daemon.resume()
        self.assertEqual(hung.exception.code, grpc.StatusCode.DEADLINE_EXCEEDED)
        self.assertIn(self.daemon.address, hung.exception.message)
        self.assertTrue(loop.in_episode)  # the step stands
        self.assertIn(reconnect_within(loop, 10), (0, 1))
        loop.end([1.0, 0.05], -1.0, terminal=False)
        loop.close()
        self.assertEqual(self.client.stats("lin").logged_transitions, 2)

    def test_remote_agent_takes_the_older_gym_api(self) -> None:
        class OldGym:
            """reset() -> observation; step() -> (observation, reward, done, info); actions -1 / +1."""

            def __init__(self) -> None:
                self.last_done = []  # per episode: what its last step said

            def reset(self):
                self.state = np.array([0.0, 0.0])
                self.last_done.append(False)
                return self.state

            def step(self, u: float):
                self.state = linear.next_state(self.state, 0 if u < 0 else 1)
                self.last_done[-1] = bool(abs(self.state[0]) >= 1.0)
                return self.state, linear.reward(self.state), self.last_done[-1], {}

        env = OldGym()
        episodes = dynamem.remote_agent(env, self.client, "lin", episodes=3, client_id="gym",
                                        max_steps=4, action_map=lambda index: linear.ACTIONS[index])
        self.assertEqual([e.terminated for e in episodes], env.last_done)
        for episode in episodes:
            # done (terminated) once |x| reaches 1, else cut (truncated) after 4 steps.
            self.assertLessEqual(episode.steps, 4)
            if not episode.terminated:
                self.assertEqual(episode.steps, 4)
        self.assertEqual(self.client.stats("lin").steps, sum(e.steps for e in episodes))
        self.assertEqual(self.client.stats("lin").episodes, 3)


class RestartTest(DaemonTest):
    # Groups commit 300 ms after their first step: a kill finds steps not yet durable.
    daemon_flags = ["--commit_delay_ms", "300"]

    def setUp(self) -> None:
        super().setUp()
        self.client.create_session("lin", linear.options())

    def restart_after_kill(self) -> None:
        self.daemon.kill()
        self.daemon.start()  # the same port and database

    def test_a_killed_daemon_gets_every_step_once(self) -> None:
        loop = self.client.control_loop("lin", "robot")
        state = np.array([1.0, -2.0])
        action = loop.start(state)
        transitions = 0

        def advance() -> None:
            nonlocal state, action, transitions
            state = linear.next_state(state, action)
            transitions += 1  # sent, even when the stream breaks under it
            action = loop.step(state, linear.reward(state))

        def crash_and_resume() -> None:
            # The first step after the crash breaks; it stands, and the reconnect resends it
            # with the others above the watermark.
            nonlocal action
            self.restart_after_kill()
            sent_before = loop.last_step
            with self.assertRaises(dynamem.Error) as broken:
                advance()
            self.assertTrue(dynamem.is_stream_break(broken.exception), broken.exception)
            self.assertEqual(loop.last_step, sent_before + 1)
            self.assertTrue(loop.in_episode)
            action = reconnect_within(loop, 20)
            self.assertIn(action, (0, 1))

        def wait_until_committed() -> None:
            deadline = time.monotonic() + 10
            while self.client.get_client("lin", "robot").control_durable_step < loop.last_step:
                self.assertLess(time.monotonic(), deadline, "the daemon committed nothing in 10 s")
                time.sleep(0.02)

        for _ in range(5):
            advance()
        wait_until_committed()  # and the next answer says so
        for _ in range(5):
            advance()
        self.assertEqual((loop.durable_step, loop.unacknowledged), (6, 5))
        wait_until_committed()  # but no answer tells the loop: resent, not stored again
        crash_and_resume()
        for _ in range(3):
            advance()  # these are lost with the daemon: resent and stored
        self.assertGreaterEqual(loop.unacknowledged, 3)
        crash_and_resume()
        for _ in range(2):
            advance()
        loop.end(linear.next_state(state, action), -1.0, terminal=False)
        transitions += 1
        loop.close()

        client_state = self.client.get_client("lin", "robot")
        self.assertEqual(client_state.control_last_step, loop.last_step)
        self.assertEqual(client_state.control_durable_step, loop.last_step)
        stats = self.client.stats("lin")
        self.assertEqual(stats.logged_transitions, transitions)  # none lost, none stored twice
        self.assertEqual(stats.memory_samples + stats.repeats, transitions)

    def test_remote_agent_rides_through_a_restart(self) -> None:
        def kill_after_second(index: int, episode: dynamem.Episode) -> None:
            if index == 1:
                self.restart_after_kill()

        episodes = dynamem.remote_agent(
            linear.LinearEnv(steps=6, seed=4), self.client, "lin", episodes=5, client_id="env",
            on_episode=kill_after_second,
        )
        self.assertEqual([e.steps for e in episodes], [6] * 5)
        self.assertFalse(any(e.terminated for e in episodes))
        self.assertEqual(self.client.stats("lin").logged_transitions, 30)
        self.assertEqual(self.client.get_client("lin", "env").control_last_step, 35)

    def test_close_after_a_break_wants_a_reconnect(self) -> None:
        loop = self.client.control_loop("lin", "robot")
        loop.start([0.0, 0.0])
        loop.step([0.5, 0.0], -0.25)
        self.restart_after_kill()
        with self.assertRaises(dynamem.Error):
            loop.step([1.0, 0.05], -1.0)
        with self.assertRaises(dynamem.Error) as early:
            loop.close()
        self.assertEqual(early.exception.code, grpc.StatusCode.FAILED_PRECONDITION)
        self.assertIn("reconnect()", early.exception.message)
        reconnect_within(loop, 20)
        loop.end([1.5, 0.15], -2.25, terminal=False)
        loop.close()
        self.assertEqual(self.client.stats("lin").logged_transitions, 3)


if __name__ == "__main__":
    unittest.main()
