"""LiDAR against stereo in the floor plane: which obstacles each source sees, and against truth.

Everything is in the fixed frame (``odom``, z up), compared on x, y only. A stereo obstacle is a
cylinder; LiDAR obstacles are clusters of scan points. Walls are long clusters, so LiDAR-only
obstacles are limited to compact clusters (extent at most ``max_cluster_extent_m``) inside the
camera's field of view: the objects the stereo pair could have seen.

Per frame every cylinder, scan point, cluster and true object is tested at once (distance
matrices, per-cluster reductions); the results are the bits the per-object loops gave
(``tests/pipeline/test_compare_reference.py`` holds those loops and checks it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage

from stereoviz.types import Cylinder, GroundTruthObject, ObjectEstimate

__all__ = [
    "Comparison",
    "ObjectCheck",
    "ViewCone",
    "compare_frame",
    "lidar_clusters",
]

_EIGHT = np.ones((3, 3), dtype=bool)  # 8-connectivity of the cluster raster
_SQUARE = np.ones((3, 3), dtype=np.uint8)  # the same as a cv2 kernel


@dataclass(frozen=True)
class ViewCone:
    """The camera's horizontal field of view on the floor.

    ``origin``: (2,) camera position (m, fixed frame); ``yaw``: heading of the optical axis
    (rad, fixed frame); ``half_fov``: half the horizontal field of view (rad); ``max_range``:
    metres.
    """

    origin: np.ndarray
    yaw: float
    half_fov: float
    max_range: float

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 2) points lie inside the cone."""
        d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - np.asarray(self.origin)[:2]
        rng = np.hypot(d[:, 0], d[:, 1])
        bearing = np.arctan2(d[:, 1], d[:, 0]) - self.yaw
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        return (rng <= self.max_range) & (np.abs(bearing) <= self.half_fov)


@dataclass(frozen=True)
class ObjectCheck:
    """One ground-truth object in view and what each source made of it.

    ``stereo_hit``: a stereo cylinder stands within ``match radius`` of it; ``lidar_hit``: LiDAR
    points fall on its footprint. Errors are for the matched stereo estimate (NaN when none):
    ``position_error_m`` in the floor plane, ``depth_error_m`` = estimated − true depth along the
    optical axis, ``width_error_m`` / ``height_error_m`` = estimated − true.
    """

    object_id: int
    class_name: str
    lidar_visible: bool
    true_depth_m: float
    stereo_hit: bool
    lidar_hit: bool
    position_error_m: float = math.nan
    depth_error_m: float = math.nan
    width_error_m: float = math.nan
    height_error_m: float = math.nan


@dataclass(frozen=True)
class Comparison:
    """Obstacles of one frame by source.

    ``both`` / ``stereo_only``: indices into the frame's cylinders; ``lidar_only``: (K, 2)
    centres of compact LiDAR clusters in view that no cylinder explains. ``objects``: one check
    per ground-truth object in view (empty without ground truth).
    """

    both: list[int]
    stereo_only: list[int]
    lidar_only: np.ndarray
    objects: list[ObjectCheck] = field(default_factory=list)

    @property
    def counts(self) -> dict[str, int]:
        out = {
            "both": len(self.both),
            "stereo_only": len(self.stereo_only),
            "lidar_only": int(len(self.lidar_only)),
        }
        if self.objects:
            out["gt_in_view"] = len(self.objects)
            out["gt_stereo_hits"] = sum(o.stereo_hit for o in self.objects)
            out["gt_lidar_hits"] = sum(o.lidar_hit for o in self.objects)
            out["gt_lidar_invisible_stereo_hits"] = sum(
                o.stereo_hit and not o.lidar_visible for o in self.objects
            )
        return out


