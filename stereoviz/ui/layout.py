"""Viewer layouts: the JSON schema of ``layouts/*.json``, its validation and saving.

A layout holds what a user sets up once and wants back next time: the topic mapping handed to
the reader, which scene layers are visible, colours, the costmap layer and its parameters, the
initial camera pose and the panel state. Every field is optional in the file; a missing field
takes the default below, an unknown or ill-typed one is a :class:`ConfigError` naming the field
(``layers.lidar``), what was expected and what was found.

Distances are metres, angles degrees (as a user types them), positions are in the ``odom``
frame (REP 105: x forward, y left, z up).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from stereoviz.errors import ConfigError
from stereoviz.ui.paths import atomic_write_bytes

SCHEMA_VERSION = 1
COSTMAP_LAYERS: tuple[str, ...] = ("lidar", "stereo", "fused", "diff")
LIDAR_COLOR_MODES: tuple[str, ...] = ("height", "source")
PANEL_WIDTHS: tuple[str, ...] = ("small", "medium", "large")
PANEL_SECTIONS: tuple[str, ...] = (
    "recording",
    "timeline",
    "images",
    "comparison",
    "plot",
    "layers",
    "costmap",
    "export",
)
PLOTS: tuple[str, ...] = ("counts", "depth_error")
PLAYBACK_SPEEDS: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)


@dataclass(frozen=True)
class LayersConfig:
    """Visibility of each scene layer."""

    lidar: bool = True
    lidar_history: bool = False
    cylinders: bool = True
    obstacle_points: bool = True
    labels: bool = True
    costmap: bool = True
    robot: bool = True
    path: bool = True
    frustum: bool = True
    ground_truth: bool = True
    grid: bool = True


@dataclass(frozen=True)
class LidarConfig:
    """How LiDAR points are drawn. ``history_s``: seconds of past scans kept on screen."""

    color_by: str = "height"
    history_s: float = 3.0
    point_size: float = 0.035


@dataclass(frozen=True)
class CostmapConfig:
    """The costmap layer shown and the nav2 parameters it is built with.

    ``inflation_radius`` (m) and ``cost_scaling_factor`` (1/m) are nav2's InflationLayer
    parameters; ``min_obstacle_height``/``max_obstacle_height`` (m, above the floor) are the
    ObstacleLayer's height band for marking.
    """

    layer: str = "fused"
    opacity: float = 0.45
    inflation_radius: float = 0.55
    cost_scaling_factor: float = 3.0
    min_obstacle_height: float = 0.0
    max_obstacle_height: float = 2.0


@dataclass(frozen=True)
class ColorsConfig:
    """Colours as ``#rrggbb``. ``classes`` maps a detector class name to its colour; classes not
    listed get a stable colour from :mod:`stereoviz.ui.palette`."""

    lidar: str = "#e8453c"
    stereo: str = "#1e88e5"
    ground_truth: str = "#2e7d32"
    path: str = "#fb8c00"
    robot: str = "#455a64"
    lidar_invisible: str = "#d81b60"
    classes: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class CameraConfig:
    """Initial viewer camera: ``position`` and ``look_at`` (3,) metres in ``odom``; vertical
    field of view in degrees."""

    position: tuple[float, float, float] = (-3.0, -4.0, 4.5)
    look_at: tuple[float, float, float] = (2.5, 0.0, 0.0)
    fov_deg: float = 55.0


@dataclass(frozen=True)
class PanelConfig:
    """Panel state: width, which sections start expanded, playback speed, plot shown."""

    width: str = "medium"
    expanded: tuple[str, ...] = ("recording", "timeline", "images", "layers")
    playback_speed: float = 1.0
    plot: str = "counts"
    dark_mode: bool = False


@dataclass(frozen=True)
class Layout:
    """One viewer layout. ``topics`` maps a reader role (``left_image`` …) to a topic name and
    is passed to ``Recording(path, overrides=topics)``."""

    name: str = "default"
    description: str = ""
    topics: Mapping[str, str] = field(default_factory=dict)
    layers: LayersConfig = field(default_factory=LayersConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    colors: ColorsConfig = field(default_factory=ColorsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    panel: PanelConfig = field(default_factory=PanelConfig)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready form that :func:`parse_layout` reads back to an equal layout."""
        out = asdict(self)
        out = {"version": SCHEMA_VERSION, **out}
        out["topics"] = dict(self.topics)
        out["colors"]["classes"] = dict(self.colors.classes)
        out["camera"]["position"] = list(self.camera.position)
        out["camera"]["look_at"] = list(self.camera.look_at)
        out["panel"]["expanded"] = list(self.panel.expanded)
        return out

    def with_changes(self, **sections: Any) -> Layout:
        """A copy with whole sections replaced, e.g. ``with_changes(costmap=new_costmap)``."""
        return replace(self, **sections)


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


