"""nav2's inflation layer: exponential cost decay around lethal cells, on numpy/cv2 grids.

The cost of a cell at Euclidean distance ``d`` cells from the nearest source cell is nav2's
``InflationLayer::computeCost``::

    d == 0                       -> 254 LETHAL_OBSTACLE
    d * resolution <= inscribed  -> 253 INSCRIBED_INFLATED_OBSTACLE
    otherwise                    -> int(252 * exp(-csf * (d * resolution - inscribed)))

(``csf`` = ``cost_scaling_factor``)

applied to every cell with ``d <= ceil(inflation_radius / resolution)`` (nav2's
``cellDistance``: the reach is a whole number of cells, so a 0.55 m radius on a 0.04 m grid
reaches 14 cells = 0.56 m) and combined with the cell's own cost by ``max``. Source cells are
``LETHAL_OBSTACLE`` cells, plus ``NO_INFORMATION`` cells with ``inflate_around_unknown``.
A ``NO_INFORMATION`` cell in reach takes the inflation cost instead of staying unknown when
that cost is ``>= 253`` (or ``> 0`` with ``inflate_unknown``), as in nav2's ``updateCosts``;
so with ``inflate_around_unknown`` unknown cells themselves become lethal, exactly as in nav2.

Distances are exact Euclidean distances to the nearest source. nav2 finds its distances with a
4-neighbour wavefront in which each cell inherits its neighbour's obstacle; at ties that
occasionally hands a cell a farther obstacle than the nearest one (about one cell in 2000 in
random sparse maps at nav2's defaults), where nav2's cost is lower than its own formula
gives. Everywhere else the two agree cell for cell (``tests/pipeline/test_inflation.py`` runs a
line-by-line port of nav2's wavefront against this module).

Speed: the exact distance is only needed up to the reach ``R`` (the inflation radius in cells,
or less where the cost has already decayed to 0) and only in the sources' bounding box grown by
``R``. For ``R <= 15`` it is a truncated separable squared-distance transform in uint8, ``6 R``
saturating cv2 array operations, then one ``cv2.LUT`` (a 1000 x 1000 grid at nav2's default
radius takes a few milliseconds); larger reaches use cv2's exact (Felzenszwalb)
``distanceTransform``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from stereoviz.errors import ConfigError

FREE_SPACE = 0
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255

#: nav2 ``makeFootprintFromRadius`` approximates a round robot by this many vertices.
ROUND_FOOTPRINT_VERTICES = 16

#: nav2's default ``robot_radius`` (m) of ``Costmap2DROS``.
NAV2_DEFAULT_ROBOT_RADIUS = 0.1

#: Largest reach (cells) served by the uint8 separable transform; beyond it, cv2's EDT.
_MAX_UINT8_REACH = 15
#: Grids up to this many cells run the separable distance's row pass on the transpose.
_TRANSPOSE_MAX_CELLS = 512 * 512


def footprint_from_radius(radius: float) -> np.ndarray:
    """nav2's ``makeFootprintFromRadius``: (16, 2) float64 polygon (m, base frame)."""
    angles = np.arange(ROUND_FOOTPRINT_VERTICES) * 2.0 * math.pi / ROUND_FOOTPRINT_VERTICES
    return np.stack([np.cos(angles) * radius, np.sin(angles) * radius], axis=1)


def _distance_to_segment(x0: float, y0: float, x1: float, y1: float) -> float:
    # nav2 costmap_math distanceToLine from the origin (0, 0), step for step.
    a, b = -x0, -y0
    c, d = x1 - x0, y1 - y0
    dot = a * c + b * d
    len_sq = c * c + d * d
    param = dot / len_sq if len_sq != 0.0 else -1.0
    if param < 0:
        xx, yy = x0, y0
    elif param > 1:
        xx, yy = x1, y1
    else:
        xx, yy = x0 + param * c, y0 + param * d
    return math.hypot(xx, yy)


