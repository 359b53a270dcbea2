"""LiDAR-vs-stereo comparison in the floor plane, with hand-placed obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.pipeline.compare import ViewCone, compare_frame, lidar_clusters
from stereoviz.types import Cylinder, GroundTruthObject, ObjectEstimate


def _cyl(x: float, y: float, r: float = 0.1) -> Cylinder:
    return Cylinder(center=np.array([x, y, 0.0]), radius=r, height=0.3, label="bottle")


def _ring(x: float, y: float, r: float, n: int = 12) -> np.ndarray:
    a = np.linspace(-math.pi / 2, math.pi / 2, n)  # the side facing the sensor at the origin
    return np.stack([x - r * np.cos(a), y + r * np.sin(a)], axis=1)


def test_view_cone_contains() -> None:
    cone = ViewCone(origin=np.array([1.0, 0.0]), yaw=0.0, half_fov=math.radians(35), max_range=5)
    pts = np.array([[3.0, 0.0], [3.0, 2.0], [0.0, 0.0], [7.0, 0.0], [3.0, 1.3]])
    # (3,2): bearing 45° > 35°; (0,0) behind; (7,0) beyond range; (3,1.3): 33°.
    assert cone.contains(pts).tolist() == [True, False, False, False, True]


def test_lidar_clusters_keep_compact_drop_walls() -> None:
    wall = np.stack([np.full(60, 4.0), np.linspace(-3, 3, 60)], axis=1)
    obj = _ring(2.0, 0.5, 0.1)
    centres, labels = lidar_clusters(np.vstack([wall, obj]))
    assert centres.shape == (1, 2)
    assert np.allclose(centres[0], obj.mean(axis=0))
    assert (labels[:60] == -1).all() and (labels[60:] == 0).all()


def test_both_stereo_only_lidar_only() -> None:
    seen_by_both = _cyl(2.0, 0.0)
    glass = _cyl(3.0, 1.0)  # no LiDAR points near it
    lidar = np.vstack([_ring(2.0, 0.0, 0.1), _ring(2.5, -1.0, 0.08)])  # second: LiDAR-only box
    cmp = compare_frame([seen_by_both, glass], lidar)
    assert cmp.both == [0]
    assert cmp.stereo_only == [1]
    assert cmp.lidar_only.shape == (1, 2)
    assert np.allclose(cmp.lidar_only[0], _ring(2.5, -1.0, 0.08).mean(axis=0))
    assert cmp.counts == {"both": 1, "stereo_only": 1, "lidar_only": 1}


def test_lidar_only_outside_view_is_not_counted() -> None:
    lidar = _ring(-2.0, 0.0, 0.1)  # behind the camera
    cone = ViewCone(origin=np.zeros(2), yaw=0.0, half_fov=math.radians(35), max_range=6)
    assert len(compare_frame([], lidar, view=cone).lidar_only) == 0
    assert len(compare_frame([], lidar).lidar_only) == 1


def test_ground_truth_checks_and_errors() -> None:
    est = ObjectEstimate(
        class_name="glass_pane", score=0.9, disparity_px=30.0, depth_m=3.1, width_m=0.7,
        height_m=1.25, left_box=(0, 0, 1, 1), right_box=None,
        position_camera=np.zeros(3), position_odom=np.array([3.05, 0.0, 0.6]),
    )  # fmt: skip
    cyl = _cyl(3.05, 0.0, 0.35)
    truth = GroundTruthObject(
        object_id=7, class_name="glass_pane", frame_id="odom", position=np.array([3.0, 0.0, 0.6]),
        orientation=np.array([0, 0, 0, 1.0]), size=np.array([0.01, 0.8, 1.2]), lidar_visible=False,
    )  # fmt: skip
    # Camera at the origin looking along +x: optical z = world x.
    camera_from_fixed = np.array(
        [[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]], dtype=float
    )
    cmp = compare_frame(
        [cyl], np.zeros((0, 2)), estimates=[est], ground_truth=[truth],
        camera_from_fixed=camera_from_fixed,
    )  # fmt: skip
    (check,) = cmp.objects
    assert check.stereo_hit and not check.lidar_hit and not check.lidar_visible
    assert check.true_depth_m == pytest.approx(3.0)
    assert check.depth_error_m == pytest.approx(0.1)
    assert check.width_error_m == pytest.approx(-0.1)
    assert check.height_error_m == pytest.approx(0.05)
    assert check.position_error_m == pytest.approx(0.05)
    assert cmp.counts["gt_lidar_invisible_stereo_hits"] == 1


def test_missed_object_is_a_miss() -> None:
    truth = GroundTruthObject(
        object_id=1, class_name="bottle", frame_id="odom", position=np.array([2.0, 0.0, 0.15]),
        orientation=np.array([0, 0, 0, 1.0]), size=np.array([0.07, 0.07, 0.3]),
    )  # fmt: skip
    cmp = compare_frame([_cyl(5.0, 3.0)], _ring(2.0, 0.0, 0.035), ground_truth=[truth])
    (check,) = cmp.objects
    assert not check.stereo_hit and check.lidar_hit
    assert math.isnan(check.depth_error_m)