class _Checker:
    """Reads typed values out of a JSON object, raising ConfigError that names the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, expected: str, found: Any) -> ConfigError:
        shown = json.dumps(found) if not isinstance(found, _Missing) else "nothing"
        if len(shown) > 60:
            shown = shown[:57] + "..."
        return ConfigError(f"{self.source}: field '{path}': expected {expected}, found {shown}")

    def obj(self, value: Any, path: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(path or "(top level)", "a JSON object", value)
        for key in value:
            if key not in allowed:
                where = f"{path}.{key}" if path else str(key)
                raise ConfigError(
                    f"{self.source}: unknown field '{where}'; expected one of {', '.join(allowed)}"
                )
        return value

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, "true or false", value)
        return value

    def number(self, value: Any, path: str, lo: float, hi: float) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"a number in [{lo:g}, {hi:g}]", value)
        if not (lo <= float(value) <= hi):
            raise self.fail(path, f"a number in [{lo:g}, {hi:g}]", value)
        return float(value)

    def string(self, value: Any, path: str, max_len: int = 200) -> str:
        if not isinstance(value, str) or len(value) > max_len:
            raise self.fail(path, f"a string of at most {max_len} characters", value)
        return value

    def choice(self, value: Any, path: str, options: tuple[str, ...]) -> str:
        if value not in options:
            raise self.fail(path, "one of " + ", ".join(f'"{o}"' for o in options), value)
        return str(value)

    def color(self, value: Any, path: str) -> str:
        ok = (
            isinstance(value, str)
            and len(value) == 7
            and value[0] == "#"
            and all(c in "0123456789abcdefABCDEF" for c in value[1:])
        )
        if not ok:
            raise self.fail(path, 'a colour "#rrggbb"', value)
        return value.lower()

    def vec3(self, value: Any, path: str) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            raise self.fail(path, "a list of 3 numbers", value)
        out = [self.number(v, f"{path}[{i}]", -1e4, 1e4) for i, v in enumerate(value)]
        return (out[0], out[1], out[2])


class _Missing:
    pass


_MISSING = _Missing()


def _section(
    chk: _Checker, data: Mapping[str, Any], name: str, cls: type, readers: Mapping[str, Any]
) -> Any:
    """Build dataclass ``cls`` from ``data[name]`` with one reader per field (defaults fill in)."""
    raw = data.get(name, {})
    allowed = tuple(f.name for f in fields(cls))
    section = chk.obj(raw, name, allowed)
    kwargs = {}
    for key, value in section.items():
        kwargs[key] = readers[key](value, f"{name}.{key}")
    return cls(**kwargs)


def parse_layout(data: Any, source: str = "layout") -> Layout:
    """Validate a decoded JSON document and build a :class:`Layout`.

    ``source`` (usually the file name) starts every error message.
    """
    chk = _Checker(source)
    top_fields = ("version", *(f.name for f in fields(Layout)))
    top = chk.obj(data, "", top_fields)
    if "version" in top and top["version"] != SCHEMA_VERSION:
        raise chk.fail("version", str(SCHEMA_VERSION), top["version"])

    from stereoviz.io.discovery import ROLES

    topics_raw = chk.obj(top.get("topics", {}), "topics", ROLES)
    topics: dict[str, str] = {}
    for role, topic in topics_raw.items():
        t = chk.string(topic, f"topics.{role}")
        if not t.startswith("/"):
            raise chk.fail(f"topics.{role}", "a topic name starting with '/'", topic)
        topics[str(role)] = t

    bool_reader = chk.boolean
    layers = _section(
        chk, top, "layers", LayersConfig, {f.name: bool_reader for f in fields(LayersConfig)}
    )
    lidar = _section(
        chk,
        top,
        "lidar",
        LidarConfig,
        {
            "color_by": lambda v, p: chk.choice(v, p, LIDAR_COLOR_MODES),
            "history_s": lambda v, p: chk.number(v, p, 0.0, 60.0),
            "point_size": lambda v, p: chk.number(v, p, 0.001, 1.0),
        },
    )
    costmap = _section(
        chk,
        top,
        "costmap",
        CostmapConfig,
        {
            "layer": lambda v, p: chk.choice(v, p, COSTMAP_LAYERS),
            "opacity": lambda v, p: chk.number(v, p, 0.0, 1.0),
            "inflation_radius": lambda v, p: chk.number(v, p, 0.0, 10.0),
            "cost_scaling_factor": lambda v, p: chk.number(v, p, 0.0, 100.0),
            "min_obstacle_height": lambda v, p: chk.number(v, p, -1.0, 10.0),
            "max_obstacle_height": lambda v, p: chk.number(v, p, 0.0, 20.0),
        },
    )
    if costmap.min_obstacle_height >= costmap.max_obstacle_height:
        raise chk.fail(
            "costmap.max_obstacle_height",
            f"a height above costmap.min_obstacle_height ({costmap.min_obstacle_height:g})",
            costmap.max_obstacle_height,
        )

    def classes_reader(value: Any, path: str) -> dict[str, str]:
        mapping = chk.obj(value, path, tuple(value) if isinstance(value, Mapping) else ())
        return {str(k): chk.color(v, f"{path}.{k}") for k, v in mapping.items()}

    color_readers: dict[str, Any] = {
        f.name: chk.color for f in fields(ColorsConfig) if f.name != "classes"
    }
    color_readers["classes"] = classes_reader
    colors = _section(chk, top, "colors", ColorsConfig, color_readers)
    camera = _section(
        chk,
        top,
        "camera",
        CameraConfig,
        {
            "position": chk.vec3,
            "look_at": chk.vec3,
            "fov_deg": lambda v, p: chk.number(v, p, 10.0, 120.0),
        },
    )

    def expanded_reader(value: Any, path: str) -> tuple[str, ...]:
        if not isinstance(value, list):
            raise chk.fail(path, "a list of section names", value)
        return tuple(chk.choice(v, f"{path}[{i}]", PANEL_SECTIONS) for i, v in enumerate(value))

    def speed_reader(value: Any, path: str) -> float:
        speed = chk.number(value, path, 0.25, 4.0)
        if speed not in PLAYBACK_SPEEDS:
            raise chk.fail(path, "one of " + ", ".join(f"{s:g}" for s in PLAYBACK_SPEEDS), value)
        return speed

    panel = _section(
        chk,
        top,
        "panel",
        PanelConfig,
        {
            "width": lambda v, p: chk.choice(v, p, PANEL_WIDTHS),
            "expanded": expanded_reader,
            "playback_speed": speed_reader,
            "plot": lambda v, p: chk.choice(v, p, PLOTS),
            "dark_mode": chk.boolean,
        },
    )
    kwargs: dict[str, Any] = {}
    if "name" in top:
        kwargs["name"] = chk.string(top["name"], "name", 80)
    if "description" in top:
        kwargs["description"] = chk.string(top["description"], "description", 500)
    return Layout(
        topics=topics,
        layers=layers,
        lidar=lidar,
        costmap=costmap,
        colors=colors,
        camera=camera,
        panel=panel,
        **kwargs,
    )


def load_layout(path: str | os.PathLike[str]) -> Layout:
    """Read and validate one layout file. Raises ConfigError naming the file and the field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: layout file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read layout file ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"{p}: not valid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    return parse_layout(data, source=p.name)


def save_layout(layout: Layout, path: str | os.PathLike[str]) -> Path:
    """Write ``layout`` as indented JSON, atomically (temporary file + rename)."""
    p = Path(path)
    text = json.dumps(layout.to_dict(), indent=2) + "\n"
    atomic_write_bytes(p, text.encode("utf-8"))
    return p


def shipped_layouts_dir() -> Path:
    """``layouts/`` at the repository root (beside the ``stereoviz`` package)."""
    return Path(__file__).resolve().parents[2] / "layouts"
