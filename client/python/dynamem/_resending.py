"""ResendingStream: what ControlLoop and IngestStream share. Each is one bidirectional stream of a
session under one client_id that keeps every request it sent until the daemon says it is
durable, and after a break opens a new stream that takes the client_id over and sends them
again, in order.

A subclass sets _NAME (its class name), _RPC (its method: "Control", "Ingest"), _UNIT (what it
sends: "steps", "batches") and the
attributes _call (None after a break), _address, _reconnected and _unacknowledged (the requests
kept for resending), and defines _open(wait_for_ready) and _drop_stream(). Thread safety: none,
as its subclasses.
"""

from __future__ import annotations

import queue
from typing import Iterator, List, Optional, TypeVar

import grpc

from dynamem.errors import Error

Request = TypeVar("Request")


def drain(requests: "queue.SimpleQueue[Optional[Request]]") -> Iterator[Request]:
    """A stream's requests as they are put; None half-closes it."""
    while True:
        request = requests.get()
        if request is None:
            return
        yield request


class ResendingStream:
    _NAME = ""
    _RPC = ""
    _UNIT = ""

    def _reopen(self) -> List:
        """Drops the broken stream and opens one that takes the client_id over, waiting for the
        daemon to be back; the requests to send on it again, oldest first."""
        self._drop_stream()
        self._reconnected = True
        self._open(wait_for_ready=True)
        return list(self._unacknowledged)

    def _closed_after_break(self) -> bool:
        """For close(): True when a break left nothing to close; FAILED_PRECONDITION when it left
        requests not known to be durable."""
        if self._call is not None:
            return False
        if self._unacknowledged:
            raise Error(
                grpc.StatusCode.FAILED_PRECONDITION,
                f"{self._RPC}: the stream broke with {len(self._unacknowledged)} {self._UNIT} "
                "not known to be durable; reconnect() to send them again before close()",
            )
        return True

    def _check_open(self, method: str) -> None:
        if self._call is None:
            raise Error(
                grpc.StatusCode.FAILED_PRECONDITION,
                f"{self._NAME}.{method}: the stream to {self._address} broke; call reconnect() first",
            )

    def __del__(self) -> None:
        # As the C++ destructor: a stream dropped without close() is cancelled (and the thread
        # feeding it ends) rather than left open.
        try:
            self._drop_stream()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, exc_type: object, exc: object, traceback: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self._drop_stream()
