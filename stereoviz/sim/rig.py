"""The simulated robot's sensors: a rectified stereo pair, a 2-D LiDAR, and the calibration knob.

Frames (REP 103/105): ``base_link`` on the floor under the robot's centre, x forward;
``laser`` at :attr:`RigConfig.laser_position`; ``camera_left`` / ``camera_right`` (x forward,
body convention) with their ``*_optical`` children (z forward, x right, y down).

The *recorded* rig (TF and CameraInfo) is the nominal design: left camera at
``camera_position + (0, B/2, 0)``, right camera ``B`` further along −y, both looking forward,
principal point ``(cx, cy)``. The *true* rig the renderer uses differs by a
:class:`CalibrationError`: true baseline, a yaw of the right camera, and a principal-point offset
of the right camera, as on a real robot whose calibration has drifted.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from stereoviz.errors import ConfigError
from stereoviz.pipeline.transforms import make_transform, matrix_to_quaternion
from stereoviz.types import CameraInfo, Transform

#: Rotation from a body-convention camera frame (x forward, z up) to its optical frame
#: (z forward, x right, y down): columns are the optical axes in body coordinates.
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class PinholeCamera:
    """A lens-free (rectified) pinhole camera. Pixel centres at integer coordinates (OpenCV)."""

    width: int = 640
    height: int = 480
    fx: float = 460.0
    fy: float = 460.0
    cx: float = 319.5
    cy: float = 239.5

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_deg(self) -> float:
        return float(np.degrees(2.0 * np.arctan(self.width / (2.0 * self.fx))))


@dataclass(frozen=True)
class CalibrationError:
    """How the true rig differs from the recorded (nominal) one.

    ``true_baseline_m``: distance between the real optical centres; ``recorded_baseline_m``: what
    TF and CameraInfo say. ``yaw_rad``: rotation of the real right camera about base_link z
    (positive turns it left, towards the left camera's view: toe-in). ``principal_point_offset_px``:
    the real right camera's principal point is ``(cx + dx, cy + dy)``.
    """

    true_baseline_m: float = 0.206
    recorded_baseline_m: float = 0.200
    yaw_rad: float = float(np.radians(0.1))
    principal_point_offset_px: tuple[float, float] = (1.0, 0.0)

    @classmethod
    def none(cls, baseline_m: float = 0.2) -> CalibrationError:
        """A perfectly calibrated rig of ``baseline_m``."""
        return cls(baseline_m, baseline_m, 0.0, (0.0, 0.0))

    @property
    def is_exact(self) -> bool:
        return (
            self.true_baseline_m == self.recorded_baseline_m
            and self.yaw_rad == 0.0
            and tuple(self.principal_point_offset_px) == (0.0, 0.0)
        )

    def as_metadata(self) -> dict[str, str]:
        dx, dy = self.principal_point_offset_px
        return {
            "true_baseline_m": f"{self.true_baseline_m:.6f}",
            "recorded_baseline_m": f"{self.recorded_baseline_m:.6f}",
            "right_camera_yaw_rad": f"{self.yaw_rad:.8f}",
            "right_principal_point_offset_px": f"{dx:.4f},{dy:.4f}",
        }


@dataclass(frozen=True)
class LidarConfig:
    """A 360° 2-D LiDAR: ``n_rays`` beams from ``angle_min`` counter-clockwise, range noise σ."""

    n_rays: int = 720
    angle_min: float = -np.pi
    range_min: float = 0.12
    range_max: float = 12.0
    noise_sigma_m: float = 0.01
    rate_hz: float = 10.0

    @property
    def angle_increment(self) -> float:
        return 2.0 * np.pi / self.n_rays

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.n_rays - 1) * self.angle_increment

    def angles(self) -> np.ndarray:
        """(n_rays,) float64 beam angles in the laser frame, radians."""
        return self.angle_min + np.arange(self.n_rays) * self.angle_increment


@dataclass(frozen=True)
class RigConfig:
    """The whole sensor rig. Positions are in base_link, metres."""

    camera: PinholeCamera = field(default_factory=PinholeCamera)
    camera_position: tuple[float, float, float] = (0.10, 0.0, 0.55)
    calibration: CalibrationError = field(default_factory=CalibrationError)
    camera_rate_hz: float = 10.0
    laser_position: tuple[float, float, float] = (0.0, 0.0, 0.25)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    odom_rate_hz: float = 25.0
    left_frame: str = "camera_left"
    right_frame: str = "camera_right"
    laser_frame: str = "laser"
    base_frame: str = "base_link"
    odom_frame: str = "odom"

    def __post_init__(self) -> None:
        c = self.calibration
        if not (0.01 <= c.true_baseline_m <= 2.0 and 0.01 <= c.recorded_baseline_m <= 2.0):
            raise ConfigError(
                f"rig calibration baseline: expected 0.01…2 m; found true {c.true_baseline_m}, "
                f"recorded {c.recorded_baseline_m}"
            )
        for name, rate in (("camera_rate_hz", self.camera_rate_hz),
                           ("lidar.rate_hz", self.lidar.rate_hz),
                           ("odom_rate_hz", self.odom_rate_hz)):  # fmt: skip
            if not 0.1 <= rate <= 200.0:
                raise ConfigError(f"rig {name}: expected 0.1…200 Hz; found {rate}")

    def with_calibration(self, calibration: CalibrationError) -> RigConfig:
        return replace(self, calibration=calibration)

    # --- poses ---------------------------------------------------------------------------

    def camera_body_pose(self, side: str, *, true: bool) -> np.ndarray:
        """(4, 4) pose of ``camera_<side>`` (body convention) in base_link, nominal or true."""
        c = self.calibration
        x, y, z = self.camera_position
        left_y = y + c.recorded_baseline_m / 2.0
        if side == "left":
            return make_transform(np.array([x, left_y, z]), np.eye(3))
        if side != "right":
            raise ValueError(f"side: expected 'left' or 'right'; found {side!r}")
        if not true:
            return make_transform(np.array([x, left_y - c.recorded_baseline_m, z]), np.eye(3))
        cy, sy = np.cos(c.yaw_rad), np.sin(c.yaw_rad)
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        return make_transform(np.array([x, left_y - c.true_baseline_m, z]), rz)

    def optical_pose(self, side: str, *, true: bool) -> np.ndarray:
        """(4, 4) pose of ``camera_<side>_optical`` in base_link (maps optical → base_link)."""
        body = self.camera_body_pose(side, true=true)
        opt = np.eye(4)
        opt[:3, :3] = R_BODY_OPTICAL
        return body @ opt

    def laser_pose(self) -> np.ndarray:
        return make_transform(np.asarray(self.laser_position, dtype=np.float64), np.eye(3))

    def true_camera(self, side: str) -> PinholeCamera:
        """Intrinsics the renderer uses for ``side`` (the right one carries the offset)."""
        if side == "left":
            return self.camera
        dx, dy = self.calibration.principal_point_offset_px
        return replace(self.camera, cx=self.camera.cx + dx, cy=self.camera.cy + dy)

    # --- what gets recorded --------------------------------------------------------------

    def camera_infos(self, stamp_ns: int) -> tuple[CameraInfo, CameraInfo]:
        """Nominal ``sensor_msgs/CameraInfo`` of the rectified left and right cameras.

        Right ``P = [fx 0 cx -fx·B; 0 fy cy 0; 0 0 1 0]`` with the *recorded* baseline B.
        """
        cam = self.camera
        k = cam.K
        out = []
        for side, frame in (("left", self.left_frame), ("right", self.right_frame)):
            p = np.zeros((3, 4))
            p[:, :3] = k
            if side == "right":
                p[0, 3] = -cam.fx * self.calibration.recorded_baseline_m
            out.append(
                CameraInfo(
                    stamp_ns=stamp_ns,
                    frame_id=f"{frame}_optical",
                    width=cam.width,
                    height=cam.height,
                    distortion_model="plumb_bob",
                    D=np.zeros(5),
                    K=k.copy(),
                    R=np.eye(3),
                    P=p,
                )
            )
        return out[0], out[1]

    def static_transforms(self, stamp_ns: int) -> list[Transform]:
        """The nominal ``/tf_static`` tree: base_link → laser, → camera_*, → camera_*_optical."""

        def tf(parent: str, child: str, m: np.ndarray) -> Transform:
            return Transform(
                stamp_ns,
                parent,
                child,
                m[:3, 3].copy(),
                matrix_to_quaternion(m[:3, :3]),
                static=True,
            )

        opt = np.eye(4)
        opt[:3, :3] = R_BODY_OPTICAL
        out = [tf(self.base_frame, self.laser_frame, self.laser_pose())]
        for side, frame in (("left", self.left_frame), ("right", self.right_frame)):
            out.append(tf(self.base_frame, frame, self.camera_body_pose(side, true=False)))
            out.append(tf(frame, f"{frame}_optical", opt))
        return out

    def as_metadata(self) -> dict[str, str]:
        cam = self.camera
        meta = {
            "camera": f"{cam.width}x{cam.height} fx={cam.fx:g} fy={cam.fy:g} "
            f"cx={cam.cx:g} cy={cam.cy:g}",
            "camera_rate_hz": f"{self.camera_rate_hz:g}",
            "lidar": f"{self.lidar.n_rays} rays, {self.lidar.range_max:g} m, "
            f"sigma {self.lidar.noise_sigma_m:g} m, {self.lidar.rate_hz:g} Hz",
        }
        meta.update(self.calibration.as_metadata())
        return meta
