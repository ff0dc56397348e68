"""ControlLoop: a robot's control loop over the Control stream, one message each way per step::

    loop = client.control_loop("pendulum", client_id="robot-1")
    action = loop.start(state)                           # an episode begins
    action = loop.step(state, reward)                    # after each action, while it goes on
    loop.step(state, reward, terminal=True)              # its last transition (returns -1)
    loop.close()

The learning is done by the session's agent on the daemon. Steps are numbered per client_id,
which lets the daemon store each transition once even when it is sent twice; by default the
numbering goes on after the last step the daemon accepted from that client_id (GetClient), so a
restarted robot continues where it was.

Durability and reconnecting: every answer carries the daemon's durable watermark
(``durable_step``); the loop keeps every step above it, and after a broken stream (UNAVAILABLE,
DEADLINE_EXCEEDED, CANCELLED, ABORTED: a restarted daemon) ``reconnect()`` opens a new stream and
sends them again in order, so the daemon's log misses nothing. ``close()`` returns only once the
daemon has every step on disk. Each step carries its whole transition (the previous observation,
exactly as sent, and the action answered for it), so a daemon that lost a step learns it as it
was.

Ownership: opened by Client.control_loop; borrows the Client (its channel, credentials and
timeout), which must stay open. Thread safety: none; one thread drives a ControlLoop.
"""

from __future__ import annotations

import queue
from typing import List, Optional, Sequence

import grpc

from dynamem import _calls
from dynamem._resending import ResendingStream, drain
from dynamem.errors import Error, is_stream_break
from dynamem.v1 import dynamem_pb2 as pb


_ENDINGS = {"goal": pb.ENDING_GOAL, "failure": pb.ENDING_FAILURE}


