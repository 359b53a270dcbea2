"""Recording: topics, typed messages, seeking, frames, TF, ground truth, discovery."""

from __future__ import annotations

import io
import math
import sys
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _build as B  # noqa: E402

from stereoviz.errors import ConfigError, RecordingError, RecordingWarning  # noqa: E402
from stereoviz.io.discovery import (  # noqa: E402
    TopicMap,
    discover_topics,
    parse_topic_overrides,
)
from stereoviz.io.frames import SensorFrame  # noqa: E402
from stereoviz.io.mcap_reader import Recording  # noqa: E402
from stereoviz.types import (  # noqa: E402
    BoxAnnotation,
    CameraInfo,
    GroundTruthObject,
    ImageFrame,
    LaserScan,
    Odometry,
    PointCloud,
    TopicInfo,
    Transform,
)

S = 1_000_000_000
MS = 1_000_000
LEFT = "/stereo/left/image_raw/compressed"
RIGHT = "/stereo/right/image_raw/compressed"
LINFO, RINFO = "/stereo/left/camera_info", "/stereo/right/camera_info"


def rgb_pattern(h: int = 48, w: int = 64, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 255, (h, w, 3), dtype=np.uint8)


def write_stereo(
    path: Path,
    n: int = 20,
    *,
    period_ns: int = 100 * MS,
    t0: int = 5 * S,
    right_jitter_ns: int = 2 * MS,
    drop_right: tuple[int, ...] = (),
    log_offset_ns: int = 0,
    log_rate: float = 1.0,
    info_once: bool = False,
    scans: bool = True,
    **builder,
) -> Path:
    """A stereo recording like our simulator's: PNG pairs, CameraInfo, /scan at half rate
    offset by 30 ms, /odom, /tf_static, ground truth. Header stamps t; log time
    ``log_offset_ns + t * log_rate`` (a sim clock against a wall clock)."""
    rgb = rgb_pattern()

    def log(t: int) -> int:
        return log_offset_ns + int(t * log_rate)

    with B.McapBuilder(path, **builder) as b:
        b.write(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            B.tf_msg(
                0,
                [
                    ("base_link", "laser", (0.2, 0.0, 0.3)),
                    ("base_link", "camera_left", (0.1, 0.06, 0.5)),
                    ("camera_left", "camera_right", (0.0, -0.12, 0.0)),
                ],
            ),
            log(t0),
        )
        for i in range(n):
            t = t0 + i * period_ns
            if not info_once or i == 0:
                b.write(
                    LINFO, "sensor_msgs/msg/CameraInfo", B.camera_info_msg(t, "camera_left"), log(t)
                )
                b.write(
                    RINFO,
                    "sensor_msgs/msg/CameraInfo",
                    B.camera_info_msg(t, "camera_right", baseline=0.12),
                    log(t),
                )
            b.write(
                LEFT,
                "sensor_msgs/msg/CompressedImage",
                B.compressed_msg(t, "camera_left", rgb, "png"),
                log(t) + MS,
            )
            if i not in drop_right:
                tr = t + right_jitter_ns
                b.write(
                    RIGHT,
                    "sensor_msgs/msg/CompressedImage",
                    B.compressed_msg(tr, "camera_right", rgb[:, ::-1], "png"),
                    log(tr) + MS,
                )
            if scans and i % 2 == 0:
                ts = t + 30 * MS
                b.write(
                    "/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(ts, [1.0 + i, 2.0]), log(ts)
                )
            b.write(
                "/odom", "nav_msgs/msg/Odometry", B.odom_msg(t + 5 * MS, 0.1 * i), log(t + 5 * MS)
            )
            b.write(
                "/ground_truth/left/boxes",
                "vision_msgs/msg/Detection2DArray",
                {
                    "header": B.header(t, "camera_left"),
                    "detections": [
                        {
                            "header": B.header(t, "camera_left"),
                            "results": [{"hypothesis": {"class_id": "person", "score": 0.75}}],
                            "bbox": {
                                "center": {"position": {"x": 20.0 + i, "y": 30.0}},
                                "size_x": 10.0,
                                "size_y": 20.0,
                            },
                            "id": "7",
                        }
                    ],
                },
                log(t),
            )
        b.write(
            "/ground_truth/objects",
            "visualization_msgs/msg/MarkerArray",
            {
                "markers": [
                    {
                        "header": B.header(t0, "odom"),
                        "ns": "person",
                        "id": 7,
                        "type": 3,
                        "action": 0,
                        "pose": {
                            "position": {"x": 3.0, "y": 1.0, "z": 0.85},
                            "orientation": {"w": 1.0},
                        },
                        "scale": {"x": 0.5, "y": 0.5, "z": 1.7},
                        "text": "lidar_visible=1",
                    },
                    {
                        "header": B.header(t0, "odom"),
                        "ns": "box",
                        "id": 8,
                        "type": 1,
                        "action": 0,
                        "pose": {
                            "position": {"x": 5.0, "y": -1.0, "z": 0.2},
                            "orientation": {"w": 1.0},
                        },
                        "scale": {"x": 0.4, "y": 0.4, "z": 0.4},
                        "text": "lidar_visible=0",
                    },
                    {
                        "header": B.header(t0, "odom"),
                        "ns": "label",
                        "id": 9,
                        "type": 9,
                        "action": 0,
                        "text": "person",
                    },
                ]
            },
            log(t0),
        )
    return path


