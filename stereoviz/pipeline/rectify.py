"""Stereo rectification of raw camera images from their CameraInfo, as ROS ``image_proc`` does.

A raw image (``image_raw``) is distorted and not row-aligned with its partner; its CameraInfo
says how to fix that: ``K`` and ``D`` (per ``distortion_model``) describe the lens, ``R`` rotates
the camera into the pair's common rectified orientation, and ``P`` is the rectified camera's
projection (for the right camera ``P[0, 3] = -fx * B``). Rectifying fills every pixel of the
rectified image from where its ray was seen in the raw image (``cv2.initUndistortRectifyMap``;
``cv2.fisheye.initUndistortRectifyMap`` for ``equidistant``), then ``cv2.remap``.

Both cameras of a pair are rectified onto ONE intrinsic matrix, the left camera's ``P[:, :3]``:
the rectified cameras share their orientation, so the right one may get any intrinsics, and with
the left's the two images share rows and principal point even when the calibration gave the
right camera another ``cy`` or ``cx`` (calibrations without ``CALIB_ZERO_DISPARITY``). The
baseline is kept: ``B = P_l[0, 3] / P_l[0, 0] - P_r[0, 3] / P_r[0, 0]``.

A rectified image gets the CameraInfo ``image_proc`` users expect: ``D = 0`` (``plumb_bob``),
``R = I``, ``K = P[:, :3]``, so :func:`needs_rectification` of it is False and nothing is ever
rectified twice. Remap tables depend only on the calibration and are cached
(:class:`RectifyMaps`), so a recording costs one ``initUndistortRectifyMap`` per camera.

Binning (``binning_x``/``binning_y`` > 1): K and P describe the full sensor; they are scaled to
the binned image, as ``image_geometry`` does. ROI is not part of our CameraInfo and is ignored.
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from collections.abc import Collection
from dataclasses import replace

import cv2
import numpy as np

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.types import CameraInfo, ImageFrame, StereoPair

__all__ = [
    "FISHEYE_MODELS",
    "PINHOLE_MODELS",
    "RectifyMaps",
    "check_stereo_calibration",
    "describe_distortion",
    "needs_rectification",
    "plan_rectification",
    "rectified_info",
    "rectify_image",
    "rectify_pair",
]

#: ``distortion_model`` values handled by OpenCV's pinhole model (Brown–Conrady and the
#: rational extension; OpenCV takes 4, 5, 8, 12 or 14 coefficients).
PINHOLE_MODELS = ("plumb_bob", "rational_polynomial")
#: Kannala–Brandt fisheye models (4 coefficients k1..k4). ROS calls it ``equidistant``; some
#: drivers write ``fisheye`` or ``kannala_brandt``.
FISHEYE_MODELS = ("equidistant", "fisheye", "kannala_brandt")
_PINHOLE_LENGTHS = (4, 5, 8, 12, 14)
_SIDES = ("left", "right")

# Tolerances: CameraInfo values are written as float64 text or binary; a rectified camera has
# R exactly I and K exactly P[:, :3], a calibrated raw one differs by far more than these.
_ROT_ATOL = 1e-6
_MATRIX_RTOL = 1e-6
_ROW_TOL_PX = 0.5  # rectified rows must agree to better than half a pixel
_FOCAL_RTOL = 1e-3


# --------------------------------------------------------------------------------------------
# Reading a CameraInfo
# --------------------------------------------------------------------------------------------


def _name(info: CameraInfo, side: str = "") -> str:
    who = f"CameraInfo {info.frame_id!r}" if info.frame_id else "CameraInfo"
    return f"{who} ({side})" if side else who


def _matrices(info: CameraInfo) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """K (3, 3), D (n,), R (3, 3), P (3, 4) as float64, binning applied, an unset (all-zero) R
    read as identity (drivers without a stereo calibration publish zeros)."""
    K = np.asarray(info.K, dtype=np.float64).reshape(3, 3).copy()
    D = np.asarray(info.D, dtype=np.float64).reshape(-1)
    R = np.asarray(info.R, dtype=np.float64).reshape(3, 3)
    P = np.asarray(info.P, dtype=np.float64).reshape(3, 4).copy()
    if not R.any():
        R = np.eye(3)
    bx, by = max(int(info.binning_x), 1), max(int(info.binning_y), 1)
    if bx > 1 or by > 1:
        scale = np.diag([1.0 / bx, 1.0 / by, 1.0])
        K, P = scale @ K, scale @ P
    return K, D, R, P


def _size(info: CameraInfo) -> tuple[int, int]:
    """(width, height) of the image the CameraInfo describes (binning applied)."""
    bx, by = max(int(info.binning_x), 1), max(int(info.binning_y), 1)
    return int(info.width) // bx, int(info.height) // by


def _scale(K: np.ndarray) -> float:
    """The tolerance scale of a K: its focal length, 1 for a tiny or NaN/inf one (a NaN
    tolerance would make every comparison warn; check_stereo_calibration names the NaN)."""
    f = abs(float(K[0, 0]))
    return f if math.isfinite(f) and f > 1.0 else 1.0


def _is_identity(K: np.ndarray, D: np.ndarray, R: np.ndarray, new: np.ndarray) -> bool:
    """True when the map K, D, R → ``new`` (3, 3) moves no pixel."""
    if D.size and np.any(D != 0):
        return False
    if not np.allclose(R, np.eye(3), rtol=0.0, atol=_ROT_ATOL):
        return False
    return bool(np.allclose(K, new, rtol=0.0, atol=_MATRIX_RTOL * _scale(K)))


def needs_rectification(info: CameraInfo) -> bool:
    """True when the image this CameraInfo describes is not yet rectified: non-zero distortion
    ``D``, a rectification rotation ``R`` ≠ I, or intrinsics ``K`` ≠ ``P[:, :3]``.

    A camera with no distortion, ``R = I`` and an unset (all-zero) ``P`` needs nothing either:
    there is no rectified camera to map to (:func:`check_stereo_calibration` then complains
    about the zero focal length, not this function).
    """
    K, D, R, P = _matrices(info)
    if not P.any():
        return bool((D.size and np.any(D != 0)) or not np.allclose(R, np.eye(3), atol=_ROT_ATOL))
    return not _is_identity(K, D, R, P[:, :3])


def describe_distortion(info: CameraInfo) -> str:
    """Why a CameraInfo needs rectification, for reports: ``"plumb_bob distortion, R ≠ I"``;
    ``""`` when it does not."""
    if not needs_rectification(info):
        return ""
    K, D, R, P = _matrices(info)
    parts = []
    if D.size and np.any(D != 0):
        parts.append(f"{info.distortion_model or 'unnamed'} distortion")
    if not np.allclose(R, np.eye(3), atol=_ROT_ATOL):
        parts.append("R ≠ I")
    if P.any() and not np.allclose(K, P[:, :3], atol=_MATRIX_RTOL * _scale(K)):
        parts.append("K ≠ P")
    return ", ".join(parts)


def rectified_info(info: CameraInfo, P: np.ndarray | None = None) -> CameraInfo:
    """The CameraInfo of the rectified image: ``D = 0`` (``plumb_bob``), ``R = I``,
    ``K = P[:, :3]``, binning folded in. ``P``: (3, 4) projection of the rectified image
    (default: the info's own, binning applied)."""
    _, _, _, own = _matrices(info)
    proj = own if P is None else np.asarray(P, dtype=np.float64).reshape(3, 4).copy()
    width, height = _size(info)
    return replace(
        info,
        width=width,
        height=height,
        distortion_model="plumb_bob",
        D=np.zeros(5),
        K=proj[:, :3].copy(),
        R=np.eye(3),
        P=proj,
        binning_x=0,
        binning_y=0,
    )


# --------------------------------------------------------------------------------------------
# Consistency of a pair's calibration
# --------------------------------------------------------------------------------------------


def _baseline(P_l: np.ndarray, P_r: np.ndarray) -> float:
    """Metres: ``P_l[0, 3] / fx_l - P_r[0, 3] / fx_r`` (ROS: right ``P[0, 3] = -fx * B``)."""
    return float(P_l[0, 3] / P_l[0, 0] - P_r[0, 3] / P_r[0, 0])


def check_stereo_calibration(
    left_info: CameraInfo,
    right_info: CameraInfo,
    *,
    rectified: bool | None = None,
    swap_hint: str = "swap the left and right image topics (--topic left_image=… right_image=…)",
) -> None:
    """Raise RecordingError (one line, with a hint) unless the two CameraInfos describe one
    horizontal stereo pair that stereoviz can rectify and measure.

    Checked: finite values; one image size; focal lengths > 0 in ``P`` (and in ``K`` for a
    camera still to be rectified); a horizontal rig (``P[1, 3] = P[2, 3] = 0``); a positive
    baseline from the right ``P[0, 3] = -fx * B`` (a negative one means left and right are
    swapped, ``swap_hint`` says how to fix it; zero means no stereo calibration). For a pair
    whose images are already ``rectified`` (None: decided by :func:`needs_rectification`), the
    two ``P`` must also share ``fx``, ``fy`` and ``cy`` (rows aligned); a different ``cx`` only
    warns (RecordingWarning): its disparity offset is not modelled and biases depths.
    """
    infos = {"left": left_info, "right": right_info}
    mats = {side: _matrices(info) for side, info in infos.items()}
    for side, info in infos.items():
        for what, m in zip("KDRP", mats[side], strict=True):
            if not np.all(np.isfinite(m)):
                raise RecordingError(
                    f"{_name(info, side)}: expected finite values in {what}, found {m.tolist()}"
                )
    lw, lh = _size(left_info)
    rw, rh = _size(right_info)
    if lw and lh and rw and rh and (lw, lh) != (rw, rh):
        raise RecordingError(
            f"{_name(left_info, 'left')} / {_name(right_info, 'right')}: expected one image size "
            f"for both cameras, found {lw}x{lh} vs {rw}x{rh}; calibrate both cameras at the "
            "resolution they were recorded at"
        )
    if rectified is None:
        rectified = not (needs_rectification(left_info) or needs_rectification(right_info))
    for side, info in infos.items():
        K, _, _, P = mats[side]
        where = [("P", P)] if rectified else [("P", P), ("K", K)]
        for what, m in where:
            if not (m[0, 0] > 0 and m[1, 1] > 0):
                raise RecordingError(
                    f"{_name(info, side)}: expected focal lengths {what}[0,0], {what}[1,1] > 0, "
                    f"found {m[0, 0]:g}, {m[1, 1]:g}; the camera has no stereo calibration — "
                    "calibrate the pair (ros2 run camera_calibration cameracalibrator with "
                    "left:=… right:=…) or fix the driver's camera_info"
                )
    P_l, P_r = mats["left"][3], mats["right"][3]
    for side, P in (("left", P_l), ("right", P_r)):
        if abs(P[1, 3]) > 1e-9 * P[1, 1] or abs(P[2, 3]) > 1e-9:
            raise RecordingError(
                f"{_name(infos[side], side)}: expected a horizontal stereo pair "
                f"(P[1,3] = P[2,3] = 0), found P[1,3] = {P[1, 3]:g}, P[2,3] = {P[2, 3]:g}; "
                "vertical or 3-D-offset rigs are not supported"
            )
    baseline = _baseline(P_l, P_r)
    if abs(baseline) < 1e-9:
        raise RecordingError(
            f"{_name(right_info, 'right')}: expected P[0,3] = -fx*B < 0 (the baseline), found "
            f"P[0,3] = {P_r[0, 3]:g} with left P[0,3] = {P_l[0, 3]:g}: a monocular calibration, "
            "not a stereo one; calibrate the two cameras as a pair"
        )
    if baseline < 0:
        raise RecordingError(
            f"{_name(right_info, 'right')}: expected P[0,3] = -fx*B < 0, found "
            f"P[0,3] = {P_r[0, 3]:g} (baseline {baseline:.4g} m, negative): left and right look "
            f"swapped; {swap_hint}"
        )
    if not rectified:
        return
    (fx_l, fy_l, cx_l, cy_l), (fx_r, fy_r, cx_r, cy_r) = (
        (float(P[0, 0]), float(P[1, 1]), float(P[0, 2]), float(P[1, 2])) for P in (P_l, P_r)
    )
    pair = f"{_name(left_info, 'left')} / {_name(right_info, 'right')}"
    if abs(fx_l - fx_r) > _FOCAL_RTOL * fx_l or abs(fy_l - fy_r) > _FOCAL_RTOL * fy_l:
        raise RecordingError(
            f"{pair}: expected one rectified focal length for both images, found "
            f"fx {fx_l:g} vs {fx_r:g}, fy {fy_l:g} vs {fy_r:g} px; the images are not a "
            "rectified pair — record the raw images (image_raw) and let stereoviz rectify them"
        )
    if abs(cy_l - cy_r) > _ROW_TOL_PX:
        raise RecordingError(
            f"{pair}: expected rectified rows to align (equal P[1,2] = cy), found cy "
            f"{cy_l:g} vs {cy_r:g} px; record the raw images (image_raw) and let stereoviz "
            "rectify them"
        )
    if abs(cx_l - cx_r) > _ROW_TOL_PX:
        warnings.warn(
            f"{pair}: rectified principal points differ by {cx_l - cx_r:g} px (P[0,2]); "
            "stereoviz does not model that disparity offset, so depths are biased — rectify "
            "with CALIB_ZERO_DISPARITY or record the raw images",
            RecordingWarning,
            stacklevel=2,
        )


# --------------------------------------------------------------------------------------------
# Remap tables
# --------------------------------------------------------------------------------------------


def _distortion_for_opencv(info: CameraInfo, D: np.ndarray) -> tuple[bool, np.ndarray]:
    """(fisheye?, coefficients as OpenCV wants them) or RecordingError for an unknown model
    with non-zero coefficients or a coefficient count OpenCV cannot take."""
    model = (info.distortion_model or "").strip().lower()
    if model in FISHEYE_MODELS:
        if D.size < 4 or np.any(D[4:] != 0):
            raise RecordingError(
                f"{_name(info)}: distortion_model {info.distortion_model!r} expects 4 "
                f"coefficients k1..k4, found {D.size} ({D.tolist()})"
            )
        return True, D[:4].reshape(4, 1).copy()
    if model in PINHOLE_MODELS or not np.any(D != 0):
        # A model name OpenCV does not know is harmless when every coefficient is zero.
        if D.size == 0:
            return False, np.zeros(5)
        n = next((k for k in _PINHOLE_LENGTHS if k >= D.size), None)
        if n is None:
            raise RecordingError(
                f"{_name(info)}: distortion_model {info.distortion_model!r} with {D.size} "
                f"coefficients; expected at most 14 (k1, k2, p1, p2, k3 … τx, τy)"
            )
        # Missing trailing coefficients are zeros of the longer model: same mapping.
        return False, np.concatenate([D, np.zeros(n - D.size)])
    raise RecordingError(
        f"{_name(info)}: unsupported distortion_model {info.distortion_model!r}; expected one of "
        f"{', '.join(PINHOLE_MODELS + FISHEYE_MODELS)}"
    )


def _key(info: CameraInfo, new: np.ndarray) -> tuple:
    K = np.asarray(info.K, dtype=np.float64)
    D = np.asarray(info.D, dtype=np.float64)
    R = np.asarray(info.R, dtype=np.float64)
    return (
        int(info.width),
        int(info.height),
        int(info.binning_x),
        int(info.binning_y),
        info.distortion_model,
        K.tobytes(),
        D.tobytes(),
        R.tobytes(),
        np.asarray(new, dtype=np.float64).tobytes(),
    )


class RectifyMaps:
    """Remap tables per calibration: computed on first use, then reused (LRU of
    ``max_entries``; a recording has one per camera unless its calibration changes).

    ``computed`` counts the tables built so far (each ``initUndistortRectifyMap`` call).
    """

    def __init__(self, max_entries: int = 8) -> None:
        if max_entries < 1:
            raise ValueError(f"max_entries: expected >= 1, got {max_entries}")
        self.max_entries = max_entries
        self.computed = 0
        self._maps: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def __len__(self) -> int:
        return len(self._maps)

    def get(self, info: CameraInfo, new_matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ``cv2.remap`` tables from the raw image of ``info`` to the rectified image with
        intrinsics ``new_matrix`` (3, 3): ``(map1 (H, W, 2) int16, map2 (H, W) uint16)``, the
        fixed-point form (1/32 px) that ``cv2.remap`` runs fastest."""
        key = _key(info, new_matrix)
        hit = self._maps.get(key)
        if hit is not None:
            self._maps.move_to_end(key)
            return hit
        K, D, R, _ = _matrices(info)
        fisheye, coeffs = _distortion_for_opencv(info, D)
        width, height = _size(info)
        if not (width > 0 and height > 0):
            raise RecordingError(
                f"{_name(info)}: expected the calibrated image size, found {info.width}x"
                f"{info.height}"
            )
        new = np.asarray(new_matrix, dtype=np.float64).reshape(3, 3)
        init = cv2.fisheye.initUndistortRectifyMap if fisheye else cv2.initUndistortRectifyMap
        try:
            maps = init(K, coeffs, R, new, (width, height), cv2.CV_16SC2)
        except cv2.error as exc:  # a singular K, R or new matrix (e.g. a 1e300 entry)
            why = str(exc).strip().splitlines()[-1].strip() or "cv2.error"
            raise RecordingError(
                f"{_name(info)}: calibration cannot be inverted for rectification "
                f"(K {K.tolist()}, R {R.tolist()}): {why}"
            ) from None
        self.computed += 1
        self._maps[key] = (maps[0], maps[1])
        while len(self._maps) > self.max_entries:
            self._maps.popitem(last=False)
        return self._maps[key]


# --------------------------------------------------------------------------------------------
# Rectifying images and pairs
# --------------------------------------------------------------------------------------------


def rectify_image(
    image: ImageFrame,
    info: CameraInfo,
    new_P: np.ndarray,
    maps: RectifyMaps,
) -> tuple[ImageFrame, CameraInfo]:
    """One raw image → (rectified image, its CameraInfo with projection ``new_P`` (3, 4)).

    ``image.data``: (H, W) or (H, W, 3) of any dtype ``cv2.remap`` takes (uint8, uint16,
    float32); bilinear interpolation, pixels seen by no raw pixel are 0. Raises RecordingError
    when the image size is not the calibrated one. Returns the image and the info unchanged
    (the same objects) when the map would move no pixel.
    """
    new_P = np.asarray(new_P, dtype=np.float64).reshape(3, 4)
    width, height = _size(info)
    if width and height and (image.width, image.height) != (width, height):
        raise RecordingError(
            f"{_name(info)}: calibrated for {width}x{height} px (binning "
            f"{max(info.binning_x, 1)}x{max(info.binning_y, 1)}), the image is "
            f"{image.width}x{image.height}; record camera_info for the image's resolution"
        )
    if not (width and height):
        info = replace(info, width=image.width, height=image.height, binning_x=0, binning_y=0)
    K, D, R, _ = _matrices(info)
    if _is_identity(K, D, R, new_P[:, :3]):
        return image, info
    map1, map2 = maps.get(info, new_P[:, :3])
    data = np.ascontiguousarray(image.data)
    out = cv2.remap(
        data, map1, map2, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )
    return replace(image, data=out), rectified_info(info, new_P)


def rectify_points(points_xy: np.ndarray, info: CameraInfo, new_matrix: np.ndarray) -> np.ndarray:
    """Raw-image pixels → the pixels where :func:`rectify_image` puts them.

    ``points_xy``: (N, 2) pixel coordinates in the raw image of ``info``; ``new_matrix``: the
    rectified intrinsics (3, 3), or a projection (3, 4) whose first three columns are used.
    Returns (N, 2) float64 (``cv2.undistortPoints`` / ``cv2.fisheye.undistortPoints`` with the
    camera's R, the inverse of the remap tables' mapping).
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 1, 2)
    if len(pts) == 0:
        return np.zeros((0, 2))
    K, D, R, _ = _matrices(info)
    fisheye, coeffs = _distortion_for_opencv(info, D)
    new = np.asarray(new_matrix, dtype=np.float64)[:3, :3]
    if fisheye:
        out = cv2.fisheye.undistortPoints(pts, K, coeffs, R=R, P=new)
    else:
        # OpenCV's default 5 iterations leave ~0.5 px near the corners of a wide lens.
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
        out = cv2.undistortPoints(pts, K, coeffs, R=R, P=new, criteria=crit)
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def unrectify_points(points_xy: np.ndarray, info: CameraInfo, new_matrix: np.ndarray) -> np.ndarray:
    """Rectified pixels → where the raw image of ``info`` saw them (the inverse of
    :func:`rectify_points`: the remap tables' own mapping). (N, 2) in, (N, 2) float64 out."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return np.zeros((0, 2))
    K, D, R, _ = _matrices(info)
    fisheye, coeffs = _distortion_for_opencv(info, D)
    new = np.asarray(new_matrix, dtype=np.float64)[:3, :3]
    rays = np.column_stack([pts, np.ones(len(pts))]) @ np.linalg.inv(new).T
    rvec = cv2.Rodrigues(R.T)[0]  # rectified camera -> raw camera
    project = cv2.fisheye.projectPoints if fisheye else cv2.projectPoints
    out = project(rays.reshape(-1, 1, 3), rvec, np.zeros(3), K, coeffs)[0]
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def _box_outline(box: tuple[float, float, float, float], samples: int) -> np.ndarray:
    x1, y1, x2, y2 = (float(v) for v in box)
    t = np.linspace(0.0, 1.0, max(int(samples), 2))
    xs, ys = x1 + (x2 - x1) * t, y1 + (y2 - y1) * t
    return np.concatenate(
        [
            np.column_stack([xs, np.full_like(xs, y1)]),
            np.column_stack([xs, np.full_like(xs, y2)]),
            np.column_stack([np.full_like(ys, x1), ys]),
            np.column_stack([np.full_like(ys, x2), ys]),
        ]
    )


def _bounds(points: np.ndarray, info: CameraInfo) -> tuple[float, float, float, float]:
    w, h = _size(info)
    lo = np.clip(points.min(axis=0), 0.0, [w, h])
    hi = np.clip(points.max(axis=0), 0.0, [w, h])
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def unrectify_box(
    box: tuple[float, float, float, float],
    info: CameraInfo,
    new_matrix: np.ndarray,
    samples: int = 9,
) -> tuple[float, float, float, float]:
    """The box around a rectified-image box's outline in the raw image of ``info`` (clipped
    to it): where to draw a detection on the recorded image."""
    return _bounds(unrectify_points(_box_outline(box, samples), info, new_matrix), info)


def rectify_box(
    box: tuple[float, float, float, float],
    info: CameraInfo,
    new_matrix: np.ndarray,
    samples: int = 9,
) -> tuple[float, float, float, float]:
    """The axis-aligned box (x1, y1, x2, y2) around a raw-image box's outline after
    rectification (distortion bends its edges, so ``samples`` points per edge are mapped),
    clipped to the rectified image."""
    return _bounds(rectify_points(_box_outline(box, samples), info, new_matrix), info)


def plan_rectification(
    left_info: CameraInfo,
    right_info: CameraInfo,
    *,
    rectified_sides: Collection[str] = (),
) -> dict[str, bool]:
    """Which images of a pair :func:`rectify_pair` remaps: ``{"left": bool, "right": bool}``.

    ``rectified_sides``: sides known to be rectified already (e.g. by their ``image_rect``
    topic name), never remapped. The pair is rectified when a remaining side
    :func:`needs_rectification`; then every remaining side whose map is not the identity onto
    the left camera's rectified intrinsics is remapped.
    """
    _check_sides(rectified_sides)
    infos = {"left": left_info, "right": right_info}
    candidates = [s for s in _SIDES if s not in rectified_sides]
    if not any(needs_rectification(infos[s]) for s in candidates):
        return {"left": False, "right": False}
    _, _, _, P_l = _matrices(left_info)
    plan = {"left": False, "right": False}
    for side in candidates:
        K, D, R, _ = _matrices(infos[side])
        plan[side] = not _is_identity(K, D, R, P_l[:, :3])
    return plan


def _check_sides(sides: Collection[str]) -> None:
    bad = sorted(set(sides) - set(_SIDES))
    if bad:
        raise ValueError(f"rectified_sides: expected 'left'/'right', got {bad}")


def rectify_pair(
    pair: StereoPair,
    maps: RectifyMaps | None = None,
    *,
    rectified_sides: Collection[str] = (),
    swap_hint: str | None = None,
) -> StereoPair:
    """The pair with raw images rectified (both onto the left camera's ``P[:, :3]``) and
    CameraInfos that say so (``D = 0``, ``R = I``, ``K = P[:, :3]``).

    ``maps``: the remap-table cache to use (a fresh one otherwise: pass one to reuse tables
    across frames). ``rectified_sides``: sides whose images are rectified already whatever their
    CameraInfo says (``image_rect`` topics published beside the raw calibration); they are not
    remapped, only their CameraInfo is normalised. An already-rectified pair comes back as the
    same object. Raises RecordingError (see :func:`check_stereo_calibration`, ``swap_hint``)
    when the calibration cannot be used.
    """
    _check_sides(rectified_sides)
    plan = plan_rectification(pair.left_info, pair.right_info, rectified_sides=rectified_sides)
    if not any(plan.values()):
        # Nothing to remap; a side rectified by name may still carry the raw calibration.
        infos = {"left": pair.left_info, "right": pair.right_info}
        fixed = {
            s: rectified_info(i) if s in rectified_sides and needs_rectification(i) else i
            for s, i in infos.items()
        }
        if all(fixed[s] is infos[s] for s in _SIDES):
            return pair
        return replace(pair, left_info=fixed["left"], right_info=fixed["right"])
    kwargs = {} if swap_hint is None else {"swap_hint": swap_hint}
    check_stereo_calibration(pair.left_info, pair.right_info, rectified=False, **kwargs)
    maps = maps if maps is not None else RectifyMaps()
    _, _, _, P_l = _matrices(pair.left_info)
    _, _, _, P_r = _matrices(pair.right_info)
    common = P_l[:, :3]
    new_left = P_l.copy()
    new_right = np.zeros((3, 4))
    new_right[:, :3] = common
    # Same baseline on the common intrinsics: P'_r[0,3] = P_l[0,3] - fx * B.
    new_right[0, 3] = P_l[0, 3] - common[0, 0] * _baseline(P_l, P_r)
    out = {}
    for side, image, info, new_P in (
        ("left", pair.left, pair.left_info, new_left),
        ("right", pair.right, pair.right_info, new_right),
    ):
        if plan[side]:
            out[side] = rectify_image(image, info, new_P, maps)
        elif side in rectified_sides:
            out[side] = (image, rectified_info(info) if needs_rectification(info) else info)
        else:
            # Already on the common intrinsics (identity map): only the baseline form changes.
            out[side] = (image, rectified_info(info, new_P))
    return StereoPair(
        stamp_ns=pair.stamp_ns,
        left=out["left"][0],
        right=out["right"][0],
        left_info=out["left"][1],
        right_info=out["right"][1],
    )