class ControlLoop(ResendingStream):
    """The Control stream of one session under one client_id (see the module's docstring)."""

    _NAME = "ControlLoop"
    _RPC = "Control"
    _UNIT = "steps"

    def __init__(
        self,
        channel: grpc.Channel,
        address: str,
        timeout: float,
        metadata: _calls.Metadata,
        session: str,
        client_id: str,
        first_step: int,
    ) -> None:
        """Use Client.control_loop, which finds `first_step` and validates the arguments."""
        super().__init__(channel, address, timeout, metadata, session, client_id)
        self._next_step = first_step
        self._durable_step = 0
        self._response = pb.ControlResponse()
        self._in_episode = False
        # The last answered observation and the action answered for it: the start of the next
        # step's transition (ControlRequest.previous_state, previous_action).
        self._previous_state: List[float] = []
        self._previous_action = -1
        self._open()

    # The episode.

    def start(self, state: Sequence[float]) -> int:
        """Begins an episode in `state`; returns the action to apply (an index into the
        session's actions). FAILED_PRECONDITION while an episode is running."""
        if self._in_episode:
            raise Error(grpc.StatusCode.FAILED_PRECONDITION, "ControlLoop.start: an episode is running; end it first")
        self._check_open("start")
        request = pb.ControlRequest(state=_calls.as_float_list("state", state), episode_start=True)
        return self._send(request, in_episode_after=True)

    def step(self, state: Sequence[float], reward: float, terminal: bool = False, truncated: bool = False,
             ending: Optional[str] = None) -> int:
        """The state the last action led to and its reward; returns the next action. With
        `terminal` (the episode ended in `state`) or `truncated` (a step limit cut the episode
        short) the episode ends and -1 is returned; `ending` ("goal" or "failure", with
        `terminal`) says how, which the model keeps. FAILED_PRECONDITION outside an episode.

        On a broken stream this raises the stream's dynamem.Error (is_stream_break): the step
        stands (numbered, the episode advanced) and reconnect() sends it again. A step the
        daemon refuses (INVALID_ARGUMENT naming the field, ...) is dropped and the episode left
        as it was; the daemon closes the stream then too, so reconnect() before going on.
        """
        if terminal and truncated:
            raise ValueError("ControlLoop.step: an episode ends either terminal or truncated, not both")
        if ending is not None and (ending not in _ENDINGS or not terminal):
            raise ValueError(f"ControlLoop.step: ending must be 'goal' or 'failure' with terminal, got {ending!r}")
        if not self._in_episode:
            raise Error(grpc.StatusCode.FAILED_PRECONDITION, "ControlLoop.step: no episode is running; start one")
        self._check_open("step")
        ends = bool(terminal or truncated)
        request = pb.ControlRequest(
            state=_calls.as_float_list("state", state),
            reward=_reward(reward),
            terminal=bool(terminal),
            truncated=bool(truncated),
            ending=_ENDINGS.get(ending, pb.ENDING_UNSPECIFIED),
        )
        action = self._send(request, in_episode_after=not ends)
        return -1 if ends else action

    def end(self, state: Sequence[float], reward: float, terminal: bool, ending: Optional[str] = None) -> None:
        """The episode's last transition: `terminal` when it ended in `state` ("goal" or
        "failure" as `ending`, optional), False when a step limit cut the episode short."""
        self.step(state, reward, terminal=terminal, truncated=not terminal, ending=ending)

    # The stream.

    def reconnect(self) -> int:
        """Opens a new stream and sends every step above durable_step again, in order, each
        waiting up to the client's timeout for the daemon to be back. Returns the action
        answered for the newest of them (what to apply now, when the break interrupted start or
        step), or -1 when none was resent or the newest ended an episode. A daemon still away
        raises a stream break again (is_stream_break): call reconnect() again later."""
        action = -1
        for request in self._reopen():  # each answer may move the watermark
            self._exchange(request)
            action = self._response.action
        return action

    def close(self) -> None:
        """Half-closes the stream and waits for the daemon's status, which comes once every step
        sent is durable: on return no crash can lose any of them (durable_step is then
        last_step). After a break with steps not known durable: FAILED_PRECONDITION (reconnect
        first)."""
        if self._closed_after_break():
            return
        self._requests.put(None)
        try:
            extra = self._answers.next()
        finally:
            self._drop_stream()
        if extra is not None:
            raise Error(grpc.StatusCode.INTERNAL, f"Control: the daemon answered step {extra.step} after the last one")
        self._durable_step = self.last_step
        self._unacknowledged.clear()

    # What the loop knows.

    @property
    def last_response(self) -> pb.ControlResponse:
        """The daemon's answer to the last step (its model updates, discarded answers,
        watermark)."""
        return self._response

    @property
    def durable_step(self) -> int:
        """Every step up to and including this one is on the daemon's disk."""
        return self._durable_step

    @property
    def last_step(self) -> int:
        """The number of the last step sent; first_step - 1 before the first."""
        return self._next_step - 1

    @property
    def unacknowledged(self) -> int:
        """Steps kept for resending (above the watermark)."""
        return len(self._unacknowledged)

    @property
    def in_episode(self) -> bool:
        return self._in_episode

    # Internals.

    def _open(self, wait_for_ready: bool = False) -> None:
        """Opens a stream; with wait_for_ready its messages wait for the channel to connect (for
        at most the watchdog's timeout) instead of failing at once while it cannot."""
        self._requests: "queue.SimpleQueue[Optional[pb.ControlRequest]]" = queue.SimpleQueue()
        self._call = self._stub.Control(
            drain(self._requests), metadata=self._metadata, wait_for_ready=wait_for_ready
        )
        self._answers = _calls.TimedStream(self._call, self._timeout, "Control", self._address)
        self._first_on_stream = True

    def _drop_stream(self) -> None:
        if self._call is None:
            return
        self._requests.put(None)  # ends the thread that feeds the stream
        self._answers.stop()
        self._call = None

    def _send(self, request: pb.ControlRequest, in_episode_after: bool) -> int:
        """Completes `request` with the previous observation and its action, numbers it, keeps it
        for resending and exchanges it."""
        if not request.episode_start:
            request.previous_state.extend(self._previous_state)
            request.previous_action = self._previous_action
        request.step = self._next_step
        self._next_step += 1
        self._unacknowledged.append(request)
        try:
            self._exchange(request)
        except Error as e:
            if is_stream_break(e):
                self._in_episode = in_episode_after  # the step stands; reconnect resends it
            else:
                self._unacknowledged.pop()  # refused: as if it had not been sent
            raise
        self._in_episode = in_episode_after
        return self._response.action

    def _exchange(self, request: pb.ControlRequest) -> None:
        """Writes `request` and waits for its answer; advances the previous observation and the
        watermark. On failure the stream is dropped and the Error raised."""
        if self._first_on_stream:
            first = pb.ControlRequest()
            first.CopyFrom(request)
            first.session.name = self._session
            first.client_id = self._client_id
            # Once reconnected, the old stream may still hold the client id at the daemon (a
            # broken connection it has not noticed yet): this robot's new stream takes it over.
            first.take_over = self._reconnected
            self._requests.put(first)
            self._first_on_stream = False
        else:
            self._requests.put(request)
        try:
            response = self._answers.next()
        except Error:
            self._drop_stream()
            raise
        if response is None:
            self._drop_stream()
            raise Error(grpc.StatusCode.UNAVAILABLE, f"Control: {self._address} ended the stream without answering")
        if response.step != request.step:
            self._drop_stream()
            raise Error(
                grpc.StatusCode.INTERNAL, f"Control: the daemon answered step {response.step} to step {request.step}"
            )
        self._response = response
        self._previous_state = list(request.state)
        self._previous_action = response.action
        if response.durable_step > self._durable_step:
            self._durable_step = response.durable_step
        while self._unacknowledged and self._unacknowledged[0].step <= self._durable_step:
            self._unacknowledged.popleft()


def _reward(reward: float) -> float:
    try:
        return float(reward)
    except (TypeError, ValueError):
        raise ValueError(f"reward must be a number, got {reward!r}") from None