def footprint_radii(footprint: np.ndarray) -> tuple[float, float]:
    """(inscribed, circumscribed) radius (m) of a footprint polygon, as nav2 computes them.

    ``footprint``: (K, 2) or (K, 3) vertices (m, robot base frame, centre at the origin), K >= 3.
    nav2's ``calculateMinAndMaxDistances``: the inscribed radius is the smallest distance
    from the centre to any vertex or edge, the circumscribed radius the largest.
    """
    fp = np.asarray(footprint, dtype=np.float64)
    if fp.ndim != 2 or fp.shape[1] not in (2, 3) or fp.shape[0] < 3:
        raise ConfigError(f"footprint: expected (K >= 3, 2) vertices in metres, got {fp.shape}")
    if not np.isfinite(fp).all():
        raise ConfigError("footprint: expected finite vertices, got NaN or inf")
    lo, hi = math.inf, 0.0
    k = fp.shape[0]
    for i in range(k):
        x0, y0 = float(fp[i, 0]), float(fp[i, 1])
        x1, y1 = float(fp[(i + 1) % k, 0]), float(fp[(i + 1) % k, 1])
        vertex = math.hypot(x0, y0)
        edge = _distance_to_segment(x0, y0, x1, y1)
        lo = min(lo, vertex, edge)
        hi = max(hi, vertex, edge)
    return lo, hi


def inscribed_radius_from_footprint(footprint: np.ndarray) -> float:
    """Inscribed radius (m) nav2 derives from a footprint polygon (see :func:`footprint_radii`)."""
    return footprint_radii(footprint)[0]


def inscribed_radius_from_robot_radius(robot_radius: float) -> float:
    """Inscribed radius (m) nav2 uses for a round robot of ``robot_radius`` m.

    nav2 turns ``robot_radius`` into a 16-gon, so this is ``robot_radius * cos(pi / 16)``
    (0.981 r), not ``robot_radius`` itself.
    """
    if not robot_radius > 0:
        raise ConfigError(f"robot_radius: expected > 0 m, got {robot_radius}")
    return inscribed_radius_from_footprint(footprint_from_radius(robot_radius))


NAV2_DEFAULT_INSCRIBED_RADIUS = inscribed_radius_from_robot_radius(NAV2_DEFAULT_ROBOT_RADIUS)


@dataclass(frozen=True)
class InflationParams:
    """nav2 ``InflationLayer`` parameters (names and defaults as in nav2).

    ``inflation_radius`` (m): reach of the inflation; ``cost_scaling_factor`` (1/m): decay rate;
    ``inscribed_radius`` (m): robot's inscribed radius (nav2 takes it from the footprint;
    default: nav2's default round robot of radius 0.1 m, see
    :func:`inscribed_radius_from_robot_radius`); ``inflate_unknown``: let any positive
    inflation cost overwrite ``NO_INFORMATION``; ``inflate_around_unknown``: treat
    ``NO_INFORMATION`` cells as obstacles to inflate around.
    """

    inflation_radius: float = 0.55
    cost_scaling_factor: float = 10.0
    inscribed_radius: float = NAV2_DEFAULT_INSCRIBED_RADIUS
    inflate_unknown: bool = False
    inflate_around_unknown: bool = False

    def __post_init__(self) -> None:
        for name in ("inflation_radius", "cost_scaling_factor", "inscribed_radius"):
            v = getattr(self, name)
            ok = isinstance(v, numbers.Real) and not isinstance(v, bool)
            if not (ok and math.isfinite(float(v)) and float(v) >= 0):
                raise ConfigError(f"inflation {name}: expected a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))  # numpy scalars become plain floats
        for name in ("inflate_unknown", "inflate_around_unknown"):
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)):
                raise ConfigError(f"inflation {name}: expected true/false, got {v!r}")
            object.__setattr__(self, name, bool(v))

    @classmethod
    def from_robot_radius(cls, robot_radius: float, **kwargs: float | bool) -> InflationParams:
        """Parameters for a round robot (nav2 ``robot_radius``); other fields as keywords."""
        return cls(inscribed_radius=inscribed_radius_from_robot_radius(robot_radius), **kwargs)  # type: ignore[arg-type]

    @classmethod
    def from_footprint(cls, footprint: np.ndarray, **kwargs: float | bool) -> InflationParams:
        """Parameters for a polygon footprint (nav2 ``footprint``); other fields as keywords."""
        return cls(inscribed_radius=inscribed_radius_from_footprint(footprint), **kwargs)  # type: ignore[arg-type]

    def with_(self, **changes: float | bool) -> InflationParams:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


def cell_inflation_radius(inflation_radius: float, resolution: float) -> int:
    """nav2's ``cellDistance``: ``max(0, ceil(inflation_radius / resolution))`` cells."""
    if not (math.isfinite(resolution) and resolution > 0):
        raise ConfigError(f"resolution: expected a finite number > 0 m/cell, got {resolution!r}")
    return int(max(0.0, math.ceil(inflation_radius / resolution)))


