"""The compiled CDR encoder against the frozen first version (``_cdr_reference.py``).

Same bytes for every shipped type and for hand-made types with every wire feature (bounded
strings and sequences, string arrays, fixed arrays of messages, empty messages, messages past
the inline limit), numpy, list, tuple and bytes inputs; the same errors for broken messages;
the checked path taken only where it should be; round trips through our decoder and
mcap_ros2's; and ``RecordingWriter`` files byte-identical to the ones the first version wrote.
"""

from __future__ import annotations

import collections
import copy
import fractions
import math
import random
import sys
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _cdr_reference as ref  # noqa: E402

from stereoviz.errors import RecordingError  # noqa: E402
from stereoviz.io import cdr_encode, mcap_writer  # noqa: E402
from stereoviz.io import ros_encode as enc  # noqa: E402
from stereoviz.io.cdr_decode import compile_decoder  # noqa: E402
from stereoviz.io.cdr_encode import MessageEncoder  # noqa: E402
from stereoviz.io.msgdefs import (  # noqa: E402
    FieldType,
    known_types,
    message_spec,
    parse_msg,
    schema_text,
)
from stereoviz.types import BoxAnnotation, Cylinder, Detection, PointCloud  # noqa: E402

T = 1_700_000_000_250_000_001

# --------------------------------------------------------------------------------------------
# Hand-made types: every wire feature the shipped ones lack
# --------------------------------------------------------------------------------------------

PKG = "stereoviz_test"
TEST_MSGS = {
    "Scalars": (
        "bool a\nbyte b\nchar c\nint8 d\nuint8 e\nint16 f\nuint16 g\nint32 h\nuint32 i\n"
        "int64 j\nuint64 k\nfloat32 l\nfloat64 m\nstring n\nstring<=5 o\n"
    ),
    "Arrays": (
        "bool[] a\nbyte[] b\nchar[<=3] c\nint8[] d\nuint8[3] e\nint16[<=4] f\nuint16[] g\n"
        "int32[2] h\nuint32[] i\nint64[] j\nuint64[<=2] k\nfloat32[] l\nfloat64[] m\n"
        "string[] n\nstring<=3[<=2] o\nstring[2] p\nfloat64[3] q\nbool[2] r\n"
    ),
    "Empty": "",
    "Odd": "uint8 a\nfloat64 b\n",  # flat, but its first primitive is not the widest
    "Tail": "float64 b\nuint8 a\n",  # flat, 9 bytes: elements do not repeat alike
    "Pair": "float32 x\nfloat32 y\n",  # flat and repeating
    "Wrap": "Empty e\n",  # flat: one pad byte
    "Deep": "Pair p\nfloat64 z\n",  # flat, not repeating
    "Pose8": "float64 x\nPair p\n",  # flat, repeating, nested
    "Inner": "string name\nPair[] pairs\nfloat64[] values\nuint8 flag\nScalars[<=1] more\n",
    "Nest": (
        "Empty e\nOdd[] odds\nTail[2] tails\nPair[] pairs\nPair[3] fixed_pairs\n"
        "Pair[<=2] few\nEmpty[] empties\nWrap[] wraps\nPose8[] poses\nDeep[<=3] deeps\n"
        "Arrays[] arrays\nScalars s\nuint8 after\nInner[] inner\nfloat64[] tail_values\n"
        "Empty last\n"
    ),
    "Wide": "".join(f"Scalars s{i}\n" for i in range(30)) + "string end\n",  # > inline limit
}
TEST_TYPES = [f"{PKG}/msg/{name}" for name in TEST_MSGS]
_SPECS = {f"{PKG}/msg/{n}": parse_msg(text, f"{PKG}/msg/{n}") for n, text in TEST_MSGS.items()}


def _spec(type_name: str) -> Any:
    return _SPECS.get(type_name) or message_spec(type_name)


@pytest.fixture
def custom_types(monkeypatch):
    """Both encoders see the hand-made types; their caches start (and end) empty."""
    for module in (cdr_encode, ref):
        monkeypatch.setattr(module, "message_spec", _spec)
        monkeypatch.setattr(module, "_PLANS", {})
    monkeypatch.setattr(cdr_encode, "_COMPILED", {})


# --------------------------------------------------------------------------------------------
# Random messages: valid values of every field, in every input form the encoder takes
# --------------------------------------------------------------------------------------------

