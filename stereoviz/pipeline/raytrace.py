"""Vectorised Bresenham ray tracing with nav2's exact cell rules.

nav2's obstacle layer clears free space with ``nav2_util::raytraceLine`` (one ray per point, a
C++ loop per cell). :func:`raytrace_cells` computes the same cells for many rays at once with
numpy: every ray's ``i``-th cell is a closed form of ``i`` (below), so all cells of all rays
come out of a handful of array operations and no Python loop runs per cell or per ray.

The rules reproduced from ``nav2_util/raytrace_line_2d.hpp`` (Humble … Kilted):

* the dominant axis is x when ``|dx| >= |dy|``; the minor-axis error starts at
  ``abs_da // 2`` and the ray takes a minor step whenever the error reaches ``abs_da``, so after
  ``i`` dominant steps it has taken ``(abs_da // 2 + i * abs_db) // abs_da`` minor steps;
* ``max_length`` (cells) scales the ray: ``length = int(min(1, max_length / dist) * abs_da)``
  with ``dist = hypot(dx, dy)`` of the full ray;
* ``min_length`` (cells) drops rays shorter than it and moves the start to
  ``int(x0 + dx / dist * min_length)``;
* the loop visits ``min(length, abs_da)`` cells and then the cell it stopped on, so a ray that
  is not cut short **includes its end cell** (``bresenham2D``'s trailing ``at(offset)``). nav2's
  obstacle layer marks after clearing, so a hit cell still ends up lethal.

:func:`clip_ray_ends` is the end-point clipping of ``ObstacleLayer::raytraceFreespace`` and
:func:`convex_fill_cells` nav2's polygon fill (footprint clearing).
Coordinates here are plain cell indices and metres; the grid type lives in
:mod:`stereoviz.pipeline.costmap`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: nav2's default ``max_length`` (``UINT_MAX``): no length limit.
UINT_MAX = 2**32 - 1

#: ``raytraceFreespace`` pulls end points that leave the map this far (m) back inside it.
MAP_END_MARGIN = 0.001


def _as_cells(name: str, v: np.ndarray | int, n: int) -> np.ndarray:
    a = np.asarray(v)
    if a.ndim == 0:
        a = np.full(n, int(a), dtype=np.int64)
    a = a.astype(np.int64, copy=False).reshape(-1)
    if a.shape[0] != n:
        raise ValueError(f"{name}: expected {n} cell coordinates, got {a.shape[0]}")
    if n and a.min() < 0:
        raise ValueError(f"{name}: expected cell coordinates >= 0, got {int(a.min())}")
    return a


class RayCells(NamedTuple):
    """Cells visited by a batch of rays, ray after ray, each ray from its start cell.

    ``x``, ``y``: (M,) int64 cell indices; ``ray``: (M,) int64 index of the ray (in the input
    order) each cell belongs to.
    """

    x: np.ndarray
    y: np.ndarray
    ray: np.ndarray


class _Rays(NamedTuple):
    # Per-ray Bresenham parameters, float64 (integer-valued, exact below 2**53).
    ray_id: np.ndarray  # (R,) int64 input index of each kept ray
    sx0: np.ndarray  # start cell (after min_length)
    sy0: np.ndarray
    xa: np.ndarray  # x increment of one dominant step / one minor step
    xb: np.ndarray
    ya: np.ndarray
    yb: np.ndarray
    e0: np.ndarray  # initial minor-axis error (abs_da // 2)
    db: np.ndarray  # abs_db
    inv_da: np.ndarray  # 1 / max(abs_da, 1)
    end: np.ndarray  # dominant steps taken; the ray visits end + 1 cells


def _rays(
    x0: np.ndarray | int,
    y0: np.ndarray | int,
    x1: np.ndarray | int,
    y1: np.ndarray | int,
    max_length: int,
    min_length: int,
) -> _Rays:
    x1a = np.asarray(x1)
    n = int(x1a.reshape(-1).shape[0]) if x1a.ndim else 1
    x0a, y0a = _as_cells("x0", x0, n).astype(np.float64), _as_cells("y0", y0, n).astype(np.float64)
    x1a, y1a = _as_cells("x1", x1, n).astype(np.float64), _as_cells("y1", y1, n).astype(np.float64)
    max_length, min_length = int(max_length), int(min_length)
    if max_length < 0 or min_length < 0:
        raise ValueError(
            f"max_length/min_length: expected cells >= 0, got {max_length}/{min_length}"
        )
    dist = np.hypot(x1a - x0a, y1a - y0a)
    keep = ~(dist < min_length)
    ray_id = np.flatnonzero(keep)
    if len(ray_id) < n:
        x0a, y0a, x1a, y1a, dist = x0a[keep], y0a[keep], x1a[keep], y1a[keep], dist[keep]
    moved = dist > 0.0
    safe = np.where(moved, dist, 1.0)
    if min_length:
        # Start moved min_length cells along the ray; C's (unsigned int) cast truncates.
        sx0 = np.where(moved, np.trunc(x0a + (x1a - x0a) / safe * min_length), x0a)
        sy0 = np.where(moved, np.trunc(y0a + (y1a - y0a) / safe * min_length), y0a)
    else:
        sx0, sy0 = x0a, y0a
    dx, dy = x1a - sx0, y1a - sy0
    adx, ady = np.abs(dx), np.abs(dy)
    # nav2's sign(): 0 counts as negative; harmless because a zero axis never steps.
    stx = np.where(dx > 0, 1.0, -1.0)
    sty = np.where(dy > 0, 1.0, -1.0)
    xdom = adx >= ady
    da = np.where(xdom, adx, ady)
    db = np.where(xdom, ady, adx)
    scale = np.where(moved, np.minimum(1.0, max_length / safe), 1.0)
    end = np.minimum(np.floor(scale * da), da)  # loop count; then one more cell is visited
    zero = np.zeros_like(stx)
    return _Rays(
        ray_id,
        sx0,
        sy0,
        np.where(xdom, stx, zero),
        np.where(xdom, zero, stx),
        np.where(xdom, zero, sty),
        np.where(xdom, sty, zero),
        np.floor(da / 2),
        db,
        1.0 / np.maximum(da, 1.0),
        end,
    )


def _minor_steps(r: _Rays, i: np.ndarray, sel: slice | np.ndarray) -> np.ndarray:
    # floor((e0 + i * db) / da) for integers; the +0.5 keeps float rounding away from the
    # integer boundaries (the remainder is at most da - 1), so this is exact.
    return np.floor((r.e0[sel] + i * r.db[sel] + 0.5) * r.inv_da[sel])


def raytrace_cells(
    x0: np.ndarray | int,
    y0: np.ndarray | int,
    x1: np.ndarray | int,
    y1: np.ndarray | int,
    *,
    max_length: int = UINT_MAX,
    min_length: int = 0,
) -> RayCells:
    """Cells ``nav2_util::raytraceLine`` visits, for many rays at once.

    ``x0, y0``: start cells, (N,) ints or scalars shared by every ray; ``x1, y1``: (N,) end
    cells. All are non-negative cell indices (nav2 passes ``unsigned int``). ``max_length`` and
    ``min_length`` are in cells (nav2's ``cellDistance`` of ``raytrace_max_range`` /
    ``raytrace_min_range``).

    Returns :class:`RayCells`: the visited cells ray after ray, each ray in the order nav2
    visits them (start first). Rays dropped by ``min_length`` contribute no cells.
    """
    r = _rays(x0, y0, x1, y1, max_length, min_length)
    counts = (r.end + 1).astype(np.int64)
    total = int(counts.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return RayCells(empty, empty, empty)
    # Expand ray by ray: cell k of ray j is its i-th cell, i = k - (first cell of ray j).
    j = np.repeat(np.arange(len(counts)), counts)
    i = (np.arange(total) - (np.cumsum(counts) - counts)[j]).astype(np.float64)
    b = _minor_steps(r, i, j)
    cx = (r.sx0[j] + i * r.xa[j] + b * r.xb[j]).astype(np.int64)
    cy = (r.sy0[j] + i * r.ya[j] + b * r.yb[j]).astype(np.int64)
    return RayCells(cx, cy, r.ray_id[j])


def raytrace_offsets(
    x0: np.ndarray | int,
    y0: np.ndarray | int,
    x1: np.ndarray | int,
    y1: np.ndarray | int,
    step_x: int,
    *,
    max_length: int = UINT_MAX,
    min_length: int = 0,
) -> np.ndarray:
    """Flat offsets ``y * step_x + x`` of the cells :func:`raytrace_cells` visits, fast.

    For actions that do not care about order or repeats (clearing): every ray is padded to the
    longest by repeating its last cell, which avoids a mask. Returns (M,) intp, M >= the
    number of distinct cells; assigning through it sets exactly nav2's cells.
    """
    r = _rays(x0, y0, x1, y1, max_length, min_length)
    if len(r.ray_id) == 0:
        return np.zeros(0, dtype=np.intp)
    lmax = int(r.end.max()) + 1
    step = float(step_x)
    y_max = max(float(r.sy0.max()), float(np.max(np.asarray(y1))))
    # float32 halves the work and stays exact while offsets < 2**24 and rays are short enough
    # that the floor's margin (0.5 / da) dwarfs float32 rounding (about lmax * 1.2e-7).
    dt = np.float32 if lmax <= 1024 and (y_max + 1) * step < 2**24 else np.float64
    col = (slice(None), None)
    i = np.minimum(np.arange(lmax, dtype=dt)[None, :], r.end.astype(dt)[col])
    # floor((e0 + 0.5 + i * db) / da) as i * (db / da) + (e0 + 0.5) / da: one multiply-add
    # fewer per cell; the products' rounding (~lmax * 1.2e-7) stays far inside the 0.5 / da
    # margin, so the floor is unchanged.
    t = i * (r.db * r.inv_da).astype(dt)[col]
    t += ((r.e0 + 0.5) * r.inv_da).astype(dt)[col]
    np.floor(t, out=t)
    t *= (r.yb * step + r.xb).astype(dt)[col]
    t += (r.sy0 * step + r.sx0).astype(dt)[col]
    i *= (r.ya * step + r.xa).astype(dt)[col]
    i += t
    return i.astype(np.intp).reshape(-1)


def clip_ray_ends(
    ox: float,
    oy: float,
    wx: np.ndarray,
    wy: np.ndarray,
    map_origin_x: float,
    map_origin_y: float,
    map_end_x: float,
    map_end_y: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Pull ray end points back onto the map, as ``ObstacleLayer::raytraceFreespace`` does.

    ``(ox, oy)``: sensor origin (m, grid frame, inside the map); ``wx, wy``: (N,) float64 end
    points (m). The four edges are tested in nav2's order (x low, y low, x high, y high), each on
    the already-clipped point but scaling the original direction; ends past the high edges stop
    :data:`MAP_END_MARGIN` inside. Returns the clipped (N,) float64 ``wx, wy``.
    """
    wx = np.array(wx, dtype=np.float64)
    wy = np.array(wy, dtype=np.float64)
    # Only ends off the map move: clip those (a dense cloud on the map costs one test).
    off = (wx < map_origin_x) | (wy < map_origin_y) | (wx > map_end_x) | (wy > map_end_y)
    if not off.any():
        return wx, wy
    if not off.all():
        cx, cy = clip_ray_ends(
            ox, oy, wx[off], wy[off], map_origin_x, map_origin_y, map_end_x, map_end_y
        )
        wx[off], wy[off] = cx, cy
        return wx, wy
    a = wx - ox
    b = wy - oy
    with np.errstate(divide="ignore", invalid="ignore"):
        m = wx < map_origin_x
        t = (map_origin_x - ox) / a
        wy = np.where(m, oy + b * t, wy)
        wx = np.where(m, map_origin_x, wx)
        m = wy < map_origin_y
        t = (map_origin_y - oy) / b
        wx = np.where(m, ox + a * t, wx)
        wy = np.where(m, map_origin_y, wy)
        m = wx > map_end_x
        t = (map_end_x - ox) / a
        wy = np.where(m, oy + b * t, wy)
        wx = np.where(m, map_end_x - MAP_END_MARGIN, wx)
        m = wy > map_end_y
        t = (map_end_y - oy) / b
        wx = np.where(m, ox + a * t, wx)
        wy = np.where(m, map_end_y - MAP_END_MARGIN, wy)
    return wx, wy


