"""Reading MCAP recordings: the :class:`Recording` facade.

``Recording`` opens one MCAP file (or a rosbag2 folder holding one) and gives typed values:
the topics with counts and rates, messages converted to our dataclasses, synchronised
:class:`~stereoviz.io.frames.SensorFrame` values, TF and ground truth.

How it reads. With a valid summary (footer, CRC, chunk indexes) it seeks: only the chunks
that overlap the requested time range and topics are read, in log-time order through a small
heap, so memory stays flat in the recording's length. Without one (an unindexed writer, or a
truncated file whose footer never got written) it walks the records front to back, keeping a
bounded re-order window for log-time order. Either way the record parser is its own: a record
whose declared length runs past the end of the file, a chunk that fails to decompress or whose
CRC does not match, an unreadable record — each is *damage*: every complete message before it
is still yielded (a truncated compressed chunk is decompressed as far as its bytes go), then one
:class:`~stereoviz.errors.RecordingWarning` says ``"<file>: damaged at byte N (<reason>);
recovered M messages"``. Never a traceback; :class:`~stereoviz.errors.RecordingError` only for
a file that is missing or is not MCAP at all.

Times: ``messages()`` bounds are log times (the recorder's clock, what the index holds);
``frames()`` bounds and every ``stamp_ns`` are header stamps (the sensors' clock, which in a
simulation may be sim time while log times are wall time).
"""

from __future__ import annotations

import contextlib
import heapq
import io
import os
import struct
import warnings
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, Footer, Schema

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.io import cdr_decode, ros_decode
from stereoviz.io.discovery import TopicMap, discover_topics
from stereoviz.io.frames import (
    DEFAULT_LIDAR_MAX_DT_NS,
    DEFAULT_ODOM_MAX_DT_NS,
    FrameStream,
    SensorFrame,
)
from stereoviz.pipeline.sync import DEFAULT_TOLERANCE_NS
from stereoviz.types import CameraInfo, GroundTruthObject, TopicInfo, Transform

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = (
    0x01,
    0x02,
    0x03,
    0x04,
    0x05,
    0x06,
)
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = (
    0x0B,
    0x0C,
    0x0D,
    0x0E,
    0x0F,
)
_OP_NAMES = {
    0x01: "Header", 0x02: "Footer", 0x03: "Schema", 0x04: "Channel", 0x05: "Message",
    0x06: "Chunk", 0x07: "MessageIndex", 0x08: "ChunkIndex", 0x09: "Attachment",
    0x0A: "AttachmentIndex", 0x0B: "Statistics", 0x0C: "Metadata", 0x0D: "MetadataIndex",
    0x0E: "SummaryOffset", 0x0F: "DataEnd",
}  # fmt: skip
_FOOTER_RECORD = 9 + 20
#: Largest chunk (uncompressed) read: writers close chunks at 1–8 MiB, so only a single huge
#: message makes a big one; more is damage, or a decompression bomb (20 kB of zstd can claim
#: gigabytes), and is not allocated.
_MAX_CHUNK_BYTES = 256 * 2**20
_REORDER_MESSAGES = 256  # linear reads: re-order window for log-time order …
_REORDER_BYTES = 32 * 2**20  # … bounded in messages and bytes
_MAX_NOTES_PER_CHANNEL = 10  # decode failures shown per channel; the rest are counted


def _why(exc: BaseException) -> str:
    return str(exc) or type(exc).__name__


def _op_name(op: int) -> str:
    return _OP_NAMES.get(op, f"opcode 0x{op:02x}")


class RawMessage(NamedTuple):
    """One message record as stored (conformance tests and tools; the pipeline uses typed
    values). ``data`` is the serialised payload."""

    topic: str
    channel_id: int
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    schema_name: str
    message_encoding: str


class _Rec(NamedTuple):
    """A message in reading order: sorts by log time, then file position."""

    log_time: int
    offset: int  # file offset of the message or of its chunk
    position: int  # message number inside its chunk (0 outside chunks)
    channel_id: int
    sequence: int
    publish_time: int
    data: bytes | memoryview


class _Damage(Exception):
    def __init__(self, offset: int, reason: str):
        super().__init__(reason)
        self.offset, self.reason = offset, reason


@dataclass
class _Pass:
    """Book-keeping of one reading pass: messages delivered and damage found."""

    messages: int = 0
    damage: list[_Damage] = field(default_factory=list)


@dataclass
class _Summary:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    metadata_names: list[str] = field(default_factory=list)
    attachment_names: list[str] = field(default_factory=list)


@dataclass
class _ChannelStats:
    count: int = 0
    first: int | None = None
    last: int | None = None

    def add(self, t: int) -> None:
        self.merge(1, t, t)

    def merge(self, count: int, first: int | None, last: int | None) -> None:
        if count <= 0 or first is None or last is None:
            return
        self.count += count
        self.first = first if self.first is None else min(self.first, first)
        self.last = last if self.last is None else max(self.last, last)


@dataclass
class _Catalog:
    stats: dict[int, _ChannelStats] = field(default_factory=dict)
    metadata_names: list[str] = field(default_factory=list)
    attachment_names: list[str] = field(default_factory=list)


