"""Damaged recordings: every complete message before the damage, one warning, no traceback."""

from __future__ import annotations

import io
import random
import re
import struct
import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _build as B  # noqa: E402

from stereoviz.errors import RecordingError, RecordingWarning  # noqa: E402
from stereoviz.io.mcap_reader import Recording  # noqa: E402

DAMAGE = re.compile(r"damaged at byte (\d+) \((.+)\); recovered (\d+) messages$")


def chatter(path: Path, n: int = 30, **layout) -> bytes:
    with B.McapBuilder(path, **layout) as b:
        for i in range(n):
            b.write(
                "/chatter",
                "std_msgs/msg/String",
                {"data": f"msg {i} " + "x" * (i % 7) * 9},
                1000 + i,
            )
            if i % 10 == 0:
                b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(i, [1.0, 2.0]), 1000 + i)
    return path.read_bytes()


def message_ends(data: bytes) -> list[int]:
    """File offset just past each message record (inside uncompressed chunks: past its bytes
    in the chunk), walking the records independently of the reader."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        body = pos + 9
        if op == 0x05:
            out.append(body + length)
        elif op == 0x06:
            (clen,) = struct.unpack_from("<I", data, body + 28)
            assert data[body + 32 : body + 32 + clen] == b""
            (dlen,) = struct.unpack_from("<Q", data, body + 32 + clen)
            dpos, i = body + 32 + clen + 8, 0
            while i < dlen:
                iop, ilen = struct.unpack_from("<BQ", data, dpos + i)
                if iop == 0x05:
                    out.append(dpos + i + 9 + ilen)
                i += 9 + ilen
        elif op == 0x02:
            break
        pos = body + length
    return out


def chunk_ends(data: bytes) -> list[tuple[int, int]]:
    """(end offset, messages in it) of each chunk, from the mcap library's own reader."""
    from mcap.reader import make_reader
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    indexes = make_reader(io.BytesIO(data)).get_summary().chunk_indexes
    chunks = [
        r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records if isinstance(r, Chunk)
    ]
    assert len(chunks) == len(indexes) > 3
    return [
        (
            ci.chunk_start_offset + ci.chunk_length,
            sum(isinstance(r, Message) for r in breakup_chunk(chunk)),
        )
        for ci, chunk in zip(indexes, chunks, strict=True)
    ]


def read_cut(data: bytes, cut: int) -> tuple[list[tuple[int, bytes]], list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with Recording(io.BytesIO(data[:cut])) as rec:
            got = [(m.log_time_ns, m.data) for m in rec.raw_messages(log_time_order=False)]
            assert rec.damage, cut
    assert all(issubclass(w.category, RecordingWarning) for w in caught)
    return got, [str(w.message) for w in caught]


@pytest.mark.parametrize("layout", [{"chunked": False}, {"compression": "none", "chunk_size": 300}])
def test_every_cut_yields_exactly_the_complete_messages(tmp_path, layout):
    data = chatter(tmp_path / "full.mcap", **layout)
    ends = message_ends(data)
    with Recording(io.BytesIO(data)) as rec:
        full = [(m.log_time_ns, m.data) for m in rec.raw_messages(log_time_order=False)]
    assert len(full) == len(ends) == 33
    for cut in range(1, len(data)):
        got, texts = read_cut(data, cut)
        expected = sum(1 for e in ends if e <= cut)
        assert got == full[:expected], cut
        assert len(texts) == 1, (cut, texts)
        m = DAMAGE.search(texts[0])
        assert m is not None and int(m.group(3)) == expected, texts[0]
        assert int(m.group(1)) <= cut
    assert cut == len(data) - 1 > 3000


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_cuts_recover_a_growing_prefix(tmp_path, compression):
    data = chatter(tmp_path / "full.mcap", compression=compression, chunk_size=300)
    chunks = chunk_ends(data)
    with Recording(io.BytesIO(data)) as rec:
        full = [(m.log_time_ns, m.data) for m in rec.raw_messages(log_time_order=False)]
    last = 0
    for cut in range(1, len(data)):
        got, texts = read_cut(data, cut)
        assert got == full[: len(got)], cut  # a prefix, in order, nothing garbled
        whole_chunks = sum(n for end, n in chunks if end <= cut)
        assert len(got) >= whole_chunks, cut
        assert len(got) >= last, cut
        last = len(got)
        assert len(texts) == 1 and DAMAGE.search(texts[0]), texts
        assert f"recovered {len(got)} messages" in texts[0]
    assert last == len(full)


def test_typed_reads_and_topics_of_a_truncated_file(tmp_path):
    data = chatter(tmp_path / "full.mcap", compression="none", chunk_size=400)
    ends = message_ends(data)
    cut = ends[20] + 5  # 21 messages are complete
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[:cut])
    with Recording(p) as rec:
        assert not rec.has_index
        with pytest.warns(RecordingWarning, match=r"cut.mcap: damaged at byte \d+ \(.*truncated"):
            counts = {t.name: t.count for t in rec.topics}
        assert counts == {"/chatter": 19, "/scan": 2}
        assert rec.damage and rec.damage[0].startswith("damaged at byte")
        # the damage was already reported once; further reads stay quiet about it
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            scans = list(rec.messages(["/scan"]))
        assert [lt for _, lt, _ in scans] == [1000, 1010]


def test_frames_of_a_truncated_stereo_recording(tmp_path):
    from test_reader import write_stereo

    p = write_stereo(tmp_path / "s.mcap", n=20, chunk_size=3000, compression="none")
    data = p.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    with (
        Recording(tmp_path / "cut.mcap") as rec,
        pytest.warns(RecordingWarning, match="damaged at byte"),
    ):
        frames = list(rec.frames())
    assert 5 < len(frames) < 20
    assert [f.stamp_ns for f in frames] == [
        5_000_000_000 + i * 100_000_000 for i in range(len(frames))
    ]


