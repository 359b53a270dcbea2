"""Worlds as data: the JSON schema, its loader with validation, and the shipped worlds.

A world file (``stereoviz-world/1``) describes a room or corridor (walls, floor, ceiling, light),
furniture, the objects to perceive, and the path the robot drives. Coordinates are metres in the
world frame (x, y on the floor, z up); yaw in radians about z. Example::

    {
      "format": "stereoviz-world/1",
      "name": "my_lab",
      "description": "what the world shows",
      "seed": 7,
      "room": {"size": [8, 6], "center": [0, 0], "height": 2.6},
      "walls": [{"from": [0, -3], "to": [0, -1]}],
      "wall_material": {"material": "paint", "color": [0.85, 0.83, 0.78]},
      "floor": {"material": "wood", "color": [0.55, 0.38, 0.22]},
      "ceiling": {"material": "paint", "color": [0.95, 0.95, 0.95]},
      "lighting": {"ambient": 0.35,
                   "lights": [{"type": "point", "position": [0, 0, 2.4], "intensity": 0.9}]},
      "furniture": [{"type": "table", "position": [2, 1], "size": [1.2, 0.7, 0.75]}],
      "objects": [{"class": "bottle", "position": [2.5, 0.3], "size": [0.07, 0.28],
                   "material": "glass"},
                  {"class": "smoke", "position": [1, -1]}],
      "path": {"waypoints": [[-3, 0], [3, 0]], "speed": 0.6, "at_end": "reverse"}
    }

Optional object fields: ``yaw``, ``size`` (the class's size list, drawn from its realistic range
when absent), ``color``, ``material``, ``variant`` (book ``standing``/``lying``; sign kind),
``density`` (volumes, 1/m), ``sensors`` (``["camera", "lidar"]`` to override who sees it),
``name``. Every error names the file and the field, e.g. ``objects[3].class``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from stereoviz.errors import ConfigError
from stereoviz.sim.catalog import CLASSES
from stereoviz.sim.materials import ENV_MATERIALS

FORMAT = "stereoviz-world/1"
FURNITURE_TYPES = ("table", "cabinet", "shelf", "pillar")
AT_END = ("reverse", "loop", "stop")

Colour = tuple[float, float, float]


@dataclass(frozen=True)
class SurfaceSpec:
    material: str
    color: Colour
    tile_m: float | None = None


@dataclass(frozen=True)
class WallSpec:
    start: tuple[float, float]
    end: tuple[float, float]
    height: float
    thickness: float
    surface: SurfaceSpec


@dataclass(frozen=True)
class LightSpec:
    """``type`` ``point`` (``position`` (3,), falls off beyond ``range_m``) or ``directional``
    (``direction`` (3,) the light travels along)."""

    type: str
    intensity: float
    color: Colour
    position: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    shadows: bool = True
    range_m: float = 6.0


@dataclass(frozen=True)
class FurnitureSpec:
    """``size``: table/cabinet/shelf (length, depth, height); pillar (diameter, height)."""

    type: str
    position: tuple[float, float]
    yaw: float
    size: tuple[float, ...]
    surface: SurfaceSpec


@dataclass(frozen=True)
class ObjectSpec:
    """``position``: (x, y, z) metres of the floor-contact point (z > 0 stands it on furniture)."""

    class_name: str
    position: tuple[float, float, float]
    yaw: float = 0.0
    size: tuple[float, ...] | None = None
    color: Colour | None = None
    material: str | None = None
    variant: str | None = None
    density: float | None = None
    sensors: tuple[str, ...] | None = None
    name: str = ""


@dataclass(frozen=True)
class PathSpec:
    waypoints: tuple[tuple[float, float], ...]
    speed: float = 0.6
    turn_rate: float = 0.9
    at_end: str = "reverse"


@dataclass(frozen=True)
class World:
    name: str
    description: str
    seed: int
    walls: tuple[WallSpec, ...]
    floor: SurfaceSpec
    ceiling: SurfaceSpec | None
    ceiling_height: float
    ambient: float
    lights: tuple[LightSpec, ...]
    furniture: tuple[FurnitureSpec, ...]
    objects: tuple[ObjectSpec, ...]
    path: PathSpec
    held_out: bool = False
    source: str = "<dict>"

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the wall centre lines, metres."""
        xs = [p[0] for w in self.walls for p in (w.start, w.end)]
        ys = [p[1] for w in self.walls for p in (w.start, w.end)]
        return min(xs), min(ys), max(xs), max(ys)


# --------------------------------------------------------------------------------------------
# Shipped worlds
# --------------------------------------------------------------------------------------------


