"""dynamem.IngestStream against the real dynamemd: batches pipelined and acknowledged once
committed, numbering that goes on per client_id, a refused batch naming its field, and the
unacknowledged batches resent after the daemon is SIGKILLed and restarted on the same database
(every transition stored exactly once)."""

from __future__ import annotations

import random
import time
import unittest

import grpc

import dynamem
import linear
from daemon import DaemonTest


def transitions(count: int, seed: int):
    """`count` transitions of the linear system from random states, as tuples."""
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        state = [rng.uniform(-5, 5), rng.uniform(-5, 5)]
        action = rng.randrange(2)
        following = linear.next_state(state, action)
        out.append((state, action, linear.reward(following), following.tolist()))
    return out


class IngestTest(DaemonTest):
    def setUp(self) -> None:
        super().setUp()
        self.client.create_session("lin", linear.options())

    def test_batches_are_stored_once_and_numbering_goes_on(self) -> None:
        with self.client.ingest_stream("lin", "logger") as stream:
            self.assertEqual(stream.last_sequence, 0)
            last = stream.send_all(transitions(1050, seed=1), batch_size=100)
            self.assertEqual(last, 11)
            stream.wait_durable(5)
            self.assertGreaterEqual(stream.durable_sequence, 5)
        self.assertEqual((stream.durable_sequence, stream.unacknowledged, stream.stored), (11, 0, 1050))
        stats = self.client.stats("lin")
        self.assertEqual((stats.ingested, stats.logged_transitions), (1050, 1050))
        state = self.client.get_client("lin", "logger")
        self.assertEqual((state.ingest_last_sequence, state.ingest_durable_sequence), (11, 11))

        # A new stream of the same client_id numbers on; a batch sent again under an old number
        # is acknowledged and not stored.
        with self.client.ingest_stream("lin", "logger") as again:
            self.assertEqual(again.send(transitions(3, seed=2)), 12)
        with self.client.ingest_stream("lin", "logger", first_sequence=5) as old:
            old.send(transitions(100, seed=3))
        self.assertEqual(old.stored, 0)
        self.assertEqual(self.client.stats("lin").logged_transitions, 1053)

    def test_a_refused_batch_names_its_field_and_misuse_is_caught_before_sending(self) -> None:
        stream = self.client.ingest_stream("lin", "logger")
        stream.send(transitions(5, seed=1))
        bad = transitions(3, seed=2)
        bad[2] = ([0.0], 0, 0.0, [0.0, 0.0])  # one state value of two
        stream.send(bad)
        with self.assertRaises(dynamem.Error) as refused:
            stream.wait_durable()
        self.assertEqual(refused.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("batch 2: transitions[2].state", refused.exception.message)
        # The refused batch is dropped; the first, unless its acknowledgement came before the
        # refusal, is kept and resent on a new stream, which the daemon does not store twice.
        self.assertLessEqual(stream.unacknowledged, 1)
        stream.reconnect()
        stream.close()
        self.assertEqual((stream.durable_sequence, stream.unacknowledged), (1, 0))
        self.assertEqual(self.client.stats("lin").logged_transitions, 5)
        with self.assertRaises(ValueError):
            stream.send(transitions(1, seed=3), sequence=1)
        with self.assertRaises(ValueError):
            stream.send([([0.0, 0.0], 0.5, 0.0, [0.0, 0.0])])  # not an action index
        with self.assertRaises(ValueError):
            stream.send([([0.0, 0.0], 0, 0.0)])  # no next state

    def test_unacknowledged_batches_are_resent_after_a_killed_daemon(self) -> None:
        stream = self.client.ingest_stream("lin", "logger")
        stream.send_all(transitions(300, seed=1), batch_size=50)
        stream.wait_durable()
        # Paused, the daemon acknowledges nothing: these batches stay unacknowledged.
        self.daemon.pause()
        stream.send_all(transitions(200, seed=2), batch_size=50)
        self.assertEqual(stream.unacknowledged, 4)
        self.daemon.kill()
        self.daemon.start()
        deadline = time.monotonic() + 30
        while True:
            try:
                stream.reconnect()
                stream.wait_durable()
                break
            except dynamem.Error as e:
                if not dynamem.is_stream_break(e) or time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        stream.close()
        self.assertEqual((stream.durable_sequence, stream.unacknowledged), (10, 0))
        client = dynamem.Client(self.daemon.address, timeout=10)
        self.addCleanup(client.close)
        # The log on disk (the counters come back as of the latest checkpoint).
        stats = client.stats("lin")
        self.assertEqual((stats.logged_transitions, stats.memory_samples), (500, 500))


if __name__ == "__main__":
    unittest.main()
