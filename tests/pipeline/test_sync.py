"""Stereo pairing (batch and streaming) and nearest-in-time association."""

from __future__ import annotations

import random

import pytest

from stereoviz.pipeline.sync import (
    DEFAULT_TOLERANCE_NS,
    NearestBuffer,
    StereoPairer,
    nearest,
    pair_stereo,
)


def test_pairs_within_tolerance_and_reports_the_rest():
    left = [0, 100, 200, 300]
    right = [2, 98, 250, 301, 500]
    m = pair_stereo(left, right, tolerance_ns=10)
    assert m.pairs == [(0, 0), (1, 1), (3, 3)]
    assert m.unpaired_left == [2]
    assert m.unpaired_right == [2, 4]


def test_one_to_one_mutual_nearest():
    # right 5 is nearer to left 8 (3) than to left 0 (5): left 0 stays unpaired
    m = pair_stereo([0, 8], [5], tolerance_ns=10)
    assert m.pairs == [(1, 0)] and m.unpaired_left == [0] and m.unpaired_right == []
    # and symmetrically for the right side
    m = pair_stereo([5], [0, 8], tolerance_ns=10)
    assert m.pairs == [(0, 1)] and m.unpaired_right == [0]


def test_tie_goes_to_the_earlier_frame():
    m = pair_stereo([0], [-5, 5], tolerance_ns=10)
    assert m.pairs == [(0, 0)] and m.unpaired_right == [1]


def test_unsorted_input_indices_map_back():
    m = pair_stereo([300, 0, 100], [101, 299, 1], tolerance_ns=5)
    assert m.pairs == [(1, 2), (2, 0), (0, 1)]  # ordered by left stamp


def test_tolerance_is_inclusive_and_default_is_15_ms():
    assert pair_stereo([0], [10], tolerance_ns=10).pairs == [(0, 0)]
    assert pair_stereo([0], [11], tolerance_ns=10).pairs == []
    assert DEFAULT_TOLERANCE_NS == 15_000_000
    # 30 Hz with 5 ms software-sync jitter pairs every frame with its own partner
    left = [i * 33_333_333 for i in range(30)]
    right = [t + (5_000_000 if i % 2 else -5_000_000) for i, t in enumerate(left)]
    assert pair_stereo(left, right).pairs == [(i, i) for i in range(30)]


def _stream(left, right, tol, max_pending=64):
    """Feed both sides interleaved by stamp, as a recording delivers them."""
    events = sorted(
        [(s, 0, i) for i, s in enumerate(left)] + [(s, 1, j) for j, s in enumerate(right)]
    )
    p: StereoPairer[int] = StereoPairer(tol, max_pending=max_pending)
    out = []
    for s, side, i in events:
        out += p.push_left(s, i) if side == 0 else p.push_right(s, i)
    out += p.finish()
    return out


@pytest.mark.parametrize("seed", range(20))
def test_streaming_equals_batch(seed):
    rng = random.Random(seed)
    left = sorted(rng.randrange(0, 2000) for _ in range(rng.randrange(0, 40)))
    right = sorted(rng.randrange(0, 2000) for _ in range(rng.randrange(0, 40)))
    tol = rng.choice([0, 5, 20, 60])
    batch = pair_stereo(left, right, tol)
    events = _stream(left, right, tol)
    pairs = sorted((e.left[1], e.right[1]) for e in events if e.kind == "pair")
    assert pairs == sorted(batch.pairs)
    assert sorted(e.left[1] for e in events if e.kind == "left") == batch.unpaired_left
    assert sorted(e.right[1] for e in events if e.kind == "right") == batch.unpaired_right


def test_streaming_holds_only_undecided_frames():
    p: StereoPairer[str] = StereoPairer(10)
    assert p.push_left(100, "l0") == []  # a right frame may still come
    assert p.push_right(101, "r0") == []  # a nearer left may still come (left 100 < right 101)
    ev = p.push_left(200, "l1")  # now l0/r0 are settled
    assert [(e.kind, e.left, e.right) for e in ev] == [("pair", (100, "l0"), (101, "r0"))]
    assert p.pending == 1


def test_a_stalled_camera_forces_decisions_after_max_pending():
    p: StereoPairer[int] = StereoPairer(10, max_pending=3)
    events = []
    for i in range(6):
        events += p.push_left(i * 100, i)
    assert [e.kind for e in events] == ["left", "left", "left"]
    assert p.pending == 3


def test_negative_tolerance_is_rejected():
    with pytest.raises(ValueError, match="tolerance_ns: expected >= 0, got -1"):
        StereoPairer(-1)


def test_nearest():
    stamps = [0, 10, 20, 30]
    assert nearest(stamps, 14, 10) == 1
    assert nearest(stamps, 15, 10) == 1  # tie → earlier
    assert nearest(stamps, 41, 10) is None
    assert nearest(stamps, 40, 10) == 3
    assert nearest(stamps, -10, 10) == 0
    assert nearest([], 5, 100) is None
    with pytest.raises(ValueError, match="max_dt_ns: expected >= 0"):
        nearest(stamps, 0, -1)


def test_nearest_buffer_settles_once_a_later_sample_cannot_be_nearer():
    buf: NearestBuffer[str] = NearestBuffer(50)
    assert not buf.settled(100)  # nothing seen yet
    buf.push(80, "a")
    assert buf.best(100) == "a"
    assert not buf.settled(100)  # a sample in (100, 120) would be nearer
    buf.push(115, "b")
    assert buf.best(100) == "b" and buf.settled(100)
    assert buf.best(300) is None and not buf.settled(300)
    buf.push(400, "c")
    assert buf.settled(300)  # no sample within 50 of 300 can come any more
    buf.prune(200)  # nothing before 150 can match a stamp >= 200
    assert len(buf) == 1 and buf.best(400) == "c"
