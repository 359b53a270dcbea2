"""Seeded mutations of real MCAP recordings: the byte-level and message-level damage a file can
suffer on disk, in transit or from a buggy writer.

A :class:`Source` is one pristine recording (its bytes, its top-level record layout and its
messages). :func:`variants` draws ``n`` :class:`Variant` values from a list of sources with a
``random.Random(seed)``: the same seed gives the same variants, byte for byte. Kinds:

byte level (the file as stored)
    ``truncate`` (a cut at a random offset, a record boundary ± a few bytes, inside the magic,
    a chunk header or the summary), ``flip_header`` (opcode or length byte of a record header),
    ``flip_payload`` (bytes inside a chunk's compressed data or a message body), ``flip_crc``
    (chunk CRC, DataEnd CRC, summary CRC), ``wrong_length`` (a record length off by a little),
    ``huge_length`` (a record, chunk or inner length near 2**63), ``wrong_compression`` (the
    chunk's compression name replaced, e.g. zstd data labelled lz4 or unknown), ``no_summary``
    (footer zeroed, summary cut off, footer missing, footer pointing anywhere), ``flip_summary``
    (bytes of chunk indexes and statistics), ``splice`` (a record duplicated, dropped or moved),
    ``noise`` (random bytes, zero runs), ``bomb`` (a chunk that decompresses to 600 MiB).

message level (re-written with the mcap library's writer)
    ``duplicate`` (messages written twice), ``reorder`` (file order not log-time order, log times
    going backwards), ``payload`` (a message whose bytes do not match its schema: another
    channel's payload, cut short, random, empty, a foreign CDR header, junk appended),
    ``schema`` (schema text of another type or garbage, a foreign schema or message encoding,
    an unknown type name, a channel naming a schema that does not exist), ``poke`` (aligned
    words of a payload overwritten with NaN, ±inf, huge or zero values and lengths: NaN poses,
    zero focal lengths, enormous sequence counts).

The helpers here import only the standard library, numpy and mcap, so the benchmark script
(``benchmarks/fuzz_recordings.py``) shares them with ``tests/robustness/test_mutations.py``.
"""

from __future__ import annotations

import functools
import io
import random
import struct
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_DATA_END = 7, 8, 15


class Span(NamedTuple):
    """One top-level record: header at ``offset``, body at ``offset + 9``, ``length`` bytes."""

    offset: int
    op: int
    length: int

    @property
    def body(self) -> int:
        return self.offset + 9

    @property
    def end(self) -> int:
        return self.offset + 9 + self.length


class Msg(NamedTuple):
    """One message of a source, as stored."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


@dataclass(frozen=True)
class Source:
    """A pristine recording to mutate. ``spans``: its top-level records in file order (up to
    and including the footer); ``messages``: every message (file order)."""

    name: str
    data: bytes
    spans: tuple[Span, ...]
    messages: tuple[Msg, ...]
    summary_start: int = 0

    def of(self, *ops: int) -> list[Span]:
        return [s for s in self.spans if s.op in ops]


@dataclass(frozen=True)
class Variant:
    """One damaged recording: ``data`` is the file; ``kind``/``detail`` say what was done."""

    source: str
    kind: str
    detail: str
    data: bytes = field(repr=False)

    @property
    def label(self) -> str:
        return f"{self.source}: {self.kind} ({self.detail})"


# --------------------------------------------------------------------------------------------
# Reading a pristine source
# --------------------------------------------------------------------------------------------


def record_spans(data: bytes) -> tuple[list[Span], int]:
    """Top-level records of a well-formed file, and the summary start from its footer (0)."""
    pos, out, summary_start = 8, [], 0
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if pos + 9 + length > len(data):
            break
        out.append(Span(pos, op, length))
        if op == OP_FOOTER:
            (summary_start,) = struct.unpack_from("<Q", data, pos + 9)
            break
        pos += 9 + length
    return out, summary_start


def load_source(name: str, data: bytes) -> Source:
    """A :class:`Source` from pristine bytes (messages read with stereoviz's own reader, which
    handles every layout the sources use)."""
    import warnings

    from stereoviz.io.mcap_reader import Recording

    spans, summary_start = record_spans(data)
    msgs = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with Recording(io.BytesIO(data)) as rec:
            schemas: dict[int, tuple[str, str, bytes, str]] = {}
            for m in rec.raw_messages(log_time_order=False):
                if m.channel_id not in schemas:
                    schemas[m.channel_id] = rec.channel_schema(m.channel_id)
                sname, senc, sdata, menc = schemas[m.channel_id]
                msgs.append(
                    Msg(
                        m.topic, sname, senc, sdata, menc, m.log_time_ns, m.publish_time_ns,
                        m.sequence, m.data,
                    )
                )  # fmt: skip
    return Source(name, data, tuple(spans), tuple(msgs), summary_start)


def chunk_fields(data: bytes, span: Span) -> dict[str, int]:
    """Offsets (absolute) of a chunk record's fields, and its compression name length."""
    b = span.body
    (clen,) = struct.unpack_from("<I", data, b + 28)
    return {
        "start": b,
        "end": b + 8,
        "usize": b + 16,
        "crc": b + 24,
        "clen": b + 28,
        "cname": b + 32,
        "cname_len": clen,
        "dlen": b + 32 + clen,
        "data": b + 32 + clen + 8,
    }


