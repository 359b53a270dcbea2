"""Vectorised Bresenham against hand-traced rays and a scalar port of nav2_util::raytraceLine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.pipeline.raytrace import (
    MAP_END_MARGIN,
    UINT_MAX,
    clip_ray_ends,
    convex_fill_cells,
    raytrace_cells,
    raytrace_offsets,
)


def nav2_raytrace_line(x0, y0, x1, y1, step_x, max_length=UINT_MAX, min_length=0):
    """nav2_util/raytrace_line_2d.hpp, line by line (offsets as in the C++), for reference."""
    visited = []
    dx_full, dy_full = x1 - x0, y1 - y0
    dist = math.hypot(dx_full, dy_full)
    if dist < min_length:
        return visited
    if dist > 0.0:
        min_x0 = int(x0 + dx_full / dist * min_length)
        min_y0 = int(y0 + dy_full / dist * min_length)
    else:
        min_x0, min_y0 = x0, y0
    offset = min_y0 * step_x + min_x0
    dx, dy = x1 - min_x0, y1 - min_y0
    abs_dx, abs_dy = abs(dx), abs(dy)
    offset_dx = 1 if dx > 0 else -1
    offset_dy = (1 if dy > 0 else -1) * step_x
    scale = 1.0 if dist == 0.0 else min(1.0, max_length / dist)

    def bresenham(abs_da, abs_db, error_b, offset_a, offset_b, offset, max_len):
        end = min(max_len, abs_da)
        for _ in range(end):
            visited.append(offset)
            offset += offset_a
            error_b += abs_db
            if error_b >= abs_da:
                offset += offset_b
                error_b -= abs_da
        visited.append(offset)

    if abs_dx >= abs_dy:
        bresenham(abs_dx, abs_dy, abs_dx // 2, offset_dx, offset_dy, offset, int(scale * abs_dx))
    else:
        bresenham(abs_dy, abs_dx, abs_dy // 2, offset_dy, offset_dx, offset, int(scale * abs_dy))
    return [(o % step_x, o // step_x) for o in visited]


def cells(*ray, **kw):
    cx, cy, _ = raytrace_cells(*ray, **kw)
    return list(zip(cx.tolist(), cy.tolist(), strict=True))


def test_shallow_ray_hand_traced():
    # dx=3, dy=1: error starts at 1, minor step once the error reaches 3.
    assert cells(0, 0, 3, 1) == [(0, 0), (1, 0), (2, 1), (3, 1)]


def test_steep_and_backward_rays_hand_traced():
    assert cells(0, 0, 1, 3) == [(0, 0), (0, 1), (1, 2), (1, 3)]
    assert cells(5, 5, 2, 4) == [(5, 5), (4, 5), (3, 4), (2, 4)]


def test_end_cell_is_included_and_single_cell_ray():
    assert cells(2, 2, 6, 2)[-1] == (6, 2)
    assert len(cells(2, 2, 6, 2)) == 5
    assert cells(4, 7, 4, 7) == [(4, 7)]


def test_max_length_cuts_the_ray_after_that_many_steps():
    # 10-cell ray, max 4 cells: scale 0.4, four steps, then the cell it stopped on.
    assert cells(0, 0, 10, 0, max_length=4) == [(x, 0) for x in range(5)]


def test_min_length_moves_the_start_and_drops_short_rays():
    assert cells(0, 0, 10, 0, min_length=3) == [(x, 0) for x in range(3, 11)]
    # max_length scales what is left after the start moved: int(0.6 * 7) = 4 steps.
    assert cells(0, 0, 10, 0, max_length=6, min_length=3) == [(x, 0) for x in range(3, 8)]
    assert cells(0, 0, 2, 0, min_length=3) == []


def test_many_rays_at_once_keep_ray_order_and_index():
    x1 = np.array([3, 0, 5])
    y1 = np.array([1, 3, 0])
    cx, cy, ray = raytrace_cells(0, 0, x1, y1, min_length=4)
    # Ray 0 (length sqrt 10 < 4) and ray 1 (3 < 4) are dropped; ray 2 starts at x = 4.
    assert ray.tolist() == [2, 2]
    assert list(zip(cx.tolist(), cy.tolist(), strict=True)) == [(4, 0), (5, 0)]


@pytest.mark.parametrize("seed", range(4))
def test_matches_scalar_nav2_port_on_random_rays(seed):
    rng = np.random.default_rng(seed)
    n = 400
    x0, y0 = rng.integers(0, 80, n), rng.integers(0, 80, n)
    x1, y1 = rng.integers(0, 80, n), rng.integers(0, 80, n)
    max_len = int(rng.integers(1, 60))
    min_len = int(rng.integers(0, 6)) if seed % 2 else 0
    cx, cy, ray = raytrace_cells(x0, y0, x1, y1, max_length=max_len, min_length=min_len)
    got = list(zip(cx.tolist(), cy.tolist(), strict=True))
    want, want_ray = [], []
    for i in range(n):
        r = nav2_raytrace_line(
            int(x0[i]), int(y0[i]), int(x1[i]), int(y1[i]), 100, max_len, min_len
        )
        want += r
        want_ray += [i] * len(r)
    assert got == want
    assert ray.tolist() == want_ray


def test_uneven_ray_lengths_use_the_same_cells():
    # One long ray among many one-cell rays takes the expand-by-ray path; same cells.
    x1 = np.array([3000] + [5] * 50)
    y1 = np.array([7] + [5] * 50)
    cx, cy, ray = raytrace_cells(5, 5, x1, y1)
    assert len(cx) == 2996 + 50
    want = nav2_raytrace_line(5, 5, 3000, 7, 4000)
    assert list(zip(cx[:2996].tolist(), cy[:2996].tolist(), strict=True)) == want
    assert (ray[2996:] == np.arange(1, 51)).all()


@pytest.mark.parametrize(
    ("size", "max_len"),
    # float32 path, float32 at its longest rays (lmax ~1000: the rounding margin is tightest),
    # long rays, offsets >= 2**24
    [(120, 60), (2000, 1000), (3000, UINT_MAX), (5000, 40)],
)
def test_offsets_set_exactly_the_traced_cells(size, max_len):
    rng = np.random.default_rng(size)
    n = 300
    x0, y0 = int(rng.integers(0, size)), int(rng.integers(0, size))
    x1, y1 = rng.integers(0, size, n), rng.integers(0, size, n)
    cx, cy, _ = raytrace_cells(x0, y0, x1, y1, max_length=max_len, min_length=2)
    off = raytrace_offsets(x0, y0, x1, y1, size, max_length=max_len, min_length=2)
    assert off.dtype == np.intp
    assert set(off.tolist()) == set((cy * size + cx).tolist())


def test_rejects_negative_cells_and_lengths():
    with pytest.raises(ValueError, match="x1: expected cell coordinates >= 0"):
        raytrace_cells(0, 0, np.array([-1]), np.array([0]))
    with pytest.raises(ValueError, match="max_length/min_length"):
        raytrace_cells(0, 0, np.array([1]), np.array([0]), max_length=-2)


def test_clip_ray_ends_follows_nav2_edge_order():
    # Map [0, 10) x [0, 10) m, sensor at (2, 2).
    wx, wy = clip_ray_ends(
        2.0, 2.0, np.array([22.0, 2.0, -8.0]), np.array([2.0, 12.0, -3.0]), 0.0, 0.0, 10.0, 10.0
    )
    # Past x max: stops 1 mm inside, y scaled along the ray.
    assert wx[0] == pytest.approx(10.0 - MAP_END_MARGIN) and wy[0] == pytest.approx(2.0)
    assert wx[1] == pytest.approx(2.0) and wy[1] == pytest.approx(10.0 - MAP_END_MARGIN)
    # Below x min first: t = 0.2 gives (0, 1); y is then inside.
    assert wx[2] == pytest.approx(0.0) and wy[2] == pytest.approx(1.0)


def test_convex_fill_of_a_triangle_hand_traced():
    # Outline (0,0)->(6,1)->(1,3)->(0,0) by Bresenham, then each column between its lowest and
    # highest outline cell: x=0: y 0-1, x=1,2: y 0-3, x=3,4: y 1-2, x=5,6: y 1.
    cx, cy = convex_fill_cells(np.array([0, 6, 1]), np.array([0, 1, 3]))
    got = set(zip(cx.tolist(), cy.tolist(), strict=True))
    want = {(0, 0), (0, 1), (3, 1), (3, 2), (4, 1), (4, 2), (5, 1), (6, 1)}
    want |= {(x, y) for x in (1, 2) for y in range(4)}
    assert got == want
    with pytest.raises(ValueError, match="polygon: expected >= 3 vertex cells"):
        convex_fill_cells(np.array([0, 1]), np.array([0, 1]))


def _clip_all_reference(ox, oy, wx, wy, x_lo, y_lo, x_hi, y_hi):
    """nav2's four edge tests applied to every end (the code before the on-map shortcut)."""
    wx, wy = np.array(wx, dtype=np.float64), np.array(wy, dtype=np.float64)
    a, b = wx - ox, wy - oy
    with np.errstate(divide="ignore", invalid="ignore"):
        m, t = wx < x_lo, (x_lo - ox) / a
        wy, wx = np.where(m, oy + b * t, wy), np.where(m, x_lo, wx)
        m, t = wy < y_lo, (y_lo - oy) / b
        wx, wy = np.where(m, ox + a * t, wx), np.where(m, y_lo, wy)
        m, t = wx > x_hi, (x_hi - ox) / a
        wy, wx = np.where(m, oy + b * t, wy), np.where(m, x_hi - MAP_END_MARGIN, wx)
        m, t = wy > y_hi, (y_hi - oy) / b
        wx, wy = np.where(m, ox + a * t, wx), np.where(m, y_hi - MAP_END_MARGIN, wy)
    return wx, wy


@pytest.mark.parametrize("share_off", [0.0, 0.03, 0.5, 1.0])
def test_clip_ray_ends_mixed_cloud_matches_clipping_every_end(share_off: float) -> None:
    rng = np.random.default_rng(int(share_off * 100))
    n = 3000
    wx, wy = rng.uniform(0.0, 10.0, n), rng.uniform(0.0, 10.0, n)
    off = rng.random(n) < share_off
    wx[off] = rng.uniform(-30, 40, off.sum())
    wy[off] = rng.uniform(-30, 40, off.sum())
    wx[:3], wy[:3] = (10.0, 0.0, np.nan), (10.0, 0.0, 4.0)  # on the edges, and a NaN
    got = clip_ray_ends(2.5, 3.5, wx, wy, 0.0, 0.0, 10.0, 10.0)
    want = _clip_all_reference(2.5, 3.5, wx, wy, 0.0, 0.0, 10.0, 10.0)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w, equal_nan=True)
    assert not np.shares_memory(got[0], wx)  # the caller's arrays are never written
