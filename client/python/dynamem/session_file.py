"""The export file, byte for byte the C++ client's (client/lib/session_file.h), so that files move
between ``dynamem export`` / ``dynamem import`` and ``Client.export_session`` / ``import_session``:

    bytes 0-7    magic b"DYNAMEM\\0"
    bytes 8-11   the format version, unsigned 32-bit little-endian: 2
    then         dynamem.v1.SessionChunk messages, each preceded by its size as a varint
                 (protobuf's length-delimited form) and sealed with its checksum (XXH3-64 of a
                 byte 1 for a header, 2 for transitions, 3 for an agent state part or 4 for
                 clients, then that message serialized or the part's bytes; 0 is taken as 1):
                 first a SessionHeader, then the agent state's parts when the header announces
                 them (agent_state_size), then ClientWatermarkBatches when it announces them
                 (client_count), then TransitionBatches holding header.logged_transitions
                 transitions in all;
    then         the trailer: a byte 0, the number of chunks and the XXH3-64 of their
                 checksums in order (each 8 bytes little-endian), and the end of file.
Version 1 is the same without the checksums and the trailer; it is still read.

SessionFileWriter writes "<path>.tmp", fsyncs it and renames it to `path` on commit, so a failed
export leaves no partial file; SessionFileReader checks the magic, the version, every chunk's
checksum, that the header comes first and only once, that the transitions add up to
header.logged_transitions, and the trailer. Errors are
dynamem.Error naming the file (DATA_LOSS for a damaged or truncated one). One object per file;
not thread-safe.
"""

from __future__ import annotations

import os
import struct
from typing import BinaryIO, Iterator, Optional

import grpc
import xxhash

from dynamem.errors import Error
from dynamem.v1 import dynamem_pb2 as pb

MAGIC = b"DYNAMEM\0"
VERSION = 2
_TRAILER = struct.Struct("<QQ")


def chunk_checksum(chunk: pb.SessionChunk) -> int:
    """The checksum `chunk` should carry (proto/convert/chunk_checksum.h); never 0."""
    kind = chunk.WhichOneof("chunk")
    if kind == "header":
        data = b"\1" + chunk.header.SerializeToString()
    elif kind == "transitions":
        data = b"\2" + chunk.transitions.SerializeToString()
    elif kind == "agent_state_part":
        data = b"\3" + chunk.agent_state_part
    elif kind == "clients":
        data = b"\4" + chunk.clients.SerializeToString()
    else:
        data = b"\0"
    return xxhash.xxh3_64_intdigest(data) or 1


def _data_loss(message: str) -> Error:
    return Error(grpc.StatusCode.DATA_LOSS, message)


def _encode_varint(value: int) -> bytes:
    out = bytearray()
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _read_varint(stream: BinaryIO) -> Optional[int]:
    """The next varint, None at a clean end of file; DATA_LOSS-worthy ValueError when cut."""
    value, shift = 0, 0
    while True:
        byte = stream.read(1)
        if not byte:
            if shift == 0:
                return None
            raise ValueError("the file ends inside a chunk's size")
        value |= (byte[0] & 0x7F) << shift
        if byte[0] < 0x80:
            return value
        shift += 7
        if shift >= 64:
            raise ValueError("a chunk's size is not a varint")