_INT_RANGE = {
    "byte": (0, 255),
    "char": (0, 255),
    "uint8": (0, 255),
    "int8": (-128, 127),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
}
_DTYPES = {
    "bool": "?",
    "byte": "u1",
    "char": "u1",
    "uint8": "u1",
    "int8": "i1",
    "int16": "<i2",
    "uint16": "<u2",
    "int32": "<i4",
    "uint32": "<u4",
    "int64": "<i8",
    "uint64": "<u8",
    "float32": "<f4",
    "float64": "<f8",
}
_STRINGS = ["", "a", "ab", "abc", "abcd", "é", "漢字", "frame_id", "x" * 17]


def _scalar(base: str, rng: random.Random, bound: int | None = None) -> Any:
    if base == "string":
        choices = [s for s in _STRINGS if bound is None or len(s.encode()) <= bound]
        return rng.choice(choices)
    if base == "bool":
        return rng.choice([True, False, np.True_, np.False_])
    if base in _INT_RANGE:
        lo, hi = _INT_RANGE[base]
        value = rng.choice([lo, hi, 0, rng.randint(lo, hi)])
        return rng.choice([value, np.dtype(_DTYPES[base]).type(value), True])
    if base == "float32":
        value = rng.choice([3.4028234663852886e38, -1.5e-45, np.float32(0.1), 2.0**-149])
    else:
        value = rng.choice([1.7976931348623157e308, 5e-324, 0.1, np.float64(-2.25)])
    value = rng.choice([value, -0.0, math.inf, -math.inf, rng.uniform(-1e6, 1e6)])
    return rng.choice([value, float(value), 7, np.int16(-3), np.uint64(2**64 - 1)])


def _value(ftype: FieldType, rng: random.Random, depth: int) -> Any:
    if not ftype.array:
        if ftype.is_primitive:
            return _scalar(ftype.base, rng, ftype.string_bound)
        return _message(ftype.base, rng, depth + 1)
    if ftype.array == "fixed":
        n = ftype.length
    elif ftype.array == "bounded":
        n = rng.randint(0, ftype.length)
    else:
        n = rng.choice([0, 1, 2, 3, 5] if depth < 2 else [0, 1])
    if not ftype.is_primitive:
        items = [_message(ftype.base, rng, depth + 1) for _ in range(n)]
        return items if rng.random() < 0.8 else tuple(items)
    if ftype.base == "string":
        return [_scalar("string", rng, ftype.string_bound) for _ in range(n)]
    values = [_scalar(ftype.base, rng) for _ in range(n)]
    if ftype.base == "bool":
        values = [bool(v) for v in values]
    elif ftype.base in _INT_RANGE:
        values = [int(v) for v in values]
    else:
        values = [float(v) for v in values]
    dtype = np.dtype(_DTYPES[ftype.base])
    form = rng.choice(["numpy", "numpy", "list", "tuple", "bytes", "wide"])
    if ftype.base in ("int64", "uint64"):
        form = "numpy"  # a list mixing ints past 2**63 with others is no uint64 array to numpy
    if form == "bytes" and dtype.itemsize == 1 and ftype.base != "int8" and ftype.base != "bool":
        return bytes(values)
    if form == "list":
        return values
    if form == "tuple":
        return tuple(values)
    if form == "wide" and ftype.base in ("float32", "int8", "uint8", "int16"):
        # Another dtype than the wire's: converted (checked for range) on the way.
        return np.array(values, np.float64 if ftype.base == "float32" else np.int64)
    return np.array(values, dtype)


def _message(type_name: str, rng: random.Random, depth: int = 0) -> dict[str, Any]:
    return {f.name: _value(f.type, rng, depth) for f in _spec(type_name).fields}


def _same(type_name: str, message: Any) -> bytes:
    """Our bytes, after checking they are the reference's."""
    ours = MessageEncoder(type_name).encode(message)
    assert ours == ref.MessageEncoder(type_name).encode(message)
    return ours


def _outcome(encoder: Any, message: Any) -> tuple[str, Any]:
    try:
        return "ok", encoder.encode(message, where="topic '/t'")
    except Exception as err:  # noqa: BLE001 - compared, type and text
        return type(err).__name__, str(err)


@pytest.mark.parametrize("type_name", known_types())
def test_every_shipped_type_gives_the_reference_bytes(type_name):
    rng = random.Random(type_name)
    encoder, reference = MessageEncoder(type_name), ref.MessageEncoder(type_name)
    for _ in range(12):
        message = _message(type_name, rng)
        assert encoder.encode(message) == reference.encode(message)
    assert encoder.checked_encodes == 0  # every value above is one the compiled path takes


