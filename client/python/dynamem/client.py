"""dynamem.Client: the Python API of a dynamemd daemon (proto/dynamem/v1/dynamem.proto).

One method per RPC, each with a deadline (``timeout``). Sessions are named by their name; the
answers are the API's own messages (``dynamem.v1.Session``, ``Stats``, ``ClientState``,
``Snapshot``: documented field by field in the proto) except the model's and the agent's, which
come as numpy arrays (Predictions, LeadIns, ActResult). Every failure raises dynamem.Error with
the daemon's code and message (which names the offending field); arguments that cannot make a
request (a wrong shape, a non-number) raise ValueError first.

Every call sends ``authorization: Bearer <token>`` when a token is given, and every call that
concerns one session sends ``dynamem-session: <name>`` (left out for a name outside printable
ASCII). Ownership: a Client owns its channel; close() it (or use ``with``). Thread safety: every
method may be called from several threads at once; a ControlLoop is driven by one thread.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import sys
from typing import Callable, Iterator, List, Optional, Sequence, Tuple, TypeVar, Union

import grpc
import numpy as np

from dynamem import _calls, _version
from dynamem.control_loop import ControlLoop
from dynamem.errors import Error, from_rpc_error
from dynamem.ingest_stream import IngestStream
from dynamem.options import SessionOptions
from dynamem.session_file import SessionFileReader, SessionFileWriter
from dynamem.v1 import dynamem_pb2 as pb
from dynamem.v1 import dynamem_pb2_grpc as pb_grpc

# The largest message either side sends (proto/dynamem/v1/limits.h): an export's header carries
# the whole agent state.
MAX_MESSAGE_BYTES = 1 << 30

Response = TypeVar("Response")
Options = Union[SessionOptions, pb.SessionOptions]


@dataclasses.dataclass(frozen=True)
class ActResult:
    """The agent's action for a state and the Q value of every action."""

    action: int
    q_values: np.ndarray  # shape (actions,)


@dataclasses.dataclass(frozen=True)
class Predictions:
    """The forward model's answers (s, a) -> (s', r). For a batch of n queries each array has a
    leading dimension n; for one query (a 1-D state) it has none. Where no fit was possible
    (verdict NO_ANSWER) next_state and its intervals are NaN."""

    next_state: np.ndarray  # (n, dims) or (dims,)
    next_state_interval: np.ndarray  # 95 % (the session's confidence) half-widths, same shape
    reward: np.ndarray  # (n,) or ()
    reward_interval: np.ndarray
    accepted: np.ndarray  # bool: every interval within its limit
    verdict: np.ndarray  # int: dynamem.v1.Verdict values
    k: np.ndarray  # neighbours in the final fit
    dof: np.ndarray
    outliers: np.ndarray
    reason: List[str]  # why there was no answer ("" otherwise), per query
    failed_output: List[str]  # the first output over its limit ("" otherwise), per query
    # The probability that the transition ends the episode (the neighbours', or 1 where the
    # goal or safe boxes say so), and the reward planning uses (the declared one, or the learned
    # one clamped to the rewards seen).
    termination_probability: np.ndarray
    planning_reward: np.ndarray
    # Of the terminal neighbours, the shares that ended by a goal and by a failure (as the
    # robots said), and termination_probability's interval half-width.
    goal_share: np.ndarray
    failure_share: np.ndarray
    termination_interval: np.ndarray


@dataclasses.dataclass(frozen=True)
class LeadIns:
    """The lead-ins of a target state, one row per action in action order: the state predicted
    to lead to the target under that action (thesis Algorithm 5), NaN where there is none."""

    action: np.ndarray  # (actions,)
    state: np.ndarray  # (actions, dims)
    state_interval: np.ndarray
    accepted: np.ndarray
    verdict: np.ndarray
    k: np.ndarray
    reason: List[str]
    failed_output: List[str]
    # The lead-in transition's reward, where the inverse model answers one (NaN otherwise), and
    # its probability of ending the episode.
    reward_answered: np.ndarray
    reward: np.ndarray
    reward_interval: np.ndarray
    termination_probability: np.ndarray
    goal_share: np.ndarray
    failure_share: np.ndarray
    termination_interval: np.ndarray


