#!/usr/bin/python3
"""A Python ControlLoop step against a bare Python grpcio bidi ping-pong, in the same run.

Starts the build's dynamemd on a temporary database with a PS session (N_m = 3, tile limit) whose
memory `dynamem import --csv` fills to its capacity (5e4 pendulum transitions by default), and a
minimal Python echo server (a generic bidi handler returning each 50-byte message) in a process
of its own. Then, in rounds, one client alternates 1000 echo exchanges over a bare grpcio
stream with 10 pendulum episodes of 100 steps through dynamem.ControlLoop and, as a third line,
10 episodes over a raw Control stream (the requests built and the answers parsed by hand over a
bare grpcio stream: the same work without the library). Prints percentiles of each and the ratios of the p50s:
ControlLoop / echo (the goal: within 1.5x) and ControlLoop / raw Control (what the library adds).

    cmake --build build -j2 --target dynamemd dynamem dynamem_python
    PYTHONPATH=build/python /usr/bin/python3 bench/python_control_bench.py [--rounds 10] [--memory 50000]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import math
import os
import queue
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Iterator, List, Optional, Sequence

import grpc
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "client", "python", "examples"))

import dynamem  # noqa: E402
import pendulum  # noqa: E402
from dynamem.v1 import dynamem_pb2 as pb  # noqa: E402

ECHO_METHOD = "/bench.Echo/Ping"


def serve_echo() -> None:
    """The echo server's process: prints its port, serves until killed."""

    def echo(requests: Iterator[bytes], context: grpc.ServicerContext) -> Iterator[bytes]:
        for request in requests:
            yield request

    server = grpc.server(concurrent.futures.ThreadPoolExecutor(max_workers=4))
    handler = grpc.method_handlers_generic_handler("bench.Echo", {"Ping": grpc.stream_stream_rpc_method_handler(echo)})
    server.add_generic_rpc_handlers((handler,))
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    print(port, flush=True)
    server.wait_for_termination()


class PingPong:
    """A bare bidi stream of bytes, one message each way per exchange, fed as ControlLoop feeds
    its stream (a queue drained by gRPC's request thread)."""

    def __init__(self, channel: grpc.Channel, method: str, metadata=()) -> None:
        self._requests: "queue.SimpleQueue[Optional[bytes]]" = queue.SimpleQueue()
        self._call = channel.stream_stream(method)(self._drain(), metadata=metadata)

    def _drain(self) -> Iterator[bytes]:
        while True:
            message = self._requests.get()
            if message is None:
                return
            yield message

    def exchange(self, message: bytes) -> bytes:
        self._requests.put(message)
        return next(self._call)

    def close(self) -> None:
        self._requests.put(None)
        for _ in self._call:
            pass


def percentiles(us: Sequence[float]) -> dict:
    a = np.asarray(us)
    return {"n": len(a), "p50": np.percentile(a, 50), "p90": np.percentile(a, 90), "p99": np.percentile(a, 99), "max": a.max()}


def fill_csv(path: str, rows: int, seed: int) -> None:
    """Pendulum transitions from random states and actions, in the CSV of `dynamem import`."""
    rng = random.Random(seed)
    env = pendulum.Pendulum()
    with open(path, "w") as f:
        f.write("theta,omega,action,reward,next_theta,next_omega,terminal\n")
        for _ in range(rows):
            start = (rng.uniform(-math.pi, math.pi), rng.uniform(-pendulum.MAX_VELOCITY, pendulum.MAX_VELOCITY))
            env = pendulum.Pendulum(start=start)
            env.reset()
            action = rng.randrange(3)
            (theta, omega), reward, terminated, _, _ = env.step(action)
            f.write(f"{start[0]!r},{start[1]!r},{action},{reward!r},{theta!r},{omega!r},{int(terminated)}\n")


def control_episodes(loop: dynamem.ControlLoop, episodes: int, out: List[float]) -> None:
    """Pendulum episodes through the loop, timing each start/step call only."""
    env = pendulum.Pendulum()
    clock = time.perf_counter
    for _ in range(episodes):
        state, _ = env.reset()
        began = clock()
        action = loop.start(state)
        out.append((clock() - began) * 1e6)
        while True:
            state, reward, terminated, truncated, _ = env.step(action)
            began = clock()
            action = loop.step(state, reward, terminal=terminated, truncated=truncated)
            out.append((clock() - began) * 1e6)
            if terminated or truncated:
                break