@pytest.fixture()
def stereo_file(tmp_path: Path) -> Path:
    return write_stereo(tmp_path / "stereo.mcap")


# --------------------------------------------------------------------------------------------
# Opening
# --------------------------------------------------------------------------------------------


def test_not_an_mcap_file(tmp_path):
    p = tmp_path / "notes.mcap"
    p.write_text("hello, world")
    with pytest.raises(
        RecordingError, match=r"notes.mcap: not an MCAP file \(starts with b'hello, w'"
    ):
        Recording(p)
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(RecordingError, match="empty.mcap: not an MCAP file \\(an empty file"):
        Recording(tmp_path / "empty.mcap")
    with pytest.raises(RecordingError, match="missing.mcap: no such file"):
        Recording(tmp_path / "missing.mcap")


def test_rosbag2_folder_opens_its_mcap(tmp_path, stereo_file):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    stereo_file.rename(bag / "bag_0.mcap")
    with Recording(bag) as rec:
        assert rec.path == bag / "bag_0.mcap"
    empty = tmp_path / "empty_bag"
    empty.mkdir()
    with pytest.raises(RecordingError, match="a folder without .mcap files"):
        Recording(empty)


def test_closed_recording_refuses_reads(stereo_file):
    rec = Recording(stereo_file)
    rec.close()
    with pytest.raises(RecordingError, match="the recording is closed"):
        list(rec.raw_messages())


def test_reads_from_a_stream(stereo_file):
    data = stereo_file.read_bytes()
    with Recording(io.BytesIO(data)) as rec:
        assert rec.message_count == 20 * 6 + 10 + 2


# --------------------------------------------------------------------------------------------
# Topics and time span
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", [{}, {"chunked": False}, {"summary": False}, {"index": False}])
def test_topics_counts_rates_and_span(tmp_path, layout):
    p = write_stereo(tmp_path / "s.mcap", **layout)
    with Recording(p) as rec:
        assert rec.has_index == (layout == {})
        topics = {t.name: t for t in rec.topics}
        assert [t.name for t in rec.topics] == sorted(topics)
        assert topics[LEFT] == TopicInfo(
            LEFT, "sensor_msgs/msg/CompressedImage", "cdr", 20, pytest.approx(10.0)
        )
        assert topics["/scan"].count == 10 and topics["/scan"].rate_hz == pytest.approx(5.0)
        assert topics["/ground_truth/objects"].count == 1
        assert topics["/ground_truth/objects"].rate_hz is None
        assert rec.start_ns == 5 * S  # /tf_static and the first CameraInfo
        # last message: the odometry 5 ms after frame 19
        assert rec.end_ns == 5 * S + 19 * 100 * MS + 5 * MS
        assert rec.duration_s == pytest.approx(1.905)
        assert rec.damage == []


def test_metadata_names(tmp_path):
    p = tmp_path / "m.mcap"
    with B.McapBuilder(p) as b:
        b.metadata("rosbag2", {"serialized_metadata": "x"})
        b.write("/chatter", "std_msgs/msg/String", {"data": "hi"}, 1)
    with Recording(p) as rec:
        assert rec.metadata_names == ["rosbag2"]


# --------------------------------------------------------------------------------------------
# Typed messages
# --------------------------------------------------------------------------------------------


def image_file(tmp_path: Path, cases: list[tuple[str, dict]]) -> Path:
    p = tmp_path / "img.mcap"
    with B.McapBuilder(p, short_names=True) as b:  # schema names without /msg/
        for i, (topic, msg) in enumerate(cases):
            b.write(topic, "sensor_msgs/msg/Image", msg, 100 + i)
    return p


