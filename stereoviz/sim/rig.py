"""The simulated robot's sensors: a stereo pair (rectified, or raw with lens distortion), a 2-D
or 3-D LiDAR, and the calibration knob.

Frames (REP 103/105): ``base_link`` on the floor under the robot's centre, x forward;
``laser`` at :attr:`RigConfig.laser_position` (or, with a 3-D LiDAR, its own frame, e.g.
``velodyne``); ``camera_left`` / ``camera_right`` (x forward, body convention) with their
``*_optical`` children (z forward, x right, y down).

The *recorded* rig (TF and CameraInfo) is the nominal design: left camera at
``camera_position + (0, B/2, 0)``, right camera ``B`` further along −y, both looking forward,
principal point ``(cx, cy)``. The *true* rig the renderer uses differs by a
:class:`CalibrationError`: true baseline, a yaw of the right camera, and a principal-point offset
of the right camera, as on a real robot whose calibration has drifted.

With :attr:`RigConfig.raw` the cameras are raw (see :mod:`stereoviz.sim.lens`): each has its
lens' distortion and is turned by its rectifying rotation (``R1``/``R2`` of the calibration)
away from the nominal optical frame, which is the *rectified* frame; CameraInfo holds the raw
calibration (K, D, R, P) of the recorded baseline, and the calibration error applies on top.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from stereoviz.errors import ConfigError
from stereoviz.pipeline.transforms import make_transform, matrix_to_quaternion
from stereoviz.sim.lens import RawCamera, RawStereoConfig, StereoCalibration, stereo_calibration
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
class Lidar3DConfig:
    """A spinning multi-beam 3-D LiDAR (Velodyne VLP-16 / Ouster OS1 style): ``beams`` lasers at
    elevations spread evenly over ``vertical_fov_deg`` (VLP-16: ±15°, 2° apart), each fired at
    ``columns`` azimuths per revolution (1024: 0.35°, an Ouster 1024 × 10 mode; 512 halves the
    data), at ``position`` in base_link in ``frame``.
    Range noise σ ``noise_sigma_m``; returns outside ``range_min…range_max`` are dropped, as a
    Velodyne driver's unorganised cloud does. Coordinates are rounded to ``quantum_m`` (1/512 m,
    about a VLP-16's 2 mm range resolution; binary-exact steps keep the recording compressible).
    """

    beams: int = 16
    vertical_fov_deg: tuple[float, float] = (-15.0, 15.0)
    columns: int = 1024
    range_min: float = 0.4
    range_max: float = 100.0
    noise_sigma_m: float = 0.015
    rate_hz: float = 10.0
    position: tuple[float, float, float] = (0.0, 0.0, 0.40)
    frame: str = "velodyne"
    quantum_m: float = 1.0 / 512.0

    def __post_init__(self) -> None:
        if not 2 <= self.beams <= 128:
            raise ConfigError(f"3-D LiDAR beams: expected 2…128; found {self.beams}")
        if not 16 <= self.columns <= 4096:
            raise ConfigError(f"3-D LiDAR columns: expected 16…4096; found {self.columns}")
        lo, hi = self.vertical_fov_deg
        if not -90.0 < lo < hi < 90.0:
            raise ConfigError(
                f"3-D LiDAR vertical_fov_deg: expected -90 < low < high < 90; found ({lo}, {hi})"
            )
        if not 0.0 <= self.range_min < self.range_max:
            raise ConfigError(
                f"3-D LiDAR range: expected 0 <= range_min < range_max; found "
                f"{self.range_min}…{self.range_max}"
            )

    def elevations(self) -> np.ndarray:
        """(beams,) float64 beam elevations, radians, lowest first (the ring order)."""
        lo, hi = np.radians(self.vertical_fov_deg)
        return np.linspace(lo, hi, self.beams)

    def azimuths(self) -> np.ndarray:
        """(columns,) float64 firing azimuths in the sensor frame, radians, from −π ccw."""
        return -np.pi + np.arange(self.columns) * (2.0 * np.pi / self.columns)

    def pose(self) -> np.ndarray:
        """(4, 4) sensor → base_link."""
        return make_transform(np.asarray(self.position, dtype=np.float64), np.eye(3))

    def describe(self) -> str:
        lo, hi = self.vertical_fov_deg
        return (
            f"{self.beams}-beam 3-D, {self.columns} columns, {lo:g}…{hi:g}°, "
            f"{self.range_min:g}–{self.range_max:g} m, sigma {self.noise_sigma_m:g} m, "
            f"{self.rate_hz:g} Hz"
        )


#: Objects a 3-D LiDAR counts as seeing (``lidar_visible``): a LiDAR-visible part rising above
#: this height, the ``min_obstacle_height`` docs/cameras.md suggests for a 3-D LiDAR's floor.
LIDAR3D_MIN_HEIGHT_M = 0.05


@dataclass(frozen=True)
class RigConfig:
    """The whole sensor rig. Positions are in base_link, metres. ``raw``: record raw, distorted
    images with their calibration (None: ideal rectified pinhole images); ``lidar3d``: a 3-D
    LiDAR writing PointCloud2 *instead of* the 2-D ``lidar`` (None: the 2-D scan)."""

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
    raw: RawStereoConfig | None = None
    lidar3d: Lidar3DConfig | None = None

    def __post_init__(self) -> None:
        c = self.calibration
        if not (0.01 <= c.true_baseline_m <= 2.0 and 0.01 <= c.recorded_baseline_m <= 2.0):
            raise ConfigError(
                f"rig calibration baseline: expected 0.01…2 m; found true {c.true_baseline_m}, "
                f"recorded {c.recorded_baseline_m}"
            )
        for name, rate in (("camera_rate_hz", self.camera_rate_hz),
                           ("lidar.rate_hz", self.lidar_rate_hz),
                           ("odom_rate_hz", self.odom_rate_hz)):  # fmt: skip
            if not 0.1 <= rate <= 200.0:
                raise ConfigError(f"rig {name}: expected 0.1…200 Hz; found {rate}")
        if self.raw is not None:
            self.stereo_calibration()  # a lens pair that cannot cover the camera fails now

    @property
    def lidar_rate_hz(self) -> float:
        """The rate of whichever LiDAR the rig carries."""
        return self.lidar3d.rate_hz if self.lidar3d is not None else self.lidar.rate_hz

    @property
    def lidar_band(self) -> tuple[float, float]:
        """Heights (z in base_link, m) a part must reach into for the LiDAR to count as seeing
        it: the 2-D scan plane, or, for a 3-D LiDAR, everything above
        :data:`LIDAR3D_MIN_HEIGHT_M`."""
        if self.lidar3d is not None:
            return (LIDAR3D_MIN_HEIGHT_M, float("inf"))
        z = float(self.laser_position[2])
        return (z, z)

    def raw_stereo(self) -> RawStereoConfig | None:
        """The raw lenses scaled to this rig's camera, or None for an ideal pinhole pair."""
        return None if self.raw is None else self.raw.for_width(self.camera.width)

    def stereo_calibration(self) -> StereoCalibration:
        """The raw pair's calibration (``cv2.stereoRectify``) for the *recorded* baseline,
        rectified onto the rig's design focal length. Raw rigs only."""
        raw = self.raw_stereo()
        if raw is None:
            raise ConfigError("rig stereo_calibration: expected a raw rig (raw=...); found None")
        cam = self.camera
        return stereo_calibration(
            raw, cam.width, cam.height, self.calibration.recorded_baseline_m, cam.fx
        )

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
        if true and self.raw is not None:
            # raw camera → rectified (= nominal optical) coordinates is R1 / R2
            cal = self.stereo_calibration()
            opt[:3, :3] = R_BODY_OPTICAL @ (cal.R1 if side == "left" else cal.R2)
        return body @ opt

    def laser_pose(self) -> np.ndarray:
        return make_transform(np.asarray(self.laser_position, dtype=np.float64), np.eye(3))

    def true_camera(self, side: str) -> PinholeCamera | RawCamera:
        """The camera the renderer uses for ``side`` (the right one carries the principal-point
        offset): the pinhole, or with :attr:`raw` the distorted raw camera."""
        dx, dy = (0.0, 0.0) if side == "left" else self.calibration.principal_point_offset_px
        raw = self.raw_stereo()
        if raw is not None:
            lens = raw.left if side == "left" else raw.right
            lens = replace(lens, cx=lens.cx + dx, cy=lens.cy + dy)
            return RawCamera.from_lens(lens, self.camera.width, self.camera.height)
        if side == "left":
            return self.camera
        return replace(self.camera, cx=self.camera.cx + dx, cy=self.camera.cy + dy)

    # --- what gets recorded --------------------------------------------------------------

    def camera_infos(self, stamp_ns: int) -> tuple[CameraInfo, CameraInfo]:
        """Nominal ``sensor_msgs/CameraInfo`` of the rectified left and right cameras.

        Right ``P = [fx 0 cx -fx·B; 0 fy cy 0; 0 0 1 0]`` with the *recorded* baseline B.
        With :attr:`raw`: each raw camera's calibration as ``camera_calibration`` writes it
        (``K``, ``D`` plumb_bob, ``R`` = R1/R2, ``P`` = P1/P2 of :meth:`stereo_calibration`).
        """
        cam = self.camera
        raw = self.raw_stereo()
        if raw is not None:
            return self._raw_camera_infos(raw, stamp_ns)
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

    def _raw_camera_infos(
        self, raw: RawStereoConfig, stamp_ns: int
    ) -> tuple[CameraInfo, CameraInfo]:
        cal = self.stereo_calibration()
        out = []
        for lens, r, p, frame in (
            (raw.left, cal.R1, cal.P1, self.left_frame),
            (raw.right, cal.R2, cal.P2, self.right_frame),
        ):
            out.append(
                CameraInfo(
                    stamp_ns=stamp_ns,
                    frame_id=f"{frame}_optical",
                    width=self.camera.width,
                    height=self.camera.height,
                    distortion_model="plumb_bob",
                    D=lens.D,
                    K=lens.K,
                    R=np.array(r),
                    P=np.array(p),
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
        if self.lidar3d is not None:
            out = [tf(self.base_frame, self.lidar3d.frame, self.lidar3d.pose())]
        else:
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
        if self.lidar3d is not None:
            meta["lidar"] = self.lidar3d.describe()
        meta.update(self.calibration.as_metadata())
        raw = self.raw_stereo()
        if raw is not None:
            meta["images"] = "raw (plumb_bob distortion, rectified by the CameraInfo)"
            meta.update(raw.as_metadata())
            meta["raw_rectify_alpha"] = f"{self.stereo_calibration().alpha:.6f}"
        return meta
