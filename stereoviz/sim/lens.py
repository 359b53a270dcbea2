"""Raw (unrectified) stereo cameras: lens distortion, a rotation between the cameras, and the
CameraInfo a real ``camera_calibration`` run writes for them.

A real stereo driver publishes ``image_raw``: each lens bends straight lines (radial and
tangential distortion, ROS's ``plumb_bob`` = OpenCV's ``k1, k2, p1, p2, k3``) and the two cameras
are not exactly parallel. Its ``camera_info`` holds the calibration: ``K`` and ``D`` per camera,
the rectifying rotation ``R`` and the rectified projection ``P`` (right ``P[0, 3] = −fx·B``),
which ``camera_calibration`` computes with ``cv2.stereoRectify``; ``image_proc`` (and stereoviz)
rectify from them.

The renderer needs the inverse of what rectification does: for every raw pixel, the ray it sees.
:class:`RawCamera` gives it exactly — ``cv2.undistortPoints`` (iterated to 1e-15, far past
OpenCV's 5-step default, which leaves 0.7 px at the corners of a wide lens) of every pixel centre
gives its normalised undistorted coordinates ``(x, y)``, the ray ``(x, y, 1)`` in the raw camera's
optical frame — so a raw render is the distorted view itself, not a warped pinhole image.

Geometry (:func:`stereo_calibration`): the calibration is the raw cameras' ``K``, ``D``, their
relative rotation and the baseline vector; ``cv2.stereoRectify`` turns it into ``R1, R2, P1, P2``.
The simulator then *places* the raw cameras so that the rectified frame is the rig's nominal
optical frame (the one ``/tf_static`` records): left raw camera = nominal · R1, right =
nominal · R2 (``R1`` maps raw left to rectified coordinates). A rectified raw recording therefore
shows what the pinhole (``--raw-images`` off) recording shows, and estimates land in the frame TF
names. ``alpha`` (camera_calibration's *scale* slider) is chosen so the rectified focal length is
the rig's design ``fx``; with the default lenses that is alpha ≈ 0.014: a black border of a few
dozen pixels in one corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from stereoviz.errors import ConfigError

#: OpenCV's undistortPoints iteration: converge to machine precision (see the module docstring).
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)


@dataclass(frozen=True)
class Lens:
    """One raw camera as calibrated: intrinsics in pixels and ``plumb_bob`` distortion
    ``(k1, k2, p1, p2, k3)``. Pixel centres at integer coordinates (OpenCV)."""

    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float]

    def __post_init__(self) -> None:
        # a tuple of floats whatever was passed: the calibration is cached by value
        object.__setattr__(self, "distortion", tuple(float(v) for v in self.distortion))
        values = (self.fx, self.fy, self.cx, self.cy, *self.distortion)
        if len(self.distortion) != 5 or not all(math.isfinite(v) for v in values):
            raise ConfigError(
                f"raw lens: expected finite fx, fy, cx, cy and 5 plumb_bob coefficients "
                f"(k1, k2, p1, p2, k3); found {self}"
            )
        if self.fx <= 0 or self.fy <= 0:
            raise ConfigError(f"raw lens: expected fx, fy > 0 px; found {self.fx}, {self.fy}")

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """(5,) float64 plumb_bob coefficients k1, k2, p1, p2, k3."""
        return np.asarray(self.distortion, dtype=np.float64)

    def scaled(self, s: float) -> Lens:
        """The same lens on an image ``s`` times the size (pixel centres stay pixel centres)."""
        return replace(
            self,
            fx=self.fx * s,
            fy=self.fy * s,
            cx=(self.cx + 0.5) * s - 0.5,
            cy=(self.cy + 0.5) * s - 0.5,
        )


#: A wide-angle lens pair (about 74° horizontal on the raw image), as a low-cost USB stereo
#: camera's calibration reads: strong barrel distortion, sub-pixel tangential terms, and each
#: camera a little different.
LEFT_LENS = Lens(491.6, 491.0, 322.8, 237.4, (-0.2810, 0.0712, 3.1e-4, -2.4e-4, -0.0087))
RIGHT_LENS = Lens(493.9, 493.3, 317.2, 241.9, (-0.2764, 0.0688, -1.9e-4, 4.2e-4, -0.0079))


@dataclass(frozen=True)
class RawStereoConfig:
    """The raw stereo pair. ``rotation_rad``: Rodrigues vector of the rotation ``R`` from the
    left to the right raw camera's optical frame (``X_r = R X_l + T``; default 0.37°);
    ``baseline_direction``: direction of ``T`` (scaled to the rig's baseline), right camera
    coordinates — not exactly −x, as a real mount is not. Lenses describe a 640 × 480 image and
    are scaled to the rig's camera (:meth:`for_width`)."""

    left: Lens = LEFT_LENS
    right: Lens = RIGHT_LENS
    rotation_rad: tuple[float, float, float] = (0.0031, -0.0052, 0.0024)
    baseline_direction: tuple[float, float, float] = (-1.0, 0.004, -0.006)
    reference_width: int = 640

    def __post_init__(self) -> None:
        for name in ("rotation_rad", "baseline_direction"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        angle = float(np.linalg.norm(self.rotation_rad))
        if not math.isfinite(angle) or angle > math.radians(5.0):
            raise ConfigError(
                f"raw stereo rotation_rad: expected a rotation under 5° between the cameras "
                f"(a stereo pair); found {math.degrees(angle):.3g}° ({self.rotation_rad})"
            )
        t = np.asarray(self.baseline_direction, dtype=np.float64)
        if t.shape != (3,) or not np.all(np.isfinite(t)) or t[0] >= -0.9 * np.linalg.norm(t):
            raise ConfigError(
                "raw stereo baseline_direction: expected T mostly along −x (the right camera "
                f"to the right of the left one); found {self.baseline_direction}"
            )

    def for_width(self, width: int) -> RawStereoConfig:
        """The lenses scaled to an image ``width`` px wide (the aspect ratio is the caller's)."""
        if width == self.reference_width:
            return self
        s = width / self.reference_width
        return replace(
            self,
            left=self.left.scaled(s),
            right=self.right.scaled(s),
            reference_width=width,
        )

    @property
    def rotation_deg(self) -> float:
        """Angle of the rotation between the cameras, degrees."""
        return math.degrees(float(np.linalg.norm(self.rotation_rad)))

    def as_metadata(self) -> dict[str, str]:
        def lens(n: Lens) -> str:
            d = ",".join(f"{v:.6g}" for v in n.distortion)
            return f"fx={n.fx:.6g} fy={n.fy:.6g} cx={n.cx:.6g} cy={n.cy:.6g} plumb_bob={d}"

        return {
            "raw_left_lens": lens(self.left),
            "raw_right_lens": lens(self.right),
            "raw_rotation_rad": ",".join(f"{v:.6g}" for v in self.rotation_rad),
        }


@dataclass(frozen=True)
class RawCamera:
    """A distorted camera the renderer can cast through: ``width`` × ``height`` px, intrinsics and
    ``plumb_bob`` ``distortion``. Duck-types :class:`~stereoviz.sim.rig.PinholeCamera` where the
    renderer needs ``width``, ``height``, ``fx`` (texture footprint)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float]

    @classmethod
    def from_lens(cls, lens: Lens, width: int, height: int) -> RawCamera:
        return cls(width, height, lens.fx, lens.fy, lens.cx, lens.cy, lens.distortion)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64)

    def normalised(self) -> np.ndarray:
        """(H, W, 2) float32 (read-only): undistorted normalised coordinates ``(x, y)`` of each
        pixel centre; the pixel's ray is ``(x, y, 1)`` in the optical frame."""
        return _normalised_grid(self)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) float64 raw pixel coordinates (centre convention) of ``points`` (N, 3),
        metres in this camera's optical frame, z > 0 (``cv2.projectPoints``)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 3)
        uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.D)
        return uv.reshape(-1, 2)

    def pixel_rect(
        self, x0: float, x1: float, y0: float, y1: float
    ) -> tuple[int, int, int, int] | None:
        """(y0, y1, x0, x1) row/column slice bounds of the pixels whose ray falls inside the
        normalised-coordinate box ``[x0, x1] × [y0, y1]``; None when no pixel's does. Exact:
        it tests every pixel's ray (the image of a straight-edged box is curved)."""
        gx, gy = self.normalised()[..., 0], self.normalised()[..., 1]
        inside = (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
        rows = np.flatnonzero(inside.any(axis=1))
        if rows.size == 0:
            return None
        cols = np.flatnonzero(inside[rows[0] : rows[-1] + 1].any(axis=0))
        return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


@lru_cache(maxsize=8)
def _normalised_grid(camera: RawCamera) -> np.ndarray:
    u, v = np.meshgrid(
        np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64)
    )
    pix = np.stack([u, v], axis=-1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pix, camera.K, camera.D, None, None, None, _UNDISTORT_CRITERIA)
    grid = und.reshape(camera.height, camera.width, 2).astype(np.float32)
    grid.setflags(write=False)
    return grid


