"""Stereo disparity: the paper's corner offsets (Eq. 1), analytic depth, and NCC refinement.

Images are a rectified pair: the same scene row lies on the same image row in both, and a point
at depth Z (metres, along the left camera's optical axis) appears ``D = fx * B / Z`` pixels further
right in the left image than in the right one. Disparities are ``x_left - x_right`` in pixels and
positive for anything in front of the rig.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from stereoviz.errors import RecordingError
from stereoviz.types import CameraInfo

__all__ = [
    "DEFAULT_BORDER_MARGIN_PX",
    "StereoRig",
    "analytic_depth",
    "border_cut_sides",
    "corner_disparities",
    "corner_disparity",
    "disparity_of_columns",
    "edge_disparities",
    "polynomial_features",
    "refine_disparity",
    "to_gray",
]

Box = Sequence[float]


@dataclass(frozen=True)
class StereoRig:
    """What the depth and size estimates depend on: the rectified left camera's intrinsics
    (pixels), the baseline (metres) and the image size (pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    width: int
    height: int

    @property
    def focal_baseline(self) -> float:
        """``fx * B`` in pixel·metres: depth = focal_baseline / disparity."""
        return self.fx * self.baseline_m

    @classmethod
    def from_camera_info(cls, left: CameraInfo, right: CameraInfo) -> StereoRig:
        """Rig of a rectified pair from its two ``CameraInfo``s (``P`` matrices).

        ROS stores the baseline in the right camera's ``P[0, 3] = -fx * B`` (left ``P[0, 3]`` is
        normally 0); the general form ``B = (P_l[0, 3] - P_r[0, 3]) / fx`` is used.
        """
        fx = left.fx
        if not fx > 0:
            raise RecordingError(
                f"CameraInfo {left.frame_id!r}: expected P[0, 0] = fx > 0 (a rectified "
                f"camera), found {fx}"
            )
        if not (np.isfinite(left.P).all() and np.isfinite(right.P).all()):
            raise RecordingError(
                f"CameraInfo {left.frame_id!r} / {right.frame_id!r}: expected finite projection "
                f"matrices P, found NaN/inf (left {left.P.ravel().tolist()}, right "
                f"{right.P.ravel().tolist()})"
            )
        baseline = float(left.P[0, 3] - right.P[0, 3]) / fx
        if not baseline > 0:
            raise RecordingError(
                f"CameraInfo {right.frame_id!r}: expected P[0, 3] = -fx*B < 0 for the right "
                f"camera of a rectified pair, found P[0, 3] = {right.P[0, 3]} "
                f"(left P[0, 3] = {left.P[0, 3]})"
            )
        if abs(right.fx - fx) > 1e-3 * fx or (left.width, left.height) != (
            right.width,
            right.height,
        ):
            raise RecordingError(
                f"CameraInfo {left.frame_id!r} / {right.frame_id!r}: expected one rectified "
                f"focal length and size, found fx {fx} vs {right.fx}, "
                f"{left.width}x{left.height} vs {right.width}x{right.height}"
            )
        return cls(fx, left.fy, left.cx, left.cy, baseline, int(left.width), int(left.height))

    def differences(self, other: StereoRig, *, rtol: float = 0.01) -> list[str]:
        """Human-readable list of the focal length, baseline and resolution that differ from
        ``other`` by more than ``rtol`` (relative); empty when the rigs agree."""
        out = []
        for name, a, b, unit in (
            ("fx", self.fx, other.fx, " px"),
            ("baseline", self.baseline_m, other.baseline_m, " m"),
            ("width", self.width, other.width, " px"),
            ("height", self.height, other.height, " px"),
        ):
            if abs(a - b) > rtol * max(abs(a), abs(b), 1e-12):
                out.append(f"{name} {a:g}{unit} vs {b:g}{unit}")
        return out


# --------------------------------------------------------------------------------------------
# Eq. 1 and analytic depth
# --------------------------------------------------------------------------------------------


def corner_disparity(left_box: Box, right_box: Box) -> float:
    """Disparity of one matched pair, the paper's Eq. 1:
    ``D = 1/4 (dx_tl + dx_tr + dx_bl + dx_br)``, each ``dx`` a corner's ``x_left - x_right``.

    Boxes are (x1, y1, x2, y2) pixels. Corners: tl = (x1, y1), tr = (x2, y1), bl = (x1, y2),
    br = (x2, y2); only their columns enter, so D equals the shift of the box centre column.
    """
    lx1, _, lx2, _ = (float(v) for v in left_box)
    rx1, _, rx2, _ = (float(v) for v in right_box)
    dx_tl, dx_tr, dx_bl, dx_br = lx1 - rx1, lx2 - rx2, lx1 - rx1, lx2 - rx2
    return 0.25 * (dx_tl + dx_tr + dx_bl + dx_br)


def corner_disparities(left_boxes: np.ndarray, right_boxes: np.ndarray) -> np.ndarray:
    """Eq. 1 for N pairs at once. ``left_boxes``, ``right_boxes``: (N, 4) (x1, y1, x2, y2)
    pixels, row i of each one pair. Returns (N,) float64 pixels."""
    lb = np.asarray(left_boxes, dtype=np.float64).reshape(-1, 4)
    rb = np.asarray(right_boxes, dtype=np.float64).reshape(-1, 4)
    if lb.shape != rb.shape:
        raise ValueError(f"boxes: expected equal (N, 4) shapes, got {lb.shape} and {rb.shape}")
    corners_l = lb[:, [0, 2, 0, 2]]  # x of tl, tr, bl, br
    corners_r = rb[:, [0, 2, 0, 2]]
    return np.mean(corners_l - corners_r, axis=1)


#: How close (pixels) a box's vertical edge may come to the image's left or right border before
#: it counts as cut by it. Detected boxes of objects the border cuts often end a few pixels short
#: of it: with the shipped detector on the shipped and held-out recordings, 8 px takes 98 % of
#: the cut edges of its boxes (4 px: 94 %) and flags 49 of 6,600 uncut ones, whose objects end
#: a median 6 px from the border (``scripts/border_distances.py``).
DEFAULT_BORDER_MARGIN_PX = 8.0


def border_cut_sides(boxes: np.ndarray, image_width: float, margin_px: float) -> np.ndarray:
    """(N, 2) bool for (N, 4) boxes (x1, y1, x2, y2): whether the left edge ``x1`` lies within
    ``margin_px`` of the image's left border (column 0), and whether ``x2`` lies within it of
    the right border (``image_width``). A cut edge is the border's column, not the object's."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.stack([b[:, 0] <= margin_px, b[:, 2] >= image_width - margin_px], axis=1)


def edge_disparities(
    left_boxes: np.ndarray,
    right_boxes: np.ndarray,
    image_width: float,
    *,
    margin_px: float = DEFAULT_BORDER_MARGIN_PX,
) -> np.ndarray:
    """Eq. 1 for N pairs, with the image border in mind: (N,) float64 pixels.

    Eq. 1 averages the offsets of the box's left column (corners tl, bl) and right column (tr,
    br). A column cut by the image border (:func:`border_cut_sides`, in either image) is where
    the image ends, not where the object does: an object cut by the right border has ``x2 =
    width`` in both images, an offset of 0, and Eq. 1 halves its disparity (doubles its depth).
    So a pair whose left or right column is cut in either image gets the other column's offset
    alone (both of its corners), and a pair cut on both sides gets NaN (its boxes carry no
    disparity). Pairs cut on neither side get exactly :func:`corner_disparities`.
    """
    lb = np.asarray(left_boxes, dtype=np.float64).reshape(-1, 4)
    rb = np.asarray(right_boxes, dtype=np.float64).reshape(-1, 4)
    if lb.shape != rb.shape:
        raise ValueError(f"boxes: expected equal (N, 4) shapes, got {lb.shape} and {rb.shape}")
    cut = border_cut_sides(lb, image_width, margin_px)
    cut |= border_cut_sides(rb, image_width, margin_px)
    dx1, dx2 = lb[:, 0] - rb[:, 0], lb[:, 2] - rb[:, 2]
    return disparity_of_columns(dx1, dx2, cut[:, 0], cut[:, 1])


def disparity_of_columns(
    dx1: np.ndarray, dx2: np.ndarray, cut1: np.ndarray, cut2: np.ndarray
) -> np.ndarray:
    """Eq. 1 from the offsets of the box's left and right columns (``dx1``, ``dx2``, any equal
    shapes) with the columns cut by the border (``cut1``, ``cut2``) left out: the mean of the
    four corners' offsets where neither is cut, the uncut column's offset where one is, NaN
    where both are."""
    both = 0.25 * (dx1 + dx2 + dx1 + dx2)  # tl, tr, bl, br
    return np.where(cut1 & cut2, np.nan, np.where(cut1, dx2, np.where(cut2, dx1, both)))


def analytic_depth(disparity: float | np.ndarray, fx: float, baseline_m: float) -> np.ndarray:
    """Pinhole stereo depth ``Z = fx * B / D`` in metres along the optical axis.

    ``disparity``: scalar or (N,) pixels; ``fx`` pixels; ``baseline_m`` metres. Non-positive or
    non-finite disparities give NaN (no depth), never a negative or infinite one. Returns a
    float64 array of the input's shape (0-d for a scalar; ``float()`` it).
    """
    d = np.asarray(disparity, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    return np.where(valid, fx * baseline_m / np.where(valid, d, 1.0), np.nan)


def polynomial_features(disparity: float | np.ndarray, degree: int = 5) -> np.ndarray:
    """The paper's regression input: ``[D, D^2, ..., D^degree]``.

    ``disparity``: scalar or (N,) pixels. Returns (N, degree) float64. No bias column: a
    constant feature carries nothing for tree boosters.
    """
    if not 1 <= degree <= 10:
        raise ValueError(f"degree: expected 1..10, got {degree}")
    d = np.asarray(disparity, dtype=np.float64).reshape(-1, 1)
    return d ** np.arange(1, degree + 1, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Sub-pixel refinement by normalised cross-correlation
# --------------------------------------------------------------------------------------------


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 intensity from an (H, W) or (H, W, 3) RGB image of any numeric dtype
    (uint16/float images keep their scale; NCC does not care)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img.astype(np.float32, copy=False), cv2.COLOR_RGB2GRAY)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim != 2:
        raise ValueError(f"image: expected (H, W) or (H, W, 3), got shape {img.shape}")
    return img.astype(np.float32, copy=False)


def _window(lo: float, hi: float, shrink: float, limit: int) -> tuple[int, int]:
    """Integer [a, b) pixel window of [lo, hi] shrunk by ``shrink`` of its size on each side,
    clipped to [0, limit)."""
    m = shrink * (hi - lo)
    return max(int(math.ceil(lo + m)), 0), min(int(math.floor(hi - m)), limit)


def refine_disparity(
    left_gray: np.ndarray,
    right_gray: np.ndarray,
    left_box: Box,
    *,
    initial_disparity: float | None = None,
    search_radius_px: float = 6.0,
    min_disparity_px: float = 0.5,
    max_disparity_px: float | None = None,
    shrink: float = 0.1,
    min_texture_std: float = 2.0,
    min_score: float = 0.6,
    min_peak_margin: float = 0.02,
    min_patch_px: int = 5,
) -> tuple[float, float]:
    """Sub-pixel disparity of the left box's patch, found along the same rows of the right image.

    The patch (the box shrunk by ``shrink`` of its size per side, to keep out background) is
    slid over the right image with ``cv2.matchTemplate(TM_CCOEFF_NORMED)`` across the
    candidate disparities, and a parabola through the best score and its two neighbours gives
    the sub-pixel peak. Candidates are ``initial_disparity ± search_radius_px`` when a first
    estimate exists (Eq. 1 of a matched pair), else the whole ``[min_disparity_px,
    max_disparity_px]`` range, so a left-image detection alone is enough.

    ``left_gray``, ``right_gray``: (H, W) (see :func:`to_gray`); ``left_box``: (x1, y1, x2, y2)
    pixels. Returns ``(disparity_px, score)``, score the peak NCC in [-1, 1]. The disparity is
    NaN — never a guess — when the patch is under ``min_patch_px`` inside the image (score 0),
    flat (intensity std under ``min_texture_std``, score 0), when the best match lies on the
    edge of the searchable range (the true peak may be beyond it, e.g. cut off by the image
    border), when the peak scores under ``min_score``, or when a second peak at least 2 px away
    comes within ``min_peak_margin`` of it (repetitive texture).
    """
    left = np.asarray(left_gray)
    right = np.asarray(right_gray)
    if left.ndim != 2 or left.shape != right.shape:
        raise ValueError(
            f"images: expected two (H, W) arrays of one shape, got {left.shape} and {right.shape}"
        )
    h, w = left.shape
    x1, y1, x2, y2 = (float(v) for v in left_box)
    c0, c1 = _window(x1, x2, shrink, w)
    r0, r1 = _window(y1, y2, shrink, h)
    tw, th = c1 - c0, r1 - r0
    if tw < min_patch_px or th < min_patch_px:
        return math.nan, 0.0
    template = left[r0:r1, c0:c1].astype(np.float32)
    if float(template.std()) < min_texture_std:
        return math.nan, 0.0

    if initial_disparity is not None:
        lo_req = max(initial_disparity - search_radius_px, min_disparity_px)
        hi_req = initial_disparity + search_radius_px
        if max_disparity_px is not None:
            hi_req = min(hi_req, max_disparity_px)
    else:
        lo_req = min_disparity_px
        hi_req = float(c0) if max_disparity_px is None else max_disparity_px
    # One extra candidate each side so a peak at the requested edge still has two neighbours.
    d_lo = int(math.floor(lo_req)) - 1
    d_hi = int(math.ceil(hi_req)) + 1
    # The matched window [c0 - d, c0 - d + tw) must lie inside the right image.
    d_lo = max(d_lo, c0 + tw - w)
    d_hi = min(d_hi, c0)
    if d_hi - d_lo < 2:
        return math.nan, 0.0
    strip = right[r0:r1, c0 - d_hi : c0 - d_lo + tw].astype(np.float32)
    # scores[k] is the match at right column c0 - d_hi + k, i.e. disparity d_hi - k.
    scores = cv2.matchTemplate(strip, template, cv2.TM_CCOEFF_NORMED)[0].astype(np.float64)
    scores = np.nan_to_num(scores, nan=-1.0, posinf=-1.0, neginf=-1.0)
    k = int(np.argmax(scores))
    best = float(scores[k])
    if k == 0 or k == len(scores) - 1 or best < min_score:
        return math.nan, best
    d_int = d_hi - k
    if not lo_req - 1.0 < d_int < hi_req + 1.0:
        return math.nan, best
    far = np.abs(np.arange(len(scores)) - k) >= 2
    # Only other local maxima count as rivals, not the shoulders of the main peak.
    interior = np.zeros(len(scores), dtype=bool)
    interior[1:-1] = (scores[1:-1] >= scores[:-2]) & (scores[1:-1] >= scores[2:])
    rivals = scores[far & interior]
    if rivals.size and float(rivals.max()) > best - min_peak_margin:
        return math.nan, best
    s_m, s_0, s_p = scores[k - 1], scores[k], scores[k + 1]
    curvature = s_m - 2.0 * s_0 + s_p
    offset = 0.0 if curvature >= 0 else 0.5 * (s_m - s_p) / curvature
    # Column offset +offset means a smaller disparity.
    return float(d_int - offset), best
