"""RecordingWriter: every type, every compression/index/statistics mode, read back by mcap +
mcap_ros2 and independently by rosbags (typestore built from the schema text we wrote)."""

from __future__ import annotations

import dataclasses
import gc
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import ChunkIndex, Schema
from mcap_ros2.decoder import DecoderFactory

from stereoviz.errors import ConfigError, RecordingError
from stereoviz.io import ros_encode as enc
from stereoviz.io.mcap_writer import METADATA_NAME, RecordingWriter
from stereoviz.io.msgdefs import message_spec, schema_text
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

T0 = 1_700_000_000_000_000_000
RNG = np.random.default_rng(7)

IMAGE = ImageFrame(
    T0, "camera_left_optical", "rgb8", RNG.integers(0, 256, (6, 8, 3), dtype=np.uint8)
)
MONO = ImageFrame(T0, "camera_right_optical", "mono8", RNG.integers(0, 256, (6, 8), dtype=np.uint8))
INFO = CameraInfo(
    T0,
    "camera_right_optical",
    8,
    6,
    "plumb_bob",
    np.array([0.1, -0.2, 0.0, 0.0, 0.05]),
    np.array([[400.0, 0, 4], [0, 400.0, 3], [0, 0, 1]]),
    np.eye(3),
    np.array([[400.0, 0, 4, -48.0], [0, 400.0, 3, 0], [0, 0, 1, 0]]),
)
SCAN = LaserScan(
    T0, "laser", -1.5, 1.5, 0.75, 0.0, 0.1, 0.12, 12.0,
    np.array([1.0, 2.5, np.inf, np.nan, 0.5], np.float32), np.arange(5, dtype=np.float32),
)  # fmt: skip
CLOUD = PointCloud(
    T0, "base_link", RNG.random((9, 3)).astype(np.float32), RNG.random(9).astype(np.float32),
    RNG.integers(0, 256, (9, 3), dtype=np.uint8),
)  # fmt: skip
ODOM = Odometry(
    T0,
    "odom",
    "base_link",
    np.array([1.0, 2.0, 0.0]),
    np.array([0, 0, 0.6, 0.8]),
    np.array([0.5, 0, 0]),
    np.array([0, 0, 0.25]),
)
TFS = [
    Transform(T0, "odom", "base_link", np.array([1.0, 2.0, 0.0]), np.array([0, 0, 0.6, 0.8])),
    Transform(T0 + 5, "base_link", "laser", np.array([0.1, 0.0, 0.2]), np.array([0, 0, 0, 1.0])),
]
GT = [
    GroundTruthObject(
        3,
        "person",
        "odom",
        np.array([2.0, 1.0, 0.9]),
        np.array([0, 0, 0, 1.0]),
        np.array([0.5, 0.5, 1.8]),
    ),
    GroundTruthObject(
        4,
        "box",
        "odom",
        np.array([3.0, -1.0, 0.25]),
        np.array([0, 0, 0.6, 0.8]),
        np.array([1.0, 0.5, 0.5]),
        shape="box",
        lidar_visible=False,
    ),
]
BOXES = [
    BoxAnnotation(3, "person", (100.0, 50.0, 140.0, 170.0), 0.25),
    BoxAnnotation(4, "box", (0.0, 0.0, 8.0, 6.0)),
]
DETECTIONS = [Detection(0, "person", 0.875, (101.0, 52.0, 139.0, 168.0))]
CYLINDERS = [Cylinder(np.array([2.0, 1.0, 0.0]), 0.25, 1.75, "odom", "person")]
GRID = np.where(RNG.random((40, 30)) < 0.1, 100, 0).astype(np.int8)
GRID[0, :5] = -1


