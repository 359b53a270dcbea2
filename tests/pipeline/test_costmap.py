"""Grid geometry, nav2 obstacle-layer rules, translation tables and layer combination."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.errors import ConfigError, RecordingWarning
from stereoviz.pipeline.costmap import (
    COST_TRANSLATION_TABLE,
    DIFF_BOTH,
    DIFF_LIDAR_ONLY,
    DIFF_NONE,
    DIFF_STEREO_ONLY,
    FREE_SPACE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
    GridSpec,
    Observation,
    ObstacleLayerParams,
    SensorCostmaps,
    apply_observations,
    build_layers,
    clear_footprint,
    combine_max,
    diff_layers,
    diff_to_costs,
    occupancy_to_costs,
    scan_observation,
    to_occupancy_grid,
    update_obstacle_layer,
)
from stereoviz.pipeline.inflation import InflationParams, inflate
from stereoviz.types import LaserScan

# A 10 x 10 grid of 1 m cells with long ranges, as nav2's obstacle tests use.
GRID = GridSpec(1.0, 10, 10, 0.0, 0.0)
LONG = ObstacleLayerParams(obstacle_max_range=100.0, raytrace_max_range=100.0, clearing=True)


def filled(value, grid=GRID, track_unknown=False):
    return Costmap2D(
        grid, track_unknown_space=track_unknown, costs=np.full(grid.shape, value, np.uint8)
    )


# --------------------------------------------------------------------------------------------
# Grid geometry
# --------------------------------------------------------------------------------------------


def test_world_to_map_truncates_and_rejects_off_map_points():
    g = GridSpec(0.05, 40, 20, -1.0, -0.5)
    mx, my, ok = g.world_to_map(
        np.array([-1.0, -1.0 - 1e-9, 0.999, 1.0, 0.026, np.nan]),
        np.array([-0.5, 0.0, 0.499, 0.0, 0.026, 0.0]),
    )
    assert ok.tolist() == [True, False, True, False, True, False]
    assert (mx[ok].tolist(), my[ok].tolist()) == ([0, 39, 20], [0, 19, 10])
    wx, wy = g.map_to_world(np.array([0, 39]), np.array([0, 19]))
    assert wx.tolist() == pytest.approx([-0.975, 0.975]) and wy.tolist() == pytest.approx(
        [-0.475, 0.475]
    )


def test_cell_distance_is_nav2_ceil():
    g = GridSpec(0.05, 1, 1)
    assert [g.cell_distance(d) for d in (0.0, 0.05, 0.051, 2.5, -1.0)] == [0, 1, 2, 50, 0]


def test_grid_validation_errors():
    with pytest.raises(ConfigError, match="grid resolution: expected > 0"):
        GridSpec(0.0, 10, 10)
    with pytest.raises(ConfigError, match=r"grid size: expected >= 1 x 1 cells, got 0 x 10"):
        GridSpec(0.05, 0, 10)
    with pytest.raises(ConfigError, match="grid bounds"):
        GridSpec.covering(1.0, 0.0, 0.0, 1.0)


def test_covering_grid_snaps_origin_and_pads():
    g = GridSpec.covering(0.02, -0.03, 10.01, 5.01, 0.05, padding=1.0, frame_id="map")
    assert (g.origin_x, g.origin_y) == pytest.approx((-1.0, -1.05))
    assert (g.width, g.height) == (241, 142)  # ceil(12.01 / 0.05), ceil(7.06 / 0.05)
    assert g.frame_id == "map"


def test_update_origin_keeps_overlap_and_truncates_toward_zero():
    cm = Costmap2D(GRID)
    cm.costs[:] = np.arange(100, dtype=np.uint8).reshape(10, 10)
    cm.update_origin(2.5, -1.7)  # shift int(2.5) = 2, int(-1.7) = -1 cells
    assert (cm.grid.origin_x, cm.grid.origin_y) == (2.0, -1.0)
    # Old cell (x, y) is now (x - 2, y + 1); the new row 0 and columns 8, 9 are default.
    assert cm.costs[1, 0] == 0 * 10 + 2 and cm.costs[9, 7] == 8 * 10 + 9
    assert (cm.costs[0, :] == 0).all() and (cm.costs[:, 8:] == 0).all()
    tracked = filled(7, track_unknown=True)
    tracked.update_origin(-3.0, 0.0)
    assert (tracked.costs[:, :3] == NO_INFORMATION).all() and (tracked.costs[:, 3:] == 7).all()


def test_rolling_window_recentres_like_nav2():
    g = GridSpec.rolling(1.02, 2.0, 3.0, 3.0, 0.05)
    assert (g.width, g.height) == (60, 60)
    # 1.02 - 1.5 = -0.48 m -> int(-9.6) = -9 cells from the origin at 0.
    assert g.origin_x == pytest.approx(-0.45) and g.origin_y == pytest.approx(0.5)
    moved = g.recentred(1.23, 2.0)
    assert moved.origin_x == pytest.approx(-0.3)  # -0.45 + int(3.6) cells
    cm = Costmap2D(g)
    cm.costs[34, 30] = LETHAL_OBSTACLE
    wx, wy = g.map_to_world(30, 34)  # a cell centre, clear of rounding at cell edges
    cm.recentre(1.23, 2.0)
    mx2, my2, ok = cm.grid.world_to_map(wx, wy)
    assert ok and (int(mx2), int(my2)) == (27, 34)
    assert cm.costs[34, 27] == LETHAL_OBSTACLE  # the obstacle stays put in the world
    assert np.count_nonzero(cm.costs) == 1


# --------------------------------------------------------------------------------------------
# Obstacle layer
# --------------------------------------------------------------------------------------------


def test_nav2_wave_interference():
    # nav2 testWaveInterference: unknown map, three hits on the diagonal from (0, 0).
    cm = Costmap2D(GRID, track_unknown_space=True)
    obs = [Observation(np.array([0.0, 0.0, 1.0]), np.array([[v, v, 1.0]]), LONG) for v in (3, 5, 7)]
    apply_observations(cm, obs)
    assert np.count_nonzero(cm.costs == LETHAL_OBSTACLE) == 3
    assert np.count_nonzero(cm.costs == NO_INFORMATION) == 92
    free = sorted(zip(*np.nonzero(cm.costs == FREE_SPACE), strict=True))
    assert free == [(i, i) for i in (0, 1, 2, 4, 6)]


def test_ray_clears_up_to_and_marks_the_hit_cell():
    cm = filled(100)
    update_obstacle_layer(cm, [0.5, 0.5, 0.0], np.array([[5.5, 0.5, 0.0]]), LONG)
    assert cm.costs[0, :5].tolist() == [0] * 5
    assert cm.costs[0, 5] == LETHAL_OBSTACLE
    assert (cm.costs[0, 6:] == 100).all() and (cm.costs[1:] == 100).all()


def test_raytrace_max_and_min_range_in_cells():
    p = ObstacleLayerParams(raytrace_max_range=3.0, clearing=True, marking=False)
    cm = filled(100)
    update_obstacle_layer(cm, [0.5, 0.5, 0.0], np.array([[9.5, 0.5, 0.0]]), p)
    assert cm.costs[0].tolist() == [0, 0, 0, 0] + [100] * 6  # origin cell + 3 steps
    p2 = ObstacleLayerParams(
        raytrace_min_range=2.0, raytrace_max_range=100.0, clearing=True, marking=False
    )
    cm = filled(100)
    update_obstacle_layer(cm, [0.5, 0.5, 0.0], np.array([[9.5, 0.5, 0.0]]), p2)
    assert cm.costs[0].tolist() == [100, 100] + [0] * 8


def test_end_cell_of_an_unmarked_point_is_cleared():
    # Beyond obstacle_max_range: cleared along and at the end, not marked (nav2 clears the end).
    p = ObstacleLayerParams(obstacle_max_range=2.5, raytrace_max_range=100.0, clearing=True)
    cm = filled(LETHAL_OBSTACLE)
    update_obstacle_layer(cm, [0.5, 0.5, 0.0], np.array([[6.5, 0.5, 0.0]]), p)
    assert cm.costs[0, :7].tolist() == [0] * 7 and cm.costs[0, 7] == LETHAL_OBSTACLE


def test_height_gates_are_inclusive_and_apply_to_clearing_too():
    p = ObstacleLayerParams(
        min_obstacle_height=0.1,
        max_obstacle_height=1.0,
        obstacle_max_range=100,
        raytrace_max_range=100,
        clearing=True,
    )
    cm = filled(100)
    pts = np.array([[2.5, 0.5, 0.1], [2.5, 2.5, 1.0], [2.5, 4.5, 1.0 + 1e-6], [2.5, 6.5, 0.0999]])
    update_obstacle_layer(cm, [0.5, 0.5, 0.5], pts, p)
    assert cm.costs[0, 2] == LETHAL_OBSTACLE and cm.costs[2, 2] == LETHAL_OBSTACLE
    # Too high / too low: neither marked nor used for clearing.
    assert cm.costs[4, 2] == 100 and cm.costs[6, 2] == 100
    # Their rays would have cleared (2, 3) and (1, 4).
    assert cm.costs[3, 2] == 100 and cm.costs[4, 1] == 100
    assert cm.costs[1, 1] == 0  # on the ray to the z = 1.0 point


def test_nav2_z_threshold():
    # nav2 testZThreshold: z 0.4 is marked, z 2.2 > max_obstacle_height 2.0 is not.
    cm = Costmap2D(GRID)
    update_obstacle_layer(cm, [0, 0, 1.0], np.array([[0.0, 5.0, 0.4], [1.0, 5.0, 2.2]]), LONG)
    assert np.count_nonzero(cm.costs == LETHAL_OBSTACLE) == 1 and cm.costs[5, 0] == LETHAL_OBSTACLE


def test_obstacle_range_gates_use_squared_3d_distance():
    p = ObstacleLayerParams(obstacle_min_range=0.5, obstacle_max_range=2.0)
    g = GridSpec(0.1, 60, 60, -3.0, -3.0)
    cm = Costmap2D(g)
    pts = np.array(
        [
            [2.0, 0.0, 0.3],  # exactly 2.0 m: d² >= max² -> not marked
            [1.99, 0.0, 0.3],  # inside
            [0.0, 0.5, 0.3],  # exactly 0.5 m: d² >= min² -> marked
            [0.0, -0.49, 0.3],  # too close
            [0.0, 1.9, 1.0],  # 1.9 m across but 0.7 m up: 2.02 m in 3-D -> not marked
        ]
    )
    update_obstacle_layer(cm, [0.0, 0.0, 0.3], pts, p)
    marked = [
        bool(cm.costs[my, mx] == LETHAL_OBSTACLE)
        for mx, my in zip(*g.world_to_map(pts[:, 0], pts[:, 1])[:2], strict=True)
    ]
    assert marked == [False, True, True, False, False]
    assert np.count_nonzero(cm.costs) == 2


def test_marking_and_clearing_switches():
    cm = filled(100)
    update_obstacle_layer(
        cm, [0.5, 0.5, 0], np.array([[5.5, 0.5, 0]]), ObstacleLayerParams(obstacle_max_range=100)
    )  # nav2 default: clearing off
    assert cm.costs[0, :5].tolist() == [100] * 5 and cm.costs[0, 5] == LETHAL_OBSTACLE
    cm = filled(100)
    update_obstacle_layer(
        cm,
        [0.5, 0.5, 0],
        np.array([[5.5, 0.5, 0]]),
        ObstacleLayerParams(marking=False, clearing=True, raytrace_max_range=100),
    )
    assert cm.costs[0, :6].tolist() == [0] * 6


def test_all_sources_clear_before_any_marks():
    a = ObstacleLayerParams(obstacle_max_range=100, marking=True)
    b = ObstacleLayerParams(marking=False, clearing=True, raytrace_max_range=100)
    hit = Observation(np.array([5.5, 5.5, 0]), np.array([[5.5, 0.5, 0.0]]), a)
    ray = Observation(np.array([0.5, 0.5, 0]), np.array([[9.5, 0.5, 0.0]]), b)
    together = Costmap2D(GRID)
    apply_observations(together, [hit, ray])
    assert together.costs[0, 5] == LETHAL_OBSTACLE
    apart = Costmap2D(GRID)
    apply_observations(apart, [hit])
    apply_observations(apart, [ray])
    assert apart.costs[0, 5] == FREE_SPACE


def test_rays_leaving_the_map_are_clipped_and_nan_points_skipped():
    cm = filled(100)
    pts = np.array([[25.5, 0.5, 0.0], [np.nan, 3.0, 0.0], [3.0, np.inf, 0.0]])
    update_obstacle_layer(cm, [0.5, 0.5, 0.0], pts, LONG)
    assert cm.costs[0].tolist() == [0] * 10  # clipped at x = 10 - 1 mm, end cell 9 cleared
    assert np.count_nonzero(cm.costs == 100) == 90


def test_sensor_origin_off_the_map_warns_and_only_marks():
    cm = filled(100)
    with pytest.warns(RecordingWarning, match=r"sensor origin \(-1.00, 0.50\) is off the map"):
        update_obstacle_layer(cm, [-1.0, 0.5, 0.0], np.array([[3.5, 0.5, 0.0]]), LONG)
    assert cm.costs[0, 3] == LETHAL_OBSTACLE and cm.costs[0, 0] == 100


def test_point_shape_errors():
    with pytest.raises(ValueError, match=r"points: expected \(N, 3\) metres"):
        update_obstacle_layer(Costmap2D(GRID), [0, 0, 0], np.zeros((4, 2)), LONG)
    with pytest.raises(ValueError, match=r"origin: expected a finite \(3,\)"):
        update_obstacle_layer(Costmap2D(GRID), [0, 0], np.zeros((4, 3)), LONG)


def test_params_from_nav2_yaml_and_validation():
    p = ObstacleLayerParams.from_nav2(
        {
            "topic": "/scan",
            "data_type": "LaserScan",
            "clearing": True,
            "marking": True,
            "raytrace_max_range": 3.5,
            "obstacle_max_range": 3.0,
            "inf_is_valid": True,
        }
    )
    assert (p.clearing, p.raytrace_max_range, p.obstacle_max_range, p.inf_is_valid) == (
        True,
        3.5,
        3.0,
        True,
    )
    assert p.max_obstacle_height == 2.0
    with pytest.raises(ConfigError, match="obstacle layer clearing: expected true/false"):
        ObstacleLayerParams(clearing="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="obstacle layer obstacle_max_range: expected >= 0 m"):
        ObstacleLayerParams(obstacle_max_range=-1.0)


def make_scan(ranges, range_min=0.1, range_max=4.0):
    r = np.asarray(ranges, dtype=np.float32)
    return LaserScan(
        0,
        "laser",
        0.0,
        math.pi / 2 * (len(r) - 1),
        math.pi / 2,
        0.0,
        0.1,
        range_min,
        range_max,
        r,
        np.zeros_like(r),
    )


def test_scan_observation_projects_and_transforms_with_inf_is_valid():
    # Laser at (1, 2, 0.2) turned 90 degrees: its x axis points along grid +y.
    t = np.eye(4)
    t[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    t[:3, 3] = [1.0, 2.0, 0.2]
    scan = make_scan([1.0, np.inf, np.nan, 0.05])
    o = scan_observation(scan, t, ObstacleLayerParams())
    assert o.origin.tolist() == [1.0, 2.0, 0.2]
    assert o.points.shape == (1, 3)  # inf, NaN and below range_min dropped
    assert o.points[0] == pytest.approx([1.0, 3.0, 0.2], abs=1e-6)
    o2 = scan_observation(scan, t, ObstacleLayerParams(inf_is_valid=True))
    # The +inf ray (angle 90°, along grid -x) ends 1e-4 m short of range_max.
    assert o2.points.shape == (2, 3)
    assert o2.points[1] == pytest.approx([1.0 - (4.0 - 1e-4), 2.0, 0.2], abs=1e-5)


def test_inf_ray_clears_without_marking():
    t = np.eye(4)
    t[:3, 3] = [0.5, 0.5, 0.0]
    scan = make_scan([np.inf], range_max=3.0)
    p = ObstacleLayerParams(
        inf_is_valid=True, clearing=True, obstacle_max_range=2.5, raytrace_max_range=3.0
    )
    cm = filled(100)
    apply_observations(cm, [scan_observation(scan, t, p)])
    assert cm.costs[0, :4].tolist() == [0, 0, 0, 0] and cm.costs[0, 4] == 100
    assert np.count_nonzero(cm.costs == LETHAL_OBSTACLE) == 0


def test_footprint_clearing():
    cm = filled(LETHAL_OBSTACLE, GridSpec(0.1, 20, 20))
    square = np.array([[0.25, 0.25], [0.25, -0.25], [-0.25, -0.25], [-0.25, 0.25]])
    assert clear_footprint(cm, square, 1.0, 1.0, 0.0)
    free = np.argwhere(cm.costs == FREE_SPACE)
    # Corners (0.75, 0.75) and (1.25, 1.25) fall in cells 7 and 12: a 6 x 6 block.
    assert free.min(axis=0).tolist() == [7, 7] and free.max(axis=0).tolist() == [12, 12]
    assert len(free) == 36
    off = filled(LETHAL_OBSTACLE, GridSpec(0.1, 20, 20))
    assert not clear_footprint(off, square, 0.1, 1.0, 0.0)  # a vertex off the map: nothing
    assert (off.costs == LETHAL_OBSTACLE).all()


# --------------------------------------------------------------------------------------------
# Translation tables
# --------------------------------------------------------------------------------------------


def test_cost_translation_table_matches_nav2_publisher():
    t = COST_TRANSLATION_TABLE
    assert [int(t[v]) for v in (0, 1, 2, 127, 252, 253, 254, 255)] == [0, 1, 1, 49, 98, 99, 100, -1]
    assert (np.diff(t[1:253].astype(int)) >= 0).all()
    grid = to_occupancy_grid(np.array([[0, 128], [253, 255]], np.uint8))
    assert grid.dtype == np.int8 and grid.tolist() == [[0, 50], [99, -1]]
    with pytest.raises(ValueError, match="costs: expected uint8"):
        to_occupancy_grid(np.zeros(3, np.int16))


def test_occupancy_to_costs_is_nav2_static_layer():
    occ = np.array([-1, 0, 50, 99, 100, -2], np.int8)
    assert occupancy_to_costs(occ).tolist() == [0, 0, 0, 0, 254, 254]
    assert occupancy_to_costs(occ, track_unknown_space=True)[0] == NO_INFORMATION
    # Not trinary: int(v / 100 * 254).
    assert occupancy_to_costs(occ, trinary_costmap=False).tolist() == [0, 0, 127, 251, 254, 254]


# --------------------------------------------------------------------------------------------
# Layer combination
# --------------------------------------------------------------------------------------------


def test_combine_max_is_update_with_max_onto_unknown():
    a = np.array([[255, 255, 10, 254]], np.uint8)
    b = np.array([[255, 0, 255, 100]], np.uint8)
    assert combine_max(a, b).tolist() == [[255, 0, 10, 254]]
    with pytest.raises(ValueError, match="layer: expected"):
        combine_max(a, np.zeros((2, 2), np.uint8))


def test_diff_codes_and_export_costs():
    stereo = np.array([[254, 254, 0, 253]], np.uint8)
    lidar = np.array([[254, 0, 254, 254]], np.uint8)
    d = diff_layers(stereo, lidar)
    assert d.tolist() == [[DIFF_BOTH, DIFF_STEREO_ONLY, DIFF_LIDAR_ONLY, DIFF_LIDAR_ONLY]]
    assert diff_to_costs(d).tolist() == [[0, 254, 0, 0]]
    assert diff_to_costs(d, DIFF_LIDAR_ONLY).tolist() == [[0, 0, 254, 254]]
    assert diff_layers(np.zeros((1, 2), np.uint8), np.zeros((1, 2), np.uint8)).max() == DIFF_NONE


def test_sensor_costmaps_build_all_layers():
    g = GridSpec(0.05, 80, 80, -2.0, -2.0)
    s = SensorCostmaps(g, rolling=True)
    p = ObstacleLayerParams(clearing=True)
    s.update_lidar(Observation(np.array([0.0, 0.0, 0.2]), np.array([[1.0, 0.0, 0.2]]), p))  # one
    s.update_stereo(
        [Observation(np.array([0.0, 0.0, 0.5]), np.array([[1.0, 0.0, 0.3], [0.0, 1.0, 0.3]]), p)]
    )
    infl = InflationParams.from_robot_radius(0.2)
    layers = s.layers(infl)
    assert np.count_nonzero(layers.lidar_obstacles == LETHAL_OBSTACLE) == 1
    assert np.count_nonzero(layers.diff == DIFF_BOTH) == 1
    assert np.count_nonzero(layers.diff == DIFF_STEREO_ONLY) == 1
    assert np.array_equal(layers.fused, inflate(layers.stereo_obstacles, 0.05, infl))
    assert np.array_equal(layers.layer("lidar"), inflate(layers.lidar_obstacles, 0.05, infl))
    with pytest.raises(ConfigError, match="costmap layer: expected one of lidar, stereo"):
        layers.layer("radar")
    s.recentre(0.52, 0.0)
    assert s.grid.origin_x == pytest.approx(-1.5) and s.stereo.grid == s.lidar.grid
    mx, my, _ = s.grid.world_to_map(1.0, 0.0)
    assert s.lidar.costs[my, mx] == LETHAL_OBSTACLE


def test_build_layers_fused_is_max_then_inflated():
    g = GridSpec(1.0, 12, 12)
    lidar = np.zeros(g.shape, np.uint8)
    stereo = np.full(g.shape, NO_INFORMATION, np.uint8)
    lidar[2, 2] = LETHAL_OBSTACLE
    stereo[8, 8] = LETHAL_OBSTACLE
    p = InflationParams(3.0, 1.0, 1.0)
    out = build_layers(g, lidar, stereo, p)
    assert out.fused[2, 2] == out.fused[8, 8] == LETHAL_OBSTACLE
    assert np.count_nonzero(out.fused == NO_INFORMATION) == 0  # lidar knows every cell
    assert np.array_equal(
        out.fused,
        inflate(np.maximum(lidar, np.where(stereo == 255, 0, stereo)).astype(np.uint8), 1.0, p),
    )