def convex_fill_cells(mx: np.ndarray, my: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells of a convex polygon as nav2's ``Costmap2D::convexFillCells`` rasterises it.

    ``mx, my``: (K,) vertex cells (K >= 3, on the map). Returns ``(cx, cy)`` int64: the outline
    (each edge by :func:`raytrace_cells`, so vertex cells appear twice) followed by the fill.

    Step for step as nav2: stable sort of the outline by x, then one pass over the columns
    pairing outline cells and filling between the lowest and highest. nav2 appends the fill to
    the list it is walking, so a column with a single outline cell shifts the pairing onto
    later cells (filled ones included); that is reproduced too. The loop runs over the
    polygon's own cells (a footprint: a few hundred), not over the grid.
    """
    mx = np.asarray(mx, dtype=np.int64).reshape(-1)
    my = np.asarray(my, dtype=np.int64).reshape(-1)
    if len(mx) < 3 or len(my) != len(mx):
        raise ValueError(f"polygon: expected >= 3 vertex cells, got {len(mx)} x and {len(my)} y")
    nxt = np.roll(np.arange(len(mx)), -1)
    ox, oy, _ = raytrace_cells(mx, my, mx[nxt], my[nxt])
    order = np.argsort(ox, kind="stable")
    cells = list(zip(ox[order].tolist(), oy[order].tolist(), strict=True))
    n_outline = len(cells)
    i = 0
    for x in range(cells[0][0], cells[n_outline - 1][0] + 1):
        if i >= len(cells) - 1:
            break
        a, b = cells[i], cells[i + 1]
        lo, hi = (a, b) if a[1] < b[1] else (b, a)
        i += 2
        while i < len(cells) and cells[i][0] == x:
            if cells[i][1] < lo[1]:
                lo = cells[i]
            elif cells[i][1] > hi[1]:
                hi = cells[i]
            i += 1
        cells.extend((x, y) for y in range(lo[1], hi[1] + 1))
    filled = np.array(cells[n_outline:], dtype=np.int64).reshape(-1, 2)
    return np.concatenate([ox, filled[:, 0]]), np.concatenate([oy, filled[:, 1]])
