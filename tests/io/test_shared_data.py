"""Every third-party recording in ../shared/data/third_party (skipped when absent)."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.io.mcap_reader import Recording
from stereoviz.pipeline.scan import scan_to_points
from stereoviz.types import CameraInfo, ImageFrame, LaserScan, Odometry, PointCloud, Transform

CONFORMANCE = [
    "NoData",
    "OneAttachment-ax-st-sum",
    "OneMessage",
    "OneMessage-ch-chx-mx",
    "OneMessage-ch-chx-mx-rch-rsh-st-sum",
    "OneMetadata-mdx-st-sum",
    "TenMessages",
    "TenMessages-ch",
    "TenMessages-ch-chx-mx-st-sum",
    "TenMessages-rch-rsh-st-sum",
]


def _fields(record: dict) -> dict:
    return dict(record["fields"])


@pytest.mark.parametrize("name", CONFORMANCE)
def test_conformance_files_yield_exactly_their_messages(shared_data, name):
    base = shared_data / "mcap_conformance" / name
    expected = json.loads(base.with_suffix(".json").read_text())["records"]
    channels = {_fields(r)["id"]: _fields(r) for r in expected if r["type"] == "Channel"}
    schemas = {_fields(r)["id"]: _fields(r) for r in expected if r["type"] == "Schema"}
    messages = [_fields(r) for r in expected if r["type"] == "Message"]
    want = [
        (
            channels[m["channel_id"]]["topic"],
            int(m["channel_id"]),
            int(m["sequence"]),
            int(m["log_time"]),
            int(m["publish_time"]),
            bytes(int(b) for b in m["data"]),
        )
        for m in messages
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean file: not one warning
        with Recording(base.with_suffix(".mcap")) as rec:
            got = [tuple(m)[:6] for m in rec.raw_messages(log_time_order=False)]
            in_time = [tuple(m)[:6] for m in rec.raw_messages()]
            topics = rec.topics
            assert rec.damage == []
            assert rec.message_count == len(want)
    assert got == want  # file order
    assert in_time == sorted(want, key=lambda m: m[3])  # stable: ties keep file order
    listed = {t.name: t for t in topics}
    for c in channels.values():
        schema = schemas.get(c["schema_id"])
        t = listed[c["topic"]]
        assert t.schema_name == (schema["name"] if schema else "")
        assert t.message_encoding == c["message_encoding"]
        assert t.count == sum(1 for m in messages if m["channel_id"] == c["id"])
    if want:
        assert (rec.start_ns, rec.end_ns) == (min(m[3] for m in want), max(m[3] for m in want))


def test_conformance_metadata_and_attachments(shared_data):
    d = shared_data / "mcap_conformance"
    with Recording(d / "OneMetadata-mdx-st-sum.mcap") as rec:
        assert rec.metadata_names == ["myMetadata"]
    with Recording(d / "OneAttachment-ax-st-sum.mcap") as rec:
        assert rec.attachment_names == ["myFile"]


def _all_decoded(path: Path) -> tuple[int, int]:
    """(messages, decoded) over every ROS 2 channel, with no decode failure."""
    with Recording(path) as rec:
        n = sum(1 for _ in rec.raw_messages())
        decoded = 0
        for cid in list(rec._channels):
            assert rec._foreign(rec._channels[cid]) is None
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        for m in rec.raw_messages():
            schema = next(s for s in rec._schemas.values() if s.name == m.schema_name)
            msg = factory.decoder_for(m.message_encoding, schema)(m.data)
            assert msg is not None
            decoded += 1
    return n, decoded


@pytest.mark.parametrize(
    "name, count",
    [
        ("rosbag2_supported_ros2_messages", 194),
        ("rosbag2_talker_zstd", 20),
        ("rosbag2_cdr_test", 7),
        ("rosbag2_seek_short_schema_name", 5),
        ("rosbag2_only_topics", 7),
        ("nav2_turtlebot_tf_odom", 8197),
        ("rosbags_writer_all_types", 188),
    ],
)
def test_rosbag2_files_decode_fully(shared_data, name, count):
    assert _all_decoded(shared_data / "ros2" / f"{name}.mcap") == (count, count)


def test_rosbag2_supported_messages_convert(shared_data):
    path = shared_data / "ros2" / "rosbag2_supported_ros2_messages.mcap"
    with Recording(path) as rec:
        types = ["/image", "/compressed_image", "/camera_info", "/laser_scan", "/point_cloud2"]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = {t: v for t, _, v in rec.messages(types)}
        # the one warning: the scan's 5 ranges disagree with its angle span (robustness suite)
        assert [str(w.message).removeprefix(f"{path}: ") for w in caught] == [
            "/laser_scan: LaserScan has 5 ranges, but angle_min -3.1416 … angle_max 3.1416 rad "
            "in steps of 0.01 rad means 629 rays; rays are placed at angle_min + i * "
            "angle_increment"
        ]
        assert rec.topic_map.lidar == "/laser_scan"
        with pytest.raises(RecordingError, match="no stereo pair"):
            rec.frames()
    image = got["/image"]
    assert isinstance(image, ImageFrame) and image.encoding == "rgb8"
    assert image.data.shape == (480, 640, 3) and image.stamp_ns == 1757502238482648699
    jpeg = got["/compressed_image"]
    assert isinstance(jpeg, ImageFrame) and jpeg.encoding == "jpeg"
    assert jpeg.data.shape == (480, 640, 3) and jpeg.data.dtype == np.uint8
    info = got["/camera_info"]
    assert isinstance(info, CameraInfo)
    np.testing.assert_array_equal(info.K, [[500, 0, 320], [0, 500, 240], [0, 0, 1]])
    assert info.baseline_m == 0.0 and (info.width, info.height) == (640, 480)
    scan = got["/laser_scan"]
    assert isinstance(scan, LaserScan) and scan.ranges.tolist() == [1, 2, 3, 4, 5]
    # 5 ranges against a 629-ray angle span: rays at angle_min + i * increment
    pts = scan_to_points(scan)
    a = scan.angle_min + 4 * scan.angle_increment
    np.testing.assert_allclose(pts[4], [5 * math.cos(a), 5 * math.sin(a), 0], rtol=1e-5)
    cloud = got["/point_cloud2"]
    assert isinstance(cloud, PointCloud) and cloud.xyz.shape == (200, 3)
    assert cloud.intensity is not None and cloud.intensity.shape == (200,)
    assert np.isfinite(cloud.xyz).all()


def test_rosbags_writer_file_short_image_is_a_clear_error_and_the_rest_decodes(shared_data):
    path = shared_data / "ros2" / "rosbags_writer_all_types.mcap"
    with Recording(path) as rec:
        assert not any("Statistics" in d for d in rec.damage)
        with pytest.warns(RecordingWarning) as caught:
            got = list(rec.messages())
        assert rec.decode_failures == {
            "/test/sensor_msgs/image": 2,
            "/test/sensor_msgs/compressed_image": 2,  # 10 bytes of a JPEG header
        }
    texts = [str(w.message) for w in caught]
    assert (
        sum(
            "/test/sensor_msgs/image at log time" in t
            and "field 'data': expected height*step = 480*1920 = 921600 bytes, found 30 bytes" in t
            for t in texts
        )
        == 2
    )
    kinds = sorted({type(v).__name__ if not isinstance(v, list) else "list" for _, _, v in got})
    assert kinds == ["CameraInfo", "LaserScan", "Odometry", "PointCloud", "list"]
    odom = next(v for t, _, v in got if isinstance(v, Odometry))
    np.testing.assert_array_equal(odom.position, [1.0, 2.0, 0.0])
    (tf,) = next(v for t, _, v in got if t == "/test/tf2_msgs/tf_message")
    assert isinstance(tf, Transform) and (tf.parent, tf.child) == ("test_frame", "child_frame")
    np.testing.assert_array_equal(tf.translation, [1, 2, 3])


def test_nav2_turtlebot_tf_tree_and_odometry(shared_data):
    path = shared_data / "ros2" / "nav2_turtlebot_tf_odom.mcap"
    with Recording(path) as rec:
        tm = rec.topic_map
        assert (tm.tf, tm.tf_static, tm.odom, tm.lidar) == ("/tf", "/tf_static", "/odom", None)
        edges = {(t.parent, t.child, t.static) for t in rec.transforms()}
        buf = rec.tf_buffer()
        odoms = [v for _, _, v in rec.messages(["/odom"])]
    assert ("map", "odom", False) in edges and ("odom", "base_link", False) in edges
    assert ("oakd_left_camera_frame", "oakd_left_camera_optical_frame", True) in edges
    assert ("shell_link", "rplidar_link", True) in edges
    assert len(odoms) == 2639 and odoms[0].stamp_ns == 928_800_000_000  # sim time
    # the OAK-D's two optical frames are 7.5 cm apart
    m = buf.lookup("oakd_left_camera_optical_frame", "oakd_right_camera_optical_frame", None)
    assert np.linalg.norm(m[:3, 3]) == pytest.approx(0.075, abs=1e-3)


def test_seek_in_a_file_with_short_schema_names(shared_data):
    path = shared_data / "ros2" / "rosbag2_seek_short_schema_name.mcap"
    with Recording(path) as rec:
        assert rec.topics[0].schema_name == "test_msgs/BasicTypes"
        assert rec.topics[0].rate_hz == pytest.approx(10.0)
        got = [m.log_time_ns for m in rec.raw_messages(start_ns=1_200_000_000)]
        assert got == [1_200_000_000, 1_300_000_000, 1_400_000_000]
        got = [
            m.log_time_ns for m in rec.raw_messages(start_ns=1_050_000_000, end_ns=1_300_000_000)
        ]
        assert got == [1_100_000_000, 1_200_000_000]


def test_channels_without_messages_are_listed(shared_data):
    with Recording(shared_data / "ros2" / "rosbag2_only_topics.mcap") as rec:
        counts = {t.name: t.count for t in rec.topics}
        assert rec.metadata_names == ["rosbag2", "rosbag2"]  # rosbag2 rewrites it on close
    assert counts == {"/events/write_split": 0, "/parameter_events": 7, "/rosout": 0}


@pytest.mark.parametrize(
    "name, topics",
    [
        ("foxglove_log", {"/text_log": ("foxglove.Log", "protobuf", 6)}),
        (
            "simple-protobuf",
            {"mouse": ("MouseEvent", "json", 292), "pose": ("foxglove.PoseInFrame", "protobuf", 1)},
        ),
    ],
)
def test_other_encodings_are_listed_and_skipped(shared_data, name, topics):
    with Recording(shared_data / "other_encodings" / f"{name}.mcap") as rec:
        assert {t.name: (t.schema_name, t.message_encoding, t.count) for t in rec.topics} == topics
        assert set(rec.skipped_topics) == set(topics)
        with pytest.warns(RecordingWarning) as caught:
            assert list(rec.messages()) == []
    assert sorted(str(w.message).split(": ")[1] for w in caught) == [
        f"skipping {t}" for t in sorted(topics)
    ]


def test_every_shared_recording_reads_cleanly(shared_data):
    files = sorted(shared_data.rglob("*.mcap"))
    assert len(files) >= 19
    for path in files:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # not one damage note or other warning
            with Recording(path) as rec:
                n = sum(1 for _ in rec.raw_messages())
                assert n == rec.message_count == sum(t.count for t in rec.topics), path
                assert rec.damage == [], path
                assert rec.start_ns <= rec.end_ns
