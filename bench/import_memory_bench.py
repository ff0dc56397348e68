#!/usr/bin/python3
"""dynamemd's resident memory while it imports N transitions, for several N in one run.

For each N, starts the build's dynamemd on a temporary database and streams one ImportSession
of N random 2-dimensional transitions (seeded) into a model-only session whose memory has a
capacity of 100, in batches of 4096. Prints the daemon's RSS before the import, its peak
(VmHWM) and its RSS after, the import's time and the database's size. The import stages its
transitions in the database as they arrive, so the peak should not grow with N beyond what the
session's memory holds.

    cmake --build build -j2 --target dynamemd dynamem_python
    PYTHONPATH=build/python /usr/bin/python3 bench/import_memory_bench.py [--transitions N ...]
"""

from __future__ import annotations

import argparse
import os
import random
import re
import subprocess
import tempfile
import time
from typing import Iterator

import grpc

from dynamem.v1 import dynamem_pb2 as pb
from dynamem.v1 import dynamem_pb2_grpc as pbg

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def status_mib(pid: int, key: str) -> int:
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith(key):
                return int(line.split()[1]) // 1024
    raise KeyError(key)


def chunks(n: int, capacity: int, rng: random.Random) -> Iterator[pb.SessionChunk]:
    options = pb.SessionOptions()
    for i in range(2):
        options.state.add(name=f"s{i}", lower=-1, upper=1)
    for v in (-1, 0, 1):
        options.actions.add(values=[v])
    options.agent.algorithm = pb.ALGORITHM_NONE
    options.model.capacity = capacity
    yield pb.SessionChunk(header=pb.SessionHeader(format_version=1, name="imported",
                                                  options=options, logged_transitions=n))
    sent = 0
    while sent < n:
        batch = pb.TransitionBatch()
        for _ in range(min(4096, n - sent)):
            s = [rng.uniform(-1, 1), rng.uniform(-1, 1)]
            batch.transitions.add(state=s, action=rng.randrange(3), reward=-s[0] * s[0],
                                  next_state=[rng.uniform(-1, 1), rng.uniform(-1, 1)])
        sent += len(batch.transitions)
        yield pb.SessionChunk(transitions=batch)


def measure(binary: str, n: int, capacity: int) -> str:
    with tempfile.TemporaryDirectory(prefix="import_memory_bench-") as directory:
        db = os.path.join(directory, "dynamem.db")
        daemon = subprocess.Popen([binary, "--address", "127.0.0.1:0", "--db", db],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            address = None
            for line in daemon.stdout:
                match = re.search(r"serving on (127\.0\.0\.1:\d+)", line)
                if match:
                    address = match.group(1)
                    break
            if address is None:
                raise RuntimeError("dynamemd did not start")
            with grpc.insecure_channel(address) as channel:
                stub = pbg.DynamemStub(channel)
                before = status_mib(daemon.pid, "VmRSS")
                start = time.monotonic()
                stub.ImportSession(chunks(n, capacity, random.Random(1)), timeout=3600)
                seconds = time.monotonic() - start
                stats = stub.GetStats(pb.GetStatsRequest(session=pb.SessionRef(name="imported")))
                return (f"N={n}: RSS {before} MiB before, peak {status_mib(daemon.pid, 'VmHWM')} "
                        f"MiB, {status_mib(daemon.pid, 'VmRSS')} MiB after; "
                        f"import {seconds:.1f} s; "
                        f"{stats.logged_transitions} logged, {stats.memory_samples} in memory; "
                        f"database {os.path.getsize(db) >> 20} MiB")
        finally:
            daemon.terminate()
            daemon.wait(60)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--bin", default=os.path.join(ROOT, "build", "bin"),
                        help="the build's bin/")
    parser.add_argument("--transitions", type=int, nargs="+", default=[100000, 1000000])
    parser.add_argument("--capacity", type=int, default=100)
    args = parser.parse_args()
    for n in args.transitions:
        print(measure(os.path.join(args.bin, "dynamemd"), n, args.capacity), flush=True)


if __name__ == "__main__":
    main()
