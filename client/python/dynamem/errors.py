"""dynamem.Error: the one exception type of the client, with the daemon's rich details.

A failed call carries a gRPC status code and a message naming the offending field. When the
daemon adds a serialized ``dynamem.v1.RpcStatus`` in the ``grpc-status-details-bin`` trailer
(proto/dynamem/v1/errors.proto), its ErrorInfo, BadRequest and RetryInfo details fill
``reason``, ``domain``, ``metadata``, ``field_violations`` and ``retry_delay``; without one they are
empty. Pure; thread-safe.
"""

from __future__ import annotations

from typing import Dict, NamedTuple, Optional, Sequence, Tuple

import grpc

from dynamem.v1 import errors_pb2

_DETAILS_KEY = "grpc-status-details-bin"


class FieldViolation(NamedTuple):
    """One bad field of a request: its path (e.g. ``options.state[0].lower``) and why."""

    field: str
    description: str


class Error(Exception):
    """A call to dynamemd failed (or could not be made).

    Attributes:
      code: the gRPC status code (``grpc.StatusCode``), e.g. ``INVALID_ARGUMENT``.
      message: the daemon's message; it names the offending field.
      reason: ErrorInfo.reason, a stable UPPER_SNAKE identifier; "" when the daemon sent none.
      domain: ErrorInfo.domain; "" when absent.
      metadata: ErrorInfo.metadata; empty when absent.
      field_violations: BadRequest's violations, in order; empty when absent.
      retry_delay: RetryInfo.retry_delay in seconds: how long to wait before trying again;
        None when absent.
    """

    def __init__(
        self,
        code: grpc.StatusCode,
        message: str,
        reason: str = "",
        field_violations: Sequence[FieldViolation] = (),
        retry_delay: Optional[float] = None,
        *,
        domain: str = "",
        metadata: Optional[Dict[str, str]] = None,
    ) -> None:
        super().__init__(f"{code.name}: {message}")
        self.code = code
        self.message = message
        self.reason = reason
        self.field_violations: Tuple[FieldViolation, ...] = tuple(field_violations)
        self.retry_delay = retry_delay
        self.domain = domain
        self.metadata: Dict[str, str] = dict(metadata or {})

    def __reduce__(self):
        # Picklable (to hand errors between processes) although __init__ is not Exception's.
        return (
            _rebuild,
            (self.code, self.message, self.reason, self.field_violations, self.retry_delay, self.domain, self.metadata),
        )

    def __repr__(self) -> str:
        return (
            f"dynamem.Error({self.code.name}, {self.message!r}, reason={self.reason!r}, "
            f"field_violations={list(self.field_violations)!r}, retry_delay={self.retry_delay!r})"
        )


def _rebuild(code, message, reason, field_violations, retry_delay, domain, metadata) -> Error:
    return Error(code, message, reason, field_violations, retry_delay, domain=domain, metadata=metadata)


_STREAM_BREAKS = frozenset(
    {
        grpc.StatusCode.UNAVAILABLE,
        grpc.StatusCode.DEADLINE_EXCEEDED,
        grpc.StatusCode.CANCELLED,
        grpc.StatusCode.ABORTED,
    }
)


def is_stream_break(error: BaseException) -> bool:
    """True for the errors of a broken stream, after which ``ControlLoop.reconnect()`` resends
    the step (it may not have arrived); False for a step the daemon refused."""
    return isinstance(error, Error) and error.code in _STREAM_BREAKS


def from_rpc_error(error: grpc.RpcError) -> Error:
    """The Error of a failed gRPC call, its details decoded from the trailer when present."""
    code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
    message = (error.details() if hasattr(error, "details") else None) or ""
    trailers = error.trailing_metadata() if hasattr(error, "trailing_metadata") else None
    for key, value in trailers or ():
        if key == _DETAILS_KEY:
            return _with_details(code, message, value)
    return Error(code, message)


def _with_details(code: grpc.StatusCode, message: str, blob: bytes) -> Error:
    status = errors_pb2.RpcStatus()
    try:
        status.ParseFromString(blob)
    except Exception:  # a damaged trailer must not hide the status itself
        return Error(code, message)
    fields = {"message": status.message or message}
    for detail in status.details:
        info, bad, retry = errors_pb2.ErrorInfo(), errors_pb2.BadRequest(), errors_pb2.RetryInfo()
        if detail.Unpack(info):  # False (and nothing read) for another type
            fields.update(reason=info.reason, domain=info.domain, metadata=dict(info.metadata))
        elif detail.Unpack(bad):
            fields["field_violations"] = [
                FieldViolation(v.field, v.description) for v in bad.field_violations
            ]
        elif detail.Unpack(retry):
            fields["retry_delay"] = retry.retry_delay.ToTimedelta().total_seconds()
    return Error(code, **fields)
