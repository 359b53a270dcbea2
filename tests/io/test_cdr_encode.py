"""CDR serialisation: exact bytes, parity with two independent serializers, error paths."""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pytest

from stereoviz.errors import RecordingError
from stereoviz.io.cdr_encode import MessageEncoder, encode_message
from stereoviz.io.msgdefs import FieldType, known_types, message_spec, schema_text

HEADER = {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "ab"}


def test_header_bytes_by_hand():
    expected = (
        b"\x00\x01\x00\x00"  # CDR little-endian encapsulation
        + struct.pack("<iI", 1, 2)
        + struct.pack("<I", 3)  # "ab" + NUL
        + b"ab\x00"
    )
    assert encode_message("std_msgs/msg/Header", HEADER) == expected


def test_alignment_is_counted_from_the_end_of_the_encapsulation_header():
    # PointField: string name, uint32 offset, uint8 datatype, uint32 count.
    msg = {"name": "x", "offset": 4, "datatype": 7, "count": 1}
    expected = (
        b"\x00\x01\x00\x00"
        + struct.pack("<I", 2)
        + b"x\x00"  # body offset 6
        + b"\x00\x00"  # pad to 8
        + struct.pack("<I", 4)
        + b"\x07"  # body offset 13
        + b"\x00\x00\x00"  # pad to 16
        + struct.pack("<I", 1)
    )
    assert encode_message("sensor_msgs/msg/PointField", msg) == expected


def test_float64_fields_align_to_8():
    msg = {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "a"},
        "child_frame_id": "b",
        "transform": {
            "translation": {"x": 1.0, "y": 2.0, "z": 3.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
    }
    data = encode_message("geometry_msgs/msg/TransformStamped", msg)
    # body: sec 0-4, nanosec 4-8, len 8-12, "a\0" 12-14, pad, len 16-20, "b\0" 20-22, pad to 24
    assert len(data) == 4 + 24 + 7 * 8
    assert data[4 + 22 : 4 + 24] == b"\x00\x00"
    assert struct.unpack_from("<7d", data, 4 + 24) == (1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)


def test_empty_float64_sequence_adds_no_padding():
    msg = {
        "header": HEADER,
        "height": 0,
        "width": 0,
        "distortion_model": "",
        "d": [],
        "k": [0.0] * 9,
        "r": [0.0] * 9,
        "p": [0.0] * 12,
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }
    data = encode_message("sensor_msgs/msg/CameraInfo", msg)
    # body: header 0-15, pad, height 16-20, width 20-24, model length 24-28 + NUL 28-29, pad,
    # d count 32-36, k aligned to 40 (nothing for the empty d), 30 doubles to 280, binning to
    # 288, roi 4 x uint32 + bool = 17 bytes.
    assert len(data) == 4 + 288 + 17
    assert struct.unpack_from("<I", data, 4 + 32) == (0,)


def test_numpy_and_list_inputs_give_identical_bytes():
    base = {
        "header": HEADER,
        "angle_min": -1.0,
        "angle_max": 1.0,
        "angle_increment": 0.5,
        "time_increment": 0.0,
        "scan_time": 0.1,
        "range_min": 0.1,
        "range_max": 10.0,
    }
    as_numpy = {
        **base,
        "ranges": np.array([1.5, 2.5, np.inf], np.float32),
        "intensities": np.zeros(0),
    }
    as_lists = {**base, "ranges": [1.5, 2.5, float("inf")], "intensities": []}
    assert encode_message("sensor_msgs/msg/LaserScan", as_numpy) == encode_message(
        "sensor_msgs/msg/LaserScan", as_lists
    )


def test_uint8_arrays_accept_bytes_bytearray_memoryview_ndarray_and_lists():
    def image(data: Any) -> dict:
        return {
            "header": HEADER,
            "height": 1,
            "width": 3,
            "encoding": "mono8",
            "is_bigendian": False,  # a bool is a valid uint8
            "step": 3,
            "data": data,
        }

    ref = encode_message("sensor_msgs/msg/Image", image(b"\x01\x02\xff"))
    assert ref.endswith(struct.pack("<I", 3) + b"\x01\x02\xff")
    for data in (
        bytearray(b"\x01\x02\xff"),
        memoryview(b"\x01\x02\xff"),
        np.array([1, 2, 255], np.uint8),
        [1, 2, 255],
    ):
        assert encode_message("sensor_msgs/msg/Image", image(data)) == ref


# --------------------------------------------------------------------------------------------
# Parity with mcap_ros2's and rosbags' serializers for every shipped type
# --------------------------------------------------------------------------------------------


def _sample(type_name: str, seed: int) -> dict:
    """A deterministic message filling every field, sequences of 0, 1 or 2 elements."""
    out: dict[str, Any] = {}
    for i, field in enumerate(message_spec(type_name).fields):
        k = seed + i
        out[field.name] = _sample_value(field.type, k)
    return out


def _scalar(base: str, k: int) -> Any:
    if base == "string":
        return "é" * (k % 3) + "s" * (k % 4)
    if base == "bool":
        return k % 2 == 1
    if base in ("float32", "float64"):
        return (k % 7) * 0.25 - 0.5
    signed = base.startswith("int")
    return (-1 if signed and k % 2 else 1) * (k % 100)


def _sample_value(ftype: FieldType, k: int) -> Any:
    if ftype.array == "":
        return _scalar(ftype.base, k) if ftype.is_primitive else _sample(ftype.base, k)
    n = ftype.length if ftype.array == "fixed" else k % 3
    items = [
        _scalar(ftype.base, k + j) if ftype.is_primitive else _sample(ftype.base, k + j)
        for j in range(n)
    ]
    if ftype.base in ("uint8", "byte", "char"):
        return bytes(items)
    return items


@pytest.mark.parametrize("type_name", known_types())
@pytest.mark.parametrize("seed", [0, 1, 5])
def test_bytes_identical_to_mcap_ros2_serializer(type_name, seed):
    from mcap_ros2._dynamic import serialize_dynamic

    msg = _sample(type_name, seed)
    theirs = serialize_dynamic(type_name, schema_text(type_name))[type_name](msg)
    assert encode_message(type_name, msg) == theirs


@pytest.mark.parametrize("type_name", known_types())
@pytest.mark.parametrize("seed", [0, 1, 5])
def test_rosbags_reads_and_rewrites_identical_bytes(type_name, seed):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema_text(type_name), type_name))
    ours = encode_message(type_name, _sample(type_name, seed))
    assert bytes(store.serialize_cdr(store.deserialize_cdr(ours, type_name), type_name)) == ours


