"""nav2-compatible 2-D costmaps: grid geometry, obstacle layers, layer combination.

Use it without the rest of stereoviz::

    from stereoviz.pipeline.costmap import Costmap2D, GridSpec, ObstacleLayerParams
    from stereoviz.pipeline.costmap import update_obstacle_layer
    from stereoviz.pipeline.inflation import InflationParams, inflate

    grid = GridSpec.rolling(robot_x, robot_y, 6.0, 6.0, resolution=0.05)    # local costmap
    layer = Costmap2D(grid, track_unknown_space=True)
    params = ObstacleLayerParams(clearing=True, obstacle_max_range=2.5, raytrace_max_range=3.0)
    update_obstacle_layer(layer, sensor_origin_xyz, points_xyz, params)  # clear, then mark
    costs = inflate(layer.costs, grid.resolution, InflationParams.from_robot_radius(0.22))

Conventions (nav2's): ``costs[my, mx]`` is (height, width) uint8 with row 0 at ``origin_y``
(the lowest y; nav2's index ``my * width + mx``, ``OccupancyGrid.data`` order), so an image
of it must be flipped vertically. World coordinates are metres in ``grid.frame_id``.

Obstacle layer rules, from nav2's ``ObstacleLayer`` / ``ObservationBuffer``:

* points outside ``min_obstacle_height <= z <= max_obstacle_height`` are dropped (the buffer
  filter) and take part in neither clearing nor marking; non-finite points are dropped too;
* all clearing comes first: a Bresenham ray from the sensor origin's cell to each point's cell,
  end points clipped to the map edges, cut at ``ceil(raytrace_max_range / resolution)`` cells
  and started ``ceil(raytrace_min_range / resolution)`` cells out, sets cells FREE (end cell
  included; see :mod:`stereoviz.pipeline.raytrace`); a sensor origin off the map clears nothing;
* then marking: a point is LETHAL when ``obstacle_min_range² <= d² < obstacle_max_range²`` for
  its 3-D squared distance ``d²`` to the sensor origin and it lies on the map.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from stereoviz.errors import ConfigError, RecordingWarning
from stereoviz.pipeline.inflation import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    InflationParams,
    inflate,
)
from stereoviz.pipeline.raytrace import clip_ray_ends, convex_fill_cells, raytrace_offsets
from stereoviz.pipeline.scan import scan_to_points
from stereoviz.pipeline.transforms import transform_points
from stereoviz.types import LaserScan

__all__ = [
    "COST_TRANSLATION_TABLE",
    "DIFF_BOTH",
    "DIFF_LIDAR_ONLY",
    "DIFF_NONE",
    "DIFF_STEREO_ONLY",
    "FREE_SPACE",
    "INSCRIBED_INFLATED_OBSTACLE",
    "LAYER_NAMES",
    "LETHAL_OBSTACLE",
    "NO_INFORMATION",
    "Costmap2D",
    "CostmapLayers",
    "GridSpec",
    "Observation",
    "ObstacleLayerParams",
    "SensorCostmaps",
    "apply_observations",
    "build_layers",
    "clear_footprint",
    "combine_max",
    "diff_layers",
    "diff_to_costs",
    "occupancy_to_costs",
    "scan_observation",
    "to_occupancy_grid",
    "update_obstacle_layer",
]


# --------------------------------------------------------------------------------------------
# Grid geometry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a costmap: ``width`` x ``height`` cells of ``resolution`` m.

    ``origin_x, origin_y`` (m, ``frame_id``) is the outer corner of cell (0, 0), as nav2's
    ``Costmap2D`` origin and ``OccupancyGrid.info.origin``.
    """

    resolution: float
    width: int
    height: int
    origin_x: float = 0.0
    origin_y: float = 0.0
    frame_id: str = "odom"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ConfigError(f"grid resolution: expected > 0 m/cell, got {self.resolution!r}")
        if int(self.width) != self.width or int(self.height) != self.height:
            raise ConfigError(f"grid size: expected whole cells, got {self.width} x {self.height}")
        if self.width < 1 or self.height < 1:
            raise ConfigError(
                f"grid size: expected >= 1 x 1 cells, got {self.width} x {self.height}"
            )
        if not (math.isfinite(self.origin_x) and math.isfinite(self.origin_y)):
            raise ConfigError(
                f"grid origin: expected finite, got ({self.origin_x}, {self.origin_y})"
            )
        # Plain Python numbers, whatever came in (numpy scalars from arrays, ints for floats).
        for name, kind in (("resolution", float), ("width", int), ("height", int)):
            object.__setattr__(self, name, kind(getattr(self, name)))
        object.__setattr__(self, "origin_x", float(self.origin_x))
        object.__setattr__(self, "origin_y", float(self.origin_y))

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width): the shape of the cost array."""
        return (int(self.height), int(self.width))

    @property
    def size_x_m(self) -> float:
        """Full x extent (m)."""
        return self.width * self.resolution

    @property
    def size_y_m(self) -> float:
        """Full y extent (m)."""
        return self.height * self.resolution

    def cell_distance(self, world_dist: float) -> int:
        """nav2's ``cellDistance``: ``max(0, ceil(world_dist / resolution))``."""
        return int(max(0.0, math.ceil(world_dist / self.resolution)))

    def world_to_map(
        self, wx: np.ndarray | float, wy: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """nav2's ``worldToMap``: (mx, my) int64 cells and a bool ``valid`` mask.

        ``mx = int((wx - origin_x) / resolution)`` (truncation); a point is valid when it is
        not below the origin and its cell lies on the grid. Invalid entries hold 0.
        """
        fx = (np.asarray(wx, dtype=np.float64) - self.origin_x) / self.resolution
        fy = (np.asarray(wy, dtype=np.float64) - self.origin_y) / self.resolution
        # NaN fails every comparison (no warning for comparisons), so it is invalid too.
        valid = (
            (np.asarray(wx) >= self.origin_x)
            & (np.asarray(wy) >= self.origin_y)
            & (fx < self.width)
            & (fy < self.height)
        )
        mx = np.where(valid, fx, 0.0).astype(np.int64)
        my = np.where(valid, fy, 0.0).astype(np.int64)
        return mx, my, valid

    def map_to_world(
        self, mx: np.ndarray | int, my: np.ndarray | int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres (m): ``origin + (m + 0.5) * resolution`` (nav2 ``mapToWorld``)."""
        wx = self.origin_x + (np.asarray(mx, dtype=np.float64) + 0.5) * self.resolution
        wy = self.origin_y + (np.asarray(my, dtype=np.float64) + 0.5) * self.resolution
        return wx, wy

    def aligned_origin(
        self, new_origin_x: float, new_origin_y: float
    ) -> tuple[float, float, int, int]:
        """nav2 ``updateOrigin``'s grid-aligned origin: (origin_x, origin_y, shift_x, shift_y).

        The shift in cells truncates toward zero, so the grid stays aligned with the old one.
        """
        cell_ox = int((new_origin_x - self.origin_x) / self.resolution)
        cell_oy = int((new_origin_y - self.origin_y) / self.resolution)
        return (
            self.origin_x + cell_ox * self.resolution,
            self.origin_y + cell_oy * self.resolution,
            cell_ox,
            cell_oy,
        )

    def recentred(self, robot_x: float, robot_y: float) -> GridSpec:
        """Rolling-window grid around the robot, as nav2 moves it each update.

        nav2 asks for ``robot - getSizeInMeters() / 2`` (``cells * resolution`` in current nav2;
        releases before 2023 used ``(cells - 0.5) * resolution``) and snaps that to the current
        grid (:meth:`aligned_origin`).
        """
        want_x = robot_x - self.size_x_m / 2
        want_y = robot_y - self.size_y_m / 2
        ox, oy, _, _ = self.aligned_origin(want_x, want_y)
        return GridSpec(self.resolution, self.width, self.height, ox, oy, self.frame_id)

    @classmethod
    def rolling(
        cls,
        robot_x: float,
        robot_y: float,
        width_m: float,
        height_m: float,
        resolution: float = 0.05,
        frame_id: str = "odom",
    ) -> GridSpec:
        """A nav2 rolling-window costmap of ``width_m`` x ``height_m`` around the robot.

        Cells are ``int(width_m / resolution)`` (nav2 truncates); the origin is snapped to the
        resolution lattice through 0, as nav2's first ``updateOrigin`` from origin (0, 0).
        """
        w, h = int(width_m / resolution), int(height_m / resolution)
        return cls(resolution, w, h, 0.0, 0.0, frame_id).recentred(robot_x, robot_y)

    @classmethod
    def covering(
        cls,
        x_min: float,
        y_min: float,
        x_max: float,
        y_max: float,
        resolution: float = 0.05,
        *,
        padding: float = 1.0,
        frame_id: str = "odom",
    ) -> GridSpec:
        """A fixed (global) grid covering a box (m) plus ``padding`` on every side.

        The origin is snapped down to a multiple of ``resolution``, so grids covering
        different parts of one recording share a lattice.
        """
        if not (x_max >= x_min and y_max >= y_min):
            raise ConfigError(
                f"grid bounds: expected x_min <= x_max and y_min <= y_max, got "
                f"x [{x_min}, {x_max}], y [{y_min}, {y_max}]"
            )
        ox = math.floor((x_min - padding) / resolution) * resolution
        oy = math.floor((y_min - padding) / resolution) * resolution
        w = max(1, math.ceil((x_max + padding - ox) / resolution))
        h = max(1, math.ceil((y_max + padding - oy) / resolution))
        return cls(resolution, w, h, ox, oy, frame_id)


class Costmap2D:
    """A mutable costmap, as nav2's ``Costmap2D``: a :class:`GridSpec` and its cost array.

    ``costs``: (height, width) uint8, row 0 at ``origin_y``. ``track_unknown_space`` makes the
    default value NO_INFORMATION (255) instead of FREE_SPACE (0), as nav2's obstacle layer.
    """

    def __init__(
        self,
        grid: GridSpec,
        *,
        track_unknown_space: bool = False,
        costs: np.ndarray | None = None,
    ) -> None:
        self.grid = grid
        self.track_unknown_space = bool(track_unknown_space)
        self.default_value = NO_INFORMATION if track_unknown_space else FREE_SPACE
        if costs is None:
            self.costs = np.full(grid.shape, self.default_value, dtype=np.uint8)
        else:
            c = np.asarray(costs)
            if c.shape != grid.shape or c.dtype != np.uint8:
                raise ValueError(f"costs: expected {grid.shape} uint8, got {c.shape} {c.dtype}")
            self.costs = np.array(c, dtype=np.uint8, copy=True)

    def copy(self) -> Costmap2D:
        return Costmap2D(self.grid, track_unknown_space=self.track_unknown_space, costs=self.costs)

    def reset(self) -> None:
        """Every cell back to the default value."""
        self.costs.fill(self.default_value)

    def update_origin(self, new_origin_x: float, new_origin_y: float) -> None:
        """nav2 ``Costmap2D::updateOrigin``: move the grid, keeping the overlapping cells.

        The new origin is snapped to the grid (:meth:`GridSpec.aligned_origin`); cells that come
        into view get the default value.
        """
        ox, oy, sx, sy = self.grid.aligned_origin(new_origin_x, new_origin_y)
        h, w = self.grid.shape
        old = self.costs
        new = np.full((h, w), self.default_value, dtype=np.uint8)
        # Old cell (x, y) becomes new cell (x - sx, y - sy).
        x0, x1 = max(sx, 0), min(sx + w, w)
        y0, y1 = max(sy, 0), min(sy + h, h)
        if x1 > x0 and y1 > y0:
            new[y0 - sy : y1 - sy, x0 - sx : x1 - sx] = old[y0:y1, x0:x1]
        self.costs = new
        g = self.grid
        self.grid = GridSpec(g.resolution, g.width, g.height, ox, oy, g.frame_id)

    def recentre(self, robot_x: float, robot_y: float) -> None:
        """Rolling window: move the grid to keep the robot in the middle (nav2 ``updateBounds``)."""
        g = self.grid
        self.update_origin(robot_x - g.size_x_m / 2, robot_y - g.size_y_m / 2)


# --------------------------------------------------------------------------------------------
# Obstacle layer
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObstacleLayerParams:
    """One observation source of a nav2 obstacle layer (nav2 parameter names).

    Heights (m, grid frame z) bound the points used at all; ranges (m) are distances from the
    sensor origin. Defaults are nav2's declared defaults: note ``clearing`` is False there
    too (nav2_bringup's ``nav2_params.yaml`` turns it on for its scan source).
    ``inf_is_valid`` applies to LaserScan sources (see :func:`scan_observation`).
    """

    min_obstacle_height: float = 0.0
    max_obstacle_height: float = 2.0
    obstacle_min_range: float = 0.0
    obstacle_max_range: float = 2.5
    raytrace_min_range: float = 0.0
    raytrace_max_range: float = 3.0
    inf_is_valid: bool = False
    marking: bool = True
    clearing: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ("bool", bool):
                if not isinstance(v, (bool, np.bool_)):
                    raise ConfigError(f"obstacle layer {f.name}: expected true/false, got {v!r}")
                object.__setattr__(self, f.name, bool(v))
            else:
                if isinstance(v, bool) or not isinstance(v, numbers.Real) or math.isnan(float(v)):
                    raise ConfigError(f"obstacle layer {f.name}: expected a number, got {v!r}")
                object.__setattr__(self, f.name, float(v))
        for name in ("obstacle_min_range", "obstacle_max_range", "raytrace_min_range"):
            if getattr(self, name) < 0:
                raise ConfigError(
                    f"obstacle layer {name}: expected >= 0 m, got {getattr(self, name)}"
                )

    @classmethod
    def from_nav2(cls, source: Mapping[str, Any]) -> ObstacleLayerParams:
        """From one source's block of a nav2 params YAML (e.g. ``obstacle_layer.scan``).

        Unknown keys (``topic``, ``data_type``, ``expected_update_rate`` …) are ignored.
        """
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in source.items() if k in names})


class Observation(NamedTuple):
    """One sensor reading for an obstacle layer.

    ``origin``: (3,) float64 sensor origin (m, grid frame); ``points``: (N, 3) float (m, grid
    frame); ``params``: the source's :class:`ObstacleLayerParams`.
    """

    origin: np.ndarray
    points: np.ndarray
    params: ObstacleLayerParams


def _gated_points(obs: Observation) -> np.ndarray:
    p = np.asarray(obs.points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points: expected (N, 3) metres, got {p.shape}")
    x, y, z = p.T
    # Column by column: numpy's row-wise ``all(axis=1)`` over 3 values is several times slower.
    keep = (z >= obs.params.min_obstacle_height) & (z <= obs.params.max_obstacle_height)
    keep &= np.isfinite(z) & np.isfinite(x) & np.isfinite(y)
    return p if keep.all() else p[keep]


def _origin(obs: Observation) -> np.ndarray:
    o = np.asarray(obs.origin, dtype=np.float64).reshape(-1)
    if o.shape != (3,) or not np.isfinite(o).all():
        raise ValueError(f"origin: expected a finite (3,) sensor position, got {obs.origin!r}")
    return o


def _ray_ends(
    costmap: Costmap2D, origin: np.ndarray, pts: np.ndarray
) -> tuple[int, int, np.ndarray, np.ndarray] | None:
    """Sensor cell and the (N,) end cells of its rays, as ``raytraceFreespace`` computes them
    (end points clipped onto the map); None when the origin is off the map (warned)."""
    g = costmap.grid
    x0, y0, ok = g.world_to_map(origin[0], origin[1])
    if not bool(ok):
        warnings.warn(
            f"costmap: sensor origin ({origin[0]:.2f}, {origin[1]:.2f}) is off the map "
            f"({g.origin_x:.2f}, {g.origin_y:.2f}) to ({g.origin_x + g.size_x_m:.2f}, "
            f"{g.origin_y + g.size_y_m:.2f}); no ray tracing for this observation",
            RecordingWarning,
            stacklevel=4,
        )
        return None
    wx, wy = clip_ray_ends(
        float(origin[0]),
        float(origin[1]),
        pts[:, 0],
        pts[:, 1],
        g.origin_x,
        g.origin_y,
        g.origin_x + g.width * g.resolution,
        g.origin_y + g.height * g.resolution,
    )
    x1, y1, valid = g.world_to_map(wx, wy)
    return int(x0), int(y0), x1[valid], y1[valid]


def _distinct_cells(cells: np.ndarray, n_cells: int) -> np.ndarray:
    """The distinct values of ``cells`` (flat indices < ``n_cells``), ascending, as ``np.unique``.

    A cloud of thousands of points on a grid of ~10^5 cells: a mark-and-collect over the grid
    is several times cheaper than sorting or hashing the points; a grid much larger than the
    cloud would make the collect cost more than the sort, so those go to ``np.unique``.
    """
    if n_cells > 32 * len(cells) + 4096:
        return np.unique(cells)
    seen = np.zeros(n_cells, dtype=np.bool_)
    seen[cells] = True
    return np.flatnonzero(seen)


def _raytrace_freespace(
    costmap: Costmap2D, origin: np.ndarray, pts: np.ndarray, p: ObstacleLayerParams
) -> None:
    ends = _ray_ends(costmap, origin, pts)
    if ends is None or len(ends[2]) == 0:
        return
    x0, y0, x1, y1 = ends
    g = costmap.grid
    # A ray depends only on its start and end cells, so one ray per distinct end cell clears
    # exactly nav2's cells: a dense cloud (the stereo cylinders: ~9,000 points in ~200
    # cells) or close LiDAR returns cost one ray per cell.
    cells = _distinct_cells(y1 * g.width + x1, g.width * g.height)
    offsets = raytrace_offsets(
        x0,
        y0,
        cells % g.width,
        cells // g.width,
        g.width,
        max_length=g.cell_distance(p.raytrace_max_range),
        min_length=g.cell_distance(p.raytrace_min_range),
    )
    costmap.costs.reshape(-1)[offsets] = FREE_SPACE


def _mark(costmap: Costmap2D, origin: np.ndarray, pts: np.ndarray, p: ObstacleLayerParams) -> None:
    if len(pts) == 0:
        return
    # The same sum, in the same order, as ``np.sum(np.square(pts - origin), axis=1)``.
    dx, dy, dz = pts[:, 0] - origin[0], pts[:, 1] - origin[1], pts[:, 2] - origin[2]
    d2 = dx * dx + dy * dy + dz * dz
    keep = (d2 < p.obstacle_max_range * p.obstacle_max_range) & (
        d2 >= p.obstacle_min_range * p.obstacle_min_range
    )
    mx, my, valid = costmap.grid.world_to_map(pts[keep, 0], pts[keep, 1])
    costmap.costs[my[valid], mx[valid]] = LETHAL_OBSTACLE


def apply_observations(
    costmap: Costmap2D, observations: Iterable[Observation] | Observation
) -> None:
    """One nav2 obstacle-layer update with several observations, in place.

    Every clearing observation is ray traced first, then every marking observation is
    marked, so an obstacle seen by one source is not cleared by another source's rays.
    """
    if isinstance(observations, Observation):
        observations = [observations]
    obs = [(o, origin, _gated_points(o)) for o in observations for origin in (_origin(o),)]
    for o, origin, pts in obs:
        if o.params.clearing:
            _raytrace_freespace(costmap, origin, pts, o.params)
    for o, origin, pts in obs:
        if o.params.marking:
            _mark(costmap, origin, pts, o.params)


def update_obstacle_layer(
    costmap: Costmap2D,
    origin_xyz: np.ndarray | Sequence[float],
    points: np.ndarray,
    params: ObstacleLayerParams,
) -> None:
    """Clear then mark one observation into ``costmap`` in place (nav2 rules, module doc).

    ``origin_xyz``: (3,) sensor origin (m, grid frame); ``points``: (N, 3) (m, grid frame).
    """
    apply_observations(
        costmap, [Observation(np.asarray(origin_xyz, dtype=np.float64), points, params)]
    )


def scan_observation(
    scan: LaserScan, sensor_to_grid: np.ndarray, params: ObstacleLayerParams
) -> Observation:
    """A LaserScan as an :class:`Observation` in the grid frame.

    ``sensor_to_grid``: (4, 4) float64 transform of ``scan.frame_id`` into the grid frame at
    the scan stamp. Rays are projected as laser_geometry does (``range_min <= r < range_max``)
    after nav2's ``inf_is_valid`` rewrite of ``+inf`` to ``range_max - 1e-4`` when enabled.
    """
    t = np.asarray(sensor_to_grid, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"sensor_to_grid: expected a (4, 4) transform, got {t.shape}")
    pts = scan_to_points(scan, inf_is_valid=params.inf_is_valid)
    return Observation(t[:3, 3].copy(), transform_points(t, pts), params)


def clear_footprint(
    costmap: Costmap2D, footprint: np.ndarray, robot_x: float, robot_y: float, robot_yaw: float
) -> bool:
    """nav2 ``footprint_clearing_enabled``: set the robot's footprint cells FREE, in place.

    ``footprint``: (K, 2) polygon (m, robot base frame); the pose is in the grid frame. Like
    nav2, nothing is cleared (returns False) when a vertex lies off the map.
    """
    fp = np.asarray(footprint, dtype=np.float64)[:, :2]
    c, s = math.cos(robot_yaw), math.sin(robot_yaw)
    world = np.stack(
        [robot_x + fp[:, 0] * c - fp[:, 1] * s, robot_y + fp[:, 0] * s + fp[:, 1] * c], axis=1
    )
    mx, my, valid = costmap.grid.world_to_map(world[:, 0], world[:, 1])
    if len(world) < 3 or not valid.all():
        return False
    cx, cy = convex_fill_cells(mx, my)
    costmap.costs[cy, cx] = FREE_SPACE
    return True


# --------------------------------------------------------------------------------------------
# Translation tables
# --------------------------------------------------------------------------------------------


def _translation_table() -> np.ndarray:
    t = np.empty(256, dtype=np.int8)
    t[0] = 0
    i = np.arange(1, 253)
    t[1:253] = 1 + (97 * (i - 1)) // 251  # 1..252 -> 1..98
    t[INSCRIBED_INFLATED_OBSTACLE] = 99
    t[LETHAL_OBSTACLE] = 100
    t[NO_INFORMATION] = -1
    t.setflags(write=False)
    return t


#: nav2 ``Costmap2DPublisher``'s cost → ``OccupancyGrid`` value table, (256,) int8.
COST_TRANSLATION_TABLE = _translation_table()


def to_occupancy_grid(costs: np.ndarray) -> np.ndarray:
    """nav2 costs (uint8) → ``OccupancyGrid`` values (int8), as nav2 publishes a costmap.

    0 → 0, 1…252 → 1 + 97 (c − 1) // 251 (1…98), 253 → 99, 254 → 100, 255 → −1; so Foxglove's
    and RViz's costmap colour modes show it as they show nav2's own costmaps. Same shape.
    """
    c = np.asarray(costs)
    if c.dtype != np.uint8:
        raise ValueError(f"costs: expected uint8 nav2 costs, got {c.dtype}")
    return COST_TRANSLATION_TABLE[c]


def occupancy_to_costs(
    occupancy: np.ndarray,
    *,
    track_unknown_space: bool = False,
    lethal_threshold: int = 100,
    unknown_cost_value: int = -1,
    trinary_costmap: bool = True,
) -> np.ndarray:
    """``OccupancyGrid`` values (int8) → nav2 costs (uint8), as nav2's ``StaticLayer`` reads a map.

    Unknown (``unknown_cost_value``) → NO_INFORMATION when tracking unknown space, else FREE;
    ``>= lethal_threshold`` → LETHAL; otherwise FREE in a trinary costmap, else
    ``int(value / lethal_threshold * 254)``. Values are compared as unsigned bytes, as nav2 does.
    """
    occ = np.asarray(occupancy)
    if occ.dtype not in (np.int8, np.uint8):
        raise ValueError(f"occupancy: expected int8 OccupancyGrid data, got {occ.dtype}")
    unknown = unknown_cost_value & 0xFF
    lut = np.empty(256, dtype=np.uint8)
    for v in range(256):
        if v == unknown:
            lut[v] = NO_INFORMATION if track_unknown_space else FREE_SPACE
        elif v >= lethal_threshold:
            lut[v] = LETHAL_OBSTACLE
        elif trinary_costmap:
            lut[v] = FREE_SPACE
        else:
            lut[v] = int(v / lethal_threshold * LETHAL_OBSTACLE)
    return lut[occ.view(np.uint8)]


# --------------------------------------------------------------------------------------------
# Layer combination: lidar, stereo, fused, diff
# --------------------------------------------------------------------------------------------

#: Codes of a diff layer: which source sees a lethal cell.
DIFF_NONE, DIFF_STEREO_ONLY, DIFF_LIDAR_ONLY, DIFF_BOTH = 0, 1, 2, 3

#: The layers :class:`CostmapLayers` holds, in display order.
LAYER_NAMES = ("lidar", "stereo", "fused", "diff")


def combine_max(*layers: np.ndarray) -> np.ndarray:
    """Combine layers as nav2's ``updateWithMax`` onto a master that starts unknown.

    A layer's NO_INFORMATION never overwrites; any known value overwrites an unknown master
    cell; otherwise the larger cost wins. Cells unknown in every layer stay NO_INFORMATION.
    """
    if not layers:
        raise ValueError("combine_max: expected at least one layer")
    out = np.full(np.asarray(layers[0]).shape, NO_INFORMATION, dtype=np.uint8)
    for layer in layers:
        a = np.asarray(layer)
        if a.shape != out.shape or a.dtype != np.uint8:
            raise ValueError(f"layer: expected {out.shape} uint8, got {a.shape} {a.dtype}")
        known = a != NO_INFORMATION
        take = known & ((out == NO_INFORMATION) | (out < a))
        out[take] = a[take]
    return out


def diff_layers(stereo: np.ndarray, lidar: np.ndarray) -> np.ndarray:
    """Which source marks each cell lethal: (H, W) uint8 of ``DIFF_*`` codes.

    The paper's Fig. 4 comparison: ``DIFF_STEREO_ONLY`` where stereo is lethal and LiDAR is
    not, ``DIFF_LIDAR_ONLY`` for the reverse, ``DIFF_BOTH`` where both are.
    """
    s = np.asarray(stereo) == LETHAL_OBSTACLE
    li = np.asarray(lidar) == LETHAL_OBSTACLE
    if s.shape != li.shape:
        raise ValueError(f"diff_layers: stereo {s.shape} and lidar {li.shape} differ in shape")
    return (s.astype(np.uint8) * DIFF_STEREO_ONLY) | (li.astype(np.uint8) * DIFF_LIDAR_ONLY)


def diff_to_costs(diff: np.ndarray, which: int = DIFF_STEREO_ONLY) -> np.ndarray:
    """A diff layer as nav2 costs for export: LETHAL where the code is ``which``, else FREE."""
    return np.where(np.asarray(diff) == which, LETHAL_OBSTACLE, FREE_SPACE).astype(np.uint8)


@dataclass(frozen=True)
class CostmapLayers:
    """The comparison layers at one instant, all on ``grid``: (H, W) uint8 each.

    ``lidar``/``stereo``: each source's obstacle layer inflated; ``fused``: the two obstacle
    layers combined (:func:`combine_max`) and then inflated; ``diff``: ``DIFF_*`` codes of the
    un-inflated layers; ``lidar_obstacles``/``stereo_obstacles``: the un-inflated layers.
    """

    grid: GridSpec
    lidar: np.ndarray
    stereo: np.ndarray
    fused: np.ndarray
    diff: np.ndarray
    lidar_obstacles: np.ndarray
    stereo_obstacles: np.ndarray

    def layer(self, name: str) -> np.ndarray:
        """A layer by name (one of :data:`LAYER_NAMES` or the ``*_obstacles`` layers)."""
        if name not in LAYER_NAMES + ("lidar_obstacles", "stereo_obstacles"):
            raise ConfigError(
                f"costmap layer: expected one of {', '.join(LAYER_NAMES)}, got {name!r}"
            )
        return getattr(self, name)


def build_layers(
    grid: GridSpec,
    lidar_obstacles: np.ndarray,
    stereo_obstacles: np.ndarray,
    inflation: InflationParams | None = None,
) -> CostmapLayers:
    """Inflate and compare two obstacle layers of the same grid."""
    p = inflation or InflationParams()
    lidar_o = np.asarray(lidar_obstacles, dtype=np.uint8)
    stereo_o = np.asarray(stereo_obstacles, dtype=np.uint8)
    return CostmapLayers(
        grid=grid,
        lidar=inflate(lidar_o, grid.resolution, p),
        stereo=inflate(stereo_o, grid.resolution, p),
        fused=inflate(combine_max(lidar_o, stereo_o), grid.resolution, p),
        diff=diff_layers(stereo_o, lidar_o),
        lidar_obstacles=lidar_o.copy(),
        stereo_obstacles=stereo_o.copy(),
    )


class SensorCostmaps:
    """A LiDAR and a stereo obstacle layer sharing one grid, updated over a recording.

    ``rolling``: recentre both on the robot before each update (nav2 ``rolling_window``);
    otherwise the grid is fixed (a global costmap, e.g. :meth:`GridSpec.covering`).
    """

    def __init__(
        self, grid: GridSpec, *, rolling: bool = False, track_unknown_space: bool = False
    ) -> None:
        self.rolling = rolling
        self.lidar = Costmap2D(grid, track_unknown_space=track_unknown_space)
        self.stereo = Costmap2D(grid, track_unknown_space=track_unknown_space)

    @property
    def grid(self) -> GridSpec:
        return self.lidar.grid

    def recentre(self, robot_x: float, robot_y: float) -> None:
        """Move both layers with the robot (no-op for a fixed grid)."""
        if self.rolling:
            self.lidar.recentre(robot_x, robot_y)
            self.stereo.recentre(robot_x, robot_y)

    def update_lidar(self, observations: Iterable[Observation] | Observation) -> None:
        """One obstacle-layer update of the LiDAR layer (:func:`apply_observations`)."""
        apply_observations(self.lidar, observations)

    def update_stereo(self, observations: Iterable[Observation] | Observation) -> None:
        """One obstacle-layer update of the stereo layer (cylinder clouds as observations)."""
        apply_observations(self.stereo, observations)

    def layers(self, inflation: InflationParams | None = None) -> CostmapLayers:
        """The four comparison layers now (copies; later updates do not change them)."""
        return build_layers(self.grid, self.lidar.costs, self.stereo.costs, inflation)
