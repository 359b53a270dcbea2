"""The rig's frames and CameraInfo, and the differential-drive path follower."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.errors import ConfigError
from stereoviz.sim.rig import CalibrationError, RigConfig
from stereoviz.sim.robot import Trajectory
from stereoviz.sim.worlds import PathSpec


def test_optical_frame_is_z_forward_x_right_y_down():
    rig = RigConfig(calibration=CalibrationError.none())
    opt = rig.optical_pose("left", true=False)
    r = opt[:3, :3]
    assert np.allclose(r[:, 2], [1, 0, 0])  # optical z = base forward
    assert np.allclose(r[:, 0], [0, -1, 0])  # optical x = base right
    assert np.allclose(r[:, 1], [0, 0, -1])  # optical y = base down
    assert np.allclose(opt[:3, 3], [0.10, 0.10, 0.55])
    tfs = {(t.parent, t.child): t for t in rig.static_transforms(5)}
    assert set(tfs) == {
        ("base_link", "laser"),
        ("base_link", "camera_left"),
        ("camera_left", "camera_left_optical"),
        ("base_link", "camera_right"),
        ("camera_right", "camera_right_optical"),
    }
    assert np.allclose(tfs[("camera_left", "camera_left_optical")].rotation, [-0.5, 0.5, -0.5, 0.5])
    assert np.allclose(tfs[("base_link", "camera_right")].translation, [0.10, -0.10, 0.55])
    assert np.allclose(tfs[("base_link", "laser")].translation, [0.0, 0.0, 0.25])
    assert all(t.static and t.stamp_ns == 5 for t in tfs.values())


def test_camera_info_records_the_nominal_rig():
    rig = RigConfig()  # default: with calibration error
    left, right = rig.camera_infos(42)
    assert (left.width, left.height, left.fx, left.cx, left.cy) == (640, 480, 460.0, 319.5, 239.5)
    assert right.P[0, 3] == pytest.approx(-460.0 * 0.2)
    assert left.P[0, 3] == 0.0 and right.baseline_m == pytest.approx(0.2)
    assert left.frame_id == "camera_left_optical" and right.frame_id == "camera_right_optical"
    assert right.stamp_ns == 42 and np.allclose(right.D, 0)
    # the true right camera: 0.206 m from the left one, toed in, principal point moved
    true_r = rig.camera_body_pose("right", true=True)
    true_l = rig.camera_body_pose("left", true=True)
    assert true_l[1, 3] - true_r[1, 3] == pytest.approx(0.206)
    assert np.degrees(np.arctan2(true_r[1, 0], true_r[0, 0])) == pytest.approx(0.1)
    assert rig.true_camera("right").cx == 320.5 and rig.true_camera("left").cx == 319.5


def test_rig_rejects_bad_rates():
    with pytest.raises(ConfigError, match=r"camera_rate_hz: expected 0\.1…200 Hz; found 0"):
        RigConfig(camera_rate_hz=0)


def test_straight_path_at_walking_speed():
    traj = Trajectory(PathSpec(((0.0, 0.0), (3.0, 0.0)), speed=0.6, at_end="stop"), 10.0)
    s0 = traj.state(0.0)
    assert (s0.x, s0.y, s0.yaw, s0.v) == (0.0, 0.0, 0.0, 0.0)
    # accelerates at 0.5 m/s² to 0.6 m/s: after 1.2 s it cruises
    assert traj.state(2.0).v == pytest.approx(0.6, abs=1e-9)
    assert traj.state(2.0).x == pytest.approx(0.5 * 0.5 * 1.2**2 + 0.6 * 0.8, abs=0.01)
    end = traj.state(10.0)
    assert end.v == 0.0 and abs(end.x - 3.0) < 0.12 and abs(end.y) < 1e-9


def test_turns_in_place_then_drives_the_next_leg():
    path = PathSpec(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), speed=0.5, turn_rate=0.8, at_end="stop")
    traj = Trajectory(path, 15.0)
    ts = np.arange(0, 15, 0.05)
    states = [traj.state(t) for t in ts]
    v = np.array([s.v for s in states])
    w = np.array([s.omega for s in states])
    assert v.max() <= 0.5 + 1e-9 and np.abs(w).max() <= 0.8 + 1e-9
    end = states[-1]
    assert np.hypot(end.x - 1.0, end.y - 1.0) < 0.12
    assert end.yaw == pytest.approx(np.pi / 2, abs=0.2)
    # while turning hard it does not drive
    assert np.all(v[np.abs(w) > 0.75] < 0.05)


def test_reverse_drives_back():
    traj = Trajectory(PathSpec(((0.0, 0.0), (2.0, 0.0)), speed=0.6, at_end="reverse"), 16.0)
    xs = [traj.state(t).x for t in np.arange(0, 16, 0.5)]
    assert max(xs) > 1.85 and xs[-1] < 1.0
    assert traj.distance_m > 3.0
