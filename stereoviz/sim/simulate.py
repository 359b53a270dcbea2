"""Drive the robot through a world and write a ROS 2 MCAP recording, frame by frame.

Streams (ROS 2, CDR) and their rates: ``/stereo/{left,right}/image_raw/compressed`` (JPEG) with
``/stereo/{left,right}/camera_info`` at the camera rate, both images rendered at the same instant
with the same header stamp; ``/scan`` at the LiDAR rate (phase-shifted from the cameras, as
unsynchronised sensors are); ``/odom`` and ``/tf`` (odom → base_link) at the odometry rate;
``/tf_static`` once at the start. Ground truth lives apart under ``/ground_truth/``:
``objects`` (MarkerArray, at the start and at ``gt_rate_hz``) and ``left/boxes``,
``right/boxes`` (Detection2DArray per camera frame, same stamp as the image).

Raw images (``RigConfig.raw``): the same image topics carry what an unrectified stereo camera
gives (lens distortion, cameras turned slightly against each other), and ``camera_info`` its
calibration (K, D plumb_bob, R, P), as a raw driver plus ``camera_calibration`` publish; ground
truth boxes are in raw-image pixels. A 3-D LiDAR (``RigConfig.lidar3d``) replaces ``/scan``
with ``/velodyne_points`` (``PointCloud2`` x, y, z, intensity float32, frame ``velodyne``) at
its own rate, with the same phase.

``odom`` is the robot's start pose (the robot starts at the odom origin facing +x, as real
odometry does); all ground truth is expressed in ``odom``. Log times are header stamps plus a
small per-sensor transport latency. Each message is written as soon as it is made, so memory
stays flat however long the recording.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from stereoviz import __version__
from stereoviz.errors import ConfigError
from stereoviz.io import ros_encode as enc
from stereoviz.io.mcap_writer import RecordingWriter
from stereoviz.pipeline.transforms import (
    invert_transform,
    matrix_to_quaternion,
    quaternion_from_yaw,
    yaw_from_quaternion,
)
from stereoviz.sim.groundtruth import object_boxes
from stereoviz.sim.imaging import SensorModel, encode_jpeg, expose
from stereoviz.sim.lidar import simulate_cloud, simulate_scan
from stereoviz.sim.render import render_view
from stereoviz.sim.rig import RigConfig
from stereoviz.sim.robot import Trajectory
from stereoviz.sim.scene import SimScene, build_scene
from stereoviz.sim.worlds import World, load_world
from stereoviz.types import GroundTruthObject, Odometry, Transform

TOPICS = {
    "left_image": "/stereo/left/image_raw/compressed",
    "right_image": "/stereo/right/image_raw/compressed",
    "left_info": "/stereo/left/camera_info",
    "right_info": "/stereo/right/camera_info",
    "scan": "/scan",
    "points": "/velodyne_points",
    "odom": "/odom",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "gt_objects": "/ground_truth/objects",
    "gt_left": "/ground_truth/left/boxes",
    "gt_right": "/ground_truth/right/boxes",
}

#: 2024-05-01 12:00:00 UTC: recordings carry wall-clock-like stamps, as real bags do.
DEFAULT_START_NS = 1_714_564_800 * 1_000_000_000

_LATENCY_NS = {"camera": 18_000_000, "scan": 4_000_000, "odom": 1_000_000, "gt": 0}
_SCAN_PHASE_S = 0.037


@dataclass(frozen=True)
class SimulationConfig:
    """How to record: duration, seed, rig, image quality. All stamps in integer ns."""

    duration_s: float = 20.0
    seed: int = 0
    rig: RigConfig = field(default_factory=RigConfig)
    jpeg_quality: int = 80
    sensor_left: SensorModel = field(default_factory=SensorModel)
    sensor_right: SensorModel = field(default_factory=lambda: SensorModel(gain=0.985))
    start_time_ns: int = DEFAULT_START_NS
    gt_rate_hz: float = 1.0
    shadows: bool = True
    compression: str = "zstd"

    def __post_init__(self) -> None:
        if not 0.1 <= self.duration_s <= 3600.0:
            raise ConfigError(f"duration: expected 0.1…3600 s; found {self.duration_s}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ConfigError(f"jpeg quality: expected 1…100; found {self.jpeg_quality}")


@dataclass(frozen=True)
class SimulationSummary:
    """What was written: counts per topic, bytes, wall time."""

    path: Path
    world: str
    duration_s: float
    frames: int
    messages: dict[str, int]
    size_bytes: int
    wall_s: float
    distance_m: float


def _events(cfg: SimulationConfig) -> list[tuple[int, int, str, int]]:
    """(log_time_ns, order, kind, k) for every message group, in log-time order."""
    rig = cfg.rig
    t0 = cfg.start_time_ns
    dur_ns = int(round(cfg.duration_s * 1e9))
    out: list[tuple[int, int, str, int]] = []

    def stream(kind: str, rate: float, phase_s: float, order: int) -> None:
        period = 1e9 / rate
        k = 0
        while True:
            stamp = int(round(phase_s * 1e9 + k * period))
            if stamp >= dur_ns:
                break
            out.append((t0 + stamp + _LATENCY_NS.get(kind, 0), order, kind, k))
            k += 1

    stream("gt", cfg.gt_rate_hz, 0.0, 1)
    stream("odom", rig.odom_rate_hz, 0.0, 2)
    stream("scan", rig.lidar_rate_hz, _SCAN_PHASE_S, 3)
    stream("camera", rig.camera_rate_hz, 0.0, 4)
    heapq.heapify(out)
    return [heapq.heappop(out) for _ in range(len(out))]


class _Recorder:
    """Holds the per-recording state the event handlers share."""

    def __init__(
        self, scene: SimScene, traj: Trajectory, cfg: SimulationConfig, writer: RecordingWriter
    ):
        self.scene, self.traj, self.cfg, self.w = scene, traj, cfg, writer
        self.rig = cfg.rig
        start = traj.state(0.0).matrix()
        self.T_odom_world = invert_transform(start)
        self.yaw0 = traj.state(0.0).yaw
        self.counts: dict[str, int] = {}

    def stamp(self, kind: str, k: int) -> tuple[int, float]:
        rig = self.rig
        rate = {
            "gt": self.cfg.gt_rate_hz,
            "odom": rig.odom_rate_hz,
            "scan": rig.lidar_rate_hz,
            "camera": rig.camera_rate_hz,
        }[kind]
        phase = _SCAN_PHASE_S if kind == "scan" else 0.0
        rel = int(round(phase * 1e9 + k * 1e9 / rate))
        return self.cfg.start_time_ns + rel, rel / 1e9

    def put(self, topic: str, schema: str, msg: dict, log_ns: int) -> None:
        self.w.write(topic, schema, msg, log_ns)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def world_base(self, t_s: float) -> np.ndarray:
        return self.traj.state(t_s).matrix()

    def ground_truth_odom(self, stamp_ns: int) -> list[GroundTruthObject]:
        m = self.T_odom_world
        out = []
        for g in self.scene.ground_truth():
            p = m[:3, :3] @ g.position + m[:3, 3]
            yaw = yaw_from_quaternion(g.orientation) - self.yaw0
            out.append(
                replace(
                    g,
                    frame_id=self.rig.odom_frame,
                    position=p,
                    orientation=quaternion_from_yaw(yaw),
                )
            )
        return out

    # --- handlers -------------------------------------------------------------------------

    def static(self, log_ns: int) -> None:
        tfs = self.rig.static_transforms(self.cfg.start_time_ns)
        self.put(TOPICS["tf_static"], enc.TF_MESSAGE, enc.encode_tf(tfs), log_ns)

    def gt(self, k: int, log_ns: int) -> None:
        stamp, _ = self.stamp("gt", k)
        msg = enc.encode_ground_truth_markers(self.ground_truth_odom(stamp), stamp)
        self.put(TOPICS["gt_objects"], enc.MARKER_ARRAY, msg, log_ns)

    def odom(self, k: int, log_ns: int) -> None:
        stamp, t = self.stamp("odom", k)
        st = self.traj.state(t)
        m = self.T_odom_world @ st.matrix()
        q = matrix_to_quaternion(m[:3, :3])
        rig = self.rig
        od = Odometry(
            stamp,
            rig.odom_frame,
            rig.base_frame,
            m[:3, 3].copy(),
            q,
            np.array([st.v, 0.0, 0.0]),
            np.array([0.0, 0.0, st.omega]),
        )
        self.put(TOPICS["odom"], enc.ODOMETRY, enc.encode_odometry(od), log_ns)
        tf = Transform(stamp, rig.odom_frame, rig.base_frame, m[:3, 3].copy(), q)
        self.put(TOPICS["tf"], enc.TF_MESSAGE, enc.encode_tf([tf]), log_ns)

    def scan(self, k: int, log_ns: int) -> None:
        stamp, t = self.stamp("scan", k)
        rng = np.random.default_rng([self.cfg.seed, 3, k])
        lidar3d = self.rig.lidar3d
        if lidar3d is not None:
            pose = self.world_base(t) @ lidar3d.pose()
            cloud = simulate_cloud(self.scene, pose, lidar3d, stamp, rng)
            self.put(TOPICS["points"], enc.POINT_CLOUD2, enc.encode_point_cloud(cloud), log_ns)
            return
        pose = self.world_base(t) @ self.rig.laser_pose()
        scan = simulate_scan(self.scene, pose, self.rig.lidar, stamp, rng, self.rig.laser_frame)
        self.put(TOPICS["scan"], enc.LASER_SCAN, enc.encode_laser_scan(scan), log_ns)

    def camera(self, k: int, log_ns: int) -> None:
        stamp, t = self.stamp("camera", k)
        rig, cfg = self.rig, self.cfg
        base = self.world_base(t)
        infos = rig.camera_infos(stamp)
        for i, (side, sensor) in enumerate(
            (("left", cfg.sensor_left), ("right", cfg.sensor_right))
        ):
            cam = rig.true_camera(side)
            pose = base @ rig.optical_pose(side, true=True)
            res = render_view(self.scene, cam, pose, time_s=t, shadows=cfg.shadows)
            rng = np.random.default_rng([cfg.seed, 4 + i, k])
            rgb = expose(res.rgb, rng, sensor)
            frame = f"{rig.left_frame if side == 'left' else rig.right_frame}_optical"
            jpeg = encode_jpeg(rgb, cfg.jpeg_quality)
            self.put(
                TOPICS[f"{side}_image"],
                enc.COMPRESSED_IMAGE,
                enc.encode_compressed_image(stamp, frame, jpeg, "jpeg"),
                log_ns,
            )
            self.put(
                TOPICS[f"{side}_info"], enc.CAMERA_INFO, enc.encode_camera_info(infos[i]), log_ns
            )
            boxes = object_boxes(self.scene, res, cam, pose, time_s=t)
            self.put(
                TOPICS[f"gt_{side}"],
                enc.DETECTION2D_ARRAY,
                enc.encode_box_annotations(boxes, stamp, frame),
                log_ns,
            )


def simulate_recording(
    world: World | str | Path,
    out_path: str | Path,
    config: SimulationConfig | None = None,
    progress: Callable[[int, int, float], None] | None = None,
) -> SimulationSummary:
    """Render ``world`` (a :class:`World`, a shipped name or a JSON path) into ``out_path``.

    ``progress(done_frames, total_frames, elapsed_s)`` is called after each camera frame.
    The file appears atomically when everything is written (the writer's guarantee).
    """
    cfg = config or SimulationConfig()
    w = world if isinstance(world, World) else load_world(world)
    scene = build_scene(w, laser_height=cfg.rig.laser_position[2], lidar_band=cfg.rig.lidar_band)
    traj = Trajectory(w.path, cfg.duration_s)
    events = _events(cfg)
    n_frames = sum(1 for e in events if e[2] == "camera")
    meta = {
        "generator": f"stereoviz {__version__} simulate",
        "world": w.name,
        "world_source": Path(w.source).name,
        "seed": str(cfg.seed),
        "duration_s": f"{cfg.duration_s:g}",
        "jpeg_quality": str(cfg.jpeg_quality),
        "ground_truth_topics": ",".join(TOPICS[k] for k in ("gt_objects", "gt_left", "gt_right")),
        **cfg.rig.as_metadata(),
    }
    out = Path(out_path)
    t_start = time.perf_counter()
    done = 0
    with RecordingWriter(out, compression=cfg.compression, metadata=meta) as writer:
        rec = _Recorder(scene, traj, cfg, writer)
        rec.static(cfg.start_time_ns)
        for log_ns, _, kind, k in events:
            getattr(rec, kind)(k, log_ns)
            if kind == "camera":
                done += 1
                if progress is not None:
                    progress(done, n_frames, time.perf_counter() - t_start)
        counts = dict(rec.counts)
    return SimulationSummary(
        path=out,
        world=w.name,
        duration_s=cfg.duration_s,
        frames=n_frames,
        messages=counts,
        size_bytes=out.stat().st_size,
        wall_s=time.perf_counter() - t_start,
        distance_m=traj.distance_m,
    )