def all_messages() -> list[tuple[str, str, dict[str, Any]]]:
    """(topic, schema, message) for every type the writer must handle."""
    jpeg = b"\xff\xd8\xff\xe0" + bytes(range(256)) + b"\xff\xd9"
    return [
        (
            "/camera/left/image_raw/compressed",
            enc.COMPRESSED_IMAGE,
            enc.encode_compressed_image(T0, "camera_left_optical", jpeg),
        ),
        ("/camera/left/image_raw", enc.IMAGE, enc.encode_image(IMAGE)),
        ("/camera/right/image_mono", enc.IMAGE, enc.encode_image(MONO)),
        ("/camera/right/camera_info", enc.CAMERA_INFO, enc.encode_camera_info(INFO)),
        ("/scan", enc.LASER_SCAN, enc.encode_laser_scan(SCAN)),
        ("/points", enc.POINT_CLOUD2, enc.encode_point_cloud(CLOUD)),
        ("/tf", enc.TF_MESSAGE, enc.encode_tf(TFS)),
        ("/odom", enc.ODOMETRY, enc.encode_odometry(ODOM)),
        ("/ground_truth/objects", enc.MARKER_ARRAY, enc.encode_ground_truth_markers(GT, T0)),
        (
            "/stereo/cylinders",
            enc.MARKER_ARRAY,
            enc.encode_marker_array_cylinders(CYLINDERS, T0, clear_previous=True),
        ),
        ("/map", enc.OCCUPANCY_GRID, enc.encode_occupancy_grid(GRID, 0.05, (-1.0, -0.75, 0.1), T0)),
        (
            "/ground_truth/boxes",
            enc.DETECTION2D_ARRAY,
            enc.encode_box_annotations(BOXES, T0, "camera_left_optical"),
        ),
        (
            "/detections",
            enc.DETECTION2D_ARRAY,
            enc.encode_detections(DETECTIONS, T0, "camera_left_optical"),
        ),
        (
            "/annotations",
            enc.IMAGE_ANNOTATIONS,
            enc.encode_image_annotations([b.box for b in BOXES], ["person", "box"], None, T0),
        ),
    ]


def assert_same(actual: Any, expected: Any, path: str = "msg") -> None:
    """Compare a decoded message (mcap_ros2 namespace or rosbags object) with what we wrote."""
    if isinstance(expected, dict):
        if dataclasses.is_dataclass(actual):  # rosbags: constants are class attributes too
            constants = {c.name for c in message_spec(actual.__msgtype__).constants}
            names = [
                f.name
                for f in dataclasses.fields(actual)
                if f.name != "__msgtype__" and f.name not in constants
            ]
        else:  # mcap_ros2
            names = list(actual.__slots__)
        assert set(names) == set(expected), path
        for key, value in expected.items():
            assert_same(getattr(actual, key), value, f"{path}.{key}")
    elif isinstance(expected, bytes):
        got = actual.tobytes() if isinstance(actual, np.ndarray) else bytes(actual)
        assert got == expected, path
    elif isinstance(expected, np.ndarray):
        np.testing.assert_array_equal(
            np.asarray(actual, dtype=expected.dtype), expected, err_msg=path
        )
    elif isinstance(expected, list):
        assert len(actual) == len(expected), path
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            assert_same(a, e, f"{path}[{i}]")
    elif isinstance(expected, float):
        # float32 fields come back rounded to float32, float64 fields exactly.
        assert actual == expected or actual == float(np.float32(expected)), (path, actual, expected)
    else:
        assert actual == expected and type(actual) in (type(expected), int, bool), (
            path,
            actual,
            expected,
        )


def write_all(path: Path, **options: Any) -> list[tuple[str, str, dict[str, Any]]]:
    messages = all_messages()
    with RecordingWriter(path, metadata={"source": "test"}, **options) as writer:
        for i, (topic, schema, msg) in enumerate(messages):
            writer.write(topic, schema, msg, T0 + i, publish_time_ns=T0 + 1000 + i)
    return messages


MODES = [
    pytest.param(c, i, s, id=f"{c}-{'idx' if i else 'noidx'}-{'stats' if s else 'nostats'}")
    for c in ("zstd", "lz4", "none")
    for i in (True, False)
    for s in (True, False)
]