def chunk_compression(data: bytes, span: Span) -> str:
    f = chunk_fields(data, span)
    return data[f["cname"] : f["cname"] + f["cname_len"]].decode("utf-8", "replace")


def _chunk_payload(data: bytes, span: Span) -> bytes:
    """A chunk's records, decompressed with the libraries directly (not with our reader)."""
    f = chunk_fields(data, span)
    (dlen,) = struct.unpack_from("<Q", data, f["dlen"])
    raw = data[f["data"] : f["data"] + dlen]
    comp = chunk_compression(data, span)
    if comp == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompressobj().decompress(raw)
    if comp == "lz4":
        import lz4.frame

        return lz4.frame.decompress(raw)
    return raw


def _inner_messages(payload: bytes) -> list[int]:
    """End offsets (in the payload) of the Message records of a chunk payload."""
    i, out = 0, []
    while i + 9 <= len(payload):
        op, length = struct.unpack_from("<BQ", payload, i)
        i += 9 + length
        if op == OP_MESSAGE:
            out.append(i)
    return out


def message_ends(data: bytes) -> list[int]:
    """File offset just past each message of a file whose chunks are uncompressed (inside a
    chunk: past the message's bytes in the chunk), walking the records independently of the
    reader. A cut at offset ``c`` leaves exactly the messages whose end is ``<= c``."""
    spans, _ = record_spans(data)
    out = []
    for s in spans:
        if s.op == OP_MESSAGE:
            out.append(s.end)
        elif s.op == OP_CHUNK:
            assert chunk_compression(data, s) == ""
            base = chunk_fields(data, s)["data"]
            out.extend(base + e for e in _inner_messages(_chunk_payload(data, s)))
    return out


def chunk_message_counts(src: Source) -> list[tuple[int, int]]:
    """(end offset, number of messages) of each chunk of a source."""
    return [(s.end, len(_inner_messages(_chunk_payload(src.data, s)))) for s in src.of(OP_CHUNK)]


# --------------------------------------------------------------------------------------------
# Byte-level mutations
# --------------------------------------------------------------------------------------------

Mutation = Callable[[random.Random, Source], "tuple[str, bytes] | None"]


def _pick(rng: random.Random, items: Sequence[Span]) -> Span | None:
    return rng.choice(list(items)) if items else None