@pytest.mark.parametrize("type_name", TEST_TYPES)
def test_every_wire_feature_gives_the_reference_bytes(custom_types, type_name):
    rng = random.Random(type_name)
    encoder, reference = MessageEncoder(type_name), ref.MessageEncoder(type_name)
    for _ in range(25):
        message = _message(type_name, rng)
        assert encoder.encode(message) == reference.encode(message)
    assert encoder.checked_encodes == 0


def test_alignment_after_every_string_length(custom_types):
    # Strings of 0..8 bytes before and inside runs leave every phase mod 8 behind them.
    rng = random.Random(1)
    for n in range(9):
        for m in range(9):
            message = _message(f"{PKG}/msg/Inner", rng)
            message["name"] = "x" * n
            message["values"] = np.arange(m, dtype=np.float64)
            message["pairs"] = [{"x": 1.0, "y": 2.0}] * (m % 3)
            _same(f"{PKG}/msg/Inner", message)
            scalars = _message(f"{PKG}/msg/Scalars", rng)
            scalars["n"] = "y" * n
            scalars["o"] = "z" * (m % 6)
            _same(f"{PKG}/msg/Scalars", scalars)


def test_messages_past_the_inline_limit_are_written_by_calls(custom_types):
    encoder = MessageEncoder(f"{PKG}/msg/Wide")
    assert "_w0(out, " in encoder.source  # the last members are no longer inlined
    assert "_w0(out, " not in MessageEncoder(f"{PKG}/msg/Scalars").source
    _same(f"{PKG}/msg/Wide", _message(f"{PKG}/msg/Wide", random.Random(3)))


def test_runs_of_fixed_size_fields_are_one_pack():
    # Between two variable-length parts everything is one pack: a Marker's id, type, action
    # (3), pose (7), scale (3), colour (4), lifetime (2), frame_locked and its points' count.
    source = MessageEncoder("visualization_msgs/msg/MarkerArray").source
    packs = [s.strip() for s in source.splitlines() if s.strip().startswith("out += _")]
    widest = max(packs, key=lambda s: s.count(","))
    assert widest.count(",") + 1 == 21
    assert widest.startswith("out += _T") and "[(len(out) + 4) & 7](" in widest  # by phase
    assert "_w1" not in source  # Point[], ColorRGBA[], UVCoordinate[] are packed inline


# --------------------------------------------------------------------------------------------
# Inputs the compiled path leaves to the checked one: same bytes, counted
# --------------------------------------------------------------------------------------------


def _header(**changes: Any) -> dict[str, Any]:
    msg: dict[str, Any] = {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "ab"}
    msg.update(changes)
    return msg


@pytest.mark.parametrize(
    ("changes", "checked"),
    [
        ({"stamp": {"sec": np.True_, "nanosec": 2}}, 1),  # np.bool_ is no int to struct
        ({"stamp": collections.OrderedDict(sec=1, nanosec=2)}, 1),
        ({"stamp": types.MappingProxyType({"sec": 1, "nanosec": 2})}, 1),
        ({"frame_id": np.str_("ab")}, 1),
        ({"stamp": {"sec": True, "nanosec": 2}}, 0),  # bool is an int, packed as such
        ({"stamp": {"sec": np.uint64(7), "nanosec": np.int8(2)}}, 0),
    ],
)
def test_unusual_values_take_the_checked_path_with_the_same_bytes(changes, checked):
    encoder = MessageEncoder("std_msgs/msg/Header")
    message = _header(**changes)
    assert encoder.encode(message) == ref.MessageEncoder("std_msgs/msg/Header").encode(message)
    assert encoder.checked_encodes == checked


def _scan(**changes: Any) -> dict[str, Any]:
    msg: dict[str, Any] = {
        "header": _header(),
        "angle_min": 0.0,
        "angle_max": 1.0,
        "angle_increment": 0.5,
        "time_increment": 0.0,
        "scan_time": 0.0,
        "range_min": 0.0,
        "range_max": 1.0,
        "ranges": np.array([1.0, 2.0, 3.0], np.float32),
        "intensities": [],
    }
    msg.update(changes)
    return msg