@pytest.mark.parametrize(("compression", "index", "statistics"), MODES)
def test_round_trip_with_mcap_ros2(tmp_path, compression, index, statistics):
    path = tmp_path / "rec.mcap"
    messages = write_all(path, compression=compression, index=index, statistics=statistics)
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2" and header.library.startswith("stereoviz ")
        summary = reader.get_summary()
        assert summary is not None
        assert (summary.statistics is not None) == statistics
        if statistics:
            assert summary.statistics.message_count == len(messages)
            assert summary.statistics.channel_count == len(messages)
            assert summary.statistics.schema_count == len({s for _, s, _ in messages})
        assert bool(summary.chunk_indexes) == index
        for chunk in summary.chunk_indexes:
            assert chunk.compression == ("" if compression == "none" else compression)
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            s: "ros2msg" for _, s, _ in messages
        }
        for schema in summary.schemas.values():
            assert schema.data.decode() == schema_text(schema.name)
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        got = list(reader.iter_decoded_messages())
        assert [m.metadata for m in reader.iter_metadata()] == [{"source": "test"}]
        assert [m.name for m in reader.iter_metadata()] == [METADATA_NAME]
    assert len(got) == len(messages)
    for i, ((schema, channel, message, decoded), (topic, schema_name, expected)) in enumerate(
        zip(got, messages, strict=True)
    ):
        assert (channel.topic, schema.name) == (topic, schema_name)
        assert (message.log_time, message.publish_time, message.sequence) == (
            T0 + i,
            T0 + 1000 + i,
            0,
        )
        assert_same(decoded, expected, topic)


_STORES: dict[tuple[str, str], Any] = {}


@pytest.mark.parametrize(("compression", "index", "statistics"), MODES)
def test_round_trip_with_rosbags_as_independent_reader(tmp_path, compression, index, statistics):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    path = tmp_path / "rec.mcap"
    messages = write_all(path, compression=compression, index=index, statistics=statistics)
    expected = {topic: (schema, msg) for topic, schema, msg in messages}
    seen = []
    with Reader(path) as reader:
        assert reader.message_count == len(messages)
        for connection, log_time, raw in reader.messages():
            schema, msg = expected[connection.topic]
            assert connection.msgtype == schema
            assert connection.msgdef.data == schema_text(schema)
            key = (connection.msgtype, connection.msgdef.data)
            store = _STORES.get(key)
            if store is None:  # built only from the text in the file (cached: codegen is slow)
                store = _STORES[key] = get_typestore(Stores.EMPTY)
                store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
            assert_same(store.deserialize_cdr(raw, connection.msgtype), msg, connection.topic)
            seen.append((connection.topic, log_time))
    assert sorted(seen) == sorted((t, T0 + i) for i, (t, _, _) in enumerate(messages))


def test_unchunked_file_reads_back_with_both_readers(tmp_path):
    from rosbags.rosbag2 import Reader

    path = tmp_path / "flat.mcap"
    messages = write_all(path, use_chunking=False)
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_summary().chunk_indexes == []
        decoded = [d for _, _, _, d in reader.iter_decoded_messages()]
    for d, (_, _, msg) in zip(decoded, messages, strict=True):
        assert_same(d, msg)
    with Reader(path) as reader:
        assert sum(1 for _ in reader.messages()) == len(messages)


def test_small_chunks_and_streaming_reader_with_crc_checks(tmp_path):
    path = tmp_path / "chunks.mcap"
    messages = write_all(path, chunk_size=1024)
    with path.open("rb") as fh:
        assert len(make_reader(fh).get_summary().chunk_indexes) > 3
    with path.open("rb") as fh:
        # A non-seekable stream takes mcap's streaming path, which checks every CRC.
        stream = make_reader(_Unseekable(fh), decoder_factories=[DecoderFactory()])
        assert sum(1 for _ in stream.iter_decoded_messages()) == len(messages)


class _Unseekable:
    def __init__(self, fh):
        self._fh = fh

    def read(self, n: int = -1) -> bytes:
        return self._fh.read(n)

    def seekable(self) -> bool:
        return False


