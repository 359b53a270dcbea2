"""Costmap and point-cloud files: nav2 map_server YAML + image, RViz-coloured PNG, NPY, JSON,
PLY/PCD.

Every write is atomic: the bytes go to a temporary file beside the target, are flushed to disk,
and replace the target with ``os.replace``; a crash leaves either the old file or the new one.
A map's image is written before its YAML, so a YAML never names a missing image.

map_server files follow nav2's ``map_io.cpp`` exactly, in both directions:

* image row 0 is the **top** of the map (highest y); our cost arrays have row 0 at the bottom,
  so they are flipped on the way out and back;
* reading: each pixel's shade is the mean of its R, G, B quanta (plus alpha in trinary mode
  when the image has an alpha channel) on GraphicsMagick's 16-bit scale; ``occ = 1 - shade``
  (``shade`` with ``negate``); trinary: ``occ > occupied_thresh`` → 100, ``occ < free_thresh``
  → 0, else −1; scale: not fully opaque → −1, else 100 / 0 / ``rint`` of the linear ramp; raw:
  ``round(shade * 255)`` when it is 0…100, else −1 (raw ignores ``negate`` and thresholds);
* writing (``map_saver``): trinary pixels are 254 (free: value <= rint(free_thresh * 100)),
  0 (occupied: value >= rint(occupied_thresh * 100)) and 205 (unknown or in between); the
  default ``free_thresh`` is 0.196 so that 205 loads back as unknown (see
  :data:`DEFAULT_FREE_THRESH`).

Costmaps go out in two modes: ``trinary`` (the costs through nav2's OccupancyGrid
translation table, then map_saver's thresholds — what ``map_saver_cli -t <costmap>`` writes),
and ``raw``, whose pixels are the 0…255 costs themselves. map_server loads a raw file as
OccupancyGrid values 0…100 with every cost above 100 as −1; :func:`read_map_server` also
returns the raw pixel values, which give the full cost range back.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from stereoviz.errors import ConfigError
from stereoviz.files import mkstemp_beside
from stereoviz.pipeline.costmap import (
    COST_TRANSLATION_TABLE,
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    GridSpec,
    occupancy_to_costs,
    to_occupancy_grid,
)

__all__ = [
    "MAP_MODES",
    "MapServerFiles",
    "MapServerMap",
    "SnapshotFiles",
    "colorize_costmap",
    "costmap_palette",
    "export_snapshot",
    "read_map_server",
    "rviz_costmap_palette",
    "write_cloud_pcd",
    "write_cloud_ply",
    "write_costmap_json",
    "write_costmap_npy",
    "write_costmap_png",
    "write_map_server",
    "write_occupancy_map",
]

#: map_server ``mode`` values.
MAP_MODES = ("trinary", "scale", "raw")

#: Thresholds written by default. ``occupied_thresh`` is map_saver's 0.65; ``free_thresh`` is
#: ROS 1's 0.196 rather than nav2 map_saver's 0.25: unknown cells are saved as grey 205, i.e.
#: ``occ = 1 - 205/255 = 0.19608``, which map_server reads as *free* when ``free_thresh`` is
#: 0.25 (navigation2 #466 and slam_toolbox #587 discuss this trap); below 0.19608 they stay
#: unknown, so the saved map loads back to the same grid.
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196

_Q16 = 65535.0  # GraphicsMagick Q16 MaxRGB: nav2's shades are quanta / 65535


# --------------------------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------------------------


def _atomic(path: str | os.PathLike[str], write: Callable[[Path], None]) -> Path:
    """Run ``write(tmp)`` on a temporary file beside ``path`` and move it into place."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # Same directory (same file system: os.replace is atomic), same suffix (open3d and
    # np.save choose the format by it), hidden name so a half-written file is not mistaken.
    fd, tmp = mkstemp_beside(target, suffix=f".tmp{target.suffix}")
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def _write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    def write(tmp: Path) -> None:
        tmp.write_bytes(data)

    return _atomic(path, write)


def _check_costs(costs: np.ndarray, grid: GridSpec | None = None) -> np.ndarray:
    c = np.asarray(costs)
    if c.ndim != 2 or c.dtype != np.uint8:
        raise ValueError(f"costs: expected a (H, W) uint8 costmap, got {c.shape} {c.dtype}")
    if grid is not None and c.shape != grid.shape:
        raise ValueError(f"costs: shape {c.shape} does not match the grid's {grid.shape}")
    return c


