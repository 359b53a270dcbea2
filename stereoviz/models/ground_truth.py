"""Ground truth of simulator recordings, seen from the left camera: each object's true centre
depth, lateral offset, width across the line of sight and height, per frame — what
``stereoviz calibrate`` (from a recording) and ``stereoviz evaluate`` score against.

A recording with ground truth carries ``/ground_truth/objects`` (MarkerArray: every object's
centre, orientation and full extent in ``odom``) and, per stereo frame, the true 2-D boxes of
each image (Detection2DArray, object id and occlusion). The object's centre is moved into the
left optical frame through the recording's TF at the frame's stamp.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.errors import ConfigError, RecordingError, RecordingWarning
from stereoviz.pipeline.stereo import StereoRig
from stereoviz.pipeline.transforms import TransformError, yaw_from_quaternion
from stereoviz.types import BoxAnnotation, GroundTruthObject

__all__ = ["ObjectTruth", "TruthFrame", "ground_truth_frames", "is_truncated", "object_truths"]


@dataclass(frozen=True)
class ObjectTruth:
    """One object's true state seen from the left camera: ``depth_m`` / ``lateral_m`` are the
    z / x of its centre in the left optical frame (metres), ``width_m`` its horizontal extent
    across the line of sight, ``height_m`` its height."""

    object_id: int
    class_name: str
    depth_m: float
    lateral_m: float
    width_m: float
    height_m: float


def object_truths(
    objects: Sequence[GroundTruthObject], camera_from_fixed: np.ndarray
) -> dict[int, ObjectTruth]:
    """Object id → :class:`ObjectTruth`. ``objects``: ground truth in a z-up fixed frame;
    ``camera_from_fixed``: (4, 4) ``T_camera_fixed`` (points fixed → left optical frame)."""
    t = np.asarray(camera_from_fixed, dtype=np.float64)
    cam_in_fixed = -t[:3, :3].T @ t[:3, 3]
    out = {}
    for obj in objects:
        p = t[:3, :3] @ np.asarray(obj.position, dtype=np.float64) + t[:3, 3]
        size = np.asarray(obj.size, dtype=np.float64)
        if obj.shape == "cylinder":
            width = float(size[0])
        else:
            # A box's silhouette across the line of sight (yaw about the fixed frame's z).
            sight = math.atan2(obj.position[1] - cam_in_fixed[1], obj.position[0] - cam_in_fixed[0])
            rel = yaw_from_quaternion(obj.orientation) - sight
            width = float(abs(size[0] * math.sin(rel)) + abs(size[1] * math.cos(rel)))
        out[obj.object_id] = ObjectTruth(
            obj.object_id, obj.class_name, float(p[2]), float(p[0]), width, float(size[2])
        )
    return out


def is_truncated(box: Sequence[float], width: int, height: int, margin_px: float = 1.0) -> bool:
    """Whether a pixel-edge box (x1, y1, x2, y2) touches the image border (within
    ``margin_px``): its extent is then the image's, not the object's."""
    x1, y1, x2, y2 = box
    return x1 <= margin_px or y1 <= margin_px or x2 >= width - margin_px or y2 >= height - margin_px


@dataclass(frozen=True)
class TruthFrame:
    """One frame of a recording with ground truth. ``frame``: the SensorFrame (images,
    CameraInfo, true boxes); ``rig``: from its CameraInfo; ``truths``: object id →
    ObjectTruth at the frame's stamp; ``fixed_from_camera``: (4, 4) ``T_fixed_camera``."""

    frame: Any  # stereoviz.io.frames.SensorFrame
    rig: StereoRig
    truths: dict[int, ObjectTruth]
    fixed_from_camera: np.ndarray
    gt_left: list[BoxAnnotation] = field(default_factory=list)
    gt_right: list[BoxAnnotation] = field(default_factory=list)


def ground_truth_frames(
    path: str | Path, *, every: int = 1, max_frames: int | None = None
) -> Iterator[TruthFrame]:
    """Frames of a recording with ground truth, each with its objects' truth in the left
    camera frame. ``every``: use every n-th frame; ``max_frames``: stop after that many.
    Raises RecordingError when the recording has no ground truth."""
    from stereoviz.io.mcap_reader import Recording

    if every < 1:
        raise ConfigError(f"every: expected a frame step >= 1, got {every}")
    with Recording(path) as rec:
        tm = rec.topic_map
        if tm.gt_objects is None or tm.gt_left_boxes is None or tm.gt_right_boxes is None:
            raise RecordingError(
                f"{rec.path}: expected ground truth (/ground_truth/objects and per-frame "
                "true boxes of both cameras, as `stereoviz simulate` records), found "
                + ", ".join(
                    f"{r}={getattr(tm, r) or 'none'}"
                    for r in ("gt_objects", "gt_left_boxes", "gt_right_boxes")
                )
            )
        # Ground truth changes rarely (the simulator republishes at 1 Hz): keep its history
        # and use, per frame, the latest state at or before the frame.
        history: list[tuple[int, list[GroundTruthObject]]] = []
        for _, log_ns, value in rec.messages([tm.gt_objects]):
            if isinstance(value, list):
                history.append((log_ns, value))
        if not history:
            raise RecordingError(f"{rec.path}: topic {tm.gt_objects}: no ground-truth messages")
        tf = rec.tf_buffer()
        log_times = np.array([h[0] for h in history], dtype=np.int64)
        offset = _log_minus_stamp(rec)
        n = skipped = 0
        for k, frame in enumerate(rec.frames()):
            if k % every:
                continue
            if max_frames is not None and n >= max_frames:
                break
            if frame.gt_left is None or frame.gt_right is None:
                continue
            stereo = frame.stereo
            rig = StereoRig.from_camera_info(stereo.left_info, stereo.right_info)
            # Ground truth is indexed by log time, frames by header stamp.
            i = int(np.searchsorted(log_times, frame.stamp_ns + offset, side="right")) - 1
            objects = history[max(i, 0)][1]
            fixed = objects[0].frame_id if objects else "odom"
            cam = stereo.left.frame_id or stereo.left_info.frame_id
            try:
                t_cam_fixed = tf.lookup(cam, fixed, frame.stamp_ns)
            except TransformError:
                skipped += 1  # e.g. a frame before the first odometry sample
                continue
            n += 1
            yield TruthFrame(
                frame=frame,
                rig=rig,
                truths=object_truths(objects, t_cam_fixed),
                fixed_from_camera=np.linalg.inv(t_cam_fixed),
                gt_left=list(frame.gt_left),
                gt_right=list(frame.gt_right),
            )
        if skipped:
            warnings.warn(
                f"{rec.path}: {skipped} frame(s) skipped: no TF from {fixed} to the left camera "
                "at their stamps",
                RecordingWarning,
                stacklevel=2,
            )


def _log_minus_stamp(rec: Any) -> int:
    """Log time minus header stamp of the first left image (0 when unknown): maps frame stamps
    onto the log-time axis ground-truth messages are indexed by."""
    from stereoviz.io import ros_decode

    for m in rec.raw_messages([rec.topic_map.left_image]):
        stamp = ros_decode.cdr_header_stamp(m.data)
        return 0 if stamp is None else int(m.log_time_ns - stamp)
    return 0