def test_each_schema_and_channel_is_registered_once(tmp_path):
    path = tmp_path / "rec.mcap"
    with RecordingWriter(path) as writer:
        for i in range(5):
            writer.write_value("/scan", SCAN, T0 + i)
            writer.write_value("/scan2", SCAN, T0 + i)
        assert writer.topics == {"/scan": enc.LASER_SCAN, "/scan2": enc.LASER_SCAN}
        assert writer.message_count == 10
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert len(summary.schemas) == 1 and len(summary.channels) == 2
        assert summary.statistics.channel_message_counts == {1: 5, 2: 5}
        assert [m.sequence for _, c, m in reader.iter_messages(topics=["/scan"])] == [0, 1, 2, 3, 4]


def test_short_schema_names_are_stored_as_pkg_msg_type(tmp_path):
    path = tmp_path / "rec.mcap"
    with RecordingWriter(path) as writer:
        writer.write("/scan", "sensor_msgs/LaserScan", enc.encode_laser_scan(SCAN), T0)
    with path.open("rb") as fh:
        (schema,) = make_reader(fh).get_summary().schemas.values()
    assert isinstance(schema, Schema) and schema.name == "sensor_msgs/msg/LaserScan"


def test_both_spellings_share_a_topic_and_bad_names_fail_every_time(tmp_path):
    # Normalised names are cached per spelling; a name that fails is not cached.
    msg = enc.encode_laser_scan(SCAN)
    with RecordingWriter(tmp_path / "rec.mcap") as writer:
        writer.write("/scan", "sensor_msgs/LaserScan", msg, T0)
        writer.write("/scan", "sensor_msgs/msg/LaserScan", msg, T0 + 1)
        for _ in range(2):
            with pytest.raises(RecordingError, match=r"message type name 'Thing': expected"):
                writer.write("/x", "Thing", {}, T0)
        assert writer.topics == {"/scan": enc.LASER_SCAN} and writer.message_count == 2


def test_write_value_dispatch_and_default_log_times(tmp_path):
    path = tmp_path / "values.mcap"
    late_scan = LaserScan(**{**SCAN.__dict__, "stamp_ns": T0 + 77})
    with RecordingWriter(path) as writer:
        writer.write_value("/img", IMAGE)
        writer.write_value("/info", INFO)
        writer.write_value("/scan", late_scan)
        writer.write_value("/cloud", CLOUD)
        writer.write_value("/odom", ODOM)
        writer.write_value("/tf", TFS)
        writer.write_value("/tf_static", (TFS[1],), log_time_ns=5)
    with path.open("rb") as fh:
        got = {
            c.topic: (s.name, m.log_time, d)
            for s, c, m, d in make_reader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
        }
    assert {t: (name, log) for t, (name, log, _) in got.items()} == {
        "/img": (enc.IMAGE, T0),
        "/info": (enc.CAMERA_INFO, T0),
        "/scan": (enc.LASER_SCAN, T0 + 77),
        "/cloud": (enc.POINT_CLOUD2, T0),
        "/odom": (enc.ODOMETRY, T0),
        "/tf": (enc.TF_MESSAGE, T0 + 5),  # latest stamp in the list
        "/tf_static": (enc.TF_MESSAGE, 5),
    }
    assert_same(got["/info"][2], enc.encode_camera_info(INFO))
    assert got["/img"][2].encoding == "rgb8"


# --------------------------------------------------------------------------------------------
# Through the project's own decoder (ros_decode) back to our dataclasses
# --------------------------------------------------------------------------------------------