def _indexed(tmp_path: Path) -> bytes:
    return chatter(tmp_path / "idx.mcap", n=60, compression="zstd", chunk_size=300)


def test_a_corrupt_chunk_is_skipped_and_the_rest_still_read(tmp_path):
    data = bytearray(_indexed(tmp_path))
    with Recording(io.BytesIO(bytes(data))) as rec:
        full = [m.log_time_ns for m in rec.raw_messages()]
        ci = rec._summary.chunk_indexes[2]
        lost = {
            m.log_time_ns
            for m in rec.raw_messages(
                start_ns=ci.message_start_time, end_ns=ci.message_end_time + 1
            )
        }
    mid = ci.chunk_start_offset + ci.chunk_length - 10  # inside the compressed payload
    data[mid] ^= 0xFF
    with Recording(io.BytesIO(bytes(data))) as rec, pytest.warns(RecordingWarning) as caught:
        got = [m.log_time_ns for m in rec.raw_messages()]
    assert got == [t for t in full if t not in lost]
    (text,) = [str(w.message) for w in caught]
    assert re.search(
        rf"damaged at byte {ci.chunk_start_offset} \(Chunk (CRC mismatch|does not "
        rf"decompress).*\); recovered {len(got)} messages",
        text,
    ), text


def test_a_huge_declared_length_is_damage_not_an_allocation(tmp_path):
    data = bytearray(chatter(tmp_path / "u.mcap", chunked=False, summary=False))
    ends = message_ends(bytes(data))
    pos = ends[9]  # the record after the 10th message
    struct.pack_into("<Q", data, pos + 1, 2**62)
    with Recording(io.BytesIO(bytes(data))) as rec, pytest.warns(RecordingWarning) as caught:
        got = list(rec.raw_messages())
    assert len(got) == 10
    assert f"damaged at byte {pos} (" in str(caught[0].message)
    assert f"declares {2**62} bytes" in str(caught[0].message)


def test_a_corrupt_summary_falls_back_to_a_linear_read(tmp_path):
    data = bytearray(_indexed(tmp_path))
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)
    data[summary_start + 12] ^= 0x55
    with pytest.warns(RecordingWarning, match=r"damaged at byte \d+ \(summary CRC mismatch\)"):
        rec = Recording(io.BytesIO(bytes(data)))
    with rec, warnings.catch_warnings():
        warnings.simplefilter("error")  # the summary's damage was reported once already
        assert not rec.has_index
        assert sum(1 for _ in rec.raw_messages()) == 66
        assert {t.name: t.count for t in rec.topics} == {"/chatter": 60, "/scan": 6}


def test_a_file_that_ends_without_a_footer(tmp_path):
    data = chatter(tmp_path / "f.mcap", chunked=False, summary=False)
    ends = message_ends(data)
    with (
        Recording(io.BytesIO(data[: ends[-1]])) as rec,
        pytest.warns(
            RecordingWarning,
            match=rf"damaged at byte {ends[-1]} \(the file ends without a footer\); "
            r"recovered 33 messages",
        ),
    ):
        assert sum(1 for _ in rec.raw_messages()) == 33


def test_partial_magic_is_a_damaged_mcap_but_other_bytes_are_not_mcap():
    with Recording(io.BytesIO(b"\x89MCA")) as rec, pytest.warns(RecordingWarning, match="magic"):
        assert list(rec.raw_messages()) == []
    with pytest.raises(RecordingError, match="not an MCAP file"):
        Recording(io.BytesIO(b"\x89PNG\r\n\x1a\n"))


@pytest.mark.parametrize("layout", [{"compression": "zstd", "chunk_size": 400}, {"chunked": False}])
def test_random_corruption_never_raises(tmp_path, layout):
    data = chatter(tmp_path / "fz.mcap", n=40, **layout)
    rng = random.Random(1234)
    for _ in range(150):
        bad = bytearray(data)
        for _ in range(rng.choice([1, 1, 2, 8])):
            pos = rng.randrange(8, len(bad))
            width = rng.choice([1, 1, 4, 16])
            bad[pos : pos + width] = bytes(rng.randrange(256) for _ in range(width))
        if rng.random() < 0.3:
            bad = bad[: rng.randrange(8, len(bad))]
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # anything but our own warnings fails
            warnings.simplefilter("ignore", RecordingWarning)
            with Recording(io.BytesIO(bytes(bad))) as rec:
                _ = rec.topics, rec.start_ns, rec.topic_map
                for m in rec.raw_messages():
                    assert isinstance(m.data, bytes)
                for topic, _, _ in rec.messages():
                    assert topic in ("/chatter", "/scan")


def test_damage_inside_a_chunk_keeps_the_messages_before_it(tmp_path):
    data = bytearray(chatter(tmp_path / "c.mcap", n=12, compression="none", chunk_size=10_000))
    ends = message_ends(bytes(data))
    with Recording(io.BytesIO(bytes(data))) as rec:
        (ci,) = rec._summary.chunk_indexes
    struct.pack_into("<I", data, ci.chunk_start_offset + 9 + 24, 0)  # no chunk CRC to catch it
    # the 8th message's record length now runs past the chunk
    struct.pack_into("<Q", data, ends[6] + 1, 10**9)
    with Recording(io.BytesIO(bytes(data))) as rec, pytest.warns(RecordingWarning) as caught:
        got = [m.log_time_ns for m in rec.raw_messages(log_time_order=False)]
    assert len(got) == 7  # the 7 messages before the damage, in the same chunk
    assert re.search(
        r"Message record overruns its chunk \(chunk offset \d+\)\); recovered 7",
        str(caught[0].message),
    )
