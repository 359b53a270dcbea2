"""Pure functions from stereoviz dataclasses to plain ROS 2 message dicts.

Each ``encode_*`` returns a dict with exactly the fields of its message type (nested dicts for
nested messages), ready for ``RecordingWriter.write`` (``stereoviz.io.cdr_encode``) and also
accepted by mcap_ros2's serializer. Large arrays stay numpy arrays (``tobytes()`` for uint8
payloads), so encoding never loops over pixels or points in Python.

Stamps are integer nanoseconds ↔ ``builtin_interfaces/Time {sec, nanosec}``. Frames follow REP
103/105. Colours are floats in [0, 1], (r, g, b) or (r, g, b, a).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from stereoviz.errors import RecordingError
from stereoviz.types import (
    BoxAnnotation,
    CameraInfo,
    Cylinder,
    Detection,
    GroundTruthObject,
    ImageFrame,
    LaserScan,
    Odometry,
    PointCloud,
    Transform,
)

Message = dict[str, Any]
Colour = tuple[float, float, float, float]

# Schema names, as rosbag2 writes them.
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
ODOMETRY = "nav_msgs/msg/Odometry"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
DETECTION2D_ARRAY = "vision_msgs/msg/Detection2DArray"
IMAGE_ANNOTATIONS = "foxglove_msgs/msg/ImageAnnotations"

# visualization_msgs/msg/Marker constants.
MARKER_CUBE = 1
MARKER_CYLINDER = 3
MARKER_ADD = 0
MARKER_DELETEALL = 3
# foxglove_msgs/msg/PointsAnnotation constants.
POINTS_LINE_LOOP = 2
# sensor_msgs/msg/PointField constants.
POINTFIELD_FLOAT32 = 7

# Tableau-10: distinct, readable on dark and light backgrounds.
_PALETTE: tuple[tuple[float, float, float], ...] = tuple(
    (int(h[0:2], 16) / 255.0, int(h[2:4], 16) / 255.0, int(h[4:6], 16) / 255.0)
    for h in (
        "1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd",
        "8c564b", "e377c2", "7f7f7f", "bcbd22", "17becf",
    )
)  # fmt: skip

_NS_PER_S = 1_000_000_000


# --------------------------------------------------------------------------------------------
# Stamps, headers, small geometry
# --------------------------------------------------------------------------------------------


def stamp_to_time(stamp_ns: int) -> dict[str, int]:
    """Integer nanoseconds → ``builtin_interfaces/Time``; ``nanosec`` is always in [0, 1e9)."""
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return {"sec": sec, "nanosec": nanosec}


def time_to_ns(sec: int, nanosec: int) -> int:
    """``builtin_interfaces/Time`` (or Duration) → integer nanoseconds."""
    return int(sec) * _NS_PER_S + int(nanosec)


def header(stamp_ns: int, frame_id: str) -> Message:
    """``std_msgs/msg/Header``."""
    return {"stamp": stamp_to_time(stamp_ns), "frame_id": frame_id}


# Element types whose float() is the value np.asarray(..., dtype=float64) gives (exact widening
# or the same round-to-nearest), so tuples of them skip numpy: a Marker has three such vectors.
_PLAIN_NUMBERS = frozenset({float, int, np.float64, np.float32})


def _components(v: Any, n: int) -> list[float]:
    """``n`` floats of a vector given as a tuple/list of numbers or any array-like of size n."""
    t = type(v)
    if (t is tuple or t is list) and len(v) == n:
        if all(type(c) in _PLAIN_NUMBERS for c in v):
            return [float(c) for c in v]
    elif t is np.ndarray and v.dtype == np.float64 and v.shape == (n,):
        return v.tolist()  # type: ignore[no-any-return]
    return [float(c) for c in np.asarray(v, dtype=np.float64).reshape(n)]


def _vector3(v: Any) -> dict[str, float]:
    x, y, z = _components(v, 3)
    return {"x": x, "y": y, "z": z}


def _quaternion(q: Any) -> dict[str, float]:
    x, y, z, w = _components(q, 4)
    return {"x": x, "y": y, "z": z, "w": w}


def _pose(position: Any, orientation: Any = (0.0, 0.0, 0.0, 1.0)) -> Message:
    return {"position": _vector3(position), "orientation": _quaternion(orientation)}


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Rotation about +z by ``yaw`` radians as (x, y, z, w)."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def class_colour(name: str) -> tuple[float, float, float]:
    """A stable colour for a class name (the same in every run and process)."""
    return _PALETTE[zlib.crc32(name.encode("utf-8")) % len(_PALETTE)]


def _rgba(colour: Sequence[float], what: str, alpha: float = 1.0) -> Colour:
    values = [float(c) for c in colour]
    if len(values) == 3:
        values.append(alpha)
    if len(values) != 4 or not all(0.0 <= c <= 1.0 for c in values):
        raise RecordingError(f"{what}: expected (r, g, b[, a]) floats in [0, 1], found {colour!r}")
    return (values[0], values[1], values[2], values[3])


def _colours(
    colours: Sequence[float] | Sequence[Sequence[float]] | None,
    count: int,
    fallback: Sequence[tuple[float, float, float]],
    what: str,
    alpha: float = 1.0,
) -> list[Colour]:
    """One RGBA per item from None (``fallback``), a single colour, or a list of colours."""
    if colours is None:
        return [_rgba(c, what, alpha) for c in fallback]
    if len(colours) in (3, 4) and all(isinstance(c, (int, float, np.number)) for c in colours):
        single = _rgba(colours, what, alpha)  # type: ignore[arg-type]
        return [single] * count
    if len(colours) != count:
        raise RecordingError(
            f"{what}: expected one colour per item ({count}), found {len(colours)}"
        )
    return [_rgba(c, f"{what}[{i}]", alpha) for i, c in enumerate(colours)]  # type: ignore[arg-type]


def _colour_dict(c: Colour) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


# --------------------------------------------------------------------------------------------
# Sensor data
# --------------------------------------------------------------------------------------------

# encoding -> (channels, dtype)
_IMAGE_LAYOUTS: dict[str, tuple[int, str]] = {
    "rgb8": (3, "u1"),
    "bgr8": (3, "u1"),
    "rgba8": (4, "u1"),
    "bgra8": (4, "u1"),
    "mono8": (1, "u1"),
    "8UC1": (1, "u1"),
    "mono16": (1, "<u2"),
    "16UC1": (1, "<u2"),
    "32FC1": (1, "<f4"),
}


def _natural_encoding(frame: ImageFrame) -> str:
    data = frame.data
    if data.ndim == 3 and data.shape[2] == 3 and data.dtype == np.uint8:
        return "rgb8"
    if data.ndim == 2 and data.dtype == np.uint8:
        return "8UC1" if frame.encoding == "8UC1" else "mono8"
    if data.ndim == 2 and data.dtype == np.uint16:
        return frame.encoding if frame.encoding in ("mono16", "16UC1") else "16UC1"
    if data.ndim == 2 and data.dtype == np.float32:
        return "32FC1"
    raise RecordingError(
        f"image in frame {frame.frame_id!r}: expected (H, W, 3) uint8 RGB, (H, W) uint8, uint16 "
        f"or float32 data, found {data.dtype} of shape {data.shape}"
    )


def _rgb_to_mono8(rgb: np.ndarray) -> np.ndarray:
    # OpenCV 5's fixed-point RGB2GRAY (BT.601 weights 0.299, 0.587, 0.114 in Q15), so results
    # are those of cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).
    r, g, b = (rgb[..., i].astype(np.uint32) for i in range(3))
    return ((r * 9798 + g * 19235 + b * 3735 + 16384) >> 15).astype(np.uint8)


def encode_image(frame: ImageFrame, encoding: str | None = None) -> Message:
    """``sensor_msgs/msg/Image`` from a decoded frame.

    ``frame.data`` is (H, W, 3) uint8 RGB, (H, W) uint8, (H, W) uint16 or (H, W) float32.
    ``encoding`` is the wire encoding (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``,
    ``8UC1``, ``mono16``, ``16UC1``, ``32FC1``); None keeps the data's own layout (``rgb8`` for
    colour, ``mono8``/``8UC1`` for 8-bit grey, ``16UC1``/``mono16`` for 16-bit, ``32FC1`` for
    float; the frame's own ``encoding`` picks between the two equivalent names).
    Colour → ``mono8`` uses OpenCV's BT.601 conversion; grey → ``rgb8``/``bgr8`` replicates.
    """
    natural = _natural_encoding(frame)
    enc = natural if encoding is None else encoding
    if enc not in _IMAGE_LAYOUTS:
        raise RecordingError(
            f"image in frame {frame.frame_id!r}: unsupported encoding {enc!r}; "
            f"expected one of {', '.join(_IMAGE_LAYOUTS)}"
        )
    data = frame.data
    channels, dtype = _IMAGE_LAYOUTS[enc]
    if natural == "rgb8":
        if enc in ("mono8", "8UC1"):
            pixels = _rgb_to_mono8(data)
        elif enc == "rgb8":
            pixels = data
        elif enc == "bgr8":
            pixels = data[..., ::-1]
        elif enc in ("rgba8", "bgra8"):
            rgb = data if enc == "rgba8" else data[..., ::-1]
            pixels = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)
        else:
            pixels = None
    elif natural in ("mono8", "8UC1"):
        if enc in ("mono8", "8UC1"):
            pixels = data
        elif enc in ("rgb8", "bgr8"):
            pixels = np.repeat(data[..., None], 3, axis=2)
        else:
            pixels = None
    elif natural in ("mono16", "16UC1"):
        pixels = data if enc in ("mono16", "16UC1") else None
    else:
        pixels = data if enc == "32FC1" else None
    if pixels is None:
        raise RecordingError(
            f"image in frame {frame.frame_id!r}: cannot encode {data.dtype} data of shape "
            f"{data.shape} as {enc!r}"
        )
    pixels = np.ascontiguousarray(pixels, dtype=dtype)
    height, width = int(pixels.shape[0]), int(pixels.shape[1])
    return {
        "header": header(frame.stamp_ns, frame.frame_id),
        "height": height,
        "width": width,
        "encoding": enc,
        "is_bigendian": 0,
        "step": width * channels * pixels.dtype.itemsize,
        "data": pixels.tobytes(),
    }


_MAGIC = {"jpeg": b"\xff\xd8\xff", "png": b"\x89PNG\r\n\x1a\n"}


def encode_compressed_image(
    stamp_ns: int, frame_id: str, data: bytes, fmt: str = "jpeg"
) -> Message:
    """``sensor_msgs/msg/CompressedImage`` holding an already encoded JPEG or PNG.

    ``fmt`` is ``jpeg`` or ``png`` (the ``format`` Foxglove, RViz and image_transport read);
    ``data`` must start with that format's signature.
    """
    if fmt not in _MAGIC:
        raise RecordingError(
            f"compressed image in frame {frame_id!r}: format must be 'jpeg' or 'png', found {fmt!r}"
        )
    payload = bytes(data)
    if not payload.startswith(_MAGIC[fmt]):
        raise RecordingError(
            f"compressed image in frame {frame_id!r}: data does not start with the {fmt} "
            f"signature (found {payload[:8].hex() or 'no bytes'})"
        )
    return {"header": header(stamp_ns, frame_id), "format": fmt, "data": payload}


def _flat(matrix: np.ndarray, size: int, what: str) -> np.ndarray:
    arr = np.asarray(matrix, dtype=np.float64).reshape(-1)
    if arr.size != size:
        raise RecordingError(f"{what}: expected {size} values, found {arr.size}")
    return arr


def encode_camera_info(info: CameraInfo) -> Message:
    """``sensor_msgs/msg/CameraInfo``; K, R, P are written row-major, ROI left full-frame (0)."""
    where = f"camera info of frame {info.frame_id!r}"
    return {
        "header": header(info.stamp_ns, info.frame_id),
        "height": int(info.height),
        "width": int(info.width),
        "distortion_model": info.distortion_model,
        "d": np.asarray(info.D, dtype=np.float64).reshape(-1),
        "k": _flat(info.K, 9, f"{where}, K"),
        "r": _flat(info.R, 9, f"{where}, R"),
        "p": _flat(info.P, 12, f"{where}, P"),
        "binning_x": int(info.binning_x),
        "binning_y": int(info.binning_y),
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def encode_laser_scan(scan: LaserScan) -> Message:
    """``sensor_msgs/msg/LaserScan``; ranges/intensities as float32 arrays."""
    return {
        "header": header(scan.stamp_ns, scan.frame_id),
        "angle_min": float(scan.angle_min),
        "angle_max": float(scan.angle_max),
        "angle_increment": float(scan.angle_increment),
        "time_increment": float(scan.time_increment),
        "scan_time": float(scan.scan_time),
        "range_min": float(scan.range_min),
        "range_max": float(scan.range_max),
        "ranges": np.asarray(scan.ranges, dtype=np.float32).reshape(-1),
        "intensities": np.asarray(scan.intensities, dtype=np.float32).reshape(-1),
    }


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 → (N,) uint32 ``0x00RRGGBB``: the bits PCL and RViz read as the ``rgb`` float.

    The alpha byte stays 0 so no packed value is a float NaN (NaNs may be canonicalised).
    """
    c = np.asarray(rgb, dtype=np.uint8).astype(np.uint32)
    return (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]


