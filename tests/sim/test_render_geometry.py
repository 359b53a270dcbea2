"""A known object at a known place appears where the pinhole model says, in both images."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.sim.render import render_view
from stereoviz.sim.rig import CalibrationError, RigConfig
from stereoviz.sim.robot import RobotState
from stereoviz.sim.scene import build_scene

# A tall box ("box" class, size = length x, width y, height z) whose front face is the plane
# x = 3.0 m, spanning y in [-0.2, 0.4] and z in [0, 1.2]; the robot sits at the origin facing +x,
# so the left camera (x = 0.1, y = +0.1, z = 0.55) sees the face at Z = 2.9 m, centred.
FACE_X, Y0, Y1, Z_TOP = 3.0, -0.2, 0.4, 1.2
BOX = {"class": "box", "position": [3.1, 0.1], "size": [0.2, 0.6, 1.2]}


@pytest.fixture(scope="module")
def box_scene(world_factory):
    """Geometry only (no textures): what id/depth renders need."""
    return build_scene(world_factory([BOX]), textures=False)


def _project(rig: RigConfig, side: str, point_world: np.ndarray) -> tuple[float, float, float]:
    """Pixel-centre (u, v) and depth Z of a world point in the TRUE camera ``side``."""
    pose = RobotState(0, 0, 0, 0, 0).matrix() @ rig.optical_pose(side, true=True)
    p = np.linalg.inv(pose) @ np.append(point_world, 1.0)
    cam = rig.true_camera(side)
    return cam.fx * p[0] / p[2] + cam.cx, cam.fy * p[1] / p[2] + cam.cy, p[2]


def _render(scene, rig: RigConfig, side: str):
    pose = RobotState(0, 0, 0, 0, 0).matrix() @ rig.optical_pose(side, true=True)
    return render_view(scene, rig.true_camera(side), pose, shade=False)


def test_face_lands_where_the_pinhole_model_says(box_scene, exact_rig):
    sc = box_scene
    res = _render(sc, exact_rig, "left")
    mask = res.ids == 1
    cols = np.flatnonzero(mask.any(axis=0))
    rows = np.flatnonzero(mask.any(axis=1))
    # edges by hand: u = fx X / Z + cx with X = -(y - 0.1), Z = 2.9
    u_left = 460.0 * -0.3 / 2.9 + 319.5  # 271.914
    u_right = 460.0 * 0.3 / 2.9 + 319.5  # 367.086
    v_top = 239.5 - 460.0 * 0.65 / 2.9  # 136.40
    v_bottom = 239.5 + 460.0 * 0.55 / 2.9  # 326.74
    # pixel centres inside the face: the first/last ones are the ceil/floor of the edges
    assert (cols[0], cols[-1]) == (int(np.ceil(u_left)), int(np.floor(u_right)))
    assert (rows[0], rows[-1]) == (int(np.ceil(v_top)), int(np.floor(v_bottom)))
    # the depth buffer holds optical-frame Z, exactly
    assert res.depth[239, 319] == pytest.approx(2.9, abs=1e-5)
    assert res.depth[200, 300] == pytest.approx(2.9, abs=1e-5)


def _columns(rig: RigConfig, side: str) -> tuple[int, int]:
    """First and last pixel column whose centre sees the face (vertical edges stay vertical
    under a yaw, so one row decides)."""
    ua, _, _ = _project(rig, side, np.array([FACE_X, Y1, 0.6]))
    ub, _, _ = _project(rig, side, np.array([FACE_X, Y0, 0.6]))
    return int(np.ceil(min(ua, ub))), int(np.floor(max(ua, ub)))


def test_disparity_is_f_b_over_z(box_scene, exact_rig):
    sc = box_scene
    first = {}
    for side in ("left", "right"):
        cols = np.flatnonzero((_render(sc, exact_rig, side).ids == 1).any(axis=0))
        assert (cols[0], cols[-1]) == _columns(exact_rig, side)
        first[side] = cols
    # both edges shift by f·B/Z = 31.72 px (to the pixel)
    d = 460 * 0.2 / 2.9
    assert abs(first["left"][0] - first["right"][0] - d) <= 1.0
    assert abs(first["left"][-1] - first["right"][-1] - d) <= 1.0


def test_calibration_error_moves_only_the_right_image(box_scene):
    err = CalibrationError(
        true_baseline_m=0.206,
        recorded_baseline_m=0.2,
        yaw_rad=float(np.radians(0.1)),
        principal_point_offset_px=(1.0, 0.0),
    )
    rig = RigConfig(calibration=err)
    sc = box_scene
    for side in ("left", "right"):
        cols = np.flatnonzero((_render(sc, rig, side).ids == 1).any(axis=0))
        assert (cols[0], cols[-1]) == _columns(rig, side)
    # by hand: f·B_true/Z, less 1 px of principal point and f·tan(0.1°) of toe-in
    centre = np.array([FACE_X, (Y0 + Y1) / 2, Z_TOP / 2])
    u_l, _, _ = _project(rig, "left", centre)
    u_r, _, _ = _project(rig, "right", centre)
    assert u_l - u_r == pytest.approx(
        460 * 0.206 / 2.9 - 1.0 - 460 * np.tan(np.radians(0.1)), abs=0.05
    )
    # the left camera is the reference: it is rendered exactly as recorded
    assert _columns(rig, "left") == _columns(RigConfig(calibration=CalibrationError.none()), "left")
    # what is recorded is still the nominal rig
    _, right_info = rig.camera_infos(0)
    assert right_info.baseline_m == pytest.approx(0.2)
    assert right_info.cx == 319.5


def test_shaded_render_is_lit_and_textured(world_factory, exact_rig):
    sc = build_scene(world_factory([BOX]))
    pose = RobotState(0, 0, 0, 0, 0).matrix() @ exact_rig.optical_pose("left", true=True)
    res = render_view(sc, exact_rig.camera, pose)
    assert res.rgb.shape == (480, 640, 3) and res.rgb.dtype == np.float32
    face = res.rgb[res.ids == 1]
    floor = res.rgb[400:, :][res.ids[400:, :] == 0]
    # textured: neighbouring floor pixels differ (stereo needs texture to match)
    assert floor.std() > 0.005
    # lit: ambient 0.5 plus a light, never black, never blown out for mid-grey materials
    assert 0.15 < face.mean() < 1.0