def test_raw_image_encodings_step_and_endianness(tmp_path):
    rgb = rgb_pattern(4, 5)
    rgba = np.dstack([rgb, np.full((4, 5), 9, np.uint8)])
    mono16 = np.arange(20, dtype=np.uint16).reshape(4, 5) * 3000
    depth = np.linspace(0.5, 9.5, 20, dtype=np.float32).reshape(4, 5)
    cases = [
        ("/rgb8", B.image_msg(1, "c", rgb, "rgb8", step=16)),  # 1 byte of row padding
        ("/bgr8", B.image_msg(1, "c", rgb[:, :, ::-1], "bgr8")),
        ("/rgba8", B.image_msg(1, "c", rgba, "rgba8")),
        ("/bgra8", B.image_msg(1, "c", rgba[:, :, [2, 1, 0, 3]], "bgra8", step=24)),
        ("/mono8", B.image_msg(1, "c", rgb[:, :, 0], "mono8", step=8)),
        ("/mono16", B.image_msg(1, "c", mono16, "mono16")),
        ("/16UC1be", B.image_msg(1, "c", mono16, "16UC1", bigendian=True, step=12)),
        ("/32FC1", B.image_msg(1, "c", depth, "32FC1")),
        ("/32FC1be", B.image_msg(1, "c", depth, "32FC1", bigendian=True)),
    ]
    with Recording(image_file(tmp_path, cases)) as rec:
        got = {topic: value for topic, _, value in rec.messages()}
    for t in ("/rgb8", "/bgr8", "/rgba8", "/bgra8"):
        assert got[t].data.dtype == np.uint8 and got[t].data.shape == (4, 5, 3)
        np.testing.assert_array_equal(got[t].data, rgb, err_msg=t)
        assert got[t].data.flags.writeable and got[t].data.flags.c_contiguous
    assert got["/bgr8"].encoding == "bgr8"
    np.testing.assert_array_equal(got["/mono8"].data, rgb[:, :, 0])
    for t in ("/mono16", "/16UC1be"):
        assert got[t].data.dtype == np.uint16
        np.testing.assert_array_equal(got[t].data, mono16, err_msg=t)
    for t in ("/32FC1", "/32FC1be"):
        assert got[t].data.dtype == np.float32
        np.testing.assert_array_equal(got[t].data, depth, err_msg=t)
    assert got["/rgb8"].stamp_ns == 1 and got["/rgb8"].frame_id == "c"


def test_image_errors_name_topic_time_and_field(tmp_path):
    short = B.image_msg(1, "c", rgb_pattern(4, 5), "rgb8")
    short["data"] = short["data"][:-1]
    odd = B.image_msg(1, "c", rgb_pattern(4, 5), "rgb8")
    odd["encoding"] = "hsv8"
    narrow = B.image_msg(1, "c", rgb_pattern(4, 5), "rgb8")
    narrow["step"] = 14
    good = B.image_msg(2, "c", rgb_pattern(4, 5), "rgb8")
    p = image_file(
        tmp_path, [("/short", short), ("/odd", odd), ("/narrow", narrow), ("/good", good)]
    )
    with Recording(p) as rec, pytest.warns(RecordingWarning) as caught:
        values = list(rec.messages())
    assert [t for t, _, _ in values] == ["/good"]  # the rest were skipped, reading went on
    texts = [str(w.message) for w in caught]
    assert any(
        "/short at log time 100: sensor_msgs/Image field 'data': expected height*step = 4*15 = 60"
        " bytes, found 59 bytes" in t
        for t in texts
    )
    assert any(
        "/odd at log time 101" in t and "field 'encoding'" in t and "'hsv8'" in t for t in texts
    )
    assert any(
        "/narrow at log time 102" in t and "field 'step': expected >= width" in t for t in texts
    )
    assert rec.decode_failures == {"/short": 1, "/odd": 1, "/narrow": 1}


def test_compressed_images(tmp_path):
    rgb = rgb_pattern(6, 8)
    p = tmp_path / "c.mcap"
    with B.McapBuilder(p) as b:
        b.write("/png", "sensor_msgs/msg/CompressedImage", B.compressed_msg(1, "c", rgb, "png"), 1)
        b.write(
            "/jpeg",
            "sensor_msgs/msg/CompressedImage",
            B.compressed_msg(2, "c", rgb, "rgb8; jpeg compressed bgr8"),
            2,
        )
        b.write(
            "/broken",
            "sensor_msgs/msg/CompressedImage",
            {"header": B.header(3), "format": "jpeg", "data": b"\xff\xd8\xff\xe0"},
            3,
        )
    with (
        Recording(p) as rec,
        pytest.warns(
            RecordingWarning,
            match=r"/broken at log time 3: .* "
            r"field 'data': expected a decodable jpeg image",
        ),
    ):
        got = {t: v for t, _, v in rec.messages()}
    np.testing.assert_array_equal(got["/png"].data, rgb)  # lossless, RGB order
    assert got["/png"].encoding == "png"
    assert got["/jpeg"].encoding == "jpeg" and got["/jpeg"].data.shape == (6, 8, 3)
    assert set(got) == {"/png", "/jpeg"}


