"""cdr_decode: the compiled CDR decoder against mcap_ros2's on real recordings, hand-built
payloads for the wire rules (alignment, byte order, strings, sequences, bounds), damaged and
hostile payloads, and its place in the reader (fallback to mcap_ros2)."""

from __future__ import annotations

import dataclasses
import math
import struct
import sys
import tracemalloc
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _build as B  # noqa: E402

from stereoviz.errors import RecordingError, RecordingWarning  # noqa: E402
from stereoviz.io import ros_decode  # noqa: E402
from stereoviz.io.cdr_decode import (  # noqa: E402
    CdrDecoder,
    CdrError,
    CdrMessage,
    UnsupportedSchema,
    compile_decoder,
)
from stereoviz.io.mcap_reader import Recording  # noqa: E402

RECORDINGS = Path(__file__).resolve().parents[2] / "recordings"
SHIPPED = sorted(p.stem for p in RECORDINGS.glob("*.mcap"))
#: Every file of ../shared/data carrying ros2msg/cdr channels (a test checks the list is whole).
SHARED_ROS2 = [
    "ros2/nav2_turtlebot_tf_odom.mcap",
    "ros2/rosbag2_cdr_test.mcap",
    "ros2/rosbag2_only_topics.mcap",
    "ros2/rosbag2_seek_short_schema_name.mcap",
    "ros2/rosbag2_supported_ros2_messages.mcap",
    "ros2/rosbag2_talker_zstd.mcap",
    "ros2/rosbags_writer_all_types.mcap",
]
NATIVE = {
    "bool": "?", "char": "i1", "int8": "i1", "int16": "i2", "uint16": "u2", "int32": "i4",
    "uint32": "u4", "int64": "i8", "uint64": "u8", "float32": "f4", "float64": "f8",
}  # fmt: skip


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


class W:
    """A hand-built CDR payload: each primitive aligned to its size, counted after the header."""

    def __init__(self, endian: str = "<") -> None:
        self.e = endian
        self.buf = bytearray(b"\x00\x01\x00\x00" if endian == "<" else b"\x00\x00\x00\x00")

    def put(self, code: str, *values: Any) -> W:
        size = struct.calcsize(code)
        for v in values:
            self.buf += bytes(-(len(self.buf) - 4) % size)
            self.buf += struct.pack(self.e + code, v)
        return self

    def string(self, text: str, count: int | None = None) -> W:
        data = text.encode()
        self.put("I", len(data) + 1 if count is None else count)
        self.buf += data + (b"\x00" if count is None or count else b"")
        return self

    def raw(self, data: bytes) -> W:
        self.buf += data
        return self

    def done(self) -> bytes:
        return bytes(self.buf)


def mcap_ros2_decode(name: str, text: str, data: bytes) -> Any:
    from mcap_ros2._dynamic import generate_dynamic

    return generate_dynamic(name, text)[name](data)


def same(ours: Any, theirs: Any, ftype: str, path: str) -> None:
    """``ours`` (compiled) equals ``theirs`` (mcap_ros2) field by field: numeric arrays by value
    and exact native dtype of the declared type, byte arrays by content, scalars by type."""
    base = ftype.split("[")[0].split("<=")[0]
    if "[" in ftype and not isinstance(ours, list):
        if base in ("uint8", "byte"):
            assert isinstance(ours, memoryview) and isinstance(theirs, bytes), path
            assert bytes(ours) == theirs, path
            return
        assert isinstance(ours, np.ndarray) and isinstance(theirs, list), (path, type(ours))
        assert ours.dtype == np.dtype(NATIVE[base]) and ours.shape == (len(theirs),), path
        assert ours.flags.writeable and ours.flags.aligned, path
        for x, y in zip(ours.tolist(), theirs, strict=True):
            assert type(x) is type(y) and (x == y or (x != x and y != y)), (path, x, y)
        return
    if isinstance(ours, list):
        assert isinstance(theirs, list) and len(ours) == len(theirs), path
        element = ftype.rsplit("[", 1)[0]
        for i, (x, y) in enumerate(zip(ours, theirs, strict=True)):
            same(x, y, element, f"{path}[{i}]")
        return
    if isinstance(ours, CdrMessage):
        names = list(type(ours).__slots__)
        assert names == list(theirs.__slots__), path
        assert ours._type == theirs._type, path
        for k in names:
            same(getattr(ours, k), getattr(theirs, k), ours._field_types[k], f"{path}.{k}")
        return
    assert type(ours) is type(theirs), (path, type(ours), type(theirs))
    assert ours == theirs or (isinstance(ours, float) and math.isnan(ours) and theirs != theirs)


