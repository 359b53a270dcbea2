"""One stereo frame's detections in, object estimates out: the :class:`Estimator` facade, and
:func:`default_estimator`, which loads the depth/size models shipped for the default rig.

Three methods, compared by ``stereoviz evaluate``:

- ``"analytic"``: Eq. 1 disparity → ``fx·B / D`` from CameraInfo, pinhole size. The baseline;
  every calibration error of the rig goes straight into the depth.
- ``"xgboost"`` (the paper): Eq. 1 disparity → :class:`~stereoviz.models.regressor.DepthModel`,
  (depth, box size) → :class:`~stereoviz.models.regressor.SizeModel`. The models learn the
  rig's real disparity-to-depth curve, calibration error included.
- ``"refined"``: NCC sub-pixel disparity of the box's patch → the same depth model (else
  ``fx·B / D``) → the object's centre behind the matched front face. Sub-pixel disparity removes
  the box quantisation; the model removes the miscalibration.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereoviz.errors import ConfigError, ModelError
from stereoviz.models.regressor import DepthModel, ModelWarning, SizeModel
from stereoviz.pipeline.geometry import estimate_objects, floor_depth_factor, pinhole_size
from stereoviz.pipeline.matching import MatchResult, pair_detections
from stereoviz.pipeline.stereo import (
    DEFAULT_BORDER_MARGIN_PX,
    StereoRig,
    analytic_depth,
    corner_disparities,
    edge_disparities,
    refine_disparity,
    to_gray,
)
from stereoviz.types import CameraInfo, Detection, ObjectEstimate

__all__ = [
    "DEPTH_MODEL_FILE",
    "SIZE_MODEL_FILE",
    "Estimator",
    "FrameEstimate",
    "default_estimator",
    "default_model_dir",
    "fuse_front_and_box",
    "load_models",
]

#: File names of a model folder, as ``stereoviz calibrate -o MODELDIR`` writes them.
DEPTH_MODEL_FILE = "depth_model.json"
SIZE_MODEL_FILE = "size_model.json"

RIG_MISMATCH = ("warn", "fallback", "ignore")


def default_model_dir() -> Path:
    """The shipped models' folder, ``stereoviz/assets`` (package data)."""
    return Path(__file__).resolve().parents[1] / "assets"


def load_models(
    model_dir: str | Path | None = None, *, rig: StereoRig | None = None
) -> tuple[DepthModel, SizeModel | None]:
    """The depth model and (when the folder has one) the size model of ``model_dir``
    (default: the shipped ones). ``rig`` given: each model warns (ModelWarning) when it was
    fitted for another rig. Raises ModelError when the folder holds no depth model."""
    folder = Path(model_dir) if model_dir is not None else default_model_dir()
    if not folder.is_dir():
        raise ModelError(f"{folder}: model folder not found (expected {DEPTH_MODEL_FILE} in it)")
    depth = DepthModel.load(folder / DEPTH_MODEL_FILE, rig=rig)
    size_path = folder / SIZE_MODEL_FILE
    size = SizeModel.load(size_path, rig=rig) if size_path.is_file() else None
    return depth, size


@dataclass(frozen=True)
class FrameEstimate:
    """What :meth:`Estimator.estimate` found in one stereo frame.

    ``objects``: one estimate per left detection that got a depth; ``left_indices``: the left
    detection index of each object (same order). ``unmatched_left`` / ``reasons_left``: left
    detections without an estimate and why; ``unmatched_right``: right detections no left box
    claimed. ``match``: the pairing (None when only left detections were given).
    """

    objects: list[ObjectEstimate]
    left_indices: list[int]
    unmatched_left: list[int]
    reasons_left: list[str]
    unmatched_right: list[int]
    match: MatchResult | None


