"""Geometry and images for the scene: rings, wireframes, labels, textures, quaternions.

Pure numpy (and cv2 for resizing): everything here is computed once per step or per recording
and handed to viser by :mod:`stereoviz.ui.scene`. Points are metres in ``odom`` (z up).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from stereoviz.pipeline.costmap import GridSpec
from stereoviz.types import GroundTruthObject


def wxyz_of(t: np.ndarray) -> np.ndarray:
    """viser's (w, x, y, z) quaternion of the rotation block of a (4, 4) transform."""
    from stereoviz.pipeline.transforms import matrix_to_quaternion

    x, y, z, w = matrix_to_quaternion(t)
    return np.array([w, x, y, z])


@functools.lru_cache(maxsize=8)
def _unit_circle(n: int) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def circle_segments(center: np.ndarray, radius: float, z: float, n: int = 32) -> np.ndarray:
    """(n, 2, 3) float32 segments of a horizontal circle of ``radius`` around ``center`` (x, y)."""
    ring = np.empty((n + 1, 3))
    ring[:, :2] = _unit_circle(n) * radius + np.asarray(center, dtype=np.float64)[:2]
    ring[:, 2] = z
    return np.stack([ring[:-1], ring[1:]], axis=1).astype(np.float32)


def ground_truth_segments(objects: Sequence[GroundTruthObject]) -> np.ndarray:
    """(K, 2, 3) float32 wireframe edges of every object: cylinders as two circles and four
    posts, boxes as their 12 edges (yaw from ``orientation``). ``position`` is the object's
    centre; the wireframe spans ``position.z ± size.z / 2``."""
    from stereoviz.pipeline.transforms import quaternion_to_matrix

    parts: list[np.ndarray] = []
    for obj in objects:
        c = np.asarray(obj.position, dtype=np.float64)
        sx, sy, sz = (float(v) for v in obj.size)
        z0, z1 = c[2] - sz / 2.0, c[2] + sz / 2.0
        if obj.shape == "box":
            r = quaternion_to_matrix(np.asarray(obj.orientation))
            corners = (
                np.array(
                    [
                        [x, y, z]
                        for z in (-sz / 2, sz / 2)
                        for x, y in (
                            (-sx / 2, -sy / 2),
                            (sx / 2, -sy / 2),
                            (sx / 2, sy / 2),
                            (-sx / 2, sy / 2),
                        )
                    ]
                )
                @ r.T
                + c
            )
            edges = [(i, (i + 1) % 4) for i in range(4)]
            edges += [(4 + i, 4 + (i + 1) % 4) for i in range(4)]
            edges += [(i, i + 4) for i in range(4)]
            parts.append(np.array([[corners[a], corners[b]] for a, b in edges]))
        else:
            radius = max(sx, sy) / 2.0
            parts.append(circle_segments(c, radius, z0, 24))
            parts.append(circle_segments(c, radius, z1, 24))
            posts = [
                [
                    [c[0] + radius * math.cos(a), c[1] + radius * math.sin(a), z0],
                    [c[0] + radius * math.cos(a), c[1] + radius * math.sin(a), z1],
                ]
                for a in (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
            ]
            parts.append(np.array(posts))
    if not parts:
        return np.zeros((0, 2, 3), dtype=np.float32)
    return np.concatenate(parts).astype(np.float32)


def label_text(
    class_name: str,
    depth_m: float | None,
    width_m: float,
    height_m: float,
    lidar_blind: bool = False,
) -> str:
    """Two short lines, so labels of neighbouring obstacles overlap less:
    ``person · 3.2 m`` (class, estimated depth: omitted when unknown) and ``0.50×1.70 m``
    (width × height), with `` · LiDAR-blind`` when the LiDAR does not see the obstacle."""
    first = class_name or "object"
    if depth_m is not None and math.isfinite(depth_m):
        first += f" · {depth_m:.1f} m"
    second = f"{width_m:.2f}×{height_m:.2f} m" + (" · LiDAR-blind" if lidar_blind else "")
    return f"{first}\n{second}"


def content_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1), inclusive, of the cells where ``mask`` (H, W) is true (non-zero);
    None when there are none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])


def costmap_center(
    grid: GridSpec, box: tuple[int, int, int, int] | None = None
) -> tuple[float, float, float]:
    """Where a costmap texture's centre goes (3 mm above the floor): the grid's centre, or the
    centre of the cell block ``box`` = (r0, r1, c0, c1). Row r lies at
    ``origin_y + (r + 0.5) * resolution``, column c at ``origin_x + (c + 0.5) * resolution``."""
    r0, r1, c0, c1 = box if box is not None else (0, grid.height - 1, 0, grid.width - 1)
    return (
        grid.origin_x + (c0 + c1 + 1) * grid.resolution / 2.0,
        grid.origin_y + (r0 + r1 + 1) * grid.resolution / 2.0,
        0.003,
    )


def upsampled_texture(rgba: np.ndarray, min_size: int = 256) -> np.ndarray:
    """Nearest-neighbour upsampling of a small texture so the browser's linear filtering
    keeps cell edges crisp (as RViz draws them). ``rgba``: (H, W, 4) uint8."""
    h, w = rgba.shape[:2]
    k = max(1, min(8, min_size // max(h, w, 1)))
    if k == 1:
        return rgba
    return np.ascontiguousarray(np.repeat(np.repeat(rgba, k, axis=0), k, axis=1))


def small_rgb(image: np.ndarray, width: int) -> np.ndarray:
    """A copy of an (H, W[, 3]) image scaled to ``width`` px (aspect kept), as (h, w, 3) uint8
    RGB; mono and 16-bit images are normalised for display."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = img.astype(np.float32)
        lo, hi = np.nanmin(img), np.nanmax(img)
        img = np.nan_to_num((img - lo) / max(hi - lo, 1e-6) * 255.0).astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    h, w = img.shape[:2]
    if w > width:
        # Area averaging only pays off for big reductions; bilinear is 3-4x faster otherwise.
        interp = cv2.INTER_AREA if w >= 2 * width else cv2.INTER_LINEAR
        img = cv2.resize(img, (width, max(1, round(h * width / w))), interpolation=interp)
    return np.ascontiguousarray(img[:, :, :3])
