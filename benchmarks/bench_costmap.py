"""Costmap timings: obstacle-layer updates per scan and full re-inflation per grid size.

Run: ``.venv/bin/python benchmarks/bench_costmap.py`` (``--repeat N`` for more samples;
``--sizes 200,500`` for other grids; ``--json OUT`` also writes the figures as JSON).
Prints medians (ms) after warm-up runs, and the best run; no assertions (the inflation
results are checked equal to the scipy baseline before timing). The inflation table also times two
baselines on the same grids in the same run: a straightforward scipy implementation
(``distance_transform_edt`` + cost table) and cv2's exact EDT + cost table.

Targets from the issue: full re-inflation of 1000 x 1000 <= 5 ms and 200 x 200 <= 0.25 ms
(nav2's C++ legacy inflation layer: about 0.23 ms at 200 x 200); marking + clearing one
720-ray scan <= 1 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import scipy.ndimage as ndi

from stereoviz.pipeline.costmap import (
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
    GridSpec,
    ObstacleLayerParams,
    update_obstacle_layer,
)
from stereoviz.pipeline.inflation import (
    INSCRIBED_INFLATED_OBSTACLE,
    InflationParams,
    cell_inflation_radius,
    compute_cost_lut,
    inflate,
)

RESOLUTION = 0.05


def timings_ms(
    repeat: int, fn: Callable[..., object], *args: object, warmup: int = 3
) -> tuple[float, float]:
    """(median, best) wall time (ms) of ``fn(*args)`` over ``repeat`` runs after warm-up.

    The best run shows what the code does when the machine's other work leaves it alone.
    """
    for _ in range(warmup):
        fn(*args)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, min(times) * 1e3


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------


def warehouse(n: int, seed: int = 0) -> np.ndarray:
    """An n x n costmap at 5 cm: outer walls, shelf rows, pillars and scan-like clutter."""
    rng = np.random.default_rng(seed)
    c = np.zeros((n, n), np.uint8)
    c[[0, -1], :] = LETHAL_OBSTACLE
    c[:, [0, -1]] = LETHAL_OBSTACLE
    step = max(n // 8, 12)
    for y in range(step, n - step, step):
        for x in range(step // 2, n - step, step):
            c[y : y + 3, x : x + step // 2] = LETHAL_OBSTACLE  # shelves, 15 cm deep
    for _ in range(n // 10):
        x, y = rng.integers(2, n - 4, 2)
        c[y : y + 3, x : x + 3] = LETHAL_OBSTACLE  # pillars, people's legs
    clutter = rng.random((n, n)) < 0.0015
    c[clutter] = LETHAL_OBSTACLE
    c[rng.random((n, n)) < 0.002] = NO_INFORMATION
    return c


def scipy_inflate(costs: np.ndarray, resolution: float, p: InflationParams) -> np.ndarray:
    """The straightforward exact implementation: scipy EDT over the grid, then the cost table."""
    reach = cell_inflation_radius(p.inflation_radius, resolution)
    src = costs == LETHAL_OBSTACLE
    if p.inflate_around_unknown:
        src |= costs == NO_INFORMATION
    if reach == 0 or not src.any():
        return costs.copy()
    d = ndi.distance_transform_edt(~src)
    n = np.rint(d * d).astype(np.int64)
    inside = n <= reach * reach
    cost = np.zeros_like(costs)
    cost[inside] = compute_cost_lut(resolution, p)[n[inside]]
    out = np.maximum(costs, cost)
    takes = (cost > 0) if p.inflate_unknown else (cost >= INSCRIBED_INFLATED_OBSTACLE)
    m = (costs == NO_INFORMATION) & takes
    out[m] = cost[m]
    return out


def cv2_edt_inflate(costs: np.ndarray, resolution: float, p: InflationParams) -> np.ndarray:
    """cv2's exact EDT (DIST_MASK_PRECISE) over the whole grid, then the cost table."""
    reach = cell_inflation_radius(p.inflation_radius, resolution)
    blocked = np.where(costs == LETHAL_OBSTACLE, 0, 255).astype(np.uint8)
    d = cv2.distanceTransform(blocked, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    n = np.minimum(np.rint(np.square(d, dtype=np.float64)), reach * reach + 1).astype(np.int64)
    table = np.zeros(reach * reach + 2, np.uint8)
    table[: reach * reach + 1] = compute_cost_lut(resolution, p)
    cost = table[n]
    out = np.maximum(costs, cost)
    m = (costs == NO_INFORMATION) & (cost >= INSCRIBED_INFLATED_OBSTACLE)
    out[m] = cost[m]
    return out


def room_scan_points(n_rays: int, seed: int = 0) -> np.ndarray:
    """(n_rays, 3) end points of a 360° scan in a 12 m x 9 m room, robot at (0.7, -0.4)."""
    rng = np.random.default_rng(seed)
    a = -math.pi + np.arange(n_rays) * (2 * math.pi / n_rays)
    ox, oy = 0.7, -0.4
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (6.0 - ox) / c, (-6.0 - ox) / c)
        ty = np.where(s > 0, (4.5 - oy) / s, (-4.5 - oy) / s)
    r = np.minimum(np.abs(tx), np.abs(ty))
    people = rng.random(n_rays) < 0.15
    r = np.where(people, rng.uniform(0.4, 2.0, n_rays), r)
    return np.stack([ox + r * c, oy + r * s, np.full(n_rays, 0.18)], axis=1)


