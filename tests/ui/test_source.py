"""RecordingSource: raw frames at once, each frame processed once, costmap snapshots per step."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fakes  # noqa: E402

from stereoviz.ui.source import CostmapSnapshots, RecordingSource  # noqa: E402


def open_source(n: int = 20, pipeline=None, **kw) -> tuple[RecordingSource, list]:  # noqa: ANN001
    recs: list = []

    def opener(path: Path) -> fakes.FakeRecording:
        rec = fakes.FakeRecording(path, n)
        recs.append(rec)
        return rec

    return RecordingSource(Path("x.mcap"), opener, pipeline, **kw), recs


def lethal(costs: np.ndarray) -> int:
    return int(np.count_nonzero(costs == 254))


def test_timeline_math() -> None:
    src, _ = open_source(20)
    assert src.n_frames == 20
    assert src.duration_s == pytest.approx(1.9)
    assert src.time_of(5) == pytest.approx(0.5)
    assert src.index_at(0.0) == 0
    assert src.index_at(0.55) == 5  # the frame at or just before t
    assert src.index_at(0.6) == 6
    assert src.index_at(-3.0) == 0 and src.index_at(99.0) == 19
    assert src.index_of_stamp(fakes.T0_NS + 3 * fakes.DT_NS) == 3
    assert src.index_of_stamp(fakes.T0_NS + 1) is None


def test_raw_view_places_lidar_through_tf() -> None:
    src, _ = open_source(20)
    v = src.view(10)  # robot at x = 1.0 m; the one finite beam (5 m, angle 0) hits x = 6
    assert not v.processed
    np.testing.assert_allclose(v.lidar_points, [[6.0, 0.0, 0.25]], atol=1e-5)
    np.testing.assert_allclose(v.robot_pose[:3, 3], (1.0, 0.0, 0.0))
    np.testing.assert_allclose(v.camera_pose[:3, 3], (1.1, 0.1, 0.55))
    # Optical z (forward) is the robot's +x.
    np.testing.assert_allclose(v.camera_pose[:3, 2], (1.0, 0.0, 0.0), atol=1e-12)
    assert v.left_image is not None and v.left_info is not None and v.left_info.fx == 460.0


def test_robot_path_exists_before_processing() -> None:
    src, _ = open_source(20)
    np.testing.assert_allclose(src.path_until(4)[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4])


def test_raw_cache_is_bounded_and_reused() -> None:
    src, recs = open_source(20, raw_cache_size=4)
    reader = recs[0]
    src.raw(3)
    src.raw(3)
    assert reader.reads == 1
    for i in range(8):
        src.raw(i)
    before = reader.reads
    src.raw(0)  # evicted: read again
    assert reader.reads == before + 1
    with pytest.raises(IndexError, match="frame index 20 outside 0..19"):
        src.raw(20)


def test_every_frame_processed_once_and_snapshots_per_step() -> None:
    perceivers: list[fakes.FakePerceiver] = []
    src, _ = open_source(20, fakes.pipeline(perceivers))
    src.start_processing()
    assert src.wait_processed(30.0)
    assert src.progress.done == 20 and src.progress.error is None and not src.progress.running
    assert len(perceivers) == 1 and len(perceivers[0].calls) == 20
    assert set(perceivers[0].calls.values()) == {1}  # each frame exactly once
    # Scrubbing backwards: frame i shows the costmap the robot had then (i + 1 LiDAR
    # returns marked so far), not the final one.
    for i in (19, 3, 0, 11):
        v = src.view(i)
        assert v.processed
        assert lethal(v.costmaps["lidar"]) == i + 1
        assert v.grid.width == 120 and v.grid.resolution == 0.05
        assert len(v.cylinders) == 1 and v.comparison is not None
    assert set(perceivers[0].calls.values()) == {1}  # viewing processed nothing again
    raw, stored = src.snapshot_bytes()
    assert raw == 20 * 4 * 120 * 100 and stored * 10 < raw


def test_snapshot_misses_replay_from_the_timeline() -> None:
    src, _ = open_source(20, fakes.pipeline())
    src.start_processing()
    assert src.wait_processed(30.0)
    src.snapshots.clear()  # as after a change of inflation: rebuilt per step on demand
    layers, grid = src.costmaps(13)
    assert lethal(layers["lidar"]) == 14 and grid.height == 100
    assert 13 in src.snapshots and 12 not in src.snapshots


def test_inflation_change_reinflates_without_perceiving() -> None:
    from stereoviz.pipeline.inflation import InflationParams

    perceivers: list[fakes.FakePerceiver] = []
    src, _ = open_source(10, fakes.pipeline(perceivers))
    src.start_processing()
    assert src.wait_processed(30.0)
    narrow = src.view(9).costmaps["lidar"]
    gen = src.costmap_generation
    src.set_inflation(InflationParams(inflation_radius=1.0, cost_scaling_factor=1.0))
    assert src.costmap_generation == gen + 1
    wide = src.view(9).costmaps["lidar"]
    assert lethal(wide) == lethal(narrow) == 10
    assert np.count_nonzero(wide) > np.count_nonzero(narrow)  # a wider inflated ring
    assert set(perceivers[0].calls.values()) == {1}


def test_height_band_change_refolds_without_perceiving() -> None:
    from dataclasses import replace

    perceivers: list[fakes.FakePerceiver] = []
    src, _ = open_source(10, fakes.pipeline(perceivers))
    src.start_processing()
    assert src.wait_processed(30.0)
    assert lethal(src.view(5).costmaps["lidar"]) == 6
    gen = src.costmap_generation
    # LiDAR returns are at 0.25 m: a band starting at 0.5 m marks none of them.
    src.set_obstacle_params(lambda p: p.with_(lidar=replace(p.lidar, min_obstacle_height=0.5)))
    assert src.wait_processed(30.0)
    assert src.costmap_generation == gen + 1
    assert lethal(src.view(5).costmaps["lidar"]) == 0
    assert set(perceivers[0].calls.values()) == {1}


def test_history_uses_the_previous_seconds() -> None:
    src, _ = open_source(20, fakes.pipeline())
    src.start_processing()
    assert src.wait_processed(30.0)
    hist = src.history(10, 0.3)  # frames 7, 8, 9: the raw scan's 5 m return
    np.testing.assert_allclose(hist[:, 0], [5.7, 5.8, 5.9], atol=1e-5)
    assert src.history(0, 5.0).shape == (0, 3)
    assert src.history(10, 0.0).shape == (0, 3)


def test_raw_view_works_while_processing_is_blocked() -> None:
    gate = threading.Event()
    src, _ = open_source(20, fakes.pipeline(delay=gate))
    src.start_processing()
    try:
        v = src.view(7)  # the worker is stuck on frame 0: raw data still comes
        assert not v.processed and len(v.lidar_points) == 1
        assert src.progress.running and src.progress.done == 0
    finally:
        gate.set()
    assert src.wait_processed(30.0)
    assert src.view(7).processed


def test_restart_drops_old_results() -> None:
    src, _ = open_source(10, fakes.pipeline())
    src.start_processing()
    assert src.wait_processed(30.0)
    gen = src.progress.generation
    gate = threading.Event()
    src.start_processing(fakes.pipeline(delay=gate))
    assert src.progress.generation == gen + 1
    assert src.perception(3) is None and not src.view(3).processed
    gate.set()
    assert src.wait_processed(30.0)
    assert src.perception(3) is not None


def test_worker_error_is_reported_not_raised() -> None:
    from stereoviz.errors import ModelError

    def broken(rec: object) -> tuple:
        raise ModelError("stereoviz/assets/detector.onnx: not found")

    src, _ = open_source(5, broken)
    src.start_processing()
    assert src.wait_processed(30.0)
    assert src.progress.error == "ModelError: stereoviz/assets/detector.onnx: not found"
    assert not src.view(2).processed  # raw viewing goes on


def test_snapshots_round_trip_and_compress() -> None:
    snaps = CostmapSnapshots()
    grid = np.zeros((200, 300), dtype=np.uint8)
    grid[50:60, 100:180] = 254
    snaps.put(4, {"fused": grid}, "spec")
    back, spec = snaps.get(4)
    np.testing.assert_array_equal(back["fused"], grid)
    assert spec == "spec"
    assert 4 in snaps and 5 not in snaps and snaps.get(5) == ({}, None)
    assert snaps.stored_bytes * 20 < snaps.raw_bytes


def test_through_the_real_reader(tmp_path: Path) -> None:
    """The project's writer and reader: raw access by stamp, sequential reads, processing."""
    from stereoviz.io.mcap_reader import Recording

    path = fakes.write_recording(tmp_path / "drive.mcap", 15)
    src = RecordingSource(path, lambda p: Recording(p), fakes.pipeline())
    try:
        assert src.n_frames == 15
        assert src.duration_s == pytest.approx(1.4)
        v = src.view(7)
        np.testing.assert_allclose(v.lidar_points, [[5.7, 0.0, 0.25]], atol=1e-4)
        np.testing.assert_allclose(v.robot_pose[:3, 3], (0.7, 0.0, 0.0), atol=1e-9)
        assert v.left_image.data.shape == (48, 64, 3)
        for i in (8, 9, 10, 2):  # on from 7, then a seek back
            assert src.raw(i).stamp_ns == fakes.T0_NS + i * fakes.DT_NS
        src.start_processing()
        assert src.wait_processed(30.0)
        assert src.progress.done == 15 and src.progress.error is None
        assert src.view(14).processed
    finally:
        src.close()


def test_processed_steps_are_drawn_from_the_caches() -> None:
    src, recs = open_source(12, fakes.pipeline())
    src.start_processing()
    assert src.wait_processed(30.0)
    reader = recs[0]  # the random-access reader (recs[1] is the worker's own)
    before = reader.reads
    for i in (11, 0, 6):
        v = src.view(i)
        assert v.processed and v.left_image is None
        assert v.left_panel.shape == (360, 480, 3) and v.right_panel.shape == (360, 480, 3)
        np.testing.assert_allclose(v.lidar_points, [[i * 0.1 + 5.0, 0.0, 0.25]], atol=1e-5)
        assert v.left_info is not None and v.left_info.fx == 460.0
    assert reader.reads == before  # no frame read or decoded for a processed step
    src.set_class_colors({"bottle": "#ff0000"})  # new colours: images drawn again from raw
    assert src.view(6).left_image is not None and reader.reads == before + 1
    assert src.view(6).left_image is None and reader.reads == before + 1  # cached again
