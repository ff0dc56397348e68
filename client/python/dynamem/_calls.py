"""Internal helpers shared by Client and ControlLoop: call metadata, request strings, and a
watchdog that gives each message of a stream its own deadline."""

from __future__ import annotations

import threading
import time
from typing import List, Optional, Sequence, Tuple, Union

import grpc
import numpy as np

from dynamem.errors import Error, from_rpc_error

Metadata = Tuple[Tuple[str, str], ...]

SESSION_KEY = "dynamem-session"


def header_value(text: str) -> str:
    """`text` as a gRPC ASCII header value: UTF-8, percent-encoding every byte outside printable
    ASCII and '%' itself (the encoding of grpc-message)."""
    out: List[str] = []
    for byte in text.encode("utf-8"):
        out.append(chr(byte) if 0x20 <= byte <= 0x7E and byte != 0x25 else f"%{byte:02X}")
    return "".join(out)


def session_metadata(base: Metadata, session: str) -> Metadata:
    """The call metadata of a call that concerns `session`."""
    return base + ((SESSION_KEY, header_value(session)),)


def check_name(field: str, value: object) -> str:
    """A request string: a str that is valid UTF-8 (no lone surrogates), else ValueError naming
    the field. (gRPC's server refuses a non-UTF-8 string before dynamemd sees it.)"""
    if not isinstance(value, str):
        raise ValueError(f"{field} must be a str, got {value!r}")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{field} is not valid UTF-8: {value!r}") from None
    return value


class Watchdog:
    """Cancels a stream when one expected message takes longer than `timeout` seconds.

    arm() before waiting for a message, disarm() once it came; expired() tells whether a
    cancellation was the watchdog's. One thread per stream; stop() ends it.
    """

    def __init__(self, call: grpc.Call, timeout: float) -> None:
        self._call = call
        self._timeout = timeout
        self._deadline: Optional[float] = None
        self._expired = False
        self._stopped = False
        self._wake = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="dynamem-watchdog", daemon=True)
        self._thread.start()

    def arm(self) -> None:
        # A plain assignment: the watchdog reads it whenever it wakes (at the latest one timeout
        # after the previous deadline), so arming costs no lock or signal on the step's path.
        self._deadline = time.monotonic() + self._timeout

    def disarm(self) -> None:
        self._deadline = None

    def expired(self) -> bool:
        return self._expired

    def stop(self) -> None:
        with self._wake:
            self._stopped = True
            self._wake.notify()

    def _run(self) -> None:
        with self._wake:
            while not self._stopped:
                deadline = self._deadline
                now = time.monotonic()
                if deadline is None:
                    self._wake.wait(self._timeout)
                elif now >= deadline:
                    self._expired = True
                    self._call.cancel()
                    return
                else:
                    self._wake.wait(deadline - now)


def stream_error(error: grpc.RpcError, watchdog: Watchdog, what: str, address: str, timeout: float) -> Error:
    """The Error of a failed stream: DEADLINE_EXCEEDED when the watchdog cancelled it."""
    if watchdog.expired():
        return Error(
            grpc.StatusCode.DEADLINE_EXCEEDED, f"{what}: no answer from {address} within {timeout:g} s"
        )
    return from_rpc_error(error)


def read_file(value: Union[bytes, str, None], field: str) -> Optional[bytes]:
    """PEM contents given as bytes, or read from the path given as str."""
    if value is None or isinstance(value, bytes):
        return value
    try:
        with open(value, "rb") as f:
            return f.read()
    except OSError as e:
        raise ValueError(f"{field}: cannot read {value}: {e.strerror}") from None


def as_float_list(field: str, values: Sequence[float]) -> List[float]:
    """A 1-D sequence of numbers as Python floats (exact doubles), else ValueError naming `field`."""
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be numbers, got {values!r}") from None
    if array.ndim != 1:
        raise ValueError(f"{field} must be 1-D, got shape {array.shape}")
    return array.tolist()
