"""What one timeline step shows: raw sensor data, plus the processing results once they exist.

The viewer draws a :class:`ViewFrame` and does not care where its parts came from. A frame that
the background worker has not reached yet is built from the raw recording alone (LiDAR points,
robot and camera poses, the two images), so the timeline works from the first second; when the
frame's ``FrameResult`` arrives, :func:`with_result` fills in detections, estimates, cylinders,
obstacle points, costmaps and the comparison.

Every array is in the fixed frame ``odom`` (REP 105) unless a docstring says otherwise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from stereoviz.pipeline.costmap import GridSpec
from stereoviz.types import (
    CameraInfo,
    Cylinder,
    Detection,
    ImageFrame,
    LaserScan,
    ObjectEstimate,
    PointCloud,
)

FIXED_FRAME = "odom"
BASE_FRAMES: tuple[str, ...] = ("base_link", "base_footprint")
_EMPTY_POINTS = np.zeros((0, 3), dtype=np.float32)


@dataclass(frozen=True)
class ViewFrame:
    """One step of the timeline, as drawn.

    ``lidar_points``: (M, 3) float32 metres, odom. ``robot_pose``/``camera_pose``: (4, 4)
    float64 ``odom ← base_link`` / ``odom ← camera_left_optical`` or None when TF has no answer.
    ``obstacle_points``: (N, 3) float32 sampled cylinder surfaces, odom, and
    ``obstacle_index``: (N,) the cylinder each point belongs to. ``costmaps``: layer name →
    (H, W) uint8 (nav2 costs; ``diff``: ``DIFF_*`` codes), row 0 at ``grid.origin_y``.
    ``comparison``: the engine's :class:`~stereoviz.pipeline.compare.Comparison`.
    ``left_panel``/``right_panel``: (h, w, 3) uint8 RGB images already downscaled and annotated
    for the panel (processed frames shown from the cache, without reading the recording); when
    None, ``left_image``/``right_image`` hold the raw images.
    """

    index: int
    stamp_ns: int
    processed: bool = False
    lidar_points: np.ndarray = field(default_factory=lambda: _EMPTY_POINTS)
    robot_pose: np.ndarray | None = None
    camera_pose: np.ndarray | None = None
    left_image: ImageFrame | None = None
    right_image: ImageFrame | None = None
    left_info: CameraInfo | None = None
    left_panel: np.ndarray | None = None
    right_panel: np.ndarray | None = None
    left_detections: tuple[Detection, ...] = ()
    right_detections: tuple[Detection, ...] = ()
    estimates: tuple[ObjectEstimate, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    obstacle_points: np.ndarray = field(default_factory=lambda: _EMPTY_POINTS)
    obstacle_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    costmaps: Mapping[str, np.ndarray] = field(default_factory=dict)
    grid: GridSpec | None = None
    comparison: Any = None
    notes: tuple[str, ...] = ()
    timings: Mapping[str, float] = field(default_factory=dict)
    #: Left detections without an estimate and why: (detection, reason).
    unestimated: tuple[tuple[Detection, str], ...] = ()


def lidar_points_in_sensor_frame(lidar: LaserScan | PointCloud | None) -> np.ndarray:
    """(K, 3) float32 points of a scan or cloud in its own frame, NaNs dropped."""
    if lidar is None:
        return _EMPTY_POINTS
    if isinstance(lidar, LaserScan):
        from stereoviz.pipeline.scan import scan_to_points

        return scan_to_points(lidar)
    xyz = np.asarray(lidar.xyz, dtype=np.float32).reshape(-1, 3)
    return xyz[np.all(np.isfinite(xyz), axis=1)]


def _lookup(tf: Any, target: str, source: str, stamp_ns: int) -> np.ndarray | None:
    if tf is None or not source:
        return None
    try:
        return np.asarray(tf.lookup(target, source, stamp_ns), dtype=np.float64)
    except Exception:  # noqa: BLE001 - any TF failure means "pose unknown", drawn as absent
        return None


def base_frame_of(tf: Any, candidates: tuple[str, ...] = BASE_FRAMES) -> str | None:
    """The robot's body frame as the TF tree names it (``base_link`` or ``base_footprint``)."""
    if tf is None:
        return None
    known = tf.frames() if hasattr(tf, "frames") else set()
    return next((c for c in candidates if c in known), None)


def from_raw(index: int, frame: Any, tf: Any, fixed_frame: str = FIXED_FRAME) -> ViewFrame:
    """Build the raw view of one ``SensorFrame``: LiDAR into ``fixed_frame`` through TF, robot
    and camera poses, the two images. Parts TF cannot place are left empty, not guessed."""
    stamp = int(frame.stamp_ns)
    stereo = getattr(frame, "stereo", None)
    lidar = getattr(frame, "lidar", None)
    points = _EMPTY_POINTS
    if lidar is not None:
        local = lidar_points_in_sensor_frame(lidar)
        t = _lookup(tf, fixed_frame, lidar.frame_id, int(lidar.stamp_ns))
        if t is not None and local.size:
            from stereoviz.pipeline.transforms import transform_points

            points = np.asarray(transform_points(t, local), dtype=np.float32)
    base = base_frame_of(tf)
    robot = _lookup(tf, fixed_frame, base, stamp) if base else None
    if robot is None and getattr(frame, "odom", None) is not None:
        from stereoviz.pipeline.transforms import make_transform

        robot = make_transform(frame.odom.position, frame.odom.orientation)
    camera = None
    if stereo is not None:
        camera = _lookup(tf, fixed_frame, stereo.left_info.frame_id or stereo.left.frame_id, stamp)
    return ViewFrame(
        index=index,
        stamp_ns=stamp,
        processed=False,
        lidar_points=points,
        robot_pose=robot,
        camera_pose=camera,
        left_image=stereo.left if stereo is not None else None,
        right_image=stereo.right if stereo is not None else None,
        left_info=stereo.left_info if stereo is not None else None,
    )


def with_result(
    view: ViewFrame, per: Any, costmaps: Mapping[str, np.ndarray], grid: Any
) -> ViewFrame:
    """``view`` completed with the engine's ``Perception`` of the frame and the costmap layers
    the robot had then (``grid``: their ``GridSpec``). The raw LiDAR points stay (the same
    scan through the same TF); poses come from the perception when it has them."""
    return replace(
        view,
        processed=True,
        robot_pose=per.robot_pose if per.robot_pose is not None else view.robot_pose,
        camera_pose=per.camera_pose if per.camera_pose is not None else view.camera_pose,
        left_detections=tuple(per.left_detections),
        right_detections=tuple(per.right_detections),
        estimates=tuple(per.estimates),
        unestimated=tuple(
            (per.left_detections[i], why)
            for i, why in zip(per.unmatched_left, per.unmatched_reasons, strict=False)
            if 0 <= i < len(per.left_detections)
        ),
        cylinders=tuple(per.cylinders),
        obstacle_points=np.asarray(per.obstacle_points, dtype=np.float32).reshape(-1, 3),
        obstacle_index=np.asarray(per.obstacle_index).reshape(-1),
        costmaps=dict(costmaps),
        grid=grid,
        comparison=per.comparison,
        notes=tuple(per.notes),
        timings=dict(per.timings),
    )