def test_camera_info_scan_cloud_tf_odometry(tmp_path):
    p = tmp_path / "s.mcap"
    cloud = np.array(
        [(1.0, 2.0, 3.0, 7.0)], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "<f4")]
    )
    with B.McapBuilder(p) as b:
        b.write(
            "/right/camera_info",
            "sensor_msgs/msg/CameraInfo",
            B.camera_info_msg(1, "/cam_r", fx=400.0, baseline=0.1),
            1,
        )
        b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(2, [1.0, float("nan")]), 2)
        b.write(
            "/points",
            "sensor_msgs/msg/PointCloud2",
            {
                "header": B.header(3, "lidar"),
                "height": 1,
                "width": 1,
                "fields": [
                    {"name": n, "offset": 4 * k, "datatype": 7, "count": 1}
                    for k, n in enumerate(["x", "y", "z", "intensity"])
                ],
                "is_bigendian": False,
                "point_step": 16,
                "row_step": 16,
                "data": cloud.tobytes(),
                "is_dense": True,
            },
            3,
        )
        b.write(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            B.tf_msg(0, [("base_link", "laser", (1, 2, 3))]),
            4,
        )
        b.write("/tf", "tf2_msgs/msg/TFMessage", B.tf_msg(5, [("odom", "base_link", (4, 5, 6))]), 5)
        b.write("/odom", "nav_msgs/msg/Odometry", B.odom_msg(6, 1.5, -2.0), 6)
    with Recording(p) as rec:
        got = {t: v for t, _, v in rec.messages()}
        assert [lt for _, lt, _ in rec.messages()] == [1, 2, 3, 4, 5, 6]
    info = got["/right/camera_info"]
    assert isinstance(info, CameraInfo) and info.frame_id == "cam_r"  # leading slash dropped
    assert info.K.shape == (3, 3) and info.P.shape == (3, 4) and info.D.shape == (5,)
    assert info.fx == 400.0 and info.baseline_m == pytest.approx(0.1)
    assert info.width == 64 and info.height == 48 and info.distortion_model == "plumb_bob"
    scan = got["/scan"]
    assert isinstance(scan, LaserScan) and scan.ranges.dtype == np.float32
    assert scan.ranges[0] == 1.0 and math.isnan(scan.ranges[1]) and scan.angle_increment == 0.5
    pc = got["/points"]
    assert isinstance(pc, PointCloud) and pc.frame_id == "lidar"
    np.testing.assert_array_equal(pc.xyz, [[1, 2, 3]])
    np.testing.assert_array_equal(pc.intensity, [7.0])
    (static,) = got["/tf_static"]
    (dynamic,) = got["/tf"]
    assert isinstance(static, Transform) and static.static and not dynamic.static
    assert (static.parent, static.child, dynamic.parent, dynamic.child) == (
        "base_link",
        "laser",
        "odom",
        "base_link",
    )
    np.testing.assert_array_equal(dynamic.translation, [4, 5, 6])
    np.testing.assert_array_equal(dynamic.rotation, [0, 0, 0, 1])
    odom = got["/odom"]
    assert isinstance(odom, Odometry) and odom.child_frame_id == "base_link"
    np.testing.assert_array_equal(odom.position, [1.5, -2.0, 0.0])
    np.testing.assert_array_equal(odom.linear, [0.5, 0, 0])
    np.testing.assert_array_equal(odom.angular, [0, 0, 0.1])


def test_ground_truth_markers_and_boxes(stereo_file):
    with Recording(stereo_file) as rec:
        objs = rec.ground_truth()
        boxes = next(v for t, _, v in rec.messages(["/ground_truth/left/boxes"]))
    assert objs == [
        GroundTruthObject(
            7,
            "person",
            "odom",
            objs[0].position,
            objs[0].orientation,
            objs[0].size,
            "cylinder",
            True,
        ),
        GroundTruthObject(
            8, "box", "odom", objs[1].position, objs[1].orientation, objs[1].size, "box", False
        ),
    ]  # (the TEXT marker is not an object)
    np.testing.assert_array_equal(objs[0].position, [3.0, 1.0, 0.85])
    np.testing.assert_array_equal(objs[0].size, [0.5, 0.5, 1.7])
    assert boxes == [BoxAnnotation(7, "person", (15.0, 20.0, 25.0, 40.0), occlusion=0.25)]


def test_untracked_detections_and_bad_ids(tmp_path):
    p = tmp_path / "det.mcap"

    def dets(det_id: str) -> dict:
        return {
            "header": B.header(1),
            "detections": [
                {
                    "header": B.header(1),
                    "results": [],
                    "id": det_id,
                    "bbox": {
                        "center": {"position": {"x": 5.0, "y": 5.0}},
                        "size_x": 2.0,
                        "size_y": 4.0,
                    },
                }
            ],
        }

    with B.McapBuilder(p) as b:
        b.write("/detections", "vision_msgs/msg/Detection2DArray", dets(""), 1)
        b.write("/detections", "vision_msgs/msg/Detection2DArray", dets("obj_12"), 2)
        b.write("/detections", "vision_msgs/msg/Detection2DArray", dets("person"), 3)
    with (
        Recording(p) as rec,
        pytest.warns(
            RecordingWarning,
            match=r"/detections at log time 3: "
            r".*field 'detections\[0\].id': expected an integer",
        ),
    ):
        got = [v for _, _, v in rec.messages()]
    assert got == [
        [BoxAnnotation(-1, "", (4.0, 3.0, 6.0, 7.0))],
        [BoxAnnotation(12, "", (4.0, 3.0, 6.0, 7.0))],
    ]


