"""IngestStream: batches of transitions (logged data, another robot's) into one session over the
Ingest stream, as the C++ IngestStream (client/lib/ingest_stream.h)::

    with client.ingest_stream("arm", client_id="logger") as stream:
        stream.send_all(transitions, batch_size=500)   # (state, action, reward, next_state[, terminal])
    # on return every batch is on the daemon's disk

Pipelined: send() writes a batch and returns without waiting for its acknowledgement, which the
daemon sends once the batch is committed; wait_durable() waits for it. Batches are numbered per
client_id, increasing; by default the numbering goes on after the last batch the daemon accepted
from that client_id (GetClient), and the daemon acknowledges a batch at or below its watermark
without storing it again. So the stream keeps every batch not yet acknowledged, and after a
broken stream (a restarted daemon: is_stream_break) ``reconnect()`` opens a new one and sends
them again in order: nothing is lost, nothing stored twice.

Ownership: opened by Client.ingest_stream; borrows the Client (its channel, credentials and
timeout), which must stay open. Thread safety: none; one thread drives an IngestStream (a thread
of its own reads the acknowledgements).
"""

from __future__ import annotations

import collections
import queue
import re
import threading
from typing import Iterable, Optional, Sequence, Union

import grpc

from dynamem import _calls
from dynamem._resending import ResendingStream, drain
from dynamem.errors import Error, from_rpc_error, is_stream_break
from dynamem.v1 import dynamem_pb2 as pb

TransitionLike = Union[pb.Transition, Sequence]
# The daemon's refusal of one batch opens with its number.
_REFUSED_BATCH = re.compile(r"batch (\d+): ")


class _End:
    """The end of the acknowledgements: error None when the stream ended OK."""

    def __init__(self, error: Optional[Error]) -> None:
        self.error = error


def _read(call: grpc.Call, answers: "queue.SimpleQueue") -> None:
    try:
        for response in call:
            answers.put(response)
        answers.put(_End(None))
    except grpc.RpcError as e:
        answers.put(_End(from_rpc_error(e)))


def transition(value: TransitionLike, field: str) -> pb.Transition:
    """A Transition message from a message or (state, action, reward, next_state[, terminal])."""
    if isinstance(value, pb.Transition):
        return value
    try:
        state, action, reward, next_state, *rest = value
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be (state, action, reward, next_state[, terminal]), got {value!r}") from None
    if len(rest) > 1:
        raise ValueError(f"{field} has {4 + len(rest)} items; (state, action, reward, next_state[, terminal])")
    if isinstance(action, bool) or not isinstance(action, int):
        try:
            as_int = int(action)
        except (TypeError, ValueError):
            as_int = None
        if as_int is None or as_int != action:
            raise ValueError(f"{field}.action must be an action index, got {action!r}")
        action = as_int
    try:
        reward = float(reward)
    except (TypeError, ValueError):
        raise ValueError(f"{field}.reward must be a number, got {reward!r}") from None
    return pb.Transition(
        state=_calls.as_float_list(f"{field}.state", state),
        action=action,
        reward=reward,
        next_state=_calls.as_float_list(f"{field}.next_state", next_state),
        terminal=bool(rest[0]) if rest else False,
    )


