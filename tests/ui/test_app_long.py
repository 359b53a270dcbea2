"""The viewer while a long recording processes: the recording-wide totals and the plot are a
pass over every processed frame (~0.2 s at 18,000 frames, measured on the shipped recording's
perceptions repeated), so they are redone at most a tenth of the time instead of on every step
and progress tick, all under the session lock that steps and seeks wait for."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fakes  # noqa: E402

import stereoviz.ui.app as app_module  # noqa: E402
from stereoviz.ui.app import ViewerApp  # noqa: E402


@pytest.fixture()
def app(tmp_path: Path) -> Iterator[ViewerApp]:
    viewer = fakes.fake_recording_viewer(tmp_path, 20, lambda layout: fakes.pipeline())
    try:
        assert viewer.source is not None and viewer.source.wait_processed(30.0)
        yield viewer
    finally:
        viewer.stop()


def counting(monkeypatch: pytest.MonkeyPatch, name: str) -> list[int]:
    calls: list[int] = []
    real = getattr(app_module.cmp, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(app_module.cmp, name, wrapper)
    return calls


def test_totals_wait_their_turn_while_processing_runs(
    app: ViewerApp, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = counting(monkeypatch, "recording_counts")
    monkeypatch.setattr(app_module, "_next_due", lambda started: float("inf"))  # never due
    src = app.source
    assert src is not None
    with app._lock:  # the clock thread stays out of the count
        app.show(3)
        app._totals_due = 0.0  # due now
        first = len(calls)
        src.progress.running = True  # as while the worker runs: new frames on every step
        for k in range(8):
            src.progress.done = 21 + k
            app.step(+1)
        assert len(calls) == first + 1  # one pass, then it waits its turn
        assert "frame 12 / 20" in app.panel.time_status.content  # the steps went on
        src.progress.running = False  # finished: the totals are brought up to date at once
        src.progress.done = 40
        app.step(+1)
        assert len(calls) == first + 2


def test_a_restart_is_never_held_back(app: ViewerApp, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = counting(monkeypatch, "recording_counts")
    monkeypatch.setattr(app_module, "_next_due", lambda started: float("inf"))
    src = app.source
    assert src is not None
    with app._lock:
        src.progress.running = True
        src.progress.done = 25
        app.show(1)
        n = len(calls)
        src.progress.generation += 1  # reprocessing from scratch: old totals are wrong
        app.show(2)
        assert len(calls) == n + 1


def test_plot_updates_wait_their_turn_too(app: ViewerApp, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = counting(monkeypatch, "plot_series")
    monkeypatch.setattr(app_module, "_next_due", lambda started: float("inf"))
    src = app.source
    assert src is not None
    with app._lock:
        app._update_progress(force=True)
        app._plot_due = 0.0  # due now
        n = len(calls)
        src.progress.running = True
        for k in range(5):
            src.progress.done = 30 + k
            app._update_progress()
        assert len(calls) == n + 1  # one pass, then it waits its turn
        src.progress.running = False
        src.progress.done = 50
        app._update_progress()
        assert len(calls) == n + 2


def test_next_due_keeps_a_tenth_of_the_time() -> None:
    started = time.perf_counter() - 0.05  # a pass that took 50 ms
    due = app_module._next_due(started)
    assert due - time.perf_counter() == pytest.approx(0.45, abs=0.02)
