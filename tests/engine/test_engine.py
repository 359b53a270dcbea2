"""The per-frame pipeline on a hand-built frame: exact cylinder placement, LiDAR in odom,
costmap history replay equal to the live layers."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.engine import CostmapTimeline, EngineParams, FrameProcessor, grid_for_path
from stereoviz.io.frames import SensorFrame
from stereoviz.models.estimator import Estimator
from stereoviz.pipeline.costmap import LETHAL_OBSTACLE
from stereoviz.pipeline.transforms import TfBuffer, quaternion_from_euler
from stereoviz.types import CameraInfo, Detection, ImageFrame, LaserScan, StereoPair, Transform

FX, B, CX, CY = 500.0, 0.2, 320.0, 240.0
T0 = 1_000_000_000


class ListDetector:
    """A stand-in for the ONNX detector: returns the boxes it was given, per call."""

    def __init__(self, left: list[Detection], right: list[Detection]) -> None:
        self.left, self.right = left, right

    def detect_pair(self, l_img, r_img):  # noqa: ANN001, ANN201
        return list(self.left), list(self.right)

    def detect(self, img):  # noqa: ANN001, ANN201
        return list(self.left)


def _info(frame: str, tx: float) -> CameraInfo:
    P = np.array([[FX, 0, CX, tx], [0, FX, CY, 0], [0, 0, 1, 0]], dtype=float)
    K = P[:, :3].copy()
    return CameraInfo(T0, frame, 640, 480, "plumb_bob", np.zeros(5), K, np.eye(3), P)


def _tf(robot_x: float) -> TfBuffer:
    tf = TfBuffer()
    q_opt = quaternion_from_euler(-np.pi / 2, 0.0, -np.pi / 2)  # body → optical (REP 103)
    tf.add(
        Transform(
            0,
            "base_link",
            "camera_left",
            np.array([0.0, 0.1, 0.5]),
            np.array([0, 0, 0, 1.0]),
            static=True,
        )
    )  # noqa: E501
    tf.add(Transform(0, "camera_left", "camera_left_optical", np.zeros(3), q_opt, static=True))
    tf.add(
        Transform(
            0,
            "base_link",
            "laser",
            np.array([0.0, 0.0, 0.25]),
            np.array([0, 0, 0, 1.0]),
            static=True,
        )
    )  # noqa: E501
    for t in (0, 2 * T0):
        tf.add(
            Transform(
                t, "odom", "base_link", np.array([robot_x, 0.0, 0.0]), np.array([0, 0, 0, 1.0])
            )
        )  # noqa: E501
    return tf


def _frame(scan_range: float = 3.0) -> SensorFrame:
    img = np.zeros((480, 640, 3), dtype=np.uint8)
    left = ImageFrame(T0, "camera_left_optical", "rgb8", img)
    right = ImageFrame(T0, "camera_right_optical", "rgb8", img)
    stereo = StereoPair(
        T0, left, right, _info("camera_left_optical", 0.0), _info("camera_right_optical", -FX * B)
    )
    ranges = np.full(8, np.inf, dtype=np.float32)
    ranges[0] = scan_range  # straight ahead
    scan = LaserScan(
        T0,
        "laser",
        0.0,
        2 * np.pi * 7 / 8,
        2 * np.pi / 8,
        0.0,
        0.1,
        0.1,
        10.0,
        ranges,
        np.zeros(0, np.float32),
    )  # noqa: E501
    return SensorFrame(T0, stereo, scan, None)


def _processor(robot_x: float = 1.0) -> FrameProcessor:
    # An object whose box centre sits on the principal point, disparity 25 px → Z = 4 m.
    lbox = (300.0, 200.0, 340.0, 280.0)
    rbox = (275.0, 200.0, 315.0, 280.0)
    det = ListDetector([Detection(0, "bottle", 0.9, lbox)], [Detection(0, "bottle", 0.88, rbox)])
    return FrameProcessor(detector=det, estimator=Estimator(method="analytic"), tf=_tf(robot_x))


def test_perceive_places_cylinder_where_pinhole_says() -> None:
    per = _processor(robot_x=1.0).perceive(_frame())
    (est,) = per.estimates
    assert est.disparity_px == pytest.approx(25.0)
    assert est.depth_m == pytest.approx(FX * B / 25.0)
    # Optical (0, 0, 4) → camera_left body (4, 0, 0) → base (4, 0.1, 0.5) → odom x + 1.
    assert np.allclose(est.position_odom, [5.0, 0.1, 0.5])
    (cyl,) = per.cylinders
    assert np.allclose(cyl.center, [5.0, 0.1, 0.0])
    assert cyl.radius == pytest.approx(0.5 * 40 * 4.0 / FX)
    assert cyl.height == pytest.approx(80 * 4.0 / FX)
    assert per.obstacle_points.dtype == np.float32 and len(per.obstacle_points) > 100
    assert np.allclose(per.camera_origin, [1.0, 0.1, 0.5])


def test_an_estimate_under_the_floor_makes_no_cylinder_and_says_why() -> None:
    # The bottle of _processor, plus a false "box" along the bottom edge: D = 10 px (10 m),
    # 270 px = 5.4 m wide, so its front is 7.3 m away, but its bottom row (480) meets the
    # floor 0.5 / (240 / 500) = 1.04 m ahead: 7.0 times as far.
    lbox, rbox = (300.0, 200.0, 340.0, 280.0), (275.0, 200.0, 315.0, 280.0)
    left = [Detection(0, "bottle", 0.9, lbox), Detection(10, "box", 0.5, (20.0, 396, 290, 480))]
    right = [Detection(0, "bottle", 0.88, rbox), Detection(10, "box", 0.5, (10.0, 396, 280, 480))]
    proc = FrameProcessor(
        detector=ListDetector(left, right), estimator=Estimator(method="analytic"), tf=_tf(1.0)
    )
    per = proc.perceive(_frame())
    assert [e.class_name for e in per.estimates] == ["bottle"] and len(per.cylinders) == 1
    assert per.unmatched_left == [1]
    (why,) = per.unmatched_reasons
    assert (
        why.startswith("under the floor: estimated 10.00 m away") and "(7.0x, limit 1.75x)" in why
    )


def test_perceive_lidar_in_odom() -> None:
    per = _processor(robot_x=1.0).perceive(_frame(scan_range=3.0))
    assert per.lidar_points.shape == (1, 3)  # inf rays are not points (inf_is_valid False)
    assert np.allclose(per.lidar_points[0], [4.0, 0.0, 0.25], atol=1e-6)
    assert np.allclose(per.lidar_origin, [1.0, 0.0, 0.25])


def test_timeline_marks_and_replays_from_snapshots() -> None:
    proc = _processor(robot_x=1.0)
    params = EngineParams(snapshot_every=3)
    grid = grid_for_path(np.array([[1.0, 0.0]]), params)
    tl = CostmapTimeline(grid, params)
    live = []
    for k in range(7):
        per = proc.perceive(_frame(scan_range=2.0 + 0.5 * (k % 3)))
        tl.append(per)
        live.append(tl.layers_now())
    for k in range(7):
        replay = tl.layers_at(k)
        assert np.array_equal(replay.lidar_obstacles, live[k].lidar_obstacles), k
        assert np.array_equal(replay.fused, live[k].fused), k
    # The LiDAR hit at x = 1 + 2 m (odom), y = 0 is lethal in the LiDAR layer.
    mx, my, ok = grid.world_to_map(3.0, 0.0)
    assert ok and live[0].lidar_obstacles[my, mx] == LETHAL_OBSTACLE
    with pytest.raises(IndexError, match="frame 9 not processed"):
        tl.layers_at(9)


def test_missing_tf_is_a_note_not_a_crash() -> None:
    tf = TfBuffer()
    proc = FrameProcessor(
        detector=ListDetector([], []), estimator=Estimator(method="analytic"), tf=tf
    )
    with pytest.warns(UserWarning, match="TF odom <- camera_left_optical"):
        per = proc.perceive(_frame())
    assert per.camera_pose is None and per.cylinders == []
    assert any("camera_left_optical" in n for n in per.notes)


def test_timeline_without_history_keeps_only_the_current_layers() -> None:
    from stereoviz.engine import Perception
    from stereoviz.pipeline.costmap import GridSpec

    params = EngineParams()
    grid = GridSpec(0.05, 80, 80, -2.0, -2.0)

    def per(i: int) -> Perception:
        pts = np.array([[0.5 + 0.1 * i, 0.3, 0.1]], dtype=np.float32)
        return Perception(
            stamp_ns=i, left_detections=[], right_detections=[], estimates=[],
            unmatched_left=[], unmatched_right=[], cylinders=[],
            obstacle_points=np.zeros((0, 3), np.float32), obstacle_index=np.zeros(0, np.int64),
            lidar_points=pts, lidar_origin=np.zeros(3), camera_origin=None, robot_pose=None,
            camera_pose=None, comparison=None, notes=[], timings={},
        )  # fmt: skip

    full, flat = CostmapTimeline(grid, params), CostmapTimeline(grid, params, history=False)
    for i in range(25):
        assert full.append(per(i)) == flat.append(per(i)) == i
    assert len(full) == len(flat) == 25
    assert np.array_equal(full.layers_now().fused, flat.layers_now().fused)
    assert np.array_equal(full.layers_at(24).lidar, flat.layers_at(24).lidar)
    assert flat._perceptions == [] and flat._snapshots == {}
    full.layers_at(3)  # replayed from history
    with pytest.raises(IndexError, match="kept without history"):
        flat.layers_at(3)


@pytest.mark.parametrize("accepts_mono", [False, True])
def test_mono_frames_reach_a_mono_detector_uncopied(accepts_mono: bool) -> None:
    seen: list[tuple[int, ...]] = []

    class Spy(ListDetector):
        def detect_pair(self, l_img, r_img):  # noqa: ANN001, ANN201
            seen.extend([l_img.shape, r_img.shape])
            if accepts_mono:
                assert l_img is grey  # the frame's own array, no copy
            else:
                assert np.array_equal(l_img, np.repeat(grey[..., None], 3, axis=2))
            return super().detect_pair(l_img, r_img)

    Spy.accepts_mono = accepts_mono
    proc = _processor()
    proc.detector = Spy(proc.detector.left, proc.detector.right)
    frame = _frame()
    grey = np.arange(480 * 640, dtype=np.uint32).reshape(480, 640).astype(np.uint8)
    left = ImageFrame(T0, "camera_left_optical", "mono8", grey)
    right = ImageFrame(T0, "camera_right_optical", "mono8", grey.copy())
    stereo = StereoPair(T0, left, right, frame.stereo.left_info, frame.stereo.right_info)
    dets = proc.detect(SensorFrame(T0, stereo, frame.lidar, None))
    assert seen == ([(480, 640)] * 2 if accepts_mono else [(480, 640, 3)] * 2)
    assert [d.class_name for d in dets.left] == ["bottle"]