def test_dataclasses_survive_write_and_decode(tmp_path):
    ros_decode = pytest.importorskip("stereoviz.io.ros_decode")
    path = tmp_path / "rec.mcap"
    with RecordingWriter(path) as writer:
        writer.write_value("/img", IMAGE)
        writer.write_value("/info", INFO)
        writer.write_value("/scan", SCAN)
        writer.write_value("/cloud", CLOUD)
        writer.write_value("/odom", ODOM)
        writer.write_value("/tf", TFS)
        writer.write("/gt", enc.MARKER_ARRAY, enc.encode_ground_truth_markers(GT, T0), T0)
        writer.write(
            "/boxes", enc.DETECTION2D_ARRAY, enc.encode_box_annotations(BOXES, T0, "cam"), T0
        )
    with path.open("rb") as fh:
        decoded = {
            c.topic: ros_decode.convert(s.name, d, topic=c.topic, log_time_ns=m.log_time)
            if "topic" in ros_decode.convert.__code__.co_varnames
            else ros_decode.CONVERTERS[ros_decode.normalize_schema(s.name)](d)
            for s, c, m, d in make_reader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
        }
    img = decoded["/img"]
    assert (img.stamp_ns, img.frame_id) == (T0, IMAGE.frame_id)
    np.testing.assert_array_equal(img.data, IMAGE.data)
    info = decoded["/info"]
    np.testing.assert_array_equal(info.P, INFO.P)
    assert info.baseline_m == pytest.approx(0.12)
    scan = decoded["/scan"]
    np.testing.assert_array_equal(scan.ranges, SCAN.ranges)
    cloud = decoded["/cloud"]
    np.testing.assert_array_equal(cloud.xyz, CLOUD.xyz)
    np.testing.assert_array_equal(cloud.rgb, CLOUD.rgb)
    np.testing.assert_array_equal(cloud.intensity, CLOUD.intensity)
    odom = decoded["/odom"]
    np.testing.assert_array_equal(odom.orientation, ODOM.orientation)
    tfs = decoded["/tf"]
    assert [(t.parent, t.child, t.stamp_ns) for t in tfs] == [
        (t.parent, t.child, t.stamp_ns) for t in TFS
    ]
    gt = decoded["/gt"]
    assert [(g.object_id, g.class_name, g.shape, g.lidar_visible) for g in gt] == [
        (3, "person", "cylinder", True),
        (4, "box", "box", False),
    ]
    np.testing.assert_array_equal(gt[1].size, GT[1].size)
    boxes = decoded["/boxes"]
    assert [(b.object_id, b.class_name, b.box) for b in boxes] == [
        (b.object_id, b.class_name, b.box) for b in BOXES
    ]
    assert boxes[0].occlusion == pytest.approx(0.25)


def test_round_trip_through_recording_reader_when_available(tmp_path):
    mcap_reader = pytest.importorskip("stereoviz.io.mcap_reader")
    if not hasattr(mcap_reader, "Recording"):
        pytest.skip("stereoviz.io.mcap_reader has no Recording yet")
    static = [
        Transform(
            T0,
            "base_link",
            "camera_left_optical",
            np.zeros(3),
            np.array([-0.5, 0.5, -0.5, 0.5]),
            static=True,
        )
    ]
    path = tmp_path / "rec.mcap"
    with RecordingWriter(path, compression="lz4") as writer:
        writer.write_value("/tf_static", static, 0)
        writer.write_value("/camera/left/image_raw", IMAGE, T0 + 1)
        writer.write_value("/camera/right/camera_info", INFO, T0 + 2)
        writer.write_value("/scan", SCAN, T0 + 3)
        writer.write_value("/points", CLOUD, T0 + 4)
        writer.write_value("/odom", ODOM, T0 + 5)
        writer.write_value("/tf", TFS, T0 + 6)
        writer.write("/gt", enc.MARKER_ARRAY, enc.encode_ground_truth_markers(GT, T0), T0 + 7)
        writer.write(
            "/boxes", enc.DETECTION2D_ARRAY, enc.encode_box_annotations(BOXES, T0, "cam"), T0 + 8
        )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RecordingWarning would mean something was skipped
        with mcap_reader.Recording(path) as rec:
            got = list(rec.messages())
    assert [(topic, log) for topic, log, _ in got] == [
        ("/tf_static", 0),
        ("/camera/left/image_raw", T0 + 1),
        ("/camera/right/camera_info", T0 + 2),
        ("/scan", T0 + 3),
        ("/points", T0 + 4),
        ("/odom", T0 + 5),
        ("/tf", T0 + 6),
        ("/gt", T0 + 7),
        ("/boxes", T0 + 8),
    ]
    values = [v for _, _, v in got]
    (tf_static,) = values[0]
    assert tf_static.static and tf_static.child == "camera_left_optical"
    np.testing.assert_array_equal(tf_static.rotation, static[0].rotation)
    np.testing.assert_array_equal(values[1].data, IMAGE.data)
    np.testing.assert_array_equal(values[2].K, INFO.K)
    np.testing.assert_array_equal(values[2].D, INFO.D)
    np.testing.assert_array_equal(values[3].ranges, SCAN.ranges)
    np.testing.assert_array_equal(values[4].rgb, CLOUD.rgb)
    np.testing.assert_array_equal(values[5].position, ODOM.position)
    assert [t.child for t in values[6]] == ["base_link", "laser"]
    assert [g.object_id for g in values[7]] == [3, 4]
    assert [b.box for b in values[8]] == [b.box for b in BOXES]


