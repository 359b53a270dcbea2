"""LiDAR against stereo in the floor plane: which obstacles each source sees, and against truth.

Everything is in the fixed frame (``odom``, z up), compared on x, y only. A stereo obstacle is a
cylinder; LiDAR obstacles are clusters of scan points. Walls are long clusters, so LiDAR-only
obstacles are limited to compact clusters (extent at most ``max_cluster_extent_m``) inside the
camera's field of view: the objects the stereo pair could have seen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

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
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)] if len(p) else p
    if len(p) == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    lo = p.min(axis=0)
    cells = np.floor((p - lo) / cell_m).astype(np.int64)
    cells += 1  # a one-cell border for the dilation
    shape = tuple(cells.max(axis=0) + 2)
    raster = np.zeros(shape, dtype=bool)
    raster[cells[:, 0], cells[:, 1]] = True
    # Bridge one-cell gaps: a wall scanned at long range has points a little over a cell apart.
    raster = ndimage.binary_dilation(raster, structure=np.ones((3, 3), dtype=bool))
    lab, n = ndimage.label(raster, structure=np.ones((3, 3), dtype=bool))
    point_lab = lab[cells[:, 0], cells[:, 1]] - 1
    centres = []
    keep_label = np.full(n, -1, dtype=np.int64)
    for k in range(n):
        members = p[point_lab == k]
        extent = members.max(axis=0) - members.min(axis=0)
        if float(extent.max()) <= max_extent_m:
            keep_label[k] = len(centres)
            centres.append(members.mean(axis=0))
    labels = keep_label[point_lab]
    return (np.array(centres).reshape(-1, 2), labels)


def _cylinder_xy(cylinders: Sequence[Cylinder]) -> tuple[np.ndarray, np.ndarray]:
    if not cylinders:
        return np.zeros((0, 2)), np.zeros(0)
    return (
        np.array([np.asarray(c.center, dtype=np.float64)[:2] for c in cylinders]),
        np.array([c.radius for c in cylinders], dtype=np.float64),
    )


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
    lidar = np.asarray(lidar_xy, dtype=np.float64).reshape(-1, 2)
    lidar = lidar[np.isfinite(lidar).all(axis=1)]
    cxy, rad = _cylinder_xy(cylinders)
    both: list[int] = []
    stereo_only: list[int] = []
    if len(cxy):
        if len(lidar):
            d = np.linalg.norm(cxy[:, None, :] - lidar[None, :, :], axis=2)
            seen = (d <= (rad + margin_m)[:, None]).any(axis=1)
        else:
            seen = np.zeros(len(cxy), dtype=bool)
        both = np.flatnonzero(seen).tolist()
        stereo_only = np.flatnonzero(~seen).tolist()

    in_view = lidar if view is None else lidar[view.contains(lidar)]
    centres, _ = lidar_clusters(in_view)
    if len(centres) and len(cxy):
        d = np.linalg.norm(centres[:, None, :] - cxy[None, :, :], axis=2)
        explained = (d <= (rad + 2 * margin_m)[None, :]).any(axis=1)
        centres = centres[~explained]

    checks = []
    for obj in ground_truth:
        pos = np.asarray(obj.position, dtype=np.float64)
        if view is not None and not bool(view.contains(pos[:2])[0]):
            continue
        foot = 0.5 * float(max(obj.size[0], obj.size[1]))
        true_depth = math.nan
        if camera_from_fixed is not None:
            true_depth = float((camera_from_fixed @ np.append(pos, 1.0))[2])
        lidar_hit = bool(
            len(lidar) and (np.linalg.norm(lidar - pos[:2], axis=1) <= foot + 0.05).any()
        )
        row = dict(
            object_id=obj.object_id,
            class_name=obj.class_name,
            lidar_visible=obj.lidar_visible,
            true_depth_m=true_depth,
            lidar_hit=lidar_hit,
            stereo_hit=False,
        )
        if len(cxy):
            dist = np.linalg.norm(cxy - pos[:2], axis=1)
            k = int(np.argmin(dist))
            if dist[k] <= max(gt_match_m, foot + rad[k]):
                row.update(stereo_hit=True, position_error_m=float(dist[k]))
                if estimates is not None and k < len(estimates):
                    est = estimates[k]
                    row.update(
                        depth_error_m=est.depth_m - true_depth,
                        width_error_m=est.width_m - float(max(obj.size[0], obj.size[1])),
                        height_error_m=est.height_m - float(obj.size[2]),
                    )
        checks.append(ObjectCheck(**row))  # type: ignore[arg-type]
    return Comparison(both=both, stereo_only=stereo_only, lidar_only=centres, objects=checks)