def _worlds_dir() -> Path:
    return Path(str(resources.files("stereoviz.sim") / "worlds"))


def shipped_worlds() -> dict[str, Path]:
    """Name → path of every world file shipped in ``stereoviz/sim/worlds``."""
    return {p.stem: p for p in sorted(_worlds_dir().glob("*.json"))}


def load_world(source: str | Path | dict) -> World:
    """Load a world from a shipped name (``default``), a JSON file path, or a dict."""
    if isinstance(source, dict):
        return parse_world(source, "<dict>")
    text = str(source)
    path = Path(text)
    if not path.suffix and "/" not in text and "\\" not in text:
        worlds = shipped_worlds()
        if text not in worlds:
            raise ConfigError(
                f"world {text!r}: expected a shipped world ({', '.join(worlds)}) or a .json file; "
                "found neither"
            )
        path = worlds[text]
    if not path.is_file():
        raise ConfigError(f"{path}: world file not found")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(
            f"{path}: expected a JSON world file; found unreadable JSON ({exc})"
        ) from None
    return parse_world(data, str(path))


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


class _Fields:
    """Typed access to one JSON object, with errors naming ``file: path.field``."""

    def __init__(self, data: Any, where: str, source: str):
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: {where}: expected an object; found {_kind(data)}")
        self.data, self.where, self.source = data, where, source

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, expected: str, found: Any) -> ConfigError:
        return ConfigError(
            f"{self.source}: {self._name(key)}: expected {expected}; found {found!r}"
        )

    def has(self, key: str) -> bool:
        return key in self.data and self.data[key] is not None

    def number(self, key: str, default=None, lo=None, hi=None) -> float:
        if not self.has(key):
            if default is None:
                raise self.fail(key, "a number", None)
            return float(default)
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(key, "a number", v)
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.fail(key, f"a number in [{lo}, {hi}]", v)
        return float(v)

    def integer(self, key: str, default: int) -> int:
        v = self.data.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, "an integer", v)
        return int(v)

    def string(self, key: str, default=None, choices=None) -> str:
        if not self.has(key):
            if default is None:
                raise self.fail(key, "a string", None)
            return default
        v = self.data[key]
        if not isinstance(v, str):
            raise self.fail(key, "a string", v)
        if choices is not None and v not in choices:
            raise self.fail(key, f"one of {', '.join(choices)}", v)
        return v

    def vector(self, key: str, lengths: tuple[int, ...], default=None, lo=None, hi=None):
        if not self.has(key):
            if default is None:
                raise self.fail(key, f"a list of {' or '.join(map(str, lengths))} numbers", None)
            return tuple(default)
        v = self.data[key]
        ok = (
            isinstance(v, list)
            and len(v) in lengths
            and all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v)
        )
        if not ok:
            raise self.fail(key, f"a list of {' or '.join(map(str, lengths))} numbers", v)
        if any((lo is not None and a < lo) or (hi is not None and a > hi) for a in v):
            raise self.fail(key, f"numbers in [{lo}, {hi}]", v)
        return tuple(float(a) for a in v)

    def sub(self, key: str) -> _Fields:
        return _Fields(self.data.get(key), self._name(key), self.source)

    def items(self, key: str) -> list[_Fields]:
        v = self.data.get(key, [])
        if not isinstance(v, list):
            raise self.fail(key, "a list", v)
        return [_Fields(item, f"{self._name(key)}[{i}]", self.source) for i, item in enumerate(v)]

    def unknown(self, allowed: set[str]) -> None:
        extra = sorted(set(self.data) - allowed)
        if extra:
            raise ConfigError(
                f"{self.source}: {self._name(extra[0])}: unknown field "
                f"(expected one of {', '.join(sorted(allowed))})"
            )


