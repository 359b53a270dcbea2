"""A simulated recording: the right topics and rates, readable by our reader and by rosbags."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.sim.simulate import DEFAULT_START_NS, TOPICS, SimulationConfig, simulate_recording

OBJECTS = [
    {"class": "bottle", "position": [2.0, 0.2], "size": [0.08, 0.3]},
    {"class": "smoke", "position": [3.0, -0.8], "size": [0.5, 1.4]},
    {"class": "box", "position": [2.5, -0.3], "size": [0.4, 0.3, 0.15]},
]
EXPECTED = {  # 0.35 s: cameras at 0, .1, .2, .3; scans at .037 + k/10; odom at k/25; GT at 0
    TOPICS["left_image"]: ("sensor_msgs/msg/CompressedImage", 4),
    TOPICS["right_image"]: ("sensor_msgs/msg/CompressedImage", 4),
    TOPICS["left_info"]: ("sensor_msgs/msg/CameraInfo", 4),
    TOPICS["right_info"]: ("sensor_msgs/msg/CameraInfo", 4),
    TOPICS["gt_left"]: ("vision_msgs/msg/Detection2DArray", 4),
    TOPICS["gt_right"]: ("vision_msgs/msg/Detection2DArray", 4),
    TOPICS["scan"]: ("sensor_msgs/msg/LaserScan", 4),
    TOPICS["odom"]: ("nav_msgs/msg/Odometry", 9),
    TOPICS["tf"]: ("tf2_msgs/msg/TFMessage", 9),
    TOPICS["tf_static"]: ("tf2_msgs/msg/TFMessage", 1),
    TOPICS["gt_objects"]: ("visualization_msgs/msg/MarkerArray", 1),
}


@pytest.fixture(scope="module")
def recording(tmp_path_factory, world_factory, small_rig):
    path = tmp_path_factory.mktemp("sim") / "rec.mcap"
    world = world_factory(OBJECTS, room=(8.0, 6.0), waypoints=((-1.0, 0.0), (1.0, 0.0)))
    calls = []
    summary = simulate_recording(
        world,
        path,
        SimulationConfig(duration_s=0.35, seed=3, rig=small_rig),
        progress=lambda d, n, e: calls.append((d, n)),
    )
    return path, summary, calls, world


def test_summary_and_progress(recording):
    path, summary, calls, _ = recording
    assert summary.frames == 4 and calls[-1] == (4, 4) and len(calls) == 4
    assert summary.size_bytes == path.stat().st_size
    assert {t: n for t, n in summary.messages.items()} == {t: n for t, (_, n) in EXPECTED.items()}


def test_our_reader_sees_topics_frames_and_ground_truth(recording):
    from stereoviz.io.mcap_reader import Recording

    path, _, _, _ = recording
    with Recording(path) as rec:
        got = {t.name: (t.schema_name, t.count) for t in rec.topics}
        assert got == EXPECTED
        frames = list(rec.frames())
        assert [f.stamp_ns - DEFAULT_START_NS for f in frames] == [0, 10**8, 2 * 10**8, 3 * 10**8]
        f = frames[1]
        # both images of a pair share one stamp; CameraInfo says the nominal 0.2 m baseline
        assert f.stereo.left.stamp_ns == f.stereo.right.stamp_ns == f.stamp_ns
        assert f.stereo.left.data.shape == (120, 160, 3)
        assert f.stereo.right_info.baseline_m == pytest.approx(0.2)
        assert f.lidar is not None and len(f.lidar.ranges) == 720
        assert f.odom is not None and f.odom.frame_id == "odom"
        classes = {b.class_name for b in f.gt_left}
        assert {"bottle", "smoke", "box"} <= classes
        gt = rec.ground_truth()
        assert [g.class_name for g in gt] == ["bottle", "smoke", "box"]
        # odom is the start pose: the robot starts at (-1, 0) facing +x
        assert gt[0].frame_id == "odom"
        assert np.allclose(gt[0].position, [3.0, 0.2, 0.15], atol=1e-9)
        assert [g.lidar_visible for g in gt] == [True, False, False]
        edges = set(rec.tf_buffer().edges())
        assert {
            ("odom", "base_link"),
            ("base_link", "laser"),
            ("camera_left", "camera_left_optical"),
        } <= edges


def test_rosbags_reads_every_message(recording):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    path, summary, _, _ = recording
    stores = {}
    n = 0
    with Reader(path) as reader:
        for conn, log_time, raw in reader.messages():
            if conn.msgtype not in stores:
                store = get_typestore(Stores.EMPTY)
                store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
                stores[conn.msgtype] = store
            msg = stores[conn.msgtype].deserialize_cdr(raw, conn.msgtype)
            if conn.topic == TOPICS["left_image"]:
                assert msg.format == "jpeg" and bytes(msg.data[:3]) == b"\xff\xd8\xff"
                assert log_time > msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if conn.topic == TOPICS["scan"]:
                assert msg.header.frame_id == "laser" and len(msg.ranges) == 720
            n += 1
    assert n == sum(summary.messages.values())


def test_same_seed_same_bytes(tmp_path, recording, small_rig):
    from mcap.reader import make_reader

    path, _, _, world = recording
    again = tmp_path / "again.mcap"
    simulate_recording(world, again, SimulationConfig(duration_s=0.35, seed=3, rig=small_rig))

    def payloads(p):
        with open(p, "rb") as fh:
            return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(fh).iter_messages()]

    assert payloads(path) == payloads(again)
