"""The real dynamemd for the Python client's tests (as tests/testing/dynamemd.h for C++): the
build's bin/dynamemd (folder from $DYNAMEM_BIN) on a free loopback port with a database in a
temporary folder. A Dynamemd owns its process; close() kills one still running. DaemonTest
starts one per test with a connected Client."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import unittest
from typing import List, Optional, Sequence

import dynamem

BIN = os.environ.get("DYNAMEM_BIN", os.path.join(os.path.dirname(__file__), "../../../build/bin"))
_SERVING = re.compile(r"dynamemd: serving on 127\.0\.0\.1:(\d+)")


class Dynamemd:
    """`dynamemd --address 127.0.0.1:PORT --db DIR/dynamem.db EXTRA...`, output in
    DIR/dynamemd.log. port 0: the daemon picks a free port and says which."""

    def __init__(self, directory: str, port: int = 0, extra: Sequence[str] = ()) -> None:
        self.directory = directory
        self.port = port
        self.extra = list(extra)
        self._process: Optional[subprocess.Popen] = None
        self.start()

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    @property
    def log_path(self) -> str:
        return os.path.join(self.directory, "dynamemd.log")

    def log(self) -> str:
        with open(self.log_path, encoding="utf-8", errors="replace") as f:
            return f.read()

    def start(self) -> None:
        """Starts the daemon (again, on the same port and database after a stop or a kill) and
        waits up to 30 s for its "serving on" line."""
        assert self._process is None, "already running"
        binary = os.path.join(BIN, "dynamemd")
        if not os.access(binary, os.X_OK):
            raise RuntimeError(f"no dynamemd at {binary} (set DYNAMEM_BIN to the build's bin/)")
        start = os.path.getsize(self.log_path) if os.path.exists(self.log_path) else 0
        with open(self.log_path, "ab") as log:
            self._process = subprocess.Popen(
                [binary, "--address", self.address, "--db", os.path.join(self.directory, "dynamem.db"), *self.extra],
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if self._process.poll() is not None:
                self._process = None
                raise RuntimeError(f"dynamemd exited at start: {self.log()[start:]}")
            match = _SERVING.search(self.log()[start:])
            if match:
                self.port = int(match.group(1))
                return
            time.sleep(0.02)
        raise RuntimeError(f"dynamemd did not listen within 30 s: {self.log()[start:]}")

    def stop(self) -> int:
        """SIGTERM, then waits for the exit; its exit status."""
        return self._signal(signal.SIGTERM)

    def kill(self) -> None:
        """SIGKILL: a crash of the daemon."""
        self._signal(signal.SIGKILL)

    def pause(self) -> None:
        """SIGSTOP: a daemon that hangs (its sockets stay open). Returns once every thread of it
        has stopped: the signal alone takes effect only when each is next scheduled."""
        self._process.send_signal(signal.SIGSTOP)
        tasks = f"/proc/{self._process.pid}/task"
        deadline = time.monotonic() + 10
        while not all(_task_state(os.path.join(tasks, t)) in "tT" for t in os.listdir(tasks)):
            if time.monotonic() > deadline:
                raise RuntimeError("dynamemd did not stop within 10 s of SIGSTOP")
            time.sleep(0.001)

    def resume(self) -> None:
        self._process.send_signal(signal.SIGCONT)

    def _signal(self, sig: int) -> int:
        process, self._process = self._process, None
        if process is None:
            return -1
        process.send_signal(sig)
        if sig != signal.SIGKILL:
            process.send_signal(signal.SIGCONT)  # a paused daemon must run to act on it
        return process.wait(timeout=30)

    def close(self) -> None:
        if self._process is not None:
            self.kill()


def _task_state(task: str) -> str:
    """The state letter of /proc/PID/task/TID/stat (after the parenthesized name); "T" for a
    task that ended meanwhile."""
    try:
        with open(os.path.join(task, "stat")) as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return "T"


class DaemonTest(unittest.TestCase):
    """A test with its own daemon (self.daemon) and a Client connected to it (self.client)."""

    daemon_flags: List[str] = []

    def setUp(self) -> None:
        self.directory = tempfile.mkdtemp(prefix="dynamem-python-test-")
        self.addCleanup(shutil.rmtree, self.directory, ignore_errors=True)
        self.daemon = Dynamemd(self.directory, extra=self.daemon_flags)
        self.addCleanup(self.daemon.close)
        self.client = dynamem.Client(self.daemon.address, timeout=10)
        self.addCleanup(self.client.close)

    def path(self, name: str) -> str:
        return os.path.join(self.directory, name)

    def cli(self, *args: str) -> subprocess.CompletedProcess:
        """Runs the C++ `dynamem` CLI against the daemon; fails the test unless it exits 0."""
        run = subprocess.run(
            [os.path.join(BIN, "dynamem"), *args, "--server", self.daemon.address],
            capture_output=True,
            text=True,
            timeout=30,
        )
        self.assertEqual(run.returncode, 0, f"dynamem {' '.join(args)}: {run.stderr}")
        return run