def same_value(a: Any, b: Any, path: str) -> None:
    """Converted stereoviz values (dataclasses, lists of them) are equal."""
    if isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            same_value(x, y, f"{path}[{i}]")
    elif dataclasses.is_dataclass(a):
        assert type(a) is type(b), path
        for f in dataclasses.fields(a):
            same_value(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b or (a != a and b != b), path


def convert(schema: str, msg: Any) -> Any:
    try:
        return ros_decode.convert(schema, msg, topic="/t", log_time_ns=0)
    except RecordingError as exc:
        return f"error: {exc}"


def check_file(path: Path) -> int:
    """Every ros2msg/cdr message of ``path`` decodes as mcap_ros2 decodes it, and converts to
    the same stereoviz value. Returns the number of messages compared."""
    from mcap_ros2.decoder import DecoderFactory

    factory, count = DecoderFactory(), 0
    with Recording(path) as rec:
        for m in rec.raw_messages():
            ch = rec._channels[m.channel_id]
            schema = rec._schemas[ch.schema_id]
            if ch.message_encoding != "cdr" or schema.encoding != "ros2msg":
                continue
            ours = compile_decoder(schema.name, schema.data)(m.data)
            theirs = factory.decoder_for("cdr", schema)(m.data)
            same(ours, theirs, "", f"{path.name} {m.topic} at {m.log_time_ns}")
            if ros_decode.is_supported(schema.name):
                same_value(convert(schema.name, ours), convert(schema.name, theirs), m.topic)
            count += 1
    return count


# --------------------------------------------------------------------------------------------
# Equivalence with mcap_ros2 on real recordings
# --------------------------------------------------------------------------------------------


@pytest.mark.slow  # ~2,500 messages decoded twice and converted twice (JPEGs included)
@pytest.mark.parametrize("name", SHIPPED)
def test_every_message_of_a_shipped_recording_decodes_as_mcap_ros2_does(name: str) -> None:
    assert check_file(RECORDINGS / f"{name}.mcap") > 900


@pytest.mark.parametrize("name", SHARED_ROS2)
def test_every_ros2_message_of_the_shared_data_decodes_as_mcap_ros2_does(
    shared_data: Path, name: str
) -> None:
    assert check_file(shared_data / name) >= 3


def test_the_shared_data_list_names_every_file_with_ros2_messages(shared_data: Path) -> None:
    found = []
    for path in sorted(shared_data.rglob("*.mcap")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RecordingWarning)
            with Recording(path) as rec:
                kinds = {rec.channel_schema(m.channel_id)[1::2] for m in rec.raw_messages()}
        if ("ros2msg", "cdr") in kinds:
            found.append(path.relative_to(shared_data).as_posix())
    assert found == SHARED_ROS2


# --------------------------------------------------------------------------------------------
# Wire rules, hand-built
# --------------------------------------------------------------------------------------------

MIXED = "uint8 a\nfloat64 b\nuint8 c\nint16 d\nint64 e\nbool f\nuint32 g"


@pytest.mark.parametrize("endian", ["<", ">"])
def test_a_uint8_then_a_float64_skips_seven_padding_bytes(endian: str) -> None:
    w = W(endian).put("B", 7).put("d", -1.5).put("B", 200).put("h", -3).put("q", -(2**40))
    data = w.put("?", True).put("I", 4_000_000_000).done()
    # padding: 7 after a, 1 after c, 4 after d; 8 + 8 + 1 + 1 + 2 + 4 + 8 + 1 + 3 + 4 = 40
    assert len(data) == 4 + 40 and data[5:12] == bytes(7)
    msg = compile_decoder("t/Mixed", MIXED)(data)
    assert (msg.a, msg.b, msg.c, msg.d, msg.e, msg.f, msg.g) == (
        7, -1.5, 200, -3, -(2**40), True, 4_000_000_000,
    )  # fmt: skip
    same(msg, mcap_ros2_decode("t/Mixed", MIXED, data), "", "mixed")


@pytest.mark.parametrize("text", ["", "a", "ab", "abc", "abcd", "abcde", "abcdef", "abcdefg"])
def test_alignment_after_a_string_is_counted_from_after_the_header(text: str) -> None:
    schema = "string s\nfloat64 x\nuint16 y\nfloat32[] z\nint64[] w"
    data = W().string(text).put("d", 2.25).put("H", 9).put("I", 2).put("f", 1.5, -0.5)
    data = data.put("I", 1).put("q", -7).done()
    msg = compile_decoder("t/S", schema)(data)
    assert (msg.s, msg.x, msg.y, msg.z.tolist(), msg.w.tolist()) == (
        text,
        2.25,
        9,
        [1.5, -0.5],
        [-7],
    )
    same(msg, mcap_ros2_decode("t/S", schema, data), "", text)


def test_an_empty_sequence_is_not_aligned_but_a_full_one_is() -> None:
    schema = "float64[] v\nuint32 after"
    empty = W().put("I", 0).put("I", 7).done()
    assert len(empty) == 4 + 8  # 'after' right behind the count, at 4 mod 8
    assert compile_decoder("t/E", schema)(empty).after == 7
    full = W().put("I", 1).put("d", 0.5).put("I", 8).done()
    assert len(full) == 4 + 20 and full[8:12] == bytes(4)  # 4 padding bytes before the float64
    msg = compile_decoder("t/E", schema)(full)
    assert msg.v.tolist() == [0.5] and msg.after == 8


INNER = "uint8 a\nfloat64 b"  # first field 1-aligned, largest 8: elements lay out differently
POINT = "float64 x\nfloat64 y\nfloat64 z"
NESTED = (
    "uint8 head\nInner[] inners\nuint8 gap\nPoint[] points\nInner[2] pair\nuint8 gap2\n"
    "Point[2] corners\nPoly[] polys\nInner[<=3] few\nuint8 tail\n"
    f"{B.SEP}\nMSG: t/Inner\n{INNER}\n{B.SEP}\nMSG: t/Point\n{POINT}\n"
    f"{B.SEP}\nMSG: t/Poly\nstring name\nPoint[] pts\nInner inner"
)


def nested_payload(endian: str) -> bytes:
    w = W(endian).put("B", 1)
    w.put("I", 2).put("B", 10).put("d", 1.0).put("B", 11).put("d", 2.0)  # inners
    w.put("B", 2)  # gap
    w.put("I", 2).put("d", 1, 2, 3, 4, 5, 6)  # points
    w.put("B", 12).put("d", 3.0).put("B", 13).put("d", 4.0)  # pair
    w.put("B", 3)  # gap2
    w.put("d", 7, 8, 9, 10, 11, 12)  # corners
    w.put("I", 2)  # polys
    w.string("tri").put("I", 1).put("d", -1, -2, -3).put("B", 14).put("d", 5.0)
    w.string("").put("I", 0).put("B", 15).put("d", 6.0)
    w.put("I", 1).put("B", 16).put("d", 7.0)  # few
    return w.put("B", 4).done()


@pytest.mark.parametrize("endian", ["<", ">"])
def test_nested_arrays_of_messages(endian: str) -> None:
    data = nested_payload(endian)
    msg = compile_decoder("t/Nested", NESTED)(data)
    assert msg.head == 1 and msg.gap == 2 and msg.gap2 == 3 and msg.tail == 4
    assert [(i.a, i.b) for i in msg.inners] == [(10, 1.0), (11, 2.0)]
    assert [(p.x, p.y, p.z) for p in msg.points] == [(1, 2, 3), (4, 5, 6)]
    assert [(i.a, i.b) for i in msg.pair] == [(12, 3.0), (13, 4.0)]
    assert [(p.x, p.y, p.z) for p in msg.corners] == [(7, 8, 9), (10, 11, 12)]
    assert [p.name for p in msg.polys] == ["tri", ""]
    assert [(p.x, p.y, p.z) for p in msg.polys[0].pts] == [(-1, -2, -3)]
    assert msg.polys[1].pts == [] and msg.polys[1].inner.a == 15
    assert [(i.a, i.b) for i in msg.few] == [(16, 7.0)]
    same(msg, mcap_ros2_decode("t/Nested", NESTED, data), "", "nested")
    assert msg == compile_decoder("t/Nested", NESTED)(nested_payload("<>".replace(endian, "")))


def test_strings_with_multibyte_utf8_and_both_empty_spellings() -> None:
    schema = "string a\nstring b\nstring c\nstring[] many\nstring[2] two\nuint8 end"
    text = "Grüße, 東京 🚀"
    assert len(text.encode()) != len(text)
    w = W().string(text).string("").string("", count=0)  # "" as length 1 (NUL) and length 0
    w.put("I", 3).string("ä").string("").string("日本").string("x").string("яз")
    data = w.put("B", 5).done()
    msg = compile_decoder("t/Str", schema)(data)
    assert (msg.a, msg.b, msg.c, msg.many, msg.two, msg.end) == (
        text, "", "", ["ä", "", "日本"], ["x", "яз"], 5
    )  # fmt: skip
    same(msg, mcap_ros2_decode("t/Str", schema, data), "", "strings")


def test_bounded_strings_and_sequences_within_and_over_their_bounds() -> None:
    schema = "string<=5 s\nint32[<=3] v\nstring<=2[<=2] names\nuint8 end"
    decode = compile_decoder("t/Bounded", schema)
    ok = W().string("12345").put("I", 3).put("i", 1, 2, 3).put("I", 2).string("ab").string("c")
    msg = decode(ok.put("B", 9).done())
    assert (msg.s, msg.v.tolist(), msg.names, msg.end) == ("12345", [1, 2, 3], ["ab", "c"], 9)
    with pytest.raises(CdrError, match=r"t/Bounded: s: 6 bytes, its bound is 5"):
        decode(W().string("123456").done())
    with pytest.raises(CdrError, match=r"t/Bounded: v: 4 elements, its bound is 3"):
        decode(W().string("").put("I", 4).put("i", 1, 2, 3, 4).done())
    with pytest.raises(CdrError, match=r"t/Bounded: names: 3 bytes, its bound is 2"):
        decode(W().string("").put("I", 0).put("I", 1).string("abc").done())


def test_fixed_arrays_and_the_types_of_their_values() -> None:
    schema = (
        "bool[3] flags\nchar[2] c\nbyte[2] raw\nuint8[3] u\nint16[2] h\nfloat32[2] f\n"
        "string[2] s\nuint64[1] big\nbool[] more\nchar c1\nbyte b1"
    )
    w = W().put("B", 1, 0, 2).put("b", -1, 5).put("B", 0xAB, 0xCD).put("B", 1, 2, 3)
    w.put("h", -2, 3).put("f", 0.5, -0.25).string("p").string("q").put("Q", 2**64 - 1)
    data = w.put("I", 2).put("B", 0, 9).put("b", -5).put("B", 250).done()
    msg = compile_decoder("t/Fixed", schema)(data)
    assert msg.flags.dtype == np.bool_ and msg.flags.tolist() == [True, False, True]
    assert msg.c.dtype == np.int8 and msg.c.tolist() == [-1, 5]
    assert isinstance(msg.raw, memoryview) and bytes(msg.raw) == b"\xab\xcd"
    assert bytes(msg.u) == b"\x01\x02\x03" and msg.h.dtype == np.int16
    assert msg.f.tolist() == [0.5, -0.25] and msg.s == ["p", "q"]
    assert msg.big.dtype == np.uint64 and int(msg.big[0]) == 2**64 - 1
    assert msg.more.tolist() == [False, True] and (msg.c1, msg.b1) == (-5, 250)
    same(msg, mcap_ros2_decode("t/Fixed", schema, data), "", "fixed")


@pytest.mark.parametrize("endian", ["<", ">"])
def test_numeric_arrays_are_native_aligned_and_writable(endian: str) -> None:
    schema = "uint8 pad\nfloat64[] d\nint32[3] i\nuint16[] h"
    data = W(endian).put("B", 1).put("I", 2).put("d", 1.25, -2.5).put("i", -1, 0, 7)
    data = data.put("I", 1).put("H", 65535).done()
    msg = compile_decoder("t/Arr", schema)(data)
    for arr, values in ((msg.d, [1.25, -2.5]), (msg.i, [-1, 0, 7]), (msg.h, [65535])):
        assert arr.dtype.isnative and arr.flags.aligned and arr.flags.writeable
        assert arr.flags.owndata and arr.tolist() == values
    same(msg, mcap_ros2_decode("t/Arr", schema, data), "", endian)


def test_big_endian_and_little_endian_payloads_give_equal_messages() -> None:
    schema = f"std_msgs/Header header\n{MIXED}\nstring[] names\nfloat32[] r\n{B.SEP}\n"
    schema += "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    schema += f"{B.SEP}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
    out = []
    for endian in "<>":
        w = W(endian).put("i", -5).put("I", 999).string("cam").put("B", 7).put("d", -1.5)
        w.put("B", 200).put("h", -3).put("q", 2**62).put("?", False).put("I", 1)
        w.put("I", 2).string("a").string("bc").put("I", 2).put("f", 0.5, math.inf)
        out.append(compile_decoder("t/Both", schema)(w.done()))
        same(out[-1], mcap_ros2_decode("t/Both", schema, w.done()), "", endian)
    le, be = out
    assert le == be and (be.header.stamp.sec, be.header.frame_id, be.e) == (-5, "cam", 2**62)
    assert be.r.tolist() == [0.5, math.inf] and be.names == ["a", "bc"]


def test_a_message_without_fields_is_one_byte() -> None:
    decode = compile_decoder("std_msgs/Empty", "")
    msg = decode(b"\x00\x01\x00\x00\x00")
    assert type(msg).__slots__ == () and repr(msg) == "Empty()"
    with pytest.raises(
        CdrError, match=r"Empty: structure_needs_at_least_one_member: needs 1 bytes at offset 4"
    ):
        decode(b"\x00\x01\x00\x00")
    schema = f"t/Void v\nuint16 x\nt/Void[2] vs\nuint8 y\n{B.SEP}\nMSG: t/Void\n"
    data = W().raw(b"\x00\x00").put("H", 513).raw(b"\x00\x00").put("B", 9).done()
    msg = compile_decoder("t/HasVoid", schema)(data)
    assert (msg.x, len(msg.vs), msg.y) == (513, 2, 9)
    same(msg, mcap_ros2_decode("t/HasVoid", schema, data), "", "void")


def test_constants_defaults_names_and_equality() -> None:
    schema = (
        "uint8 CUBE=1\nstring NAME='box'\nfloat64 HALF=0.5\nint32 id 5\nfloat64[2] xy [1.0, 2.0]\n"
        "int32 from\nstring class"
    )
    decode = compile_decoder("pkg/msg/Thing", schema)
    data = W().put("i", 3).put("d", 7.0, 8.0).put("i", -1).string("k").done()
    msg = decode(data)
    assert (msg.id, msg.xy.tolist()) == (3, [7.0, 8.0])  # wire values, not the defaults
    assert getattr(msg, "from") == -1 and getattr(msg, "class") == "k"  # Python keywords
    cls = decode.message_class
    assert (cls.CUBE, cls.NAME, cls.HALF, cls._type) == (1, "box", 0.5, "pkg/Thing")
    assert cls._field_types == {
        "id": "int32", "xy": "float64[2]", "from": "int32", "class": "string"
    }  # fmt: skip
    assert repr(msg) == "Thing(id=3, xy=array([7., 8.]), from=-1, class='k')"
    assert msg == decode(data) and msg != decode(W().put("i", 4).put("d", 7, 8).put("i", -1)
                                                 .string("k").done())  # fmt: skip
    assert compile_decoder("pkg/msg/Thing", schema) is decode  # cached per (name, text)


def test_time_and_duration_without_definitions_are_ros2s_signed_seconds() -> None:
    schema = "builtin_interfaces/Time t\nbuiltin_interfaces/Duration d"
    msg = compile_decoder("t/Times", schema)(W().put("i", -2, 5, -3).put("I", 7).done())
    assert (msg.t.sec, msg.t.nanosec, msg.d.sec, msg.d.nanosec) == (-2, 5, -3, 7)


def test_a_type_may_hold_itself_in_an_array() -> None:
    schema = "string name\nTree[] children"
    w = W().string("root").put("I", 2).string("a").put("I", 0).string("b").put("I", 1)
    msg = compile_decoder("t/Tree", schema)(w.string("c").put("I", 0).done())
    assert [c.name for c in msg.children] == ["a", "b"]
    assert msg.children[1].children[0].name == "c" and msg.children[0].children == []


def test_deep_nesting_compiles_to_bounded_source_and_decodes() -> None:
    # 2**12 leaves through 12 levels of two fields each: inlined whole it would be 4096 reads
    # in one function; past a limit nested messages are read by calls.
    depth = 12
    parts = [f"t/L{depth - 1} a\nt/L{depth - 1} b"]
    parts += [f"{B.SEP}\nMSG: t/L{k}\nt/L{k - 1} a\nt/L{k - 1} b" for k in range(depth - 1, 0, -1)]
    text = "\n".join([*parts, f"{B.SEP}\nMSG: t/L0\nuint8 u\nfloat64 x"])
    w = W()
    for i in range(2**depth):
        w.put("B", i % 256).put("d", i / 4)
    decoder = CdrDecoder("t/Deep", text)
    assert decoder.source.count("\n") < 8000
    msg = decoder(w.done())

    def leaves(m: Any) -> list[tuple[int, float]]:
        return [(m.u, m.x)] if hasattr(m, "u") else leaves(m.a) + leaves(m.b)

    assert leaves(msg) == [(i % 256, i / 4) for i in range(2**depth)]
    same(msg, mcap_ros2_decode("t/Deep", text, w.done()), "", "deep")


def test_memoryview_and_bytearray_payloads_decode_like_bytes() -> None:
    schema = "string s\nuint8[] data\nfloat32[] f"
    data = W().string("x").put("I", 3).raw(b"abc").put("I", 1).put("f", 2.0).done()
    decode = compile_decoder("t/Buf", schema)
    framed = b"junk" + data + b"more"
    a = decode(data)
    b = decode(memoryview(framed)[4 : 4 + len(data)])
    c = decode(bytearray(data))
    assert a == b == c and bytes(b.data) == b"abc" and b.data.readonly
    assert b.data.obj is framed  # a view of the payload, not a copy


# --------------------------------------------------------------------------------------------
# Damaged and hostile payloads
# --------------------------------------------------------------------------------------------


def _first_payloads() -> dict[str, tuple[str, bytes, bytes]]:
    """schema name → (schema text, first payload) of the shipped default recording."""
    out: dict[str, tuple[str, bytes, bytes]] = {}
    with Recording(RECORDINGS / "default.mcap") as rec:
        for m in rec.raw_messages():
            if m.schema_name not in out:
                name, _, text, _ = rec.channel_schema(m.channel_id)
                out[name] = (name, text, m.data)
    return out


@pytest.fixture(scope="module")
def payloads() -> dict[str, tuple[str, bytes, bytes]]:
    if not (RECORDINGS / "default.mcap").exists():
        pytest.skip("shipped recording missing")
    return _first_payloads()


@pytest.mark.parametrize(
    "schema",
    [
        "sensor_msgs/msg/LaserScan",
        "sensor_msgs/msg/CameraInfo",
        "tf2_msgs/msg/TFMessage",
        "nav_msgs/msg/Odometry",
        "visualization_msgs/msg/MarkerArray",
        "vision_msgs/msg/Detection2DArray",
        "sensor_msgs/msg/CompressedImage",
    ],
)
def test_a_payload_cut_at_every_offset_is_an_error(payloads: dict, schema: str) -> None:
    name, text, data = payloads[schema]
    decode = compile_decoder(name, text)
    decode(data)
    for cut in range(len(data)):
        try:
            decode(data[:cut])
        except CdrError as exc:
            assert str(exc).startswith(name) and "\n" not in str(exc)
        else:  # only trailing padding may go (writers pad payloads to 4 bytes)
            assert cut >= len(data) - 3 and not any(data[cut:]), (schema, cut, len(data))


def _peak_bytes(fn: Any) -> int:
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


@pytest.mark.parametrize("count", [0xFFFFFFFF, 2**28, -1])  # -1: one more than fits
def test_a_hostile_count_is_an_error_before_any_allocation(payloads: dict, count: int) -> None:
    name, text, data = payloads["sensor_msgs/msg/LaserScan"]
    decode = compile_decoder(name, text)
    scan = decode(data)
    # the ranges count: after the header (stamp, frame_id), 4-aligned, and seven float32
    at = 4 + 8 + 4 + len(scan.header.frame_id) + 1
    at += -(at - 4) % 4 + 7 * 4
    assert struct.unpack_from("<I", data, at)[0] == len(scan.ranges)
    left = len(data) - at - 4
    count = left // 4 + 1 if count < 0 else count
    bad = data[:at] + struct.pack("<I", count) + data[at + 4 :]
    pattern = rf"LaserScan: ranges: length says {count * 4} bytes at offset {at + 4}, only {left} "

    def go() -> None:
        with pytest.raises(CdrError, match=pattern):
            decode(bad)

    assert _peak_bytes(go) < 256 * 1024


@pytest.mark.parametrize(
    ("schema", "payload", "pattern"),
    [
        ("visualization_msgs/msg/MarkerArray", W().put("I", 0xFFFFFFFF).done(),
         r"MarkerArray: markers: length says \d+ bytes at offset 8, only 0 left"),
        ("std_msgs/msg/String", W().put("I", 0xFFFFFFFF).done(),
         r"data: length says 4294967295 bytes at offset 8, only 0 left"),
        ("sensor_msgs/msg/CompressedImage",
         W().put("i", 1).put("I", 2).string("c").string("jpeg").put("I", 2**31).done(),
         r"data: length says 2147483648 bytes at offset 36, only 0 left"),
        ("tf2_msgs/msg/TFMessage", W().put("I", 2**30).raw(bytes(100)).done(),
         rf"transforms: length says {2**30 * 72} bytes at offset 8, only 100 left"),
    ],
)  # fmt: skip
def test_hostile_lengths_of_strings_bytes_and_messages(
    schema: str, payload: bytes, pattern: str
) -> None:
    decode = compile_decoder(schema, B.schema_text(schema))

    def go() -> None:
        with pytest.raises(CdrError, match=pattern):
            decode(payload)

    assert _peak_bytes(go) < 256 * 1024


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        (b"", r"t/Mixed: 0 bytes, expected at least the 4-byte CDR header"),
        (b"\x00\x01\x00", r"3 bytes, expected at least the 4-byte CDR header"),
        (b"\x00\x03\x00\x00" + bytes(40), r"encapsulation 00 03 \(PL_CDR_LE\): expected 00 01"),
        (b"\x00\x07\x00\x00" + bytes(40), r"encapsulation 00 07 \(CDR2_LE\)"),
        (b"\x01\x01\x00\x00" + bytes(40), r"encapsulation 01 01 \(not CDR\)"),
    ],
)
def test_payloads_that_are_not_plain_cdr(data: bytes, pattern: str) -> None:
    with pytest.raises(CdrError, match=pattern):
        compile_decoder("t/Mixed", MIXED)(data)


