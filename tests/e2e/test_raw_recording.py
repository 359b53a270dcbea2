"""The shipped raw-camera + 3-D LiDAR recording (``recordings/raw_stereo_3d.mcap``) end to end.

``info`` says the images will be rectified and the LiDAR is a PointCloud2; the cloud hits low
boxes a 2-D scan's plane passes over and never glass; ``process`` builds a LiDAR costmap from the
cloud; the viewer draws the cloud; and depth on a raw-image recording matches its rectified twin
(same world and seed, rendered here for a few frames).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stereoviz.cli import main
from stereoviz.io.mcap_reader import Recording
from stereoviz.pipeline.transforms import transform_points

REC = Path(__file__).resolve().parents[2] / "recordings" / "raw_stereo_3d.mcap"
pytestmark = pytest.mark.skipif(not REC.exists(), reason="shipped raw recording missing")

#: The 2-D scan plane of the simulator's default rig: everything lower is invisible to it.
SCAN_PLANE_M = 0.25


@pytest.fixture(scope="module")
def clouds() -> tuple[list, list]:
    """Every cloud of the recording in odom ((N, 3) float64 each), and the ground truth."""
    with Recording(REC) as rec:
        tf = rec.tf_buffer()
        out = []
        for frame in rec.frames(rectify=False):
            c = frame.lidar
            t = tf.lookup("odom", c.frame_id, c.stamp_ns)
            out.append(np.asarray(transform_points(t, c.xyz.astype(np.float64))))
        return out, rec.ground_truth()


def test_info_says_raw_images_and_a_point_cloud_lidar(capsys: pytest.CaptureFixture) -> None:
    assert main(["info", str(REC)]) == 0
    out = capsys.readouterr().out
    for side in ("left", "right"):
        assert (
            f"/stereo/{side}/image_raw/compressed: raw → rectified by stereoviz "
            "(plumb_bob distortion, R ≠ I, K ≠ P)"
        ) in out
    assert "640 x 480 px, fx 460.00 px, baseline 0.2000 m (from P)" in out
    assert "lidar:      /velodyne_points (PointCloud2, frame velodyne): 8192 points" in out
    assert "/scan" not in out and "calibration problem" not in out


def test_cloud_hits_low_boxes_the_scan_plane_misses(clouds: tuple[list, list]) -> None:
    pts, gt = clouds
    every = np.concatenate(pts)
    low_boxes = [g for g in gt if g.class_name == "box" and g.size[2] < SCAN_PLANE_M]
    assert len(low_boxes) >= 3

    def hits(g, z_min: float) -> int:
        # points inside the object's footprint (its yaw ignored: a radius around the centre)
        r = 0.5 * min(g.size[0], g.size[1])
        near = np.hypot(every[:, 0] - g.position[0], every[:, 1] - g.position[1]) < r
        return int(
            np.count_nonzero(near & (every[:, 2] > z_min) & (every[:, 2] < g.size[2] + 0.02))
        )

    seen = [g for g in low_boxes if hits(g, 0.03) >= 5]
    assert len(seen) >= 2  # the boxes the robot drives towards in these 8 s
    assert all(g.lidar_visible for g in seen)
    # drinking glasses: beams pass through them (floor returns behind them are fine)
    glasses = [g for g in gt if g.class_name == "glass"]
    assert glasses and all(hits(g, 0.03) == 0 for g in glasses)
    assert not any(g.lidar_visible for g in glasses)


@pytest.mark.slow
def test_process_builds_the_lidar_costmap_from_the_cloud(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / "out.mcap"
    args = ["process", str(REC), "-o", str(out), "--end", "2.05", "--quiet"]
    # (one image after the other: the same detections as the default's two parallel sessions)
    assert main([*args, "--min-obstacle-height", "0.05", "--detector-mode", "sequential"]) == 0
    with Recording(REC) as rec:
        gt = rec.ground_truth()
    with out.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        counts: dict[str, int] = {}
        last = None
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/costmap/lidar":
                last = msg
    assert counts["/stereo/left/detections"] == 21 and counts["/costmap/lidar"] == 3
    assert counts["/velodyne_points"] == 21  # the input cloud is carried over
    grid = np.asarray(last.data, dtype=np.int16).reshape(last.info.height, last.info.width)
    res, ox, oy = last.info.resolution, last.info.origin.position.x, last.info.origin.position.y

    def cost_at(g) -> int:
        i, j = int((g.position[1] - oy) / res), int((g.position[0] - ox) / res)
        return int(grid[max(i - 2, 0) : i + 3, max(j - 2, 0) : j + 3].max())

    # The first box ahead (0.14 m tall) is lethal in the LiDAR layer; the floor is not.
    first = min((g for g in gt if g.class_name == "box"), key=lambda g: g.position[0])
    assert first.size[2] < SCAN_PLANE_M and cost_at(first) == 100
    assert np.count_nonzero(grid == 100) < 0.05 * grid.size


def test_viewer_draws_the_point_cloud(tmp_path: Path, clouds: tuple[list, list]) -> None:
    from stereoviz.ui.app import ViewerApp

    pts, _ = clouds
    with ViewerApp(REC, export_dir=tmp_path, port=0, pipeline_factory=lambda layout: None) as app:
        assert app.recording_name == REC.name
        app.seek_time(4.0)
        k = app.current_index
        assert k > 0
        shown = np.asarray(app.scene.lidar.points, dtype=np.float64)
        assert app.scene.lidar.visible and app.scene.state().lidar_points == len(pts[k])
        # the handle holds the cloud in odom (viser sends float16: mm at these ranges)
        assert shown.shape == pts[k].shape
        assert np.abs(shown - pts[k]).max() < 0.01


# --------------------------------------------------------------------------------------------
# Depth on raw images = depth on the rectified twin
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def twins(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``low_obstacles`` (seed 3, the shipped recording's) for 3 s at 2 Hz, rendered with and
    without --raw-images: 6 stereo pairs each."""
    root = tmp_path_factory.mktemp("twins")
    paths = root / "rect.mcap", root / "raw.mcap"
    for path, raw in zip(paths, ((), ("--raw-images",)), strict=True):
        args = ["simulate", "low_obstacles", "-o", str(path), "--duration", "3", "--seed", "3"]
        assert main([*args, "--camera-rate", "2", *raw]) == 0
    return paths