class RawControl:
    """The Control stream with no library: each step's request built, serialized and its answer
    parsed by hand over a bare bytes stream (what any client must do)."""

    def __init__(self, channel: grpc.Channel, session: str, client_id: str) -> None:
        self._stream = PingPong(channel, "/dynamem.v1.Dynamem/Control", metadata=(("dynamem-session", session),))
        self._session, self._client_id = session, client_id
        self._step = 0

    def exchange(self, request: pb.ControlRequest) -> pb.ControlResponse:
        self._step += 1
        request.step = self._step
        if self._step == 1:
            request.session.name, request.client_id = self._session, self._client_id
        return pb.ControlResponse.FromString(self._stream.exchange(request.SerializeToString()))

    def episodes(self, episodes: int, out: List[float]) -> None:
        env = pendulum.Pendulum()
        clock = time.perf_counter
        for _ in range(episodes):
            state, _ = env.reset()
            previous = state.tolist()
            began = clock()
            action = self.exchange(pb.ControlRequest(state=previous, episode_start=True)).action
            out.append((clock() - began) * 1e6)
            while True:
                state, reward, terminated, truncated, _ = env.step(action)
                began = clock()
                current = state.tolist()
                request = pb.ControlRequest(state=current, reward=reward, terminal=terminated, truncated=truncated,
                                            previous_state=previous, previous_action=action)
                action = self.exchange(request).action
                out.append((clock() - began) * 1e6)
                previous = current
                if terminated or truncated:
                    break

    def close(self) -> None:
        self._stream.close()


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", default=os.path.join(ROOT, "build", "bin"), help="the build's bin/")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--memory", type=int, default=50000, help="transitions in the session's memory")
    parser.add_argument("--serve-echo", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve_echo:
        serve_echo()
        return 0

    directory = tempfile.mkdtemp(prefix="dynamem-python-bench-")
    processes: List[subprocess.Popen] = []
    try:
        log = open(os.path.join(directory, "dynamemd.log"), "w")
        daemon = subprocess.Popen([os.path.join(args.bin, "dynamemd"), "--address", "127.0.0.1:0",
                                   "--db", os.path.join(directory, "bench.db")], stdout=log, stderr=subprocess.STDOUT)
        processes.append(daemon)
        echo = subprocess.Popen([sys.executable, __file__, "--serve-echo"], stdout=subprocess.PIPE, text=True)
        processes.append(echo)
        echo_port = int(echo.stdout.readline())
        deadline = time.monotonic() + 30
        while not (match := re.search(r"serving on 127\.0\.0\.1:(\d+)", open(log.name).read())):
            if time.monotonic() > deadline or daemon.poll() is not None:
                raise RuntimeError(f"dynamemd did not start: {open(log.name).read()}")
            time.sleep(0.02)
        address = f"127.0.0.1:{match.group(1)}"

        client = dynamem.Client(address)
        client.create_session("ps", pendulum.session_options("ps", seed=1).model(capacity=args.memory))
        csv = os.path.join(directory, "memory.csv")
        fill_csv(csv, args.memory, seed=2)
        subprocess.run([os.path.join(args.bin, "dynamem"), "import", "--csv", csv, "--session", "ps",
                        "--server", address], check=True, capture_output=True)
        os.remove(csv)

        echo_channel = grpc.insecure_channel(f"127.0.0.1:{echo_port}")
        grpc.channel_ready_future(echo_channel).result(timeout=10)
        ping = PingPong(echo_channel, ECHO_METHOD)
        payload = bytes(50)
        loop = client.control_loop("ps", "robot")
        raw = RawControl(grpc.insecure_channel(address), "ps", "raw")

        warm: List[float] = []
        control_episodes(loop, 30, warm)  # the agent's first episodes, and the caches
        raw.episodes(30, [])
        for _ in range(1000):
            ping.exchange(payload)

        echo_us: List[float] = []
        control_us: List[float] = []
        raw_us: List[float] = []
        rounds: List[float] = []
        clock = time.perf_counter
        for _ in range(args.rounds):
            e_us: List[float] = []
            for _ in range(1000):
                began = clock()
                ping.exchange(payload)
                e_us.append((clock() - began) * 1e6)
            c_us: List[float] = []
            control_episodes(loop, 10, c_us)
            raw.episodes(10, raw_us)
            echo_us += e_us
            control_us += c_us
            rounds.append(np.percentile(c_us, 50) / np.percentile(e_us, 50))
        loop.close()
        raw.close()
        ping.close()
        stats = client.stats("ps")

        print(f"Python ControlLoop (PS, N_m = 3, memory {args.memory}) against a bare grpcio ping-pong, one client")
        print(f"{'':38}{'n':>7}{'p50':>10}{'p90':>10}{'p99':>10}{'max':>11}   (us per exchange)")
        lines = {"echo ping-pong (Python server)": echo_us, "raw Control (bare grpcio + protobuf)": raw_us,
                 "ControlLoop step": control_us}
        results = {}
        for name, us in lines.items():
            p = results[name] = percentiles(us)
            print(f"  {name:36}{p['n']:7d}{p['p50']:10.1f}{p['p90']:10.1f}{p['p99']:10.1f}{p['max']:11.1f}")
        c, e, r = results["ControlLoop step"], results["echo ping-pong (Python server)"], results["raw Control (bare grpcio + protobuf)"]
        print(f"  ControlLoop / echo: p50 {c['p50'] / e['p50']:.2f}x (per round: min {min(rounds):.2f}, "
              f"median {np.median(rounds):.2f}, max {max(rounds):.2f}), p99 {c['p99'] / e['p99']:.2f}x")
        print(f"  ControlLoop / raw Control: p50 {c['p50'] / r['p50']:.2f}x, p99 {c['p99'] / r['p99']:.2f}x")
        print(f"  server side: agent time per step {stats.mean_step_us:.1f} us, memory {stats.memory_samples}")
        client.close()
        return 0
    finally:
        for process in processes:
            process.kill()
            process.wait()
        shutil.rmtree(directory, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