# --------------------------------------------------------------------------------------------
# Errors name the field path
# --------------------------------------------------------------------------------------------


def _scan(**changes: Any) -> dict:
    msg = {
        "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "laser"},
        "angle_min": 0.0,
        "angle_max": 1.0,
        "angle_increment": 0.5,
        "time_increment": 0.0,
        "scan_time": 0.0,
        "range_min": 0.0,
        "range_max": 1.0,
        "ranges": [1.0, 2.0, 3.0],
        "intensities": [],
    }
    msg.update(changes)
    return msg


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        (
            {"header": {"stamp": {"sec": 1}, "frame_id": "x"}},
            r"field 'header\.stamp\.nanosec' is missing "
            r"\(required by builtin_interfaces/msg/Time\)",
        ),
        ({"angle_min": "0"}, r"field 'angle_min' expected a number \(float32\), found str '0'"),
        ({"angle_min": 1e39}, r"field 'angle_min' expected a float32 value, found 1e\+39"),
        (
            {"ranges": np.zeros((2, 2))},
            r"field 'ranges' expected a 1-D array \(float32\[\]\), found shape \(2, 2\)",
        ),
        ({"ranges": ["a"]}, r"field 'ranges' expected numbers \(float32\[\]\), found dtype <U1"),
        (
            {"ranges": 3.0},
            r"field 'ranges' expected a 1-D array or sequence \(float32\[\]\), found float 3\.0",
        ),
        (
            {"header": {"stamp": {"sec": 1, "nanosec": -1}, "frame_id": "x"}},
            r"field 'header\.stamp\.nanosec' expected uint32 in \[0, 4294967295\], found -1",
        ),
        (
            {"header": {"stamp": {"sec": 1.5, "nanosec": 0}, "frame_id": "x"}},
            r"field 'header\.stamp\.sec' expected an integer \(int32\), found float 1\.5",
        ),
        (
            {"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "a\x00b"}},
            r"field 'header\.frame_id' expected a string without NUL characters",
        ),
        (
            {"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": 7}},
            r"field 'header\.frame_id' expected str, found int 7",
        ),
        (
            {"header": None},
            r"field 'header' expected a dict for std_msgs/msg/Header, found NoneType None",
        ),
        ({"rangez": []}, r"field 'rangez' is not a field of sensor_msgs/msg/LaserScan"),
    ],
)
def test_field_errors_name_the_path(changes, match):
    with pytest.raises(
        RecordingError, match=r"^topic '/scan' \(sensor_msgs/msg/LaserScan\): " + match
    ):
        MessageEncoder("sensor_msgs/LaserScan").encode(_scan(**changes), where="topic '/scan'")


