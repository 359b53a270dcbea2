"""Objects as floor-standing cylinders, and their surfaces as dense point clouds.

A cylinder stands on the floor (``z = floor_z`` of the fixed frame, z up) under the object's
estimated centre; its diameter is the estimated width and its height the estimated height.
Its side and top cap are sampled at a near-uniform spacing, all in numpy without a loop per
point, so the clouds can feed a costmap layer or the viewer like LiDAR points.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from stereoviz.errors import RecordingError
from stereoviz.types import Cylinder, ObjectEstimate

__all__ = [
    "cylinder_from_estimate",
    "sample_cylinder_surface",
    "sample_cylinders",
    "surface_point_count",
]

DEFAULT_SPACING_M = 0.02


def cylinder_from_estimate(
    estimate: ObjectEstimate,
    *,
    frame_id: str = "odom",
    floor_z: float = 0.0,
    min_diameter_m: float = 0.05,
    min_height_m: float = 0.05,
) -> Cylinder:
    """The cylinder of one estimate, centred on the floor under ``estimate.position_odom``.

    Diameter ``max(width_m, min_diameter_m)``, height ``max(height_m, min_height_m)``: the
    floors keep a sliver-thin estimate visible and rasterisable. Raises
    :class:`~stereoviz.errors.RecordingError` when the estimate has no fixed-frame position
    (no TF from the camera to ``frame_id`` at its stamp) and ``ValueError`` for non-finite sizes.
    """
    if estimate.position_odom is None:
        raise RecordingError(
            f"object {estimate.class_name!r} at depth {estimate.depth_m:.2f} m: expected a "
            f"position in {frame_id!r} to place its cylinder, found none (no TF at its stamp)"
        )
    p = np.asarray(estimate.position_odom, dtype=np.float64).reshape(3)
    if not (
        np.all(np.isfinite(p))
        and math.isfinite(estimate.width_m)
        and math.isfinite(estimate.height_m)
    ):
        raise ValueError(
            f"object {estimate.class_name!r}: expected finite position and size, got "
            f"{p.tolist()}, width {estimate.width_m}, height {estimate.height_m}"
        )
    return Cylinder(
        center=np.array([p[0], p[1], floor_z]),
        radius=max(estimate.width_m, min_diameter_m) / 2.0,
        height=max(estimate.height_m, min_height_m),
        frame_id=frame_id,
        label=estimate.class_name,
    )


def _divisions(length: float, spacing: float) -> int:
    # The tiny slack stops 0.3 / 0.1 = 3.0000000000000004 from becoming 4 intervals.
    return max(int(math.ceil(length / spacing - 1e-9)), 1)


def _layout(radius: float, height: float, spacing: float) -> tuple[int, int, np.ndarray]:
    """Around-count of the side, its ring count, and the point count of each top-cap ring."""
    n_around = max(_divisions(2 * math.pi * radius, spacing), 3)
    n_rings = _divisions(height, spacing) + 1  # rings at z = 0 … height inclusive
    n_cap = _divisions(radius, spacing)  # cap rings at r_k = k R / n_cap, k < n_cap
    r_k = np.arange(n_cap) * (radius / n_cap)
    per_ring = np.maximum(np.ceil(2 * np.pi * r_k / spacing - 1e-9).astype(np.int64), 1)
    return n_around, n_rings, per_ring


def surface_point_count(cylinder: Cylinder, spacing: float = DEFAULT_SPACING_M) -> int:
    """Number of points :func:`sample_cylinder_surface` returns (for sizing buffers)."""
    n_around, n_rings, per_ring = _layout(cylinder.radius, cylinder.height, spacing)
    return n_around * n_rings + int(per_ring.sum())


def _check(cylinder: Cylinder, spacing: float) -> None:
    if not spacing > 0:
        raise ValueError(f"spacing: expected > 0 metres, got {spacing}")
    if not (cylinder.radius > 0 and cylinder.height > 0):
        raise ValueError(
            f"cylinder {cylinder.label!r}: expected radius and height > 0, got "
            f"{cylinder.radius}, {cylinder.height}"
        )


def _write_surface(
    cylinder: Cylinder, layout: tuple[int, int, np.ndarray], out: np.ndarray
) -> None:
    """Fill ``out`` ((count, 3) float32, count from ``layout``) with the cylinder's points.

    Coordinates are computed in float64 and rounded to float32 on assignment, the same
    rounding as ``astype(np.float32)``; writing straight into the caller's buffer saves the
    float64 temporaries, a concatenation and a cast per cylinder."""
    r, h = float(cylinder.radius), float(cylinder.height)
    cx, cy, cz = (float(v) for v in np.asarray(cylinder.center).reshape(3))
    n_around, n_rings, per_ring = layout

    theta = np.arange(n_around) * (2 * np.pi / n_around)
    side = out[: n_rings * n_around].reshape(n_rings, n_around, 3)
    side[:, :, 0] = cx + r * np.cos(theta)  # the same ring at every height
    side[:, :, 1] = cy + r * np.sin(theta)
    side[:, :, 2] = (cz + _linspace(h, n_rings))[:, None]

    # Cap rings flattened: ring id per point, and the point's index within its ring.
    total = int(per_ring.sum())
    ring = np.repeat(np.arange(len(per_ring)), per_ring)
    starts = np.cumsum(per_ring) - per_ring
    within = np.arange(total) - starts[ring]
    rho = ring * (r / len(per_ring))
    phi = within * (2 * np.pi / per_ring[ring])
    cap = out[n_rings * n_around :]
    cap[:, 0] = cx + rho * np.cos(phi)
    cap[:, 1] = cy + rho * np.sin(phi)
    cap[:, 2] = cz + h


def _linspace(stop: float, num: int) -> np.ndarray:
    """``np.linspace(0.0, stop, num)`` value for value (its formula: ``arange * step``, the
    last value ``stop`` exactly), without its argument handling."""
    z = np.arange(num, dtype=np.float64)
    step = stop / (num - 1)
    z = z * step if step != 0 else z / (num - 1) * stop  # linspace's underflow branch
    z[-1] = stop
    return z


def sample_cylinder_surface(cylinder: Cylinder, spacing: float = DEFAULT_SPACING_M) -> np.ndarray:
    """Points on the side and the top cap of a cylinder, about ``spacing`` metres apart.

    Side: ``ceil(2 pi r / spacing)`` (at least 3) points around times ``ceil(h / spacing) + 1``
    rings from the floor to the top, evenly spaced (so never sparser than ``spacing``). Top cap:
    concentric rings at radii ``k r / n`` (``n = ceil(r / spacing)``, ``k = 0 … n-1``, ring 0 the
    centre point) with ``ceil(2 pi r_k / spacing)`` points each; the cap's rim is the side's top
    ring. Returns (N, 3) float32 metres in ``cylinder.frame_id`` (computed in float64).
    """
    _check(cylinder, spacing)
    layout = _layout(float(cylinder.radius), float(cylinder.height), spacing)
    out = np.empty((layout[0] * layout[1] + int(layout[2].sum()), 3), dtype=np.float32)
    _write_surface(cylinder, layout, out)
    return out


def sample_cylinders(
    cylinders: Sequence[Cylinder], spacing: float = DEFAULT_SPACING_M
) -> tuple[np.ndarray, np.ndarray]:
    """Surface points of several cylinders in one cloud.

    Returns ``points`` (N, 3) float32 and ``index`` (N,) int32, the position in ``cylinders``
    of the cylinder each point belongs to (to colour or label them). Empty input gives (0, 3)
    and (0,). The same points as concatenating :func:`sample_cylinder_surface` of each.
    """
    if not cylinders:
        return np.zeros((0, 3), dtype=np.float32), np.zeros(0, dtype=np.int32)
    layouts = []
    for c in cylinders:
        _check(c, spacing)
        layouts.append(_layout(float(c.radius), float(c.height), spacing))
    counts = [a * r + int(cap.sum()) for a, r, cap in layouts]
    points = np.empty((sum(counts), 3), dtype=np.float32)
    start = 0
    for c, layout, n in zip(cylinders, layouts, counts, strict=True):
        _write_surface(c, layout, points[start : start + n])
        start += n
    index = np.repeat(np.arange(len(cylinders), dtype=np.int32), counts)
    return points, index