class SessionFileWriter:
    """Writes an export stream to `path` through "<path>.tmp"; use as a context manager, which
    removes the temporary file unless commit() succeeded."""

    def __init__(self, path: str) -> None:
        self._path = os.fspath(path)
        self._temp = self._path + ".tmp"
        try:
            self._out: BinaryIO = open(self._temp, "wb")
        except OSError as e:
            raise Error(
                grpc.StatusCode.PERMISSION_DENIED, f"{self._path}: cannot create {self._temp}: {e.strerror}"
            ) from None
        self._out.write(MAGIC + struct.pack("<I", VERSION))
        self._checksums = bytearray()
        self._has_header = False
        self._expected = 0
        self.transitions = 0
        self._committed = False

    def append(self, chunk: pb.SessionChunk) -> None:
        """Appends a chunk; the first must be the header, the others agent state parts or
        transition batches."""
        is_header = chunk.WhichOneof("chunk") == "header"
        if is_header == self._has_header:
            raise _data_loss(
                f"{self._path}: the export stream "
                + ("sent a second header" if self._has_header else "began without a header")
            )
        if is_header:
            self._has_header = True
            self._expected = chunk.header.logged_transitions
        else:
            self.transitions += len(chunk.transitions.transitions)
        expected = chunk_checksum(chunk)
        if chunk.checksum not in (0, expected):
            raise _data_loss(
                f"{self._path}: the export stream's chunk {len(self._checksums) // 8}: checksum is "
                f"{chunk.checksum:016x}, the chunk's content gives {expected:016x} (damaged)"
            )
        sealed = pb.SessionChunk()
        sealed.CopyFrom(chunk)
        sealed.checksum = expected
        self._checksums += struct.pack("<Q", expected)
        data = sealed.SerializeToString()
        try:
            self._out.write(_encode_varint(len(data)) + data)
        except OSError as e:
            raise _data_loss(f"{self._path}: cannot write {self._temp}: {e.strerror}") from None

    def commit(self) -> None:
        """Checks the transition count against the header, flushes and renames into place."""
        if not self._has_header:
            raise _data_loss(f"{self._path}: the export stream was empty")
        if self.transitions != self._expected:
            raise _data_loss(
                f"{self._path}: the export stream held {self.transitions} transitions, "
                f"its header announced {self._expected}"
            )
        try:
            digest = xxhash.xxh3_64_intdigest(bytes(self._checksums))
            self._out.write(b"\0" + _TRAILER.pack(len(self._checksums) // 8, digest))
            self._out.flush()
            os.fsync(self._out.fileno())
            self._out.close()
        except OSError as e:
            raise _data_loss(f"{self._path}: cannot write {self._temp} (disk full?): {e.strerror}") from None
        try:
            os.replace(self._temp, self._path)
        except OSError as e:
            raise Error(
                grpc.StatusCode.PERMISSION_DENIED,
                f"{self._path}: cannot rename {self._temp} into place: {e.strerror}",
            ) from None
        self._committed = True
        # The rename itself, so that a power loss keeps the file under its name.
        folder = os.open(os.path.dirname(os.path.abspath(self._path)), os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)

    def close(self) -> None:
        """Removes the temporary file unless committed."""
        if self._committed:
            return
        self._out.close()
        try:
            os.remove(self._temp)
        except FileNotFoundError:
            pass

    def __enter__(self) -> "SessionFileWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SessionFileReader:
    """Reads an export file: ``header`` after opening, then ``batches()`` in file order."""

    def __init__(self, path: str) -> None:
        self._path = os.fspath(path)
        try:
            self._in: BinaryIO = open(self._path, "rb")
        except OSError as e:
            raise Error(grpc.StatusCode.NOT_FOUND, f"{self._path}: cannot open: {e.strerror}") from None
        self.transitions = 0
        self._version = 0
        self._checksums = bytearray()
        try:
            self.header: pb.SessionHeader = self._read_header()
        except Error:
            self._in.close()
            raise

    def _read_header(self) -> pb.SessionHeader:
        start = self._in.read(len(MAGIC) + 4)
        if len(start) < len(MAGIC) + 4 or start[: len(MAGIC)] != MAGIC:
            raise _data_loss(f"{self._path}: not a dynamem export file (no DYNAMEM magic at its start)")
        (version,) = struct.unpack("<I", start[len(MAGIC):])
        if version not in (1, VERSION):
            raise _data_loss(
                f"{self._path}: export file version {version}, "
                f"this client reads versions 1 to {VERSION}"
            )
        self._version = version
        try:
            first = self._next_chunk()
        except Error:
            first = None
        if first is None or first.WhichOneof("chunk") != "header":
            raise _data_loss(f"{self._path}: no session header after the magic")
        self._verify(first)
        return first.header

    def _verify(self, chunk: pb.SessionChunk) -> None:
        """A chunk just read: its checksum (version 2), counted for the trailer."""
        if self._version == 1:
            return
        index = len(self._checksums) // 8
        if chunk.checksum == 0:
            raise _data_loss(f"{self._path}: damaged: chunk {index} carries no checksum")
        expected = chunk_checksum(chunk)
        if chunk.checksum != expected:
            raise _data_loss(
                f"{self._path}: damaged: chunk {index}: checksum is {chunk.checksum:016x}, "
                f"the chunk's content gives {expected:016x} (damaged)"
            )
        self._checksums += struct.pack("<Q", chunk.checksum)

    def _read_trailer(self) -> None:
        data = self._in.read(_TRAILER.size)
        if len(data) != _TRAILER.size:
            raise _data_loss(f"{self._path}: truncated in its trailer")
        count, digest = _TRAILER.unpack(data)
        chunks = len(self._checksums) // 8
        if count != chunks or digest != xxhash.xxh3_64_intdigest(bytes(self._checksums)):
            raise _data_loss(
                f"{self._path}: damaged: its trailer announces {count} chunks and a checksum over "
                f"them that the {chunks} chunks read do not give"
            )
        if self._in.read(1):
            raise _data_loss(f"{self._path}: damaged: bytes after its trailer")

    def _next_chunk(self) -> Optional[pb.SessionChunk]:
        try:
            size = _read_varint(self._in)
            if size is None:
                return None
            data = self._in.read(size)
            if len(data) != size:
                raise ValueError("the file ends inside a chunk")
            chunk = pb.SessionChunk()
            chunk.ParseFromString(data)
            return chunk
        except Exception:
            raise _data_loss(
                f"{self._path}: damaged after {self.transitions} transitions "
                "(a chunk does not parse)"
            ) from None

    def batches(self) -> Iterator[pb.SessionChunk]:
        """The chunks after the header (the agent state's parts and the clients when the header
        announces them, then the transitions), each checked; DATA_LOSS naming the file for a
        damaged or truncated one."""
        while True:
            chunk = self._next_chunk()
            trailer = chunk is not None and self._version != 1 and chunk.ByteSize() == 0
            if chunk is None or trailer:
                if self._version != 1 and not trailer:
                    raise _data_loss(
                        f"{self._path}: truncated: it ends after {self.transitions} transitions "
                        "without its trailer"
                    )
                if trailer:
                    self._read_trailer()
                if self.transitions != self.header.logged_transitions:
                    raise _data_loss(
                        f"{self._path}: truncated: {self.transitions} transitions, "
                        f"its header announces {self.header.logged_transitions}"
                    )
                return
            if chunk.WhichOneof("chunk") == "header":
                raise _data_loss(f"{self._path}: a second header after {self.transitions} transitions")
            self._verify(chunk)
            self.transitions += len(chunk.transitions.transitions)
            if self.transitions > self.header.logged_transitions:
                raise _data_loss(
                    f"{self._path}: more transitions than its header announces ({self.header.logged_transitions})"
                )
            yield chunk

    def close(self) -> None:
        self._in.close()

    def __enter__(self) -> "SessionFileReader":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