def _resolve_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if p.is_dir():
        # A rosbag2 folder: metadata.yaml beside one .mcap file.
        files = sorted(p.glob("*.mcap"))
        if len(files) == 1:
            return files[0]
        if not files:
            raise RecordingError(f"{p}: a folder without .mcap files; expected an MCAP recording")
        names = ", ".join(f.name for f in files[:5])
        raise RecordingError(
            f"{p}: a split bag of {len(files)} .mcap files ({names}); pass one file"
        )
    if not p.exists():
        raise RecordingError(f"{p}: no such file; expected an MCAP recording")
    return p


def _decompress(compression: str, data: bytes, usize: int, partial: bool) -> bytes:
    """Chunk payload → records. ``partial``: the chunk was cut short; return what decodes.
    Never more than ``usize`` (at most ``_MAX_CHUNK_BYTES``) is allocated: a frame declaring
    more, or decoding to more, raises ValueError."""
    if compression == "":
        return data
    limit = min(usize, _MAX_CHUNK_BYTES) if usize > 0 else _MAX_CHUNK_BYTES
    if compression == "zstd":
        import zstandard

        try:
            # zstandard allocates what the frame header declares, whatever max_output_size says
            declared = zstandard.frame_content_size(data)
        except zstandard.ZstdError:
            declared = -1  # no (complete) frame header: the decoder below says what is wrong
        if declared > limit:
            raise ValueError(f"zstd frame declares {declared} bytes, expected at most {limit}")
        if not partial:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=limit)
        # In small pieces, so a bomb overshoots the limit by one piece's output at most.
        dobj, out, total = zstandard.ZstdDecompressor().decompressobj(), [], 0
        for i in range(0, len(data), 1024):
            piece = dobj.decompress(data[i : i + 1024])
            total += len(piece)
            if total > limit:
                raise ValueError(f"zstd data decodes to more than {limit} bytes")
            out.append(piece)
        return b"".join(out)
    if compression == "lz4":
        import lz4.frame

        raw = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=limit + 1)
        if len(raw) > limit:
            raise ValueError(f"lz4 data decodes to more than {limit} bytes")
        return raw
    raise ValueError(f"unsupported chunk compression {compression!r}")


def _parse_record(op: int, body: bytes) -> Any:
    """Schema/Channel/Footer/ChunkIndex record body → mcap record (raises on malformed)."""
    stream = ReadDataStream(io.BytesIO(body))
    cls: dict[int, Any] = {
        OP_SCHEMA: Schema,
        OP_CHANNEL: Channel,
        OP_FOOTER: Footer,
        OP_CHUNK_INDEX: ChunkIndex,
    }
    return cls[op].read(stream)