def test_other_encodings_are_skipped_with_one_note_each(tmp_path):
    p = tmp_path / "mixed.mcap"
    with B.McapBuilder(p) as b:
        for i in range(3):
            b.raw("/log", "foxglove.Log", "protobuf", "protobuf", b"\x08\x01", 10 + i)
            b.raw("/mouse", "MouseEvent", "jsonschema", "json", b'{"x": 1}', 10 + i)
            b.write("/chatter", "std_msgs/msg/String", {"data": "hi"}, 10 + i)
            b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(i, [1.0]), 10 + i)
    with Recording(p) as rec, pytest.warns(RecordingWarning) as caught:
        values = list(rec.messages())
        assert rec.skipped_topics == {
            "/log": "protobuf messages with protobuf schema, not ROS 2 CDR",
            "/mouse": "json messages with jsonschema schema, not ROS 2 CDR",
        }
    assert [t for t, _, _ in values] == ["/scan"] * 3
    notes = sorted(str(w.message).split(": ", 1)[1] for w in caught)
    assert notes == [
        "skipping /chatter: stereoviz does not use std_msgs/msg/String",
        "skipping /log: protobuf messages with protobuf schema, not ROS 2 CDR",
        "skipping /mouse: json messages with jsonschema schema, not ROS 2 CDR",
    ]


def test_undecodable_cdr_is_a_warning_and_reading_goes_on(tmp_path):
    p = tmp_path / "bad.mcap"
    with B.McapBuilder(p) as b:
        b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(1, [1.0]), 1)
        # a LaserScan channel carrying bytes that are not a LaserScan
        b.raw("/scan", "sensor_msgs/msg/LaserScan", "ros2msg", "cdr", b"\x00\x01\x00\x00\x05", 2)
        b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(3, [3.0]), 3)
    with (
        Recording(p) as rec,
        pytest.warns(RecordingWarning, match="/scan at log time 2: CDR does not decode"),
    ):
        got = [v.ranges[0] for _, _, v in rec.messages()]
    assert got == [1.0, 3.0]


# --------------------------------------------------------------------------------------------
# Order, bounds, seeking, memory
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", [{}, {"chunked": False}, {"chunk_size": 200}])
def test_log_time_order_and_half_open_bounds(tmp_path, layout):
    p = tmp_path / "o.mcap"
    times = [50, 10, 40, 20, 30, 30, 60]
    with B.McapBuilder(p, **layout) as b:
        for k, t in enumerate(times):
            b.write("/a" if k % 2 else "/b", "std_msgs/msg/String", {"data": str(k)}, t)
    with Recording(p) as rec:
        assert [m.log_time_ns for m in rec.raw_messages()] == sorted(times)
        assert [m.data[-2:-1] for m in rec.raw_messages(log_time_order=False)] == [
            str(k).encode() for k in range(7)
        ]
        assert [m.log_time_ns for m in rec.raw_messages(start_ns=20, end_ns=50)] == [20, 30, 30, 40]
        assert [m.topic for m in rec.raw_messages(["/a"])] == ["/a"] * 3
        assert [m.sequence for m in rec.raw_messages(["/b"], start_ns=30)] == [2, 1, 0, 3]


def test_seeking_with_an_index_skips_the_start_of_the_file(tmp_path):
    p = tmp_path / "long.mcap"
    blob = bytes(range(256)) * 40
    with B.McapBuilder(p, chunk_size=20_000, compression="none") as b:
        for i in range(400):
            b.raw("/blob", "Blob", "", "raw", blob, i * MS)
    size = p.stat().st_size
    with Recording(p) as rec:
        assert rec.has_index
        base = rec.bytes_read
        got = [m.log_time_ns for m in rec.raw_messages(start_ns=390 * MS)]
        assert got == [i * MS for i in range(390, 400)]
        assert rec.bytes_read - base < size / 10  # only the last chunk(s)
    with Recording(p) as rec:
        base = rec.bytes_read
        assert sum(1 for _ in rec.raw_messages()) == 400
        assert rec.bytes_read - base > size * 0.9


def _peak_bytes(path: Path) -> int:
    with Recording(path) as rec:
        tracemalloc.start()
        for _ in rec.raw_messages():
            pass
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


@pytest.mark.parametrize("layout", [{"chunk_size": 50_000}, {"chunked": False}])
def test_memory_stays_flat_in_the_recording_length(tmp_path, layout):
    blob = bytes(2_000)
    peaks = []
    for n in (1000, 4000):
        p = tmp_path / f"m{n}.mcap"
        with B.McapBuilder(p, **layout) as b:
            for i in range(n):
                b.raw("/blob", "Blob", "", "raw", blob, i)
        peaks.append(_peak_bytes(p))
    # 4x the messages (8 MB of payload) must not need more memory: an indexed read holds one
    # chunk, a linear one its bounded re-order window
    assert peaks[1] < peaks[0] * 1.25 + 100_000, peaks


