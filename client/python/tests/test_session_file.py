"""Export and import: the round trip through a file, the file byte for byte the C++ CLI's, files
moving both ways between `dynamem export/import` and the Python client, damaged files."""

from __future__ import annotations

import os
import struct

import grpc
import numpy as np

import dynamem
import linear
from daemon import DaemonTest
from dynamem.session_file import SessionFileReader, SessionFileWriter

QUERIES = np.array([[0.5, -1.0], [2.0, 1.5], [-3.0, 0.25]])
ACTIONS = [0, 1, 1]


class SessionFileTest(DaemonTest):
    def setUp(self) -> None:
        super().setUp()
        self.client.create_session("lin", linear.options("dyna"))
        with self.client.control_loop("lin", "robot") as loop:
            self.sent = linear.drive(loop, episodes=40, steps=3, seed=5)

    def assert_same_session(self, name: str, original: str = "lin") -> None:
        self.assertEqual(self.client.get_session(name).options, self.client.get_session(original).options)
        self.assertEqual(self.client.stats(name).memory_samples, self.client.stats(original).memory_samples)
        mine, theirs = (self.client.predict(s, QUERIES, ACTIONS) for s in (name, original))
        np.testing.assert_array_equal(mine.next_state, theirs.next_state)
        np.testing.assert_array_equal(mine.next_state_interval, theirs.next_state_interval)
        a, b = (self.client.act(s, [1.0, 1.0]) for s in (name, original))
        np.testing.assert_array_equal(a.q_values, b.q_values)  # the agent came along

    def test_round_trip(self) -> None:
        path = self.path("lin.dynamem")
        self.assertEqual(self.client.export_session("lin", path), len(self.sent))
        self.assertFalse(os.path.exists(path + ".tmp"))
        with open(path, "rb") as f:
            self.assertEqual(f.read(12), b"DYNAMEM\0" + struct.pack("<I", 2))
        with SessionFileReader(path) as file:
            self.assertEqual(file.header.name, "lin")
            self.assertEqual(file.header.logged_transitions, len(self.sent))
            transitions = [t for chunk in file.batches() for t in chunk.transitions.transitions]
        # In memory order, each exactly as the loop sent it.
        self.assertEqual(
            [(list(t.state), t.action, t.reward, list(t.next_state)) for t in transitions],
            [tuple(s) for s in self.sent],
        )
        imported = self.client.import_session(path, "copy")
        self.assertEqual(imported.name, "copy")
        self.assert_same_session("copy")
        # Without a new name: the name in the file, taken.
        with self.assertRaises(dynamem.Error) as taken:
            self.client.import_session(path)
        self.assertEqual(taken.exception.code, grpc.StatusCode.ALREADY_EXISTS)

    def test_an_agent_state_larger_than_a_message_travels_in_parts(self) -> None:
        # Hashed tile weights, 300000 per action: MBs of agent state, over gRPC's default 4 MiB
        # receive limit, which this client keeps.
        options = linear.options("dyna").proto()
        options.agent.tile_coding.hash_size = 300000
        self.client.create_session("wide", dynamem.SessionOptions(options))
        path = self.path("wide.dynamem")
        self.client.export_session("wide", path)
        with SessionFileReader(path) as file:
            size = file.header.agent_state_size
            self.assertEqual(file.header.agent_state, b"")
            chunks = list(file.batches())
        parts = [c.agent_state_part for c in chunks if c.WhichOneof("chunk") == "agent_state_part"]
        self.assertGreater(size, 4 << 20)
        self.assertEqual(sum(len(p) for p in parts), size)
        self.assertTrue(all(len(p) <= 1 << 20 for p in parts))
        self.client.import_session(path, "wide-copy")
        self.assert_same_session("wide-copy", "wide")

    def test_files_move_between_the_cli_and_python(self) -> None:
        from_cli, from_python = self.path("cli.dynamem"), self.path("python.dynamem")
        self.cli("export", "--session", "lin", "--out", from_cli)
        self.client.export_session("lin", from_python)
        with open(from_cli, "rb") as c, open(from_python, "rb") as p:
            self.assertEqual(c.read(), p.read())  # the same stream, the same bytes

        self.client.import_session(from_cli, "from-cli")
        self.assert_same_session("from-cli")
        self.cli("import", "--file", from_python, "--session", "from-python")
        self.assert_same_session("from-python")

    def test_a_file_written_by_python_reads_in_the_cli(self) -> None:
        # A file the writer makes from chunks of its own choosing (one transition per batch).
        path = self.path("handmade.dynamem")
        with SessionFileReader(self.export()) as source, SessionFileWriter(path) as out:
            header = dynamem.v1.SessionChunk(header=source.header)
            header.header.name = "handmade"
            out.append(header)
            for chunk in source.batches():
                for t in chunk.transitions.transitions:
                    single = dynamem.v1.SessionChunk()
                    single.transitions.transitions.append(t)
                    out.append(single)
            out.commit()
        self.cli("import", "--file", path)
        self.assert_same_session("handmade")

    def test_many_clients_travel_in_chunks_of_their_own(self) -> None:
        # 5000 clients, past the 4096 a header lists: in chunks both ways, the same after a trip.
        path, again = self.path("fleet.dynamem"), self.path("fleet-again.dynamem")
        with SessionFileReader(self.export()) as source, SessionFileWriter(path) as out:
            header = dynamem.v1.SessionChunk(header=source.header)
            header.header.name = "fleet"
            del header.header.clients[:]
            header.header.client_count = 5000
            out.append(header)
            for first in (0, 4096):
                chunk = dynamem.v1.SessionChunk()
                for i in range(first, min(first + 4096, 5000)):
                    chunk.clients.clients.add(client_id=f"robot-{i}", ingest_sequence=i + 1)
                out.append(chunk)
            for chunk in source.batches():
                out.append(chunk)
            out.commit()
        self.client.import_session(path)
        self.assert_same_session("fleet")
        self.client.export_session("fleet", again)
        with SessionFileReader(again) as file:
            self.assertEqual(file.header.client_count, 5000)
            self.assertEqual(len(file.header.clients), 0)
            kinds = [c.WhichOneof("chunk") for c in file.batches()]
        self.assertEqual(kinds[:2], ["clients", "clients"])
        self.assertNotIn("clients", kinds[2:])
        self.cli("import", "--file", again, "--session", "fleet-from-cli")
        self.assert_same_session("fleet-from-cli")

    def export(self) -> str:
        path = self.path("export.dynamem")
        self.client.export_session("lin", path)
        return path

    def test_damaged_files_are_data_loss_and_create_nothing(self) -> None:
        with open(self.export(), "rb") as f:
            data = f.read()
        cases = {
            "truncated": (data[:-7], "truncated in its trailer"),
            "no trailer": (data[:-17], "without its trailer"),
            # In the last batch's last value, before the chunk's checksum field (9 bytes).
            "flipped": (data[:-29] + bytes([data[-29] ^ 4]) + data[-28:], "damaged: chunk"),
            "short": (data[: len(data) // 2], ""),
            "magic": (b"NOTDYNAM" + data[8:], "not a dynamem export file"),
            "version": (data[:8] + struct.pack("<I", 3) + data[12:], "export file version 3"),
            "empty": (data[:12], "no session header"),
        }
        for name, (content, message) in cases.items():
            with self.subTest(name):
                path = self.path(name)
                with open(path, "wb") as f:
                    f.write(content)
                with self.assertRaises(dynamem.Error) as caught:
                    self.client.import_session(path, name)
                self.assertEqual(caught.exception.code, grpc.StatusCode.DATA_LOSS)
                self.assertIn(path, caught.exception.message)
                self.assertIn(message, caught.exception.message)
                self.assertNotIn(name, [s.name for s in self.client.list_sessions()])
        with self.assertRaises(dynamem.Error) as missing:
            self.client.import_session(self.path("nothing-here"))
        self.assertEqual(missing.exception.code, grpc.StatusCode.NOT_FOUND)

    def test_a_failed_export_leaves_no_file(self) -> None:
        path = self.path("unknown.dynamem")
        with self.assertRaises(dynamem.Error) as caught:
            self.client.export_session("no-such-session", path)
        self.assertEqual(caught.exception.code, grpc.StatusCode.NOT_FOUND)
        self.assertEqual([f for f in os.listdir(self.directory) if f.startswith("unknown")], [])
        with self.assertRaises(dynamem.Error) as denied:
            self.client.export_session("lin", self.path("no-such-folder/x.dynamem"))
        self.assertEqual(denied.exception.code, grpc.StatusCode.PERMISSION_DENIED)

    def test_a_hung_daemon_is_a_deadline_and_the_export_leaves_no_file(self) -> None:
        path = self.export()
        client = dynamem.Client(self.daemon.address, timeout=1.0)
        self.addCleanup(client.close)
        self.daemon.pause()
        try:
            with self.assertRaises(dynamem.Error) as export:
                client.export_session("lin", self.path("hung.dynamem"))
            with self.assertRaises(dynamem.Error) as imported:
                client.import_session(path, "hung")
        finally:
            self.daemon.resume()
        for caught, what in ((export, "ExportSession"), (imported, "ImportSession")):
            self.assertEqual(caught.exception.code, grpc.StatusCode.DEADLINE_EXCEEDED)
            self.assertIn(f"{what}: no answer from {self.daemon.address} within 1 s", caught.exception.message)
        # (Whether the import, sent in full before its answer was late, made the session is
        # for get_session to tell, as after any deadline.)
        self.assertFalse(any(f.startswith("hung") for f in os.listdir(self.directory)))


if __name__ == "__main__":
    import unittest

    unittest.main()
