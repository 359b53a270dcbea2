"""Inflation against nav2's formula by hand, nav2's own test scenarios, and nav2's wavefront."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.ndimage as ndi

from stereoviz.errors import ConfigError
from stereoviz.pipeline.inflation import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NAV2_DEFAULT_INSCRIBED_RADIUS,
    NO_INFORMATION,
    InflationParams,
    cell_inflation_radius,
    compute_cost,
    compute_cost_lut,
    effective_reach,
    footprint_from_radius,
    footprint_radii,
    inflate,
    inscribed_radius_from_footprint,
    inscribed_radius_from_robot_radius,
)


def rect_footprint(length: float, width: float) -> np.ndarray:
    """nav2 inflation_tests' setRadii(layers, length, width)."""
    return np.array([[width, length], [width, -length], [-width, -length], [-width, length]])


def nav2_wavefront(costs, res, p: InflationParams):
    """Line-by-line port of nav2 InflationLayer::updateCosts over the whole grid.

    Returns (costs, n): the inflated grid and, per cell, the squared cell distance to the
    obstacle the wavefront assigned (-1 where it never arrived).
    """
    h, w = costs.shape
    m = costs.reshape(-1).astype(np.int64)
    reach = int(max(0.0, math.ceil(p.inflation_radius / res)))
    assigned = np.full(h * w, -1, dtype=np.int64)
    if reach == 0:
        return costs.copy(), assigned.reshape(h, w)
    r = reach + 2
    pts = sorted(
        ((x, y) for y in range(-r, r + 1) for x in range(-r, r + 1) if x * x + y * y <= r * r),
        key=lambda q: q[0] ** 2 + q[1] ** 2,
    )
    level, last, dm = 0, 0, {}
    for q in pts:
        if q[0] ** 2 + q[1] ** 2 != last:
            level += 1
        dm[q] = level
        last = q[0] ** 2 + q[1] ** 2
    bins = [[] for _ in range(level + 1)]
    seen = np.zeros(h * w, bool)
    for j in range(h):
        for i in range(w):
            c = m[j * w + i]
            if c == LETHAL_OBSTACLE or (p.inflate_around_unknown and c == NO_INFORMATION):
                bins[0].append((j * w + i, i, j, i, j))

    def enqueue(idx, mx, my, sx, sy):
        if not seen[idx] and math.hypot(mx - sx, my - sy) <= reach:
            bins[dm[(mx - sx, my - sy)]].append((idx, mx, my, sx, sy))

    for b in bins:
        k = 0
        while k < len(b):
            idx, mx, my, sx, sy = b[k]
            k += 1
            if seen[idx]:
                continue
            seen[idx] = True
            cost = compute_cost(math.hypot(mx - sx, my - sy), res, p)
            assigned[idx] = (mx - sx) ** 2 + (my - sy) ** 2
            old = m[idx]
            if old == NO_INFORMATION and (
                cost > 0 if p.inflate_unknown else cost >= INSCRIBED_INFLATED_OBSTACLE
            ):
                m[idx] = cost
            else:
                m[idx] = max(old, cost)
            if mx > 0:
                enqueue(idx - 1, mx - 1, my, sx, sy)
            if my > 0:
                enqueue(idx - w, mx, my - 1, sx, sy)
            if mx < w - 1:
                enqueue(idx + 1, mx + 1, my, sx, sy)
            if my < h - 1:
                enqueue(idx + w, mx, my + 1, sx, sy)
    return m.reshape(h, w).astype(np.uint8), assigned.reshape(h, w)