def test_invalid_utf8_in_a_string_is_a_cdr_error() -> None:
    with pytest.raises(CdrError, match=r"t/S: UnicodeDecodeError: 'utf-8' codec"):
        compile_decoder("t/S", "string s")(W().put("I", 3).raw(b"\xff\xfe\x00").done())


@pytest.mark.parametrize(
    ("schema", "pattern"),
    [
        ("wstring w", r"t/U: t/U.w: wstring is not decoded"),
        ("time t", r"t/U: t/U.t: time is not decoded"),
        ("other_pkg/Missing m", r"t/U: t/U.m: no definition of other_pkg/Missing"),
        ('float32 range_min "not a number"', r"t/U: schema does not parse \(value '\"not a"),
        ("t/U again", r"t/U: t/U contains itself"),
        (f"t/A a\n{B.SEP}\nMSG: t/A\nt/B b\n{B.SEP}\nMSG: t/B\nt/A a", r"t/A contains itself"),
        ("int32 x\n!!! not a definition", r"t/U: schema does not parse"),
    ],
)
def test_schemas_the_compiler_declines(schema: str, pattern: str) -> None:
    with pytest.raises(UnsupportedSchema, match=pattern):
        CdrDecoder("t/U", schema)


def test_a_schema_text_that_is_not_utf8_is_declined() -> None:
    with pytest.raises(UnsupportedSchema, match=r"t/U: schema text is not UTF-8"):
        compile_decoder("t/U", b"int32 x\n\xff")