def lidar_clusters(
    xy: np.ndarray, *, cell_m: float = 0.1, max_extent_m: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Compact clusters of floor-plane points.

    Points are rasterised at ``cell_m``; cells closer than two cells (after a one-cell
    dilation) form a cluster. Returns
    ``centres`` (K, 2) float64 of clusters whose larger bounding-box side is at most
    ``max_extent_m`` and ``labels`` (N,) int (−1 for points of a discarded, larger cluster).
    """
    p = _finite_rows(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    if len(p) == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    lo = p.min(axis=0)
    cells = np.floor((p - lo) / cell_m).astype(np.int64)
    cells += 1  # a one-cell border for the dilation
    shape = tuple(cells.max(axis=0) + 2)
    raster = np.zeros(shape, dtype=bool)
    raster[cells[:, 0], cells[:, 1]] = True
    # Bridge one-cell gaps: a wall scanned at long range has points a little over a cell apart.
    # cv2's 3 x 3 dilation is scipy's binary_dilation cell for cell (the one-cell border makes
    # the border rule moot), at a fifth of the call overhead.
    raster = cv2.dilate(raster.view(np.uint8), _SQUARE).view(bool)
    lab, n = ndimage.label(raster, structure=_EIGHT)
    point_lab = lab[cells[:, 0], cells[:, 1]] - 1  # every point's own cell is set: 0..n-1
    # Per-cluster bounding boxes and means for all clusters at once. Sums in point order
    # (bincount adds sequentially, as the mean of each cluster's rows did), min/max exact.
    count = np.bincount(point_lab, minlength=n)
    order = np.argsort(point_lab, kind="stable")
    starts = np.cumsum(count) - count
    sorted_p = p[order]
    extent = np.maximum.reduceat(sorted_p, starts, axis=0) - np.minimum.reduceat(
        sorted_p, starts, axis=0
    )
    keep = extent.max(axis=1) <= max_extent_m
    sums = np.stack(
        [np.bincount(point_lab, weights=p[:, j], minlength=n) for j in range(2)], axis=1
    )
    centres = sums[keep] / count[keep][:, None]
    keep_label = np.full(n, -1, dtype=np.int64)
    keep_label[keep] = np.arange(int(keep.sum()))
    return centres.reshape(-1, 2), keep_label[point_lab]


def _cylinder_xy(cylinders: Sequence[Cylinder]) -> tuple[np.ndarray, np.ndarray]:
    if not cylinders:
        return np.zeros((0, 2)), np.zeros(0)
    return (
        np.array([np.asarray(c.center, dtype=np.float64)[:2] for c in cylinders]),
        np.array([c.radius for c in cylinders], dtype=np.float64),
    )


def _distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, B) Euclidean distances between (A, 2) and (B, 2) points, computed as
    ``np.linalg.norm(a[:, None] - b[None], axis=2)`` does (same bits, no 3-D temporary)."""
    dx = a[:, 0, None] - b[None, :, 0]
    dy = a[:, 1, None] - b[None, :, 1]
    return np.sqrt(dx * dx + dy * dy)


def _truth_arrays(
    ground_truth: Sequence[GroundTruthObject],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G, 3) positions, (G,) widths ``max(size x, size y)`` (Python's ``max``: the first
    unless the second is larger) and (G,) heights of the ground truth, float64."""
    xyz = np.array([o.position for o in ground_truth], dtype=np.float64).reshape(-1, 3)
    size = np.array([o.size for o in ground_truth], dtype=np.float64).reshape(-1, 3)
    width = np.where(size[:, 1] > size[:, 0], size[:, 1], size[:, 0])
    return xyz, width, size[:, 2]


def compare_frame(
    cylinders: Sequence[Cylinder],
    lidar_xy: np.ndarray,
    *,
    view: ViewCone | None = None,
    estimates: Sequence[ObjectEstimate] | None = None,
    ground_truth: Sequence[GroundTruthObject] = (),
    camera_from_fixed: np.ndarray | None = None,
    margin_m: float = 0.15,
    gt_match_m: float = 0.35,
) -> Comparison:
    """Split one frame's obstacles by the sources that see them.

    ``cylinders``: stereo obstacles (fixed frame); ``lidar_xy``: (N, 2) scan points (fixed frame);
    ``view``: the camera's cone (LiDAR-only clusters and ground truth are counted inside it only;
    None: everywhere). ``estimates``: the estimate of each cylinder (same order), for the error
    columns; ``ground_truth``: true objects (fixed frame); ``camera_from_fixed``: (4, 4)
    ``T_camera_fixed`` to express true positions as depth along the optical axis.
    A cylinder is seen by LiDAR when a scan point lies within its radius + ``margin_m``.
    """
    lidar = _finite_rows(np.asarray(lidar_xy, dtype=np.float64).reshape(-1, 2))
    cxy, rad = _cylinder_xy(cylinders)
    both: list[int] = []
    stereo_only: list[int] = []
    if len(cxy):
        if len(lidar):
            seen = (_distances(cxy, lidar) <= (rad + margin_m)[:, None]).any(axis=1)
        else:
            seen = np.zeros(len(cxy), dtype=bool)
        both = np.flatnonzero(seen).tolist()
        stereo_only = np.flatnonzero(~seen).tolist()

    in_view = lidar if view is None else lidar[view.contains(lidar)]
    centres, _ = lidar_clusters(in_view)
    if len(centres) and len(cxy):
        explained = (_distances(centres, cxy) <= (rad + 2 * margin_m)[None, :]).any(axis=1)
        centres = centres[~explained]
    checks = _truth_checks(
        ground_truth, lidar, cxy, rad, view, estimates, camera_from_fixed, gt_match_m
    )
    return Comparison(both=both, stereo_only=stereo_only, lidar_only=centres, objects=checks)


def _finite_rows(p: np.ndarray) -> np.ndarray:
    """The rows of (N, 2) ``p`` without NaN/inf (the whole array when all are finite: the
    common case, without a copy)."""
    finite = np.isfinite(p)
    return p if finite.all() else p[finite.all(axis=1)]


def _truth_checks(
    ground_truth: Sequence[GroundTruthObject],
    lidar: np.ndarray,
    cxy: np.ndarray,
    rad: np.ndarray,
    view: ViewCone | None,
    estimates: Sequence[ObjectEstimate] | None,
    camera_from_fixed: np.ndarray | None,
    gt_match_m: float,
) -> list[ObjectCheck]:
    """One :class:`ObjectCheck` per true object in view, all objects tested at once.
    ``lidar``: (N, 2) finite scan points; ``cxy``, ``rad``: (C, 2) cylinder centres, (C,) radii."""
    if not ground_truth:
        return []
    xyz, width, height = _truth_arrays(ground_truth)
    rows = np.arange(len(xyz)) if view is None else np.flatnonzero(view.contains(xyz[:, :2]))
    if len(rows) == 0:
        return []
    xy = xyz[rows, :2]
    foot = 0.5 * width[rows]
    lidar_hit: list[bool] = [False] * len(rows)
    if len(lidar):
        touched = _distances(xy, lidar) <= (foot + 0.05)[:, None]
        lidar_hit = np.asarray(touched.any(axis=1)).tolist()
    hit: list[bool] = [False] * len(rows)
    nearest: list[int] = []
    near: list[float] = []
    if len(cxy):
        dist = _distances(xy, cxy)  # (objects in view, cylinders)
        nearest_a = np.argmin(dist, axis=1)
        near_a = dist[np.arange(len(rows)), nearest_a]
        reach = foot + rad[nearest_a]
        # max(gt_match_m, reach) as Python's max picks it: gt_match_m unless reach is larger.
        hit = (near_a <= np.where(reach > gt_match_m, reach, gt_match_m)).tolist()
        nearest, near = nearest_a.tolist(), near_a.tolist()
    homogeneous = np.ones((len(rows), 4))
    homogeneous[:, :3] = xyz[rows]
    widths, heights = width.tolist(), height.tolist()
    checks = []
    for g, i in enumerate(rows.tolist()):
        obj = ground_truth[i]
        true_depth = math.nan
        if camera_from_fixed is not None:
            # One (4, 4) @ (4,) product per object, as it always was: a batched product may
            # round differently inside BLAS, and only a handful of objects are in view.
            true_depth = float((camera_from_fixed @ homogeneous[g])[2])
        errors: dict[str, float] = {}
        if hit[g]:
            k = nearest[g]
            errors["position_error_m"] = near[g]
            if estimates is not None and k < len(estimates):
                est = estimates[k]
                errors["depth_error_m"] = est.depth_m - true_depth
                errors["width_error_m"] = est.width_m - widths[i]
                errors["height_error_m"] = est.height_m - heights[i]
        checks.append(
            ObjectCheck(
                object_id=obj.object_id,
                class_name=obj.class_name,
                lidar_visible=obj.lidar_visible,
                true_depth_m=true_depth,
                stereo_hit=hit[g],
                lidar_hit=lidar_hit[g],
                **errors,
            )
        )
    return checks