class Estimator:
    """Depth, size and position of every detected object of one stereo frame.

    ``method``:

    - ``"xgboost"`` (the paper): Eq. 1 disparity of each matched pair → :class:`DepthModel`;
    - ``"analytic"``: Eq. 1 disparity → ``fx·B / D``;
    - ``"refined"``: NCC sub-pixel disparity (:func:`~stereoviz.pipeline.stereo.refine_disparity`)
      → the depth model when one is given (it holds the rig's true disparity-to-depth curve; on
      a miscalibrated rig ``fx·B / D`` of a perfect disparity is still biased), else
      ``fx·B / D``. Seeded by Eq. 1 for matched pairs and searched over the whole depth range
      for left boxes without a partner (or for every box when no right detections are given,
      halving detector cost). The patch it matches is the object's front: for a matched pair
      the centre comes from :func:`fuse_front_and_box` (the front and the pair's box depth as
      two measurements, ``box_disparity_sigma_px`` and ``ncc_disparity_sigma_px`` their
      disparity noise, the front-to-centre offset uniform on [0, width/2]); for a left box
      alone it is put ``center_offset_frac`` × width behind the front (0.4: π/8 of a cylinder's
      diameter ≈ 0.39, a face-on box's half depth 0.5). Where refinement fails, or its match
      contradicts the pair's boxes, the Eq. 1 depth (xgboost when a depth model is given, else
      analytic) is used and recorded in ``ObjectEstimate.method``.

    Sizes come from :class:`SizeModel` when given, else the pinhole ``w_px·Z/fx``. Depths are
    limited to ``[min_depth_m, max_depth_m]`` through the disparity gates of the pairing.

    ``border_margin_px``: a box column within this many pixels of the image's left or right
    border (in either image) is cut by it, and Eq. 1 leaves it out: the pair's disparity is the
    other column's offset, and a box cut on both sides gets no box disparity
    (:func:`~stereoviz.pipeline.stereo.edge_disparities`). Eq. 1 over a cut column halves the
    disparity of an object the border cuts and doubles its depth. None: the paper's Eq. 1 for
    every pair.

    ``max_floor_depth_factor``: with ``fixed_from_camera`` given, an estimate whose front
    (``depth - width/2``) lies more than this many times as far as the point where its box's
    bottom edge meets the floor (``z = floor_z`` of the fixed frame) is dropped, with the reason
    (:func:`~stereoviz.pipeline.geometry.floor_depth_factor`): it would stand under the floor,
    which a true object on the floor cannot. 1.75 (the default) is a box bottom 0.75 camera
    heights below the floor for a level camera; such estimates are false detections, or pairs
    whose disparity is not the object's (the depth at least 1.75 times too long), and their
    cylinders would be large lethal patches in the costmap. None: no check.

    ``on_rig_mismatch``: what to do when a frame's rig (from its CameraInfo) is not the rig the
    models were fitted for: ``"warn"`` (keep the models, warn once per rig) or ``"fallback"``
    (drop the models for that rig: ``"xgboost"`` becomes ``"refined"`` without models, i.e.
    ``fx·B / D`` of the NCC disparity and pinhole sizes; one warning per rig naming
    ``stereoviz calibrate``; a caller that passes no images then gets ``fx·B / D`` of the
    Eq. 1 disparity) or ``"ignore"`` (the caller has checked).
    """

    METHODS = ("xgboost", "analytic", "refined")

    def __init__(
        self,
        *,
        method: str = "xgboost",
        depth_model: DepthModel | None = None,
        size_model: SizeModel | None = None,
        min_depth_m: float = 0.3,
        max_depth_m: float = 20.0,
        row_tolerance_px: float = 8.0,
        size_ratio_tolerance: float = 0.3,
        refine_search_radius_px: float = 6.0,
        min_refine_score: float = 0.6,
        center_offset_frac: float = 0.4,
        box_disparity_sigma_px: float = 0.5,
        ncc_disparity_sigma_px: float = 0.4,
        on_rig_mismatch: str = "warn",
        border_margin_px: float | None = DEFAULT_BORDER_MARGIN_PX,
        max_floor_depth_factor: float | None = 1.75,
        floor_z: float = 0.0,
    ) -> None:
        if method not in self.METHODS:
            raise ConfigError(f"estimation method: expected one of {self.METHODS}, got {method!r}")
        if method == "xgboost" and depth_model is None:
            raise ConfigError("estimation method 'xgboost': expected a depth model, got none")
        if not 0 < min_depth_m < max_depth_m:
            raise ConfigError(
                f"depth range: expected 0 < min < max metres, got [{min_depth_m}, {max_depth_m}]"
            )
        if on_rig_mismatch not in RIG_MISMATCH:
            raise ConfigError(
                f"on_rig_mismatch: expected one of {RIG_MISMATCH}, got {on_rig_mismatch!r}"
            )
        self.method = method
        self.depth_model = depth_model
        self.size_model = size_model
        self.min_depth_m = min_depth_m
        self.max_depth_m = max_depth_m
        self.row_tolerance_px = row_tolerance_px
        self.size_ratio_tolerance = size_ratio_tolerance
        self.refine_search_radius_px = refine_search_radius_px
        self.min_refine_score = min_refine_score
        self.center_offset_frac = center_offset_frac
        self.box_disparity_sigma_px = box_disparity_sigma_px
        self.ncc_disparity_sigma_px = ncc_disparity_sigma_px
        self.on_rig_mismatch = on_rig_mismatch
        if border_margin_px is not None and not border_margin_px >= 0:
            raise ConfigError(f"border_margin_px: expected >= 0 pixels, got {border_margin_px}")
        self.border_margin_px = border_margin_px
        if max_floor_depth_factor is not None and not max_floor_depth_factor > 1:
            raise ConfigError(
                f"max_floor_depth_factor: expected > 1 (or None), got {max_floor_depth_factor}"
            )
        self.max_floor_depth_factor = max_floor_depth_factor
        self.floor_z = floor_z
        self._checked_rig: StereoRig | None = None
        # What the current rig gets: (method, depth model, size model).
        self._active: tuple[str, DepthModel | None, SizeModel | None] = (
            method,
            depth_model,
            size_model,
        )

    @property
    def active_method(self) -> str:
        """The method used for the last frame's rig (``method`` unless a fallback happened)."""
        return self._active[0]

    def use_rig(self, rig: StereoRig) -> str:
        """Decide (and warn, once per rig) how frames of ``rig`` are estimated; returns the
        method they get. :meth:`estimate` calls it with each frame's rig."""
        if rig == self._checked_rig:  # decide once per rig, not once per frame
            return self._active[0]
        self._checked_rig = rig
        models = [m for m in (self.depth_model, self.size_model) if m is not None]
        self._active = (self.method, self.depth_model, self.size_model)
        if self.on_rig_mismatch != "fallback":
            for model in models if self.on_rig_mismatch == "warn" else ():
                model.check_rig(rig)
            return self.method
        diffs = next((m.rig.differences(rig) for m in models if m.rig.differences(rig)), [])
        if not diffs:
            return self.method
        where = self.depth_model.path if self.depth_model is not None else None
        warnings.warn(
            f"{where or 'depth/size models'}: fitted for another stereo rig "
            f"({'; '.join(diffs)}, fitted vs this recording); using fx*B/D of the NCC-refined "
            "disparity and pinhole sizes instead — fit models for this rig with "
            "`stereoviz calibrate DATA -o MODELDIR`",
            ModelWarning,
            stacklevel=3,
        )
        self._active = ("refined" if self.method == "xgboost" else self.method, None, None)
        return self._active[0]

    def estimate(
        self,
        left: Sequence[Detection],
        right: Sequence[Detection] | None,
        left_info: CameraInfo,
        right_info: CameraInfo,
        *,
        left_image: np.ndarray | None = None,
        right_image: np.ndarray | None = None,
        fixed_from_camera: np.ndarray | None = None,
    ) -> FrameEstimate:
        """Estimate the objects of one frame.

        ``left`` / ``right``: detections of the rectified left / right image (``right=None``:
        left-only, needs the images). ``left_image`` / ``right_image``: (H, W[, 3]) images, needed
        by ``"refined"``. ``fixed_from_camera``: (4, 4) ``T_odom_camera`` at the frame's stamp,
        or None (positions then stay in the camera frame only).
        """
        rig = StereoRig.from_camera_info(left_info, right_info)
        self.use_rig(rig)
        method, depth_model, size_model = self._active
        d_min = rig.focal_baseline / self.max_depth_m
        d_max = rig.focal_baseline / self.min_depth_m
        refine = method == "refined" or right is None
        no_images = left_image is None or right_image is None
        if refine and no_images and right is not None and method != self.method:
            # A rig-mismatch fallback must not break a caller that never passed images:
            # without them the fallback is plain fx*B/D of the Eq. 1 disparity.
            method, refine = "analytic", False
        if refine and no_images:
            raise ConfigError(
                "disparity refinement (method 'refined' or left-only detections): expected "
                "the left and right images, got "
                f"{'none' if left_image is None and right_image is None else 'only one'}"
            )

        match = None
        seed: dict[int, float] = {}  # left index → Eq. 1 disparity
        partner: dict[int, tuple[float, float, float, float]] = {}
        reasons: dict[int, str] = {}
        unmatched_right: list[int] = []
        border: dict[str, float] = {}
        if self.border_margin_px is not None:
            border = {"image_width": rig.width, "border_margin_px": self.border_margin_px}
        if right is not None:
            match = pair_detections(
                left,
                right,
                row_tolerance_px=self.row_tolerance_px,
                min_disparity_px=d_min,
                max_disparity_px=d_max,
                size_ratio_tolerance=self.size_ratio_tolerance,
                **border,
            )
            li = [i for i, _ in match.pairs]
            lb = np.array([left[i].box for i, _ in match.pairs]).reshape(-1, 4)
            rb = np.array([right[j].box for _, j in match.pairs]).reshape(-1, 4)
            if self.border_margin_px is None:
                disp = corner_disparities(lb, rb)
            else:
                disp = edge_disparities(lb, rb, rig.width, margin_px=self.border_margin_px)
            seed = dict(zip(li, disp.tolist(), strict=True))
            partner = {i: right[j].box for i, j in match.pairs}
            reasons = dict(zip(match.unmatched_left, match.reasons_left, strict=True))
            unmatched_right = list(match.unmatched_right)

        # A model maps any disparity of its rig (box or NCC) to depth, miscalibration
        # included; "analytic" and model-less estimators use fx*B/D.
        if method == "analytic":
            depth_model = None
        eq1 = "xgboost" if depth_model is not None else "analytic"
        # Per left detection that can get a depth: disparity, where it came from, and the
        # Eq. 1 disparity of its pair (NaN without one).
        rows: list[tuple[int, float, str, float]] = []
        if refine:
            lg, rg = to_gray(left_image), to_gray(right_image)  # type: ignore[arg-type]
            for i in range(len(left)):
                d_ref, score = refine_disparity(
                    lg,
                    rg,
                    left[i].box,
                    initial_disparity=seed.get(i),
                    search_radius_px=self.refine_search_radius_px,
                    min_disparity_px=d_min,
                    max_disparity_px=d_max,
                    min_score=self.min_refine_score,
                )
                if math.isfinite(d_ref):
                    rows.append((i, d_ref, "refined", seed.get(i, math.nan)))
                    reasons.pop(i, None)
                elif i in seed:
                    rows.append((i, seed[i], eq1, seed[i]))
                else:
                    reasons.setdefault(i, "no stereo partner")
                    reasons[i] += f"; refinement found no reliable match (NCC {score:.2f})"
        else:
            rows = [(i, d, method, d) for i, d in seed.items()]
        rows.sort()

        idx = np.array([r[0] for r in rows], dtype=np.int64)
        disp = np.array([r[1] for r in rows], dtype=np.float64)
        how = [r[2] for r in rows]
        d_eq1 = np.array([r[3] for r in rows], dtype=np.float64)
        to_depth = (
            depth_model.predict
            if depth_model is not None
            else lambda d: analytic_depth(d, rig.fx, rig.baseline_m).reshape(-1)
        )
        depth = to_depth(disp)
        boxes = np.array([left[i].box for i in idx], dtype=np.float64).reshape(-1, 4)
        w_px, h_px = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
        width, height = _size(size_model, depth, w_px, h_px, rig)
        surface = np.array([h == "refined" for h in how], dtype=bool)
        if surface.any():
            depth, surface = self._centre_from_surface(
                depth, surface, disp, d_eq1, to_depth, w_px, h_px, rig, size_model
            )
            for k in np.flatnonzero(~surface & np.array([h == "refined" for h in how])):
                how[k] = eq1  # the NCC match contradicted the pair's boxes: boxes win
                disp[k] = d_eq1[k]
            width, height = _size(size_model, depth, w_px, h_px, rig)

        ok = np.isfinite(depth + width + height) & (depth > 0) & (width > 0) & (height > 0)
        for k, i in enumerate(idx.tolist()):
            if not ok[k]:
                reasons[i] = f"no valid depth/size (depth {depth[k]:.3g} m, width {width[k]:.3g} m)"
        limit = self.max_floor_depth_factor
        if limit is not None and fixed_from_camera is not None and len(idx):
            factor = floor_depth_factor(
                boxes, depth, width, rig, fixed_from_camera, floor_z=self.floor_z
            )
            for k in np.flatnonzero(ok & (factor > limit)).tolist():
                ok[k] = False
                z_floor = (depth[k] - width[k] / 2) / factor[k]
                reasons[int(idx[k])] = (
                    f"under the floor: estimated {depth[k]:.2f} m away, its box's bottom edge "
                    f"meets the floor at {z_floor:.2f} m ({factor[k]:.1f}x, limit {limit:g}x)"
                )
        keep = np.flatnonzero(ok)
        objects = estimate_objects(
            [left[int(idx[k])] for k in keep],
            [partner.get(int(idx[k])) for k in keep],
            disp[keep],
            depth[keep],
            width[keep],
            height[keep],
            rig,
            fixed_from_camera=fixed_from_camera,
            methods=[how[k] for k in keep],
        )
        left_indices = [i for k, i in enumerate(idx.tolist()) if ok[k]]
        unmatched = sorted(set(range(len(left))) - set(left_indices))
        return FrameEstimate(
            objects=objects,
            left_indices=left_indices,
            unmatched_left=unmatched,
            reasons_left=[reasons.get(i, "no estimate") for i in unmatched],
            unmatched_right=unmatched_right,
            match=match,
        )

    def _centre_from_surface(
        self,
        depth: np.ndarray,
        surface: np.ndarray,
        disp: np.ndarray,
        d_eq1: np.ndarray,
        to_depth: Callable[[np.ndarray], np.ndarray],
        w_px: np.ndarray,
        h_px: np.ndarray,
        rig: StereoRig,
        size_model: SizeModel | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Depth of the centre for rows whose ``depth`` is the NCC-matched front (``surface``).

        With a pair's box disparity: :func:`fuse_front_and_box`. Without one (left-only): the
        centre is ``center_offset_frac`` × width behind the front. Returns the new depths and
        which rows kept their NCC match."""
        depth = depth.copy()
        surface = surface.copy()
        paired = surface & np.isfinite(d_eq1)
        if paired.any():
            z_box = to_depth(d_eq1[paired])
            width, _ = _size(size_model, z_box, w_px[paired], h_px[paired], rig)
            # Depth σ from disparity σ: |dZ/dD| = Z / D on the (near-)1/D curve.
            sigma_box = z_box / d_eq1[paired] * self.box_disparity_sigma_px
            sigma_front = depth[paired] / disp[paired] * self.ncc_disparity_sigma_px
            fused, ok = fuse_front_and_box(
                depth[paired], z_box, sigma_box, 0.5 * width, sigma_front
            )
            depth[paired] = fused
            surface[np.flatnonzero(paired)[~ok]] = False
        alone = surface & ~np.isfinite(d_eq1)
        if alone.any():
            # The centre is behind the front by a fraction of the width measured at the centre
            # (a fixed point contracting by ~w_px/fx * frac, ~0.05: three passes leave ~1e-4).
            front = depth[alone].copy()
            for _ in range(3):
                width, _ = _size(size_model, depth[alone], w_px[alone], h_px[alone], rig)
                depth[alone] = front + self.center_offset_frac * width
        return depth, surface


def fuse_front_and_box(
    z_front: np.ndarray,
    z_box: np.ndarray,
    sigma_box: np.ndarray,
    max_offset: np.ndarray,
    sigma_front: np.ndarray | float = 0.0,
    *,
    reject_sigmas: float = 3.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The object centre's depth from its front surface and its box, all (N,) metres.

    Two measurements of the centre depth ``Z``: the box (Eq. 1) gives ``z_box ~ N(Z,
    sigma_box²)``; the NCC match of the patch gives the front, ``z_front ~ N(Z - o,
    sigma_front²)``, ``o`` the unknown distance from the front to the centre, uniform on
    ``[0, max_offset]`` (half the object's depth extent; half its width for a cylinder). Then
    ``o`` given the data is ``N(z_box - z_front, sigma_box² + sigma_front²)`` truncated to that
    range, and the posterior mean of ``Z`` is the inverse-variance mean of ``z_box`` and
    ``z_front + E[o]``. Returns ``(z_centre, accepted)``: ``accepted`` is False where
    ``z_box - z_front`` lies more than ``reject_sigmas`` σ outside the range (the NCC matched
    something else: the background through glass, the floor), and ``z_centre`` is ``z_box``
    there.
    """
    from scipy.special import ndtr

    zf, zb = np.asarray(z_front, dtype=np.float64), np.asarray(z_box, dtype=np.float64)
    sb = np.maximum(np.asarray(sigma_box, dtype=np.float64), 1e-6)
    sf = np.maximum(np.broadcast_to(np.asarray(sigma_front, dtype=np.float64), zf.shape), 0.0)
    b = np.maximum(np.asarray(max_offset, dtype=np.float64), 0.0)
    s = np.sqrt(sb**2 + sf**2)
    m = zb - zf
    accepted = (m >= -reject_sigmas * s) & (m <= b + reject_sigmas * s) & np.isfinite(m + b)
    alpha, beta = (0.0 - m) / s, (b - m) / s
    mass = ndtr(beta) - ndtr(alpha)
    phi_a = np.exp(-0.5 * alpha**2) / math.sqrt(2 * math.pi)
    phi_b = np.exp(-0.5 * beta**2) / math.sqrt(2 * math.pi)
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = m + s * (phi_a - phi_b) / mass
    # Numerically empty mass (only inside the rejected region) or a zero-width range.
    offset = np.where(mass > 1e-12, np.clip(offset, 0.0, b), np.clip(m, 0.0, b))
    wb, wf = 1.0 / sb**2, np.where(sf > 0, 1.0 / np.maximum(sf, 1e-12) ** 2, np.inf)
    with np.errstate(invalid="ignore"):
        fused = np.where(np.isinf(wf), zf + offset, (wb * zb + wf * (zf + offset)) / (wb + wf))
    return np.where(accepted, fused, zb), accepted


def _size(
    model: SizeModel | None, depth: np.ndarray, w_px: np.ndarray, h_px: np.ndarray, rig: StereoRig
) -> tuple[np.ndarray, np.ndarray]:
    if model is not None:
        return model.predict(depth, w_px, h_px)
    return pinhole_size(depth, w_px, h_px, rig)


def default_estimator(
    rig: StereoRig | None = None,
    method: str = "xgboost",
    *,
    model_dir: str | Path | None = None,
    **options: float,
) -> Estimator:
    """An :class:`Estimator` with the shipped depth/size models (or those of ``model_dir``).

    ``method``: ``"xgboost"`` (the paper), ``"refined"`` (NCC disparity through the depth
    model) or ``"analytic"`` (``fx·B / D`` and pinhole sizes: no models). ``rig``: the
    recording's rig, when known. If it is not the rig the models were fitted for, the result is
    ``"refined"`` without models (``fx·B / D`` of the NCC disparity, pinhole sizes) and ONE
    :class:`~stereoviz.models.regressor.ModelWarning` says to run ``stereoviz calibrate``.
    With ``rig=None`` the same decision is made at the first frame (``on_rig_mismatch=
    "fallback"``). ``options``: the other keyword arguments of :class:`Estimator`.
    """
    if method not in Estimator.METHODS:
        raise ConfigError(f"estimation method: expected one of {Estimator.METHODS}, got {method!r}")
    if method == "analytic":
        return Estimator(method="analytic", **options)  # type: ignore[arg-type]
    depth, size = load_models(model_dir)
    est = Estimator(
        method=method,
        depth_model=depth,
        size_model=size,
        on_rig_mismatch="fallback",
        **options,  # type: ignore[arg-type]
    )
    if rig is not None:
        est.use_rig(rig)  # decide (and warn) now rather than at the first frame
    return est
