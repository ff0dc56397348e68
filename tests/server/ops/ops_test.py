"""dynamemd's operations side against the real daemon: the Prometheus endpoint (--metrics_address)
scraped, checked by `promtool check metrics`, its families present and its counters moving with
the calls made; GetServerInfo as the Python client checks it at connect; the event log's lines in text and JSON (--log_format, --log_level), a refused
request at warning level naming the field, and bad flags refused with exit status 2."""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import socket
import subprocess
import tempfile
import time
import unittest
import urllib.error
import urllib.request
from typing import Dict, Tuple

import grpc

import dynamem
import linear
from daemon import BIN, Dynamemd

PROMTOOL = shutil.which("promtool") or "/usr/bin/promtool"
_METRICS = re.compile(r"metrics_serving address=127\.0\.0\.1:(\d+)")
_SAMPLE = re.compile(r"^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{[^}]*\})? (\S+)$")

Samples = Dict[Tuple[str, str], float]


def parse(text: str) -> Samples:
    """Every sample of an exposition by (name, labels text)."""
    samples: Samples = {}
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        match = _SAMPLE.match(line)
        assert match, f"not a sample line: {line!r}"
        samples[(match.group(1), match.group(2) or "")] = float(match.group(3))
    return samples


class MetricsTest(unittest.TestCase):
    def setUp(self) -> None:
        self.directory = tempfile.mkdtemp(prefix="dynamem-ops-test-")
        self.addCleanup(shutil.rmtree, self.directory, ignore_errors=True)
        self.daemon = Dynamemd(
            self.directory,
            extra=["--metrics_address", "127.0.0.1:0", "--checkpoint_interval_s", "1"],
        )
        self.addCleanup(self.daemon.close)
        match = _METRICS.search(self.daemon.log())
        self.assertIsNotNone(match, self.daemon.log())
        self.url = f"http://127.0.0.1:{match.group(1)}/metrics"
        self.client = dynamem.Client(self.daemon.address, timeout=10)
        self.addCleanup(self.client.close)

    def scrape(self) -> str:
        with urllib.request.urlopen(self.url, timeout=10) as response:
            self.assertEqual(response.status, 200)
            self.assertTrue(response.headers["Content-Type"].startswith("text/plain; version=0.0.4"))
            return response.read().decode("utf-8")

    def promtool(self, text: str) -> None:
        if not os.access(PROMTOOL, os.X_OK):
            self.skipTest(f"no promtool at {PROMTOOL} (Debian's prometheus package)")
        run = subprocess.run([PROMTOOL, "check", "metrics"], input=text, capture_output=True,
                             text=True, timeout=30)
        self.assertEqual(run.returncode, 0, f"promtool check metrics: {run.stdout}{run.stderr}")

    def test_the_exposition_passes_promtool_and_its_counters_move(self) -> None:
        before = parse(self.scrape())
        self.assertEqual(before[("dynamem_sessions", "")], 0)
        self.assertGreater(before[("process_resident_memory_bytes", "")], 1e6)

        self.client.create_session("lin", linear.options("ps"))
        with self.client.control_loop("lin", "robot") as loop:
            linear.drive(loop, episodes=3, steps=20, seed=1)
        with self.assertRaises(dynamem.Error):
            self.client.predict("lin", [[0.0]], 0)  # one state value of two: refused
        # A checkpoint within the 1 s interval of this daemon, then a scrape that counts it.
        deadline = time.monotonic() + 20
        while True:
            text = self.scrape()
            after = parse(text)
            if after.get(("dynamem_checkpoint_seconds_count", ""), 0) > 0:
                break
            self.assertLess(time.monotonic(), deadline, "no checkpoint counted within 20 s")
            time.sleep(0.2)
        self.promtool(text)

        session = '{session="lin"}'
        self.assertEqual(after[("dynamem_sessions", "")], 1)
        self.assertEqual(after[("dynamem_session_steps_total", session)], 60)
        self.assertEqual(after[("dynamem_session_episodes_total", session)], 3)
        self.assertEqual(after[("dynamem_session_memory_samples", session)], 60)
        self.assertGreater(after[("dynamem_session_model_updates_total", session)], 0)
        self.assertIn(("dynamem_session_discarded_answers_total", session), after)
        self.assertEqual(after[("dynamem_session_stopped", session)], 0)
        self.assertEqual(after[("dynamem_session_refused_updates_total", session)], 0)
        self.assertEqual(after[("dynamem_sessions_quarantined", "")], 0)
        self.assertGreater(after[("dynamem_memory_estimated_bytes", "")],
                           before[("dynamem_memory_estimated_bytes", "")])
        self.assertGreater(after[("dynamem_memory_budget_bytes", "")], 0)  # half the RAM by default
        method = 'method="dynamem.v1.Dynamem/{}"'
        self.assertEqual(after[("dynamem_rpc_total", "{" + method.format("CreateSession") + ',code="OK"}')], 1)
        self.assertEqual(after[("dynamem_rpc_total", "{" + method.format("Control") + ',code="OK"}')], 1)
        self.assertEqual(
            after[("dynamem_rpc_total", "{" + method.format("Predict") + ',code="INVALID_ARGUMENT"}')], 1)
        self.assertEqual(
            after[("dynamem_rpc_duration_seconds_count", "{" + method.format("Control") + "}")], 1)
        self.assertEqual(
            after[("dynamem_rpc_duration_seconds_bucket", "{" + method.format("Control") + ',le="+Inf"}')], 1)
        # 60 transitions were committed, in one group or more.
        self.assertEqual(after[("dynamem_store_commit_rows_sum", "")], 60)
        self.assertGreaterEqual(after[("dynamem_store_commit_seconds_count", "")], 1)
        self.assertGreater(after[("dynamem_checkpoint_seconds_sum", "")], 0)

        # Another path is not served.
        with self.assertRaises(urllib.error.HTTPError) as missing:
            urllib.request.urlopen(self.url.replace("/metrics", "/other"), timeout=10)
        self.assertEqual(missing.exception.code, 404)

    def test_clients_that_never_finish_their_request_do_not_hold_up_a_scrape(self) -> None:
        host, port = self.url.split("/")[2].split(":")
        slow = []
        try:
            for _ in range(100):  # each holds a worker for the read timeout (1 s)
                connection = socket.create_connection((host, int(port)), timeout=10)
                connection.sendall(b"GET /metrics HTTP/1.1\r\nHost: x\r\n")
                slow.append(connection)
            start = time.monotonic()
            with urllib.request.urlopen(self.url, timeout=10) as answer:
                self.assertIn(b"dynamem_rpc_total", answer.read())
            # Served newest first: one read timeout of the workers' current clients at most (oldest
            # first it would wait for all 100, 25 s with 4 workers).
            self.assertLess(time.monotonic() - start, 5.0)
        finally:
            for connection in slow:
                connection.close()

    def test_server_info_at_connect_matches_this_build(self) -> None:
        info = self.client.server_info
        self.assertEqual(info.version, dynamem.__version__)
        self.assertEqual((info.api_package, info.api_major, info.api_minor),
                         ("dynamem.v1", dynamem.API_MAJOR, dynamem.API_MINOR))
        self.assertEqual(list(info.features), ["metrics"])
        again = self.client.get_server_info()
        self.assertGreater(again.uptime_micros, 0)
        self.assertEqual(again.started_unix_micros, info.started_unix_micros)
        self.assertEqual(dynamem.version_mismatch(info, "a:1"), "")
        info.api_minor += 1
        self.assertEqual(
            dynamem.version_mismatch(info, "a:1"),
            f"dynamemd at a:1 is {dynamem.__version__} (dynamem.v1 API 1.{info.api_minor}); "
            f"this client is {dynamem.__version__} (API 1.{dynamem.API_MINOR})")

    def test_events_and_refusals_are_logged_as_text(self) -> None:
        self.client.create_session("lin", linear.options())
        with self.assertRaises(dynamem.Error):
            self.client.predict("lin", [[0.0]], 0)
        self.client.delete_session("lin")
        self.assertEqual(self.daemon.stop(), 0)
        log = self.daemon.log()
        for line in (r"info started address=127\.0\.0\.1:\d+ ", r"info session_created session=lin id=\d+\n",
                     r"warning request_refused method=dynamem\.v1\.Dynamem/Predict code=INVALID_ARGUMENT "
                     r"reason=INVALID_FIELD field=queries\[0\]\.state message=\"queries\[0\]\.state ",
                     r"info session_deleted session=lin id=\d+\n", r"info stopping signal=SIGTERM ",
                     r"info stopped "):
            self.assertRegex(log, line)
        # Each event line opens with its UTC time.
        refused = next(l for l in log.splitlines() if "request_refused" in l)
        self.assertRegex(refused, r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z warning ")

    def test_a_repeated_refusal_is_logged_a_burst_at_a_time(self) -> None:
        self.client.create_session("lin", linear.options())
        for _ in range(50):
            with self.assertRaises(dynamem.Error):
                self.client.predict("lin", [[0.0]], 0)
        with self.assertRaises(dynamem.Error):
            self.client.get_session("absent")
        self.assertEqual(self.daemon.stop(), 0)
        lines = [l for l in self.daemon.log().splitlines() if "request_refused" in l]
        predict = [l for l in lines if "Dynamem/Predict" in l]
        # 20 in the 10 s window (the test takes far less); the other method keeps its own.
        self.assertEqual(len(predict), 20, self.daemon.log())
        self.assertEqual(len([l for l in lines if "Dynamem/GetSession" in l]), 1)
        self.assertNotIn("dropped=", "\n".join(lines))


def health(channel: grpc.Channel, service: str) -> str:
    """The health service's status of `service` ("" is the daemon's), or the call's error code."""
    check = channel.unary_unary("/grpc.health.v1.Health/Check")
    request = b"\x0a" + bytes([len(service)]) + service.encode() if service else b""
    try:
        answer = check(request, timeout=1)
    except grpc.RpcError as e:
        return e.code().name
    return {b"\x08\x01": "SERVING", b"\x08\x02": "NOT_SERVING"}.get(answer, repr(answer))


class HealthTest(unittest.TestCase):
    def setUp(self) -> None:
        self.directory = tempfile.mkdtemp(prefix="dynamem-ops-test-")
        self.addCleanup(shutil.rmtree, self.directory, ignore_errors=True)

    def test_alive_while_the_sessions_load_and_ready_once_they_are(self) -> None:
        daemon = Dynamemd(self.directory)
        self.addCleanup(daemon.close)
        # 100000 transitions: the restart below takes long enough to be seen loading.
        rng = random.Random(1)
        rows = []
        for _ in range(100000):
            state = [rng.uniform(-10, 10), rng.uniform(-10, 10)]
            action = rng.randrange(2)
            rows.append((state, action, 0.0, linear.next_state(state, action).tolist()))
        with dynamem.Client(daemon.address, timeout=30) as client:
            client.create_session("lin", linear.options())
            with client.ingest_stream("lin", "logger") as stream:
                stream.send_all(rows, batch_size=5000)
        self.assertEqual(daemon.stop(), 0)

        log = open(daemon.log_path, "ab")
        self.addCleanup(log.close)
        process = subprocess.Popen(
            [os.path.join(BIN, "dynamemd"), "--address", daemon.address, "--db",
             os.path.join(self.directory, "dynamem.db")], stdout=log, stderr=subprocess.STDOUT)
        self.addCleanup(process.kill)
        seen = set()
        deadline = time.monotonic() + 60
        while True:
            # A channel per probe, as a prober makes it: one kept open would wait out gRPC's
            # reconnect backoff after the daemon's first refused connection.
            with grpc.insecure_channel(daemon.address) as channel:
                alive, ready = health(channel, ""), health(channel, "dynamem.v1.Dynamem")
                if (alive, ready) == ("SERVING", "NOT_SERVING"):
                    # Meanwhile the API's calls are refused, to be retried.
                    with self.assertRaises(grpc.RpcError) as loading:
                        channel.unary_unary("/dynamem.v1.Dynamem/GetServerInfo")(b"", timeout=1)
                    self.assertEqual(loading.exception.code(), grpc.StatusCode.UNAVAILABLE)
                    self.assertEqual(loading.exception.details(),
                                     "dynamemd is loading its sessions")
            seen.add((alive, ready))
            if ready == "SERVING":
                break
            self.assertIsNone(process.poll(), daemon.log())
            self.assertLess(time.monotonic(), deadline, f"not ready within 60 s: {seen}")
            time.sleep(0.005)
        self.assertIn(("SERVING", "NOT_SERVING"), seen, daemon.log())
        self.assertEqual(alive, "SERVING")
        self.assertRegex(daemon.log(), r"info loading address=127\.0\.0\.1:\d+ ")
        process.terminate()
        self.assertEqual(process.wait(timeout=30), 0)


class LogFlagsTest(unittest.TestCase):
    def setUp(self) -> None:
        self.directory = tempfile.mkdtemp(prefix="dynamem-ops-test-")
        self.addCleanup(shutil.rmtree, self.directory, ignore_errors=True)

    def test_json_lines_are_objects_and_the_level_filters(self) -> None:
        daemon = Dynamemd(self.directory, extra=["--log_format", "json", "--log_level", "warning"])
        self.addCleanup(daemon.close)
        with dynamem.Client(daemon.address, timeout=10) as client:
            client.create_session("lin", linear.options())
            with self.assertRaises(dynamem.Error):
                client.get_session("missing")
        self.assertEqual(daemon.stop(), 0)
        events = [json.loads(l) for l in daemon.log().splitlines() if l.startswith("{")]
        # At warning level: only the refusal, none of the info events.
        self.assertEqual([e["event"] for e in events], ["request_refused"], daemon.log())
        refused = events[0]
        self.assertEqual(refused["level"], "warning")
        self.assertEqual(refused["method"], "dynamem.v1.Dynamem/GetSession")
        self.assertEqual(refused["code"], "NOT_FOUND")
        self.assertEqual(refused["reason"], "SESSION_NOT_FOUND")
        self.assertRegex(refused["time"], r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z$")

    def test_bad_flags_are_refused(self) -> None:
        for flags, message in (
            (["--log_format", "xml"], "--log_format must be text or json, got 'xml'"),
            (["--log_level", "loud"], "--log_level must be debug, info, warning, error or off"),
            (["--metrics_address", "nowhere"], "--metrics_address must be HOST:PORT, got 'nowhere'"),
            (["--address", "127.0.0.1:99999"], "--address must be HOST:PORT with PORT in [0, 65535]"),
            (["--drain_timeout_s", "-5"], "--drain_timeout_s must be in [0, 3600], got -5"),
        ):
            run = subprocess.run(
                [os.path.join(BIN, "dynamemd"), "--address", "127.0.0.1:0", "--db",
                 os.path.join(self.directory, "dynamem.db"), *flags],
                capture_output=True, text=True, timeout=30)
            self.assertEqual(run.returncode, 2, run.stderr)
            self.assertIn(message, run.stderr)


if __name__ == "__main__":
    unittest.main()