def encode_point_cloud(cloud: PointCloud) -> Message:
    """``sensor_msgs/msg/PointCloud2``, unordered (height 1), little-endian, packed fields.

    Fields: ``x, y, z`` float32, then ``intensity`` float32 if present, then ``rgb`` (packed
    ``0x00RRGGBB`` in a FLOAT32 field, as PCL/RViz do) if present. ``is_dense`` is True when
    every x, y, z is finite.
    """
    where = f"point cloud in frame {cloud.frame_id!r}"
    xyz = np.asarray(cloud.xyz, dtype=np.float32)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise RecordingError(f"{where}: expected xyz of shape (N, 3), found {xyz.shape}")
    n = xyz.shape[0]
    names = ["x", "y", "z"]
    formats = ["<f4", "<f4", "<f4"]
    if cloud.intensity is not None:
        intensity = np.asarray(cloud.intensity, dtype=np.float32).reshape(-1)
        if intensity.size != n:
            raise RecordingError(f"{where}: expected {n} intensities, found {intensity.size}")
        names.append("intensity")
        formats.append("<f4")
    if cloud.rgb is not None:
        rgb = np.asarray(cloud.rgb)
        if rgb.shape != (n, 3):
            raise RecordingError(f"{where}: expected rgb of shape ({n}, 3), found {rgb.shape}")
        names.append("rgb")
        formats.append("<u4")  # the packed bits; declared FLOAT32 below, as PCL does
    if len(names) == 3:
        # Packed x, y, z records are the rows of the C-order (N, 3) float32 array: one copy.
        data = xyz.astype("<f4", copy=False).tobytes()
    else:
        points = np.empty(n, dtype=np.dtype({"names": names, "formats": formats}))
        points["x"], points["y"], points["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        if cloud.intensity is not None:
            points["intensity"] = intensity
        if cloud.rgb is not None:
            points["rgb"] = pack_rgb(rgb)
        data = points.tobytes()
    point_step = 4 * len(names)
    return {
        "header": header(cloud.stamp_ns, cloud.frame_id),
        "height": 1,
        "width": n,
        "fields": [
            {"name": name, "offset": 4 * i, "datatype": POINTFIELD_FLOAT32, "count": 1}
            for i, name in enumerate(names)
        ],
        "is_bigendian": False,
        "point_step": point_step,
        "row_step": point_step * n,
        "data": data,
        "is_dense": bool(np.isfinite(xyz).all()),
    }


def encode_transform(t: Transform) -> Message:
    """``geometry_msgs/msg/TransformStamped`` (pose of ``child`` in ``parent``)."""
    return {
        "header": header(t.stamp_ns, t.parent),
        "child_frame_id": t.child,
        "transform": {"translation": _vector3(t.translation), "rotation": _quaternion(t.rotation)},
    }


def encode_tf(transforms: Sequence[Transform]) -> Message:
    """``tf2_msgs/msg/TFMessage`` (write static ones on ``/tf_static``, the others on ``/tf``)."""
    return {"transforms": [encode_transform(t) for t in transforms]}


def encode_odometry(odom: Odometry) -> Message:
    """``nav_msgs/msg/Odometry``; covariances are zero (unknown), as Odometry carries none."""
    return {
        "header": header(odom.stamp_ns, odom.frame_id),
        "child_frame_id": odom.child_frame_id,
        "pose": {
            "pose": _pose(odom.position, odom.orientation),
            "covariance": np.zeros(36, dtype=np.float64),
        },
        "twist": {
            "twist": {"linear": _vector3(odom.linear), "angular": _vector3(odom.angular)},
            "covariance": np.zeros(36, dtype=np.float64),
        },
    }


# --------------------------------------------------------------------------------------------
# Maps and annotations
# --------------------------------------------------------------------------------------------


def encode_occupancy_grid(
    data: np.ndarray,
    resolution: float,
    origin: tuple[float, float, float],
    stamp_ns: int,
    frame_id: str = "map",
) -> Message:
    """``nav_msgs/msg/OccupancyGrid``.

    ``data``: (H, W) integer costs, 0…100 or -1 (unknown), row-major from the origin cell:
    ``data[row, col]`` is the cell at ``origin + (col + 0.5, row + 0.5) * resolution`` in the
    map's own axes. ``resolution``: metres per cell. ``origin``: (x, y, yaw) of the bottom-left
    corner of cell (0, 0) in ``frame_id`` (map_server's ``origin``).
    """
    grid = np.asarray(data)
    if grid.ndim != 2 or grid.dtype.kind not in "iu":
        raise RecordingError(
            f"occupancy grid in frame {frame_id!r}: expected a 2-D integer array, found "
            f"{grid.dtype} of shape {grid.shape}"
        )
    # Integers in [-1, 100] are exactly the valid costs: two reductions instead of five masks.
    if grid.size and not (int(grid.min()) >= -1 and int(grid.max()) <= 100):
        bad = (grid != -1) & ((grid < 0) | (grid > 100))
        r, c = (int(i) for i in np.argwhere(bad)[0])
        raise RecordingError(
            f"occupancy grid in frame {frame_id!r}: expected values in 0..100 or -1, found "
            f"{int(grid[r, c])} at row {r}, column {c}"
        )
    if not resolution > 0 or not math.isfinite(resolution):
        raise RecordingError(
            f"occupancy grid in frame {frame_id!r}: expected resolution > 0, found {resolution}"
        )
    ox, oy, yaw = (float(v) for v in origin)
    height, width = grid.shape
    return {
        "header": header(stamp_ns, frame_id),
        "info": {
            "map_load_time": stamp_to_time(stamp_ns),
            "resolution": float(resolution),
            "width": int(width),
            "height": int(height),
            "origin": _pose((ox, oy, 0.0), yaw_to_quaternion(yaw)),
        },
        "data": np.ascontiguousarray(grid, dtype=np.int8).reshape(-1),
    }


def _marker(
    *,
    stamp_ns: int,
    frame_id: str,
    ns: str,
    marker_id: int,
    marker_type: int,
    action: int,
    position: Any,
    orientation: Any,
    scale: Any,
    colour: Colour,
    text: str = "",
) -> Message:
    """A complete ``visualization_msgs/msg/Marker`` dict (lifetime 0: lives until replaced)."""
    return {
        "header": header(stamp_ns, frame_id),
        "ns": ns,
        "id": int(marker_id),
        "type": marker_type,
        "action": action,
        "pose": _pose(position, orientation),
        "scale": _vector3(scale),
        "color": _colour_dict(colour),
        "lifetime": {"sec": 0, "nanosec": 0},
        "frame_locked": False,
        "points": [],
        "colors": [],
        "texture_resource": "",
        "texture": {"header": header(0, ""), "format": "", "data": b""},
        "uv_coordinates": [],
        "text": text,
        "mesh_resource": "",
        "mesh_file": {"filename": "", "data": b""},
        "mesh_use_embedded_materials": False,
    }


def encode_ground_truth_markers(
    objects: Sequence[GroundTruthObject], stamp_ns: int, *, alpha: float = 0.5
) -> Message:
    """``visualization_msgs/msg/MarkerArray``: one CYLINDER or CUBE per object.

    ``ns`` = class name, ``id`` = object id, pose and scale (full extent) from the object,
    colour from the class (``class_colour``) with ``alpha``, ``text`` = ``lidar_visible=1|0``.
    """
    markers = []
    for obj in objects:
        if obj.shape == "cylinder":
            marker_type = MARKER_CYLINDER
        elif obj.shape == "box":
            marker_type = MARKER_CUBE
        else:
            raise RecordingError(
                f"ground-truth object {obj.object_id}: shape must be 'cylinder' or 'box', "
                f"found {obj.shape!r}"
            )
        markers.append(
            _marker(
                stamp_ns=stamp_ns,
                frame_id=obj.frame_id,
                ns=obj.class_name,
                marker_id=obj.object_id,
                marker_type=marker_type,
                action=MARKER_ADD,
                position=obj.position,
                orientation=obj.orientation,
                scale=obj.size,
                colour=_rgba(class_colour(obj.class_name), "class colour", alpha),
                text=f"lidar_visible={1 if obj.lidar_visible else 0}",
            )
        )
    return {"markers": markers}


def encode_marker_array_cylinders(
    cylinders: Sequence[Cylinder],
    stamp_ns: int,
    colours: Sequence[float] | Sequence[Sequence[float]] | None = None,
    *,
    alpha: float = 0.6,
    ns: str = "stereo_cylinders",
    clear_previous: bool = False,
) -> Message:
    """``visualization_msgs/msg/MarkerArray`` of CYLINDER markers, ids 0…N-1 in namespace ``ns``.

    A ``Cylinder`` stands on the floor: the marker (centred) is lifted by half its height;
    scale is (2r, 2r, h); ``text`` is the label. ``colours``: None (colour by label), one colour,
    or one per cylinder. ``clear_previous`` prepends a DELETEALL for ``ns`` so markers of a
    previous frame with more cylinders disappear in RViz/Foxglove.
    """
    fallback = [class_colour(c.label or ns) for c in cylinders]
    rgba = _colours(colours, len(cylinders), fallback, "cylinder colours", alpha)
    markers = []
    if clear_previous:
        frame = cylinders[0].frame_id if cylinders else "odom"
        markers.append(
            _marker(
                stamp_ns=stamp_ns, frame_id=frame, ns=ns, marker_id=0, marker_type=MARKER_CYLINDER,
                action=MARKER_DELETEALL, position=(0, 0, 0), orientation=(0, 0, 0, 1),
                scale=(1, 1, 1), colour=(0.0, 0.0, 0.0, 0.0),
            )
        )  # fmt: skip
    for i, (cyl, colour) in enumerate(zip(cylinders, rgba, strict=True)):
        cx, cy, cz = (float(v) for v in np.asarray(cyl.center, dtype=np.float64).reshape(3))
        markers.append(
            _marker(
                stamp_ns=stamp_ns,
                frame_id=cyl.frame_id,
                ns=ns,
                marker_id=i,
                marker_type=MARKER_CYLINDER,
                action=MARKER_ADD,
                position=(cx, cy, cz + cyl.height / 2.0),
                orientation=(0.0, 0.0, 0.0, 1.0),
                scale=(2.0 * cyl.radius, 2.0 * cyl.radius, cyl.height),
                colour=colour,
                text=cyl.label,
            )
        )
    return {"markers": markers}


def _detection2d(
    stamp_ns: int,
    frame_id: str,
    box: tuple[float, float, float, float],
    class_id: str,
    score: float,
    det_id: str,
) -> Message:
    x1, y1, x2, y2 = (float(v) for v in box)
    return {
        "header": header(stamp_ns, frame_id),
        "results": [
            {
                "hypothesis": {"class_id": class_id, "score": float(score)},
                "pose": {
                    "pose": _pose((0.0, 0.0, 0.0)),
                    "covariance": np.zeros(36, dtype=np.float64),
                },
            }
        ],
        "bbox": {
            "center": {"position": {"x": (x1 + x2) / 2.0, "y": (y1 + y2) / 2.0}, "theta": 0.0},
            "size_x": x2 - x1,
            "size_y": y2 - y1,
        },
        "id": det_id,
    }


def encode_box_annotations(boxes: Sequence[BoxAnnotation], stamp_ns: int, frame_id: str) -> Message:
    """``vision_msgs/msg/Detection2DArray`` of true boxes: ``id`` = object id, class_id = class
    name, score = 1 - occlusion (visible fraction)."""
    return {
        "header": header(stamp_ns, frame_id),
        "detections": [
            _detection2d(
                stamp_ns, frame_id, b.box, b.class_name, 1.0 - float(b.occlusion), str(b.object_id)
            )
            for b in boxes
        ],
    }


def encode_detections(detections: Sequence[Detection], stamp_ns: int, frame_id: str) -> Message:
    """``vision_msgs/msg/Detection2DArray`` of detector output: class_id = class name, the
    detector's score, empty ``id`` (detections are not tracked)."""
    return {
        "header": header(stamp_ns, frame_id),
        "detections": [
            _detection2d(stamp_ns, frame_id, d.box, d.class_name, d.score, "") for d in detections
        ],
    }


def encode_image_annotations(
    boxes: Sequence[tuple[float, float, float, float]],
    labels: Sequence[str] | None,
    colours: Sequence[float] | Sequence[Sequence[float]] | None,
    stamp_ns: int,
    *,
    thickness: float = 2.0,
    font_size: float = 14.0,
) -> Message:
    """``foxglove_msgs/msg/ImageAnnotations``: each box (x1, y1, x2, y2 pixels) as a LINE_LOOP
    outline, each label as a text annotation anchored at the box's top-left corner.

    ``labels``: one per box or None. ``colours``: None (by label, else the first palette
    colour), one colour, or one per box. Label text is black or white, whichever reads better
    on the box colour used as its background.
    """
    n = len(boxes)
    if labels is not None and len(labels) != n:
        raise RecordingError(
            f"image annotations: expected one label per box ({n}), found {len(labels)}"
        )
    fallback = [class_colour(labels[i]) if labels is not None else _PALETTE[0] for i in range(n)]
    rgba = _colours(colours, n, fallback, "annotation colours")
    time = stamp_to_time(stamp_ns)
    points = []
    texts = []
    for i, (box, colour) in enumerate(zip(boxes, rgba, strict=True)):
        x1, y1, x2, y2 = (float(v) for v in box)
        points.append(
            {
                "timestamp": time,
                "type": POINTS_LINE_LOOP,
                "points": [{"x": x, "y": y} for x, y in ((x1, y1), (x2, y1), (x2, y2), (x1, y2))],
                "outline_color": _colour_dict(colour),
                "outline_colors": [],
                "fill_color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0},
                "thickness": float(thickness),
            }
        )
        if labels is not None:
            luminance = 0.299 * colour[0] + 0.587 * colour[1] + 0.114 * colour[2]
            ink = 0.0 if luminance > 0.5 else 1.0
            texts.append(
                {
                    "timestamp": time,
                    "position": {"x": x1, "y": y1},
                    "text": labels[i],
                    "font_size": float(font_size),
                    "text_color": {"r": ink, "g": ink, "b": ink, "a": 1.0},
                    "background_color": _colour_dict((colour[0], colour[1], colour[2], 0.8)),
                }
            )
    return {"circles": [], "points": points, "labels": texts}


__all__ = [
    "CAMERA_INFO",
    "COMPRESSED_IMAGE",
    "DETECTION2D_ARRAY",
    "IMAGE",
    "IMAGE_ANNOTATIONS",
    "LASER_SCAN",
    "MARKER_ARRAY",
    "OCCUPANCY_GRID",
    "ODOMETRY",
    "POINT_CLOUD2",
    "TF_MESSAGE",
    "class_colour",
    "encode_box_annotations",
    "encode_camera_info",
    "encode_compressed_image",
    "encode_detections",
    "encode_ground_truth_markers",
    "encode_image",
    "encode_image_annotations",
    "encode_laser_scan",
    "encode_marker_array_cylinders",
    "encode_occupancy_grid",
    "encode_odometry",
    "encode_point_cloud",
    "encode_tf",
    "encode_transform",
    "header",
    "pack_rgb",
    "stamp_to_time",
    "time_to_ns",
    "yaw_to_quaternion",
]