@pytest.mark.slow
def test_depth_on_raw_images_matches_the_rectified_twin(twins: tuple[Path, Path]) -> None:
    """The refined estimator (NCC on the images, so the rectified pixels themselves are
    measured) on both recordings, seeded with the same true boxes: the twin's, shifted onto the
    raw recording's rectified principal point (its P has cx 317.9, not 319.5). True boxes
    isolate the rectification from detector jitter, which moves boxes by pixels."""
    from stereoviz.models.estimator import Estimator, load_models
    from stereoviz.models.ground_truth import is_truncated
    from stereoviz.types import Detection

    depth_model, size_model = load_models(None)
    # True boxes are whole-pixel extents: σ = 1/√12 px per edge, as `evaluate --boxes gt` says
    est = {
        name: Estimator(
            method="refined",
            depth_model=depth_model,
            size_model=size_model,
            box_disparity_sigma_px=1 / np.sqrt(12),
        )
        for name in ("rect", "raw")
    }
    rel = []
    with Recording(twins[0]) as rect_rec, Recording(twins[1]) as raw_rec:
        for f_rect, f_raw in zip(rect_rec.frames(), raw_rec.frames(), strict=True):
            right = {b.object_id: b for b in f_rect.gt_right}
            left = [
                b
                for b in f_rect.gt_left
                if b.object_id in right
                and max(b.occlusion, right[b.object_id].occlusion) < 0.3
                and not is_truncated(b.box, 640, 480)
                and not is_truncated(right[b.object_id].box, 640, 480)
            ]
            pairs = [(b, right[b.object_id]) for b in left]
            got = {}
            for name, frame in (("rect", f_rect), ("raw", f_raw)):
                st = frame.stereo
                dx, dy = (st.left_info.P[:2, 2] - f_rect.stereo.left_info.P[:2, 2]).tolist()

                def dets(boxes, dx=dx, dy=dy):  # noqa: ANN001, ANN202
                    return [
                        Detection(0, b.class_name, 1.0, (b.box[0] + dx, b.box[1] + dy,
                                                         b.box[2] + dx, b.box[3] + dy))
                        for b in boxes
                    ]  # fmt: skip

                fe = est[name].estimate(
                    dets([lb for lb, _ in pairs]),
                    dets([rb for _, rb in pairs]),
                    st.left_info,
                    st.right_info,
                    left_image=st.left.data,
                    right_image=st.right.data,
                )
                got[name] = dict(zip(fe.left_indices, fe.objects, strict=True))
            for i, a in got["rect"].items():
                b = got["raw"].get(i)
                if b is not None and a.method == b.method == "refined":
                    rel.append(abs(b.depth_m - a.depth_m) / a.depth_m)
    rel = np.array(rel)
    assert len(rel) >= 20
    # mean |ΔZ|/Z (the paper's relative error) within 2 %, and most objects far closer
    assert rel.mean() < 0.02 and np.median(rel) < 0.005


