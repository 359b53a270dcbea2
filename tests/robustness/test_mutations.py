"""A thousand damaged recordings: reader, info, process and the viewer's loader never crash.

From real recordings (few-frame copies of the shipped ones in five layouts, and the small
third-party files of ../shared/data) ``_mutate.variants`` draws 1,000+ seeded variants:
truncations, flipped header/payload/CRC bytes, wrong and huge record lengths, wrong
compression, missing summaries, duplicated and re-ordered messages, payloads and schemas that
do not match, NaN/inf/huge values poked into messages. Every variant goes through the four
consumers in-process (in two worker processes), each under a SIGALRM time limit and memory
caps (peak-RSS growth, an address-space limit, a tracemalloc peak on every 4th); each must
return data or raise one of our own errors with a one-line message, and warn only with
RecordingWarning. ``benchmarks/fuzz_recordings.py --variants N --seed S`` is the long run.
"""

from __future__ import annotations

import collections
import io
import random
import re
import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _mutate as M  # noqa: E402
import _sources as S  # noqa: E402
import _targets as T  # noqa: E402

from stereoviz.errors import RecordingWarning  # noqa: E402
from stereoviz.io.mcap_reader import Recording  # noqa: E402

SEED = 20240501
N_VARIANTS = 1000
#: Generous for a loaded 2-core machine: a variant normally takes tens of milliseconds; a hang
#: (a loop that never ends) is what this limit is for.
TIME_LIMIT_S = 20.0
JOBS = 2
#: tracemalloc doubles a run's time, so it watches every 4th variant; every variant gets the
#: cheap checks (peak-RSS growth, and a 2 GiB address-space limit in the workers).
TRACE_EVERY = 4
#: The largest source is ~270 kB; decoded images, grids and the process output stay < 40 MB.
MEMORY_CAP = 256 * 2**20


@pytest.fixture(scope="module")
def source_files(
    tmp_path_factory: pytest.TempPathFactory, recordings_dir: Path, request: pytest.FixtureRequest
) -> list[Path]:
    work = tmp_path_factory.mktemp("sources")
    files = S.shipped_files(recordings_dir, work, ("default", "smoke_glass"))
    try:
        third_party = request.getfixturevalue("shared_data")
    except pytest.skip.Exception:
        third_party = None
    files += S.shared_files(third_party)
    if not files:
        pytest.skip("neither the shipped recordings nor ../shared/data are present")
    return files


@pytest.fixture(scope="module")
def sources(source_files: list[Path]) -> list[M.Source]:
    return S.load_sources(source_files)


def test_sources_are_real_and_varied(sources: list[M.Source]) -> None:
    names = [s.name for s in sources]
    assert len(names) == len(set(names))
    shipped = [s for s in sources if s.name.startswith(("default-", "smoke_glass-"))]
    for s in shipped:
        # two stereo frames of a real recording: both images, CameraInfo, scan, TF
        topics = collections.Counter(m.topic for m in s.messages)
        assert topics["/stereo/left/image_raw/compressed"] == 2, s.name
        assert topics["/stereo/right/camera_info"] == 2, s.name
        assert topics["/scan"] == 2 and topics["/tf_static"] == 1, s.name
        assert s.spans[-1].op == M.OP_FOOTER
    for rec in ("default", "smoke_glass"):
        if any(s.name.startswith(f"{rec}-") for s in shipped):
            assert {f"{rec}-{suffix}.mcap" for suffix, _ in S.LAYOUTS} <= set(names)


def test_variants_are_seeded_and_cover_every_kind(sources: list[M.Source]) -> None:
    a = M.variants(sources, 120, seed=7)
    b = M.variants(sources, 120, seed=7)
    assert [(v.label, v.data) for v in a] == [(v.label, v.data) for v in b]
    c = M.variants(sources, 120, seed=8)
    assert [v.data for v in a] != [v.data for v in c]
    kinds = collections.Counter(v.kind for v in M.iter_variants(sources, N_VARIANTS, SEED))
    assert set(kinds) == set(M.WEIGHTS), kinds
    assert sum(kinds.values()) == N_VARIANTS