class Client:
    """A connection to dynamemd (see the module's docstring)."""

    def __init__(
        self,
        address: str = "127.0.0.1:50051",
        *,
        token: Optional[str] = None,
        tls_ca: Union[bytes, str, None] = None,
        tls_cert: Union[bytes, str, None] = None,
        tls_key: Union[bytes, str, None] = None,
        timeout: float = 10.0,
        warn_version_mismatch: bool = True,
    ) -> None:
        """Opens a channel to `address` (HOST:PORT) and waits up to `timeout` seconds until it
        is connected: dynamem.Error UNAVAILABLE naming the address when it is not. Then asks
        the daemon's GetServerInfo (kept as ``server_info``): another API major version than
        this package's raises dynamem.Error FAILED_PRECONDITION; another daemon version or API
        minor version is one warning line on stderr (unless `warn_version_mismatch` is False).
        A daemon that refuses the call (a token it does not know) is not checked.

        Args:
          token: sent as ``authorization: Bearer <token>`` on every call.
          tls_ca, tls_cert, tls_key: PEM contents (bytes) or file paths (str). With any of them
            the channel is TLS (grpc.ssl_channel_credentials): tls_ca the roots that sign the
            daemon's certificate (None: the system's), tls_cert and tls_key the client's own
            certificate for mutual TLS (both or neither).
          timeout: the deadline of each unary call and the longest wait for any one message of
            a stream (a Control answer, an export chunk). > 0.
        """
        _calls.check_name("address", address)
        if not address:
            raise ValueError("address must be non-empty (HOST:PORT)")
        if not (isinstance(timeout, numbers.Real) and timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"timeout must be > 0 seconds, got {timeout!r}")
        if (tls_cert is None) != (tls_key is None):
            raise ValueError("tls_cert and tls_key go together (mutual TLS): give both or neither")
        metadata: Tuple[Tuple[str, str], ...] = ()
        if token is not None:
            _calls.check_name("token", token)
            if not token or any(not 0x20 <= ord(c) <= 0x7E for c in token):
                raise ValueError("token must be non-empty printable ASCII")
            metadata = (("authorization", f"Bearer {token}"),)
        self._address = address
        self._timeout = float(timeout)
        self._metadata = metadata
        channel_options = [
            ("grpc.max_send_message_length", MAX_MESSAGE_BYTES),
            ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
            # A robot's loop reconnects soon after the daemon is back.
            ("grpc.initial_reconnect_backoff_ms", 250),
            ("grpc.max_reconnect_backoff_ms", 5000),
        ]
        if tls_ca is None and tls_cert is None:
            self._channel = grpc.insecure_channel(address, options=channel_options)
        else:
            credentials = grpc.ssl_channel_credentials(
                root_certificates=_calls.read_file(tls_ca, "tls_ca"),
                private_key=_calls.read_file(tls_key, "tls_key"),
                certificate_chain=_calls.read_file(tls_cert, "tls_cert"),
            )
            self._channel = grpc.secure_channel(address, credentials, options=channel_options)
        self._stub = pb_grpc.DynamemStub(self._channel)
        ready = grpc.channel_ready_future(self._channel)
        try:
            ready.result(timeout=self._timeout)
        except grpc.FutureTimeoutError:
            ready.cancel()
            self._channel.close()
            raise Error(
                grpc.StatusCode.UNAVAILABLE, f"cannot connect to dynamemd at {address} within {self._timeout:g} s"
            ) from None
        self.server_info: Optional[pb.ServerInfo] = None
        mismatch = ""
        try:
            self.server_info = self._unary(self._stub.GetServerInfo, pb.GetServerInfoRequest())
        except Error as e:
            if e.code == grpc.StatusCode.UNIMPLEMENTED:
                mismatch = (
                    f"dynamemd at {address} has no GetServerInfo: it is older than this client "
                    f"({_version.__version__}, API {_version.API_MAJOR}.{_version.API_MINOR})"
                )
        else:
            mismatch = version_mismatch(self.server_info, address)
            if self.server_info.api_major != _version.API_MAJOR:
                self._channel.close()
                raise Error(
                    grpc.StatusCode.FAILED_PRECONDITION,
                    f"{mismatch}: another major version of the API, not compatible",
                )
        if mismatch and warn_version_mismatch:
            print(f"dynamem: warning: {mismatch}", file=sys.stderr, flush=True)

    @property
    def address(self) -> str:
        return self._address

    @property
    def timeout(self) -> float:
        return self._timeout

    def close(self) -> None:
        """Closes the channel; open ControlLoops end."""
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def get_server_info(self) -> pb.ServerInfo:
        """The daemon's versions, features and uptime (asked again)."""
        return self._unary(self._stub.GetServerInfo, pb.GetServerInfoRequest())

    # Sessions.

    def create_session(self, name: str, options: Options) -> pb.Session:
        """Creates session `name` (non-empty, at most 128 bytes): ALREADY_EXISTS for a taken
        name, INVALID_ARGUMENT naming the option the daemon rejects."""
        proto = options.proto() if isinstance(options, SessionOptions) else options
        if not isinstance(proto, pb.SessionOptions):
            raise ValueError(f"options must be a dynamem.SessionOptions, got {type(options).__name__}")
        request = pb.CreateSessionRequest(name=_calls.check_name("name", name), options=proto)
        return self._unary(self._stub.CreateSession, request, name)

    def get_session(self, session: str) -> pb.Session:
        """The session's id, name, options and creation time; NOT_FOUND for an unknown one."""
        return self._unary(self._stub.GetSession, pb.GetSessionRequest(session=self._ref(session)), session)

    def list_sessions(self) -> List[pb.Session]:
        """Every session, in name order (all pages)."""
        return self._list_all(self._stub.ListSessions, pb.ListSessionsRequest, "sessions")

    def delete_session(self, session: str) -> None:
        """Deletes the session, its memory and its checkpoint (its snapshots are kept)."""
        self._unary(self._stub.DeleteSession, pb.DeleteSessionRequest(session=self._ref(session)), session)

    # The model and the agent.

    def act(self, session: str, state: Sequence[float], *, explore: bool = False) -> ActResult:
        """The agent's action for `state`: greedy, or epsilon-greedy when `explore`.
        FAILED_PRECONDITION for a model-only session."""
        request = pb.ActRequest(session=self._ref(session), state=_calls.as_float_list("state", state), explore=explore)
        response = self._unary(self._stub.Act, request, session)
        return ActResult(action=response.action, q_values=np.array(response.q_values, dtype=np.float64))

    def predict(self, session: str, states: Sequence, actions: Union[int, Sequence[int]]) -> Predictions:
        """The forward model for queries (states[i], actions[i]): `states` of shape (n, dims)
        with `actions` of n indices, or one state (dims,) with one action index."""
        array = _float_array("states", states)
        single = array.ndim == 1
        if single:
            array = array[np.newaxis, :]
        if array.ndim != 2:
            raise ValueError(f"states must be (dims,) or (n, dims), got shape {array.shape}")
        action_array = np.atleast_1d(np.asarray(actions))
        if action_array.ndim != 1 or not np.issubdtype(action_array.dtype, np.integer):
            raise ValueError(f"actions must be an index or a 1-D sequence of indices, got {actions!r}")
        if len(action_array) != len(array):
            raise ValueError(f"{len(array)} states but {len(action_array)} actions")
        request = pb.PredictRequest(session=self._ref(session))
        for state, action in zip(array.tolist(), action_array.tolist()):
            request.queries.add(state=state, action=action)
        answers = list(self._unary(self._stub.Predict, request, session).predictions)
        if len(answers) != len(array):
            raise Error(grpc.StatusCode.INTERNAL, f"Predict: {len(answers)} predictions for {len(array)} queries")
        dims = array.shape[1]
        result = Predictions(
            next_state=_rows([p.next_state for p in answers], dims),
            next_state_interval=_rows([p.next_state_interval for p in answers], dims),
            reward=np.array([p.reward if p.next_state else math.nan for p in answers]),
            reward_interval=np.array([p.reward_interval if p.next_state else math.nan for p in answers]),
            accepted=np.array([p.accepted for p in answers], dtype=bool),
            verdict=np.array([p.verdict for p in answers], dtype=np.int32),
            k=np.array([p.k for p in answers], dtype=np.int64),
            dof=np.array([p.dof for p in answers], dtype=np.int64),
            outliers=np.array([p.outliers for p in answers], dtype=np.int64),
            reason=[p.reason for p in answers],
            failed_output=[p.failed_output for p in answers],
            termination_probability=np.array(
                [p.termination_probability if p.next_state else math.nan for p in answers]),
            planning_reward=np.array([p.planning_reward if p.next_state else math.nan for p in answers]),
            goal_share=np.array([p.goal_share if p.next_state else math.nan for p in answers]),
            failure_share=np.array([p.failure_share if p.next_state else math.nan for p in answers]),
            termination_interval=np.array(
                [p.termination_interval if p.next_state else math.nan for p in answers]),
        )
        if not single:
            return result
        return Predictions(**{f.name: getattr(result, f.name)[0] for f in dataclasses.fields(result)})

    def lead_in(self, session: str, target: Sequence[float]) -> LeadIns:
        """The lead-ins of `target` (dims,), one per action."""
        target_list = _calls.as_float_list("target", target)
        request = pb.LeadInRequest(session=self._ref(session), target=target_list)
        answers = list(self._unary(self._stub.LeadIn, request, session).lead_ins)
        dims = len(target_list)
        return LeadIns(
            action=np.array([a.action for a in answers], dtype=np.int32),
            state=_rows([a.state for a in answers], dims),
            state_interval=_rows([a.state_interval for a in answers], dims),
            accepted=np.array([a.accepted for a in answers], dtype=bool),
            verdict=np.array([a.verdict for a in answers], dtype=np.int32),
            k=np.array([a.k for a in answers], dtype=np.int64),
            reason=[a.reason for a in answers],
            failed_output=[a.failed_output for a in answers],
            reward_answered=np.array([a.reward_answered for a in answers], dtype=bool),
            reward=np.array([a.reward if a.reward_answered else math.nan for a in answers]),
            reward_interval=np.array([a.reward_interval if a.reward_answered else math.nan for a in answers]),
            termination_probability=np.array(
                [a.termination_probability if a.state else math.nan for a in answers]),
            goal_share=np.array([a.goal_share if a.state else math.nan for a in answers]),
            failure_share=np.array([a.failure_share if a.state else math.nan for a in answers]),
            termination_interval=np.array([a.termination_interval if a.state else math.nan for a in answers]),
        )

    def stats(self, session: str) -> pb.Stats:
        """The session's counters: memory size, steps, episodes, updates, timings, epsilon."""
        return self._unary(self._stub.GetStats, pb.GetStatsRequest(session=self._ref(session)), session)

    def get_client(self, session: str, client_id: str) -> pb.ClientState:
        """Where `client_id`'s Control steps and Ingest batches stand in the session."""
        request = pb.GetClientRequest(session=self._ref(session), client_id=_calls.check_name("client_id", client_id))
        return self._unary(self._stub.GetClient, request, session)

    # Snapshots.

    def create_snapshot(self, session: str, name: str) -> pb.Snapshot:
        """A named, consistent copy of the session (memory, agent, options)."""
        request = pb.CreateSnapshotRequest(session=self._ref(session), name=_calls.check_name("name", name))
        return self._unary(self._stub.CreateSnapshot, request, session)

    def list_snapshots(self) -> List[pb.Snapshot]:
        """Every snapshot, in name order (all pages)."""
        return self._list_all(self._stub.ListSnapshots, pb.ListSnapshotsRequest, "snapshots")

    def _list_all(self, method, request_type, field: str) -> list:
        items: list = []
        token = ""
        while True:
            response = self._unary(method, request_type(page_token=token))
            items.extend(getattr(response, field))
            token = response.next_page_token
            if not token:
                return items

    def restore_snapshot(self, snapshot: str, *, new_session: Optional[str] = None, replace: Optional[str] = None) -> pb.Session:
        """Restores `snapshot` into a new session `new_session`, or over the existing session
        `replace` (its memory, agent and options); exactly one of the two."""
        if (new_session is None) == (replace is None):
            raise ValueError("restore_snapshot: give exactly one of new_session and replace")
        request = pb.RestoreSnapshotRequest(snapshot=_calls.check_name("snapshot", snapshot))
        if new_session is not None:
            request.new_session = _calls.check_name("new_session", new_session)
        else:
            request.replace.CopyFrom(self._ref(replace))
        return self._unary(self._stub.RestoreSnapshot, request, new_session if new_session is not None else replace)

    def delete_snapshot(self, snapshot: str) -> None:
        request = pb.DeleteSnapshotRequest(snapshot=_calls.check_name("snapshot", snapshot))
        self._unary(self._stub.DeleteSnapshot, request)

    # Export and import (the C++ client's file format: dynamem.session_file).

    def export_session(self, session: str, path: str) -> int:
        """Writes the session to the file `path` through a temporary file renamed at the end, so
        `path` is complete or untouched. Returns the number of transitions written."""
        request = pb.ExportSessionRequest(session=self._ref(session))
        with SessionFileWriter(path) as file:
            call = self._stub.ExportSession(request, metadata=_calls.session_metadata(self._metadata, session))
            chunks = _calls.TimedStream(call, self._timeout, "ExportSession", self._address)
            try:
                while (chunk := chunks.next()) is not None:
                    file.append(chunk)
            finally:
                chunks.stop()
            file.commit()
            return file.transitions

    def import_session(self, path: str, new_name: Optional[str] = None) -> pb.Session:
        """Reads an export file into a new session called `new_name` (None: the name in the
        file). The file is checked while it is streamed; a damaged one is DATA_LOSS naming the
        file, and the daemon creates no session from an incomplete stream."""
        with SessionFileReader(path) as file:
            header = pb.SessionChunk()
            header.header.CopyFrom(file.header)
            if new_name is not None:
                header.header.name = _calls.check_name("new_name", new_name)
            name = header.header.name
            failure: List[Error] = []
            # Each chunk is taken, and the answer comes, within the timeout.
            watchdog = _calls.Watchdog(self._timeout)

            def chunks() -> Iterator[pb.SessionChunk]:
                watchdog.arm()
                yield header
                try:
                    for chunk in file.batches():
                        watchdog.arm()
                        yield chunk
                except Error as e:
                    # Cancel rather than half-close: the daemon must not see a complete stream.
                    failure.append(e)
                    watchdog.cancel()
                watchdog.arm()

            call = self._stub.ImportSession.future(chunks(), metadata=_calls.session_metadata(self._metadata, name))
            watchdog.attach(call)
            try:
                return call.result()
            except (grpc.FutureCancelledError, grpc.RpcError) as e:
                if failure:
                    raise failure[0] from None
                if watchdog.expired():
                    raise _calls.deadline_error("ImportSession", self._address, self._timeout) from None
                if isinstance(e, grpc.RpcError):
                    raise from_rpc_error(e) from None
                raise Error(grpc.StatusCode.CANCELLED, "ImportSession: cancelled") from None
            finally:
                watchdog.stop()

    # Control.

    def control_loop(self, session: str, client_id: str, *, first_step: int = 0) -> ControlLoop:
        """Opens the Control stream of `session` for a robot named `client_id` (non-empty).
        first_step 0 (default): go on after the last step the daemon accepted from client_id
        (GetClient; NOT_FOUND for an unknown session then); a number given must be above every
        step that client_id sent before."""
        _calls.check_name("session", session)
        if not _calls.check_name("client_id", client_id):
            raise ValueError("client_id must be non-empty")
        if isinstance(first_step, bool) or not isinstance(first_step, int) or first_step < 0:
            raise ValueError(f"first_step must be an integer >= 0, got {first_step!r}")
        if first_step == 0:
            first_step = self.get_client(session, client_id).control_last_step + 1
        return ControlLoop(self._channel, self._address, self._timeout, self._metadata, session, client_id, first_step)

    def ingest_stream(self, session: str, client_id: str, *, first_sequence: int = 0) -> IngestStream:
        """Opens an Ingest stream into `session` under `client_id` (non-empty). first_sequence 0
        (default): number the batches on after the last one the daemon accepted from client_id
        (GetClient; NOT_FOUND for an unknown session then)."""
        _calls.check_name("session", session)
        if not _calls.check_name("client_id", client_id):
            raise ValueError("client_id must be non-empty")
        if isinstance(first_sequence, bool) or not isinstance(first_sequence, int) or first_sequence < 0:
            raise ValueError(f"first_sequence must be an integer >= 0, got {first_sequence!r}")
        if first_sequence == 0:
            first_sequence = self.get_client(session, client_id).ingest_last_sequence + 1
        return IngestStream(
            self._channel, self._address, self._timeout, self._metadata, session, client_id, first_sequence
        )

    # Internals.

    @staticmethod
    def _ref(session: str) -> pb.SessionRef:
        return pb.SessionRef(name=_calls.check_name("session", session))

    def _unary(self, method: Callable[..., Response], request: object, session: Optional[str] = None) -> Response:
        metadata = self._metadata if session is None else _calls.session_metadata(self._metadata, session)
        try:
            return method(request, timeout=self._timeout, metadata=metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None


def version_mismatch(info: pb.ServerInfo, address: str) -> str:
    """The line that says how `info` differs from this package's versions ("" when it does not),
    worded as the C++ library's."""
    if (info.version, info.api_major, info.api_minor) == (
        _version.__version__,
        _version.API_MAJOR,
        _version.API_MINOR,
    ):
        return ""
    return (
        f"dynamemd at {address} is {info.version} ({info.api_package} API {info.api_major}."
        f"{info.api_minor}); this client is {_version.__version__} (API {_version.API_MAJOR}."
        f"{_version.API_MINOR})"
    )


def _float_array(field: str, values: Sequence) -> np.ndarray:
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be numbers, got {values!r}") from None


def _rows(rows: Sequence[Sequence[float]], dims: int) -> np.ndarray:
    """An (n, dims) array of the rows, NaN for an empty one (no answer)."""
    out = np.full((len(rows), dims), np.nan)
    for i, row in enumerate(rows):
        if row:
            out[i, :] = row
    return out