@dataclass(frozen=True)
class StereoCalibration:
    """What ``cv2.stereoRectify`` made of a raw pair: ``R1``/``R2`` (3, 3) rectifying rotations
    (raw → rectified camera coordinates), ``P1``/``P2`` (3, 4) rectified projections
    (``P2[0, 3] = −fx·B``), and the ``alpha`` that gave the requested focal length."""

    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    alpha: float


@lru_cache(maxsize=32)
def stereo_calibration(
    raw: RawStereoConfig,
    width: int,
    height: int,
    baseline_m: float,
    rectified_fx: float,
) -> StereoCalibration:
    """``cv2.stereoRectify`` (``CALIB_ZERO_DISPARITY``) of the raw pair with baseline
    ``baseline_m``, with the ``alpha`` whose rectified focal length is ``rectified_fx`` px.

    Arrays are read-only; results are cached per configuration (the calibration does not
    change during a recording).
    """
    K1, D1 = raw.left.K, raw.left.D
    K2, D2 = raw.right.K, raw.right.D
    R, _ = cv2.Rodrigues(np.asarray(raw.rotation_rad, dtype=np.float64))
    t = np.asarray(raw.baseline_direction, dtype=np.float64)
    T = (t / np.linalg.norm(t) * baseline_m).reshape(3, 1)

    def rectify(alpha: float):
        return cv2.stereoRectify(
            K1, D1, K2, D2, (width, height), R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha
        )

    # The rectified focal length is linear in alpha (OpenCV interpolates its two scales).
    f0, f1 = rectify(0.0)[2][0, 0], rectify(1.0)[2][0, 0]
    alpha = float((f0 - rectified_fx) / (f0 - f1))
    if not 0.0 <= alpha <= 1.0:
        raise ConfigError(
            f"raw stereo lenses: a rectified fx of {rectified_fx:g} px needs stereoRectify "
            f"alpha {alpha:.3g}, outside 0…1 (alpha 0 gives {f0:.1f} px, 1 gives {f1:.1f} px); "
            "choose lenses whose field of view covers the rectified camera"
        )
    R1, R2, P1, P2 = (np.array(a, dtype=np.float64) for a in rectify(alpha)[:4])
    for a in (R1, R2, P1, P2):
        a.setflags(write=False)
    return StereoCalibration(R1, R2, P1, P2, alpha=alpha)