def compute_cost(distance_cells: float, resolution: float, params: InflationParams) -> int:
    """nav2 ``InflationLayer::computeCost`` for a distance in cells (same float operations)."""
    if distance_cells == 0:
        return LETHAL_OBSTACLE
    if distance_cells * resolution <= params.inscribed_radius:
        return INSCRIBED_INFLATED_OBSTACLE
    euclidean = distance_cells * resolution
    factor = math.exp(-1.0 * params.cost_scaling_factor * (euclidean - params.inscribed_radius))
    return int((INSCRIBED_INFLATED_OBSTACLE - 1) * factor)


@lru_cache(maxsize=64)
def _cost_lut(resolution: float, params: InflationParams) -> np.ndarray:
    reach = cell_inflation_radius(params.inflation_radius, resolution)
    lut = np.zeros(reach * reach + 1, dtype=np.uint8)
    # nav2 caches computeCost(hypot(dx, dy)); squared distances that are no sum of two squares
    # never occur and stay 0.
    for dx in range(reach + 1):
        for dy in range(dx + 1):
            n = dx * dx + dy * dy
            if n <= reach * reach:
                lut[n] = compute_cost(math.hypot(dx, dy), resolution, params)
    lut.setflags(write=False)
    return lut


def compute_cost_lut(resolution: float, params: InflationParams | None = None) -> np.ndarray:
    """Inflation cost by squared cell distance: (R² + 1,) uint8, read-only.

    ``lut[dx² + dy²]`` is nav2's ``computeCost(hypot(dx, dy))`` for every offset within the reach
    ``R = cell_inflation_radius(...)``; cells farther than ``R`` are not inflated at all.
    """
    return _cost_lut(float(resolution), params or InflationParams())


def _compare(a: np.ndarray, value: int, op: int) -> np.ndarray:
    # cv2.compare against a scalar; its type stubs only admit arrays.
    return np.asarray(cv2.compare(a, value, op))  # type: ignore[call-overload]


def _check_costs(costs: np.ndarray) -> np.ndarray:
    c = np.asarray(costs)
    if c.ndim != 2 or c.dtype != np.uint8:
        raise ValueError(f"costs: expected a (H, W) uint8 costmap, got {c.shape} {c.dtype}")
    return np.ascontiguousarray(c)


def _truncated_sq_distance(blocked: np.ndarray, reach: int) -> np.ndarray:
    """Exact squared distance (cells) to the nearest source, saturated past ``reach``².

    ``blocked``: (H, W) uint8 (or uint16) with 0 at source cells and the dtype's maximum
    elsewhere. Squared distances up to ``reach²`` are exact; larger ones come back as some
    value above ``reach²``. Separable: a column pass (nearest source above or below within
    ``reach`` rows) then a row pass over the squared column distances. On grids up to
    ``_TRANSPOSE_MAX_CELLS`` the row pass runs on the transpose, so that both passes shift whole
    rows (contiguous blocks): 12-19 % faster from 200 x 200 to 500 x 500 than shifting columns,
    which is as fast again from ~700 x 700 up (the two transposes then cost what they save).
    """
    h, w = blocked.shape
    g = blocked.copy()
    t = np.empty_like(blocked)
    for k in range(1, min(reach, h - 1) + 1):
        cv2.max(blocked, k * k, dst=t)  # k² at sources, saturated elsewhere
        cv2.min(g[k:], t[:-k], dst=g[k:])
        cv2.min(g[:-k], t[k:], dst=g[:-k])
    if h * w > _TRANSPOSE_MAX_CELLS:
        n = g.copy()
        for k in range(1, min(reach, w - 1) + 1):
            cv2.add(g, k * k, dst=t)  # saturating: anything past reach² stays past it
            cv2.min(n[:, k:], t[:, :-k], dst=n[:, k:])
            cv2.min(n[:, :-k], t[:, k:], dst=n[:, :-k])
        return n
    gt = np.asarray(cv2.transpose(g))
    n = gt.copy()
    tt = np.empty_like(gt)
    for k in range(1, min(reach, w - 1) + 1):
        cv2.add(gt, k * k, dst=tt)
        cv2.min(n[k:], tt[:-k], dst=n[k:])
        cv2.min(n[:-k], tt[k:], dst=n[:-k])
    return np.asarray(cv2.transpose(n))


