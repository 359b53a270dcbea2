"""LiDAR geometry: ``LaserScan`` ranges to points, and ``PointCloud2`` byte buffers to arrays.

Pure numpy. The scan rules are ROS's own, so a costmap built here matches one built by nav2:

* ``laser_geometry::LaserProjection::projectLaser`` keeps a ray when
  ``range_min <= r < range_max``; NaN fails both comparisons, ``+inf`` and ``-inf`` fail one,
  so all three are dropped. Ray ``i`` points at ``angle_min + i * angle_increment`` (whatever
  ``angle_max`` says: recordings whose ranges disagree with the angle span are common).
* nav2's ``ObstacleLayer::laserScanValidInfCallback`` (``inf_is_valid: true``) first rewrites
  every ``+inf`` to ``range_max - 1e-4`` (REP 117: ``+inf`` means "nothing within range"), so
  those rays survive projection and clear free space without marking an obstacle there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from stereoviz.types import LaserScan

#: nav2's epsilon: an ``+inf`` ray ends this far (m) short of ``range_max``.
INF_RAY_EPSILON = 1e-4


def scan_angles(scan: LaserScan) -> np.ndarray:
    """(N,) float64 radians of each ray, in the scan frame (x forward, y left, z up)."""
    n = len(scan.ranges)
    return float(scan.angle_min) + np.arange(n, dtype=np.float64) * float(scan.angle_increment)


def _effective_ranges(scan: LaserScan, inf_is_valid: bool) -> tuple[np.ndarray, np.ndarray]:
    """(ranges float64 with +inf rewritten when inf_is_valid, keep mask) per ROS rules."""
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    if inf_is_valid:
        r = np.where(np.isposinf(r), float(scan.range_max) - INF_RAY_EPSILON, r)
    with np.errstate(invalid="ignore"):
        keep = (r >= float(scan.range_min)) & (r < float(scan.range_max))
    return r, keep


def scan_to_points(scan: LaserScan, *, inf_is_valid: bool = False) -> np.ndarray:
    """Project a scan: (N, 3) float32 metres in ``scan.frame_id``, z = 0, in ray order.

    NaN, ``-inf`` and out-of-range rays are dropped; ``+inf`` rays are dropped too unless
    ``inf_is_valid``, when they end ``1e-4`` m short of ``range_max`` (nav2's clearing rays).
    """
    r, keep = _effective_ranges(scan, inf_is_valid)
    a = scan_angles(scan)[keep]
    rk = r[keep]
    out = np.zeros((len(rk), 3), dtype=np.float32)
    out[:, 0] = rk * np.cos(a)
    out[:, 1] = rk * np.sin(a)
    return out


class ScanRays(NamedTuple):
    """Rays of one scan for mark-and-clear costmaps, in ray order.

    ``endpoints``: (M, 3) float32 metres in the scan frame; ``hit``: (M,) bool, True where the
    ray ended on an obstacle (a real return) and False for an ``+inf`` ray cut at
    ``range_max`` (clear along it, mark nothing); ``ray_index``: (M,) int64 index in ``ranges``.
    """

    endpoints: np.ndarray
    hit: np.ndarray
    ray_index: np.ndarray


def scan_rays(scan: LaserScan, *, inf_is_valid: bool = True) -> ScanRays:
    """Every usable ray of a scan with its end point and whether it hit something.

    Same keep rules as :func:`scan_to_points`; rays that were ``+inf`` (only kept when
    ``inf_is_valid``) come back with ``hit = False``.
    """
    raw = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    r, keep = _effective_ranges(scan, inf_is_valid)
    index = np.flatnonzero(keep)
    a = scan_angles(scan)[index]
    rk = r[index]
    ends = np.zeros((len(index), 3), dtype=np.float32)
    ends[:, 0] = rk * np.cos(a)
    ends[:, 1] = rk * np.sin(a)
    hit = ~np.isposinf(raw[index])
    return ScanRays(ends, hit, index.astype(np.int64))


# --------------------------------------------------------------------------------------------
# PointCloud2
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PointField:
    """``sensor_msgs/msg/PointField``: ``datatype`` is one of the ``PointField`` constants."""

    name: str
    offset: int
    datatype: int
    count: int = 1


#: ``sensor_msgs/msg/PointField`` datatype constant → numpy type character.
POINTFIELD_DTYPES: dict[int, str] = {
    1: "i1",  # INT8
    2: "u1",  # UINT8
    3: "i2",  # INT16
    4: "u2",  # UINT16
    5: "i4",  # INT32
    6: "u4",  # UINT32
    7: "f4",  # FLOAT32
    8: "f8",  # FLOAT64
}


class CloudArrays(NamedTuple):
    """A decoded cloud: ``xyz`` (N, 3) float32; ``intensity`` (N,) float32 or None;
    ``rgb`` (N, 3) uint8 or None. N = width * height, row-major; NaN points are kept."""

    xyz: np.ndarray
    intensity: np.ndarray | None
    rgb: np.ndarray | None


_INTENSITY_NAMES = ("intensity", "intensities", "i", "reflectivity")
_RGB_NAMES = ("rgb", "rgba")


def pointcloud2_to_arrays(
    fields: Sequence[PointField],
    point_step: int,
    row_step: int,
    width: int,
    height: int,
    is_bigendian: bool,
    data: bytes | bytearray | memoryview,
) -> CloudArrays:
    """Decode a ``PointCloud2`` buffer of any layout.

    Fields may sit at any offset with padding between them and at the end of each point
    (``point_step``) and row (``row_step``); any ``PointField`` numeric type; either byte
    order. ``rgb``/``rgba`` may be a packed float32 or uint32 (PCL's ``0x00RRGGBB``).
    Raises ``ValueError`` naming the field when the layout does not fit the buffer, two of
    the fields read overlap, or ``x``, ``y``, ``z`` are missing.
    """
    by_name = {f.name: f for f in fields}
    missing = [n for n in ("x", "y", "z") if n not in by_name]
    if missing:
        have = ", ".join(f.name for f in fields) or "none"
        raise ValueError(f"fields: expected x, y, z; missing {', '.join(missing)} (have {have})")
    width, height, point_step, row_step = int(width), int(height), int(point_step), int(row_step)
    if width < 0 or height < 0:
        raise ValueError(f"width/height: expected >= 0, got {width} x {height}")
    n = width * height
    if n and point_step <= 0:
        raise ValueError(f"point_step: expected > 0, got {point_step}")
    if height > 1 and row_step < width * point_step:
        raise ValueError(
            f"row_step: expected >= width * point_step = {width * point_step}, got {row_step}"
        )
    needed = (height - 1) * row_step + width * point_step if n else 0
    if len(data) < needed:
        raise ValueError(
            f"data: expected at least {needed} bytes for {width} x {height} points "
            f"(point_step {point_step}, row_step {row_step}), got {len(data)}"
        )
    order = ">" if is_bigendian else "<"
    wanted = ["x", "y", "z"]
    wanted += [name for name in _INTENSITY_NAMES if name in by_name][:1]
    wanted += [name for name in _RGB_NAMES if name in by_name][:1]
    names, formats, offsets = [], [], []
    spans: dict[str, tuple[int, int]] = {}  # name -> (offset, bytes) of the fields read
    for name in wanted:
        f = by_name[name]
        code = POINTFIELD_DTYPES.get(int(f.datatype))
        if code is None:
            raise ValueError(f"field {name!r}: unknown PointField datatype {f.datatype}")
        size = int(code[1])
        if f.offset < 0 or f.offset + size * max(int(f.count), 1) > point_step:
            raise ValueError(
                f"field {name!r}: offset {f.offset} + {size * max(int(f.count), 1)} bytes "
                f"does not fit point_step {point_step}"
            )
        for other, (o_off, o_size) in spans.items():
            # Two fields sharing bytes read each other's values: a broken layout, not data.
            if f.offset < o_off + o_size and o_off < f.offset + size * max(int(f.count), 1):
                raise ValueError(
                    f"fields {other!r} (offset {o_off}, {o_size} bytes) and {name!r} (offset "
                    f"{f.offset}, {size * max(int(f.count), 1)} bytes) overlap"
                )
        spans[name] = (int(f.offset), size * max(int(f.count), 1))
        names.append(name)
        formats.append(order + code)
        offsets.append(int(f.offset))
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": max(point_step, 1)}
    )
    if n == 0:
        return CloudArrays(np.zeros((0, 3), np.float32), None, None)
    buf = np.frombuffer(data, dtype=np.uint8, count=needed)
    # Strided view: rows row_step apart, points point_step apart; row padding is skipped.
    rec = np.ndarray(
        shape=(height, width), dtype=dtype, buffer=buf, offset=0, strides=(row_step, point_step)
    ).reshape(-1)
    xyz = np.empty((n, 3), dtype=np.float32)
    xyz[:, 0] = rec["x"]
    xyz[:, 1] = rec["y"]
    xyz[:, 2] = rec["z"]
    intensity = None
    rgb = None
    for name in names[3:]:
        if name in _INTENSITY_NAMES:
            intensity = np.asarray(rec[name], dtype=np.float32).copy()
        else:
            rgb = _unpack_rgb(rec[name])
    return CloudArrays(xyz, intensity, rgb)


def _unpack_rgb(values: np.ndarray) -> np.ndarray:
    """(N,) packed colour (float32 bits or uint32 ``0x00RRGGBB``) → (N, 3) uint8 RGB."""
    v = np.ascontiguousarray(values)
    if v.dtype.kind == "f" and v.dtype.itemsize == 4:
        packed = v.astype(v.dtype.newbyteorder("=")).view(np.uint32)
    else:
        packed = v.astype(np.uint32)
    out = np.empty((len(packed), 3), dtype=np.uint8)
    out[:, 0] = (packed >> 16) & 0xFF
    out[:, 1] = (packed >> 8) & 0xFF
    out[:, 2] = packed & 0xFF
    return out