# --------------------------------------------------------------------------------------------
# Atomic output
# --------------------------------------------------------------------------------------------


def test_file_appears_only_on_successful_close(tmp_path):
    path = tmp_path / "rec.mcap"
    with RecordingWriter(path) as writer:
        writer.write_value("/scan", SCAN)
        assert not path.exists()
        (tmp,) = tmp_path.iterdir()
        assert tmp.name.startswith(".rec.mcap.") and tmp.name.endswith(".part")
    assert [p.name for p in tmp_path.iterdir()] == ["rec.mcap"]
    assert path.stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_exception_inside_with_leaves_nothing_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "rec.mcap"
    path.write_bytes(b"previous recording")
    with pytest.raises(KeyError), RecordingWriter(path) as writer:
        writer.write_value("/scan", SCAN)
        raise KeyError("boom")
    assert path.read_bytes() == b"previous recording"
    assert [p.name for p in tmp_path.iterdir()] == ["rec.mcap"]


def test_bad_message_inside_with_leaves_no_file(tmp_path):
    path = tmp_path / "rec.mcap"
    with pytest.raises(RecordingError), RecordingWriter(path) as writer:
        writer.write_value("/scan", SCAN)
        writer.write("/scan2", enc.LASER_SCAN, {"header": {}}, T0)
    assert list(tmp_path.iterdir()) == []


def test_successful_close_replaces_an_existing_file(tmp_path):
    path = tmp_path / "rec.mcap"
    path.write_bytes(b"old")
    with RecordingWriter(path) as writer:
        writer.write_value("/odom", ODOM)
    with path.open("rb") as fh:
        assert [c.topic for _, c, _ in make_reader(fh).iter_messages()] == ["/odom"]


def test_abort_close_idempotence_and_writes_after_close(tmp_path):
    path = tmp_path / "rec.mcap"
    writer = RecordingWriter(path)
    writer.write_value("/odom", ODOM)
    writer.abort()
    writer.abort()
    writer.close()  # closing an aborted writer does nothing
    assert list(tmp_path.iterdir()) == []
    writer = RecordingWriter(path)
    writer.close()
    writer.close()
    assert path.exists()
    with pytest.raises(RecordingError, match=r"rec\.mcap: the recording writer is already closed"):
        writer.write_value("/odom", ODOM)


def test_a_dropped_writer_leaves_no_temporary_file(tmp_path):
    writer = RecordingWriter(tmp_path / "rec.mcap")
    writer.write_value("/odom", ODOM)
    assert len(list(tmp_path.iterdir())) == 1
    del writer
    gc.collect()
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------


def test_unknown_schema_names_the_topic(tmp_path):
    with RecordingWriter(tmp_path / "rec.mcap") as writer:
        with pytest.raises(
            RecordingError,
            match=r"rec\.mcap: topic '/x': message type 'my_msgs/msg/Thing': no shipped definition",
        ):
            writer.write("/x", "my_msgs/msg/Thing", {}, T0)
        with pytest.raises(
            RecordingError,
            match=r"topic '/x': message type name 'Thing': expected 'package/msg/Type'",
        ):
            writer.write("/x", "Thing", {}, T0)


