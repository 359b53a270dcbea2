"""RecordingSource on long recordings: what is kept per processed step stays small, and every
bigger store is a cache bounded by count (issue #9, long recordings).

Measured before these bounds on the shipped default recording: ~230 kB kept per processed step
(sampled cylinder surfaces 133 kB, a raw timeline snapshot every 10 steps 23 kB, inflated
layers 14 kB, two copies of the scan 17 kB, annotated images 43 kB), i.e. ~4 GB for a 30-minute
recording; ``benchmarks/bench_long.py`` prints the figures now.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fakes  # noqa: E402

from stereoviz.ui.source import CostmapSnapshots, RecordingSource  # noqa: E402


class SpacedPerceiver(fakes.FakePerceiver):
    """The fake perceiver, saying how it samples cylinder surfaces (as FrameProcessor does)."""

    def __init__(self, spacing: float) -> None:
        super().__init__()
        self.params = SimpleNamespace(cylinder_spacing=spacing)


def spaced_pipeline(spacing: float = 0.1, perceivers: list | None = None) -> Any:
    """Like ``fakes.pipeline`` with a history-less timeline, as the viewer's pipeline is."""

    def build(rec: Any) -> tuple[SpacedPerceiver, Any]:
        from stereoviz.engine import CostmapTimeline, EngineParams
        from stereoviz.pipeline.costmap import GridSpec

        per = SpacedPerceiver(spacing)
        if perceivers is not None:
            perceivers.append(per)
        return per, CostmapTimeline(GridSpec(**fakes.GRID), EngineParams(), history=False)

    return build


def processed_source(n: int, pipeline: Any, **kw: Any) -> RecordingSource:
    src = RecordingSource(Path("x.mcap"), lambda p: fakes.FakeRecording(p, n), pipeline, **kw)
    src.start_processing()
    assert src.wait_processed(30.0)
    assert src.progress.done == n and src.progress.error is None
    return src


def lethal(costs: np.ndarray) -> int:
    return int(np.count_nonzero(costs == 254))


def test_caches_are_bounded_by_count_and_evicted_steps_come_back() -> None:
    src = processed_source(
        30, spaced_pipeline(), panel_cache_size=5, lidar_cache_size=6, costmap_cache_size=7
    )
    report = src.memory_report()
    assert {k: v[2] for k, v in report.items()} == {
        "perceptions": None,
        "annotated images": 5,
        "lidar points": 6,
        "obstacle snapshots": None,
        "inflated layers": 7,
        "decoded frames": 32,
    }
    assert report["annotated images"][0] == 5
    assert report["lidar points"][0] == 6
    assert report["inflated layers"][0] == 7
    assert report["obstacle snapshots"][0] == 30  # the history: every step
    assert report["perceptions"][0] == 30
    for i in range(30):  # evicted steps are rebuilt: re-read, re-annotated, re-inflated
        v = src.view(i)
        assert v.processed and lethal(v.costmaps["lidar"]) == i + 1
        np.testing.assert_allclose(v.lidar_points, [[i * 0.1 + 5.0, 0.0, 0.25]], atol=1e-5)
    report = src.memory_report()
    assert (report["annotated images"][0], report["lidar points"][0]) == (5, 6)
    assert report["inflated layers"][0] == 7 and report["decoded frames"][0] <= 32


def test_kept_perceptions_drop_the_sampled_surfaces_and_views_sample_them_again() -> None:
    from stereoviz.pipeline.cylinders import sample_cylinders

    src = processed_source(12, spaced_pipeline(0.1))
    for i in (0, 7, 11):
        kept = src.perception(i)
        assert kept.obstacle_points.shape == (0, 3) and kept.obstacle_index.shape == (0,)
        v = src.view(i)
        pts, idx = sample_cylinders(list(v.cylinders), 0.1)
        fresh = fakes.FakePerceiver().perceive(fakes.make_frame(i))
        np.testing.assert_array_equal(v.obstacle_points, fresh.obstacle_points)
        np.testing.assert_array_equal(v.obstacle_index, fresh.obstacle_index)
        np.testing.assert_array_equal(v.obstacle_points, pts)
        assert len(pts) > 100
    # Exactly the perception's one LiDAR point (3 float32) per step: no surfaces.
    assert src.memory_report()["perceptions"] == (12, 12 * 12, None)


class RawScanPerceiver(SpacedPerceiver):
    """Its LiDAR points are the raw scan through TF, exactly as the viewer computes them."""

    def perceive(self, frame: Any) -> Any:
        from stereoviz.ui.frame import from_raw

        per = super().perceive(frame)
        i = (frame.stamp_ns - fakes.T0_NS) // fakes.DT_NS
        return replace(per, lidar_points=from_raw(i, frame, fakes.make_tf(40)).lidar_points)


