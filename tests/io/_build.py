"""Build MCAP test recordings in code (no binary fixtures), with full control of the layout.

``McapBuilder`` writes through the mcap library's own writer (chunked or not, any compression,
with or without indexes, statistics and summary) and encodes ROS 2 messages with
``mcap_ros2``'s CDR serialiser from the hand-written schema texts below (the wire layout of the
real ROS 2 types; comments dropped). Test modules import it after putting this folder on
``sys.path`` (the test folders are not packages).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

SEP = "=" * 80

_DEFS: dict[str, str] = {
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/String": "string data",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\nTransform transform"
    ),
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance",
    "geometry_msgs/Twist": "Vector3 linear\nVector3 angular",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance",
    "sensor_msgs/RegionOfInterest": (
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify"
    ),
    "sensor_msgs/PointField": "string name\nuint32 offset\nuint8 datatype\nuint32 count",
    "sensor_msgs/Image": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data"
    ),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "sensor_msgs/CameraInfo": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nRegionOfInterest roi"
    ),
    "sensor_msgs/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities"
    ),
    "sensor_msgs/PointCloud2": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n"
        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "nav_msgs/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist"
    ),
    "visualization_msgs/Marker": (
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n"
        "std_msgs/ColorRGBA[] colors\nstring text\nstring mesh_resource\n"
        "bool mesh_use_embedded_materials"
    ),
    "visualization_msgs/MarkerArray": "Marker[] markers",
    "vision_msgs/Point2D": "float64 x\nfloat64 y",
    "vision_msgs/Pose2D": "Point2D position\nfloat64 theta",
    "vision_msgs/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y",
    "vision_msgs/ObjectHypothesis": "string class_id\nfloat64 score",
    "vision_msgs/ObjectHypothesisWithPose": (
        "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose"
    ),
    "vision_msgs/Detection2D": (
        "std_msgs/Header header\nObjectHypothesisWithPose[] results\nBoundingBox2D bbox\nstring id"
    ),
    "vision_msgs/Detection2DArray": "std_msgs/Header header\nDetection2D[] detections",
}

_DEPS: dict[str, list[str]] = {
    "geometry_msgs/Pose": ["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    "geometry_msgs/Transform": ["geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
    "geometry_msgs/TransformStamped": ["std_msgs/Header", "geometry_msgs/Transform"],
    "geometry_msgs/PoseWithCovariance": ["geometry_msgs/Pose"],
    "geometry_msgs/Twist": ["geometry_msgs/Vector3"],
    "geometry_msgs/TwistWithCovariance": ["geometry_msgs/Twist"],
    "sensor_msgs/Image": ["std_msgs/Header"],
    "sensor_msgs/CompressedImage": ["std_msgs/Header"],
    "sensor_msgs/CameraInfo": ["std_msgs/Header", "sensor_msgs/RegionOfInterest"],
    "sensor_msgs/LaserScan": ["std_msgs/Header"],
    "sensor_msgs/PointCloud2": ["std_msgs/Header", "sensor_msgs/PointField"],
    "tf2_msgs/TFMessage": ["geometry_msgs/TransformStamped"],
    "nav_msgs/Odometry": [
        "std_msgs/Header",
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/TwistWithCovariance",
    ],
    "visualization_msgs/Marker": [
        "std_msgs/Header",
        "geometry_msgs/Pose",
        "geometry_msgs/Vector3",
        "std_msgs/ColorRGBA",
        "geometry_msgs/Point",
    ],
    "visualization_msgs/MarkerArray": ["visualization_msgs/Marker"],
    "vision_msgs/Pose2D": ["vision_msgs/Point2D"],
    "vision_msgs/BoundingBox2D": ["vision_msgs/Pose2D"],
    "vision_msgs/ObjectHypothesisWithPose": [
        "vision_msgs/ObjectHypothesis",
        "geometry_msgs/PoseWithCovariance",
    ],
    "vision_msgs/Detection2D": [
        "std_msgs/Header",
        "vision_msgs/ObjectHypothesisWithPose",
        "vision_msgs/BoundingBox2D",
    ],
    "vision_msgs/Detection2DArray": ["std_msgs/Header", "vision_msgs/Detection2D"],
}


def short(name: str) -> str:
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}"


def schema_text(name: str) -> str:
    """rosbag2-style concatenated definition: the type, then each dependency once."""
    top = short(name)
    order: list[str] = []

    def visit(t: str) -> None:
        for d in _DEPS.get(t, []):
            if d not in order:
                order.append(d)
                visit(d)

    visit(top)
    parts = [_DEFS[top]]
    for d in order:
        pkg, typ = d.split("/")
        parts.append(f"{SEP}\nMSG: {pkg}/msg/{typ}\n{_DEFS[d]}")
    return "\n".join(parts) + "\n"


def stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def header(ns: int, frame_id: str = "") -> dict[str, Any]:
    return {"stamp": stamp(ns), "frame_id": frame_id}


_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class McapBuilder:
    """Write one MCAP file. ``summary=False`` writes a footer without any summary section."""

    def __init__(
        self,
        path: Path,
        *,
        chunked: bool = True,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        index: bool = True,
        statistics: bool = True,
        summary: bool = True,
        short_names: bool = False,
    ):
        self.path = Path(path)
        self._fh = open(self.path, "wb")  # noqa: SIM115
        if not summary:
            index, statistics = False, False
        self._w = McapWriter(
            self._fh,
            chunk_size=chunk_size,
            compression=_COMPRESSION[compression],
            index_types=IndexType.ALL if index else IndexType.NONE,
            repeat_channels=summary,
            repeat_schemas=summary,
            use_chunking=chunked,
            use_statistics=statistics,
            use_summary_offsets=summary,
        )
        self._w.start(profile="ros2", library="stereoviz tests")
        self._short = short_names
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}
        self._encoders: dict[str, Any] = {}
        self._seq: dict[int, int] = {}
        self.written: list[tuple[str, int]] = []  # (topic, log time) in write order

    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        key = (name, encoding)
        if key not in self._schemas:
            self._schemas[key] = self._w.register_schema(name, encoding, data)
        return self._schemas[key]

    def _channel(self, topic: str, schema_id: int, message_encoding: str) -> int:
        if topic not in self._channels:
            cid = self._w.register_channel(topic, message_encoding, schema_id)
            self._channels[topic] = cid
            self._seq[cid] = 0
        return self._channels[topic]

    def raw(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        message_encoding: str,
        data: bytes,
        log_time_ns: int,
        schema_data: bytes = b"",
    ) -> None:
        """Write a message of any encoding (protobuf, json …) as given."""
        sid = self._schema_id(schema_name, schema_encoding, schema_data)
        cid = self._channel(topic, sid, message_encoding)
        self._add(cid, data, log_time_ns, topic)

    def write(self, topic: str, type_name: str, msg: dict[str, Any], log_time_ns: int) -> None:
        """Write a ROS 2 message (``pkg/msg/Type``) given as a dict."""
        full = type_name if "/msg/" in type_name else type_name.replace("/", "/msg/", 1)
        name = short(full) if self._short else full
        text = schema_text(full)
        sid = self._schema_id(name, "ros2msg", text.encode())
        if name not in self._encoders:
            self._encoders[name] = serialize_dynamic(name, text)[name]
        cid = self._channel(topic, sid, "cdr")
        self._add(cid, self._encoders[name](msg), log_time_ns, topic)

    def _add(self, cid: int, data: bytes, log_time_ns: int, topic: str) -> None:
        seq = self._seq[cid]
        self._seq[cid] = seq + 1
        self._w.add_message(
            channel_id=cid, log_time=log_time_ns, data=data, publish_time=log_time_ns, sequence=seq
        )
        self.written.append((topic, log_time_ns))

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.add_metadata(name, data)

    def close(self) -> Path:
        self._w.finish()
        self._fh.close()
        return self.path

    def __enter__(self) -> McapBuilder:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._fh.closed:
            self.close()


# --------------------------------------------------------------------------------------------
# Message dicts
# --------------------------------------------------------------------------------------------


def image_msg(
    ns: int,
    frame: str,
    pixels: Any,
    encoding: str,
    *,
    step: int | None = None,
    bigendian: bool = False,
) -> dict[str, Any]:
    """sensor_msgs/Image from an (H, W[, C]) array, rows padded to ``step`` bytes."""
    import numpy as np

    a = np.asarray(pixels)
    if bigendian:
        a = a.astype(a.dtype.newbyteorder(">"))
    h, w = a.shape[:2]
    row = a.reshape(h, -1).view(np.uint8).reshape(h, -1)
    step = row.shape[1] if step is None else step
    padded = np.zeros((h, step), dtype=np.uint8)
    padded[:, : row.shape[1]] = row
    return {
        "header": header(ns, frame),
        "height": h,
        "width": w,
        "encoding": encoding,
        "is_bigendian": 1 if bigendian else 0,
        "step": step,
        "data": padded.tobytes(),
    }


def compressed_msg(ns: int, frame: str, rgb: Any, fmt: str = "jpeg") -> dict[str, Any]:
    import cv2
    import numpy as np

    bgr = cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png" if fmt == "png" else ".jpg", bgr)
    assert ok
    return {"header": header(ns, frame), "format": fmt, "data": buf.tobytes()}


def camera_info_msg(
    ns: int, frame: str, *, w: int = 64, h: int = 48, fx: float = 50.0, baseline: float = 0.0
) -> dict[str, Any]:
    cx, cy = w / 2, h / 2
    return {
        "header": header(ns, frame),
        "height": h,
        "width": w,
        "distortion_model": "plumb_bob",
        "d": [0.0] * 5,
        "k": [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0],
        "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        "p": [fx, 0.0, cx, -fx * baseline, 0.0, fx, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {},
    }


def scan_msg(
    ns: int,
    ranges: list[float],
    *,
    frame: str = "laser",
    angle_min: float = 0.0,
    inc: float = 0.5,
    rmin: float = 0.1,
    rmax: float = 10.0,
) -> dict[str, Any]:
    return {
        "header": header(ns, frame),
        "angle_min": angle_min,
        "angle_max": angle_min + inc * (len(ranges) - 1),
        "angle_increment": inc,
        "time_increment": 0.0,
        "scan_time": 0.1,
        "range_min": rmin,
        "range_max": rmax,
        "ranges": list(ranges),
        "intensities": [],
    }


def tf_msg(ns: int, pairs: list[tuple[str, str, tuple[float, float, float]]]) -> dict[str, Any]:
    return {
        "transforms": [
            {
                "header": header(ns, parent),
                "child_frame_id": child,
                "transform": {
                    "translation": {"x": t[0], "y": t[1], "z": t[2]},
                    "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                },
            }
            for parent, child, t in pairs
        ]
    }


def odom_msg(ns: int, x: float, y: float = 0.0) -> dict[str, Any]:
    return {
        "header": header(ns, "odom"),
        "child_frame_id": "base_link",
        "pose": {
            "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": {"w": 1.0}},
            "covariance": [0.0] * 36,
        },
        "twist": {
            "twist": {"linear": {"x": 0.5}, "angular": {"z": 0.1}},
            "covariance": [0.0] * 36,
        },
    }


def uint32_le(v: int) -> bytes:
    return struct.pack("<I", v)