@pytest.mark.parametrize(
    ("changes", "checked"),
    [
        ({"angle_min": fractions.Fraction(1, 3)}, 1),
        ({"angle_min": np.float16(0.5)}, 1),  # compared with float32 limits: left out
        ({"ranges": np.arange(6, dtype=np.float32)[::2]}, 1),  # not contiguous
        ({"ranges": np.array([1.0, 2.0], ">f4")}, 0),  # big-endian: converted
        ({"ranges": np.array([1.0, 2.0])}, 0),  # float64: converted to float32
        ({"ranges": [1, 2, 3]}, 0),
        ({"ranges": np.zeros(0, np.int16), "intensities": ()}, 0),
    ],
)
def test_unusual_arrays_and_numbers_give_the_same_bytes(changes, checked):
    encoder = MessageEncoder("sensor_msgs/msg/LaserScan")
    message = _scan(**changes)
    assert encoder.encode(message) == ref.MessageEncoder(encoder.type_name).encode(message)
    assert encoder.checked_encodes == checked


def test_bool_fields_take_0_and_1_and_bytes_like_payloads():
    image = {
        "header": _header(),
        "height": 1,
        "width": 3,
        "encoding": "mono8",
        "is_bigendian": 1,
        "step": 3,
        "data": b"\x01\x02\xff",
    }
    expected = _same("sensor_msgs/msg/Image", image)
    for data in (bytearray(b"\x01\x02\xff"), memoryview(b"\x01\x02\xff"), [1, 2, 255]):
        assert _same("sensor_msgs/msg/Image", {**image, "data": data}) == expected
    cloud = enc.encode_point_cloud(PointCloud(T, "c", np.ones((2, 3), np.float32)))
    for flag in (0, 1, np.True_):
        _same("sensor_msgs/msg/PointCloud2", {**cloud, "is_dense": flag})


def test_float32_limits():
    top = 3.4028234663852886e38
    for value in (top, -top, math.inf, -math.inf, math.nan, 1e-46, 2**127):
        _same("sensor_msgs/msg/LaserScan", _scan(range_max=value))
    # Just past the largest float32: struct would round it down, both refuse it.
    for value in (3.4028235e38, -3.4028235e38, 1e39, 2**129):
        with pytest.raises(RecordingError, match=r"field 'range_max' expected a float32 value"):
            MessageEncoder("sensor_msgs/msg/LaserScan").encode(_scan(range_max=value))


# --------------------------------------------------------------------------------------------
# Errors: the reference's exception and text for every kind of broken field
# --------------------------------------------------------------------------------------------

_BAD_VALUES: list[Any] = [
    None,
    "s",
    "a\x00b",
    1.5,
    -1,
    2**64,
    10**400,
    True,
    np.True_,
    np.float64(0.5),
    np.int64(-7),
    3.5e38,
    [],
    [1.5],
    [{}],
    {},
    np.zeros((2, 2)),
    np.zeros(3, np.int16),
    b"ab",
]


def _paths(value: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path] if path else []
    if isinstance(value, dict):
        for key, item in value.items():
            out += _paths(item, (*path, key))
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            out += _paths(item, (*path, i))
    return out


def _mutated(message: Any, path: tuple[Any, ...], action: str, bad: Any = None) -> Any:
    copied = copy.deepcopy(message)
    parent = copied
    for key in path[:-1]:
        parent = parent[key]
    if isinstance(parent, tuple):
        return None  # tuples are not mutated in place; their lists are covered
    last = path[-1]
    if action == "delete":
        if not isinstance(parent, dict):
            return None
        del parent[last]
    elif action == "extra":
        target = parent[last]
        if not isinstance(target, dict):
            return None
        target["zz_extra"] = 0
    else:
        parent[last] = bad
    return copied


def _broken_messages(type_name: str, message: Any) -> list[Any]:
    out: list[Any] = [_mutated({"m": message}, ("m",), "extra")["m"], [message], None]
    for path in _paths(message):
        out.append(_mutated(message, path, "delete"))
        out.append(_mutated(message, path, "extra"))
        out.extend(_mutated(message, path, "set", bad) for bad in _BAD_VALUES)
    return [m for m in out if m is not None]


