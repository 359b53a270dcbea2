"""background_map: order, bounded look-ahead, errors at their position, clean shutdown."""

from __future__ import annotations

import threading
import time

import pytest

from stereoviz.background import background_map


def _stage_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("stereoviz-")]


def test_results_in_order_and_chained_stages():
    squares = background_map(lambda x: x * x, background_map(None, range(50), name="read"))
    assert list(squares) == [x * x for x in range(50)]
    assert _stage_threads() == []


def test_look_ahead_is_bounded_by_depth():
    produced = []

    def items():
        for i in range(100):
            produced.append(i)
            yield i

    it = background_map(None, items(), depth=3)
    assert next(it) == 0
    time.sleep(0.2)  # let the worker run ahead as far as it can
    # One yielded, three queued, one more taken from items and waiting to be put.
    assert len(produced) <= 5
    it.close()
    assert _stage_threads() == []


def test_error_in_worker_raised_after_earlier_results():
    def fn(x: int) -> int:
        if x == 3:
            raise ValueError("frame 3 is bad")
        return x

    got = []
    with pytest.raises(ValueError, match="frame 3 is bad"):
        for v in background_map(fn, range(10)):
            got.append(v)
    assert got == [0, 1, 2]
    assert _stage_threads() == []


def test_error_in_upstream_iteration_propagates_through_two_stages():
    def items():
        yield 1
        raise OSError("disk went away")

    got = []
    with pytest.raises(OSError, match="disk went away"):
        for v in background_map(lambda x: x + 1, background_map(None, items())):
            got.append(v)
    assert got == [2]
    assert _stage_threads() == []


def test_closing_early_stops_both_stages_and_closes_the_source():
    closed = threading.Event()

    def endless():
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.set()

    it = background_map(lambda x: -x, background_map(None, endless(), name="read"))
    assert [next(it) for _ in range(5)] == [0, -1, -2, -3, -4]
    it.close()
    assert closed.wait(2.0), "the source generator was not closed"
    assert _stage_threads() == []


def test_depth_must_be_positive():
    with pytest.raises(ValueError, match="depth: expected >= 1"):
        list(background_map(None, [1], depth=0))