def effective_reach(resolution: float, params: InflationParams) -> int:
    """Farthest distance (whole cells) at which inflation still adds a non-zero cost.

    At most ``cell_inflation_radius``; less when the exponential has decayed below 1 before
    the radius (a zero cost changes nothing, in nav2 as here).
    """
    lut = compute_cost_lut(resolution, params)
    nz = np.flatnonzero(lut)
    if len(nz) == 0:
        return 0
    n_max = int(nz[-1])
    r = math.isqrt(n_max)
    return r if r * r == n_max else r + 1


def _costs_dense(blocked: np.ndarray, reach: int, lut: np.ndarray) -> np.ndarray:
    if reach <= _MAX_UINT8_REACH:
        n = _truncated_sq_distance(blocked, reach)
        lut256 = np.zeros(256, dtype=np.uint8)
        m = min(len(lut), reach * reach + 1)
        lut256[:m] = lut[:m]
        return cv2.LUT(n, lut256)
    d = cv2.distanceTransform(blocked, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    # cv2's precise transform is exact: d² is an integer up to float32 rounding, far below
    # 0.5 for every squared distance the LUT holds (reach < 1000 cells).
    n = cv2.min(cv2.multiply(d, d), float(reach * reach + 1))
    idx = cv2.add(n, 0.5).astype(np.int32)
    full = np.zeros(reach * reach + 2, dtype=np.uint8)
    m = min(len(lut), reach * reach + 1)
    full[:m] = lut[:m]
    return full.take(idx)


def inflation_costs(blocked: np.ndarray, resolution: float, params: InflationParams) -> np.ndarray:
    """Inflation cost of every cell from its nearest source alone: (H, W) uint8.

    ``blocked``: (H, W) uint8, 0 at source cells and 255 elsewhere. Cells out of reach get 0,
    which :func:`inflate` treats as "not reached" (nav2 leaves them untouched; a cost of 0
    changes nothing either). Only the sources' bounding box grown by the reach is computed.
    """
    h, w = blocked.shape
    reach = effective_reach(resolution, params)
    lut = compute_cost_lut(resolution, params)
    bx, by, bw, bh = cv2.boundingRect(cv2.bitwise_not(blocked))
    if bw == 0 or bh == 0:
        return np.zeros_like(blocked)
    x0, y0 = max(bx - reach, 0), max(by - reach, 0)
    x1, y1 = min(bx + bw + reach, w), min(by + bh + reach, h)
    if (x1 - x0) * (y1 - y0) >= 0.7 * h * w:
        return _costs_dense(blocked, reach, lut)
    # Every cell within reach of a source lies in this window, and every source too.
    cost = np.zeros_like(blocked)
    cost[y0:y1, x0:x1] = _costs_dense(np.ascontiguousarray(blocked[y0:y1, x0:x1]), reach, lut)
    return cost


def inflate(
    costs: np.ndarray, resolution: float, params: InflationParams | None = None
) -> np.ndarray:
    """Full re-inflation of a costmap, as nav2's ``InflationLayer::updateCosts`` over the grid.

    ``costs``: (H, W) uint8 nav2 costs, row 0 at the grid's origin y (``costs[my, mx]``);
    ``resolution``: m/cell. Returns a new (H, W) uint8 array; the input is not changed.
    """
    c = _check_costs(costs)
    p = params or InflationParams()
    out = c.copy()
    if cell_inflation_radius(p.inflation_radius, resolution) == 0 or c.size == 0:
        return out
    # 0 at sources, 255 elsewhere.
    if p.inflate_around_unknown:
        blocked = _compare(c, LETHAL_OBSTACLE, cv2.CMP_LT)
    else:
        blocked = _compare(c, LETHAL_OBSTACLE, cv2.CMP_NE)
    if cv2.countNonZero(blocked) == blocked.size:
        return out
    cost = inflation_costs(blocked, resolution, p)
    cv2.max(c, cost, dst=out)
    unknown = _compare(c, NO_INFORMATION, cv2.CMP_EQ)
    if cv2.countNonZero(unknown):
        # nav2: an unknown cell takes the inflation cost only above a threshold, else stays 255.
        if p.inflate_unknown:
            takes = _compare(cost, FREE_SPACE, cv2.CMP_GT)
        else:
            takes = _compare(cost, INSCRIBED_INFLATED_OBSTACLE, cv2.CMP_GE)
        np.copyto(out, cost, where=cv2.bitwise_and(unknown, takes).view(bool))
    return out
