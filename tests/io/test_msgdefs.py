"""Shipped ROS 2 message definitions and rosbag2's concatenated schema text."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from stereoviz.errors import RecordingError
from stereoviz.io import msgdefs
from stereoviz.io.msgdefs import (
    SEPARATOR,
    Constant,
    Field,
    FieldType,
    known_types,
    message_spec,
    msg_dependencies,
    msg_text,
    normalize_type_name,
    parse_msg,
    schema_text,
    split_schema_text,
)

WRITTEN_TYPES = [
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/LaserScan",
    "sensor_msgs/msg/PointCloud2",
    "tf2_msgs/msg/TFMessage",
    "nav_msgs/msg/Odometry",
    "visualization_msgs/msg/MarkerArray",
    "nav_msgs/msg/OccupancyGrid",
    "vision_msgs/msg/Detection2DArray",
    "foxglove_msgs/msg/ImageAnnotations",
]


def _schemas_of(path: Path) -> dict[str, str]:
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return {s.name: s.data.decode() for s in summary.schemas.values()}


# --------------------------------------------------------------------------------------------
# Against real rosbag2 recordings
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("type_name", ["nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage"])
def test_schema_text_is_byte_identical_to_a_rosbag2_jazzy_recording(shared_data, type_name):
    recorded = _schemas_of(shared_data / "ros2" / "nav2_turtlebot_tf_odom.mcap")
    assert schema_text(type_name) == recorded[type_name]


@pytest.mark.parametrize(
    "type_name",
    [
        "sensor_msgs/msg/CameraInfo",
        "sensor_msgs/msg/CompressedImage",
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/LaserScan",
        "sensor_msgs/msg/PointCloud2",
    ],
)
def test_dependency_order_and_fields_match_a_rosbag2_humble_recording(shared_data, type_name):
    # Humble's comments differ in places (Time, Image, CompressedImage); order and fields do not.
    recorded = split_schema_text(
        _schemas_of(shared_data / "ros2" / "rosbag2_supported_ros2_messages.mcap")[type_name]
    )
    ours = split_schema_text(schema_text(type_name))
    assert [name for name, _ in ours] == [name for name, _ in recorded]
    for (name, our_text), (_, their_text) in zip(ours, recorded, strict=True):
        typ = name or type_name
        assert parse_msg(our_text, typ) == parse_msg(their_text, typ)


@pytest.mark.parametrize(
    "type_name",
    ["sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/LaserScan", "sensor_msgs/msg/PointCloud2"],
)
def test_sensor_msgs_texts_unchanged_since_humble_are_byte_identical(shared_data, type_name):
    recorded = dict(
        split_schema_text(
            _schemas_of(shared_data / "ros2" / "rosbag2_supported_ros2_messages.mcap")[type_name]
        )
    )
    assert msg_text(type_name) == recorded[""]


# --------------------------------------------------------------------------------------------
# Against rosbags' bundled Jazzy typestore (an independent transcription of the same files)
# --------------------------------------------------------------------------------------------


def _rosbags_field(desc) -> tuple:
    from rosbags.interfaces import Nodetype

    kind, rest = desc
    if kind == Nodetype.BASE:
        return ("base", rest[0], rest[1])
    if kind == Nodetype.NAME:
        return ("name", rest)
    sub = _rosbags_field(rest[0])
    return ("array" if kind == Nodetype.ARRAY else "sequence", sub, rest[1])


def _our_field(ftype: FieldType) -> tuple:
    base = ("base", ftype.base, ftype.string_bound or 0)
    if not ftype.is_primitive:
        base = ("name", ftype.base)
    if ftype.base in ("byte", "char"):
        base = ("base", "uint8" if ftype.base == "char" else "byte", 0)
    if ftype.array == "":
        return base
    if ftype.array == "fixed":
        return ("array", base, ftype.length)
    return ("sequence", base, ftype.length or 0)


def _python_value(constant: Constant):
    if constant.type in ("float32", "float64"):
        return float(constant.value)
    if constant.type == "bool":
        return constant.value.lower() in ("true", "1")
    if constant.type == "string":
        return constant.value
    return int(constant.value)


ROSBAGS_TYPES = [t for t in known_types() if not t.startswith(("vision_msgs/", "foxglove_msgs/"))]


@pytest.mark.parametrize("type_name", ROSBAGS_TYPES)
def test_definition_matches_rosbags_jazzy_typestore(type_name):
    from rosbags.typesys import Stores, get_typestore

    consts, fields = get_typestore(Stores.ROS2_JAZZY).fielddefs[type_name]
    spec = message_spec(type_name)
    assert [(f.name, _our_field(f.type)) for f in spec.fields] == [
        (name, _rosbags_field(desc)) for name, desc in fields
    ]
    assert [(c.name, c.type, _python_value(c)) for c in spec.constants] == list(consts)


@pytest.mark.parametrize("store", ["ROS2_HUMBLE", "ROS2_KILTED"])
def test_fields_are_the_same_in_humble_and_kilted(store):
    from rosbags.typesys import Stores, get_typestore

    fielddefs = get_typestore(Stores[store]).fielddefs
    for type_name in ROSBAGS_TYPES:
        _, fields = fielddefs[type_name]
        assert [(f.name, _our_field(f.type)) for f in message_spec(type_name).fields] == [
            (name, _rosbags_field(desc)) for name, desc in fields
        ], type_name


def test_only_vision_and_foxglove_types_are_missing_from_rosbags():
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY).fielddefs
    missing = [t for t in known_types() if t not in store]
    assert missing == [t for t in known_types() if t not in ROSBAGS_TYPES]
    assert len(missing) == 13


def _fields(type_name: str) -> list[tuple[str, str, str, int | None]]:
    return [
        (f.name, f.type.base, f.type.array, f.type.length) for f in message_spec(type_name).fields
    ]


def test_vision_msgs_4x_layout():
    # vision_msgs 4.x (Humble and later): string class_id inside ObjectHypothesis, and
    # BoundingBox2D centred on vision_msgs/Pose2D {Point2D position, theta}.
    assert _fields("vision_msgs/msg/Detection2DArray") == [
        ("header", "std_msgs/msg/Header", "", None),
        ("detections", "vision_msgs/msg/Detection2D", "dynamic", None),
    ]
    assert _fields("vision_msgs/msg/Detection2D") == [
        ("header", "std_msgs/msg/Header", "", None),
        ("results", "vision_msgs/msg/ObjectHypothesisWithPose", "dynamic", None),
        ("bbox", "vision_msgs/msg/BoundingBox2D", "", None),
        ("id", "string", "", None),
    ]
    assert _fields("vision_msgs/msg/ObjectHypothesisWithPose") == [
        ("hypothesis", "vision_msgs/msg/ObjectHypothesis", "", None),
        ("pose", "geometry_msgs/msg/PoseWithCovariance", "", None),
    ]
    assert _fields("vision_msgs/msg/ObjectHypothesis") == [
        ("class_id", "string", "", None),
        ("score", "float64", "", None),
    ]
    assert _fields("vision_msgs/msg/BoundingBox2D") == [
        ("center", "vision_msgs/msg/Pose2D", "", None),
        ("size_x", "float64", "", None),
        ("size_y", "float64", "", None),
    ]
    assert _fields("vision_msgs/msg/Pose2D") == [
        ("position", "vision_msgs/msg/Point2D", "", None),
        ("theta", "float64", "", None),
    ]
    assert _fields("vision_msgs/msg/Point2D") == [
        ("x", "float64", "", None),
        ("y", "float64", "", None),
    ]


def test_foxglove_image_annotations_layout():
    assert _fields("foxglove_msgs/msg/ImageAnnotations") == [
        ("circles", "foxglove_msgs/msg/CircleAnnotation", "dynamic", None),
        ("points", "foxglove_msgs/msg/PointsAnnotation", "dynamic", None),
        ("labels", "foxglove_msgs/msg/TextAnnotation", "dynamic", None),
    ]
    assert _fields("foxglove_msgs/msg/PointsAnnotation") == [
        ("timestamp", "builtin_interfaces/msg/Time", "", None),
        ("type", "uint8", "", None),
        ("points", "foxglove_msgs/msg/Point2", "dynamic", None),
        ("outline_color", "foxglove_msgs/msg/Color", "", None),
        ("outline_colors", "foxglove_msgs/msg/Color", "dynamic", None),
        ("fill_color", "foxglove_msgs/msg/Color", "", None),
        ("thickness", "float64", "", None),
    ]
    assert [
        (c.name, c.value) for c in message_spec("foxglove_msgs/msg/PointsAnnotation").constants
    ] == [
        ("UNKNOWN", "0"),
        ("POINTS", "1"),
        ("LINE_LOOP", "2"),
        ("LINE_STRIP", "3"),
        ("LINE_LIST", "4"),
    ]
    assert _fields("foxglove_msgs/msg/TextAnnotation") == [
        ("timestamp", "builtin_interfaces/msg/Time", "", None),
        ("position", "foxglove_msgs/msg/Point2", "", None),
        ("text", "string", "", None),
        ("font_size", "float64", "", None),
        ("text_color", "foxglove_msgs/msg/Color", "", None),
        ("background_color", "foxglove_msgs/msg/Color", "", None),
    ]
    assert _fields("foxglove_msgs/msg/CircleAnnotation") == [
        ("timestamp", "builtin_interfaces/msg/Time", "", None),
        ("position", "foxglove_msgs/msg/Point2", "", None),
        ("diameter", "float64", "", None),
        ("thickness", "float64", "", None),
        ("fill_color", "foxglove_msgs/msg/Color", "", None),
        ("outline_color", "foxglove_msgs/msg/Color", "", None),
    ]
    assert [f.name for f in message_spec("foxglove_msgs/msg/Color").fields] == ["r", "g", "b", "a"]
    assert _fields("foxglove_msgs/msg/Point2") == [
        ("x", "float64", "", None),
        ("y", "float64", "", None),
    ]


@pytest.mark.parametrize("type_name", WRITTEN_TYPES)
def test_rosbags_parser_reads_our_schema_text_like_we_do(type_name):
    from rosbags.typesys import get_types_from_msg

    types = get_types_from_msg(schema_text(type_name), type_name)
    for name, (consts, fields) in types.items():
        spec = message_spec(name)
        assert [f.name for f in spec.fields] == [n for n, _ in fields], name
        assert [c.name for c in spec.constants] == [c[0] for c in consts], name
    assert set(types) == {type_name} | {
        normalize_type_name(n) for n, _ in split_schema_text(schema_text(type_name))[1:]
    }


@pytest.mark.parametrize("type_name", WRITTEN_TYPES)
def test_mcap_ros2_builds_a_decoder_from_our_schema_text(type_name):
    from mcap_ros2._dynamic import generate_dynamic

    assert type_name in generate_dynamic(type_name, schema_text(type_name))


# --------------------------------------------------------------------------------------------
# Concatenation format (rosbag2's get_full_text)
# --------------------------------------------------------------------------------------------


def test_odometry_schema_is_depth_first_with_sorted_dependencies():
    parts = split_schema_text(schema_text("nav_msgs/msg/Odometry"))
    assert [name for name, _ in parts] == [
        "",
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    assert parts[0][1] == msg_text("nav_msgs/msg/Odometry")
    assert parts[2][1] == msg_text("geometry_msgs/msg/Pose")


def test_marker_array_schema_lists_each_dependency_once():
    names = [
        name for name, _ in split_schema_text(schema_text("visualization_msgs/msg/MarkerArray"))
    ]
    assert names == [
        "",
        "visualization_msgs/Marker",
        "builtin_interfaces/Duration",
        "geometry_msgs/Point",
        "geometry_msgs/Pose",
        "geometry_msgs/Quaternion",
        "geometry_msgs/Vector3",
        "sensor_msgs/CompressedImage",
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "std_msgs/ColorRGBA",
        "visualization_msgs/MeshFile",
        "visualization_msgs/UVCoordinate",
    ]


def test_separator_is_a_blank_line_then_80_equals_then_msg_line():
    text = schema_text("sensor_msgs/msg/LaserScan")
    head = msg_text("sensor_msgs/msg/LaserScan")
    assert text.startswith(head)
    assert text[len(head) :].startswith("\n" + "=" * 80 + "\nMSG: std_msgs/Header\n")
    assert SEPARATOR == "=" * 80
    assert text.count("\n" + SEPARATOR + "\nMSG: ") == 2


def test_schema_text_accepts_short_names():
    assert schema_text("nav_msgs/Odometry") == schema_text("nav_msgs/msg/Odometry")


def test_split_schema_text_rejects_a_separator_without_msg_line():
    with pytest.raises(RecordingError, match="expected 'MSG: pkg/Type' after the separator"):
        split_schema_text("int32 a\n" + SEPARATOR + "\nint32 b\n")


def test_dependencies_found_like_rosbag2():
    text = (
        "# Header header  <- a comment, not a dependency\n"
        "std_msgs/Header header\n"
        "Pose[] poses   # same package\n"
        "uint8 KIND=1\n"
        "float64[36] covariance\n"
        "\n"
        "  Foo[<=3] foos\n"
        "string<=8 name\n"
        "Pose again\n"
    )
    assert msg_dependencies(text, "my_pkg") == ["my_pkg/Foo", "my_pkg/Pose", "std_msgs/Header"]


# --------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------


def test_parse_msg_fields_constants_defaults_and_arrays():
    text = (
        "# comment\n"
        "uint8 INT8    = 1  # spaced constant\n"
        "int32 ARROW=0\n"
        "float64 x 0\n"
        "float64 w 1\n"
        "Point[] points\n"
        "float64[9] k\n"
        "int32[<=4] small\n"
        "string<=10 label\n"
        "geometry_msgs/Pose pose\n"
    )
    spec = parse_msg(text, "my_pkg/Thing")
    assert spec.type_name == "my_pkg/msg/Thing"
    assert spec.constants == (Constant("INT8", "uint8", "1"), Constant("ARROW", "int32", "0"))
    assert spec.fields == (
        Field("x", FieldType("float64"), "0"),
        Field("w", FieldType("float64"), "1"),
        Field("points", FieldType("my_pkg/msg/Point", "dynamic")),
        Field("k", FieldType("float64", "fixed", 9)),
        Field("small", FieldType("int32", "bounded", 4)),
        Field("label", FieldType("string", "", None, 10)),
        Field("pose", FieldType("geometry_msgs/msg/Pose")),
    )


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ("float64", r"Bad\.msg line 1: expected 'type name', found 'float64'"),
        ("float64{} x", r"Bad\.msg line 1: cannot parse field type 'float64\{\}'"),
        ("int32<=3 x", r"only strings take a '<=N' bound, found 'int32<=3'"),
        ("Point P=3", "constants must be primitive scalars"),
        ("int32 1x", "invalid field name '1x'"),
    ],
)
def test_parse_msg_errors_name_the_line(line, match):
    with pytest.raises(RecordingError, match=match):
        parse_msg(line + "\n", "pkg/msg/Bad")


def test_normalize_type_name():
    assert normalize_type_name("std_msgs/Header") == "std_msgs/msg/Header"
    assert normalize_type_name("std_msgs/msg/Header") == "std_msgs/msg/Header"
    for bad in ("Header", "std_msgs/srv/Header", "a/b/c/d", "std-msgs/Header", ""):
        with pytest.raises(RecordingError, match="expected 'package/msg/Type' or 'package/Type'"):
            normalize_type_name(bad)


def test_unknown_type_names_the_type_and_lists_known_ones():
    with pytest.raises(
        RecordingError, match=r"'my_msgs/msg/Nope': no shipped definition \(known: "
    ):
        schema_text("my_msgs/Nope")


def test_every_shipped_file_is_clean_and_parses():
    files = sorted(msgdefs.MSG_ROOT.glob("*/msg/*.msg"))
    assert len(files) == len(known_types()) == 41
    for path in files:
        data = path.read_bytes()
        assert data.endswith(b"\n") and not data.endswith(b"\n\n"), path
        assert b"\r" not in data and b"\t" not in data, path
        spec = message_spec(f"{path.parent.parent.name}/{path.stem}")
        assert spec.fields, path
        for f in spec.fields:  # every referenced type is shipped, so every schema resolves
            assert f.type.is_primitive or f.type.base in known_types(), (path, f)