# --------------------------------------------------------------------------------------------
# In the reader
# --------------------------------------------------------------------------------------------


def test_the_reader_decodes_with_the_compiled_decoder_and_falls_back_to_mcap_ros2(
    tmp_path: Path,
) -> None:
    text = B.schema_text("sensor_msgs/msg/LaserScan")
    with_wstring = text.replace("float32[] intensities", "float32[] intensities\nwstring note")
    scan = W().put("i", 1).put("I", 0).string("laser").put("f", 0, 0.5, 0.5, 0, 0.1, 0.1, 10)
    good = scan.put("I", 2).put("f", 1.0, 2.0).put("I", 0).done()
    p = tmp_path / "mixed.mcap"
    with B.McapBuilder(p) as b:
        b.raw("/scan", "sensor_msgs/msg/LaserScan", "ros2msg", "cdr", good, 1, text.encode())
        b.raw("/scan", "sensor_msgs/msg/LaserScan", "ros2msg", "cdr", good[:-6], 2, text.encode())
        # (another spelling of the name: the builder keeps one schema per name)
        b.raw("/w", "sensor_msgs/LaserScan", "ros2msg", "cdr", good + bytes(4), 3,
              with_wstring.encode())  # fmt: skip
    with Recording(p) as rec, pytest.warns(RecordingWarning) as caught:
        got = list(rec.messages())
        decoders = {rec._channels[cid].topic: d for cid, d in rec._decoders.items()}
    assert [(t, v.ranges.tolist()) for t, _, v in got] == [("/scan", [1.0, 2.0])]
    assert isinstance(decoders["/scan"], CdrDecoder)
    assert not isinstance(decoders["/w"], CdrDecoder)  # mcap_ros2's, which refuses wstring
    texts = [str(w.message) for w in caught]
    assert any(
        "/scan at log time 2: CDR does not decode (CdrError: sensor_msgs/msg/LaserScan: "
        "ranges: length says 8 bytes at offset 56, only 6 left" in t
        for t in texts
    ), texts
    assert any("/w at log time 3: CDR does not decode (NotImplementedError" in t for t in texts)
    assert rec.decode_failures == {"/scan": 1, "/w": 1}