# --------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------


def test_frames_pair_associate_and_report(tmp_path):
    p = write_stereo(tmp_path / "s.mcap", drop_right=(3, 4))
    with Recording(p) as rec:
        frames = list(rec.frames())
        report = rec.sync_report
    assert all(isinstance(f, SensorFrame) for f in frames)
    stamps = [f.stamp_ns for f in frames]
    assert stamps == [5 * S + i * 100 * MS for i in range(20) if i not in (3, 4)]
    f0 = frames[0]
    np.testing.assert_array_equal(f0.stereo.left.data, rgb_pattern())
    np.testing.assert_array_equal(f0.stereo.right.data, rgb_pattern()[:, ::-1])
    assert f0.stereo.right.stamp_ns == f0.stamp_ns + 2 * MS
    assert f0.stereo.right_info.baseline_m == pytest.approx(0.12)
    # scans at 30 ms after even frames: frame 1 (t = 100 ms) is 70 ms after scan 0 and
    # 130 ms before scan 2 → scan 0; frame 0 → scan 0 (30 ms)
    assert frames[0].lidar.ranges[0] == 1.0 and frames[1].lidar.ranges[0] == 1.0
    assert frames[2].lidar.ranges[0] == 3.0  # frame 2 ↔ scan of frame 2
    assert frames[0].odom.position[0] == pytest.approx(0.0)
    assert frames[5].odom.position[0] == pytest.approx(0.7)  # frames[5] is frame 7
    assert frames[5].gt_left == [BoxAnnotation(7, "person", (22.0, 20.0, 32.0, 40.0), 0.25)]
    assert frames[5].gt_right is None  # no right boxes in this recording
    assert report == {
        "paired": 18,
        "unpaired_left": 2,
        "unpaired_right": 0,
        "dropped": 0,
        "frames": 18,
        "without_lidar": 0,
        "without_odom": 0,
        "tolerance_ns": 15 * MS,
        "max_abs_dt_ns": 2 * MS,
    }


def test_frame_stamps_and_on_demand_report_match_frames(tmp_path):
    p = write_stereo(tmp_path / "s.mcap", drop_right=(7,))
    with Recording(p) as rec:
        assert rec.sync_report["paired"] == 19 and rec.sync_report["unpaired_left"] == 1
        stamps = rec.frame_stamps()
        assert stamps == [f.stamp_ns for f in rec.frames()]


def test_frames_tolerance(tmp_path):
    p = write_stereo(tmp_path / "s.mcap", n=5, right_jitter_ns=20 * MS)
    with Recording(p) as rec:
        assert list(rec.frames()) == []
        assert rec.sync_report["unpaired_left"] == 5
        assert len(list(rec.frames(tolerance_ns=25 * MS))) == 5


@pytest.mark.parametrize(
    "clock", [{}, {"log_offset_ns": 1_700_000_000 * S}, {"log_offset_ns": 10 * S, "log_rate": 2.0}]
)
def test_frames_seek_by_header_stamp(tmp_path, clock):
    # header stamps are sim time; log times a wall clock ahead of it (and twice as fast)
    p = write_stereo(tmp_path / "s.mcap", n=40, chunk_size=4000, info_once=True, **clock)
    start, end = 5 * S + 2500 * MS, 5 * S + 3000 * MS
    with Recording(p) as rec:
        got = list(rec.frames(start_ns=start, end_ns=end))
    assert [f.stamp_ns for f in got] == [5 * S + i * 100 * MS for i in range(25, 30)]
    # the only CameraInfo was at the start of the recording
    assert got[0].stereo.left_info.stamp_ns == 5 * S
    # frame 25 (7.5 s): scans at 7.43 s (frame 24's) and 7.63 s → the earlier, 70 ms away
    assert got[0].lidar is not None and got[0].lidar.ranges[0] == 25.0


def test_frames_need_a_stereo_pair(tmp_path):
    p = tmp_path / "mono.mcap"
    with B.McapBuilder(p) as b:
        b.write(
            "/camera/image_raw",
            "sensor_msgs/msg/Image",
            B.image_msg(1, "c", rgb_pattern(2, 2), "rgb8"),
            1,
        )
        b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(1, [1.0]), 1)
    with Recording(p) as rec:
        with pytest.raises(
            RecordingError,
            match=r"mono.mcap: no stereo pair .* image topics: "
            r"/camera/image_raw \(sensor_msgs/msg/Image, 1 msgs\); camera_info "
            r"topics: none",
        ):
            rec.frames()  # raises at the call, not at the first next()