def _prefixed_string(body: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", body, pos)
    if pos + 4 + n > len(body):
        raise ValueError("string runs past the record")
    return body[pos + 4 : pos + 4 + n].decode("utf-8"), pos + 4 + n


class Recording:
    """One MCAP recording, read-only. Use as a context manager or call :meth:`close`.

    ``overrides`` maps topic roles (``left_image``, ``lidar`` … see
    :data:`~stereoviz.io.discovery.ROLES`) to topics, replacing discovery for those roles.
    Raises RecordingError when the path is missing or not an MCAP file.
    """

    def __init__(
        self, path: str | os.PathLike[str] | BinaryIO, *, overrides: dict[str, str] | None = None
    ):
        self._overrides = dict(overrides or {})
        if hasattr(path, "read") and hasattr(path, "seek"):
            # A seekable binary stream (BytesIO …): read in place, left open on close().
            self._f: BinaryIO = path  # type: ignore[assignment]
            self._owns_file = False
            self.path = Path(str(getattr(path, "name", "<stream>")))
            self._size = self._f.seek(0, io.SEEK_END)
        else:
            self.path = _resolve_path(path)  # type: ignore[arg-type]
            try:
                self._f = open(self.path, "rb")  # noqa: SIM115 (closed by close())
            except OSError as exc:
                raise RecordingError(f"{self.path}: cannot open ({exc.strerror})") from None
            self._owns_file = True
            self._size = os.fstat(self._f.fileno()).st_size
        self._closed = False
        self.bytes_read = 0  # for tests and benchmarks: how much of the file a query touched
        head = self._read(0, min(8, self._size))
        if not head or head != MAGIC[: len(head)]:
            self.close()
            what = "an empty file" if not head else f"starts with {head[:8]!r}"
            raise RecordingError(
                f"{self.path}: not an MCAP file ({what}; expected the magic {MAGIC!r})"
            )
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._damage_notes: list[str] = []
        self._warned: set[tuple[int, str]] = set()
        self._notes: set[str] = set()
        self._decode_failures: dict[str, int] = {}
        self._failed_texts: set[str] = set()
        self._decoders: dict[int, Callable[[bytes | memoryview], Any] | None] = {}
        self._decoder_factory: Any = None
        self._catalog: _Catalog | None = None
        self._topics: list[TopicInfo] | None = None
        self._topic_map: TopicMap | None = None
        self._frames: FrameStream | None = None
        self._rectifier: Any = None  # stereoviz.io.rectified.StereoRectifier, made on first use
        self._summary = self._load_summary()

    # -- lifetime -------------------------------------------------------------------------

    def close(self) -> None:
        self._closed = True
        if self._owns_file:
            self._f.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Recording({str(self.path)!r})"

    # -- low-level reading ----------------------------------------------------------------

    def _read(self, offset: int, n: int) -> bytes:
        if self._closed:
            raise RecordingError(f"{self.path}: the recording is closed")
        self._f.seek(offset)
        # Never ask for more than the file holds: a damaged length (a message index length
        # from a corrupt summary …) would otherwise make read() allocate it up front.
        data = self._f.read(max(0, min(n, self._size - offset)))
        self.bytes_read += len(data)
        return data

    def _register(self, rec: Schema | Channel) -> None:
        if isinstance(rec, Schema):
            self._schemas.setdefault(rec.id, rec)
        else:
            self._channels.setdefault(rec.id, rec)

    def _record_header(self, pos: int) -> tuple[int, int]:
        """(opcode, length) of the record at ``pos``; _Damage when it does not fit the file."""
        if self._size - pos < 9:
            raise _Damage(pos, f"record header cut short ({self._size - pos} of 9 bytes)")
        op, length = struct.unpack("<BQ", self._read(pos, 9))
        avail = self._size - pos - 9
        if length > avail:
            raise _Damage(
                pos,
                f"{_op_name(op)} record truncated: declares {length} bytes, "
                f"the file ends {avail} bytes in",
            )
        return op, length

    def _load_summary(self) -> _Summary | None:
        """The summary section, or None (no footer/summary, or damaged: read linearly)."""
        size = self._size
        if size < 8 + _FOOTER_RECORD + 8 or self._read(size - 8, 8) != MAGIC:
            return None  # no closing magic: unfinished or truncated, the linear read says where
        fpos = size - 8 - _FOOTER_RECORD
        op, length = struct.unpack("<BQ", self._read(fpos, 9))
        if op != OP_FOOTER or length != 20:
            return None
        summary_start, _offsets_start, summary_crc = struct.unpack("<QQI", self._read(fpos + 9, 20))
        if summary_start == 0:
            return None
        if not 8 <= summary_start <= fpos:
            self._note_damage(fpos, f"footer points to a summary at byte {summary_start}")
            return None
        raw = self._read(summary_start, fpos + 9 + 16 - summary_start)
        if summary_crc and zlib.crc32(raw) != summary_crc:
            self._note_damage(summary_start, "summary CRC mismatch")
            return None
        out = _Summary()
        pos, end = 0, fpos - summary_start
        try:
            while pos < end:
                if end - pos < 9:
                    raise ValueError("record header cut short")
                op, length = struct.unpack_from("<BQ", raw, pos)
                body = raw[pos + 9 : pos + 9 + length]
                if len(body) != length or pos + 9 + length > end:
                    raise ValueError(f"{_op_name(op)} record runs past the summary")
                if op in (OP_SCHEMA, OP_CHANNEL):
                    rec = _parse_record(op, body)
                    (out.schemas if op == OP_SCHEMA else out.channels)[rec.id] = rec
                elif op == OP_CHUNK_INDEX:
                    ci = _parse_record(op, body)
                    if ci.chunk_start_offset + ci.chunk_length > summary_start:
                        raise ValueError(f"chunk index points past the data section ({ci})")
                    out.chunk_indexes.append(ci)
                elif op == OP_METADATA_INDEX:
                    out.metadata_names.append(_prefixed_string(body, 16)[0])
                elif op == OP_ATTACHMENT_INDEX:
                    out.attachment_names.append(_prefixed_string(body, 40)[0])
                pos += 9 + length
        except Exception as exc:  # mcap's record readers raise assorted types
            self._note_damage(summary_start + pos, f"unreadable summary ({_why(exc)})")
            return None
        for s in out.schemas.values():
            self._register(s)
        for c in out.channels.values():
            self._register(c)
        return out

    @property
    def has_index(self) -> bool:
        """True when the file has a usable summary with chunk indexes (seeking reads)."""
        return self._summary is not None and bool(self._summary.chunk_indexes)

    @property
    def damage(self) -> list[str]:
        """Human-readable notes of the damage found so far (``"damaged at byte N (…)"``)."""
        return list(self._damage_notes)

    def _note_damage(self, offset: int, reason: str, recovered: int | None = None) -> None:
        note = f"damaged at byte {offset} ({reason})"
        if note not in self._damage_notes:
            self._damage_notes.append(note)
        key = (offset, reason)
        if key in self._warned:
            return
        self._warned.add(key)
        tail = "" if recovered is None else f"; recovered {recovered} messages"
        warnings.warn(f"{self.path}: {note}{tail}", RecordingWarning, stacklevel=4)

    def _note(self, text: str) -> None:
        """One RecordingWarning per distinct note (skipped channels …)."""
        if text not in self._notes:
            self._notes.add(text)
            warnings.warn(f"{self.path}: {text}", RecordingWarning, stacklevel=4)

    # -- chunks ---------------------------------------------------------------------------

    def _chunk_records(
        self,
        pos: int,
        length: int,
        want: Callable[[int], bool] | None,
        start: int | None,
        end: int | None,
        state: _Pass,
        truncated: bool = False,
    ) -> list[_Rec]:
        """Messages of the chunk record at ``pos`` (registering its schemas and channels).
        ``truncated``: the record runs past the file end; recover what its bytes hold."""
        avail = min(length, self._size - pos - 9)
        head = self._read(pos + 9, min(avail, 32 + 256 + 8))
        if len(head) < 32 + 8:
            if truncated:
                return []
            raise _Damage(pos, f"Chunk record of {length} bytes is too short for its header")
        t0, t1, usize, ucrc, clen = struct.unpack_from("<QQQII", head, 0)
        if clen > 255 or 32 + clen + 8 > len(head):
            if truncated:
                return []
            raise _Damage(pos, f"Chunk record header is malformed (compression name {clen} bytes)")
        compression = head[32 : 32 + clen].decode("utf-8", "replace")
        (dlen,) = struct.unpack_from("<Q", head, 32 + clen)
        data_pos = pos + 9 + 32 + clen + 8
        if not truncated and dlen > length - (32 + clen + 8):
            raise _Damage(pos, f"Chunk record sizes are inconsistent (data {dlen}, raw {usize})")
        if not truncated and usize > _MAX_CHUNK_BYTES:
            raise _Damage(
                pos, f"Chunk declares {usize} bytes uncompressed, over the {_MAX_CHUNK_BYTES} cap"
            )
        if start is not None and t1 < start or end is not None and t0 >= end:
            return []  # outside the requested time range: not even decompressed
        data = self._read(data_pos, min(dlen, max(0, self._size - data_pos)))
        partial = truncated or len(data) < dlen
        try:
            raw = _decompress(compression, data, usize, partial)
        except Exception as exc:  # zstd/lz4 raise their own types
            if partial:
                return []
            raise _Damage(pos, f"Chunk does not decompress ({compression}: {exc})") from None
        if not partial:
            if len(raw) != usize:
                raise _Damage(pos, f"Chunk decompressed to {len(raw)} bytes, expected {usize}")
            if ucrc and zlib.crc32(raw) != ucrc:
                raise _Damage(pos, "Chunk CRC mismatch")
        return self._inner_records(raw, pos, want, start, end, state, partial)

    def _inner_records(
        self,
        raw: bytes,
        pos: int,
        want: Callable[[int], bool] | None,
        start: int | None,
        end: int | None,
        state: _Pass,
        partial: bool,
    ) -> list[_Rec]:
        """The records inside a chunk's payload. Damage inside stops the walk: the messages
        before it are kept (a ``partial`` payload simply ends early)."""
        out: list[_Rec] = []
        view = memoryview(raw)
        i, k, n = 0, 0, len(raw)

        def damaged(reason: str) -> list[_Rec]:
            if not partial:
                state.damage.append(_Damage(pos, f"{reason} (chunk offset {i})"))
            return out

        while i < n:
            if n - i < 9:
                return damaged("Chunk ends inside a record header")
            op, length = struct.unpack_from("<BQ", raw, i)
            if op == 0:  # not a valid opcode (MCAP spec): zeroed or garbage bytes
                return damaged("invalid opcode 0x00 in chunk")
            if length > n - i - 9:
                return damaged(f"{_op_name(op)} record overruns its chunk")
            b0 = i + 9
            if op == OP_MESSAGE:
                if length < 22:
                    return damaged(f"Message record of {length} bytes")
                cid, seq, log, pub = struct.unpack_from("<HIQQ", raw, b0)
                if (
                    (want is None or want(cid))
                    and (start is None or log >= start)
                    and (end is None or log < end)
                ):
                    out.append(_Rec(log, pos, k, cid, seq, pub, view[b0 + 22 : b0 + length]))
                k += 1
            elif op in (OP_SCHEMA, OP_CHANNEL):
                try:
                    self._register(_parse_record(op, bytes(raw[b0 : b0 + length])))
                except Exception as exc:  # mcap's record readers raise assorted types
                    return damaged(f"unreadable {_op_name(op)} record in chunk ({_why(exc)})")
            i = b0 + length
        return out

    # -- message passes -------------------------------------------------------------------

    def _linear(
        self,
        want: Callable[[int], bool] | None,
        start: int | None,
        end: int | None,
        state: _Pass,
        catalog: _Catalog | None = None,
    ) -> Iterator[_Rec]:
        """Every record front to back, in file order; stops at damage (noted in ``state``)."""
        pos, size = 8, self._size
        if size < 8:
            state.damage.append(_Damage(size, "the file ends inside the MCAP magic"))
            return
        in_summary = False  # past DataEnd: only repeats and indexes, checked for framing only
        while True:
            if pos == size:
                state.damage.append(_Damage(pos, "the file ends without a footer"))
                return
            try:
                op, length = self._record_header(pos)
            except _Damage as d:
                if self._size - pos >= 9:
                    op = self._read(pos, 1)[0]
                    if op == OP_CHUNK:
                        yield from self._chunk_records(
                            pos, 1 << 62, want, start, end, state, truncated=True
                        )
                state.damage.append(d)
                return
            if op == 0:  # not a valid opcode (MCAP spec): zeroed or garbage bytes; no framing
                state.damage.append(_Damage(pos, "invalid opcode 0x00"))
                return
            body_pos = pos + 9
            try:
                if op == OP_FOOTER:
                    if self._read(body_pos + length, 8) != MAGIC:
                        state.damage.append(
                            _Damage(body_pos + length, "the closing magic is missing")
                        )
                    return
                if op == OP_DATA_END:
                    in_summary = True
                elif in_summary:
                    pass
                elif op == OP_CHUNK:
                    yield from self._chunk_records(pos, length, want, start, end, state)
                elif op == OP_MESSAGE:
                    if length < 22:
                        raise _Damage(pos, f"Message record of {length} bytes")
                    body = self._read(body_pos, length)
                    cid, seq, log, pub = struct.unpack_from("<HIQQ", body, 0)
                    if (
                        (want is None or want(cid))
                        and (start is None or log >= start)
                        and (end is None or log < end)
                    ):
                        yield _Rec(log, pos, 0, cid, seq, pub, body[22:])
                elif op in (OP_SCHEMA, OP_CHANNEL):
                    try:
                        self._register(_parse_record(op, self._read(body_pos, length)))
                    except Exception as exc:
                        raise _Damage(
                            pos, f"unreadable {_op_name(op)} record ({_why(exc)})"
                        ) from None
                elif catalog is not None and op in (OP_METADATA, OP_ATTACHMENT):
                    body = self._read(body_pos, min(length, 4096))
                    try:
                        name = _prefixed_string(body, 0 if op == OP_METADATA else 16)[0]
                    except (ValueError, struct.error, UnicodeDecodeError) as exc:
                        raise _Damage(
                            pos, f"unreadable {_op_name(op)} record ({_why(exc)})"
                        ) from None
                    names = (
                        catalog.metadata_names if op == OP_METADATA else catalog.attachment_names
                    )
                    names.append(name)
            except _Damage as d:
                # The record's own framing held: note the damage and go on with the next one.
                state.damage.append(d)
            pos = body_pos + length

    def _indexed(
        self,
        want: Callable[[int], bool] | None,
        start: int | None,
        end: int | None,
        state: _Pass,
        log_time_order: bool,
    ) -> Iterator[_Rec]:
        """Messages of the chunks the summary says overlap the query, via a heap."""
        assert self._summary is not None
        chunks = []
        for ci in self._summary.chunk_indexes:
            if start is not None and ci.message_end_time < start:
                continue
            if end is not None and ci.message_start_time >= end:
                continue
            ids = ci.message_index_offsets
            if (
                want is not None
                and ids
                and all(cid in self._channels and not want(cid) for cid in ids)
            ):
                continue
            chunks.append(ci)
        if not log_time_order:
            for ci in sorted(chunks, key=lambda c: c.chunk_start_offset):
                yield from self._load_chunk(ci, want, start, end, state)
            return
        heap: list[Any] = [(c.message_start_time, c.chunk_start_offset, -1, c) for c in chunks]
        heapq.heapify(heap)
        while heap:
            item = heapq.heappop(heap)
            if item[2] == -1:
                for rec in self._load_chunk(item[3], want, start, end, state):
                    heapq.heappush(heap, rec)
            else:
                yield item

    def _load_chunk(
        self,
        ci: ChunkIndex,
        want: Callable[[int], bool] | None,
        start: int | None,
        end: int | None,
        state: _Pass,
    ) -> list[_Rec]:
        pos = ci.chunk_start_offset
        try:
            op, length = self._record_header(pos)
            if op != OP_CHUNK:
                raise _Damage(pos, f"chunk index points at a {_op_name(op)} record")
            return self._chunk_records(pos, length, want, start, end, state)
        except _Damage as d:
            state.damage.append(d)
            return []

    def _records(
        self,
        want: Callable[[int], bool] | None,
        start: int | None,
        end: int | None,
        *,
        log_time_order: bool = True,
    ) -> Iterator[_Rec]:
        """One pass over the matching messages; damage found is warned about at its end."""
        state = _Pass()
        try:
            if self.has_index:
                it = self._indexed(want, start, end, state, log_time_order)
            else:
                it = self._linear(want, start, end, state)
                if log_time_order:
                    it = self._reordered(it)
            for rec in it:
                state.messages += 1
                yield rec
        finally:
            for d in state.damage:
                self._note_damage(d.offset, d.reason, state.messages)

    def _reordered(self, it: Iterator[_Rec]) -> Iterator[_Rec]:
        """Log-time order through a bounded window (files without an index are nearly in
        order already; a message later than the window is yielded late, with a note)."""
        heap: list[_Rec] = []
        held_bytes, last = 0, None
        for rec in it:
            heapq.heappush(heap, rec)
            held_bytes += len(rec.data)
            while len(heap) > _REORDER_MESSAGES or held_bytes > _REORDER_BYTES:
                out = heapq.heappop(heap)
                held_bytes -= len(out.data)
                if last is not None and out.log_time < last:
                    self._note("messages are out of log-time order beyond the re-order window")
                last = out.log_time if last is None else max(last, out.log_time)
                yield out
        while heap:
            yield heapq.heappop(heap)

    # -- catalog: topics, counts, time span -----------------------------------------------

    def _build_catalog(self) -> _Catalog:
        if self._catalog is not None:
            return self._catalog
        cat = self._catalog_from_index()
        if cat is None:
            cat = _Catalog()
            state = _Pass()
            for rec in self._linear(None, None, None, state, catalog=cat):
                cat.stats.setdefault(rec.channel_id, _ChannelStats()).add(rec.log_time)
                state.messages += 1
            for d in state.damage:
                self._note_damage(d.offset, d.reason, state.messages)
        self._catalog = cat
        return cat

    def _catalog_from_index(self) -> _Catalog | None:
        """Counts and time spans from the message indexes, without reading any chunk."""
        s = self._summary
        if s is None or not s.chunk_indexes:
            return None
        cat = _Catalog(
            metadata_names=list(s.metadata_names), attachment_names=list(s.attachment_names)
        )
        for ci in s.chunk_indexes:
            if not ci.message_index_offsets:
                return None  # no message index: counts need the chunks themselves
            pos = ci.chunk_start_offset + ci.chunk_length
            raw = self._read(pos, ci.message_index_length)
            i = 0
            try:
                while i < len(raw):
                    op, length = struct.unpack_from("<BQ", raw, i)
                    if op == OP_MESSAGE_INDEX:
                        cid, nbytes = struct.unpack_from("<HI", raw, i + 9)
                        if nbytes % 16 or nbytes > length - 6:
                            return None
                        if nbytes:
                            # (timestamp, offset) pairs: every other uint64 is a log time
                            times = struct.unpack_from(f"<{nbytes // 8}Q", raw, i + 15)[0::2]
                            st = cat.stats.setdefault(cid, _ChannelStats())
                            st.merge(len(times), min(times), max(times))
                    i += 9 + length
            except struct.error:
                return None
        if any(cid not in self._channels for cid in cat.stats):
            return None  # channels defined only inside chunks: read linearly
        return cat

    @property
    def topics(self) -> list[TopicInfo]:
        """Every topic with its schema, encoding, message count and mean rate (Hz, from log
        times; None with fewer than two messages), sorted by name."""
        if self._topics is None:
            cat = self._build_catalog()
            merged: dict[str, tuple[str, str, _ChannelStats]] = {}
            for cid, ch in sorted(self._channels.items()):
                schema = self._schemas.get(ch.schema_id)
                entry = merged.setdefault(
                    ch.topic,
                    (schema.name if schema else "", ch.message_encoding, _ChannelStats()),
                )
                st = cat.stats.get(cid)
                if st is not None:
                    entry[2].merge(st.count, st.first, st.last)
            out = []
            for topic, (schema_name, enc, st) in sorted(merged.items()):
                rate = None
                if st.count >= 2 and st.first is not None and st.last is not None:
                    if st.last > st.first:
                        rate = (st.count - 1) * 1e9 / (st.last - st.first)
                out.append(TopicInfo(topic, schema_name, enc, st.count, rate))
            self._topics = out
        return list(self._topics)

    @property
    def start_ns(self) -> int:
        """Log time of the first message (0 for a recording without messages)."""
        firsts = [s.first for s in self._build_catalog().stats.values() if s.first is not None]
        return min(firsts) if firsts else 0

    @property
    def end_ns(self) -> int:
        """Log time of the last message (0 for a recording without messages)."""
        lasts = [s.last for s in self._build_catalog().stats.values() if s.last is not None]
        return max(lasts) if lasts else 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def message_count(self) -> int:
        return sum(s.count for s in self._build_catalog().stats.values())

    @property
    def metadata_names(self) -> list[str]:
        """Names of the Metadata records (rosbag2 writes ``rosbag2``)."""
        return list(self._build_catalog().metadata_names)

    @property
    def attachment_names(self) -> list[str]:
        return list(self._build_catalog().attachment_names)

    @property
    def topic_map(self) -> TopicMap:
        """Which topic plays which role (discovery, then ``overrides``)."""
        if self._topic_map is None:
            self._topic_map = discover_topics(self.topics, self._overrides, source=str(self.path))
        return self._topic_map

    # -- raw and decoded messages ---------------------------------------------------------

    def _want_topics(self, topics: Sequence[str] | None) -> Callable[[int], bool] | None:
        if topics is None:
            return None
        names = {topics} if isinstance(topics, str) else set(topics)
        cache: dict[int, bool] = {}

        def want(cid: int) -> bool:
            hit = cache.get(cid)
            if hit is None:
                ch = self._channels.get(cid)
                if ch is None:
                    return False  # not defined yet; ask again once it is
                hit = cache[cid] = ch.topic in names
            return hit

        return want

    def raw_messages(
        self,
        topics: Sequence[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        log_time_order: bool = True,
    ) -> Iterator[RawMessage]:
        """Message records as stored, for ``start_ns <= log time < end_ns``; in log-time order
        (ties in file order) or, with ``log_time_order=False``, in file order."""
        for rec in self._records(
            self._want_topics(topics), start_ns, end_ns, log_time_order=log_time_order
        ):
            ch = self._channels.get(rec.channel_id)
            if ch is None:
                self._note(
                    f"message at byte {rec.offset} refers to undefined channel {rec.channel_id}"
                )
                continue
            schema = self._schemas.get(ch.schema_id)
            yield RawMessage(
                ch.topic,
                rec.channel_id,
                rec.sequence,
                rec.log_time,
                rec.publish_time,
                bytes(rec.data),
                schema.name if schema is not None else "",
                ch.message_encoding,
            )

    def _foreign(self, ch: Channel) -> str | None:
        """Why a channel is not ROS 2 CDR with a ros2msg schema, or None when it is."""
        schema = self._schemas.get(ch.schema_id)
        if ch.message_encoding == "cdr" and schema is not None and schema.encoding == "ros2msg":
            return None
        enc = f"{schema.encoding or 'no'} schema" if schema is not None else "no schema"
        return f"{ch.message_encoding or 'unknown'} messages with {enc}, not ROS 2 CDR"

    def channel_schema(self, channel_id: int) -> tuple[str, str, bytes, str]:
        """(schema name, schema encoding, schema data, message encoding) of a channel, to copy
        its messages into another recording unchanged (``stereoviz process``)."""
        ch = self._channels.get(channel_id)
        if ch is None:
            raise RecordingError(f"{self.path}: no channel with id {channel_id}")
        schema = self._schemas.get(ch.schema_id)
        if schema is None:
            return "", "", b"", ch.message_encoding
        return schema.name, schema.encoding, bytes(schema.data), ch.message_encoding

    @property
    def skipped_topics(self) -> dict[str, str]:
        """Topics in other encodings (protobuf, json, ros1 …) → why; the pipeline skips them."""
        self._build_catalog()
        out = {}
        for ch in self._channels.values():
            why = self._foreign(ch)
            if why is not None:
                out[ch.topic] = why
        return dict(sorted(out.items()))

    def _decoder(self, cid: int) -> Callable[[bytes | memoryview], Any] | None:
        """The CDR decoder of a channel, or None (skipped, with one note per channel)."""
        if cid in self._decoders:
            return self._decoders[cid]
        ch = self._channels[cid]
        schema = self._schemas.get(ch.schema_id)
        decoder: Callable[[bytes | memoryview], Any] | None = None
        foreign = self._foreign(ch)
        if foreign is not None or schema is None:
            self._note(f"skipping {ch.topic}: {foreign}")
        elif not ros_decode.is_supported(schema.name):
            self._note(f"skipping {ch.topic}: stereoviz does not use {schema.name}")
        else:
            try:
                # Compiled from the channel's own schema text (decodes a memoryview as it is).
                decoder = cdr_decode.compile_decoder(schema.name, schema.data)
            except Exception:  # declined (wstring, does not parse …): mcap_ros2 decides
                decoder = self._mcap_ros2_decoder(ch, schema)
        self._decoders[cid] = decoder
        return decoder

    def _mcap_ros2_decoder(
        self, ch: Channel, schema: Schema
    ) -> Callable[[bytes | memoryview], Any] | None:
        """mcap_ros2's decoder of a channel (fallback of :mod:`~stereoviz.io.cdr_decode`),
        taking any buffer, or None with a note."""
        if self._decoder_factory is None:
            from mcap_ros2.decoder import DecoderFactory

            self._decoder_factory = DecoderFactory()
        try:
            # The vendored ros2msg parser also prints its complaint to stderr; the warning
            # below says it once, in our words.
            with contextlib.redirect_stderr(io.StringIO()):
                slow = self._decoder_factory.decoder_for(ch.message_encoding, schema)
        except Exception as exc:  # the ros2msg parser raises assorted types
            self._note(f"skipping {ch.topic}: its {schema.name} schema does not parse ({exc})")
            return None
        return None if slow is None else lambda data: slow(bytes(data))

    def _fail(self, topic: str, text: str) -> None:
        if text in self._failed_texts:
            return  # the same message again, in a later pass
        self._failed_texts.add(text)
        n = self._decode_failures.get(topic, 0) + 1
        self._decode_failures[topic] = n
        if n <= _MAX_NOTES_PER_CHANNEL:
            more = ""
            if n == _MAX_NOTES_PER_CHANNEL:
                more = " (further failures on this topic are counted, not shown)"
            warnings.warn(f"{self.path}: {text}{more}", RecordingWarning, stacklevel=4)

    @property
    def decode_failures(self) -> dict[str, int]:
        """Topic → number of messages that failed to decode or convert so far."""
        return dict(self._decode_failures)

    def _decoded(
        self, topics: Sequence[str] | None, start: int | None, end: int | None
    ) -> Iterator[tuple[Channel, Schema, _Rec, Any]]:
        """(channel, schema, record, ROS message) for decodable channels; failures warned."""
        base = self._want_topics(topics)

        def want(cid: int) -> bool:
            if base is not None and not base(cid):
                return False
            return cid in self._channels and self._decoder(cid) is not None

        for rec in self._records(want, start, end):
            decoder = self._decoders[rec.channel_id]
            ch = self._channels[rec.channel_id]
            assert decoder is not None
            try:
                msg = decoder(rec.data)
            except Exception as exc:  # CDR underflow, bad UTF-8 …: the message is damaged
                reason = f"{type(exc).__name__}: {exc}"
                self._fail(
                    ch.topic,
                    f"{ch.topic} at log time {rec.log_time}: CDR does not decode ({reason})",
                )
                continue
            yield ch, self._schemas[ch.schema_id], rec, msg

    def _convert(self, ch: Channel, schema: Schema, log_time: int, msg: Any) -> object:
        static = ch.topic.endswith("tf_static") or ch.topic == self._overrides.get("tf_static")
        return ros_decode.convert(
            schema.name,
            msg,
            topic=ch.topic,
            log_time_ns=log_time,
            static_tf=static,
            note=self._note,
        )

    def messages(
        self,
        topics: Sequence[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, object]]:
        """``(topic, log_time_ns, value)`` in log-time order for ``start_ns <= log time <
        end_ns``. Values are our dataclasses (``ImageFrame``, ``CameraInfo``, ``LaserScan``,
        ``PointCloud``, ``Odometry``, ``list[Transform]``, ``list[GroundTruthObject]``,
        ``list[BoxAnnotation]``). Channels in other encodings or of other types are skipped
        with one RecordingWarning each; a message that fails to decode gives a
        RecordingWarning naming topic, time and reason, and reading goes on."""
        for ch, schema, rec, msg in self._decoded(topics, start_ns, end_ns):
            try:
                value = self._convert(ch, schema, rec.log_time, msg)
            except RecordingError as exc:
                self._fail(ch.topic, str(exc))
                continue
            yield ch.topic, rec.log_time, value

    # -- frames ---------------------------------------------------------------------------

    def _frame_stream(self) -> FrameStream:
        """The frame machinery of this recording (raises RecordingError without a stereo pair)."""
        tm = self.topic_map
        tm.require_stereo()
        if self._frames is None:

            def decoded(
                topics: list[str], start: int | None
            ) -> Iterator[tuple[str, str, int, Any]]:
                for ch, schema, rec, msg in self._decoded(topics, start, None):
                    yield ch.topic, schema.name, rec.log_time, msg

            def raw(topics: list[str]) -> Iterator[tuple[str, int, bytes]]:
                for m in self.raw_messages(topics):
                    yield m.topic, m.log_time_ns, m.data

            def first_info(topic: str) -> CameraInfo | None:
                return next(
                    (v for _, _, v in self.messages([topic]) if isinstance(v, CameraInfo)), None
                )

            self._frames = FrameStream(
                tm,
                decoded=decoded,
                raw=raw,
                first_info=first_info,
                warn=self._fail,
                span=(self.start_ns, self.end_ns),
                note=self._note,
            )
        return self._frames

    def first_camera_info(self, side: str) -> CameraInfo | None:
        """The first CameraInfo of the ``"left"`` or ``"right"`` camera (None if it has none;
        RecordingError without a stereo pair). Cached; reads one message via the index."""
        if side not in ("left", "right"):
            raise ValueError(f"side: expected 'left' or 'right', got {side!r}")
        return self._frame_stream().camera_info(side)

    def frames(
        self,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        tolerance_ns: int | None = None,
        lidar_max_dt_ns: int = DEFAULT_LIDAR_MAX_DT_NS,
        odom_max_dt_ns: int = DEFAULT_ODOM_MAX_DT_NS,
        rectify: bool = True,
    ) -> Iterator[SensorFrame]:
        """Synchronised frames with ``start_ns <= stamp < end_ns`` (header stamps), in order.

        Left/right pairs by header stamp within ``tolerance_ns`` (default 15 ms); the nearest
        LiDAR scan/cloud, odometry and ground-truth boxes by header stamp; CameraInfo is the
        latest seen per side. Streaming: a few frames of look-ahead, nothing more is held.
        Seeking to ``start_ns`` reads from shortly before it, not from the start. A missing
        stereo pair raises RecordingError (at the call) listing the image topics present.
        ``rectify``: raw image topics (CameraInfo with distortion or ``R`` ≠ I) come rectified,
        with CameraInfo ``D = 0, R = I, K = P[:, :3]`` (:mod:`stereoviz.io.rectified`; a
        calibration that cannot be used raises RecordingError at the call); False: as recorded.
        """
        tol = DEFAULT_TOLERANCE_NS if tolerance_ns is None else int(tolerance_ns)
        frames = self._frame_stream().frames(start_ns, end_ns, tol, lidar_max_dt_ns, odom_max_dt_ns)
        if not rectify:
            return frames
        if self._rectifier is None:
            from stereoviz.io.rectified import StereoRectifier

            self._rectifier = StereoRectifier.for_recording(self)
        first = (self.first_camera_info("left"), self.first_camera_info("right"))
        return self._rectifier.frames(frames, first)

    def frame_stamps(self, *, tolerance_ns: int | None = None) -> list[int]:
        """Header stamps (ns) of every stereo pair, sorted: one light pass over the two image
        topics (header stamps read from the raw bytes; no image is decoded)."""
        tol = DEFAULT_TOLERANCE_NS if tolerance_ns is None else int(tolerance_ns)
        return self._frame_stream().frame_stamps(tol)

    @property
    def sync_report(self) -> dict[str, int]:
        """Stereo pairing counts: ``paired``, ``unpaired_left``, ``unpaired_right``,
        ``dropped`` (paired but unusable: undecodable image, no CameraInfo), ``frames``,
        ``without_lidar``/``without_odom``, ``tolerance_ns``, ``max_abs_dt_ns``. From the
        last :meth:`frames` pass over the whole recording, else a light pass over the images."""
        return self._frame_stream().report()

    # -- TF and ground truth --------------------------------------------------------------

    def transforms(self) -> list[Transform]:
        """Every transform of ``/tf_static`` and ``/tf`` (static ones flagged), log-time order."""
        tm = self.topic_map
        topics = [t for t in (tm.tf_static, tm.tf) if t]
        out: list[Transform] = []
        for topic, _, value in self.messages(topics):
            if isinstance(value, list):
                static = topic == tm.tf_static
                out.extend(t if t.static == static else replace(t, static=static) for t in value)
        return out

    def tf_buffer(self) -> Any:
        """A :class:`stereoviz.pipeline.transforms.TfBuffer` holding :meth:`transforms`.
        A transform the buffer rejects (a link that would close a loop, a NaN/inf value, a
        zero quaternion) is skipped; one RecordingWarning per link says how many and why."""
        from stereoviz.pipeline.transforms import TfBuffer, TransformError

        buf = TfBuffer()
        skipped: dict[tuple[str, str, type], tuple[int, str]] = {}
        for t in self.transforms():
            try:
                buf.add(t)
            except TransformError as exc:
                key = (t.parent, t.child, type(exc))
                n, first = skipped.get(key, (0, str(exc)))
                skipped[key] = (n + 1, first)
        for (parent, child, _), (n, first) in skipped.items():
            more = "" if n == 1 else f"skipped {n} transforms {parent} -> {child}; the first: "
            self._note(f"TF: {more}{first}")
        return buf

    def ground_truth(self) -> list[GroundTruthObject]:
        """The latest ``/ground_truth/objects`` (simulator recordings), [] when there is none."""
        topic = self.topic_map.gt_objects
        if topic is None:
            return []
        last: list[GroundTruthObject] = []
        for _, _, value in self.messages([topic]):
            if isinstance(value, list):
                last = value
        return last