# --------------------------------------------------------------------------------------------
# map_server: write
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapServerFiles:
    """The two files of one map_server map."""

    yaml: Path
    image: Path


def _pgm_bytes(image: np.ndarray) -> bytes:
    h, w = image.shape
    return b"P5\n%d %d\n255\n" % (w, h) + np.ascontiguousarray(image, dtype=np.uint8).tobytes()


def _yaml_text(
    image_name: str, mode: str, grid: GridSpec, yaw: float, occ: float, free: float
) -> str:
    # map_saver's keys and order; floats at full precision (map_saver's 3 digits lose origins).
    def num(v: float) -> str:
        return repr(float(v))

    return (
        f"image: {image_name}\n"
        f"mode: {mode}\n"
        f"resolution: {num(grid.resolution)}\n"
        f"origin: [{num(grid.origin_x)}, {num(grid.origin_y)}, {num(yaw)}]\n"
        f"negate: 0\n"
        f"occupied_thresh: {num(occ)}\n"
        f"free_thresh: {num(free)}\n"
    )


def _check_thresholds(occupied_thresh: float, free_thresh: float) -> None:
    # map_saver's checks (checkSaveParameters).
    if not (0.0 <= free_thresh < occupied_thresh <= 1.0):
        raise ConfigError(
            f"map thresholds: expected 0 <= free_thresh < occupied_thresh <= 1, got "
            f"free_thresh {free_thresh}, occupied_thresh {occupied_thresh}"
        )


def _write_map(
    path_stem: str | os.PathLike[str],
    image_rows: np.ndarray,
    grid: GridSpec,
    mode: str,
    yaw: float,
    occupied_thresh: float,
    free_thresh: float,
) -> MapServerFiles:
    stem = Path(path_stem)
    image_path = stem.with_name(stem.name + ".pgm")
    yaml_path = stem.with_name(stem.name + ".yaml")
    _write_bytes(image_path, _pgm_bytes(image_rows))
    text = _yaml_text(image_path.name, mode, grid, yaw, occupied_thresh, free_thresh)
    _write_bytes(yaml_path, text.encode())
    return MapServerFiles(yaml_path, image_path)


def _trinary_pixels(
    occupancy: np.ndarray, occupied_thresh: float, free_thresh: float
) -> np.ndarray:
    occ = occupancy.astype(np.int16)
    free_i, occ_i = int(np.rint(free_thresh * 100.0)), int(np.rint(occupied_thresh * 100.0))
    px = np.full(occ.shape, 205, dtype=np.uint8)
    legal = (occ >= 0) & (occ <= 100)
    px[legal & (occ <= free_i)] = 254
    px[legal & (occ > free_i) & (occ >= occ_i)] = 0
    return px


def write_occupancy_map(
    path_stem: str | os.PathLike[str],
    occupancy: np.ndarray,
    grid: GridSpec,
    *,
    mode: str = "trinary",
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
    yaw: float = 0.0,
) -> MapServerFiles:
    """Save ``OccupancyGrid`` data as nav2's ``map_saver`` does: ``<stem>.pgm`` + ``<stem>.yaml``.

    ``occupancy``: (H, W) int8, row 0 at ``grid.origin_y`` (−1 unknown, 0…100). ``mode``:
    ``trinary`` (pixels 254 / 0 / 205) or ``raw`` (pixel = value, unknown 255).
    """
    occ = np.asarray(occupancy)
    if occ.dtype != np.int8 or occ.shape != grid.shape:
        raise ValueError(f"occupancy: expected {grid.shape} int8, got {occ.shape} {occ.dtype}")
    _check_thresholds(occupied_thresh, free_thresh)
    if mode == "trinary":
        px = _trinary_pixels(occ, occupied_thresh, free_thresh)
    elif mode == "raw":
        o = occ.astype(np.int16)
        px = np.where((o >= 0) & (o <= 100), o, 255).astype(np.uint8)
    else:
        raise ConfigError(f"map mode: expected 'trinary' or 'raw' for writing, got {mode!r}")
    return _write_map(path_stem, px[::-1], grid, mode, yaw, occupied_thresh, free_thresh)