def test_missing_camera_info_is_an_error(tmp_path):
    p = tmp_path / "noinfo.mcap"
    with B.McapBuilder(p) as b:
        for side in ("left", "right"):
            b.write(
                f"/stereo/{side}/image_raw",
                "sensor_msgs/msg/Image",
                B.image_msg(1, side, rgb_pattern(2, 2), "rgb8"),
                1,
            )
    with Recording(p) as rec:
        with pytest.raises(RecordingError, match="has no CameraInfo for the left and right camera"):
            rec.frames()
    overrides = {"left_info": "/stereo/left/image_raw"}
    with pytest.raises(
        RecordingError,
        match="left_info=/stereo/left/image_raw: expected "
        "sensor_msgs/CameraInfo, found sensor_msgs/msg/Image",
    ):
        _ = Recording(p, overrides=overrides).topic_map


def test_frames_whose_camera_info_never_decodes_are_dropped(tmp_path):
    p = tmp_path / "badinfo.mcap"
    with B.McapBuilder(p) as b:
        for i in range(3):
            for side in ("left", "right"):
                b.raw(
                    f"/stereo/{side}/camera_info",
                    "sensor_msgs/msg/CameraInfo",
                    "ros2msg",
                    "cdr",
                    b"\x00\x01\x00\x00",
                    i,
                )
                b.write(
                    f"/stereo/{side}/image_raw",
                    "sensor_msgs/msg/Image",
                    B.image_msg(i, side, rgb_pattern(2, 2), "rgb8"),
                    i,
                )
    with Recording(p) as rec, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert list(rec.frames()) == []
        assert rec.sync_report["paired"] == 3 and rec.sync_report["dropped"] == 3
    texts = [str(w.message) for w in caught]
    assert sum("/stereo/left/camera_info at log time" in t for t in texts) == 3
    assert sum("no left CameraInfo in the recording; frames are dropped" in t for t in texts) == 1


def test_lidar_missing_near_a_frame_is_none(tmp_path):
    p = write_stereo(tmp_path / "s.mcap", n=4, scans=False)
    with Recording(p) as rec:
        frames = list(rec.frames())
        assert [f.lidar for f in frames] == [None] * 4
        assert rec.topic_map.lidar is None
        with pytest.raises(RecordingError, match="no LiDAR topic .* scan/cloud topics: none"):
            rec.topic_map.require_lidar()


# --------------------------------------------------------------------------------------------
# TF
# --------------------------------------------------------------------------------------------


def test_transforms_and_tf_buffer(stereo_file):
    with Recording(stereo_file) as rec:
        tfs = rec.transforms()
        assert [(t.parent, t.child, t.static) for t in tfs] == [
            ("base_link", "laser", True),
            ("base_link", "camera_left", True),
            ("camera_left", "camera_right", True),
        ]
        buf = rec.tf_buffer()
        m = buf.lookup("base_link", "camera_right", None)
    np.testing.assert_allclose(m[:3, 3], [0.1, -0.06, 0.5])


# --------------------------------------------------------------------------------------------
# Discovery
# --------------------------------------------------------------------------------------------


def ti(name: str, schema: str, count: int = 10) -> TopicInfo:
    return TopicInfo(name, schema, "cdr", count, 10.0)


IMG, CIMG, INFO = (
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo",
)


@pytest.mark.parametrize(
    "names, left, right, linfo, rinfo",
    [
        (
            [
                "/zed/zed_node/left/image_rect_color",
                "/zed/zed_node/right/image_rect_color",
                "/zed/zed_node/left/image_raw_color",
                "/zed/zed_node/right/image_raw_color",
                "/zed/zed_node/left/camera_info",
                "/zed/zed_node/right/camera_info",
                "/zed/zed_node/depth/depth_registered",
            ],
            "/zed/zed_node/left/image_rect_color",
            "/zed/zed_node/right/image_rect_color",
            "/zed/zed_node/left/camera_info",
            "/zed/zed_node/right/camera_info",
        ),
        (
            [
                "/camera/infra1/image_rect_raw",
                "/camera/infra2/image_rect_raw",
                "/camera/infra1/camera_info",
                "/camera/infra2/camera_info",
                "/camera/color/image_raw",
                "/camera/color/camera_info",
            ],
            "/camera/infra1/image_rect_raw",
            "/camera/infra2/image_rect_raw",
            "/camera/infra1/camera_info",
            "/camera/infra2/camera_info",
        ),
        (
            [
                "/oak/left/image_rect",
                "/oak/right/image_rect",
                "/oak/left/camera_info",
                "/oak/right/camera_info",
                "/oak/rgb/image_raw",
            ],
            "/oak/left/image_rect",
            "/oak/right/image_rect",
            "/oak/left/camera_info",
            "/oak/right/camera_info",
        ),
        (
            [
                "/stereo/left/image_raw",
                "/stereo/right/image_raw",
                "/stereo/left/image_rect_color",
                "/stereo/right/image_rect_color",
                "/stereo/left/camera_info",
                "/stereo/right/camera_info",
            ],
            "/stereo/left/image_rect_color",
            "/stereo/right/image_rect_color",
            "/stereo/left/camera_info",
            "/stereo/right/camera_info",
        ),
    ],
)
def test_discovery_recognises_common_layouts(names, left, right, linfo, rinfo):
    topics = [ti(n, INFO if n.endswith("camera_info") else IMG) for n in names]
    tm = discover_topics(topics, None)
    assert (tm.left_image, tm.right_image, tm.left_info, tm.right_info) == (
        left,
        right,
        linfo,
        rinfo,
    )
    tm.require_stereo()


