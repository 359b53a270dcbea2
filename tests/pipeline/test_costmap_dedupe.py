"""One ray per end cell: clearing a dense cloud with one ray per distinct cell changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.pipeline import costmap as cm
from stereoviz.pipeline.raytrace import raytrace_cells


def _reference(grid: cm.GridSpec, origin: np.ndarray, pts: np.ndarray, p: cm.ObstacleLayerParams):
    """Clear with one ray per point (as nav2's loop does), then mark."""
    c = cm.Costmap2D(grid, track_unknown_space=True)
    gated = cm._gated_points(cm.Observation(origin, pts, p))
    x0, y0, x1, y1 = cm._ray_ends(c, origin, gated)
    for ex, ey in zip(x1, y1, strict=True):
        cells = raytrace_cells(
            x0, y0, np.array([ex]), np.array([ey]),
            max_length=grid.cell_distance(p.raytrace_max_range),
            min_length=grid.cell_distance(p.raytrace_min_range),
        )  # fmt: skip
        c.costs[cells.y, cells.x] = cm.FREE_SPACE
    cm._mark(c, origin, gated, p)
    return c.costs


@pytest.mark.parametrize(("seed", "min_range"), [(0, 0.0), (1, 0.0), (2, 0.0), (3, 0.4), (4, 0.9)])
def test_dense_cloud_gives_the_same_layer(seed: int, min_range: float) -> None:
    rng = np.random.default_rng(seed)
    grid = cm.GridSpec(0.05, 160, 120, -4.0, -3.0)
    origin = np.array([0.1, 0.2, 0.5])
    # Cylinder-like clusters plus points off the map and outside the height gate.
    centres = rng.uniform([-3, -2.5], [3.5, 2.5], size=(6, 2))
    pts = np.concatenate(
        [
            np.column_stack([c + rng.normal(0, 0.08, (800, 2)), rng.uniform(-0.2, 2.5, 800)])
            for c in centres
        ]
        + [rng.uniform([-9, -9, 0], [9, 9, 1], (200, 3))]
    )
    p = cm.ObstacleLayerParams(
        clearing=True, marking=True, obstacle_max_range=3.2, raytrace_max_range=3.5,
        max_obstacle_height=2.0, obstacle_min_range=min_range, raytrace_min_range=min_range / 2,
    )  # fmt: skip
    fast = cm.Costmap2D(grid, track_unknown_space=True)
    cm.update_obstacle_layer(fast, origin, pts, p)
    assert np.array_equal(fast.costs, _reference(grid, origin, pts, p))
    x0, y0, x1, y1 = cm._ray_ends(fast, origin, cm._gated_points(cm.Observation(origin, pts, p)))
    assert len(np.unique(y1 * grid.width + x1)) < len(x1) / 4  # the clusters share cells


@pytest.mark.parametrize(("n_points", "n_cells"), [(0, 10), (5, 10), (2000, 50_000), (50, 10**7)])
def test_distinct_cells_equals_np_unique(n_points: int, n_cells: int) -> None:
    rng = np.random.default_rng(n_points)
    cells = rng.integers(0, n_cells, n_points)
    got = cm._distinct_cells(cells, n_cells)
    assert np.array_equal(got, np.unique(cells))  # both branches: the grid scan and the sort
