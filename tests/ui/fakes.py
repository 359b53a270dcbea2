"""A recording and a processor built in memory, with the interfaces the viewer uses.

``FakeRecording`` has the reader's facade (``frame_stamps``, ``frames``, ``tf_buffer``,
``ground_truth``, start/end): a robot driving along +x at 1 m/s in 10 Hz frames, a LiDAR at
0.25 m seeing one wall point straight ahead. ``FakeProcessor`` counts its calls and returns
results with the engine's field names; its costmap marks one more cell each frame, so the
costmap of frame i is recognisable (i lethal cells).
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from stereoviz.io.frames import SensorFrame
from stereoviz.pipeline.transforms import TfBuffer
from stereoviz.types import (
    CameraInfo,
    Cylinder,
    GroundTruthObject,
    ImageFrame,
    LaserScan,
    StereoPair,
    Transform,
)

DT_NS = 100_000_000
T0_NS = 1_700_000_000_000_000_000


def stamps(n: int) -> list[int]:
    return [T0_NS + i * DT_NS for i in range(n)]


def _info(frame_id: str, tx: float = 0.0) -> CameraInfo:
    k = np.array([[460.0, 0, 319.5], [0, 460.0, 239.5], [0, 0, 1]])
    p = np.hstack([k, np.array([[tx], [0], [0]])])
    return CameraInfo(0, frame_id, 640, 480, "plumb_bob", np.zeros(5), k, np.eye(3), p)


def make_tf(n: int) -> TfBuffer:
    tf = TfBuffer()
    q = np.array([0.0, 0.0, 0.0, 1.0])
    tf.add(Transform(0, "base_link", "laser", np.array([0.0, 0.0, 0.25]), q, static=True))
    # optical: z forward, x right, y down  (rotation base → optical)
    q_opt = np.array([-0.5, 0.5, -0.5, 0.5])
    tf.add(
        Transform(0, "base_link", "camera_left_optical", np.array([0.1, 0.1, 0.55]), q_opt, True)
    )
    for s in stamps(n + 1):
        x = (s - T0_NS) / 1e9  # 1 m/s along +x
        tf.add(Transform(s, "odom", "base_link", np.array([x, 0.0, 0.0]), q))
    return tf


def make_frame(i: int) -> SensorFrame:
    s = stamps(i + 1)[i]
    img = np.full((480, 640, 3), 40 + i % 200, dtype=np.uint8)
    left = ImageFrame(s, "camera_left_optical", "rgb8", img)
    right = ImageFrame(s, "camera_right_optical", "rgb8", img)
    scan = LaserScan(
        s,
        "laser",
        -0.1,
        0.1,
        0.1,
        0.0,
        0.1,
        0.1,
        12.0,
        np.array([np.inf, 5.0, np.nan], dtype=np.float32),
        np.zeros(3, np.float32),
    )
    pair = StereoPair(
        s, left, right, _info("camera_left_optical"), _info("camera_right_optical", -92.0)
    )
    return SensorFrame(stamp_ns=s, stereo=pair, lidar=scan)


class FakeRecording:
    """``n`` frames at 10 Hz; ``opened`` counts instances entered (the viewer opens two)."""

    opened = 0

    def __init__(self, path: Any, n: int = 20, gt: list[GroundTruthObject] | None = None) -> None:
        self.path = path
        self.n = n
        self._gt = gt or []
        self.start_ns = T0_NS
        self.end_ns = T0_NS + (n - 1) * DT_NS
        self.reads = 0

    def __enter__(self) -> FakeRecording:
        FakeRecording.opened += 1
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def frame_stamps(self) -> list[int]:
        return stamps(self.n)

    def frames(self, start_ns: int | None = None, end_ns: int | None = None):  # noqa: ANN201
        for i, s in enumerate(stamps(self.n)):
            if start_ns is not None and s < start_ns:
                continue
            if end_ns is not None and s >= end_ns:
                return
            self.reads += 1
            yield make_frame(i)

    def tf_buffer(self) -> TfBuffer:
        return make_tf(self.n)

    def ground_truth(self) -> list[GroundTruthObject]:
        return list(self._gt)


GRID = dict(resolution=0.05, width=120, height=100, origin_x=-1.0, origin_y=-1.0)


class FakePerceiver:
    """The engine's ``perceive`` with a scripted world: in frame i the robot is at x = 0.1 i,
    one "bottle" cylinder stands 2 m ahead of it and the LiDAR has one return at
    (2.0 + 0.1 i, 2.0), a spot no earlier ray crosses, so frame i's LiDAR layer holds exactly
    i + 1 lethal cells. Comparisons come from the real ``compare_frame``. Counts its calls."""

    def __init__(self, rec: Any = None, delay: threading.Event | None = None) -> None:
        self.calls: dict[int, int] = {}
        self.delay = delay

    def perceive(self, frame: SensorFrame) -> Any:
        from stereoviz.engine import Perception
        from stereoviz.pipeline.compare import compare_frame
        from stereoviz.pipeline.cylinders import sample_cylinders

        if self.delay is not None:
            self.delay.wait()
        self.calls[frame.stamp_ns] = self.calls.get(frame.stamp_ns, 0) + 1
        i = (frame.stamp_ns - T0_NS) // DT_NS
        x = i * 0.1
        cyl = Cylinder(np.array([x + 2.0, 0.0, 0.0]), 0.2, 0.8, "odom", "bottle")
        pts, idx = sample_cylinders([cyl], 0.1)
        lidar = np.array([[x + 2.0, 2.0, 0.25]], dtype=np.float32)
        robot = np.eye(4)
        robot[0, 3] = x
        camera = robot.copy()
        camera[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # optical z along +x
        camera[:3, 3] = (x + 0.1, 0.1, 0.55)
        return Perception(
            stamp_ns=frame.stamp_ns,
            left_detections=[],
            right_detections=[],
            estimates=[],
            unmatched_left=[],
            unmatched_right=[],
            cylinders=[cyl],
            obstacle_points=pts,
            obstacle_index=idx,
            lidar_points=lidar,
            lidar_origin=np.array([x, 0.0, 0.25]),
            camera_origin=camera[:3, 3].copy(),
            robot_pose=robot,
            camera_pose=camera,
            comparison=compare_frame([cyl], lidar[:, :2]),
            notes=[],
            timings={},
        )


def pipeline(perceivers: list | None = None, delay: threading.Event | None = None):  # noqa: ANN201
    """A ``rec -> (perceiver, CostmapTimeline)`` factory on a fixed 6 x 5 m grid (the real
    timeline, default engine parameters); appends each perceiver it builds to ``perceivers``."""

    def build(rec: Any) -> tuple[FakePerceiver, Any]:
        from stereoviz.engine import CostmapTimeline, EngineParams
        from stereoviz.pipeline.costmap import GridSpec

        per = FakePerceiver(rec, delay)
        if perceivers is not None:
            perceivers.append(per)
        return per, CostmapTimeline(GridSpec(**GRID), EngineParams())

    return build


def write_recording(path: Any, n: int = 20, size: tuple[int, int] = (64, 48)) -> Any:
    """The same drive as :class:`FakeRecording`, written as a real MCAP with the project's
    writer on the simulator's default topics (JPEG CompressedImage, CameraInfo, /scan, /tf,
    /tf_static). ``size``: (width, height) of the images."""
    import cv2

    from stereoviz.io import ros_encode
    from stereoviz.io.mcap_writer import RecordingWriter

    w, h = size
    statics = [
        Transform(
            0, "base_link", "laser", np.array([0.0, 0.0, 0.25]), np.array([0, 0, 0, 1.0]), True
        ),
        Transform(
            0,
            "base_link",
            "camera_left_optical",
            np.array([0.1, 0.1, 0.55]),
            np.array([-0.5, 0.5, -0.5, 0.5]),
            True,
        ),
    ]
    with RecordingWriter(path) as rec:
        rec.write_value("/tf_static", statics, T0_NS - 1)
        for i, s in enumerate(stamps(n)):
            x = i * 0.1
            odom = Transform(
                s, "odom", "base_link", np.array([x, 0.0, 0.0]), np.array([0, 0, 0, 1.0])
            )
            rec.write_value("/tf", [odom], s)
            img = np.full((h, w, 3), 40 + i, dtype=np.uint8)
            ok, jpg = cv2.imencode(".jpg", img)
            assert ok
            for side, tx in (("left", 0.0), ("right", -92.0)):
                fid = f"camera_{side}_optical"
                msg = ros_encode.encode_compressed_image(s, fid, jpg.tobytes())
                rec.write(
                    f"/stereo/{side}/image_raw/compressed", ros_encode.COMPRESSED_IMAGE, msg, s
                )
                info = _info(fid, tx)
                info = CameraInfo(
                    s, fid, w, h, info.distortion_model, info.D, info.K, info.R, info.P
                )
                rec.write_value(f"/stereo/{side}/camera_info", info, s)
            scan = make_frame(i).lidar
            rec.write_value("/scan", scan, s)
    return path


def viewer_app(root: Any, export_dir: Any, **kwargs: Any) -> Any:
    """A ``ViewerApp`` on ``root`` with the shipped default layout, its layouts folder and a
    free port; ``kwargs`` (``open_recording``, ``pipeline_factory``, ``host`` …) go through."""
    from stereoviz.ui.app import ViewerApp
    from stereoviz.ui.layout import load_layout, shipped_layouts_dir

    kwargs.setdefault("port", 0)
    return ViewerApp(
        root,
        layout=load_layout(shipped_layouts_dir() / "default.json"),
        layouts_dir=shipped_layouts_dir(),
        export_dir=export_dir,
        **kwargs,
    )


def fake_recording_viewer(tmp_path: Any, frames: int, pipeline_factory: Any) -> Any:
    """``viewer_app`` on a folder whose ``default.mcap`` opens as a ``FakeRecording`` of
    ``frames`` frames; exports under ``tmp_path/exports``."""
    root = tmp_path / "recordings"
    root.mkdir()
    (root / "default.mcap").write_bytes(b"\x89MCAP0\r\n")  # the fake reader ignores the bytes
    return viewer_app(
        root,
        tmp_path / "exports",
        open_recording=lambda path, layout: FakeRecording(path, frames),
        pipeline_factory=pipeline_factory,
    )
