"""Recordings with the topic layouts of real stereo cameras: discovery, rectification state,
frames; mono cameras through the detector; a 3-D LiDAR through the costmap's height gates.

Each recording is written with stereoviz's own RecordingWriter, using the names the drivers
publish: ZED (zed-ros2-wrapper), RealSense (realsense-ros, infra1/infra2, mono8), OAK-D
(depthai-ros driver: ``/oak/left/image_raw`` raw, ``/oak/left_rect/image_raw`` rectified),
``stereo_image_proc`` (``image_rect_color`` beside the raw camera's ``camera_info``), EuRoC-style
``cam0``/``cam1``, as Image and CompressedImage.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereoviz.engine import CostmapTimeline, EngineParams, FrameProcessor, grid_for_path
from stereoviz.errors import RecordingError
from stereoviz.io import ros_encode
from stereoviz.io.info import format_text, summarize
from stereoviz.io.mcap_reader import Recording
from stereoviz.io.mcap_writer import RecordingWriter
from stereoviz.models.estimator import Estimator
from stereoviz.pipeline.costmap import FREE_SPACE, LETHAL_OBSTACLE, ObstacleLayerParams
from stereoviz.pipeline.rectify import needs_rectification
from stereoviz.pipeline.transforms import quaternion_from_euler
from stereoviz.types import CameraInfo, ImageFrame, PointCloud, Transform

W, H = 64, 48
FX, BASELINE = 48.0, 0.12
T0 = 1_000_000_000
DT = 100_000_000
N_FRAMES = 2


def _P(side: str) -> np.ndarray:
    return np.array(
        [[FX, 0, 32.0, 0.0 if side == "left" else -FX * BASELINE], [0, FX, 24.0, 0], [0, 0, 1, 0]]
    )


def calibration(side: str, kind: str, frame: str = "") -> CameraInfo:
    """``kind``: ``rect`` (D = 0, R = I, K = P), ``raw`` (plumb_bob lens, R ≠ I), ``raw8``
    (OAK-D's rational_polynomial, 8 coefficients) or ``fisheye`` (equidistant)."""
    frame = frame or f"{side}_camera_optical_frame"
    P = _P(side)
    if kind == "rect":
        return CameraInfo(0, frame, W, H, "plumb_bob", np.zeros(5), P[:, :3].copy(), np.eye(3), P)
    sign = 1.0 if side == "left" else -1.0
    K = np.array([[52.0, 0, 33.0 - sign], [0, 51.0, 23.5], [0, 0, 1]])
    R = cv2.Rodrigues(np.array([0.01, -0.02 * sign, 0.004]))[0]
    model, D = {
        "raw": ("plumb_bob", np.array([-0.2, 0.05, 0.001, -0.001, 0.0])),
        "raw8": ("rational_polynomial", np.array([0.3, -0.05, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0])),
        "fisheye": ("equidistant", np.array([-0.02, 0.01, 0.0, 0.0])),
    }[kind]
    return CameraInfo(0, frame, W, H, model, D, K, R, P)


def _pixels(seed: int, colour: bool) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, size=(H // 4, W // 4, 3 if colour else 1), dtype=np.uint8)
    img = cv2.resize(small, (W, H), interpolation=cv2.INTER_LINEAR)
    return img if colour else img.reshape(H, W)


@dataclass
class Layout:
    """A camera family's recording: image topics (topic → (side, encoding, transport)),
    CameraInfo topics (topic → (side, calibration kind)), other topics, and what discovery and
    frames() must make of it."""

    images: dict[str, tuple[str, str, str]]
    infos: dict[str, tuple[str, str]]
    left: str
    right: str
    left_info: str
    right_info: str
    states: tuple[str, str]
    extra: dict[str, str] = field(default_factory=dict)  # topic → depth16 | depth32 | cloud
    lidar: str | None = None


def _zed(transport: str) -> Layout:
    base = "/zed/zed_node"
    suffix = "/compressed" if transport == "jpeg" else ""
    images = {
        f"{base}/{s}/image_rect_color{suffix}": (s, "bgra8", transport) for s in ("left", "right")
    }
    images.update(
        {
            f"{base}/{s}_raw/image_raw_color{suffix}": (s, "bgra8", transport)
            for s in ("left", "right")
        }
    )
    return Layout(
        images=images,
        infos={f"{base}/{s}/camera_info": (s, "rect") for s in ("left", "right")}
        | {f"{base}/{s}_raw/camera_info": (s, "raw") for s in ("left", "right")},
        left=f"{base}/left/image_rect_color{suffix}",
        right=f"{base}/right/image_rect_color{suffix}",
        left_info=f"{base}/left/camera_info",
        right_info=f"{base}/right/camera_info",
        states=("rectified", "rectified"),
        extra={
            f"{base}/depth/depth_registered": "depth32",
            f"{base}/point_cloud/cloud_registered": "cloud",
        },
    )


def _realsense(ns: str) -> Layout:
    return Layout(
        images={
            f"{ns}/infra1/image_rect_raw": ("left", "mono8", "raw"),
            f"{ns}/infra2/image_rect_raw": ("right", "mono8", "raw"),
            f"{ns}/color/image_raw": ("", "rgb8", "raw"),
        },
        infos={
            f"{ns}/infra1/camera_info": ("left", "rect"),
            f"{ns}/infra2/camera_info": ("right", "rect"),
            f"{ns}/color/camera_info": ("left", "raw"),
            f"{ns}/depth/camera_info": ("left", "rect"),
        },
        left=f"{ns}/infra1/image_rect_raw",
        right=f"{ns}/infra2/image_rect_raw",
        left_info=f"{ns}/infra1/camera_info",
        right_info=f"{ns}/infra2/camera_info",
        states=("rectified", "rectified"),
        extra={f"{ns}/depth/image_rect_raw": "depth16"},
    )


LAYOUTS: dict[str, Layout] = {
    "zed": _zed("raw"),
    "zed-compressed": _zed("jpeg"),
    "realsense": _realsense("/camera/camera"),
    "realsense-ros1-names": _realsense("/camera"),
    "oak-d-raw": Layout(
        images={
            "/oak/left/image_raw": ("left", "mono8", "raw"),
            "/oak/right/image_raw": ("right", "mono8", "raw"),
            "/oak/rgb/image_raw": ("", "rgb8", "raw"),
        },
        infos={
            "/oak/left/camera_info": ("left", "raw8"),
            "/oak/right/camera_info": ("right", "raw8"),
            "/oak/rgb/camera_info": ("left", "raw8"),
            "/oak/stereo/camera_info": ("left", "rect"),
        },
        left="/oak/left/image_raw",
        right="/oak/right/image_raw",
        left_info="/oak/left/camera_info",
        right_info="/oak/right/camera_info",
        states=("raw", "raw"),
        extra={"/oak/stereo/image_raw": "depth16"},
    ),
    "oak-d-rect": Layout(
        images={
            "/oak/left/image_raw": ("left", "mono8", "raw"),
            "/oak/right/image_raw": ("right", "mono8", "raw"),
            "/oak/left_rect/image_raw": ("left", "mono8", "raw"),
            "/oak/right_rect/image_raw": ("right", "mono8", "raw"),
        },
        infos={
            "/oak/left/camera_info": ("left", "raw8"),
            "/oak/right/camera_info": ("right", "raw8"),
            # The rectified stream may carry the raw calibration: its name says rectified.
            "/oak/left_rect/camera_info": ("left", "raw8"),
            "/oak/right_rect/camera_info": ("right", "raw8"),
        },
        left="/oak/left_rect/image_raw",
        right="/oak/right_rect/image_raw",
        left_info="/oak/left_rect/camera_info",
        right_info="/oak/right_rect/camera_info",
        states=("rectified", "rectified"),
    ),
    "stereo_image_proc": Layout(
        images={
            f"/stereo/{s}/{name}": (s, enc, "raw")
            for s in ("left", "right")
            for name, enc in (
                ("image_raw", "rgb8"),
                ("image_rect", "mono8"),
                ("image_rect_color", "rgb8"),
            )
        },
        infos={f"/stereo/{s}/camera_info": (s, "raw") for s in ("left", "right")},
        left="/stereo/left/image_rect_color",
        right="/stereo/right/image_rect_color",
        left_info="/stereo/left/camera_info",
        right_info="/stereo/right/camera_info",
        states=("rectified", "rectified"),
        extra={"/stereo/points2": "cloud", "/velodyne_points": "cloud"},
        lidar="/velodyne_points",
    ),
    "raw-compressed-png": Layout(
        images={
            "/stereo/left/image_raw/compressed": ("left", "rgb8", "png"),
            "/stereo/right/image_raw/compressed": ("right", "rgb8", "png"),
        },
        infos={
            "/stereo/left/camera_info": ("left", "raw"),
            "/stereo/right/camera_info": ("right", "raw"),
        },
        left="/stereo/left/image_raw/compressed",
        right="/stereo/right/image_raw/compressed",
        left_info="/stereo/left/camera_info",
        right_info="/stereo/right/camera_info",
        states=("raw", "raw"),
    ),
    "euroc-fisheye": Layout(
        images={
            "/cam0/image_raw": ("left", "mono8", "raw"),
            "/cam1/image_raw": ("right", "mono8", "raw"),
        },
        infos={"/cam0/camera_info": ("left", "fisheye"), "/cam1/camera_info": ("right", "fisheye")},
        left="/cam0/image_raw",
        right="/cam1/image_raw",
        left_info="/cam0/camera_info",
        right_info="/cam1/camera_info",
        states=("raw", "raw"),
    ),
}


def write_layout(
    path: Path,
    layout: Layout,
    *,
    infos: dict[str, CameraInfo] | None = None,
    more: Callable[[RecordingWriter, int], None] | None = None,
) -> Path:
    """Write ``N_FRAMES`` frames of every topic of ``layout``; ``infos`` replaces calibrations,
    ``more(writer, stamp)`` writes further messages of each frame."""
    given = infos or {}
    with RecordingWriter(path) as w:
        for k in range(N_FRAMES):
            t = T0 + k * DT
            if more is not None:
                more(w, t)
            for n, (topic, (side, kind)) in enumerate(layout.infos.items()):
                info = given.get(topic) or calibration(side, kind, frame=f"{side}_optical_{n}")
                w.write_value(topic, replace(info, stamp_ns=t))
            for n, (topic, (side, enc, transport)) in enumerate(layout.images.items()):
                colour = enc not in ("mono8",)
                frame = ImageFrame(t, f"{side or 'rgb'}_optical", enc, _pixels(n + 10 * k, colour))
                if transport == "raw":
                    msg = ros_encode.encode_image(frame, enc)
                    w.write(topic, "sensor_msgs/msg/Image", msg, t)
                else:
                    bgr = cv2.cvtColor(frame.data, cv2.COLOR_RGB2BGR) if colour else frame.data
                    ok, buf = cv2.imencode(".png" if transport == "png" else ".jpg", bgr)
                    assert ok
                    msg = ros_encode.encode_compressed_image(
                        t, frame.frame_id, buf.tobytes(), "jpeg" if transport == "jpeg" else "png"
                    )
                    w.write(topic, "sensor_msgs/msg/CompressedImage", msg, t)
            for topic, kind in layout.extra.items():
                if kind == "cloud":
                    xyz = np.array([[3.0, 0.0, 0.0], [2.0, 1.0, 0.5]], dtype=np.float32)
                    w.write_value(topic, PointCloud(t, "velodyne", xyz))
                else:
                    dtype = np.uint16 if kind == "depth16" else np.float32
                    w.write_value(topic, ImageFrame(t, "depth", "", np.ones((H, W), dtype)))
    return path


def _written(layout: Layout, topic: str, k: int) -> np.ndarray:
    n = list(layout.images).index(topic)
    side, enc, _ = layout.images[topic]
    return _pixels(n + 10 * k, enc != "mono8")


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_camera_family_is_discovered_and_read(tmp_path: Path, name: str) -> None:
    layout = LAYOUTS[name]
    path = write_layout(tmp_path / f"{name}.mcap", layout)
    with Recording(path) as rec:
        tm = rec.topic_map
        assert (tm.left_image, tm.right_image) == (layout.left, layout.right)
        assert (tm.left_info, tm.right_info) == (layout.left_info, layout.right_info)
        assert tm.lidar == layout.lidar
        frames = list(rec.frames())
        assert len(frames) == N_FRAMES
        for k, f in enumerate(frames):
            s = f.stereo
            mono = layout.images[layout.left][1] == "mono8"
            assert s.left.data.shape == ((H, W) if mono else (H, W, 3))
            assert s.left.data.dtype == np.uint8
            # Every frame's CameraInfo describes its images: nothing left to rectify.
            assert not needs_rectification(s.left_info) and not needs_rectification(s.right_info)
            lossless = layout.images[layout.left][2] != "jpeg"
            if layout.states == ("rectified", "rectified") and lossless:
                # Already rectified: the images are used exactly as recorded, never remapped.
                np.testing.assert_array_equal(s.left.data, _written(layout, layout.left, k))
                np.testing.assert_array_equal(s.right.data, _written(layout, layout.right, k))
            elif layout.states == ("raw", "raw"):
                assert not np.array_equal(s.left.data, _written(layout, layout.left, k))
                np.testing.assert_array_equal(s.right_info.K, _P("left")[:, :3])
                assert s.right_info.P[0, 3] == pytest.approx(-FX * BASELINE)
    report = summarize(path)
    assert report.stereo is not None and report.stereo.calibration_problem is None
    want = {"rectified": "rectified", "raw": "raw → rectified by stereoviz"}
    text = format_text(report)
    for topic, state in zip((layout.left, layout.right), layout.states, strict=True):
        (line,) = [x.strip() for x in text.splitlines() if x.strip().startswith(f"{topic}: ")]
        assert line.startswith(f"{topic}: {want[state]} (")


def test_info_says_why(tmp_path: Path) -> None:
    text = format_text(summarize(write_layout(tmp_path / "oak.mcap", LAYOUTS["oak-d-raw"])))
    assert (
        "            /oak/left/image_raw: raw → rectified by stereoviz "
        "(rational_polynomial distortion, R ≠ I, K ≠ P)" in text.splitlines()
    )
    text = format_text(summarize(write_layout(tmp_path / "zed.mcap", LAYOUTS["zed"])))
    assert "/zed/zed_node/left/image_rect_color: rectified (topic name)" in text
    text = format_text(summarize(write_layout(tmp_path / "eu.mcap", LAYOUTS["euroc-fisheye"])))
    assert "/cam1/image_raw: raw → rectified by stereoviz (equidistant distortion, R ≠ I" in text


def test_override_picks_the_raw_zed_topics(tmp_path: Path) -> None:
    path = write_layout(tmp_path / "zed.mcap", LAYOUTS["zed"])
    raw = {
        "left_image": "/zed/zed_node/left_raw/image_raw_color",
        "right_image": "/zed/zed_node/right_raw/image_raw_color",
    }
    with Recording(path, overrides=raw) as rec:
        assert rec.topic_map.left_info == "/zed/zed_node/left_raw/camera_info"
        (f, _) = list(rec.frames())
        assert not needs_rectification(f.stereo.left_info)
        assert rec._rectifier.maps.computed == 2
    text = format_text(summarize(path, overrides=raw))
    assert "/zed/zed_node/right_raw/image_raw_color: raw → rectified by stereoviz" in text


def test_swapped_calibration_fails_with_the_fix(tmp_path: Path) -> None:
    layout = LAYOUTS["oak-d-raw"]
    swapped = {
        "/oak/left/camera_info": calibration("right", "raw8", "right_optical"),
        "/oak/right/camera_info": calibration("left", "raw8", "left_optical"),
    }
    path = write_layout(tmp_path / "swapped.mcap", layout, infos=swapped)
    fix = "--topic left_image=/oak/right/image_raw --topic right_image=/oak/left/image_raw"
    with (
        Recording(path) as rec,
        pytest.raises(
            RecordingError,
            match=r"swapped\.mcap: stereo pair /oak/left/image_raw \+ /oak/right/image_raw: "
            r"CameraInfo 'left_optical' \(right\): expected P\[0,3\] = -fx\*B < 0, found "
            rf"P\[0,3\] = 0 \(baseline -0.12 m, negative\): left and right look swapped; swap them "
            rf"with {fix}",
        ),
    ):
        rec.frames()  # at the call, before any frame is read
    report = summarize(path)
    assert report.stereo is not None and "look swapped" in (report.stereo.calibration_problem or "")
    assert "calibration problem: CameraInfo 'left_optical' (right)" in format_text(report)
    # The fix the message gives works.
    flipped = {"left_image": "/oak/right/image_raw", "right_image": "/oak/left/image_raw"}
    with Recording(path, overrides=flipped) as rec:
        assert len(list(rec.frames())) == N_FRAMES


def test_inconsistent_sizes_fail_at_the_call(tmp_path: Path) -> None:
    bad = replace(calibration("right", "raw"), width=2 * W, height=2 * H)
    path = write_layout(
        tmp_path / "sizes.mcap",
        LAYOUTS["raw-compressed-png"],
        infos={"/stereo/right/camera_info": bad},
    )
    with (
        Recording(path) as rec,
        pytest.raises(
            RecordingError, match=r"expected one image size for both cameras, found 64x48 vs 128x96"
        ),
    ):
        rec.frames()
    with Recording(path) as rec:  # as recorded, nothing is checked
        assert len(list(rec.frames(rectify=False))) == N_FRAMES


# --------------------------------------------------------------------------------------------
# Mono cameras through the detector; 3-D LiDAR through the costmap
# --------------------------------------------------------------------------------------------


class ShapeDetector:
    """Records the image shapes it is given; detects nothing."""

    def __init__(self) -> None:
        self.shapes: list[tuple[int, ...]] = []

    def detect_pair(self, left, right):  # noqa: ANN001, ANN201
        self.shapes += [left.shape, right.shape]
        return [], []

    def detect(self, img):  # noqa: ANN001, ANN201
        self.shapes.append(img.shape)
        return []


def _static(
    parent: str, child: str, xyz: tuple[float, float, float], q=(0, 0, 0, 1.0)
) -> Transform:
    return Transform(0, parent, child, np.array(xyz, float), np.array(q, float), static=True)


def _tf_messages(camera_frame: str, lidar_frame: str) -> list[Transform]:
    q_opt = quaternion_from_euler(-np.pi / 2, 0.0, -np.pi / 2)  # body → optical (REP 103)
    return [
        _static("base_link", "camera_link", (0.1, 0.0, 0.4)),
        _static("camera_link", camera_frame, (0.0, 0.0, 0.0), tuple(q_opt)),
        _static("base_link", lidar_frame, (0.0, 0.0, 0.5)),
    ]


def test_mono_infrared_pair_reaches_the_detector_as_three_channels(tmp_path: Path) -> None:
    layout = LAYOUTS["realsense"]
    path = write_layout(tmp_path / "rs.mcap", layout)
    with Recording(path) as rec:
        frame = next(iter(rec.frames()))
    from stereoviz.pipeline.transforms import TfBuffer

    tf = TfBuffer()
    for t in _tf_messages(frame.stereo.left_info.frame_id, "velodyne"):
        tf.add(t)
    tf.add(_static("odom", "base_link", (0.0, 0.0, 0.0)))
    det = ShapeDetector()
    FrameProcessor(detector=det, estimator=Estimator(method="analytic"), tf=tf).perceive(frame)
    assert frame.stereo.left.data.shape == (H, W)
    assert det.shapes == [(H, W, 3), (H, W, 3)]


def test_3d_lidar_marks_the_costmap_through_the_height_gates(tmp_path: Path) -> None:
    """A PointCloud2 LiDAR (16-beam-style, organised with NaN and zero no-returns) at 0.5 m on
    a robot at x = 1 m: points between the gates mark, floor and ceiling returns do not."""
    lidar_frame = "velodyne"
    # Sensor-frame points → odom (x + 1, y, z + 0.5).
    xyz = np.array(
        [
            [3.0, 0.0, 0.0],  # odom (4, 0, 0.5): an obstacle at sensor height → marks
            [2.0, -1.0, 1.0],  # odom (3, -1, 1.5): inside the gates → marks
            [2.0, 1.0, -0.5],  # odom (3, 1, 0.0): the floor → below min 0.05, not marked
            [3.0, -2.0, 2.0],  # odom (4, -2, 2.5): above max 2.0, not marked
            [np.nan, np.nan, np.nan],  # no return (Velodyne, organised)
            [0.0, 0.0, 0.0],  # no return (Ouster): would mark the robot's own cell
        ],
        dtype=np.float32,
    )
    camera_frame = "left_optical_0"  # write_layout's frame of the first CameraInfo topic

    def more(w: RecordingWriter, t: int) -> None:
        if t == T0:
            w.write_value("/tf_static", _tf_messages(camera_frame, lidar_frame))
        odom = Transform(t, "odom", "base_link", np.array([1.0, 0, 0]), np.array([0, 0, 0, 1.0]))
        w.write_value("/tf", [odom])
        w.write_value("/velodyne_points", PointCloud(t, lidar_frame, xyz))

    path = write_layout(tmp_path / "lidar3d.mcap", LAYOUTS["realsense"], more=more)
    params = EngineParams(
        lidar=ObstacleLayerParams(
            min_obstacle_height=0.05,
            max_obstacle_height=2.0,
            obstacle_max_range=5.5,
            raytrace_max_range=6.0,
        )
    )
    with Recording(path) as rec:
        assert (rec.topic_map.lidar, rec.topic_map.lidar_kind) == ("/velodyne_points", "pointcloud")
        tf = rec.tf_buffer()
        frames = list(rec.frames())
    assert isinstance(frames[0].lidar, PointCloud) and len(frames[0].lidar.xyz) == 6
    proc = FrameProcessor(
        detector=ShapeDetector(), estimator=Estimator(method="analytic"), tf=tf, params=params
    )
    grid = grid_for_path(np.array([[1.0, 0.0]]), params)
    timeline = CostmapTimeline(grid, params)
    for f in frames:
        per = proc.perceive(f)
        timeline.append(per)
    # The viewer gets all real returns (NaN and zero points dropped), in odom.
    np.testing.assert_allclose(
        np.sort(per.lidar_points, axis=0),
        np.sort(np.array([[4, 0, 0.5], [3, -1, 1.5], [3, 1, 0.0], [4, -2, 2.5]]), axis=0),
        atol=1e-5,
    )
    np.testing.assert_allclose(per.lidar_origin, [1.0, 0.0, 0.5])
    layers = timeline.layers_now()

    def cost(x: float, y: float) -> int:
        mx, my, ok = grid.world_to_map(x, y)
        assert ok
        return int(layers.lidar_obstacles[my, mx])

    assert cost(4.0, 0.0) == LETHAL_OBSTACLE
    assert cost(3.0, -1.0) == LETHAL_OBSTACLE
    assert cost(3.0, 1.0) != LETHAL_OBSTACLE  # floor
    assert cost(4.0, -2.0) != LETHAL_OBSTACLE  # above the robot
    assert cost(1.0, 0.0) == FREE_SPACE  # the zero "no return" point did not mark the robot
    assert int((layers.lidar_obstacles == LETHAL_OBSTACLE).sum()) == 2
    # The comparison sees the two obstacles in view as LiDAR-only clusters, not the floor.
    centres = per.comparison.lidar_only[np.lexsort(per.comparison.lidar_only.T[::-1])]
    np.testing.assert_allclose(centres, [[3.0, -1.0], [4.0, 0.0]], atol=1e-5)
