"""ResendingStream: what ControlLoop and IngestStream share. Each is one bidirectional stream of a
session under one client_id that keeps every request it sent until the daemon says it is
durable, and after a break opens a new stream that takes the client_id over and sends them
again, in order.

A subclass sets _NAME (its class name), _RPC (its method: "Control", "Ingest") and _UNIT (what
it sends: "steps", "batches"), calls ResendingStream.__init__ before it opens its first stream,
and defines _open(wait_for_ready) and _drop_stream(). Thread safety: none, as its subclasses.
"""

from __future__ import annotations

import queue
import collections
from typing import Deque, Iterator, List, Optional, TypeVar

import grpc

from dynamem import _calls
from dynamem.errors import Error
from dynamem.v1 import dynamem_pb2_grpc as pb_grpc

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

    def __init__(
        self,
        channel: grpc.Channel,
        address: str,
        timeout: float,
        metadata: _calls.Metadata,
        session: str,
        client_id: str,
    ) -> None:
        self._stub = pb_grpc.DynamemStub(channel)
        self._address = address
        self._timeout = timeout
        self._metadata = _calls.session_metadata(metadata, session)
        self._session = session
        self._client_id = client_id
        self._reconnected = False  # reconnect() was called: new streams take the client id over
        self._unacknowledged: Deque = collections.deque()  # the requests kept for resending
        self._call: Optional[grpc.Call] = None  # None after a break, until reconnect()

    @property
    def client_id(self) -> str:
        return self._client_id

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
