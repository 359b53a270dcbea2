"""Quaternion/matrix helpers and the TF buffer, against hand-computed transforms."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.pipeline.transforms import (
    ConnectivityError,
    ExtrapolationError,
    TfBuffer,
    TransformError,
    UnknownFrameError,
    compose,
    invert_transform,
    make_transform,
    matrix_to_quaternion,
    quaternion_from_euler,
    quaternion_from_yaw,
    quaternion_to_matrix,
    slerp,
    transform_from_odometry,
    transform_points,
    yaw_from_quaternion,
)
from stereoviz.types import Odometry, Transform

S = 1_000_000_000  # ns per second
# REP 103 camera_link → camera_optical: z forward, x right, y down.
OPTICAL_Q = np.array([-0.5, 0.5, -0.5, 0.5])


def tf(parent, child, xyz=(0, 0, 0), q=(0, 0, 0, 1), stamp=0, static=False) -> Transform:
    return Transform(stamp, parent, child, np.array(xyz, float), np.array(q, float), static)


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def test_quaternion_to_matrix_of_quarter_turn_about_z():
    q = [0, 0, math.sqrt(0.5), math.sqrt(0.5)]
    np.testing.assert_allclose(
        quaternion_to_matrix(q), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15
    )


def test_quaternion_is_normalised_and_zero_rejected():
    np.testing.assert_allclose(quaternion_to_matrix([0, 0, 0, 5.0]), np.eye(3))
    with pytest.raises(ValueError, match="non-zero quaternion"):
        quaternion_to_matrix([0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        quaternion_to_matrix([0, 0, 1])


def test_optical_frame_rotation_maps_optical_z_to_body_x():
    r = quaternion_to_matrix(OPTICAL_Q)
    np.testing.assert_allclose(r @ [0, 0, 1], [1, 0, 0], atol=1e-15)  # forward
    np.testing.assert_allclose(r @ [1, 0, 0], [0, -1, 0], atol=1e-15)  # right
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, -1], atol=1e-15)  # down


@pytest.mark.parametrize(
    "rpy", [(0, 0, 0), (0.1, -0.2, 0.3), (math.pi, 0, 0), (0, math.pi, 0), (0.3, 0.2, math.pi)]
)
def test_matrix_quaternion_round_trip_incl_half_turns(rpy):
    q = quaternion_from_euler(*rpy)
    back = matrix_to_quaternion(quaternion_to_matrix(q))
    assert back[3] >= 0
    # Same rotation: q or -q.
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-12


def test_quaternion_from_euler_is_rz_ry_rx():
    roll, pitch, yaw = 0.3, -0.4, 1.1
    rx = np.array(
        [[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]]
    )
    ry = np.array(
        [[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]]
    )
    np.testing.assert_allclose(
        quaternion_to_matrix(quaternion_from_euler(roll, pitch, yaw)), rz(yaw) @ ry @ rx, atol=1e-14
    )


def test_yaw_from_quaternion():
    assert yaw_from_quaternion(quaternion_from_yaw(1.2)) == pytest.approx(1.2, abs=1e-14)
    assert yaw_from_quaternion(quaternion_from_yaw(-3.0)) == pytest.approx(-3.0, abs=1e-14)
    # Roll and pitch do not leak into the heading.
    assert yaw_from_quaternion(quaternion_from_euler(0.2, -0.1, 0.7)) == pytest.approx(
        0.7, abs=1e-14
    )


def test_slerp_halfway_between_two_yaws():
    q = slerp(quaternion_from_yaw(0.0), quaternion_from_yaw(math.pi / 2), 0.5)
    np.testing.assert_allclose(q, [0, 0, math.sin(math.pi / 8), math.cos(math.pi / 8)], atol=1e-15)
    q = slerp(quaternion_from_yaw(0.0), quaternion_from_yaw(math.pi / 2), 0.25)
    assert yaw_from_quaternion(q) == pytest.approx(math.pi / 8, abs=1e-14)


def test_slerp_takes_the_short_way_across_pi_and_through_sign_flips():
    # 170° → -170° is 20° through 180°, not 340° through 0°.
    q = slerp(quaternion_from_yaw(math.radians(170)), quaternion_from_yaw(math.radians(-170)), 0.5)
    assert abs(yaw_from_quaternion(q)) == pytest.approx(math.pi, abs=1e-12)
    # -q is the same rotation: interpolation must not swing round.
    q = slerp(quaternion_from_yaw(0.2), -quaternion_from_yaw(0.4), 0.5)
    assert yaw_from_quaternion(q) == pytest.approx(0.3, abs=1e-14)


def test_slerp_vectorised_and_identical_inputs():
    t = np.array([0.0, 0.5, 1.0])
    q = slerp(np.tile(quaternion_from_yaw(0), (3, 1)), np.tile(quaternion_from_yaw(1.0), (3, 1)), t)
    assert [yaw_from_quaternion(x) for x in q] == pytest.approx([0, 0.5, 1.0], abs=1e-14)
    same = quaternion_from_yaw(0.7)
    np.testing.assert_allclose(slerp(same, same, 0.3), same, atol=1e-15)


def test_compose_invert_and_transform_points():
    t_ab = make_transform([1, 2, 3], quaternion_from_yaw(math.pi / 2))
    t_bc = make_transform([0.5, 0, 0], np.eye(3))
    t_ac = compose(t_ab, t_bc)
    # c's origin is 0.5 m along b's x, which is a's y.
    np.testing.assert_allclose(transform_points(t_ac, [0, 0, 0]), [1, 2.5, 3], atol=1e-15)
    np.testing.assert_allclose(invert_transform(t_ac) @ t_ac, np.eye(4), atol=1e-15)
    stack = np.stack([t_ab, t_ac])
    np.testing.assert_allclose(invert_transform(stack)[1], np.linalg.inv(t_ac), atol=1e-14)


def test_transform_points_keeps_float32_and_checks_shapes():
    pts = np.array([[1, 0, 0], [0, 1, 0]], dtype=np.float32)
    out = transform_points(make_transform([0, 0, 1], quaternion_from_yaw(math.pi / 2)), pts)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, [[0, 1, 1], [-1, 0, 1]], atol=1e-7)
    assert transform_points(np.eye(4), np.array([[1, 2, 3]])).dtype == np.float64
    with pytest.raises(ValueError, match=r"points: expected shape \(N, 3\)"):
        transform_points(np.eye(4), np.zeros((2, 2)))


def test_transform_from_odometry():
    odom = Odometry(
        5,
        "odom",
        "base_link",
        np.array([1.0, 2, 0]),
        quaternion_from_yaw(0.5),
        np.zeros(3),
        np.zeros(3),
    )
    t = transform_from_odometry(odom)
    assert (t.parent, t.child, t.stamp_ns, t.static) == ("odom", "base_link", 5, False)
    np.testing.assert_allclose(t.translation, [1, 2, 0])


# --------------------------------------------------------------------------------------------
# TfBuffer
# --------------------------------------------------------------------------------------------


def robot_buffer(**kw) -> TfBuffer:
    """odom → base_link (dynamic: x 0 → 1 m, yaw 0 → 90° over 1 s), base_link → camera_link
    (static, 0.2 m ahead, 0.5 m up), camera_link → camera_optical (static), base_link → laser."""
    buf = TfBuffer(**kw)
    buf.add_many(
        [
            tf("odom", "base_link", (0, 0, 0), quaternion_from_yaw(0), stamp=0),
            tf("odom", "base_link", (1, 0, 0), quaternion_from_yaw(math.pi / 2), stamp=S),
            tf("base_link", "camera_link", (0.2, 0, 0.5), static=True),
            tf("camera_link", "camera_optical", q=OPTICAL_Q, static=True),
            tf("base_link", "laser", (0.1, 0, 0.3), quaternion_from_yaw(math.pi), static=True),
        ]
    )
    return buf


def test_lookup_interpolates_dynamic_link_and_chains_statics():
    buf = robot_buffer()
    t = buf.lookup("odom", "camera_optical", S // 2)
    # A point 2 m in front of the camera: (2.2, 0, 0.5) in base_link, then yaw 45°, x 0.5.
    p = transform_points(t, [0, 0, 2.0])
    c = math.cos(math.pi / 4)
    np.testing.assert_allclose(p, [0.5 + 2.2 * c, 2.2 * c, 0.5], atol=1e-12)
    np.testing.assert_allclose(
        t[:3, :3], rz(math.pi / 4) @ quaternion_to_matrix(OPTICAL_Q), atol=1e-12
    )


def test_lookup_walks_down_and_across_the_tree():
    buf = robot_buffer()
    fwd = buf.lookup("odom", "camera_optical", S // 4)
    back = buf.lookup("camera_optical", "odom", S // 4)
    np.testing.assert_allclose(back, np.linalg.inv(fwd), atol=1e-12)
    # Siblings under base_link: no dynamic link involved, any stamp works.
    t = buf.lookup("laser", "camera_optical", 123 * S)
    # The camera origin (0.2, 0, 0.5) in base_link is (-0.1, 0, 0.2) in the reversed laser.
    np.testing.assert_allclose(transform_points(t, [0, 0, 0]), [-0.1, 0, 0.2], atol=1e-12)
    np.testing.assert_allclose(buf.lookup("laser", "laser", 0), np.eye(4))


def test_lookup_many_matches_single_lookups():
    buf = robot_buffer()
    stamps = np.array([0, S // 3, S // 2, S])
    many = buf.lookup_many("odom", "laser", stamps)
    assert many.shape == (4, 4, 4)
    for k, s in enumerate(stamps):
        np.testing.assert_allclose(many[k], buf.lookup("odom", "laser", int(s)), atol=1e-14)


def test_extrapolation_tolerance_and_error():
    buf = robot_buffer(max_extrapolation_ns=50_000_000)
    # 40 ms past the last sample: held at the last sample.
    np.testing.assert_allclose(buf.lookup("odom", "base_link", S + 40_000_000)[:3, 3], [1, 0, 0])
    with pytest.raises(
        ExtrapolationError,
        match=r"TF lookup odom <- camera_optical: TF link odom -> base_link: requested "
        r"t=1060000000 ns would extrapolate, have \[0, 1000000000\] ns",
    ):
        buf.lookup("odom", "camera_optical", S + 60_000_000)
    assert not buf.can_transform("odom", "camera_optical", -S)
    assert buf.can_transform("odom", "camera_optical", S)


def test_unknown_frame_and_no_path_errors():
    buf = robot_buffer()
    buf.add(tf("world", "marker", (1, 0, 0), static=True))
    with pytest.raises(
        UnknownFrameError, match=r"TF source frame 'nope' is unknown; known trees: "
    ):
        buf.lookup("odom", "nope", 0)
    with pytest.raises(
        ConnectivityError,
        match=r"no TF path from marker to odom; known trees: \[odom: base_link, camera_link, "
        r"camera_optical, laser, odom\] \[world: marker, world\]",
    ):
        buf.lookup("odom", "marker", 0)
    assert issubclass(TransformError, RecordingError)
    assert not buf.can_transform("odom", "marker", 0)


def test_latest_common_time_for_none_stamp():
    buf = robot_buffer()
    buf.add(tf("map", "odom", (5, 0, 0), stamp=S // 2))
    buf.add(tf("map", "odom", (6, 0, 0), stamp=S // 2 + 100))
    assert buf.latest_common_time("map", "camera_optical") == S // 2 + 100
    t = buf.lookup("map", "base_link", None)
    np.testing.assert_allclose(t[:3, 3], [6 + 0.5 + 100e-9, 0, 0], atol=1e-9)
    assert buf.latest_common_time("laser", "camera_link") == 0


def test_out_of_order_and_repeated_samples():
    buf = TfBuffer()
    for s, x in [(3, 3.0), (1, 1.0), (2, 2.0), (0, 0.0), (2, 20.0)]:
        buf.add(tf("odom", "base_link", (x, 0, 0), stamp=s * S))
    assert buf.time_range("base_link") == (0, 3 * S)
    assert buf.lookup("odom", "base_link", 2 * S)[0, 3] == 20.0  # repeated stamp: newer wins
    assert buf.lookup("odom", "base_link", S // 2 + S)[0, 3] == pytest.approx(10.5)


def test_single_sample_link_is_valid_within_tolerance_only():
    buf = TfBuffer(max_extrapolation_ns=10)
    buf.add(tf("odom", "base_link", (1, 0, 0), stamp=100))
    assert buf.lookup("odom", "base_link", 105)[0, 3] == 1.0
    with pytest.raises(ExtrapolationError, match=r"have \[100, 100\]"):
        buf.lookup("odom", "base_link", 111)


def test_growth_keeps_all_samples_without_history_limit():
    buf = TfBuffer()
    n = 1000
    for k in range(n):
        buf.add(tf("odom", "base_link", (k * 0.01, 0, 0), stamp=k * 10_000_000))
    assert buf.time_range("base_link") == (0, (n - 1) * 10_000_000)
    assert buf.lookup("odom", "base_link", 5_000_000)[0, 3] == pytest.approx(0.005)


def test_history_limit_bounds_memory():
    buf = TfBuffer(max_history_ns=S)
    for k in range(3000):  # 30 s at 100 Hz
        buf.add(tf("odom", "base_link", (k * 0.01, 0, 0), stamp=k * 10_000_000))
    link = buf._dynamic["base_link"]
    first, last = buf.time_range("base_link")
    assert last == 2999 * 10_000_000
    assert last - first >= S  # at least the requested window is kept …
    assert len(link.stamps) <= 256  # … in at most ~2x its 101 samples
    with pytest.raises(ExtrapolationError):
        buf.lookup("odom", "base_link", 0)


def test_static_links_are_timeless_and_replaced():
    buf = TfBuffer()
    buf.add(tf("base_link", "laser", (0.1, 0, 0), static=True))
    buf.add(tf("base_link", "laser", (0.2, 0, 0), static=True))
    assert buf.lookup("base_link", "laser", 10**18)[0, 3] == 0.2
    assert buf.is_static("laser")
    assert buf.time_range("laser") is None
    assert buf.edges() == [("base_link", "laser")]
    assert buf.frames() == {"base_link", "laser"}


def test_reparenting_warns_and_loops_are_rejected():
    buf = robot_buffer()
    with pytest.warns(RecordingWarning, match=r"'laser' changed parent from 'base_link' to 'odom'"):
        buf.add(tf("odom", "laser", static=True))
    assert ("odom", "laser") in buf.edges()
    with pytest.raises(TransformError, match=r"would close a loop"):
        buf.add(tf("camera_optical", "base_link", static=True))
    with pytest.raises(TransformError, match="distinct non-empty parent and child"):
        buf.add(tf("odom", "odom"))
    with pytest.warns(RecordingWarning, match="was static and is now dynamic"):
        buf.add(tf("base_link", "camera_link", stamp=5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        buf.add(tf("base_link", "camera_link", stamp=6))  # same kind, same parent: silent


def test_real_nav2_recording_tree(shared_data):
    """The TurtleBot4 recording: map → odom → base_link on /tf, the OAK-D tree on /tf_static."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = shared_data / "ros2" / "nav2_turtlebot_tf_odom.mcap"
    buf = TfBuffer()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/tf", "/tf_static"]):
            for t in msg.transforms:
                tr, q = t.transform.translation, t.transform.rotation
                buf.add(
                    Transform(
                        t.header.stamp.sec * S + t.header.stamp.nanosec,
                        t.header.frame_id,
                        t.child_frame_id,
                        np.array([tr.x, tr.y, tr.z]),
                        np.array([q.x, q.y, q.z, q.w]),
                        static=channel.topic == "/tf_static",
                    )
                )
    # OAK-D stereo: the right optical frame sits 7.5 cm along the left one's +x.
    lr = buf.lookup("oakd_left_camera_optical_frame", "oakd_right_camera_optical_frame", None)
    np.testing.assert_allclose(lr[:3, 3], [0.075, 0, 0], atol=1e-9)
    np.testing.assert_allclose(lr[:3, :3], np.eye(3), atol=1e-9)
    cam = buf.lookup("base_link", "oakd_left_camera_optical_frame", None)
    np.testing.assert_allclose(cam[:3, :3] @ [0, 0, 1], [1, 0, 0], atol=1e-6)  # looks forward
    lo, hi = buf.time_range("base_link")
    t = buf.lookup_many("map", "oakd_left_camera_optical_frame", np.linspace(lo + S, hi, 50))
    np.testing.assert_allclose(
        t[:, :3, :3] @ np.swapaxes(t[:, :3, :3], 1, 2),
        np.broadcast_to(np.eye(3), (50, 3, 3)),
        atol=1e-9,
    )
    with pytest.raises(ExtrapolationError, match="odom -> base_link"):
        buf.lookup("map", "base_link", hi + S)
