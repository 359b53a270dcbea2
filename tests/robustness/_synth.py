"""A small synthetic stereo recording, written with our own writer, with hooks to break any
message of it (the message-level robustness cases).

Six frames at 10 Hz from t = 5 s: 64x48 rgb8 left/right images, rectified CameraInfo (fx 50 px,
cx 32, cy 24, baseline 0.2 m), a 90-ray LaserScan on ``laser`` (or a PointCloud2 on
``/points``), ``odom -> base_link`` at 20 Hz on /tf (1 m/s forward) and static
``base_link -> laser``, ``base_link -> camera_left_optical``, ``base_link ->
camera_right_optical`` on /tf_static. :class:`TwoBoxes` sees one object 2 m ahead in every
frame (5 px disparity: fx * B / D = 50 * 0.2 / 5), so each usable frame yields one estimate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.io import ros_encode
from stereoviz.io.mcap_writer import RecordingWriter
from stereoviz.types import CameraInfo, Detection, ImageFrame, LaserScan, PointCloud, Transform

MS = 1_000_000
T0 = 5_000_000_000
PERIOD = 100 * MS
N_FRAMES = 6
W, H, FX, BASELINE = 64, 48, 50.0, 0.2
LEFT, RIGHT = "/stereo/left/image_raw", "/stereo/right/image_raw"
LINFO, RINFO = "/stereo/left/camera_info", "/stereo/right/camera_info"
#: camera optical frame (z forward, x right, y down) in base_link (x forward, y left, z up)
OPTICAL_Q = (-0.5, 0.5, -0.5, 0.5)

Hook = Callable[..., Any]


def stamp(i: int) -> int:
    return T0 + i * PERIOD


def camera_info(t: int, frame_id: str, baseline: float = 0.0) -> CameraInfo:
    k = np.array([[FX, 0, 32.0], [0, FX, 24.0], [0, 0, 1]])
    p = np.array([[FX, 0, 32.0, -FX * baseline], [0, FX, 24.0, 0], [0, 0, 1, 0]])
    return CameraInfo(t, frame_id, W, H, "plumb_bob", np.zeros(5), k, np.eye(3), p)


def pattern(shift: int = 0) -> np.ndarray:
    """(H, W, 3) uint8 with texture, shifted ``shift`` px left (the right camera's view)."""
    yy, xx = np.mgrid[0:H, 0 : W + 8]
    img = np.stack([(xx * 37) % 256, (yy * 53) % 256, ((xx + yy) * 11) % 256], axis=2)
    return img[:, shift : shift + W].astype(np.uint8)


def image_msg(t: int, frame_id: str, shift: int = 0) -> dict[str, Any]:
    return ros_encode.encode_image(ImageFrame(t, frame_id, "rgb8", pattern(shift)))


def scan(t: int, n: int = 90) -> LaserScan:
    inc = math.pi / n
    ranges = np.full(n, 2.0, dtype=np.float32)
    return LaserScan(
        t, "laser", -math.pi / 2, -math.pi / 2 + (n - 1) * inc, inc, 0.0, 0.1, 0.1, 10.0,
        ranges, np.zeros(0, np.float32),
    )  # fmt: skip


def cloud_msg(t: int) -> dict[str, Any]:
    xyz = np.array([[2.0, y, 0.1] for y in np.linspace(-1, 1, 21)], dtype=np.float32)
    return ros_encode.encode_point_cloud(PointCloud(t, "laser", xyz))


def statics() -> list[Transform]:
    def tf(child: str, xyz: tuple[float, float, float], q: tuple) -> Transform:
        return Transform(0, "base_link", child, np.array(xyz), np.array(q), static=True)

    return [
        tf("laser", (0.2, 0.0, 0.3), (0, 0, 0, 1)),
        tf("camera_left_optical", (0.1, 0.1, 0.5), OPTICAL_Q),
        tf("camera_right_optical", (0.1, -0.1, 0.5), OPTICAL_Q),
    ]


def odom_tf(t: int) -> list[Transform]:
    x = (t - T0) / 1e9  # 1 m/s forward
    return [Transform(t, "odom", "base_link", np.array([x, 0.0, 0.0]), np.array([0, 0, 0, 1.0]))]


def _keep(value: Any) -> Any:
    return value


def build(
    path: Path,
    *,
    left_image: Hook = lambda i, m: m,
    right_image: Hook = lambda i, m: m,
    left_info: Hook = lambda i, v: v,
    right_info: Hook = lambda i, v: v,
    lidar: Hook = lambda i, v: v,
    tf: Hook = lambda i, v: v,
    tf_static: Callable[[list[Transform]], list[Transform]] = _keep,
    pointcloud: bool = False,
    image_stamp: Callable[[int], int] = stamp,
    extra: Callable[[RecordingWriter], None] | None = None,
) -> Path:
    """Write the recording. Each hook gets (frame index, message) and returns the message to
    write (a dict for raw fields, one of our dataclasses, or None to leave it out). Image and
    CameraInfo header stamps come from ``image_stamp(i)``; log times are always ``stamp(i)``
    (+ 1 ms for images)."""
    with RecordingWriter(path, chunk_size=20_000) as w:
        static = tf_static(statics())
        if static:
            w.write_value("/tf_static", static, T0 - 50 * MS)
        for k in range(2 * N_FRAMES + 2):  # 20 Hz from 50 ms before the first frame
            t = T0 - 50 * MS + k * 50 * MS
            value = tf(k, odom_tf(t))
            if value:
                w.write_value("/tf", value, t)
        for i in range(N_FRAMES):
            t, s = image_stamp(i), stamp(i)  # header stamp, log time
            for topic, hook, value in (
                (LINFO, left_info, camera_info(t, "camera_left_optical")),
                (RINFO, right_info, camera_info(t, "camera_right_optical", BASELINE)),
            ):
                v = hook(i, value)
                if v is not None:
                    _write(w, topic, "sensor_msgs/msg/CameraInfo", v, s)
            for topic, hook, shift, frame in (
                (LEFT, left_image, 0, "camera_left_optical"),
                (RIGHT, right_image, 5, "camera_right_optical"),
            ):
                m = hook(i, image_msg(t, frame, shift))
                if m is not None:
                    _write(w, topic, "sensor_msgs/msg/Image", m, s + 1 * MS)
            if pointcloud:
                m = lidar(i, cloud_msg(s))
                if m is not None:
                    _write(w, "/points", "sensor_msgs/msg/PointCloud2", m, s + 2 * MS)
            else:
                v = lidar(i, scan(s))
                if v is not None:
                    _write(w, "/scan", "sensor_msgs/msg/LaserScan", v, s + 2 * MS)
        if extra is not None:
            extra(w)
    return path


def _write(w: RecordingWriter, topic: str, schema: str, value: Any, t: int) -> None:
    if isinstance(value, dict):
        w.write(topic, schema, value, t)
    else:
        w.write_value(topic, value, t)


class TwoBoxes:
    """Detector stand-in: one object, 5 px disparity (2 m at fx 50 px, B 0.2 m), in every
    frame; counts the pairs it was asked about."""

    def __init__(self) -> None:
        self.calls = 0

    def detect_pair(self, left: np.ndarray, right: np.ndarray) -> tuple[list, list]:
        self.calls += 1
        return (
            [Detection(0, "bottle", 0.9, (30.0, 14.0, 40.0, 34.0))],
            [Detection(0, "bottle", 0.9, (25.0, 14.0, 35.0, 34.0))],
        )