def test_the_harness_sees_crashes_hangs_blowups_and_noise(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np

    from stereoviz.errors import RecordingError

    def hang(path: Path) -> str:
        while True:
            pass

    def blow_up(path: Path) -> str:
        return f"{np.ones(64 * 2**20, np.uint8).sum()} bytes"

    def noisy(path: Path) -> str:
        warnings.warn("invalid value encountered", RuntimeWarning, stacklevel=1)
        return "ok"

    def two_lines(path: Path) -> str:
        raise RecordingError("first line\nsecond line")

    def refuses(path: Path) -> str:
        raise RecordingError(f"{path.name}: not an MCAP file")

    cases = {
        hang: "timeout",
        blow_up: "memory",
        noisy: "foreign_warning",
        two_lines: "bad_message",
        refuses: "error",
        lambda path: str(1 / 0): "crash",
    }
    for fn, status in cases.items():
        monkeypatch.setattr(T, "read_everything", fn)
        limit = 0.5 if fn is hang else 30.0
        o = T.run_target(
            "reader", tmp_path / "x.mcap", tmp_path, time_limit_s=limit, memory_cap_bytes=32 * 2**20
        )
        assert o.status == status, (fn, o)
        assert o.failed == (status != "error")
    assert o.detail.startswith("ZeroDivisionError: division by zero (test_mutations.py:")


@pytest.mark.slow
def test_a_thousand_variants_return_data_or_our_error(source_files: list[Path]) -> None:
    # Two worker processes (the suite's budget is 2 cores); each variant still runs in-process
    # there, under its own SIGALRM limit and tracemalloc cap.
    results = T.run_parallel(
        source_files,
        N_VARIANTS,
        SEED,
        jobs=JOBS,
        trace_every=TRACE_EVERY,
        time_limit_s=TIME_LIMIT_S,
        memory_cap_bytes=MEMORY_CAP,
    )
    assert len({r.index for r in results}) == N_VARIANTS >= 1000
    assert len(results) == N_VARIANTS * len(T.TARGETS)
    failures = [
        f"#{r.index} {r.label} -> {r.outcome.target}: {r.outcome.status}: {r.outcome.detail}"
        for r in results
        if r.outcome.failed
    ]
    assert not failures, f"{len(failures)} failures:\n" + "\n".join(failures[:25])
    counts = collections.Counter((r.outcome.target, r.outcome.status) for r in results)
    # Not vacuous: each consumer both got data back and refused something, and process
    # really ran the pipeline over many damaged recordings.
    for target in T.TARGETS:
        assert counts[(target, "ok")] >= 100, counts
    for target in ("process", "viewer"):
        assert counts[(target, "error")] >= 100, counts
    processed = sum(
        int(r.outcome.detail.split()[0])
        for r in results
        if r.outcome.target == "process" and r.outcome.status == "ok"
    )
    assert processed > 300, processed
    kinds = collections.Counter(r.kind for r in results if r.outcome.target == "reader")
    assert set(kinds) == set(M.WEIGHTS) and min(kinds.values()) >= 10, kinds


# --------------------------------------------------------------------------------------------
# A truncated file yields every complete message before the cut
# --------------------------------------------------------------------------------------------


def _uncompressed(sources: list[M.Source]) -> list[M.Source]:
    out = [
        s
        for s in sources
        if s.messages and all(M.chunk_compression(s.data, c) == "" for c in s.of(M.OP_CHUNK))
    ]
    if not out:
        pytest.skip("no uncompressed source recording")
    return out


def _read_file_order(data: bytes) -> list[tuple[str, int, bytes]]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", RecordingWarning)
        with Recording(io.BytesIO(data)) as rec:
            return [
                (m.topic, m.log_time_ns, m.data) for m in rec.raw_messages(log_time_order=False)
            ]


def test_message_ends_match_the_reader(sources: list[M.Source]) -> None:
    for s in _uncompressed(sources):
        ends = M.message_ends(s.data)
        assert len(ends) == len(s.messages), s.name
        assert ends == sorted(ends)


def test_every_cut_of_an_uncompressed_recording_keeps_the_complete_messages(
    sources: list[M.Source],
) -> None:
    rng = random.Random(SEED)
    checked = 0
    for s in _uncompressed(sources):
        full = _read_file_order(s.data)
        ends = M.message_ends(s.data)
        # every record boundary ± 1 and random offsets, including inside images
        cuts = {e + d for e in ends for d in (-1, 0, 1)}
        cuts |= {rng.randrange(1, len(s.data)) for _ in range(60)}
        for cut in sorted(c for c in cuts if 0 < c < len(s.data)):
            got = _read_file_order(s.data[:cut])
            expected = sum(1 for e in ends if e <= cut)
            assert got == full[:expected], (s.name, cut)
            checked += 1
    assert checked > 200


def test_cuts_of_compressed_recordings_keep_every_whole_chunk(sources: list[M.Source]) -> None:
    rng = random.Random(SEED + 1)
    compressed = [
        s
        for s in sources
        if any(M.chunk_compression(s.data, c) in ("zstd", "lz4") for c in s.of(M.OP_CHUNK))
    ]
    if not compressed:
        pytest.skip("no compressed source recording")
    checked = 0
    for s in compressed:
        full = _read_file_order(s.data)
        chunks = M.chunk_message_counts(s)
        cuts = {c.end for c in s.of(M.OP_CHUNK)}
        cuts |= {rng.randrange(1, len(s.data)) for _ in range(25)}
        for cut in sorted(c for c in cuts if 0 < c < len(s.data)):
            got = _read_file_order(s.data[:cut])
            assert got == full[: len(got)], (s.name, cut)  # a prefix: nothing garbled
            whole = sum(n for end, n in chunks if end <= cut)
            assert len(got) >= whole, (s.name, cut, len(got), whole)
            checked += 1
    assert checked > 50


# --------------------------------------------------------------------------------------------
# Hostile files: decompression bombs and zero-filled chunks
# --------------------------------------------------------------------------------------------


def _mcap_with_chunk(compression: str, payload: bytes, usize: int) -> bytes:
    """Magic, Header, one Chunk (no CRC), DataEnd, an empty Footer, magic."""
    import struct

    def rec(op: int, body: bytes) -> bytes:
        return struct.pack("<BQ", op, len(body)) + body

    def text(s: str) -> bytes:
        return struct.pack("<I", len(s)) + s.encode()

    chunk = struct.pack("<QQQI", 0, 0, usize, 0) + text(compression)
    chunk += struct.pack("<Q", len(payload)) + payload
    return b"".join([
        M.MAGIC, rec(1, text("ros2") + text("bomb")), rec(6, chunk),
        rec(15, struct.pack("<I", 0)), rec(2, struct.pack("<QQI", 0, 0, 0)), M.MAGIC,
    ])  # fmt: skip


def _zeros_zstd(n_mib: int) -> bytes:
    import zstandard

    co = zstandard.ZstdCompressor(level=1).compressobj(size=n_mib * 2**20)
    mib = bytes(2**20)
    return b"".join([co.compress(mib) for _ in range(n_mib)] + [co.flush()])


def _read_hostile(data: bytes) -> tuple[int, list[str], int]:
    """(messages, warnings, traced peak bytes) of reading ``data`` completely."""
    import tracemalloc

    tracemalloc.start()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with Recording(io.BytesIO(data)) as rec:
                n = sum(1 for _ in rec.raw_messages())
                _ = rec.topics
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert all(issubclass(w.category, RecordingWarning) for w in caught)
    return n, [str(w.message) for w in caught], peak


def test_a_zstd_bomb_is_damage_not_an_allocation() -> None:
    bomb = _zeros_zstd(600)  # 600 MiB of zeros in ~20 kB
    assert len(bomb) < 100_000
    for usize, why in (
        (600 * 2**20, r"Chunk declares 629145600 bytes uncompressed, over the 268435456 cap"),
        (2**20, r"zstd frame declares 629145600 bytes, expected at most 1048576"),
    ):
        data = _mcap_with_chunk("zstd", bomb, usize)
        for cut in (len(data), len(data) - 30, len(data) // 2):  # whole, and truncated
            n, texts, peak = _read_hostile(data[:cut])
            assert n == 0 and peak < 32 * 2**20, (usize, cut, peak)
            if cut == len(data):
                assert any(re.search(why, t) for t in texts), texts


def test_an_lz4_bomb_and_a_zeroed_chunk_are_damage() -> None:
    import lz4.frame

    bomb = lz4.frame.compress(bytes(64 * 2**20))
    n, texts, peak = _read_hostile(_mcap_with_chunk("lz4", bomb, 2**20))
    assert n == 0 and peak < 32 * 2**20
    assert any("lz4 data decodes to more than 1048576 bytes" in t for t in texts), texts
    # 64 MiB of zeros in an uncompressed chunk: opcode 0 is invalid, so one step, not 7 million
    n, texts, peak = _read_hostile(_mcap_with_chunk("", bytes(64 * 2**20), 64 * 2**20))
    assert n == 0
    assert any("invalid opcode 0x00 in chunk (chunk offset 0)" in t for t in texts), texts


def test_a_huge_index_length_in_a_consistent_summary_is_not_read(tmp_path: Path) -> None:
    # A corrupt summary whose CRC was recomputed (a buggy writer): the chunk index says its
    # message index is 1 TiB long. read(2**40) on a real file allocates up front.
    import struct
    import zlib

    import _synth as Y

    data = bytearray(Y.build(tmp_path / "src.mcap").read_bytes())
    spans, summary_start = M.record_spans(bytes(data))
    (footer,) = [s for s in spans if s.op == M.OP_FOOTER]
    pos, patched = summary_start, 0
    while pos < footer.offset:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == M.OP_CHUNK_INDEX:
            (map_len,) = struct.unpack_from("<I", data, pos + 9 + 32)
            struct.pack_into("<Q", data, pos + 9 + 36 + map_len, 2**40)
            patched += 1
        pos += 9 + length
    assert patched >= 1
    crc = zlib.crc32(data[summary_start : footer.body + 16])
    struct.pack_into("<I", data, footer.body + 16, crc)
    path = tmp_path / "huge-index.mcap"
    path.write_bytes(bytes(data))
    o = T.run_target("reader", path, tmp_path, memory_cap_bytes=64 * 2**20)
    assert o.status == "ok" and o.peak_bytes < 64 * 2**20, o
    assert o.detail.endswith("6 frames"), o