def write_map_server(
    path_stem: str | os.PathLike[str],
    costs: np.ndarray,
    grid: GridSpec,
    *,
    mode: str = "trinary",
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
    yaw: float = 0.0,
) -> MapServerFiles:
    """Save a costmap as a map_server map: ``<stem>.pgm`` + ``<stem>.yaml``.

    ``costs``: (H, W) uint8 nav2 costs, row 0 at ``grid.origin_y``. ``trinary``: the costs as
    nav2 publishes them (:func:`~stereoviz.pipeline.costmap.to_occupancy_grid`) saved by
    map_saver's rules; ``raw``: pixel = cost (0…255), YAML ``mode: raw``.
    """
    c = _check_costs(costs, grid)
    if mode == "trinary":
        return write_occupancy_map(
            path_stem,
            to_occupancy_grid(c),
            grid,
            mode="trinary",
            occupied_thresh=occupied_thresh,
            free_thresh=free_thresh,
            yaw=yaw,
        )
    if mode == "raw":
        _check_thresholds(occupied_thresh, free_thresh)
        return _write_map(path_stem, c[::-1], grid, "raw", yaw, occupied_thresh, free_thresh)
    raise ConfigError(f"map mode: expected 'trinary' or 'raw' for writing, got {mode!r}")


# --------------------------------------------------------------------------------------------
# map_server: read
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapServerMap:
    """A map as nav2's map_server loads it.

    ``occupancy``: (H, W) int8 ``OccupancyGrid`` values, row 0 at the bottom (``origin_y``), so
    ``occupancy.reshape(-1)`` is ``OccupancyGrid.data``; ``raw``: (H, W) uint8
    ``round(shade * 255)`` per cell in the same order (for a raw-mode costmap file: the costs);
    ``grid``: geometry, frame ``map``; ``yaw``: origin yaw (rad), which nav2 costmaps ignore.
    """

    occupancy: np.ndarray
    raw: np.ndarray
    grid: GridSpec
    yaw: float
    mode: str
    negate: bool
    occupied_thresh: float
    free_thresh: float
    yaml_path: Path
    image_path: Path

    @property
    def data(self) -> np.ndarray:
        """(H * W,) int8, exactly ``nav_msgs/OccupancyGrid.data``."""
        return self.occupancy.reshape(-1)

    def to_costs(
        self, *, track_unknown_space: bool = False, trinary_costmap: bool = True
    ) -> np.ndarray:
        """The map as nav2's static layer puts it into a costmap: (H, W) uint8."""
        return occupancy_to_costs(
            self.occupancy,
            track_unknown_space=track_unknown_space,
            trinary_costmap=trinary_costmap,
        )


def _number(doc: Mapping[str, Any], key: str, where: Path) -> float:
    if key not in doc:
        raise ConfigError(f"{where}: field '{key}': missing")
    v = doc[key]
    try:
        if isinstance(v, bool):
            raise TypeError
        f = float(v)  # yaml-cpp's as<double> also accepts a quoted number
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: field '{key}': expected a number, got {v!r}") from None
    if not math.isfinite(f):
        raise ConfigError(f"{where}: field '{key}': expected a finite number, got {v!r}")
    return f


def _load_yaml(yaml_path: Path) -> dict[str, Any]:
    try:
        text = yaml_path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{yaml_path}: map YAML not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{yaml_path}: map YAML unreadable ({e})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConfigError(f"{yaml_path}: not valid YAML ({first})") from None
    if not isinstance(doc, dict):
        raise ConfigError(
            f"{yaml_path}: expected a YAML mapping of map fields, got {type(doc).__name__}"
        )
    return doc


