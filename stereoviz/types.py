"""Values that cross module boundaries: frozen dataclasses over numpy arrays.

Conventions (ROS REP 103/105): metres, radians, integer nanoseconds for every timestamp.
Body frames are x forward, y left, z up; camera optical frames are z forward, x right, y down.
Quaternions are (x, y, z, w), as in ``geometry_msgs/msg/Quaternion``.

Arrays inside these dataclasses are not copied; treat them as read-only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# --------------------------------------------------------------------------------------------
# Sensor data
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImageFrame:
    """One decoded camera image.

    ``data``: (H, W, 3) uint8 RGB for colour images (whatever the wire encoding was: bgr8,
    rgba8, jpeg … are converted), (H, W) uint8 for mono8, (H, W) uint16 for mono16/16UC1,
    (H, W) float32 for 32FC1. ``encoding`` is the wire encoding as recorded
    (``rgb8``, ``bgr8``, ``mono8``, ``jpeg``, ``png`` …).
    """

    stamp_ns: int
    frame_id: str
    encoding: str
    data: np.ndarray

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])


@dataclass(frozen=True)
class CameraInfo:
    """``sensor_msgs/msg/CameraInfo``.

    ``K``: (3, 3) float64 intrinsics; ``D``: (n,) float64 distortion; ``R``: (3, 3) float64
    rectification rotation; ``P``: (3, 4) float64 projection of the rectified camera. For the right
    camera of a rectified pair ``P[0, 3] = -fx * B``, so the baseline is ``-P[0, 3] / P[0, 0]``.
    """

    stamp_ns: int
    frame_id: str
    width: int
    height: int
    distortion_model: str
    D: np.ndarray
    K: np.ndarray
    R: np.ndarray
    P: np.ndarray
    binning_x: int = 0
    binning_y: int = 0

    @property
    def fx(self) -> float:
        return float(self.P[0, 0])

    @property
    def fy(self) -> float:
        return float(self.P[1, 1])

    @property
    def cx(self) -> float:
        return float(self.P[0, 2])

    @property
    def cy(self) -> float:
        return float(self.P[1, 2])

    @property
    def baseline_m(self) -> float:
        """Baseline in metres from the projection matrix (0 for a left/mono camera)."""
        if self.P[0, 0] == 0:
            return 0.0
        return float(-self.P[0, 3] / self.P[0, 0])


@dataclass(frozen=True)
class LaserScan:
    """``sensor_msgs/msg/LaserScan``. ``ranges``/``intensities``: (N,) float32, metres."""

    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    intensities: np.ndarray


@dataclass(frozen=True)
class PointCloud:
    """A decoded ``sensor_msgs/msg/PointCloud2``.

    ``xyz``: (N, 3) float32, metres, in ``frame_id``. ``intensity``: (N,) float32 or None.
    ``rgb``: (N, 3) uint8 or None. Invalid points (NaN) are kept unless the caller filters them.
    """

    stamp_ns: int
    frame_id: str
    xyz: np.ndarray
    intensity: np.ndarray | None = None
    rgb: np.ndarray | None = None


@dataclass(frozen=True)
class Transform:
    """One ``geometry_msgs/msg/TransformStamped``: pose of ``child`` expressed in ``parent``.

    ``translation``: (3,) float64 metres; ``rotation``: (4,) float64 quaternion (x, y, z, w).
    """

    stamp_ns: int
    parent: str
    child: str
    translation: np.ndarray
    rotation: np.ndarray
    static: bool = False


@dataclass(frozen=True)
class Odometry:
    """``nav_msgs/msg/Odometry``: pose of ``child_frame_id`` in ``frame_id`` and its twist.

    ``position``: (3,) float64; ``orientation``: (4,) float64 (x, y, z, w);
    ``linear``/``angular``: (3,) float64 in ``child_frame_id``.
    """

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    position: np.ndarray
    orientation: np.ndarray
    linear: np.ndarray
    angular: np.ndarray


@dataclass(frozen=True)
class StereoPair:
    """Left and right images taken at (nearly) the same instant, with their calibration."""

    stamp_ns: int
    left: ImageFrame
    right: ImageFrame
    left_info: CameraInfo
    right_info: CameraInfo


# --------------------------------------------------------------------------------------------
# Recording metadata
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TopicInfo:
    """One channel of a recording as ``info`` lists it."""

    name: str
    schema_name: str
    message_encoding: str
    count: int
    rate_hz: float | None


# --------------------------------------------------------------------------------------------
# Perception results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Detection:
    """One detected object in one image. ``box``: (x1, y1, x2, y2) float, image pixels."""

    class_id: int
    class_name: str
    score: float
    box: tuple[float, float, float, float]

    @property
    def width_px(self) -> float:
        return self.box[2] - self.box[0]

    @property
    def height_px(self) -> float:
        return self.box[3] - self.box[1]


@dataclass(frozen=True)
class ObjectEstimate:
    """An object seen by the stereo pair, with its estimated depth and size.

    ``position_camera``: (3,) float64, metres, camera left optical frame (z forward).
    ``position_odom``: (3,) float64, metres, in the fixed frame, or None when no TF was available.
    """

    class_name: str
    score: float
    disparity_px: float
    depth_m: float
    width_m: float
    height_m: float
    left_box: tuple[float, float, float, float]
    right_box: tuple[float, float, float, float] | None
    position_camera: np.ndarray
    position_odom: np.ndarray | None = None
    method: str = "xgboost"


@dataclass(frozen=True)
class Cylinder:
    """An obstacle standing on the floor. ``center``: (3,) float64 floor-contact centre, metres."""

    center: np.ndarray
    radius: float
    height: float
    frame_id: str = "odom"
    label: str = ""


@dataclass(frozen=True)
class GroundTruthObject:
    """A simulated object's true state. ``position``: (3,) float64 centre in ``frame_id``;
    ``size``: (3,) float64 full extent (x, y, z) in metres; ``orientation``: (4,) (x, y, z, w).
    ``shape`` is ``cylinder`` or ``box``; ``lidar_visible`` says whether the 2-D LiDAR can see it.
    """

    object_id: int
    class_name: str
    frame_id: str
    position: np.ndarray
    orientation: np.ndarray
    size: np.ndarray
    shape: str = "cylinder"
    lidar_visible: bool = True


@dataclass(frozen=True)
class BoxAnnotation:
    """A true 2-D box of one object in one image (from ``vision_msgs/msg/Detection2DArray``).

    ``box``: (x1, y1, x2, y2) pixels; ``occlusion``: fraction of the object hidden, 0…1.
    """

    object_id: int
    class_name: str
    box: tuple[float, float, float, float]
    occlusion: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)
