"""One ray per cell: reducing a dense cloud to the nearest point per cell changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.pipeline import costmap as cm


def _reference(grid: cm.GridSpec, origin: np.ndarray, pts: np.ndarray, p: cm.ObstacleLayerParams):
    """Clear then mark with every point (the reduction bypassed)."""
    c = cm.Costmap2D(grid, track_unknown_space=True)
    gated = cm._gated_points(cm.Observation(origin, pts, p))
    cm._raytrace_freespace(c, origin, gated, p)
    cm._mark(c, origin, gated, p)
    return c.costs


@pytest.mark.parametrize("seed", range(5))
def test_dense_cloud_gives_the_same_layer(seed: int) -> None:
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
        max_obstacle_height=2.0,
    )  # fmt: skip
    fast = cm.Costmap2D(grid, track_unknown_space=True)
    cm.update_obstacle_layer(fast, origin, pts, p)
    assert np.array_equal(fast.costs, _reference(grid, origin, pts, p))
    reduced = cm._one_point_per_cell(
        grid, origin, cm._gated_points(cm.Observation(origin, pts, p)), p
    )
    assert len(reduced) < len(pts) / 4