@pytest.mark.slow
def test_true_boxes_of_raw_images_come_out_in_rectified_pixels(twins: tuple[Path, Path]) -> None:
    """The simulator's true boxes are in raw-image pixels; frames from the reader carry them
    moved with the images, so they sit where the rectified twin has them (up to the twin's
    other principal point and whole-pixel box extents)."""
    errors = []
    with Recording(twins[0]) as rect_rec, Recording(twins[1]) as raw_rec:
        for f_rect, f_raw in zip(rect_rec.frames(), raw_rec.frames(), strict=True):
            shift = (f_raw.stereo.left_info.P[:2, 2] - f_rect.stereo.left_info.P[:2, 2]).tolist()
            for side in ("gt_left", "gt_right"):
                twin = {b.object_id: b for b in getattr(f_rect, side)}
                for b in getattr(f_raw, side):
                    t = twin.get(b.object_id)
                    if t is None or b.occlusion > 0.3 or (t.box[2] - t.box[0]) < 6:
                        continue
                    want = np.array(t.box) + np.array(shift * 2)
                    errors.append(np.abs(np.array(b.box) - want).max())
    assert len(errors) >= 10
    assert np.median(errors) < 1.5, np.round(sorted(errors), 2)


@pytest.mark.slow
def test_a_3d_lidar_gets_a_floor_gate_unless_the_user_sets_one(tmp_path: Path) -> None:
    import warnings

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from stereoviz.errors import RecordingWarning

    def lethal(extra: list[str]) -> tuple[int, list[str]]:
        out = tmp_path / f"out{len(extra)}.mcap"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            args = ["process", str(REC), "-o", str(out), "--end", "0.55", "--quiet"]
            assert main([*args, "--layers", "lidar", *extra]) == 0
        texts = [str(w.message) for w in caught if issubclass(w.category, RecordingWarning)]
        with out.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            grids = [
                np.asarray(m.data)
                for _, ch, _, m in reader.iter_decoded_messages()
                if ch.topic == "/costmap/lidar"
            ]
        assert grids
        return int(np.count_nonzero(grids[-1] == 100)), texts

    auto, auto_warnings = lethal([])
    gated, gated_warnings = lethal(["--min-obstacle-height", "0.05"])
    floor, _ = lethal(["--min-obstacle-height", "0.0"])
    assert any("3-D PointCloud2" in t and "below 0.05 m" in t for t in auto_warnings)
    assert not any("3-D PointCloud2" in t for t in gated_warnings)
    assert auto == gated
    assert floor > 1.5 * auto  # a 0.0 gate marks the floor around the robot too


@pytest.mark.slow
def test_process_draws_annotations_on_the_raw_image(tmp_path: Path) -> None:
    """Detections are made on the rectified pair; Foxglove overlays the annotations on the
    recorded raw image, so their outlines are mapped back through the lens."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from stereoviz.pipeline.rectify import unrectify_box
    from stereoviz.process import process_recording
    from stereoviz.types import Detection

    class CornerBoxes:  # an object near the top-left corner, where the lens bends most
        def detect_pair(self, left, right):  # noqa: ANN001, ANN201
            # D = 40 px: near enough for a box whose bottom edge is row 350 to stand on the
            # floor (at 20 px the estimator drops it as standing under the floor).
            return (
                [Detection(0, "box", 0.9, (60.0, 300.0, 110.0, 350.0))],
                [Detection(0, "box", 0.9, (20.0, 300.0, 70.0, 350.0))],
            )

    out = tmp_path / "out.mcap"
    process_recording(
        REC, out, end_s=0.25, detector=CornerBoxes(), method="analytic", progress=False
    )
    with Recording(REC) as rec:
        frame = next(iter(rec.frames()))
    assert frame.raw_left_info is not None
    want = unrectify_box((60.0, 300.0, 110.0, 350.0), frame.raw_left_info, frame.stereo.left_info.P)
    with out.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        ann = next(
            m for _, ch, _, m in reader.iter_decoded_messages() if ch.topic.endswith("annotations")
        )
    xs = [p.x for p in ann.points[0].points]
    ys = [p.y for p in ann.points[0].points]
    got = (min(xs), min(ys), max(xs), max(ys))
    assert np.allclose(got, want, atol=1e-3)
    assert np.abs(np.subtract(got, (60.0, 300.0, 110.0, 350.0))).max() > 3.0  # moved visibly