def _samples() -> list[tuple[str, Any]]:
    grid = enc.encode_occupancy_grid(np.zeros((2, 3), np.int8), 0.05, (1.0, 2.0, 0.5), T, "map")
    dets = [Detection(3, "person", 0.5, (1.0, 2.0, 30.0, 40.0))]
    return [
        ("sensor_msgs/msg/LaserScan", _scan()),
        ("vision_msgs/msg/Detection2DArray", enc.encode_detections(dets, T, "cam")),
        (
            "foxglove_msgs/msg/ImageAnnotations",
            enc.encode_image_annotations([(1, 2, 3, 4)], ["person"], None, T),
        ),
        (
            "visualization_msgs/msg/MarkerArray",
            enc.encode_marker_array_cylinders([Cylinder(np.ones(3), 0.5, 1.5, "odom", "a")], T),
        ),
        ("nav_msgs/msg/OccupancyGrid", grid),
        (
            "sensor_msgs/msg/PointCloud2",
            enc.encode_point_cloud(PointCloud(T, "c", np.ones((2, 3), np.float32))),
        ),
    ]


@pytest.mark.parametrize(("type_name", "message"), _samples(), ids=[t for t, _ in _samples()])
def test_broken_messages_raise_exactly_what_the_reference_raises(type_name, message):
    encoder, reference = MessageEncoder(type_name), ref.MessageEncoder(type_name)
    broken = _broken_messages(type_name, message)
    assert len(broken) > 100
    kinds = collections.Counter()
    for bad in broken:
        ours, theirs = _outcome(encoder, bad), _outcome(reference, bad)
        assert ours == theirs, bad
        kinds[ours[0]] += 1
    assert kinds["RecordingError"] > len(broken) // 2  # mostly errors, some still valid


def test_broken_hand_made_messages_raise_what_the_reference_raises(custom_types):
    rng = random.Random(11)
    for name in ("Scalars", "Arrays", "Nest"):
        type_name = f"{PKG}/msg/{name}"
        encoder, reference = MessageEncoder(type_name), ref.MessageEncoder(type_name)
        message = _message(type_name, rng)
        broken = _broken_messages(type_name, message)
        if name == "Nest":
            broken = broken[::7]  # a big tree: a sample of its mutations
        for bad in broken:
            assert _outcome(encoder, bad) == _outcome(reference, bad)


def test_bounds_are_checked_with_the_reference_messages(custom_types):
    rng = random.Random(5)
    arrays = _message(f"{PKG}/msg/Arrays", rng)
    scalars = _message(f"{PKG}/msg/Scalars", rng)
    cases = [
        (f"{PKG}/msg/Scalars", {**scalars, "o": "abcdef"}, r"'o' expected at most 5 bytes"),
        (f"{PKG}/msg/Arrays", {**arrays, "o": ["a", "b", "c"]}, r"'o' expected at most 2 elem"),
        (f"{PKG}/msg/Arrays", {**arrays, "o": ["abcd"]}, r"'o\[0\]' expected at most 3 bytes"),
        (f"{PKG}/msg/Arrays", {**arrays, "p": ["a"]}, r"'p' expected exactly 2 elements"),
        (f"{PKG}/msg/Arrays", {**arrays, "c": b"abcd"}, r"'c' expected at most 3 elements"),
        (f"{PKG}/msg/Arrays", {**arrays, "e": b"ab"}, r"'e' expected exactly 3 elements"),
        (f"{PKG}/msg/Arrays", {**arrays, "k": [1, 2, 3]}, r"'k' expected at most 2 elements"),
        (f"{PKG}/msg/Scalars", {**scalars, "k": 2**64}, r"'k' expected uint64 in \[0, "),
        (f"{PKG}/msg/Scalars", {**scalars, "a": 2}, r"'a' expected a bool, found int 2"),
    ]
    for type_name, message, match in cases:
        with pytest.raises(RecordingError, match=match):
            MessageEncoder(type_name).encode(message)
        with pytest.raises(RecordingError, match=match):
            ref.MessageEncoder(type_name).encode(message)


def test_unknown_and_wstring_types_fail_at_construction_as_before(custom_types):
    with pytest.raises(RecordingError, match=r"'my_msgs/msg/Thing': no shipped definition"):
        MessageEncoder("my_msgs/Thing")
    _SPECS[f"{PKG}/msg/W"] = parse_msg("wstring w\n", f"{PKG}/msg/W")
    try:
        with pytest.raises(RecordingError, match=r"wstring fields are not supported"):
            MessageEncoder(f"{PKG}/msg/W")
    finally:
        del _SPECS[f"{PKG}/msg/W"]