def _shade(image: np.ndarray, with_alpha: bool, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    """nav2's per-pixel shade (0…1) and the alpha quanta (None without an alpha channel)."""
    if image.dtype == np.uint8:
        scale = 257.0  # GraphicsMagick Q16: an 8-bit value v is the quantum 257 v
    elif image.dtype == np.uint16:
        scale = 1.0
    else:
        raise ConfigError(f"{where}: expected an 8- or 16-bit image, got {image.dtype}")
    q = image.astype(np.float64) * scale
    alpha = None
    if q.ndim == 2:
        r = g = b = q
    elif q.shape[2] == 2:
        r = g = b = q[..., 0]
        alpha = q[..., 1]
    elif q.shape[2] in (3, 4):
        b, g, r = q[..., 0], q[..., 1], q[..., 2]  # cv2 is BGR(A)
        alpha = q[..., 3] if q.shape[2] == 4 else None
    else:
        raise ConfigError(f"{where}: expected 1 to 4 channels, got {q.shape[2]}")
    total = r + g
    total = total + b
    n = 3.0
    if with_alpha and alpha is not None:
        total = total + alpha  # map_io averages alpha in, in trinary mode
        n = 4.0
    return (total / n) / _Q16, alpha


def read_map_server(yaml_path: str | os.PathLike[str]) -> MapServerMap:
    """Load a map_server map (YAML + PGM/PNG/BMP) exactly as nav2's ``loadMapFromYaml`` does.

    Required fields: ``image``, ``resolution``, ``origin`` (3 numbers), ``negate`` (int or bool),
    ``occupied_thresh``, ``free_thresh``; ``mode`` defaults to ``trinary``. A relative
    ``image`` is resolved against the YAML's folder. Raises ``ConfigError`` naming the file
    and the field.
    """
    path = Path(yaml_path)
    doc = _load_yaml(path)
    image_name = doc.get("image")
    if not isinstance(image_name, str) or not image_name:
        raise ConfigError(f"{path}: field 'image': expected an image file name, got {image_name!r}")
    resolution = _number(doc, "resolution", path)
    if resolution <= 0:
        raise ConfigError(f"{path}: field 'resolution': expected > 0 m/pixel, got {resolution}")
    origin = doc.get("origin")
    if not isinstance(origin, list) or len(origin) != 3:
        raise ConfigError(f"{path}: field 'origin': expected [x, y, yaw], got {origin!r}")
    ox, oy, yaw = (_number({"origin": v}, "origin", path) for v in origin)
    free = _number(doc, "free_thresh", path)
    occupied = _number(doc, "occupied_thresh", path)
    mode = doc.get("mode", "trinary")
    if mode not in MAP_MODES:
        raise ConfigError(
            f"{path}: field 'mode': expected one of {', '.join(MAP_MODES)}, got {mode!r}"
        )
    negate_v = doc.get("negate")
    if not isinstance(negate_v, int):  # bool is an int too, as yaml-cpp's fallback allows
        raise ConfigError(f"{path}: field 'negate': expected 0/1 or true/false, got {negate_v!r}")
    negate = bool(negate_v)

    image_path = Path(image_name)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    where = f"{path}: field 'image' ({image_path})"
    if not image_path.is_file():
        raise ConfigError(f"{where}: image file not found")
    image = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ConfigError(f"{where}: not a readable image")

    shade, alpha = _shade(image, with_alpha=(mode == "trinary"), where=where)
    occ = shade if negate else 1.0 - shade
    cells = np.full(shade.shape, -1, dtype=np.int8)
    if mode == "trinary":
        cells[occupied < occ] = 100
        cells[(occ < free) & ~(occupied < occ)] = 0
    elif mode == "scale":
        opaque = np.ones(shade.shape, bool) if alpha is None else alpha == _Q16
        ramp = np.rint((occ - free) / (occupied - free) * 100.0) if occupied != free else occ * 0
        scaled = np.where(occupied < occ, 100, np.where(occ < free, 0, ramp))
        cells[opaque] = scaled[opaque].astype(np.int8)
    # nav2's std::round rounds halves away from zero; shades are >= 0.
    raw_val = np.floor(shade * 255 + 0.5)
    if mode == "raw":
        legal = (raw_val >= 0) & (raw_val <= 100)
        cells[legal] = raw_val[legal].astype(np.int8)
    h, w = shade.shape
    return MapServerMap(
        occupancy=np.ascontiguousarray(cells[::-1]),
        raw=np.ascontiguousarray(np.clip(raw_val, 0, 255).astype(np.uint8)[::-1]),
        grid=GridSpec(resolution, w, h, ox, oy, "map"),
        yaw=yaw,
        mode=str(mode),
        negate=negate,
        occupied_thresh=occupied,
        free_thresh=free,
        yaml_path=path,
        image_path=image_path,
    )


# --------------------------------------------------------------------------------------------
# RViz colours
# --------------------------------------------------------------------------------------------


def rviz_costmap_palette() -> np.ndarray:
    """RViz's "costmap" colour scheme: (256, 4) uint8 RGBA indexed by OccupancyGrid byte.

    rviz_default_plugins ``makeCostmapPalette``: 0 transparent; 1…98 blue→red
    ``(v, 0, 255 − v)`` with ``v = 255 i // 100``; 99 cyan; 100 magenta; 101…127 green;
    128…254 red→yellow; 255 (−1) ``#708986`` grey.
    """
    p = np.zeros((256, 4), dtype=np.uint8)
    i = np.arange(1, 99)
    v = (255 * i) // 100
    p[1:99, 0], p[1:99, 2], p[1:99, 3] = v, 255 - v, 255
    p[99] = (0, 255, 255, 255)
    p[100] = (255, 0, 255, 255)
    p[101:128] = (0, 255, 0, 255)
    j = np.arange(128, 255)
    p[128:255, 0], p[128:255, 1], p[128:255, 3] = 255, (255 * (j - 128)) // (254 - 128), 255
    p[255] = (0x70, 0x89, 0x86, 255)
    return p


def costmap_palette(background: str = "transparent") -> np.ndarray:
    """(256, 4) uint8 RGBA indexed by nav2 cost: RViz's costmap colours of the published grid.

    0 transparent (``background="white"``: opaque white), 1…252 blue→red, 253 cyan, 254 magenta,
    255 grey — RViz's palette applied after nav2's cost translation table.
    """
    if background not in ("transparent", "white"):
        raise ConfigError(
            f"costmap background: expected 'transparent' or 'white', got {background!r}"
        )
    p = rviz_costmap_palette()[COST_TRANSLATION_TABLE.view(np.uint8)]
    if background == "white":
        p[FREE_SPACE] = (255, 255, 255, 255)
    return p


def colorize_costmap(costs: np.ndarray, background: str = "transparent") -> np.ndarray:
    """(H, W, 4) uint8 RGBA of a costmap, **image order** (row 0 = highest y, as displayed)."""
    c = _check_costs(costs)
    return costmap_palette(background)[c[::-1]]


def write_costmap_png(
    path: str | os.PathLike[str], costs: np.ndarray, *, background: str = "transparent"
) -> Path:
    """RGBA PNG of a costmap in RViz's costmap colours, north up (row 0 = highest y)."""
    rgba = colorize_costmap(costs, background)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    if not ok:
        raise ConfigError(f"{path}: PNG encoding failed")
    return _write_bytes(path, buf.tobytes())


# --------------------------------------------------------------------------------------------
# NPY, JSON, snapshots
# --------------------------------------------------------------------------------------------


def write_costmap_npy(path: str | os.PathLike[str], costs: np.ndarray) -> Path:
    """The raw 0…255 costs as ``.npy``: (H, W) uint8, row 0 at the grid's origin y."""
    c = np.ascontiguousarray(_check_costs(costs))

    def save(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.save(f, c, allow_pickle=False)

    return _atomic(path, save)


def _jsonable(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _jsonable(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)  # JSON has no inf/NaN
    return v


def costmap_metadata(
    layer: str, costs: np.ndarray, grid: GridSpec, stamp_ns: int, params: Any = None
) -> dict[str, Any]:
    """The JSON document of a costmap snapshot (see :func:`write_costmap_json`)."""
    c = _check_costs(costs, grid)
    return {
        "layer": layer,
        "stamp_ns": int(stamp_ns),
        "frame_id": grid.frame_id,
        "resolution": grid.resolution,
        "width": grid.width,
        "height": grid.height,
        "origin": [grid.origin_x, grid.origin_y, 0.0],
        "row_order": "row 0 = lowest y; cell (x, y) is costs[y, x] (nav2 index y * width + x)",
        "cost_values": {
            "free": FREE_SPACE,
            "inscribed": INSCRIBED_INFLATED_OBSTACLE,
            "lethal": LETHAL_OBSTACLE,
            "unknown": NO_INFORMATION,
        },
        "counts": {
            "free": int(np.count_nonzero(c == FREE_SPACE)),
            "inflated": int(np.count_nonzero((c > FREE_SPACE) & (c < INSCRIBED_INFLATED_OBSTACLE))),
            "inscribed": int(np.count_nonzero(c == INSCRIBED_INFLATED_OBSTACLE)),
            "lethal": int(np.count_nonzero(c == LETHAL_OBSTACLE)),
            "unknown": int(np.count_nonzero(c == NO_INFORMATION)),
        },
        "params": _jsonable(params) if params is not None else {},
    }


def write_costmap_json(
    path: str | os.PathLike[str],
    layer: str,
    costs: np.ndarray,
    grid: GridSpec,
    stamp_ns: int,
    params: Any = None,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """A small JSON with the layer name, stamp, grid, cost counts and parameters.

    ``params``: a mapping or dataclass (e.g. ``InflationParams``), or a mapping of them.
    """
    doc = costmap_metadata(layer, costs, grid, stamp_ns, params)
    if extra:
        doc.update(_jsonable(extra))
    return _write_bytes(path, (json.dumps(doc, indent=2) + "\n").encode())


@dataclass(frozen=True)
class SnapshotFiles:
    """Files :func:`export_snapshot` wrote."""

    yaml: Path
    pgm: Path
    raw_yaml: Path
    raw_pgm: Path
    png: Path
    npy: Path
    json: Path


_LAYER_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def export_snapshot(
    out_dir: str | os.PathLike[str],
    layer_name: str,
    costs: np.ndarray,
    grid: GridSpec,
    params: Any,
    stamp_ns: int,
) -> SnapshotFiles:
    """Write one layer at one instant in every format, as ``<out_dir>/<layer>_<stamp_ns>.*``.

    ``.yaml``/``.pgm`` (trinary), ``_raw.yaml``/``_raw.pgm`` (raw costs), ``.png`` (RViz
    colours), ``.npy`` (raw costs), ``.json`` (grid, stamp, counts, ``params``, file names).
    """
    if not _LAYER_NAME.match(layer_name):
        raise ConfigError(
            f"layer name: expected letters, digits, '_', '-', '.', got {layer_name!r}"
        )
    c = _check_costs(costs, grid)
    base = Path(out_dir) / f"{layer_name}_{int(stamp_ns)}"
    tri = write_map_server(base, c, grid, mode="trinary")
    raw = write_map_server(base.with_name(base.name + "_raw"), c, grid, mode="raw")
    png = write_costmap_png(base.with_name(base.name + ".png"), c)
    npy = write_costmap_npy(base.with_name(base.name + ".npy"), c)
    files = {"yaml": tri.yaml, "pgm": tri.image, "raw_yaml": raw.yaml, "raw_pgm": raw.image}
    files |= {"png": png, "npy": npy}
    js = write_costmap_json(
        base.with_name(base.name + ".json"),
        layer_name,
        c,
        grid,
        stamp_ns,
        params,
        extra={"files": {k: p.name for k, p in files.items()}},
    )
    return SnapshotFiles(tri.yaml, tri.image, raw.yaml, raw.image, png, npy, js)


# --------------------------------------------------------------------------------------------
# Point clouds
# --------------------------------------------------------------------------------------------


def _write_cloud(
    path: str | os.PathLike[str], points: np.ndarray, colors: np.ndarray | None, ext: str
) -> Path:
    import open3d as o3d

    target = Path(path)
    if target.suffix.lower() != ext:
        raise ConfigError(f"{target}: expected a '{ext}' file name")
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points: expected (N, 3) metres, got {p.shape}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    if colors is not None:
        col = np.asarray(colors)
        if col.shape != p.shape:
            raise ValueError(f"colors: expected {p.shape} like the points, got {col.shape}")
        rgb = col.astype(np.float64) / 255.0 if col.dtype == np.uint8 else col.astype(np.float64)
        cloud.colors = o3d.utility.Vector3dVector(np.clip(rgb, 0.0, 1.0))

    def save(tmp: Path) -> None:
        if not o3d.io.write_point_cloud(tmp, cloud, write_ascii=False, print_progress=False):
            raise ConfigError(f"{target}: open3d could not write the point cloud")

    return _atomic(target, save)


def write_cloud_ply(
    path: str | os.PathLike[str], points: np.ndarray, colors: np.ndarray | None = None
) -> Path:
    """Binary PLY of a cloud: ``points`` (N, 3) m; ``colors`` (N, 3) uint8 or float 0…1."""
    return _write_cloud(path, points, colors, ".ply")


def write_cloud_pcd(
    path: str | os.PathLike[str], points: np.ndarray, colors: np.ndarray | None = None
) -> Path:
    """Binary PCD of a cloud: ``points`` (N, 3) m; ``colors`` (N, 3) uint8 or float 0…1."""
    return _write_cloud(path, points, colors, ".pcd")
