"""The Python pendulum (client/python/examples/pendulum.py) learned through the real dynamemd:
its dynamics against core/sim/pendulum's, and prioritized sweeping swinging it up, seeded."""

from __future__ import annotations

import math
import statistics
import unittest

import dynamem
import pendulum
from daemon import DaemonTest

TRIALS = 100


class PendulumTest(unittest.TestCase):
    def test_the_free_swing_conserves_energy_without_damping(self) -> None:
        env = pendulum.Pendulum(start=(2.0, 0.0), damping=False)
        state, _ = env.reset()
        start = env.energy(*state)
        for _ in range(200):  # 6 s of swinging through the bottom at up to 10 rad/s
            state, *_ = env.step(1)  # u = 0
        # RK4 with 5 substeps per 30 ms sample (core/sim/pendulum.h: 2e-6 per sample).
        self.assertAlmostEqual(env.energy(*state) / start, 1.0, delta=1e-5)

    def test_the_task(self) -> None:
        env = pendulum.Pendulum()
        state, _ = env.reset()
        self.assertEqual(state.tolist(), [math.pi, 0.0])
        state, reward, terminated, truncated, _ = env.step(2)
        self.assertTrue(-math.pi <= state[0] < math.pi)  # wrapped
        theta, omega = state
        self.assertEqual(reward, -(5 * theta**2 + 0.1 * omega**2 + 0.01 * 9.0))
        self.assertFalse(terminated or truncated)
        for _ in range(99):
            *_, terminated, truncated, _ = env.step(1)
        self.assertTrue(truncated)  # 100 steps hanging: never the goal
        self.assertEqual(pendulum.wrap_angle(math.pi), -math.pi)
        self.assertEqual(pendulum.wrap_angle(-math.pi - 0.5), math.pi - 0.5)


class LearningTest(DaemonTest):
    def learn(self, session: str) -> list:
        self.client.create_session(session, pendulum.session_options("ps", seed=1))
        return dynamem.remote_agent(
            pendulum.Pendulum(), self.client, session, episodes=TRIALS, client_id="sim"
        )

    def test_prioritized_sweeping_swings_it_up(self) -> None:
        episodes = self.learn("ps")
        rewards = [e.reward for e in episodes]
        goals = [i for i, e in enumerate(episodes) if e.terminated]
        # Seed 1 gives: first goal at trial 5, the last 20 trials all in the goal with a mean
        # reward of -700 against -3221 over the first 10.
        self.assertLessEqual(goals[0], 15)
        self.assertLess(statistics.mean(rewards[:10]), -2500)
        self.assertGreater(statistics.mean(rewards[-20:]), -1000)
        self.assertGreaterEqual(sum(e.terminated for e in episodes[-20:]), 16)
        self.assertGreater(sum(e.model_updates for e in episodes), 0)  # it planned

        stats = self.client.stats("ps")
        self.assertEqual(stats.episodes, TRIALS)
        self.assertEqual(stats.steps, sum(e.steps for e in episodes))
        self.assertEqual(stats.logged_transitions, stats.steps)

        # Seeded: a second session learns exactly the same.
        self.assertEqual(self.learn("again"), episodes)


if __name__ == "__main__":
    unittest.main()
