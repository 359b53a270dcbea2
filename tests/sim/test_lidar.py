"""The LiDAR sees solids at the right range and passes through glass, volumes and low objects."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.sim.lidar import simulate_scan
from stereoviz.sim.rig import LidarConfig
from stereoviz.sim.robot import RobotState
from stereoviz.sim.scene import build_scene

# Room 30 x 20 m centred on the robot: walls' inner faces at x = ±14.94, y = ±9.94 (0.12 m thick).
OBJECTS = [
    {"class": "box", "position": [3.1, 0.0], "size": [0.2, 0.6, 1.0]},  # 1: face at x = 3.0
    {"class": "glass_pane", "position": [2.0, 0.0], "yaw": 1.5708, "size": [1.0, 0.01, 1.2]},
    {"class": "smoke", "position": [1.2, 0.0], "size": [0.6, 1.5]},  # 3
    {"class": "box", "position": [0.0, 3.0], "size": [0.4, 0.4, 0.1]},  # 4: below the plane
    {"class": "bottle", "position": [0.0, -2.0], "size": [0.08, 0.3]},  # 5: plastic, tall
    {"class": "bottle", "position": [-2.0, 0.0], "size": [0.08, 0.3], "material": "glass"},
]


@pytest.fixture(scope="module")
def scene(world_factory):
    return build_scene(world_factory(OBJECTS, room=(30.0, 20.0)), textures=False)


def _beam(scan, angle: float) -> int:
    a = scan.angle_min + np.arange(len(scan.ranges)) * scan.angle_increment
    return int(np.argmin(np.abs(np.angle(np.exp(1j * (a - angle))))))


def test_scan_layout_follows_the_rig():
    cfg = LidarConfig()
    assert cfg.n_rays == 720
    assert cfg.angle_increment == pytest.approx(np.radians(0.5))
    assert cfg.angle_max == pytest.approx(np.pi - np.radians(0.5))


def test_solid_seen_at_its_range_through_glass_and_smoke(scene):
    laser = RobotState(0, 0, 0, 0, 0).matrix()
    laser[2, 3] = 0.25
    scan = simulate_scan(scene, laser, LidarConfig(), 123, None)
    assert scan.stamp_ns == 123 and scan.frame_id == "laser"
    assert len(scan.ranges) == 720 and scan.ranges.dtype == np.float32
    # straight ahead: smoke (x = 1.2) and a glass pane (x = 2.0) are passed, the box face is hit
    assert scan.ranges[_beam(scan, 0.0)] == pytest.approx(3.0, abs=1e-5)
    # left: the 0.1 m box is under the 0.25 m plane; the wall behind it is hit
    assert scan.ranges[_beam(scan, np.pi / 2)] == pytest.approx(9.94, abs=1e-4)
    # right: a 0.3 m plastic bottle crosses the plane at its neck (radius 0.3 × 0.04 m)
    assert scan.ranges[_beam(scan, -np.pi / 2)] == pytest.approx(2.0 - 0.012, abs=1e-4)
    # behind: the glass bottle is passed; the wall at 14.94 m is beyond range_max 12 → +inf
    assert scan.ranges[_beam(scan, np.pi)] == np.inf
    assert scan.intensities[_beam(scan, np.pi)] == 0.0
    assert scan.intensities[_beam(scan, 0.0)] > 0.0


def test_ground_truth_says_who_the_lidar_sees(scene):
    visible = {g.object_id: g.lidar_visible for g in scene.ground_truth()}
    assert visible == {1: True, 2: False, 3: False, 4: False, 5: True, 6: False}


def test_range_noise_has_the_configured_sigma(scene):
    laser = np.eye(4)
    laser[2, 3] = 0.25
    clean = simulate_scan(scene, laser, LidarConfig(), 0, None).ranges
    noisy = simulate_scan(
        scene, laser, LidarConfig(noise_sigma_m=0.01), 0, np.random.default_rng(7)
    ).ranges
    ok = np.isfinite(clean) & np.isfinite(noisy)
    resid = noisy[ok] - clean[ok]
    assert ok.sum() > 250  # the beams that reach the side walls within 12 m
    assert abs(resid.mean()) < 0.002
    assert resid.std() == pytest.approx(0.01, rel=0.1)
