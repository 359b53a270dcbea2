"""Colours of the viewer: per class, per source, by height, and the costmap texture.

Colours are (3,) uint8 RGB. Class colours are stable across runs and recordings (a fixed table
for the common detector classes, a hash of the name for the rest), so "person" is the same
colour in every tab and every export. The costmap texture uses RViz's ``costmap`` colour scheme,
taken from :mod:`stereoviz.io.export` so the viewer and the exported PNG agree.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping

import numpy as np

# Qualitative colours with good contrast on a white floor (Tableau-like, a bit saturated).
_QUALITATIVE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
    (188, 189, 34),
    (127, 127, 127),
)
_KNOWN_CLASSES: dict[str, int] = {
    "person": 3,
    "chair": 1,
    "bottle": 7,
    "potted plant": 2,
    "suitcase": 4,
    "backpack": 5,
    "fire hydrant": 0,
    "traffic cone": 1,
    "box": 5,
    "bench": 8,
    "dog": 6,
    "bicycle": 0,
}


def hex_to_rgb(color: str) -> tuple[int, int, int]:
    """``"#rrggbb"`` → (r, g, b) ints 0…255. Raises ValueError for anything else."""
    if len(color) != 7 or color[0] != "#":
        raise ValueError(f"colour: expected '#rrggbb', got {color!r}")
    return (int(color[1:3], 16), int(color[3:5], 16), int(color[5:7], 16))


def rgb_to_hex(rgb: tuple[int, int, int] | np.ndarray) -> str:
    """(r, g, b) 0…255 → ``"#rrggbb"``."""
    r, g, b = (int(v) for v in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"


def class_color(
    class_name: str, overrides: Mapping[str, str] | None = None
) -> tuple[int, int, int]:
    """Colour of a detector class: ``overrides[class_name]`` if given (``#rrggbb``), else a fixed
    colour for common classes, else one picked by a CRC32 of the name (stable across runs)."""
    if overrides and class_name in overrides:
        return hex_to_rgb(overrides[class_name])
    idx = _KNOWN_CLASSES.get(class_name)
    if idx is None:
        idx = zlib.crc32(class_name.encode("utf-8")) % len(_QUALITATIVE)
    return _QUALITATIVE[idx]


def height_colors(z: np.ndarray, z_min: float = 0.0, z_max: float = 2.0) -> np.ndarray:
    """Colour points by height with the turbo colormap.

    ``z``: (N,) float, metres above the floor. Returns (N, 3) uint8 RGB; heights outside
    [z_min, z_max] clamp to the ends.
    """
    import cv2

    z = np.asarray(z, dtype=np.float32).reshape(-1)
    if z.size == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    span = max(z_max - z_min, 1e-6)
    t = np.clip((z - z_min) / span, 0.0, 1.0)
    idx = np.round(t * 255.0).astype(np.uint8).reshape(-1, 1)
    bgr = cv2.applyColorMap(idx, cv2.COLORMAP_TURBO).reshape(-1, 3)
    return np.ascontiguousarray(bgr[:, ::-1])


def costmap_table(opacity: float = 1.0) -> np.ndarray:
    """(256, 4) uint8 RGBA per nav2 cost in RViz's costmap colour scheme (from
    :func:`stereoviz.io.export.costmap_palette`), alpha scaled by ``opacity`` (0…1). Free
    cells are transparent, as RViz draws a costmap over the floor."""
    from stereoviz.io.export import costmap_palette

    palette = np.array(costmap_palette(), dtype=np.uint8)
    if palette.shape != (256, 4):
        raise ValueError(f"costmap palette: expected (256, 4) RGBA, got {palette.shape}")
    palette[0, 3] = 0
    return _with_opacity(palette, opacity)


def diff_table(
    opacity: float = 1.0,
    stereo_only: tuple[int, int, int] = (216, 27, 96),
    lidar_only: tuple[int, int, int] = (232, 69, 60),
    both: tuple[int, int, int] = (106, 27, 154),
) -> np.ndarray:
    """(256, 4) uint8 RGBA per diff code (``pipeline.costmap.DIFF_*``: 0 none, 1 stereo only,
    2 LiDAR only, 3 both); cells marked by neither source transparent."""
    table = np.zeros((256, 4), dtype=np.uint8)
    table[1, :3], table[2, :3], table[3, :3] = stereo_only, lidar_only, both
    table[1:4, 3] = 255
    return _with_opacity(table, opacity)


def costmap_rgba(costmap: np.ndarray, opacity: float = 1.0) -> np.ndarray:
    """RGBA texture of a nav2 costmap: ``costmap`` (H, W) uint8 costs (0 free … 252, 253
    inscribed, 254 lethal, 255 unknown) → (H, W, 4) uint8 in the same row order (row 0 at
    ``origin_y``), see :func:`costmap_table`."""
    return costmap_table(opacity)[np.asarray(costmap, dtype=np.uint8)]


def diff_rgba(diff: np.ndarray, opacity: float = 1.0, *colors: tuple[int, int, int]) -> np.ndarray:
    """RGBA texture of a diff layer: (H, W) uint8 codes → (H, W, 4) uint8, see
    :func:`diff_table` (``colors``: stereo only, LiDAR only, both)."""
    return diff_table(opacity, *colors)[np.asarray(diff, dtype=np.uint8)]


def _with_opacity(rgba: np.ndarray, opacity: float) -> np.ndarray:
    if opacity >= 1.0:
        return rgba
    out = rgba.copy()
    out[..., 3] = (out[..., 3].astype(np.float32) * max(opacity, 0.0)).astype(np.uint8)
    return out