def test_missing_top_level_field():
    msg = _scan()
    del msg["ranges"]
    with pytest.raises(
        RecordingError, match=r"^sensor_msgs/msg/LaserScan: field 'ranges' is missing"
    ):
        encode_message("sensor_msgs/msg/LaserScan", msg)


def test_not_a_dict():
    with pytest.raises(
        RecordingError,
        match=r"^std_msgs/msg/Header: expected a dict for std_msgs/msg/Header, found list",
    ):
        encode_message("std_msgs/msg/Header", [1, 2])


def test_array_element_errors_carry_the_index():
    msg = {"transforms": [{"header": HEADER, "child_frame_id": "c", "transform": {}}]}
    with pytest.raises(
        RecordingError, match=r"field 'transforms\[0\]\.transform\.translation' is missing"
    ):
        encode_message("tf2_msgs/msg/TFMessage", msg)


def test_fixed_array_length_is_checked():
    msg = {
        "pose": {
            "position": {"x": 0, "y": 0, "z": 0},
            "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
        },
        "covariance": [0.0] * 35,
    }
    with pytest.raises(
        RecordingError, match=r"field 'covariance' expected exactly 36 elements, found 35"
    ):
        encode_message("geometry_msgs/msg/PoseWithCovariance", msg)


def test_integer_arrays_refuse_floats_and_out_of_range_values():
    grid = {
        "header": HEADER,
        "info": {
            "map_load_time": {"sec": 0, "nanosec": 0},
            "resolution": 0.05,
            "width": 2,
            "height": 1,
            "origin": {
                "position": {"x": 0, "y": 0, "z": 0},
                "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
            },
        },
    }
    with pytest.raises(
        RecordingError, match=r"field 'data' expected integers \(int8\[\]\), found dtype float64"
    ):
        encode_message("nav_msgs/msg/OccupancyGrid", {**grid, "data": np.array([0.0, 1.0])})
    with pytest.raises(
        RecordingError, match=r"field 'data' expected integers \(int8\[\]\), found a float element"
    ):
        encode_message("nav_msgs/msg/OccupancyGrid", {**grid, "data": [0, 1.0]})
    with pytest.raises(
        RecordingError,
        match=r"field 'data' expected int8 values in \[-128, 127\], found \[-1, 200\]",
    ):
        encode_message("nav_msgs/msg/OccupancyGrid", {**grid, "data": np.array([-1, 200])})
    ok = encode_message(
        "nav_msgs/msg/OccupancyGrid", {**grid, "data": np.array([-1, 100], np.int64)}
    )
    assert ok.endswith(struct.pack("<I", 2) + b"\xff\x64")


def test_unknown_types_fail_when_the_encoder_is_built():
    with pytest.raises(RecordingError, match=r"'my_msgs/msg/Thing': no shipped definition"):
        MessageEncoder("my_msgs/Thing")
