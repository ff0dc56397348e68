#!/usr/bin/python3
"""The DCSC pendulum swing-up (thesis Section 4-2) in Python, learned by a dynamemd session.

The dynamics and the task mirror core/sim/pendulum.{h,cc}: state [theta, omega] (theta = 0
upright, wrapped to [-pi, pi); omega clipped to +-10 pi rad/s), input u in {-3, 0, 3} V held over
Ts = 0.03 s, RK4 with 5 substeps of

    J omega' = m g l sin(theta) - (b + Kt^2 / KR) omega + (Kt / KR) u

with the DCSC setup's parameters (gravity's torque exceeds the motor's: the pendulum must rock
to swing up); a trial starts hanging down at rest, pays -(5 theta^2 + 0.1 omega^2 + 0.01 u^2)
on the state reached, ends in the goal |theta| < 10 deg, |omega| < 0.3 rad/s or after 100
steps. The environment has the Gymnasium-style reset()/step() API, so dynamem.remote_agent
drives it.

    /usr/bin/python3 client/python/examples/pendulum.py --server 127.0.0.1:50051 --trials 100
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Dict, Tuple

import numpy as np

import dynamem

MAX_VELOCITY = 10.0 * math.pi


def wrap_angle(theta: float) -> float:
    """theta wrapped into [-pi, pi), exactly as core/util/angle.h's WrapAngle."""
    if -math.pi <= theta < math.pi:
        return theta
    wrapped = math.fmod(theta + math.pi, 2.0 * math.pi)
    if wrapped < 0.0:
        wrapped += 2.0 * math.pi
    wrapped -= math.pi
    return -math.pi if wrapped >= math.pi else wrapped


class Pendulum:
    """The swing-up task as a Gymnasium-style environment; actions are indices into VOLTAGES."""

    VOLTAGES = (-3.0, 0.0, 3.0)
    J, M, G, L, B, KT, KR = 1.91e-4, 0.055, 9.81, 0.042, 3e-6, 0.0536, 9.5
    SAMPLE_TIME = 0.03
    SUBSTEPS = 5
    GOAL_THETA = 10.0 * math.pi / 180.0
    GOAL_OMEGA = 0.3
    MAX_STEPS = 100

    def __init__(self, start: Tuple[float, float] = (math.pi, 0.0), damping: bool = True) -> None:
        """start: the state of every reset, default hanging down at rest. damping False drops
        the friction and the motor's back-EMF: the free pendulum then conserves its energy."""
        self._gravity = self.M * self.G * self.L / self.J
        self._damping = (self.B + self.KT * self.KT / self.KR) / self.J if damping else 0.0
        self._gain = self.KT / (self.KR * self.J)
        self._start = (float(start[0]), float(start[1]))
        self._state = self._start
        self._steps = 0

    def reset(self) -> Tuple[np.ndarray, Dict[str, Any]]:
        self._state = self._start
        self._steps = 0
        return np.array(self._state), {}

    def step(self, action: int) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        u = self.VOLTAGES[action]
        theta, omega = self._integrate(self._state, u)
        self._state = (wrap_angle(theta), min(max(omega, -MAX_VELOCITY), MAX_VELOCITY))
        self._steps += 1
        theta, omega = self._state
        reward = -(5.0 * theta * theta + 0.1 * omega * omega + 0.01 * u * u)
        terminated = abs(theta) < self.GOAL_THETA and abs(omega) < self.GOAL_OMEGA
        truncated = not terminated and self._steps >= self.MAX_STEPS
        return np.array(self._state), reward, terminated, truncated, {}

    def energy(self, theta: float, omega: float) -> float:
        """1/2 J omega^2 + m g l cos(theta)."""
        return 0.5 * self.J * omega * omega + self.M * self.G * self.L * math.cos(theta)

    def _acceleration(self, theta: float, omega: float, u: float) -> float:
        return self._gravity * math.sin(theta) - self._damping * omega + self._gain * u

    def _integrate(self, x: Tuple[float, float], u: float) -> Tuple[float, float]:
        """RK4 over Ts in SUBSTEPS equal steps, the input held."""
        h = self.SAMPLE_TIME / self.SUBSTEPS
        theta, omega = x
        f = self._acceleration
        for _ in range(self.SUBSTEPS):
            k1 = (omega, f(theta, omega, u))
            k2 = (omega + 0.5 * h * k1[1], f(theta + 0.5 * h * k1[0], omega + 0.5 * h * k1[1], u))
            k3 = (omega + 0.5 * h * k2[1], f(theta + 0.5 * h * k2[0], omega + 0.5 * h * k2[1], u))
            k4 = (omega + h * k3[1], f(theta + h * k3[0], omega + h * k3[1], u))
            theta += (h / 6.0) * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            omega += (h / 6.0) * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        return theta, omega


def session_options(algorithm: str = "ps", seed: int = 1) -> dynamem.SessionOptions:
    """The pendulum's session as `dynamem train --env pendulum` describes it: the state space,
    the voltages, the goal box, the model's tile-sized interval limit (thesis Section 4-3-1) and
    the thesis' settings where a new session's defaults differ (K = 5, alpha 0.8, weights in
    [0, 1], uniform planning states, neither learned termination nor the reward clamp); everything
    else the defaults."""
    return (
        dynamem.SessionOptions()
        .state("theta", -math.pi, math.pi, periodic=True)
        .state("omega", -MAX_VELOCITY, MAX_VELOCITY)
        .actions(*Pendulum.VOLTAGES)
        .goal([-Pendulum.GOAL_THETA, -Pendulum.GOAL_OMEGA], [Pendulum.GOAL_THETA, Pendulum.GOAL_OMEGA])
        .model(k=5, interval_limit=[0.2094, 2.0944], learn_termination=False, clamp_reward=False)
        .agent(
            algorithm,
            seed=seed,
            alpha=0.8,
            tile_coding={"init_low": 0, "init_high": 1},
            planning_start="uniform",
            planning_perturbation=0,
        )
    )


def main(argv: list) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="127.0.0.1:50051", help="dynamemd's HOST:PORT")
    parser.add_argument("--session", default="pendulum-py", help="created when it does not exist")
    parser.add_argument("--algo", default="ps", help="none, sarsa, q_learning, dyna, ps, ladyna")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--client-id", default="pendulum-py")
    args = parser.parse_args(argv)
    try:
        with dynamem.Client(args.server) as client:
            if args.session not in {s.name for s in client.list_sessions()}:
                client.create_session(args.session, session_options(args.algo, args.seed))

            def report(index: int, episode: dynamem.Episode) -> None:
                goal = "goal" if episode.terminated else ""
                print(f"trial {index:4d}  reward {episode.reward:9.1f}  steps {episode.steps:3d}  {goal}")

            episodes = dynamem.remote_agent(
                Pendulum(), client, args.session, episodes=args.trials, client_id=args.client_id, on_episode=report
            )
    except dynamem.Error as e:
        print(f"pendulum: {e}", file=sys.stderr)
        return 2
    goals = [i for i, e in enumerate(episodes) if e.terminated]
    print(f"first goal: trial {goals[0] if goals else 'none'}; goals {len(goals)} of {len(episodes)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