def test_missing_field_names_topic_and_field_and_leaves_no_channel(tmp_path):
    path = tmp_path / "rec.mcap"
    msg = enc.encode_laser_scan(SCAN)
    del msg["header"]["stamp"]
    with RecordingWriter(path) as writer:
        with pytest.raises(
            RecordingError,
            match=r"rec\.mcap: topic '/scan' \(sensor_msgs/msg/LaserScan\): "
            r"field 'header\.stamp' is missing",
        ):
            writer.write("/scan", enc.LASER_SCAN, msg, T0)
        writer.write_value("/odom", ODOM)
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert [c.topic for c in summary.channels.values()] == ["/odom"]
    assert [s.name for s in summary.schemas.values()] == [enc.ODOMETRY]


def test_topic_cannot_change_type(tmp_path):
    with RecordingWriter(tmp_path / "rec.mcap") as writer:
        writer.write_value("/data", SCAN)
        with pytest.raises(
            RecordingError,
            match=r"topic '/data' already carries sensor_msgs/msg/LaserScan, "
            r"cannot write nav_msgs/msg/Odometry",
        ):
            writer.write_value("/data", ODOM)


@pytest.mark.parametrize(
    ("log", "publish", "match"),
    [
        (-1, None, r"log time must be an int of nanoseconds in \[0, 2\*\*64\), found -1"),
        (1.5, None, r"log time .* found 1\.5"),
        (1, True, r"publish time .* found True"),
    ],
)
def test_bad_times(tmp_path, log, publish, match):
    with (
        RecordingWriter(tmp_path / "rec.mcap") as writer,
        pytest.raises(RecordingError, match=r"topic '/odom': " + match),
    ):
        writer.write("/odom", enc.ODOMETRY, enc.encode_odometry(ODOM), log, publish)


def test_write_value_rejects_other_values(tmp_path):
    with RecordingWriter(tmp_path / "rec.mcap") as writer:
        with pytest.raises(
            RecordingError,
            match=r"topic '/x': cannot write a dict; expected ImageFrame, CameraInfo",
        ):
            writer.write_value("/x", {"a": 1})
        with pytest.raises(
            RecordingError, match=r"cannot write a list; expected .* non-empty list of Transform"
        ):
            writer.write_value("/tf", [])
        with pytest.raises(RecordingError, match=r"expected a non-empty topic name, found ''"):
            writer.write_value("", SCAN)


def test_bad_options(tmp_path):
    with pytest.raises(
        ConfigError, match=r"recording compression: expected one of zstd, lz4, none, found 'gzip'"
    ):
        RecordingWriter(tmp_path / "a.mcap", compression="gzip")
    with pytest.raises(
        ConfigError, match=r"recording chunk_size: expected a positive int, found 0"
    ):
        RecordingWriter(tmp_path / "a.mcap", chunk_size=0)
    with pytest.raises(ConfigError, match=r"recording metadata: expected str keys and str values"):
        RecordingWriter(tmp_path / "a.mcap", metadata={"n": 1})  # type: ignore[dict-item]
    with pytest.raises(
        RecordingError, match=r"missing[/\\]a\.mcap: directory .*missing does not exist"
    ):
        RecordingWriter(tmp_path / "missing" / "a.mcap")
    assert list(tmp_path.iterdir()) == []


def test_large_grid_and_image_round_trip(tmp_path):
    # 1000x1000 costmap and a 720p image: numpy fast paths, exact bytes back.
    grid = np.where(RNG.random((1000, 1000)) < 0.2, 100, 0).astype(np.int8)
    frame = ImageFrame(T0, "cam", "rgb8", RNG.integers(0, 256, (720, 1280, 3), dtype=np.uint8))
    path = tmp_path / "big.mcap"
    with RecordingWriter(path) as writer:
        writer.write(
            "/costmap", enc.OCCUPANCY_GRID, enc.encode_occupancy_grid(grid, 0.05, (0, 0, 0), T0), T0
        )
        writer.write_value("/img", frame)
    with path.open("rb") as fh:
        (_, _, _, costmap), (_, _, _, img) = make_reader(
            fh, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages()
    assert np.array_equal(np.asarray(costmap.data, np.int8).reshape(1000, 1000), grid)
    assert img.data == frame.data.tobytes()


def test_chunk_index_type_is_mcap_record():
    # Guard the import used by the summary checks above.
    assert ChunkIndex.__name__ == "ChunkIndex"
