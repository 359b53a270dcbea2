"""Pinhole back-projection and assembly of object estimates, on hand-computed numbers."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.pipeline.geometry import (
    backproject,
    box_centers,
    estimate_objects,
    floor_contact,
    floor_depth_factor,
    object_centers_camera,
    pinhole_size,
)
from stereoviz.pipeline.stereo import StereoRig
from stereoviz.pipeline.transforms import make_transform
from stereoviz.types import Detection

RIG = StereoRig(fx=500.0, fy=400.0, cx=320.0, cy=240.0, baseline_m=0.2, width=640, height=480)
# Camera 2 m ahead, 1 m left, 0.5 m up in odom, looking along odom +x (REP 103 optical axes).
T_ODOM_CAM = make_transform([2.0, 1.0, 0.5], np.array([-0.5, 0.5, -0.5, 0.5]))


def test_backproject_scalar_and_vector():
    # x = (420 - 320) * 5 / 500 = 1; y = (140 - 240) * 5 / 400 = -1.25.
    np.testing.assert_allclose(backproject(420, 140, 5.0, 500, 400, 320, 240), [1.0, -1.25, 5.0])
    pts = backproject(
        np.array([320.0, 370.0]), np.array([240.0, 340.0]), np.array([2.0, 4.0]), 500, 400, 320, 240
    )
    np.testing.assert_allclose(pts, [[0, 0, 2], [0.4, 1.0, 4]])


def test_box_centres_and_object_centres():
    boxes = np.array([[400, 200, 440, 280], [300, 220, 340, 260.0]])
    np.testing.assert_array_equal(box_centers(boxes), [[420, 240], [320, 240]])
    np.testing.assert_allclose(
        object_centers_camera(boxes, [5.0, 2.0], RIG), [[1, 0, 5], [0, 0, 2]]
    )


def test_pinhole_size():
    w, h = pinhole_size(np.array([5.0]), np.array([40.0]), np.array([80.0]), RIG)
    np.testing.assert_allclose(w, [0.4])  # 40 px * 5 m / 500 px
    np.testing.assert_allclose(h, [1.0])  # 80 px * 5 m / 400 px


def test_floor_contact():
    np.testing.assert_array_equal(floor_contact([7.0, 0.5, 0.9]), [7.0, 0.5, 0.0])
    np.testing.assert_array_equal(floor_contact(np.ones((2, 3)), floor_z=-0.1)[:, 2], [-0.1, -0.1])


def test_estimate_objects_places_centres_in_camera_and_odom():
    dets = [
        Detection(0, "person", 0.8, (400, 200, 440, 280)),
        Detection(1, "chair", 0.6, (300, 220, 340, 260)),
        Detection(0, "person", 0.7, (10, 10, 20, 20)),
    ]
    objs = estimate_objects(
        dets,
        [(390, 200, 430, 280), None, None],
        disparities=np.array([20.0, 50.0, 3.0]),
        depths=np.array([5.0, 2.0, np.nan]),
        widths_m=np.array([0.4, 0.16, 0.1]),
        heights_m=np.array([1.0, 0.1, 0.1]),
        rig=RIG,
        fixed_from_camera=T_ODOM_CAM,
        methods=["xgboost", "refined", "refined"],
    )
    assert [o.class_name for o in objs] == ["person", "chair"]  # the NaN depth is skipped
    a, b = objs
    assert (a.disparity_px, a.depth_m, a.width_m, a.height_m, a.method) == (
        20.0,
        5.0,
        0.4,
        1.0,
        "xgboost",
    )
    assert a.right_box == (390.0, 200.0, 430.0, 280.0) and b.right_box is None
    assert a.left_box == (400.0, 200.0, 440.0, 280.0) and a.score == 0.8
    np.testing.assert_allclose(a.position_camera, [1.0, 0.0, 5.0])
    # optical z → odom +x, optical x → odom -y, optical y → odom -z.
    np.testing.assert_allclose(a.position_odom, [7.0, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(b.position_odom, [4.0, 1.0, 0.5], atol=1e-12)
    assert b.method == "refined"


def test_estimate_objects_without_tf_and_input_checks():
    dets = [Detection(0, "person", 0.8, (400, 200, 440, 280))]
    (obj,) = estimate_objects(dets, [None], [20.0], [5.0], [0.4], [1.0], RIG, methods="analytic")
    assert obj.position_odom is None and obj.method == "analytic"
    assert estimate_objects([], [], [], [], [], [], RIG) == []
    with pytest.raises(ValueError, match=r"expected 1 values per input, got right_boxes 2"):
        estimate_objects(dets, [None, None], [20.0], [5.0], [0.4], [1.0], RIG)


def test_floor_depth_factor_level_camera():
    # Camera 0.5 m up, level, fy = 400: a bottom edge 40 rows below the centre row descends
    # 0.1 m per metre of depth and meets the floor at Z = 5 m.
    boxes = np.array(
        [
            [300, 200, 340, 280],  # foot at 5 m; front of a 6 m, 0.4 m wide estimate at 5.8 m
            [300, 400, 400, 480],  # 240 rows down: floor at 0.5 / 0.6 = 0.8333 m
            [300, 100, 340, 240],  # bottom edge on the horizon: no constraint
            [300, 100, 340, 200],  # above it
        ],
        dtype=float,
    )
    f = floor_depth_factor(boxes, [6.0, 3.0, 4.0, 4.0], [0.4, 1.0, 0.2, 0.2], RIG, T_ODOM_CAM)
    assert f[0] == pytest.approx(5.8 / 5.0)
    assert f[1] == pytest.approx(2.5 / (0.5 / 0.6))
    assert np.isnan(f[2:]).all()
    # The floor 0.25 m up halves the camera's height above it, and the floor's distance.
    f = floor_depth_factor(boxes[:1], [6.0], [0.4], RIG, T_ODOM_CAM, floor_z=0.25)
    assert f[0] == pytest.approx(5.8 / 2.5)
    # A camera under the floor constrains nothing.
    assert np.isnan(floor_depth_factor(boxes[:1], [6.0], [0.4], RIG, T_ODOM_CAM, floor_z=1.0))[0]


def test_floor_depth_factor_pitched_camera():
    # Pitched 45° down, 0.5 m up: the centre row meets the floor 0.5·√2 m along the optical
    # axis. Columns of the rotation: the optical x, y (down the image) and z axes in odom.
    c = s = np.sqrt(0.5)
    rot = np.array([[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]])
    t = make_transform([0.0, 0.0, 0.5], rot)
    f = floor_depth_factor(
        np.array([[300, 200, 340, 240.0]]), [2 * 0.5 * np.sqrt(2)], [0.0], RIG, t
    )
    assert f[0] == pytest.approx(2.0)
