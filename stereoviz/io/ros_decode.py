"""Decoded ROS 2 messages (``mcap_ros2`` namespace objects) → stereoviz dataclasses.

This is the boundary: nothing past :mod:`stereoviz.io` sees a ROS namespace. Every converter
checks the fields it uses against what the message claims (an ``Image`` whose ``data`` is
shorter than ``height * step``, an unknown encoding, a ``CameraInfo.k`` without 9 numbers …)
and :func:`convert` turns any mismatch into one :class:`~stereoviz.errors.RecordingError`
naming the topic, the log time and the field.

Schema names are accepted with or without ``/msg/`` (``sensor_msgs/msg/Image`` and
``sensor_msgs/Image`` are the same type); :func:`normalize_schema` gives the short form.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Callable
from typing import Any

import numpy as np

from stereoviz.errors import RecordingError
from stereoviz.pipeline.scan import PointField, pointcloud2_to_arrays
from stereoviz.types import (
    BoxAnnotation,
    CameraInfo,
    GroundTruthObject,
    ImageFrame,
    LaserScan,
    Odometry,
    PointCloud,
    Transform,
)

IMAGE = "sensor_msgs/Image"
COMPRESSED_IMAGE = "sensor_msgs/CompressedImage"
CAMERA_INFO = "sensor_msgs/CameraInfo"
LASER_SCAN = "sensor_msgs/LaserScan"
POINT_CLOUD2 = "sensor_msgs/PointCloud2"
TF_MESSAGE = "tf2_msgs/TFMessage"
ODOMETRY = "nav_msgs/Odometry"
MARKER_ARRAY = "visualization_msgs/MarkerArray"
DETECTION2D_ARRAY = "vision_msgs/Detection2DArray"

IMAGE_SCHEMAS = (IMAGE, COMPRESSED_IMAGE)
LIDAR_SCHEMAS = (LASER_SCAN, POINT_CLOUD2)


class FieldError(ValueError):
    """A message field does not hold what the message type promises."""

    def __init__(self, field: str, expected: str, found: object):
        super().__init__(f"field {field!r}: expected {expected}, found {found}")


def normalize_schema(name: str) -> str:
    """``pkg/msg/Type`` → ``pkg/Type``; other names unchanged."""
    parts = name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    return name


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` → integer ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def cdr_header_stamp(data: bytes | memoryview) -> int | None:
    """Header stamp (ns) of a CDR message whose first field is ``std_msgs/Header``, read from
    the bytes without decoding the rest (fast: an image need not be touched). None when the
    buffer is too short or not plain CDR."""
    if len(data) < 12:
        return None
    kind = data[1]
    if data[0] != 0 or kind not in (0, 1):
        return None
    sec, nsec = struct.unpack_from("<iI" if kind == 1 else ">iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def _frame(frame_id: str) -> str:
    # tf2 rejects frame ids with a leading slash; ROS 1 era recordings still carry them.
    return frame_id[1:] if frame_id.startswith("/") else frame_id


def _floats(values: Any, field: str, n: int | None = None) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if n is not None and arr.size != n:
        raise FieldError(field, f"{n} numbers", f"{arr.size}")
    return arr


# --------------------------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------------------------

# encoding → (channels, numpy dtype of one channel)
_RAW_LAYOUT: dict[str, tuple[int, str]] = {
    "rgb8": (3, "u1"),
    "bgr8": (3, "u1"),
    "rgba8": (4, "u1"),
    "bgra8": (4, "u1"),
    "8UC3": (3, "u1"),
    "8UC4": (4, "u1"),
    "mono8": (1, "u1"),
    "8UC1": (1, "u1"),
    "mono16": (1, "u2"),
    "16UC1": (1, "u2"),
    "32FC1": (1, "f4"),
    "bayer_rggb8": (1, "u1"),
    "bayer_bggr8": (1, "u1"),
    "bayer_gbrg8": (1, "u1"),
    "bayer_grbg8": (1, "u1"),
    "uyvy": (2, "u1"),
    "yuv422": (2, "u1"),
    "yuyv": (2, "u1"),
    "yuv422_yuy2": (2, "u1"),
}


def _to_rgb(img: np.ndarray, encoding: str) -> np.ndarray:
    """Colour conversions to (H, W, 3) uint8 RGB (pure numpy where possible)."""
    if encoding in ("rgb8",):
        return img
    if encoding in ("bgr8", "8UC3"):
        return img[:, :, ::-1]
    if encoding == "rgba8":
        return img[:, :, :3]
    if encoding in ("bgra8", "8UC4"):
        return img[:, :, 2::-1]
    import cv2  # only for Bayer and YUV

    codes = {
        # OpenCV names Bayer patterns by the second row, hence the apparent swap (cv_bridge).
        "bayer_rggb8": cv2.COLOR_BayerBG2RGB,
        "bayer_bggr8": cv2.COLOR_BayerRG2RGB,
        "bayer_gbrg8": cv2.COLOR_BayerGR2RGB,
        "bayer_grbg8": cv2.COLOR_BayerGB2RGB,
        "uyvy": cv2.COLOR_YUV2RGB_UYVY,
        "yuv422": cv2.COLOR_YUV2RGB_UYVY,
        "yuyv": cv2.COLOR_YUV2RGB_YUYV,
        "yuv422_yuy2": cv2.COLOR_YUV2RGB_YUYV,
    }
    src = np.ascontiguousarray(img if img.ndim == 2 or img.shape[2] > 1 else img[:, :, 0])
    return cv2.cvtColor(src, codes[encoding])


def image_from_ros(msg: Any) -> ImageFrame:
    """``sensor_msgs/msg/Image`` → ImageFrame (colour as (H, W, 3) uint8 RGB; mono8 (H, W)
    uint8; mono16/16UC1 (H, W) uint16; 32FC1 (H, W) float32). Honours ``step`` (row padding)
    and ``is_bigendian``; the array owns its memory."""
    enc = str(msg.encoding)
    layout = _RAW_LAYOUT.get(enc)
    if layout is None:
        raise FieldError("encoding", f"one of {', '.join(_RAW_LAYOUT)}", repr(enc))
    channels, code = layout
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = int(code[1])
    row_bytes = w * channels * itemsize
    if channels == 2:  # packed 4:2:2 — two bytes per pixel
        row_bytes = w * 2
    if step < row_bytes:
        raise FieldError("step", f">= width * bytes per pixel = {row_bytes}", step)
    data = msg.data
    if len(data) < h * step:
        raise FieldError(
            "data", f"height*step = {h}*{step} = {h * step} bytes", f"{len(data)} bytes"
        )
    order = ">" if msg.is_bigendian and itemsize > 1 else "<"
    buf = np.frombuffer(data, dtype=np.uint8, count=h * step).reshape(h, step)[:, :row_bytes]
    if channels == 2:
        pixels = buf.reshape(h, w, 2)
    else:
        pixels = np.ascontiguousarray(buf).view(order + code).reshape(h, w, channels)
    if enc in ("mono8", "8UC1", "mono16", "16UC1", "32FC1"):
        out = pixels[:, :, 0].astype(pixels.dtype.newbyteorder("="), copy=True)
    elif enc.startswith("bayer_"):
        out = _to_rgb(pixels[:, :, 0], enc)
    else:
        # A copy: the result must not alias (read-only) message bytes.
        out = np.array(_to_rgb(pixels, enc), dtype=np.uint8, order="C", copy=True)
    return ImageFrame(stamp_to_ns(msg.header.stamp), _frame(msg.header.frame_id), enc, out)


# JPEG start-of-frame markers (baseline, extended, progressive, lossless; Huffman and arithmetic),
# whose segment holds the component count; DHT (C4), JPG (C8) and DAC (CC) share the range.
_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def jpeg_components(data: bytes) -> int | None:
    """Number of colour components a JPEG declares in its start-of-frame segment (1 grey, 3
    colour, 4 CMYK), or None when ``data`` is not a JPEG or the segment cannot be found.

    Walks the marker segments from SOI (each ``FF xx`` with a big-endian length) up to the
    first SOF, as a decoder does; padding ``FF`` bytes between segments are skipped."""
    n = len(data)
    if n < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    i = 2
    while i + 3 < n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # TEM, RSTn, SOI: no length
            i += 2
            continue
        if marker in (0xD9, 0xDA):  # EOI or start of scan before any SOF
            return None
        length = (data[i + 2] << 8) | data[i + 3]
        if marker in _SOF_MARKERS:
            # length(2) precision(1) height(2) width(2) components(1)
            return int(data[i + 9]) if length >= 8 and i + 9 < n else None
        i += 2 + length
    return None


def compressed_image_from_ros(msg: Any) -> ImageFrame:
    """``sensor_msgs/msg/CompressedImage`` (jpeg, png; image_transport format strings such as
    ``"bgr8; jpeg compressed bgr8"`` and ``"16UC1; compressedDepth png"``) → ImageFrame:
    colour (H, W, 3) uint8 RGB, grey (H, W) uint8, 16-bit PNG (H, W) uint16."""
    import cv2

    fmt = str(msg.format)
    low = fmt.lower()
    data = bytes(msg.data)
    if "compresseddepth" in low:
        data = data[12:]  # compressed_depth_image_transport's ConfigHeader precedes the PNG
    if "png" in low:
        encoding = "png"
    elif "jpeg" in low or "jpg" in low or not low:
        encoding = "jpeg"
    else:
        encoding = low.split(";")[0].strip()
    img = None
    if data:
        buf = np.frombuffer(data, dtype=np.uint8)
        if jpeg_components(data) == 3:
            # libjpeg writes RGB as cheaply as BGR: no channel swap afterwards (same pixels).
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR_RGB)
            if img is not None:
                return ImageFrame(
                    stamp_to_ns(msg.header.stamp), _frame(msg.header.frame_id), encoding, img
                )
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FieldError("data", f"a decodable {encoding} image", f"{len(data)} undecodable bytes")
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
        else:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        if img.dtype != np.uint8:  # 16-bit colour PNG: keep the 8 significant bits
            img = (img // 256).astype(np.uint8)
    return ImageFrame(stamp_to_ns(msg.header.stamp), _frame(msg.header.frame_id), encoding, img)


# --------------------------------------------------------------------------------------------
# Calibration, scans, clouds
# --------------------------------------------------------------------------------------------


def _attr(msg: Any, *names: str) -> Any:
    """First present attribute (ROS 2 lower-case ``k`` or ROS 1 era ``K``)."""
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise FieldError(names[0], "a field of that name", "none")


def camera_info_from_ros(msg: Any) -> CameraInfo:
    """``sensor_msgs/msg/CameraInfo`` → CameraInfo with K (3, 3), D (n,), R (3, 3), P (3, 4)."""
    k = _floats(_attr(msg, "k", "K"), "k", 9).reshape(3, 3)
    r = _floats(_attr(msg, "r", "R"), "r", 9).reshape(3, 3)
    p = _floats(_attr(msg, "p", "P"), "p", 12).reshape(3, 4)
    d = _floats(_attr(msg, "d", "D"), "d")
    return CameraInfo(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        frame_id=_frame(msg.header.frame_id),
        width=int(msg.width),
        height=int(msg.height),
        distortion_model=str(msg.distortion_model),
        D=d,
        K=k,
        R=r,
        P=p,
        binning_x=int(getattr(msg, "binning_x", 0)),
        binning_y=int(getattr(msg, "binning_y", 0)),
    )


def laser_scan_from_ros(msg: Any) -> LaserScan:
    """``sensor_msgs/msg/LaserScan`` → LaserScan; ranges/intensities (N,) float32 metres."""
    ranges = np.asarray(msg.ranges, dtype=np.float32).reshape(-1)
    intensities = np.asarray(msg.intensities, dtype=np.float32).reshape(-1)
    if intensities.size not in (0, ranges.size):
        raise FieldError("intensities", f"0 or {ranges.size} values", intensities.size)
    # The rays are placed and kept by these four; a NaN/inf one leaves no usable ray (NaN
    # *ranges* are normal: "no return", dropped per ray).
    for name in ("angle_min", "angle_increment", "range_min", "range_max"):
        if not math.isfinite(float(getattr(msg, name))):
            raise FieldError(name, "a finite number", float(getattr(msg, name)))
    return LaserScan(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        frame_id=_frame(msg.header.frame_id),
        angle_min=float(msg.angle_min),
        angle_max=float(msg.angle_max),
        angle_increment=float(msg.angle_increment),
        time_increment=float(msg.time_increment),
        scan_time=float(msg.scan_time),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=ranges,
        intensities=intensities,
    )


def point_cloud_from_ros(msg: Any) -> PointCloud:
    """``sensor_msgs/msg/PointCloud2`` (any layout) → PointCloud (xyz, intensity, rgb)."""
    fields = [
        PointField(str(f.name), int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields
    ]
    try:
        arrays = pointcloud2_to_arrays(
            fields,
            int(msg.point_step),
            int(msg.row_step),
            int(msg.width),
            int(msg.height),
            bool(msg.is_bigendian),
            msg.data,
        )
    except ValueError as exc:
        raise FieldError("fields/data", "a layout that fits the buffer", str(exc)) from None
    return PointCloud(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        frame_id=_frame(msg.header.frame_id),
        xyz=arrays.xyz,
        intensity=arrays.intensity,
        rgb=arrays.rgb,
    )


# --------------------------------------------------------------------------------------------
# Poses
# --------------------------------------------------------------------------------------------


def _vec3(v: Any) -> np.ndarray:
    return np.array([float(v.x), float(v.y), float(v.z)], dtype=np.float64)


def _quat(q: Any) -> np.ndarray:
    return np.array([float(q.x), float(q.y), float(q.z), float(q.w)], dtype=np.float64)


def transforms_from_ros(msg: Any, *, static: bool = False) -> list[Transform]:
    """``tf2_msgs/msg/TFMessage`` → one Transform per ``TransformStamped`` (child in parent)."""
    out = []
    for i, ts in enumerate(msg.transforms):
        parent, child = _frame(ts.header.frame_id), _frame(ts.child_frame_id)
        if not parent or not child:
            raise FieldError(
                f"transforms[{i}]", "non-empty frame_id and child_frame_id", (parent, child)
            )
        out.append(
            Transform(
                stamp_ns=stamp_to_ns(ts.header.stamp),
                parent=parent,
                child=child,
                translation=_vec3(ts.transform.translation),
                rotation=_quat(ts.transform.rotation),
                static=static,
            )
        )
    return out


def odometry_from_ros(msg: Any) -> Odometry:
    """``nav_msgs/msg/Odometry`` → Odometry (pose in ``frame_id``, twist in the child frame)."""
    return Odometry(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        frame_id=_frame(msg.header.frame_id),
        child_frame_id=_frame(msg.child_frame_id),
        position=_vec3(msg.pose.pose.position),
        orientation=_quat(msg.pose.pose.orientation),
        linear=_vec3(msg.twist.twist.linear),
        angular=_vec3(msg.twist.twist.angular),
    )


# --------------------------------------------------------------------------------------------
# Ground truth written by the simulator
# --------------------------------------------------------------------------------------------

_MARKER_SHAPES = {1: "box", 3: "cylinder"}  # visualization_msgs/Marker CUBE, CYLINDER
_MARKER_DELETE = (2, 3)  # DELETE, DELETEALL
_KEY_VALUE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([^\s;,]+)")


def ground_truth_from_markers(msg: Any) -> list[GroundTruthObject]:
    """``visualization_msgs/msg/MarkerArray`` → the objects it draws.

    ``ns`` is the class name, ``id`` the object id, ``pose`` the centre, ``scale`` the full
    size; CUBE markers are boxes and CYLINDER markers cylinders (other marker types, e.g.
    text labels, and DELETE actions are skipped); ``text`` may carry ``lidar_visible=0|1``.
    """
    out = []
    for i, m in enumerate(msg.markers):
        if int(m.action) in _MARKER_DELETE:
            continue
        shape = _MARKER_SHAPES.get(int(m.type))
        if shape is None:
            continue
        keys = dict(_KEY_VALUE.findall(str(getattr(m, "text", ""))))
        visible = keys.get("lidar_visible", "1").strip().lower()
        if visible not in ("0", "1", "true", "false"):
            raise FieldError(f"markers[{i}].text", "lidar_visible=0|1", repr(m.text))
        out.append(
            GroundTruthObject(
                object_id=int(m.id),
                class_name=str(m.ns),
                frame_id=_frame(m.header.frame_id),
                position=_vec3(m.pose.position),
                orientation=_quat(m.pose.orientation),
                size=_vec3(m.scale),
                shape=shape,
                lidar_visible=visible in ("1", "true"),
            )
        )
    return out


_TRAILING_INT = re.compile(r"(-?\d+)$")


def boxes_from_detections(msg: Any) -> list[BoxAnnotation]:
    """``vision_msgs/msg/Detection2DArray`` → true boxes: ``id`` is the object id (-1 when
    empty: untracked detector output),
    ``results[0].hypothesis.class_id`` the class, ``1 - results[0].hypothesis.score`` the
    occlusion; ``bbox`` centre/size become (x1, y1, x2, y2) pixels. Both vision_msgs 4.x
    (``center.position.x``, ``hypothesis``) and 3.x (``center.x``, ``id``/``score``) decode."""
    out = []
    for i, det in enumerate(msg.detections):
        raw_id = str(getattr(det, "id", "")).strip()
        match = _TRAILING_INT.search(raw_id)
        if match is None and raw_id:
            raise FieldError(f"detections[{i}].id", "an integer object id", repr(raw_id))
        class_name, score = "", 1.0
        if det.results:
            hyp = getattr(det.results[0], "hypothesis", det.results[0])
            class_name = str(getattr(hyp, "class_id", getattr(hyp, "id", "")))
            score = float(getattr(hyp, "score", 1.0))
        center = det.bbox.center
        pos = getattr(center, "position", center)
        cx, cy = float(pos.x), float(pos.y)
        w, h = float(det.bbox.size_x), float(det.bbox.size_y)
        out.append(
            BoxAnnotation(
                object_id=int(match.group(1)) if match else -1,
                class_name=class_name,
                box=(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2),
                occlusion=min(max(1.0 - score, 0.0), 1.0),
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# Dispatch
# --------------------------------------------------------------------------------------------

CONVERTERS: dict[str, Callable[[Any], object]] = {
    IMAGE: image_from_ros,
    COMPRESSED_IMAGE: compressed_image_from_ros,
    CAMERA_INFO: camera_info_from_ros,
    LASER_SCAN: laser_scan_from_ros,
    POINT_CLOUD2: point_cloud_from_ros,
    TF_MESSAGE: transforms_from_ros,
    ODOMETRY: odometry_from_ros,
    MARKER_ARRAY: ground_truth_from_markers,
    DETECTION2D_ARRAY: boxes_from_detections,
}


def scan_count_problem(scan: LaserScan) -> str | None:
    """Why a scan's ray count disagrees with its angle range, or None when it agrees.

    Drivers publish ``(angle_max - angle_min) / angle_increment`` rays, plus one when both
    ends are included; more than one ray off means the fields contradict each other. The
    pipeline places ray ``i`` at ``angle_min + i * angle_increment`` (as ``laser_geometry``
    does) whatever ``angle_max`` says."""
    n = len(scan.ranges)
    inc, span = scan.angle_increment, scan.angle_max - scan.angle_min
    if n <= 1:
        return None
    if inc == 0 or not math.isfinite(span):
        expected = "a non-zero angle_increment and finite angle_max"
    else:
        steps = span / inc
        if abs(steps - (n - 1)) <= 1.0 + 1e-3 * n:
            return None
        expected = f"{steps + 1:.0f} rays"
    return (
        f"LaserScan has {n} ranges, but angle_min {scan.angle_min:.4f} … angle_max "
        f"{scan.angle_max:.4f} rad in steps of {inc:.6g} rad means {expected}; rays are "
        "placed at angle_min + i * angle_increment"
    )


def is_supported(schema_name: str) -> bool:
    """Whether :func:`convert` knows this message type."""
    return normalize_schema(schema_name) in CONVERTERS


def convert(
    schema_name: str,
    msg: Any,
    *,
    topic: str,
    log_time_ns: int,
    static_tf: bool = False,
    note: Callable[[str], None] | None = None,
) -> object:
    """Convert one decoded message to its dataclass (``TFMessage`` → ``list[Transform]``,
    ``MarkerArray`` → ``list[GroundTruthObject]``, ``Detection2DArray`` →
    ``list[BoxAnnotation]``). Raises RecordingError naming topic, log time and field.
    ``note(text)`` hears of a value that converts but contradicts itself (a LaserScan whose
    ray count disagrees with its angle range); the text names the topic, not the time, so a
    caller can report it once per topic."""
    short = normalize_schema(schema_name)
    fn = CONVERTERS.get(short)
    if fn is None:
        raise RecordingError(
            f"{topic} at log time {log_time_ns}: no converter for {schema_name} "
            f"(supported: {', '.join(sorted(CONVERTERS))})"
        )
    try:
        if short == TF_MESSAGE:
            return transforms_from_ros(msg, static=static_tf)
        value = fn(msg)
        if note is not None and isinstance(value, LaserScan):
            problem = scan_count_problem(value)
            if problem is not None:
                note(f"{topic}: {problem}")
        return value
    except FieldError as exc:
        raise RecordingError(f"{topic} at log time {log_time_ns}: {schema_name} {exc}") from None
    except (AttributeError, TypeError, ValueError, IndexError) as exc:
        raise RecordingError(
            f"{topic} at log time {log_time_ns}: {schema_name} does not match its definition "
            f"({type(exc).__name__}: {exc})"
        ) from None
