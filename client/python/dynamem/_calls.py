"""Internal helpers shared by Client and ControlLoop: call metadata, request strings, and a
stream reader that gives each message its own deadline."""

from __future__ import annotations

import threading
import time
from typing import List, Optional, Sequence, Tuple, Union

import grpc
import numpy as np

from dynamem.errors import Error, from_rpc_error

Metadata = Tuple[Tuple[str, str], ...]

SESSION_KEY = "dynamem-session"


def session_metadata(base: Metadata, session: str) -> Metadata:
    """The call metadata of a call that concerns `session`. A session name is printable ASCII
    without spaces, which a header carries as it is; a name that is not goes without the header
    (the daemon refuses the name itself, naming the field)."""
    if session and all("!" <= c <= "~" for c in session):
        return base + ((SESSION_KEY, session),)
    return base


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
    """Cancels a call when the deadline that arm() sets passes: each message of a stream gets
    `timeout` seconds of its own. arm() is a plain assignment, which the watchdog's thread reads
    whenever it wakes (at the latest one timeout after the previous deadline), so a message
    costs no lock or signal. attach() gives it the call (which may be created after the request
    iterator that arms it); stop() ends its thread.
    """

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._call: Optional[grpc.Call] = None
        self._attached = threading.Event()
        self._deadline: Optional[float] = None
        self._expired = False
        self._stopped = False
        self._wake = threading.Condition()

    def attach(self, call: grpc.Call) -> None:
        self._call = call
        self._attached.set()
        threading.Thread(target=self._watch, name="dynamem-watchdog", daemon=True).start()

    def arm(self) -> None:
        self._deadline = time.monotonic() + self.timeout

    def disarm(self) -> None:
        self._deadline = None

    def expired(self) -> bool:
        """Whether the watchdog cancelled the call."""
        return self._expired

    def cancel(self) -> None:
        """Cancels the call (once attached) and stops the watchdog."""
        self._attached.wait()
        self.stop()
        self._call.cancel()

    def stop(self) -> None:
        with self._wake:
            self._stopped = True
            self._wake.notify()

    def _watch(self) -> None:
        with self._wake:
            while not self._stopped:
                deadline = self._deadline
                now = time.monotonic()
                if deadline is None:
                    self._wake.wait(self.timeout)
                elif now >= deadline:
                    self._expired = True
                    self._call.cancel()
                    return
                else:
                    self._wake.wait(deadline - now)


def deadline_error(what: str, address: str, timeout: float) -> Error:
    return Error(grpc.StatusCode.DEADLINE_EXCEEDED, f"{what}: no answer from {address} within {timeout:g} s")


class TimedStream:
    """Reads a stream's messages, each within `timeout` seconds (a Watchdog): next() raises
    DEADLINE_EXCEEDED naming `what` and the address when one takes longer. One reader thread;
    stop() ends the watchdog and cancels the call."""

    def __init__(self, call: grpc.Call, timeout: float, what: str, address: str) -> None:
        self._call = call
        self._what = what
        self._address = address
        self._watchdog = Watchdog(timeout)
        self._watchdog.attach(call)

    def next(self) -> Optional[object]:
        """The next message; None when the stream ended OK. dynamem.Error when it failed."""
        self._watchdog.arm()
        try:
            return next(self._call)
        except StopIteration:
            return None
        except grpc.RpcError as e:
            if self._watchdog.expired():
                raise deadline_error(self._what, self._address, self._watchdog.timeout) from None
            raise from_rpc_error(e) from None
        finally:
            self._watchdog.disarm()

    def stop(self) -> None:
        self._watchdog.cancel()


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