# --------------------------------------------------------------------------------------------
# Benchmarks
# --------------------------------------------------------------------------------------------


def bench_obstacle_layer(repeat: int) -> list[dict[str, Any]]:
    rows = []
    grid = GridSpec(RESOLUTION, 400, 400, -10.0, -10.0)
    print("\nObstacle layer: clear (ray trace) + mark one scan, 20 m x 20 m grid at 5 cm")
    print(f"{'rays':>6} {'raytrace range':>15} {'median ms':>10} {'best ms':>8} {'cells':>7}")
    for raytrace in (3.0, 8.0):
        params = ObstacleLayerParams(
            clearing=True, marking=True, obstacle_max_range=2.5, raytrace_max_range=raytrace
        )
        for n_rays in (360, 720, 1440):
            pts = room_scan_points(n_rays)
            origin = np.array([0.7, -0.4, 0.18])
            layer = Costmap2D(grid, track_unknown_space=True)
            med, best = timings_ms(repeat * 4, update_obstacle_layer, layer, origin, pts, params)
            traced = int(np.count_nonzero(layer.costs != NO_INFORMATION))
            print(f"{n_rays:>6} {raytrace:>13.1f} m {med:>10.3f} {best:>8.3f} {traced:>7}")
            rows.append(
                {"rays": n_rays, "raytrace_m": raytrace, "median_ms": med, "best_ms": best,
                 "cells": traced}
            )  # fmt: skip
    return rows


def bench_inflation(repeat: int, sizes: tuple[int, ...]) -> list[dict[str, Any]]:
    rows = []
    print("\nFull re-inflation (inscribed 0.098 m = nav2 default robot, csf 10), warehouse maps")
    print(
        f"{'grid':>11} {'radius':>7} {'ours ms':>9} {'(best)':>8} {'scipy ms':>9} {'ratio':>7} "
        f"{'cv2-EDT ms':>11} {'ratio':>7}"
    )
    for n in sizes:
        costs = warehouse(n)
        reps = repeat if n <= 1000 else max(3, repeat // 4)
        for radius in (0.3, 0.55, 1.0):
            p = InflationParams(inflation_radius=radius)
            ours_out = inflate(costs, RESOLUTION, p)
            assert np.array_equal(ours_out, scipy_inflate(costs, RESOLUTION, p))
            ours, best = timings_ms(reps * 5, inflate, costs, RESOLUTION, p)
            base, _ = timings_ms(reps, scipy_inflate, costs, RESOLUTION, p, warmup=1)
            edt, _ = timings_ms(reps, cv2_edt_inflate, costs, RESOLUTION, p, warmup=1)
            print(
                f"{n:>5} x{n:>5} {radius:>6.2f}m {ours:>9.3f} {best:>8.3f} {base:>9.2f} "
                f"{base / ours:>6.1f}x {edt:>11.2f} {edt / ours:>6.1f}x"
            )
            rows.append(
                {"grid": n, "radius_m": radius, "median_ms": ours, "best_ms": best,
                 "scipy_ms": base, "cv2_edt_ms": edt}
            )  # fmt: skip
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="timed runs per case (default 20)")
    ap.add_argument("--quick", action="store_true", help="skip the 2000 x 2000 grid")
    ap.add_argument("--sizes", help="grid sizes, comma-separated (default 200,500,1000,2000)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, opencv {cv2.__version__}, "
        f"cv2 threads {cv2.getNumThreads()}, {platform.processor() or platform.machine()}"
    )
    layer = bench_obstacle_layer(args.repeat)
    sizes = (200, 500, 1000) if args.quick else (200, 500, 1000, 2000)
    if args.sizes:
        sizes = tuple(int(v) for v in args.sizes.split(","))
    inflation = bench_inflation(args.repeat, sizes)
    if args.json:
        result = {"repeat": args.repeat, "obstacle_layer": layer, "inflation": inflation}
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
