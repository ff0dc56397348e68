"""A linear system for the tests, whose model answers are known exactly: state [x, y] in
[-10, 10]^2, actions u in {-1, +1}, x' = x + 0.5 u, y' = 0.9 y + 0.1 x, reward -x'^2. LLR fits it
without error, so every prediction can be checked against the truth."""

from __future__ import annotations

import random
from typing import List, Tuple

import numpy as np

import dynamem

ACTIONS = (-1.0, 1.0)


def options(algorithm: str = "sarsa", seed: int = 1) -> dynamem.SessionOptions:
    return (
        dynamem.SessionOptions()
        .state("x", -10, 10)
        .state("y", -10, 10)
        .actions(*ACTIONS)
        .agent(algorithm, seed=seed, exploration={"initial": 0.5, "decay": 1.0, "minimum": 0.5})
    )


def next_state(state: np.ndarray, action: int) -> np.ndarray:
    x, y = state
    return np.array([x + 0.5 * ACTIONS[action], 0.9 * y + 0.1 * x])


def reward(next_state: np.ndarray) -> float:
    return -float(next_state[0] ** 2)


Transition = Tuple[List[float], int, float, List[float]]


def drive(loop: dynamem.ControlLoop, episodes: int, steps: int, seed: int) -> List[Transition]:
    """Short episodes from random start states with the loop's actions; the transitions sent."""
    rng = random.Random(seed)
    sent: List[Transition] = []
    for _ in range(episodes):
        state = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5)])
        action = loop.start(state)
        for t in range(steps):
            following = next_state(state, action)
            r = reward(following)
            sent.append((state.tolist(), action, r, following.tolist()))
            if t == steps - 1:
                loop.end(following, r, terminal=False)
            else:
                action = loop.step(following, r)
            state = following
    return sent


class LinearEnv:
    """The system as a Gymnasium-style environment: random starts, `steps` steps per episode."""

    def __init__(self, steps: int, seed: int) -> None:
        self._rng = random.Random(seed)
        self._steps = steps

    def reset(self):
        self._t = 0
        self._state = np.array([self._rng.uniform(-5, 5), self._rng.uniform(-5, 5)])
        return self._state, {}

    def step(self, action: int):
        self._state = next_state(self._state, action)
        self._t += 1
        return self._state, reward(self._state), False, self._t >= self._steps, {}
