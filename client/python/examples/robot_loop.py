#!/usr/bin/python3
"""A robot's own control loop through dynamemd, as docs/tutorial-robot.md builds it: describe the
robot in a session, run episodes with a ControlLoop (start, step, end), mend a broken stream
with reconnect(), then try the learned policy without learning (act) and keep it in a snapshot.
The pendulum of pendulum.py stands in for the robot: replace `Pendulum()` by your own object
with reset() and step(action).

    /usr/bin/python3 client/python/examples/robot_loop.py --server 127.0.0.1:50051 --episodes 100
"""

from __future__ import annotations

import argparse
import sys

import dynamem
from pendulum import Pendulum, session_options


def mend(loop: dynamem.ControlLoop, call) -> int:
    """call()'s action; after a broken stream (the daemon restarted) reconnect() resends what the
    daemon has not stored and answers the newest step again."""
    try:
        return call()
    except dynamem.Error as e:
        if not dynamem.is_stream_break(e):
            raise
        return loop.reconnect()


def episode(loop: dynamem.ControlLoop, robot: Pendulum) -> tuple:
    """One episode learned by the session's agent: (total reward, steps, goal reached)."""
    state, _ = robot.reset()
    action = mend(loop, lambda: loop.start(state))
    total, steps = 0.0, 0
    while True:
        state, reward, terminated, truncated, _ = robot.step(action)  # act, wait, observe
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            mend(loop, lambda: loop.end(state, reward, terminal=terminated))
            return total, steps, terminated
        action = mend(loop, lambda: loop.step(state, reward))


def greedy(client: dynamem.Client, session: str, robot: Pendulum) -> tuple:
    """One episode with the agent's greedy actions, learning nothing: (steps, goal reached)."""
    state, _ = robot.reset()
    for steps in range(1, robot.MAX_STEPS + 1):
        state, _, terminated, truncated, _ = robot.step(client.act(session, state).action)
        if terminated or truncated:
            return steps, terminated
    return robot.MAX_STEPS, False


def main(argv: list) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--session", default="my-robot")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--snapshot", default="my-robot-learned")
    args = parser.parse_args(argv)
    robot = Pendulum()
    with dynamem.Client(args.server) as client:
        if args.session not in {s.name for s in client.list_sessions()}:
            client.create_session(args.session, session_options("ps", seed=1))
        with client.control_loop(args.session, client_id="robot-1") as loop:
            for i in range(args.episodes):
                total, steps, goal = episode(loop, robot)
                print(f"episode {i:3d}  reward {total:8.1f}  steps {steps:3d}  {'goal' if goal else ''}")
        steps, goal = greedy(client, args.session, robot)
        print(f"greedy: {'goal' if goal else 'no goal'} after {steps} steps")
        snapshot = client.create_snapshot(args.session, args.snapshot)
        print(f"snapshot {snapshot.name}: {snapshot.logged_transitions} transitions")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
