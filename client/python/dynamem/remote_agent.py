"""remote_agent: drives an environment with the Gymnasium-style API through a session's
ControlLoop, so the daemon's agent learns it.

The environment is duck-typed (gymnasium is not a dependency): ``reset()`` returns an
observation or ``(observation, info)``; ``step(action)`` returns ``(observation, reward,
terminated, truncated, info)`` or the older ``(observation, reward, done, info)``. The action
passed to ``step`` is the session's action index, or ``action_map(index)`` when given.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, List, Optional

from dynamem.client import Client
from dynamem.control_loop import ControlLoop
from dynamem.errors import Error, is_stream_break


@dataclasses.dataclass(frozen=True)
class Episode:
    """What one episode did: its return, its steps, whether it ended in a goal state
    (terminated), and the model updates the daemon made for it (planning)."""

    reward: float
    steps: int
    terminated: bool
    model_updates: int
    model_discarded: int


def remote_agent(
    env: Any,
    client: Client,
    session: str,
    *,
    episodes: int,
    client_id: str,
    max_steps: Optional[int] = None,
    action_map: Optional[Callable[[int], Any]] = None,
    reconnect_for: float = 30.0,
    on_episode: Optional[Callable[[int, Episode], None]] = None,
) -> List[Episode]:
    """Runs `episodes` episodes of `env` with the actions of `session`'s agent, which learns
    from every step; returns one Episode per episode.

    Args:
      client_id: names this loop for the daemon's step numbering (non-empty); a later call with
        the same id goes on where this one stopped.
      max_steps: ends an episode as truncated after this many steps if the environment has not
        ended it before (None: the environment's own limit only).
      reconnect_for: after a broken stream (a restarted daemon) the loop reconnects and resends
        its unacknowledged steps for up to this many seconds before giving up with the error.
      on_episode: called after each episode with its index and its Episode (progress).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1 or None, got {max_steps}")
    results: List[Episode] = []
    with client.control_loop(session, client_id) as loop:
        for index in range(episodes):
            episode = _run_episode(env, loop, max_steps, action_map, reconnect_for)
            results.append(episode)
            if on_episode is not None:
                on_episode(index, episode)
    return results


def _run_episode(
    env: Any,
    loop: ControlLoop,
    max_steps: Optional[int],
    action_map: Optional[Callable[[int], Any]],
    reconnect_for: float,
) -> Episode:
    reset = env.reset()
    observation = reset[0] if isinstance(reset, tuple) else reset
    action = _resilient(loop, reconnect_for, lambda: loop.start(observation))
    total, steps, updates, discarded = 0.0, 0, 0, 0
    while True:
        outcome = env.step(action if action_map is None else action_map(action))
        if len(outcome) == 5:
            observation, reward, terminated, truncated, _ = outcome
        else:
            observation, reward, done, _ = outcome
            terminated, truncated = bool(done), False
        steps += 1
        total += float(reward)
        if not terminated and max_steps is not None and steps >= max_steps:
            truncated = True
        ends = bool(terminated or truncated)
        action = _resilient(
            loop,
            reconnect_for,
            lambda: loop.step(observation, reward, terminal=bool(terminated), truncated=bool(truncated) and not terminated),
        )
        updates += loop.last_response.model_updates
        discarded += loop.last_response.model_discarded
        if ends:
            return Episode(total, steps, bool(terminated), updates, discarded)


def _resilient(loop: ControlLoop, reconnect_for: float, send: Callable[[], int]) -> int:
    """send(), and after a stream break the action of the resent step once reconnected."""
    try:
        return send()
    except Error as error:
        if not is_stream_break(error):
            raise
        deadline = time.monotonic() + reconnect_for
        while True:
            try:
                return loop.reconnect()
            except Error as again:
                if not is_stream_break(again) or time.monotonic() >= deadline:
                    raise
                time.sleep(0.1)