def test_discovery_defaults_and_compressed_transport():
    topics = [
        ti(LEFT, CIMG),
        ti(RIGHT, CIMG),
        ti(LINFO, INFO),
        ti(RINFO, INFO),
        ti("/stereo/left/image_raw", IMG),
        ti("/stereo/right/image_raw", IMG),
        ti("/scan", "sensor_msgs/msg/LaserScan"),
        ti("/scan_filtered", "sensor_msgs/LaserScan"),
        ti("/velodyne_points", "sensor_msgs/msg/PointCloud2"),
        ti("/tf", "tf2_msgs/msg/TFMessage"),
        ti("/tf_static", "tf2_msgs/msg/TFMessage"),
        ti("/odom", "nav_msgs/msg/Odometry"),
        ti("/odometry/filtered", "nav_msgs/msg/Odometry"),
        ti("/ground_truth/objects", "visualization_msgs/msg/MarkerArray"),
        ti("/ground_truth/left/boxes", "vision_msgs/msg/Detection2DArray"),
        ti("/ground_truth/right/boxes", "vision_msgs/msg/Detection2DArray"),
    ]
    tm = discover_topics(topics, None)
    assert tm == TopicMap(
        LEFT,
        RIGHT,
        LINFO,
        RINFO,
        "/scan",
        "scan",
        "/odom",
        "/tf",
        "/tf_static",
        "/ground_truth/objects",
        "/ground_truth/left/boxes",
        "/ground_truth/right/boxes",
    )
    assert tm.role_of("/scan") == "lidar"
    tm2 = discover_topics(topics, {"lidar": "/velodyne_points", "odom": "none"})
    assert (tm2.lidar, tm2.lidar_kind, tm2.odom) == ("/velodyne_points", "pointcloud", None)


def test_discovery_falls_back_to_a_pointcloud_lidar_but_not_a_camera_cloud():
    topics = [
        ti("/stereo/points2", "sensor_msgs/msg/PointCloud2"),
        ti("/ouster/points", "sensor_msgs/msg/PointCloud2"),
    ]
    tm = discover_topics(topics, None)
    assert (tm.lidar, tm.lidar_kind) == ("/ouster/points", "pointcloud")


def test_discovery_ignores_channels_in_other_encodings():
    topics = [TopicInfo("/scan", "sensor_msgs/msg/LaserScan", "json", 3, None)]
    assert discover_topics(topics, None).lidar is None


def test_override_errors():
    topics = [ti("/scan", "sensor_msgs/msg/LaserScan"), ti("/odom", "nav_msgs/msg/Odometry")]
    with pytest.raises(ConfigError, match="unknown role 'laser'; expected one of left_image"):
        discover_topics(topics, {"laser": "/scan"})
    with pytest.raises(
        RecordingError,
        match=r"f.mcap: topic override lidar=/front: no such topic; "
        r"sensor_msgs/LaserScan or sensor_msgs/PointCloud2 topics: /scan",
    ):
        discover_topics(topics, {"lidar": "/front"}, source="f.mcap")
    with pytest.raises(
        RecordingError, match="lidar=/odom: expected .*, found nav_msgs/msg/Odometry"
    ):
        discover_topics(topics, {"lidar": "/odom"})


def test_parse_topic_overrides():
    assert parse_topic_overrides(["lidar=/front/scan", "left-image = /l"]) == {
        "lidar": "/front/scan",
        "left_image": "/l",
    }
    with pytest.raises(ConfigError, match="--topic 'lidar': expected ROLE=TOPIC"):
        parse_topic_overrides(["lidar"])
    with pytest.raises(ConfigError, match="unknown role 'scan'"):
        parse_topic_overrides(["scan=/scan"])


def test_recording_applies_overrides(stereo_file):
    with Recording(stereo_file, overrides={"lidar": "none", "odom": "/odom"}) as rec:
        assert rec.topic_map.lidar is None
        assert all(f.lidar is None for f in rec.frames())


def test_warnings_are_not_raised_for_clean_files(stereo_file):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with Recording(stereo_file) as rec:
            list(rec.frames())
            rec.transforms()
            assert isinstance(next(v for _, _, v in rec.messages([LEFT])), ImageFrame)


def test_first_camera_info(stereo_file):
    with Recording(stereo_file) as rec:
        right = rec.first_camera_info("right")
        assert (
            right is not None
            and right.stamp_ns == 5 * S
            and right.baseline_m == pytest.approx(0.12)
        )
        with pytest.raises(ValueError, match="side: expected 'left' or 'right'"):
            rec.first_camera_info("middle")