class IngestStream(ResendingStream):
    """The Ingest stream of one session under one client_id (see the module's docstring)."""

    _NAME = "IngestStream"
    _RPC = "Ingest"
    _UNIT = "batches"

    def __init__(
        self,
        channel: grpc.Channel,
        address: str,
        timeout: float,
        metadata: _calls.Metadata,
        session: str,
        client_id: str,
        first_sequence: int,
    ) -> None:
        """Use Client.ingest_stream, which finds `first_sequence` and validates the arguments."""
        super().__init__(channel, address, timeout, metadata, session, client_id)
        self._last_sequence = first_sequence - 1
        self._durable_sequence = 0
        self._stored = 0
        self._open(wait_for_ready=False)

    # Batches.

    def send(self, transitions: Iterable[TransitionLike], *, sequence: Optional[int] = None) -> int:
        """Writes one batch (numbered `sequence`, default the last one + 1; it must be above the
        last one sent) and takes the acknowledgements that arrived meanwhile; returns its
        number. On a broken stream this raises the stream's dynamem.Error: with
        is_stream_break the batch stands and reconnect() sends it again; otherwise (a batch the
        daemon refused, INVALID_ARGUMENT naming the transition's field) the daemon ended the
        stream, the refused batch is dropped, and reconnect() resends the batches after it."""
        if sequence is None:
            sequence = self._last_sequence + 1
        if isinstance(sequence, bool) or not isinstance(sequence, int) or sequence <= self._last_sequence:
            raise ValueError(f"sequence must be an integer above {self._last_sequence}, got {sequence!r}")
        request = pb.IngestRequest(
            sequence=sequence,
            transitions=[transition(t, f"transitions[{i}]") for i, t in enumerate(transitions)],
        )
        request.session.name = self._session
        request.client_id = self._client_id
        self._check_open("send")
        self._last_sequence = sequence
        self._unacknowledged.append(request)
        self._write(request)
        self._take(block=False)
        return sequence

    def send_all(self, transitions: Iterable[TransitionLike], batch_size: int = 1000) -> int:
        """Sends `transitions` in batches of at most `batch_size`; the last batch's number
        (last_sequence when there were none)."""
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        batch = []
        for t in transitions:
            batch.append(t)
            if len(batch) == batch_size:
                self.send(batch)
                batch = []
        if batch:
            self.send(batch)
        return self._last_sequence

    def wait_durable(self, sequence: Optional[int] = None) -> None:
        """Waits until every batch up to `sequence` (default: the last sent) is on the daemon's
        disk; each acknowledgement may take up to the client's timeout."""
        target = self._last_sequence if sequence is None else sequence
        while self._durable_sequence < target:
            self._check_open("wait_durable")
            self._take(block=True)

    def reconnect(self) -> None:
        """Opens a new stream (taking the client_id over from a broken one the daemon may still
        hold) and sends every unacknowledged batch again, in order. A daemon still away raises a
        stream break again: call reconnect() again later."""
        for request in self._reopen():
            self._write(request)
        self._take(block=False)

    def close(self) -> None:
        """Half-closes the stream and waits for every acknowledgement and the daemon's status:
        on return every batch sent is durable. After a break with batches not acknowledged:
        FAILED_PRECONDITION (reconnect first)."""
        if self._closed_after_break():
            return
        self._requests.put(None)
        while self._call is not None:
            self._take(block=True, closing=True)
        if self._unacknowledged:
            raise Error(
                grpc.StatusCode.INTERNAL,
                f"Ingest: the daemon ended the stream with batch {self._unacknowledged[0].sequence} "
                "not acknowledged",
            )

    # What the stream knows.

    @property
    def durable_sequence(self) -> int:
        """Every batch up to and including this one is on the daemon's disk."""
        return self._durable_sequence

    @property
    def last_sequence(self) -> int:
        """The number of the last batch sent; first_sequence - 1 before the first."""
        return self._last_sequence

    @property
    def stored(self) -> int:
        """Transitions stored by the acknowledged batches (resent ones store none)."""
        return self._stored

    @property
    def unacknowledged(self) -> int:
        """Batches kept for resending."""
        return len(self._unacknowledged)

    # Internals.

    def _open(self, wait_for_ready: bool) -> None:
        self._requests: "queue.SimpleQueue[Optional[pb.IngestRequest]]" = queue.SimpleQueue()
        self._answers: "queue.SimpleQueue" = queue.SimpleQueue()
        self._call = self._stub.Ingest(drain(self._requests), metadata=self._metadata, wait_for_ready=wait_for_ready)
        self._reader = threading.Thread(target=_read, args=(self._call, self._answers), daemon=True)
        self._reader.start()
        self._first_on_stream = True

    def _write(self, request: pb.IngestRequest) -> None:
        if self._first_on_stream:
            first = pb.IngestRequest()
            first.CopyFrom(request)
            first.take_over = self._reconnected
            request = first
            self._first_on_stream = False
        self._requests.put(request)

    def _drop_stream(self) -> None:
        if self._call is None:
            return
        self._requests.put(None)
        self._call.cancel()
        self._call = None

    def _drop_refused(self, error: Error) -> None:
        """Forgets the batch the daemon refused ("batch N: ..."): the batches before it were
        taken, those after it were not read, and reconnect() resends those."""
        match = _REFUSED_BATCH.match(error.message)
        if is_stream_break(error) or match is None:
            return
        refused = int(match.group(1))
        self._unacknowledged = collections.deque(r for r in self._unacknowledged if r.sequence != refused)

    def _take(self, block: bool, closing: bool = False) -> None:
        """Takes the acknowledgements that arrived (block: waits for one, at most the timeout).
        The stream's end drops it: an error is raised, an OK end only while closing."""
        while True:
            try:
                answer = self._answers.get(timeout=self._timeout) if block else self._answers.get_nowait()
            except queue.Empty:
                if not block:
                    return
                self._drop_stream()
                raise _calls.deadline_error("Ingest", self._address, self._timeout) from None
            block = False
            if isinstance(answer, _End):
                self._call = None
                self._requests.put(None)
                if answer.error is not None:
                    self._drop_refused(answer.error)
                    raise answer.error
                if not closing:
                    raise Error(grpc.StatusCode.UNAVAILABLE, f"Ingest: {self._address} ended the stream")
                return
            self._stored += answer.stored
            if answer.durable_sequence > self._durable_sequence:
                self._durable_sequence = answer.durable_sequence
            while self._unacknowledged and self._unacknowledged[0].sequence <= self._durable_sequence:
                self._unacknowledged.popleft()