def single_obstacle(size=41, value=0):
    c = np.full((size, size), value, dtype=np.uint8)
    c[size // 2, size // 2] = LETHAL_OBSTACLE
    return c


# --------------------------------------------------------------------------------------------
# nav2's formula by hand
# --------------------------------------------------------------------------------------------

P_HAND = InflationParams(inflation_radius=0.55, cost_scaling_factor=10.0, inscribed_radius=0.1)


def test_cost_function_hand_values():
    # 252 * exp(-10 * (d * 0.05 - 0.1)), truncated.
    assert compute_cost(0, 0.05, P_HAND) == 254
    assert compute_cost(2, 0.05, P_HAND) == 253  # 0.1 m <= 0.1 m: the tie is inscribed
    assert compute_cost(3, 0.05, P_HAND) == 152  # 252 e^-0.5 = 152.85
    assert compute_cost(math.sqrt(5), 0.05, P_HAND) == 223  # 252 e^-0.118 = 223.94
    assert compute_cost(11, 0.05, P_HAND) == 2  # 252 e^-4.5 = 2.80


def test_single_obstacle_row_and_diagonals():
    out = inflate(single_obstacle(), 0.05, P_HAND)
    row = out[20, 20:34].tolist()
    # d = 0..13 cells: 254, inscribed to 0.1 m, then e^-0.5 ... e^-4.5, then out of reach.
    assert row == [254, 253, 253, 152, 92, 56, 34, 20, 12, 7, 4, 2, 0, 0]
    assert out[20, 8:20].tolist() == row[12:0:-1]  # symmetric to the left
    assert out[21, 21] == 253  # sqrt 2 cells = 0.071 m
    assert out[21, 22] == 223  # sqrt 5
    assert out[24, 23] == 56  # (3, 4): d = 5
    assert out[28, 27] == 3  # (7, 8): sqrt 113 = 10.63 cells, 252 e^-4.315 = 3.37
    assert out[28, 28] == 0  # (8, 8): 11.31 cells > 11, not reached
    assert np.count_nonzero(out) == sum(
        1 for dx in range(-11, 12) for dy in range(-11, 12) if dx * dx + dy * dy <= 121
    )


def test_non_integer_radius_reaches_a_whole_number_of_cells():
    # 0.52 m / 0.05 = 10.4 -> nav2 inflates 11 cells, i.e. out to 0.55 m > 0.52 m.
    p = P_HAND.with_(inflation_radius=0.52)
    assert cell_inflation_radius(0.52, 0.05) == 11
    out = inflate(single_obstacle(), 0.05, p)
    assert out[20, 31] == 2 and out[20, 32] == 0
    # Floating point: 0.3 / 0.05 = 5.999999999999999, ceil -> 6 cells.
    assert cell_inflation_radius(0.3, 0.05) == 6
    assert cell_inflation_radius(0.55, 0.05) == 11


def test_nav2_cost_function_correctness_scenario():
    # nav2 testCostFunctionCorrectness: 100 x 100 at 1 m, radius 10.5, inscribed 5, csf 1.
    c = np.zeros((100, 100), np.uint8)
    c[50, 50] = LETHAL_OBSTACLE
    p = InflationParams(10.5, 1.0, 5.0)
    out = inflate(c, 1.0, p)
    assert (out[50, 45:56] >= INSCRIBED_INFLATED_OBSTACLE).all()
    assert (out[45:56, 50] >= INSCRIBED_INFLATED_OBSTACLE).all()
    # i = 6..11: 252 e^-(i - 5), reaching the 11th cell although 11 m > 10.5 m.
    assert out[50, 56:62].tolist() == [92, 34, 12, 4, 1, 0]
    assert [compute_cost(i, 1.0, p) for i in range(6, 12)] == [92, 34, 12, 4, 1, 0]


def test_nav2_adjacent_to_obstacle_can_still_move():
    p = InflationParams.from_footprint(
        rect_footprint(2.1, 2.3), inflation_radius=4.1, cost_scaling_factor=1.0
    )
    assert p.inscribed_radius == pytest.approx(2.1)
    c = np.zeros((10, 10), np.uint8)
    c[0, 0] = LETHAL_OBSTACLE
    out = inflate(c, 1.0, p)  # out[y, x]
    assert out[0, 0] == LETHAL_OBSTACLE
    assert out[0, 1] == out[0, 2] == INSCRIBED_INFLATED_OBSTACLE
    assert out[0, 3] < INSCRIBED_INFLATED_OBSTACLE
    assert out[1, 2] < INSCRIBED_INFLATED_OBSTACLE
    assert out[1, 1] == INSCRIBED_INFLATED_OBSTACLE


def test_nav2_inflation3_counts():
    # nav2 testInflation3: radius 3 at 1 m, inscribed 1, csf 1, one obstacle at (5, 5).
    p = InflationParams.from_footprint(
        rect_footprint(1, 1.75), inflation_radius=3.0, cost_scaling_factor=1.0
    )
    c = np.zeros((10, 10), np.uint8)
    c[5, 5] = LETHAL_OBSTACLE
    out = inflate(c, 1.0, p)
    assert np.count_nonzero(out != 0) == 29
    assert np.count_nonzero(out == LETHAL_OBSTACLE) == 1
    assert np.count_nonzero(out == INSCRIBED_INFLATED_OBSTACLE) == 4
    assert np.array_equal(inflate(out, 1.0, p), out)  # re-inflating changes nothing


def test_l_shape_matches_wavefront():
    p = InflationParams.from_footprint(
        rect_footprint(1, 1), inflation_radius=1.0, cost_scaling_factor=1.0
    )
    c = np.zeros((10, 10), np.uint8)
    for x, y in ((1, 1), (2, 1), (2, 2)):
        c[y, x] = LETHAL_OBSTACLE
    out = inflate(c, 1.0, p)
    assert out[3, 2] == INSCRIBED_INFLATED_OBSTACLE
    assert out[3, 3] == 0  # sqrt 2 from (2, 2): beyond the 1-cell reach
    assert np.array_equal(out, nav2_wavefront(c, 1.0, p)[0])


# --------------------------------------------------------------------------------------------
# Unknown space
# --------------------------------------------------------------------------------------------


def test_unknown_cells_take_only_inscribed_costs_by_default():
    c = single_obstacle(value=NO_INFORMATION)
    out = inflate(c, 0.05, P_HAND)
    assert out[20, 21] == INSCRIBED_INFLATED_OBSTACLE  # cost 253 >= 253: replaces unknown
    assert out[20, 23] == NO_INFORMATION  # cost 152 < 253: stays unknown
    assert np.count_nonzero(out == NO_INFORMATION) == 41 * 41 - 1 - 12


def test_inflate_unknown_lets_any_positive_cost_in():
    c = single_obstacle(value=NO_INFORMATION)
    out = inflate(c, 0.05, P_HAND.with_(inflate_unknown=True))
    assert out[20, 23] == 152 and out[20, 31] == 2
    assert out[20, 32] == NO_INFORMATION  # out of reach
    assert out[28, 28] == NO_INFORMATION


def test_nav2_inflation_in_unknown_leaves_only_corners():
    # nav2 testInflationInUnknown: 9 x 9 unknown, obstacle at (4, 4), radius 4.1 (5 cells).
    p = InflationParams(4.1, 1.0, 2.1, inflate_unknown=True)
    c = np.full((9, 9), NO_INFORMATION, np.uint8)
    c[4, 4] = LETHAL_OBSTACLE
    out = inflate(c, 1.0, p)
    assert np.count_nonzero(out == NO_INFORMATION) == 4
    assert out[0, 0] == out[0, 8] == out[8, 0] == out[8, 8] == NO_INFORMATION


def test_inflate_around_unknown_turns_unknown_lethal_like_nav2():
    # nav2 testInflationAroundUnknown: the unknown cell is a source; it becomes lethal.
    p = InflationParams(4.1, 1.0, 2.1, inflate_around_unknown=True)
    c = np.zeros((10, 10), np.uint8)
    c[4, 4] = NO_INFORMATION
    out = inflate(c, 1.0, p)
    assert out[4, 4] == LETHAL_OBSTACLE
    assert out[4, 6] == INSCRIBED_INFLATED_OBSTACLE  # 2 <= 2.1
    assert out[4, 7] == compute_cost(3, 1.0, p) == 102  # 252 e^-0.9 = 102.46
    assert np.array_equal(out, nav2_wavefront(c, 1.0, p)[0])
    # Without the flag an unknown cell is no source.
    assert np.array_equal(inflate(c, 1.0, p.with_(inflate_around_unknown=False)), c)


def test_inflation_never_creates_unknowns_and_keeps_higher_costs():
    c = np.zeros((12, 12), np.uint8)
    c[0, 0] = LETHAL_OBSTACLE
    c[0, 3] = 200  # a higher cost than the inflation gives at 3 cells stays
    out = inflate(c, 1.0, InflationParams(4.1, 1.0, 2.1))
    assert np.count_nonzero(out == NO_INFORMATION) == 0
    assert out[0, 3] == 200
    assert out[0, 4] == compute_cost(4, 1.0, InflationParams(4.1, 1.0, 2.1))


def test_zero_radius_and_no_sources_change_nothing():
    c = single_obstacle()
    assert np.array_equal(inflate(c, 0.05, P_HAND.with_(inflation_radius=0.0)), c)
    free = np.full((5, 7), 17, np.uint8)
    out = inflate(free, 0.05, P_HAND)
    assert np.array_equal(out, free) and out is not free


def test_input_is_not_modified_and_bad_input_raises():
    c = single_obstacle()
    before = c.copy()
    inflate(c, 0.05)
    assert np.array_equal(c, before)
    with pytest.raises(ValueError, match=r"costs: expected a \(H, W\) uint8 costmap"):
        inflate(c.astype(np.int32), 0.05)
    with pytest.raises(ConfigError, match="resolution: expected a finite number > 0"):
        inflate(c, 0.0)
    with pytest.raises(ConfigError, match="inflation inflation_radius: expected a finite number"):
        InflationParams(inflation_radius=-1.0)


# --------------------------------------------------------------------------------------------
# Footprints
# --------------------------------------------------------------------------------------------


def test_inscribed_radius_from_footprints():
    assert inscribed_radius_from_footprint(rect_footprint(1, 1)) == 1.0
    assert footprint_radii(rect_footprint(2.1, 2.3)) == pytest.approx((2.1, math.hypot(2.1, 2.3)))
    tri = np.array([[1.0, 0.0], [-0.5, math.sqrt(3) / 2], [-0.5, -math.sqrt(3) / 2]])
    assert footprint_radii(tri) == pytest.approx((0.5, 1.0))
    with pytest.raises(ConfigError, match=r"footprint: expected \(K >= 3, 2\)"):
        inscribed_radius_from_footprint(np.zeros((2, 2)))


def test_round_robot_inscribed_radius_is_nav2_16_gon_apothem():
    assert footprint_from_radius(0.3).shape == (16, 2)
    assert inscribed_radius_from_robot_radius(0.22) == pytest.approx(0.22 * math.cos(math.pi / 16))
    assert NAV2_DEFAULT_INSCRIBED_RADIUS == pytest.approx(0.1 * math.cos(math.pi / 16))
    p = InflationParams.from_robot_radius(0.22, inflation_radius=0.7)
    assert p.inflation_radius == 0.7 and p.inscribed_radius < 0.22
    with pytest.raises(ConfigError, match="robot_radius: expected > 0"):
        inscribed_radius_from_robot_radius(0.0)


def test_cost_lut_and_effective_reach():
    lut = compute_cost_lut(0.05, P_HAND)
    assert lut.shape == (122,) and lut[0] == 254 and lut[9] == 152 and lut[121] == 2
    assert not lut.flags.writeable
    # Radius 1 m reaches 20 cells, but 252 e^-10(d - 0.1) < 1 beyond 13.06 cells (0.653 m).
    p = P_HAND.with_(inflation_radius=1.0)
    assert cell_inflation_radius(1.0, 0.05) == 20
    assert effective_reach(0.05, p) == 14  # (13, 1): 13.04 cells, 252 e^-5.52 = 1.01
    assert effective_reach(0.05, P_HAND) == 11


# --------------------------------------------------------------------------------------------
# Against nav2's wavefront and an exact EDT
# --------------------------------------------------------------------------------------------


def random_costmap(rng, h, w, obstacle_fraction):
    c = np.zeros((h, w), np.uint8)
    q = rng.random((h, w))
    c[q < obstacle_fraction] = LETHAL_OBSTACLE
    c[q > 0.93] = NO_INFORMATION
    c[(q > 0.5) & (q < 0.53)] = rng.integers(1, 253)
    return c


def structured_maps():
    yield single_obstacle(25)
    wall = np.zeros((20, 30), np.uint8)
    wall[10, 3:27] = LETHAL_OBSTACLE
    wall[2:18, 20] = LETHAL_OBSTACLE
    yield wall
    corners = np.zeros((15, 15), np.uint8)
    corners[0, 0] = corners[14, 14] = corners[0, 14] = LETHAL_OBSTACLE
    corners[7, 3:6] = 255
    yield corners


@pytest.mark.parametrize(
    "p",
    [
        InflationParams(0.35, 10.0, 0.1),
        InflationParams(0.5, 3.0, 0.12, inflate_unknown=True),
        InflationParams(0.42, 1.0, 0.0, inflate_around_unknown=True),
    ],
)
def test_equals_nav2_wavefront_on_structured_maps(p):
    for c in structured_maps():
        assert np.array_equal(inflate(c, 0.05, p), nav2_wavefront(c, 0.05, p)[0])


def test_random_maps_differ_from_nav2_only_where_its_wavefront_picks_a_farther_obstacle():
    rng = np.random.default_rng(7)
    differing = total = 0
    for _ in range(40):
        h, w = rng.integers(8, 28, 2)
        c = random_costmap(rng, h, w, rng.uniform(0.01, 0.15))
        p = InflationParams(
            float(rng.uniform(0.1, 0.5)),
            float(rng.uniform(1, 10)),
            float(rng.uniform(0, 0.1)),
            bool(rng.random() < 0.5),
            bool(rng.random() < 0.5),
        )
        ours = inflate(c, 0.05, p)
        theirs, assigned = nav2_wavefront(c, 0.05, p)
        src = (c == LETHAL_OBSTACLE) | (p.inflate_around_unknown & (c == NO_INFORMATION))
        true_n = (
            np.rint(ndi.distance_transform_edt(~src) ** 2).astype(np.int64)
            if src.any()
            else np.full(c.shape, 10**9)
        )
        diff = ours != theirs
        total += c.size
        differing += int(diff.sum())
        reach = cell_inflation_radius(p.inflation_radius, 0.05)
        # Every difference: nav2's wavefront never arrived or arrived from a farther obstacle.
        assert ((assigned[diff] == -1) | (assigned[diff] > true_n[diff])).all()
        assert (true_n[diff] <= reach * reach).all()
        # Where nav2 did find the nearest obstacle, the two agree.
        same_source = assigned == np.where(true_n <= reach * reach, true_n, -1)
        assert np.array_equal(ours[same_source], theirs[same_source])
        known = c != NO_INFORMATION
        assert (ours[known] >= theirs[known]).all()
    assert differing < 0.01 * total


@pytest.mark.parametrize("seed", range(6))
def test_matches_exact_edt_reference_on_both_code_paths(seed):
    rng = np.random.default_rng(100 + seed)
    h, w = rng.integers(1, 90, 2)
    c = random_costmap(rng, h, w, rng.uniform(0.0, 0.05))
    # Seeds 0-2: reach <= 15 (uint8 separable path); 3-5: slow decay, reach > 15 (cv2 EDT).
    csf = 10.0 if seed < 3 else 0.5
    p = InflationParams(
        float(rng.uniform(0.05, 1.2)),
        csf,
        float(rng.uniform(0, 0.2)),
        bool(seed % 2),
        bool(seed % 3 == 0),
    )
    reach = cell_inflation_radius(p.inflation_radius, 0.05)
    src = (c == LETHAL_OBSTACLE) | (p.inflate_around_unknown & (c == NO_INFORMATION))
    want = c.copy()
    if src.any() and reach > 0:
        n = np.rint(ndi.distance_transform_edt(~src) ** 2).astype(np.int64)
        lut = compute_cost_lut(0.05, p)
        inside = n <= reach * reach
        cost = np.zeros_like(c)
        cost[inside] = lut[n[inside]]
        want = np.maximum(c, cost)
        takes = (cost > 0) if p.inflate_unknown else (cost >= INSCRIBED_INFLATED_OBSTACLE)
        m = (c == NO_INFORMATION) & takes
        want[m] = cost[m]
    assert np.array_equal(inflate(c, 0.05, p), want)


@pytest.mark.parametrize(
    "shape", [(1, 1), (1, 40), (40, 1), (3, 57), (57, 3), (64, 64), (200, 120), (530, 520)]
)
def test_truncated_squared_distance_is_exact_within_reach(shape):
    """The separable uint8 distance (column pass, then the row pass: on the transpose up to
    512 x 512 cells, shifting columns above) against scipy's exact EDT, on grids narrower and
    wider than the reach."""
    from stereoviz.pipeline.inflation import _truncated_sq_distance

    rng = np.random.default_rng(sum(shape))
    reach = 13
    for density in (0.002, 0.03, 0.3):
        src = rng.random(shape) < density
        src.flat[rng.integers(src.size)] = True
        blocked = np.where(src, 0, 255).astype(np.uint8)
        got = _truncated_sq_distance(blocked, reach).astype(np.int64)
        want = np.rint(ndi.distance_transform_edt(~src) ** 2).astype(np.int64)
        near = want <= reach * reach
        assert got.shape == shape
        assert np.array_equal(got[near], want[near])
        assert (got[~near] > reach * reach).all()
