"""Randomly generated worlds for training data (domain randomisation).

Each world is a random room (size, floor/wall/ceiling materials and colours, lights, furniture
along the walls) with objects placed mostly inside the field of view of a given camera pose, so
the views rendered from around that pose contain many labelled objects. Everything is drawn from
the ``numpy.random.Generator`` passed in: the same generator state gives the same world. The
shipped worlds (and the held-out evaluation worlds) are never used here.

``variety`` selects the generator's version; a version's worlds never change, so a dataset's
seed and variety reproduce it:

* 1: the worlds above (the detector datasets of phases 1-12; the calibration table).
* 2: wider randomisation: each floor material draws its colour from several realistic palettes
  (grey, beige, terracotta and dark tiles; pale, mid and dark wood; grey, blue, green and red
  carpet), a quarter of floors and walls any colour; 0-2 pieces of furniture stand free in the
  room (objects are placed around them, and they hide some); 8-18 objects, the classes the
  detector finds hardest (the small solids, boxes and glass panes) drawn 2x as often as the
  plumes and signs.
* 3: variety 2, wider again where the detector still misses (the small solids, clutter, objects
  cut by the image border): 10-22 objects, placed over a 1.5 rad field of view (more of them
  straddle the image edge, as the camera sees about 1.2 rad), sizes jittered ±20 % instead of
  ±10 %, floor tiles from 0.3 m, tiled walls half the time tiled finely (0.2-0.6 m), and a wider
  ambient light range (0.15-0.65).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereoviz.sim.catalog import CLASS_NAMES, CLASSES
from stereoviz.sim.worlds import World, parse_world

#: Each floor material's colour palettes (lo, hi): variety 1 uses the first, variety 2 picks one
#: per world.
_FLOOR_PALETTES = {
    "wood": (
        ((0.35, 0.22, 0.12), (0.75, 0.58, 0.4)),
        ((0.7, 0.6, 0.45), (0.9, 0.8, 0.65)),
        ((0.15, 0.09, 0.05), (0.35, 0.22, 0.14)),
    ),
    "tiles": (
        ((0.45, 0.45, 0.45), (0.95, 0.93, 0.88)),
        ((0.7, 0.63, 0.5), (0.92, 0.86, 0.74)),
        ((0.45, 0.22, 0.14), (0.75, 0.45, 0.32)),
        ((0.1, 0.1, 0.11), (0.35, 0.35, 0.37)),
    ),
    "concrete": (
        ((0.45, 0.45, 0.45), (0.75, 0.74, 0.72)),
        ((0.25, 0.25, 0.26), (0.45, 0.45, 0.45)),
    ),
    "carpet": (
        ((0.15, 0.15, 0.2), (0.6, 0.55, 0.5)),
        ((0.1, 0.15, 0.35), (0.3, 0.4, 0.6)),
        ((0.12, 0.3, 0.15), (0.3, 0.5, 0.32)),
        ((0.35, 0.08, 0.08), (0.6, 0.2, 0.18)),
    ),
}
_FLOORS = {material: palettes[0] for material, palettes in _FLOOR_PALETTES.items()}
#: variety 2: how often each class is drawn, relative to the others.
_CLASS_WEIGHTS = {"smoke": 0.5, "steam": 0.5, "fire": 0.5, "sign": 0.5}
_WALLS = {
    "paint": ((0.55, 0.55, 0.55), (0.97, 0.96, 0.93)),
    "concrete": ((0.5, 0.5, 0.5), (0.8, 0.8, 0.78)),
    "tiles": ((0.6, 0.6, 0.6), (0.95, 0.95, 0.95)),
}


#: The generator versions :func:`random_world` knows (module docstring).
VARIETIES = (1, 2, 3)


@dataclass(frozen=True)
class View:
    """A camera placement on the robot: base_link at ``(x, y)`` with ``yaw``, world frame."""

    x: float
    y: float
    yaw: float


def _colour(rng: np.random.Generator, lo, hi, wild: float = 0.15) -> list[float]:
    """A colour between ``lo`` and ``hi`` (one blend factor plus a little hue), or, with
    probability ``wild``, any colour: randomisation beyond the realistic."""
    if rng.random() < wild:
        return [round(float(a), 3) for a in rng.uniform(0.1, 0.95, 3)]
    f = rng.random()
    c = np.asarray(lo) + (np.asarray(hi) - np.asarray(lo)) * f
    c = np.clip(c * (1 + rng.uniform(-0.08, 0.08, 3)), 0.02, 0.98)
    return [round(float(a), 3) for a in c]


def random_world(
    rng: np.random.Generator,
    view: View | None = None,
    *,
    n_objects: tuple[int, int] = (6, 14),
    classes=CLASS_NAMES,
    depth_range: tuple[float, float] = (0.7, 8.0),
    hfov_rad: float = 1.2,
    room_size: tuple[float, float] | None = None,
    name: str = "procedural",
    variety: int = 1,
) -> tuple[World, View]:
    """A random room and a camera view into it (drawn when ``view`` is None).

    About 80 % of the objects stand in the view's horizontal field of view (``hfov_rad``) at
    ``depth_range`` metres; the rest anywhere. ``room_size`` (x, y) metres fixes the room's
    size (centred on the origin). ``variety``: the generator version (module docstring; 2
    also widens ``n_objects`` to at least 8-18, 3 to 10-22 and ``hfov_rad`` to at least 1.5).
    Returns the world and the view.
    """
    if variety not in VARIETIES:
        raise ValueError(f"variety: expected one of {VARIETIES}; found {variety!r}")
    sx, sy = float(rng.uniform(5.0, 12.0)), float(rng.uniform(4.0, 9.0))
    if room_size is not None:
        sx, sy = float(room_size[0]), float(room_size[1])
    height = float(rng.uniform(2.4, 3.2))
    half = np.array([sx / 2, sy / 2])
    if view is None:
        x, y = rng.uniform(-half + 0.6, half - 0.6)
        view = View(float(x), float(y), float(rng.uniform(-np.pi, np.pi)))
    floor_mat = str(rng.choice(list(_FLOORS)))
    wall_p = [0.5, 0.25, 0.25] if variety >= 3 else [0.7, 0.2, 0.1]
    wall_mat = str(rng.choice(list(_WALLS), p=wall_p))
    wild, floor_range = 0.15, _FLOORS[floor_mat]
    if variety >= 2:
        palettes = _FLOOR_PALETTES[floor_mat]
        wild, floor_range = 0.25, palettes[int(rng.integers(len(palettes)))]
    data: dict = {
        "format": "stereoviz-world/1",
        "name": name,
        "seed": int(rng.integers(1 << 31)),
        "room": {"size": [sx, sy], "height": height},
        "floor": {
            "material": floor_mat,
            "color": _colour(rng, *floor_range, wild),
            "tile_m": float(rng.uniform(0.3 if variety >= 3 else 0.6, 2.4)),
        },
        "wall_material": {
            "material": wall_mat,
            "color": _colour(rng, *_WALLS[wall_mat], wild),
        },
        "ceiling": (
            {"material": "paint", "color": _colour(rng, (0.8,) * 3, (0.97,) * 3, 0.0)}
            if rng.random() < 0.85
            else None
        ),
        "lighting": _lighting(rng, half, height, (0.15, 0.65) if variety >= 3 else (0.2, 0.55)),
        "furniture": _furniture(rng, half),
        "objects": [],
        "path": {
            "waypoints": [
                [view.x, view.y],
                [view.x + 0.5 * np.cos(view.yaw), view.y + 0.5 * np.sin(view.yaw)],
            ]
        },
    }
    if variety >= 3 and wall_mat == "tiles" and rng.random() < 0.5:
        data["wall_material"]["tile_m"] = float(rng.uniform(0.2, 0.6))
    placed: list[tuple[float, float, float]] = []  # x, y, radius
    names = list(classes)
    weights = None
    jitter = 0.1
    if variety >= 2:
        data["furniture"] += _free_furniture(rng, view, half, placed)
        low, high = (10, 22) if variety >= 3 else (8, 18)
        n_objects = (max(n_objects[0], low), max(n_objects[1], high))
        w = np.array([_CLASS_WEIGHTS.get(c, 1.0) for c in names])
        weights = w / w.sum()
    if variety >= 3:
        hfov_rad, jitter = max(hfov_rad, 1.5), 0.2
    n = int(rng.integers(n_objects[0], n_objects[1] + 1))
    for _ in range(n):
        cls = str(rng.choice(names, p=weights))
        obj = _object(rng, cls, view, half, placed, depth_range, hfov_rad, jitter)
        if obj is not None:
            data["objects"].append(obj)
    return parse_world(data, f"<{name}>"), view


def _lighting(
    rng: np.random.Generator, half: np.ndarray, height: float, ambient: tuple[float, float]
) -> dict:
    lights = []
    for i in range(int(rng.integers(1, 4))):
        p = rng.uniform(-half * 0.8, half * 0.8)
        lights.append(
            {
                "type": "point",
                "position": [float(p[0]), float(p[1]), height - 0.2],
                "intensity": float(rng.uniform(0.3, 1.0)),
                "color": [float(a) for a in rng.uniform(0.85, 1.0, 3)],
                "range_m": float(rng.uniform(4.0, 9.0)),
                "shadows": i == 0,
            }
        )
    if rng.random() < 0.3:
        d = [float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), -1.0]
        lights.append(
            {
                "type": "directional",
                "direction": d,
                "intensity": float(rng.uniform(0.1, 0.4)),
                "shadows": False,
            }
        )
    return {"ambient": float(rng.uniform(*ambient)), "lights": lights}


def _furniture(rng: np.random.Generator, half: np.ndarray) -> list[dict]:
    out = []
    for _ in range(int(rng.integers(0, 5))):
        kind = str(rng.choice(["table", "cabinet", "shelf", "pillar"]))
        side = int(rng.integers(4))
        # against a wall, facing the room (shelf backs to the wall)
        t = float(rng.uniform(-0.7, 0.7))
        if side == 0:
            pos, yaw = [t * half[0], -half[1] + 0.4], 0.0
        elif side == 1:
            pos, yaw = [t * half[0], half[1] - 0.4], np.pi
        elif side == 2:
            pos, yaw = [-half[0] + 0.4, t * half[1]], -np.pi / 2
        else:
            pos, yaw = [half[0] - 0.4, t * half[1]], np.pi / 2
        mat = str(rng.choice(["wood", "paint", "metal", "plastic"]))
        item = {
            "type": kind,
            "position": [float(pos[0]), float(pos[1])],
            "yaw": float(yaw),
            "material": mat,
            "color": _colour(rng, (0.2, 0.15, 0.1), (0.8, 0.7, 0.6), 0.3),
        }
        if kind == "pillar":
            item["material"] = "concrete"
        out.append(item)
    return out


def _free_furniture(
    rng: np.random.Generator, view: View, half: np.ndarray, placed: list
) -> list[dict]:
    """Variety 2: 0-2 pieces of furniture standing free in the room, any yaw, at least 1 m
    (plus their size) from the camera; each joins ``placed`` so objects keep clear of it."""
    # half the footprint's diagonal (the world file's default sizes; a pillar's diameter)
    radii = {"table": (1.2, 0.7), "cabinet": (0.8, 0.45), "shelf": (0.9, 0.35), "pillar": (0.4, 0)}
    out = []
    for _ in range(int(rng.integers(0, 3))):
        kind = str(rng.choice(["table", "cabinet", "shelf", "pillar"], p=[0.4, 0.3, 0.15, 0.15]))
        radius = 0.5 * float(np.hypot(*radii[kind]))
        for _ in range(10):
            x, y = (float(a) for a in rng.uniform(-half + 0.3 + radius, half - 0.3 - radius))
            if np.hypot(x - view.x, y - view.y) < 1.0 + radius:
                continue
            if any(np.hypot(x - px, y - py) < radius + pr + 0.1 for px, py, pr in placed):
                continue
            placed.append((x, y, radius))
            item = {
                "type": kind,
                "position": [x, y],
                "yaw": float(rng.uniform(-np.pi, np.pi)),
                "material": "concrete"
                if kind == "pillar"
                else str(rng.choice(["wood", "paint", "metal", "plastic"])),
                "color": _colour(rng, (0.2, 0.15, 0.1), (0.8, 0.7, 0.6), 0.3),
            }
            out.append(item)
            break
    return out


def _object(
    rng: np.random.Generator,
    cls: str,
    view: View,
    half: np.ndarray,
    placed: list,
    depth_range,
    hfov_rad: float,
    jitter: float,
) -> dict | None:
    info = CLASSES[cls]
    # sizes a little beyond the realistic range (± ``jitter``), for robustness
    size = [
        float(rng.uniform(lo, hi) * rng.uniform(1 - jitter, 1 + jitter))
        for lo, hi in info.size_range
    ]
    radius = 0.5 * max(size[0], size[1] if len(size) == 3 and cls != "sign" else size[0])
    for _ in range(20):
        if rng.random() < 0.8:
            d = float(np.exp(rng.uniform(np.log(depth_range[0]), np.log(depth_range[1]))))
            b = float(rng.uniform(-hfov_rad / 2, hfov_rad / 2))
            # camera is 0.1 m ahead of base_link; close enough for placement
            x = view.x + d * np.cos(view.yaw + b)
            y = view.y + d * np.sin(view.yaw + b)
        else:
            x, y = (float(a) for a in rng.uniform(-half + 0.3, half - 0.3))
        if abs(x) > half[0] - 0.25 - radius or abs(y) > half[1] - 0.25 - radius:
            continue
        if np.hypot(x - view.x, y - view.y) < 0.45 + radius:
            continue
        if any(np.hypot(x - px, y - py) < radius + pr + 0.05 for px, py, pr in placed):
            continue
        placed.append((x, y, radius))
        obj = {
            "class": cls,
            "position": [float(x), float(y)],
            "yaw": float(rng.uniform(-np.pi, np.pi)),
            "size": size,
        }
        if info.variants:
            obj["variant"] = str(rng.choice(list(info.variants)))
        if len(info.materials) > 1:
            obj["material"] = str(rng.choice(list(info.materials)))
        return obj
    return None