def truncate(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    data = src.data
    how = rng.choice(["random", "random", "boundary", "magic", "chunk_header", "summary", "tail"])
    if how == "boundary":
        s = _pick(rng, src.spans)
        assert s is not None
        cut = s.offset + rng.choice([0, 0, 1, 8, 9, 10, s.length // 2 + 9, s.length + 8])
    elif how == "magic":
        cut = rng.randrange(0, 9)
    elif how == "chunk_header":
        s = _pick(rng, src.of(OP_CHUNK))
        if s is None:
            return None
        cut = s.body + rng.randrange(0, 48)
    elif how == "summary" and src.summary_start:
        cut = rng.randrange(src.summary_start, len(data))
    elif how == "tail":
        cut = len(data) - rng.randrange(1, 40)
    else:
        cut = rng.randrange(0, len(data))
    cut = min(max(cut, 0), len(data) - 1)
    return f"{how} cut at byte {cut} of {len(data)}", data[:cut]


def flip_header(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    s = _pick(rng, src.spans)
    assert s is not None
    out = bytearray(src.data)
    k = rng.randrange(0, 9)
    if k == 0:
        out[s.offset] = rng.choice([0x00, 0x10, 0x7F, 0xFF, s.op ^ rng.choice([1, 2, 4, 8])])
    else:
        out[s.offset + k] ^= 1 << rng.randrange(8)
    return f"op 0x{s.op:02x} record at {s.offset}: header byte {k} changed", bytes(out)


def flip_payload(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    s = _pick(rng, src.of(OP_CHUNK, OP_MESSAGE, OP_SCHEMA, OP_CHANNEL) or src.spans)
    assert s is not None
    if s.length == 0:
        return None
    out = bytearray(src.data)
    lo = chunk_fields(src.data, s)["data"] if s.op == OP_CHUNK else s.body
    n = rng.choice([1, 1, 2, 4, 16])
    for _ in range(n):
        i = rng.randrange(lo, max(lo + 1, s.end))
        out[i] ^= rng.randrange(1, 256)
    return f"op 0x{s.op:02x} record at {s.offset}: {n} payload bytes flipped", bytes(out)


def flip_crc(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    out = bytearray(src.data)
    places = []
    for s in src.of(OP_CHUNK):
        places.append(("chunk CRC", chunk_fields(src.data, s)["crc"]))
    for s in src.of(OP_DATA_END):
        places.append(("DataEnd CRC", s.body))
    for s in src.of(OP_FOOTER):
        places.append(("summary CRC", s.body + 16))
    if not places:
        return None
    what, pos = rng.choice(places)
    if rng.random() < 0.2:
        out[pos : pos + 4] = b"\x00\x00\x00\x00"  # "no CRC": must still read
        return f"{what} at {pos} zeroed", bytes(out)
    out[pos + rng.randrange(4)] ^= 1 << rng.randrange(8)
    return f"{what} at {pos} flipped", bytes(out)


def wrong_length(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    s = _pick(rng, src.spans)
    assert s is not None
    out = bytearray(src.data)
    delta = rng.choice([-9, -8, -1, 1, 2, 7, 8, 100, -100, 4096])
    new = max(0, s.length + delta)
    struct.pack_into("<Q", out, s.offset + 1, new)
    where = "record"
    if s.op == OP_CHUNK and rng.random() < 0.5:
        f = chunk_fields(src.data, s)
        field_name = rng.choice(["usize", "dlen", "clen"])
        out = bytearray(src.data)
        fmt = "<I" if field_name == "clen" else "<Q"
        (old,) = struct.unpack_from(fmt, src.data, f[field_name])
        struct.pack_into(fmt, out, f[field_name], max(0, old + delta))
        where = f"chunk {field_name}"
    return f"op 0x{s.op:02x} at {s.offset}: {where} length {delta:+d}", bytes(out)


def huge_length(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    out = bytearray(src.data)
    huge = rng.choice([2**63 - 1, 2**64 - 1, 2**40, 2**32 + 5, 3 * 2**30])
    chunks = src.of(OP_CHUNK)
    what = rng.choice(["record", "record", "chunk", "inner"] if chunks else ["record"])
    if what == "chunk":
        s = rng.choice(chunks)
        f = chunk_fields(src.data, s)
        name = rng.choice(["usize", "dlen", "clen"])
        if name == "clen":
            struct.pack_into("<I", out, f["clen"], huge & 0xFFFFFFFF)
        else:
            struct.pack_into("<Q", out, f[name], huge)
        return f"chunk at {s.offset}: {name} = {huge}", bytes(out)
    if what == "inner":
        s = rng.choice(chunks)
        f = chunk_fields(src.data, s)
        if f["cname_len"] != 0:
            return None  # inner records of a compressed chunk are not addressable in place
        # the first inner record's length
        struct.pack_into("<Q", out, f["data"] + 1, huge)
        return f"chunk at {s.offset}: first inner record length = {huge}", bytes(out)
    s = _pick(rng, src.spans)
    assert s is not None
    struct.pack_into("<Q", out, s.offset + 1, huge)
    return f"op 0x{s.op:02x} at {s.offset}: record length = {huge}", bytes(out)


def _rebuild_chunk(data: bytes, span: Span, compression: bytes) -> bytes:
    f = chunk_fields(data, span)
    head = data[span.body : span.body + 28]
    (dlen,) = struct.unpack_from("<Q", data, f["dlen"])
    payload = data[f["data"] : f["data"] + dlen]
    body = (
        head
        + struct.pack("<I", len(compression))
        + compression
        + struct.pack("<Q", len(payload))
        + payload
    )
    return struct.pack("<BQ", OP_CHUNK, len(body)) + body


def wrong_compression(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    s = _pick(rng, src.of(OP_CHUNK))
    if s is None:
        return None
    old = chunk_compression(src.data, s)
    choices = [c for c in ("zstd", "lz4", "", "gzip", "ZSTD", "brotli", "zst\x00") if c != old]
    new = rng.choice(choices)
    # The record grows or shrinks: later offsets (chunk indexes) go stale too, which a reader
    # must survive as well.
    out = src.data[: s.offset] + _rebuild_chunk(src.data, s, new.encode()) + src.data[s.end :]
    return f"chunk at {s.offset}: compression {old!r} -> {new!r}", out


@functools.lru_cache(maxsize=1)
def zstd_bomb(mib: int = 600) -> bytes:
    """``mib`` MiB of zeros as one zstd frame (about 20 kB for 600 MiB), content size set."""
    import zstandard

    co = zstandard.ZstdCompressor(level=1).compressobj(size=mib * 2**20)
    block = bytes(2**20)
    return b"".join([co.compress(block) for _ in range(mib)] + [co.flush()])


def bomb(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    """A chunk whose payload is a decompression bomb (600 MiB of zeros in ~20 kB of zstd),
    declaring its true size, a small one, or one just under a reader's cap."""
    s = _pick(rng, src.of(OP_CHUNK))
    if s is None:
        return None
    usize = rng.choice([600 * 2**20, 2**20, 255 * 2**20])
    payload = zstd_bomb()
    body = (
        src.data[s.body : s.body + 16]  # message start and end times, kept
        + struct.pack("<QI", usize, 0)  # uncompressed size; no CRC to stop it early
        + struct.pack("<I", 4)
        + b"zstd"
        + struct.pack("<Q", len(payload))
        + payload
    )
    out = src.data[: s.offset] + struct.pack("<BQ", OP_CHUNK, len(body)) + body + src.data[s.end :]
    return f"chunk at {s.offset}: zstd bomb of 600 MiB declaring {usize} bytes", out


def _footer(summary_start: int = 0, offsets: int = 0, crc: int = 0) -> bytes:
    return struct.pack("<BQQQI", OP_FOOTER, 20, summary_start, offsets, crc) + MAGIC


def no_summary(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    footers = src.of(OP_FOOTER)
    if not footers:
        return None
    (ft,) = footers
    data = src.data
    how = rng.choice(["zero_footer", "cut_summary", "no_footer", "footer_anywhere", "no_magic"])
    if how == "zero_footer":
        return "footer summary offsets zeroed", data[: ft.offset] + _footer()
    if how == "cut_summary":
        start = src.summary_start or ft.offset
        return f"summary from {start} removed", data[:start] + _footer()
    if how == "no_footer":
        return "footer and closing magic removed", data[: ft.offset]
    if how == "no_magic":
        return "closing magic removed", data[: ft.end]
    at = rng.choice([8, rng.randrange(8, len(data)), len(data) + 100, 2**63])
    out = bytearray(data)
    struct.pack_into("<Q", out, ft.body, at)
    return f"footer summary_start -> {at}", bytes(out)


def flip_summary(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    if not src.summary_start:
        return None
    (ft,) = src.of(OP_FOOTER)
    out = bytearray(src.data)
    n = rng.choice([1, 2, 8])
    for _ in range(n):
        i = rng.randrange(src.summary_start, ft.offset)
        out[i] ^= rng.randrange(1, 256)
    fix_crc = rng.random() < 0.6  # a consistent CRC: the reader must check the content itself
    if fix_crc:
        crc = zlib.crc32(bytes(out[src.summary_start : ft.body + 16]))
        struct.pack_into("<I", out, ft.body + 16, crc)
    return f"{n} summary bytes flipped{', CRC recomputed' if fix_crc else ''}", bytes(out)


def splice(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    data_spans = [s for s in src.spans if s.op not in (OP_HEADER, OP_FOOTER)]
    if not data_spans:
        return None
    s = rng.choice(data_spans)
    rec = src.data[s.offset : s.end]
    how = rng.choice(["duplicate", "drop", "move"])
    if how == "duplicate":
        return f"op 0x{s.op:02x} at {s.offset} duplicated", src.data[: s.end] + rec + src.data[
            s.end :
        ]
    without = src.data[: s.offset] + src.data[s.end :]
    if how == "drop":
        return f"op 0x{s.op:02x} at {s.offset} dropped", without
    to = rng.choice([t for t in src.spans if t.op != OP_FOOTER]).offset
    to = to if to < s.offset else max(8, to - len(rec))
    return f"op 0x{s.op:02x} at {s.offset} moved to {to}", without[:to] + rec + without[to:]


def noise(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    out = bytearray(src.data)
    if rng.random() < 0.5:
        n = rng.choice([1, 3, 10])
        for _ in range(n):
            i = rng.randrange(8, len(out))
            w = rng.choice([1, 4, 16, 64])
            out[i : i + w] = bytes(rng.randrange(256) for _ in range(min(w, len(out) - i)))
        return f"{n} random byte runs", bytes(out)
    i = rng.randrange(8, len(out))
    w = rng.choice([16, 256, 4096])
    out[i : i + w] = bytes(min(w, len(out) - i))
    return f"{w} zero bytes at {i}", bytes(out)


# --------------------------------------------------------------------------------------------
# Message-level mutations (re-written with the mcap library's writer)
# --------------------------------------------------------------------------------------------


def write_messages(
    msgs: Sequence[Msg],
    rng: random.Random,
    *,
    schema_override: dict[str, tuple[str, str, bytes]] | None = None,
    encoding_override: dict[str, str] | None = None,
    bad_schema_id: set[str] | None = None,
) -> tuple[str, bytes]:
    """An MCAP of ``msgs`` in the given (file) order, in a randomly chosen layout."""
    from mcap.writer import CompressionType, IndexType, Writer

    layout = rng.choice(["zstd", "lz4", "none", "unchunked"])
    buf = io.BytesIO()
    w = Writer(
        buf,
        chunk_size=rng.choice([2000, 20_000, 1 << 20]),
        compression={
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
        }.get(layout, CompressionType.NONE),
        use_chunking=layout != "unchunked",
        index_types=IndexType.ALL if layout != "unchunked" else IndexType.NONE,
    )
    w.start(profile="ros2", library="stereoviz robustness tests")
    schema_ids: dict[tuple[str, str, bytes], int] = {}
    channel_ids: dict[str, int] = {}
    seq: dict[int, int] = {}
    for m in msgs:
        cid = channel_ids.get(m.topic)
        if cid is None:
            sname, senc, sdata = (schema_override or {}).get(
                m.topic, (m.schema_name, m.schema_encoding, m.schema_data)
            )
            if (sname, senc, sdata) not in schema_ids and sname:
                schema_ids[(sname, senc, sdata)] = w.register_schema(sname, senc, sdata)
            sid = schema_ids.get((sname, senc, sdata), 0)
            if bad_schema_id and m.topic in bad_schema_id:
                sid = 999
            menc = (encoding_override or {}).get(m.topic, m.message_encoding)
            cid = channel_ids[m.topic] = w.register_channel(m.topic, menc, sid)
        s = seq.get(cid, 0)
        seq[cid] = s + 1
        w.add_message(cid, m.log_time, m.data, m.publish_time, sequence=s)
    w.finish()
    return layout, buf.getvalue()


def _ros_topics(src: Source) -> list[str]:
    seen: dict[str, None] = {}
    for m in src.messages:
        if m.message_encoding == "cdr":
            seen.setdefault(m.topic)
    return list(seen)


def duplicate(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    msgs = list(src.messages)
    if not msgs:
        return None
    k = rng.choice([1, 2, len(msgs)])
    picks = set(rng.sample(range(len(msgs)), min(k, len(msgs))))
    out: list[Msg] = []
    for i, m in enumerate(msgs):
        out.append(m)
        if i in picks:
            out.append(m)
    layout, data = write_messages(out, rng)
    return f"{len(picks)} messages written twice, {layout}", data


def reorder(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    msgs = list(src.messages)
    if len(msgs) < 2:
        return None
    how = rng.choice(["reverse", "shuffle", "backwards_time", "same_time", "huge_time"])
    if how == "reverse":
        msgs.reverse()
    elif how == "shuffle":
        rng.shuffle(msgs)
    elif how == "backwards_time":
        t0 = min(m.log_time for m in msgs)
        t1 = max(m.log_time for m in msgs)
        msgs = [m._replace(log_time=t1 - (m.log_time - t0)) for m in msgs]
    elif how == "same_time":
        t = msgs[0].log_time
        msgs = [m._replace(log_time=t, publish_time=t) for m in msgs]
    else:
        i = rng.randrange(len(msgs))
        msgs[i] = msgs[i]._replace(log_time=rng.choice([0, 2**63 - 1, 2**64 - 1]))
    layout, data = write_messages(msgs, rng)
    return f"{how}, {layout}", data


def payload(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    topics = _ros_topics(src)
    if not topics:
        return None
    topic = rng.choice(topics)
    others = [m for m in src.messages if m.topic != topic] or list(src.messages)
    how = rng.choice(
        ["other_channel", "cut", "random", "empty", "big_endian", "bad_header", "junk", "zeros"]
    )
    every = rng.random() < 0.4
    done = False
    out = []
    for m in src.messages:
        if m.topic == topic and (every or not done):
            done = True
            d = m.data
            if how == "other_channel":
                d = rng.choice(others).data
            elif how == "cut":
                d = d[: rng.randrange(0, max(1, len(d)))]
            elif how == "random":
                d = bytes(rng.randrange(256) for _ in range(rng.choice([4, 12, 64, 300])))
            elif how == "empty":
                d = b""
            elif how == "big_endian":
                d = b"\x00\x00" + d[2:]  # CDR_BE header on little-endian data
            elif how == "bad_header":
                d = bytes([rng.randrange(2, 256), rng.randrange(256)]) + d[2:]
            elif how == "junk":
                d = d + bytes(rng.randrange(256) for _ in range(rng.choice([1, 7, 1000])))
            else:
                d = d[:4] + bytes(len(d) - 4)
            m = m._replace(data=d)
        out.append(m)
    layout, data = write_messages(out, rng)
    return f"{topic}: {'every' if every else 'first'} payload {how}, {layout}", data


def schema(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    topics = _ros_topics(src)
    if not topics:
        return None
    topic = rng.choice(topics)
    first = next(m for m in src.messages if m.topic == topic)
    others = [m for m in src.messages if m.schema_name != first.schema_name]
    how = rng.choice(
        ["other_type", "garbage", "schema_encoding", "message_encoding", "unknown_name",
         "no_schema", "empty_text", "name_mismatch"]
    )  # fmt: skip
    so: dict[str, tuple[str, str, bytes]] = {}
    eo: dict[str, str] = {}
    bad: set[str] = set()
    if how == "other_type" and others:
        o = rng.choice(others)
        so[topic] = (first.schema_name, first.schema_encoding, o.schema_data)
    elif how == "garbage":
        so[topic] = (first.schema_name, "ros2msg", b"int32 x\n!!! not a definition \xff\n")
    elif how == "schema_encoding":
        so[topic] = (first.schema_name, rng.choice(["ros1msg", "jsonschema", "protobuf", ""]),
                     first.schema_data)  # fmt: skip
    elif how == "message_encoding":
        eo[topic] = rng.choice(["json", "ros1", "protobuf", ""])
    elif how == "unknown_name":
        so[topic] = ("acme_msgs/msg/Thing", first.schema_encoding, first.schema_data)
    elif how == "empty_text":
        so[topic] = (first.schema_name, first.schema_encoding, b"")
    elif how == "name_mismatch" and others:
        o = rng.choice(others)
        so[topic] = (o.schema_name, first.schema_encoding, first.schema_data)
    else:
        bad.add(topic)
        how = "no_schema"
    layout, data = write_messages(
        src.messages, rng, schema_override=so, encoding_override=eo, bad_schema_id=bad
    )
    return f"{topic}: {how}, {layout}", data


#: Bit patterns written over one aligned word of a payload: NaN, ±inf, huge and tiny values,
#: zero and all-ones (as lengths: empty or enormous sequences).
_WORDS: tuple[tuple[str, bytes], ...] = (
    ("f64 NaN", struct.pack("<d", float("nan"))),
    ("f64 +inf", struct.pack("<d", float("inf"))),
    ("f64 -inf", struct.pack("<d", float("-inf"))),
    ("f64 1e300", struct.pack("<d", 1e300)),
    ("f64 -1e12", struct.pack("<d", -1e12)),
    ("f32 NaN", struct.pack("<f", float("nan"))),
    ("f32 +inf", struct.pack("<f", float("inf"))),
    ("f32 -3e38", struct.pack("<f", -3e38)),
    ("u32 0", b"\x00\x00\x00\x00"),
    ("u32 max", b"\xff\xff\xff\xff"),
    ("u32 2**20", struct.pack("<I", 2**20)),
)


def poke(rng: random.Random, src: Source) -> tuple[str, bytes] | None:
    """Overwrite aligned words of ROS payloads with NaN/inf/huge/zero patterns: values a
    decoder accepts but the pipeline must survive (NaN poses, zero focal lengths, lengths)."""
    topics = _ros_topics(src)
    if not topics:
        return None
    topic = rng.choice(topics)
    name, word = rng.choice(_WORDS)
    every = rng.random() < 0.5
    spots = rng.choice([1, 1, 3])
    out, hit = [], 0
    for m in src.messages:
        if m.topic == topic and (every or not hit) and len(m.data) >= 4 + len(word):
            d = bytearray(m.data)
            for _ in range(spots):
                # CDR aligns relative to the end of the 4-byte encapsulation header
                k = 4 + rng.randrange(0, (len(d) - 4 - len(word)) // 4 + 1) * 4
                d[k : k + len(word)] = word
            m = m._replace(data=bytes(d))
            hit += 1
        out.append(m)
    layout, data = write_messages(out, rng)
    return f"{topic}: {spots} word(s) of {hit} payload(s) := {name}, {layout}", data


BYTE_MUTATIONS: dict[str, Mutation] = {
    "truncate": truncate,
    "flip_header": flip_header,
    "flip_payload": flip_payload,
    "flip_crc": flip_crc,
    "wrong_length": wrong_length,
    "huge_length": huge_length,
    "wrong_compression": wrong_compression,
    "no_summary": no_summary,
    "flip_summary": flip_summary,
    "splice": splice,
    "noise": noise,
    "bomb": bomb,
}
MESSAGE_MUTATIONS: dict[str, Mutation] = {
    "duplicate": duplicate,
    "reorder": reorder,
    "payload": payload,
    "schema": schema,
    "poke": poke,
}
#: Relative draw weights: truncation is the commonest damage (a recorder killed mid-write).
WEIGHTS: dict[str, int] = {
    "truncate": 6,
    "flip_header": 3,
    "flip_payload": 3,
    "flip_crc": 2,
    "wrong_length": 2,
    "huge_length": 2,
    "wrong_compression": 2,
    "no_summary": 2,
    "flip_summary": 2,
    "splice": 2,
    "noise": 1,
    "bomb": 1,
    "duplicate": 1,
    "reorder": 2,
    "payload": 3,
    "schema": 2,
    "poke": 6,
}


def iter_variants(sources: Sequence[Source], n: int, seed: int) -> Iterator[Variant]:
    """``n`` variants drawn round-robin over ``sources`` (kinds by :data:`WEIGHTS`), made one
    at a time (a worker that runs every k-th one still draws them all, so the sequence is the
    same whoever runs it)."""
    rng = random.Random(seed)
    kinds = list(WEIGHTS)
    weights = [WEIGHTS[k] for k in kinds]
    table = {**BYTE_MUTATIONS, **MESSAGE_MUTATIONS}
    made_count = 0
    i = 0
    while made_count < n:
        src = sources[i % len(sources)]
        i += 1
        for _ in range(20):  # a kind that does not apply to this source: draw again
            kind = rng.choices(kinds, weights)[0]
            made = table[kind](rng, src)
            if made is not None:
                break
        else:
            continue
        detail, data = made
        made_count += 1
        yield Variant(src.name, kind, detail, data)


def variants(sources: Sequence[Source], n: int, seed: int) -> list[Variant]:
    """:func:`iter_variants` as a list."""
    return list(iter_variants(sources, n, seed))


def source_from_file(path: Path, name: str | None = None) -> Source:
    return load_source(name or path.name, path.read_bytes())