def _kind(v: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string"}.get(type(v), repr(v))


def _surface(f: _Fields, default_material: str, default_colour: Colour) -> SurfaceSpec:
    f.unknown({"material", "color", "tile_m"})
    return SurfaceSpec(
        f.string("material", default_material, ENV_MATERIALS),
        f.vector("color", (3,), default_colour, 0.0, 1.0),
        f.number("tile_m", None, 0.01, 100.0) if f.has("tile_m") else None,
    )


def parse_world(data: Any, source: str = "<dict>") -> World:
    """Validate a decoded world file and build a :class:`World` (errors: ConfigError)."""
    root = _Fields(data, "", source)
    root.unknown({"format", "name", "description", "seed", "held_out", "room", "walls",
                  "wall_material", "floor", "ceiling", "lighting", "furniture", "objects",
                  "path"})  # fmt: skip
    fmt = root.string("format", FORMAT)
    if fmt != FORMAT:
        raise root.fail("format", repr(FORMAT), fmt)
    wall_surface = (
        _surface(root.sub("wall_material"), "paint", (0.84, 0.82, 0.77))
        if root.has("wall_material")
        else SurfaceSpec("paint", (0.84, 0.82, 0.77))
    )
    height = 2.6
    walls: list[WallSpec] = []
    if root.has("room"):
        room = root.sub("room")
        room.unknown({"size", "center", "height", "wall_thickness"})
        sx, sy = room.vector("size", (2,), None, 1.0, 200.0)
        cx, cy = room.vector("center", (2,), (0.0, 0.0))
        height = room.number("height", 2.6, 1.0, 20.0)
        thick = room.number("wall_thickness", 0.12, 0.01, 2.0)
        corners = [(cx - sx / 2, cy - sy / 2), (cx + sx / 2, cy - sy / 2),
                   (cx + sx / 2, cy + sy / 2), (cx - sx / 2, cy + sy / 2)]  # fmt: skip
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            walls.append(WallSpec(a, b, height, thick, wall_surface))
    for w in root.items("walls"):
        w.unknown({"from", "to", "height", "thickness", "material", "color", "tile_m"})
        start = w.vector("from", (2,))
        end = w.vector("to", (2,))
        if start == end:
            raise w.fail("to", "a point different from 'from'", list(end))
        surf = wall_surface
        if w.has("material") or w.has("color"):
            surf = SurfaceSpec(
                w.string("material", wall_surface.material, ENV_MATERIALS),
                w.vector("color", (3,), wall_surface.color, 0.0, 1.0),
                w.number("tile_m", None, 0.01, 100) if w.has("tile_m") else None,
            )
        walls.append(
            WallSpec(
                start,
                end,
                w.number("height", height, 0.05, 20.0),
                w.number("thickness", 0.12, 0.01, 2.0),
                surf,
            )
        )
    if not walls:
        raise root.fail("room", "a room or at least one wall", None)

    floor = (
        _surface(root.sub("floor"), "wood", (0.55, 0.4, 0.25))
        if root.has("floor")
        else SurfaceSpec("wood", (0.55, 0.4, 0.25))
    )
    ceiling: SurfaceSpec | None = SurfaceSpec("paint", (0.93, 0.93, 0.92))
    if "ceiling" in root.data:
        ceiling = (
            None
            if root.data["ceiling"] is None
            else _surface(root.sub("ceiling"), "paint", (0.93, 0.93, 0.92))
        )

    ambient, lights = 0.35, [LightSpec("point", 0.8, (1.0, 1.0, 1.0), (0.0, 0.0, height - 0.2))]
    if root.has("lighting"):
        lf = root.sub("lighting")
        lf.unknown({"ambient", "lights"})
        ambient = lf.number("ambient", 0.35, 0.0, 2.0)
        lights = [_light(x) for x in lf.items("lights")] if lf.has("lights") else lights

    furniture = [_furniture(f) for f in root.items("furniture")]
    objects = [_object(o) for o in root.items("objects")]
    path = _path(root.sub("path"))

    world = World(
        name=root.string("name", Path(source).stem if source != "<dict>" else "world"),
        description=root.string("description", ""),
        seed=root.integer("seed", 0),
        walls=tuple(walls),
        floor=floor,
        ceiling=ceiling,
        ceiling_height=max(w.height for w in walls),
        ambient=ambient,
        lights=tuple(lights),
        furniture=tuple(furniture),
        objects=tuple(objects),
        path=path,
        held_out=bool(root.data.get("held_out", False)),
        source=source,
    )
    _check_inside(world)
    return world


def _light(f: _Fields) -> LightSpec:
    f.unknown({"type", "intensity", "color", "position", "direction", "shadows", "range_m"})
    kind = f.string("type", "point", ("point", "directional"))
    common = dict(
        intensity=f.number("intensity", 0.8, 0.0, 10.0),
        color=f.vector("color", (3,), (1.0, 1.0, 1.0), 0.0, 2.0),
    )
    shadows = f.data.get("shadows", kind == "point")
    if not isinstance(shadows, bool):
        raise f.fail("shadows", "true or false", shadows)
    if kind == "point":
        return LightSpec(
            "point",
            position=f.vector("position", (3,)),
            shadows=shadows,
            range_m=f.number("range_m", 6.0, 0.1, 1000.0),
            **common,
        )
    d = f.vector("direction", (3,))
    if d[2] >= 0:
        raise f.fail("direction", "a direction pointing down (z < 0)", list(d))
    return LightSpec("directional", direction=d, shadows=shadows, **common)


def _furniture(f: _Fields) -> FurnitureSpec:
    f.unknown({"type", "position", "yaw", "size", "material", "color", "tile_m"})
    kind = f.string("type", None, FURNITURE_TYPES)
    n = 2 if kind == "pillar" else 3
    defaults = {
        "table": (1.2, 0.7, 0.75),
        "cabinet": (0.8, 0.45, 0.9),
        "shelf": (0.9, 0.35, 1.8),
        "pillar": (0.4, 2.6),
    }
    mats = {"table": "wood", "cabinet": "wood", "shelf": "wood", "pillar": "concrete"}
    surf = SurfaceSpec(
        f.string("material", mats[kind], ENV_MATERIALS),
        f.vector(
            "color", (3,), (0.5, 0.36, 0.22) if kind != "pillar" else (0.7, 0.7, 0.7), 0.0, 1.0
        ),
        f.number("tile_m", None, 0.01, 100) if f.has("tile_m") else None,
    )
    return FurnitureSpec(
        kind,
        f.vector("position", (2,)),
        f.number("yaw", 0.0),
        f.vector("size", (n,), defaults[kind], 0.02, 50.0),
        surf,
    )


def _object(f: _Fields) -> ObjectSpec:
    f.unknown({"class", "position", "yaw", "size", "color", "material", "variant", "density",
               "sensors", "name"})  # fmt: skip
    cls = f.string("class", None, tuple(CLASSES))
    info = CLASSES[cls]
    pos = f.vector("position", (2, 3))
    size = None
    if f.has("size"):
        size = f.vector("size", (len(info.size_names),), None, 0.001, 20.0)
    material = f.string("material", None, info.materials) if f.has("material") else None
    variant = f.string("variant", None, info.variants) if f.has("variant") else None
    if variant is not None and not info.variants:
        raise f.fail("variant", f"no variant for class {cls}", variant)
    sensors = None
    if f.has("sensors"):
        s = f.data["sensors"]
        if not isinstance(s, list) or any(x not in ("camera", "lidar") for x in s):
            raise f.fail("sensors", 'a list of "camera" and/or "lidar"', s)
        sensors = tuple(s)
    return ObjectSpec(
        class_name=cls,
        position=(pos[0], pos[1], pos[2] if len(pos) == 3 else 0.0),
        yaw=f.number("yaw", 0.0),
        size=size,
        color=f.vector("color", (3,), None, 0.0, 1.0) if f.has("color") else None,
        material=material,
        variant=variant,
        density=f.number("density", None, 0.0, 100.0) if f.has("density") else None,
        sensors=sensors,
        name=f.string("name", ""),
    )


def _path(f: _Fields) -> PathSpec:
    f.unknown({"waypoints", "speed", "turn_rate", "at_end"})
    raw = f.data.get("waypoints")
    if not isinstance(raw, list) or len(raw) < 2:
        raise f.fail("waypoints", "a list of at least 2 [x, y] points", raw)
    pts = []
    for i, p in enumerate(raw):
        ok = (
            isinstance(p, list)
            and len(p) == 2
            and all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in p)
        )
        if not ok:
            raise f.fail(f"waypoints[{i}]", "[x, y] in metres", p)
        pts.append((float(p[0]), float(p[1])))
    for i in range(1, len(pts)):
        if pts[i] == pts[i - 1]:
            raise f.fail(f"waypoints[{i}]", "a point different from the previous one", list(pts[i]))
    return PathSpec(
        tuple(pts),
        f.number("speed", 0.6, 0.05, 2.0),
        f.number("turn_rate", 0.9, 0.05, 4.0),
        f.string("at_end", "reverse", AT_END),
    )


def _check_inside(world: World) -> None:
    xmin, ymin, xmax, ymax = world.bounds()

    def inside(p) -> bool:
        return xmin <= p[0] <= xmax and ymin <= p[1] <= ymax

    span = f"x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}]"
    for i, o in enumerate(world.objects):
        if not inside(o.position):
            raise ConfigError(
                f"{world.source}: objects[{i}].position: expected inside the walls "
                f"({span}); found {list(o.position[:2])}"
            )
    for i, p in enumerate(world.path.waypoints):
        if not inside(p):
            raise ConfigError(
                f"{world.source}: path.waypoints[{i}]: expected inside the walls "
                f"({span}); found {list(p)}"
            )