# --------------------------------------------------------------------------------------------
# Round trips and files
# --------------------------------------------------------------------------------------------


def _as_dict(type_name: str, decoded: Any) -> dict[str, Any]:
    """A decoded message (ours or mcap_ros2's) back as an encoder dict."""
    out: dict[str, Any] = {}
    for f in message_spec(type_name).fields:
        value, ft = getattr(decoded, f.name), f.type
        if not ft.is_primitive:
            if ft.array:
                out[f.name] = [_as_dict(ft.base, v) for v in value]
            else:
                out[f.name] = _as_dict(ft.base, value)
        elif ft.array and ft.base in ("uint8", "byte", "char"):
            out[f.name] = bytes(value)
        elif ft.array and ft.base != "string":
            out[f.name] = np.asarray(value, dtype=_DTYPES[ft.base])
        else:
            out[f.name] = value
    return out


def _process_like_messages() -> list[tuple[str, str, dict[str, Any]]]:
    rng = np.random.default_rng(0)
    dets = [
        Detection(i, f"c{i}", 0.9 - 0.1 * i, (10.0 * i, 20.0, 10.0 * i + 25.5, 80.25))
        for i in range(4)
    ]
    boxes = [BoxAnnotation(7, "car", (1.0, 2.0, 3.0, 4.0), 0.125)]
    cylinders = [
        Cylinder(rng.normal(size=3), 0.3 + 0.1 * i, 1.2, "odom", f"l{i}") for i in range(3)
    ]
    grid = rng.integers(-1, 101, size=(37, 53)).astype(np.int8)
    return [
        ("/l/det", enc.DETECTION2D_ARRAY, enc.encode_detections(dets, T, "cam_left")),
        ("/r/det", enc.DETECTION2D_ARRAY, enc.encode_detections([], T, "cam_right")),
        ("/truth", enc.DETECTION2D_ARRAY, enc.encode_box_annotations(boxes, T, "cam_left")),
        (
            "/ann",
            enc.IMAGE_ANNOTATIONS,
            enc.encode_image_annotations([d.box for d in dets], ["a", "b", "é", ""], None, T),
        ),
        (
            "/pts",
            enc.POINT_CLOUD2,
            enc.encode_point_cloud(
                PointCloud(T, "cam_left", rng.normal(size=(1001, 3)).astype(np.float32))
            ),
        ),
        (
            "/mk",
            enc.MARKER_ARRAY,
            enc.encode_marker_array_cylinders(cylinders, T, clear_previous=True),
        ),
        ("/map", enc.OCCUPANCY_GRID, enc.encode_occupancy_grid(grid, 0.05, (1, 2, 0.3), T)),
    ]


@pytest.mark.parametrize("type_name", known_types())
def test_round_trip_through_our_decoder_and_mcap_ros2(type_name):
    from mcap_ros2._dynamic import generate_dynamic

    text = schema_text(type_name)
    ours = compile_decoder(type_name, text)
    theirs = generate_dynamic(type_name, text)[type_name]
    rng = random.Random(f"rt {type_name}")
    for _ in range(4):
        data = MessageEncoder(type_name).encode(_message(type_name, rng))
        for decoded in (ours(data), theirs(data)):
            assert MessageEncoder(type_name).encode(_as_dict(type_name, decoded)) == data


def test_process_outputs_round_trip_and_match_the_reference():
    for _, schema, message in _process_like_messages():
        data = _same(schema, message)
        decoded = compile_decoder(schema, schema_text(schema))(data)
        assert MessageEncoder(schema).encode(_as_dict(schema, decoded)) == data


class _ReferenceEncoder(ref.MessageEncoder):
    """The first version, with the method the writer calls now."""

    def encode_buffer(self, message: Any, *, where: str = "") -> bytes:
        return self.encode(message, where=where)


def test_recordings_are_byte_identical_to_the_first_versions(tmp_path, monkeypatch):
    def write(path: Path) -> bytes:
        with mcap_writer.RecordingWriter(path, chunk_size=4096) as writer:
            for frame in range(5):
                for topic, schema, message in _process_like_messages():
                    writer.write(topic, schema, message, T + frame * 100_000_000)
        return path.read_bytes()

    ours = write(tmp_path / "ours.mcap")
    monkeypatch.setattr(mcap_writer, "MessageEncoder", _ReferenceEncoder)
    assert write(tmp_path / "theirs.mcap") == ours
    assert len(ours) > 50_000