def test_a_scan_the_perception_holds_is_not_kept_twice() -> None:
    def build(rec: Any) -> tuple[Any, Any]:
        _, timeline = spaced_pipeline()(rec)
        return RawScanPerceiver(0.1), timeline

    src = processed_source(8, build)
    assert src.memory_report()["perceptions"] == (8, 8 * 12, None)
    assert src.memory_report()["lidar points"] == (8, 0, 3000)  # the same arrays, counted once
    np.testing.assert_allclose(src.view(4).lidar_points, [[5.4, 0.0, 0.25]], atol=1e-5)
    other = processed_source(8, spaced_pipeline())  # points that differ are both kept
    assert other.memory_report()["lidar points"] == (8, 8 * 12, 3000)


def test_a_spacing_that_does_not_reproduce_the_points_keeps_them() -> None:
    src = processed_source(6, spaced_pipeline(0.2))  # the fake samples at 0.1 m, not 0.2
    fresh = fakes.FakePerceiver().perceive(fakes.make_frame(3))
    np.testing.assert_array_equal(src.perception(3).obstacle_points, fresh.obstacle_points)
    np.testing.assert_array_equal(src.view(3).obstacle_points, fresh.obstacle_points)


def test_refold_without_timeline_history_matches_a_fresh_run() -> None:
    perceivers: list = []
    src = processed_source(10, spaced_pipeline(0.1, perceivers))
    before = {i: src.view(i).costmaps for i in range(10)}
    assert lethal(before[5]["lidar"]) == 6 and lethal(before[5]["stereo"]) > 0

    def band(lo: float) -> Any:
        def make(p: Any) -> Any:
            return p.with_(
                lidar=replace(p.lidar, min_obstacle_height=lo),
                stereo=replace(p.stereo, min_obstacle_height=lo),
            )

        return make

    src.set_obstacle_params(band(0.5))  # LiDAR returns at 0.25 m: none marked
    assert src.wait_processed(30.0)
    assert lethal(src.view(5).costmaps["lidar"]) == 0
    src.set_obstacle_params(band(0.0))  # back: the surfaces are sampled again for the fold
    assert src.wait_processed(30.0)
    for i in (0, 5, 9):
        for layer in ("lidar", "stereo", "fused"):
            np.testing.assert_array_equal(src.view(i).costmaps[layer], before[i][layer])
    assert set(perceivers[0].calls.values()) == {1}  # nothing perceived again


def test_viewer_pipeline_keeps_no_timeline_history(monkeypatch: pytest.MonkeyPatch) -> None:
    import stereoviz.process
    from stereoviz.ui.layout import Layout
    from stereoviz.ui.processing import default_pipeline_factory

    seen: dict[str, Any] = {}

    def fake_build(rec: Any, **kw: Any) -> tuple[None, None]:
        seen.update(kw)
        return None, None

    monkeypatch.setattr(stereoviz.process, "build_processor", fake_build)
    default_pipeline_factory(Layout())(object())
    assert seen["history"] is False


def test_snapshot_cache_is_lru_and_counts_what_it_holds() -> None:
    snaps = CostmapSnapshots(max_items=3)
    layer = np.zeros((10, 20), np.uint8)
    for i in range(4):
        snaps.put(i, {"fused": layer + i})
    assert [i in snaps for i in range(4)] == [False, True, True, True]
    snaps.get(1)  # used: now the most recent
    snaps.put(4, {"fused": layer})
    assert [i in snaps for i in range(5)] == [False, True, False, True, True]
    assert len(snaps) == 3 and snaps.raw_bytes == 3 * 200
    snaps.put(4, {"fused": layer, "lidar": layer})  # replacing a step counts it once
    assert len(snaps) == 3 and snaps.raw_bytes == 4 * 200
    np.testing.assert_array_equal(snaps.get(3)[0]["fused"], layer + 3)


def test_timeline_obstacles_now_are_the_uninflated_layers() -> None:
    from stereoviz.engine import CostmapTimeline, EngineParams
    from stereoviz.pipeline.costmap import GridSpec

    tl = CostmapTimeline(GridSpec(**fakes.GRID), EngineParams(), history=False)
    for i in range(4):
        tl.append(fakes.FakePerceiver().perceive(fakes.make_frame(i)))
    lidar, stereo, grid = tl.obstacles_now()
    layers = tl.layers_now()
    np.testing.assert_array_equal(lidar, layers.lidar_obstacles)
    np.testing.assert_array_equal(stereo, layers.stereo_obstacles)
    assert grid == layers.grid and lethal(lidar) == 4
    lidar[:] = 0  # a copy: the timeline is untouched
    assert lethal(tl.obstacles_now()[0]) == 4
