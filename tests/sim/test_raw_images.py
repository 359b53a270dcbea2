"""Raw (unrectified) stereo images and the 3-D LiDAR of the simulator.

Raw images: the lens model and its calibration (``cv2.stereoRectify`` conventions), rows that
align after rectification (ground-truth 3-D points projected through the true raw cameras, and
image features of a rendered pair), a rectified raw render that *is* the pinhole view, ground
truth boxes in raw pixels. 3-D LiDAR: beam layout, the low box a 2-D scan misses, no returns from
glass or smoke, and a recording with both options read back by our reader.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stereoviz.errors import ConfigError
from stereoviz.pipeline.rectify import (
    check_stereo_calibration,
    needs_rectification,
    rectify_pair,
)
from stereoviz.sim.groundtruth import object_boxes
from stereoviz.sim.imaging import SensorModel, expose
from stereoviz.sim.lens import LEFT_LENS, Lens, RawCamera, RawStereoConfig
from stereoviz.sim.lidar import cloud_directions, simulate_cloud, simulate_scan
from stereoviz.sim.render import render_view
from stereoviz.sim.rig import (
    CalibrationError,
    Lidar3DConfig,
    LidarConfig,
    PinholeCamera,
    RigConfig,
)
from stereoviz.sim.robot import RobotState
from stereoviz.sim.scene import build_scene
from stereoviz.types import ImageFrame, StereoPair

EXACT = CalibrationError.none(0.2)
# A 320 x 240 camera (fx 230) keeps the renders fast; the lenses scale with it.
CAM_320 = PinholeCamera(width=320, height=240, fx=230.0, fy=230.0, cx=159.5, cy=119.5)
CONVERGED = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)

OBJECTS = [
    {"class": "box", "position": [2.5, 0.3], "size": [0.5, 0.4, 0.5]},
    {"class": "bottle", "position": [2.0, -0.4], "size": [0.08, 0.3]},
    {"class": "book", "position": [3.0, -0.9]},
    # near the left edge of the view, where the lens bends most
    {"class": "box", "position": [1.8, 0.9], "size": [0.3, 0.3, 0.3]},
]


def raw_rig(calibration: CalibrationError = EXACT, camera: PinholeCamera = CAM_320) -> RigConfig:
    return RigConfig(camera=camera, calibration=calibration, raw=RawStereoConfig())


@pytest.fixture(scope="module")
def scene(world_factory):
    world = world_factory(OBJECTS, room=(8.0, 6.0), waypoints=((0.0, 0.0), (2.0, 0.0)))
    return build_scene(world)


def _rgb(scene, camera, pose) -> np.ndarray:
    res = render_view(scene, camera, pose, shadows=False)
    return expose(res.rgb, None, SensorModel(blur_sigma_px=0.0))


def _pair(scene, rig: RigConfig) -> StereoPair:
    """The rig's raw pair at the world origin (base_link = world), with its CameraInfo."""
    left_info, right_info = rig.camera_infos(0)
    imgs = []
    for side in ("left", "right"):
        rgb = _rgb(scene, rig.true_camera(side), rig.optical_pose(side, true=True))
        imgs.append(ImageFrame(0, f"camera_{side}_optical", "rgb8", rgb))
    return StereoPair(0, imgs[0], imgs[1], left_info, right_info)


# --------------------------------------------------------------------------------------------
# Lens and calibration
# --------------------------------------------------------------------------------------------


def test_lens_scales_with_the_image_keeping_pixel_centres():
    half = LEFT_LENS.scaled(0.5)
    assert (half.fx, half.fy) == pytest.approx((245.8, 245.5))
    # pixel-centre convention: the edge of pixel 0 (−0.5) stays the image edge
    assert (half.cx, half.cy) == pytest.approx(((322.8 + 0.5) / 2 - 0.5, (237.4 + 0.5) / 2 - 0.5))
    assert half.distortion == LEFT_LENS.distortion


def test_raw_camera_rays_reproject_onto_their_pixels():
    cam = RawCamera.from_lens(LEFT_LENS.scaled(0.25), 160, 120)
    grid = cam.normalised().astype(np.float64)
    rays = np.concatenate([grid.reshape(-1, 2), np.ones((grid.size // 2, 1))], axis=1)
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    uv = cam.project(rays)
    # float32 storage of the grid limits this, not the undistortion (converged to 1e-15)
    assert np.abs(uv - np.stack([u.ravel(), v.ravel()], axis=1)).max() < 2e-4
    # barrel distortion: the corner pixel sees about 25 % further out than a pinhole would
    pin = np.array([(0 - cam.cx) / cam.fx, (0 - cam.cy) / cam.fy])
    assert np.linalg.norm(grid[0, 0]) / np.linalg.norm(pin) > 1.2


def test_a_lens_without_distortion_is_a_pinhole():
    cam = RawCamera(64, 48, 50.0, 50.0, 31.5, 23.5, (0.0, 0.0, 0.0, 0.0, 0.0))
    grid = cam.normalised()
    assert np.allclose(grid[0, :, 0], (np.arange(64) - 31.5) / 50.0, atol=1e-7)
    assert np.allclose(grid[:, 0, 1], (np.arange(48) - 23.5) / 50.0, atol=1e-7)


def test_pixel_rect_holds_exactly_the_pixels_whose_rays_are_inside():
    cam = RawCamera.from_lens(LEFT_LENS.scaled(0.25), 160, 120)
    g = cam.normalised()
    box = (-0.3, 0.1, -0.2, 0.25)
    y0, y1, x0, x1 = cam.pixel_rect(*box)
    inside = (g[..., 0] >= box[0]) & (g[..., 0] <= box[1]) & (g[..., 1] >= box[2])
    inside &= g[..., 1] <= box[3]
    rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
    assert (y0, y1, x0, x1) == (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1)
    assert cam.pixel_rect(5.0, 6.0, 5.0, 6.0) is None  # far outside the field of view


def test_stereo_calibration_follows_camera_calibration_conventions():
    rig = RigConfig(raw=RawStereoConfig(), calibration=EXACT)
    cal = rig.stereo_calibration()
    # rectified onto the rig's design camera: fx 460, right P[0,3] = −fx·B
    assert cal.P1[0, 0] == pytest.approx(460.0, abs=1e-9)
    assert cal.P2[0, 3] == pytest.approx(-460.0 * 0.2, abs=1e-9)
    assert np.allclose(cal.P1[:, :3], cal.P2[:, :3])
    assert 0.0 < cal.alpha < 0.05  # hardly any black border
    for r in (cal.R1, cal.R2):
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-12) and np.linalg.det(r) > 0
    # X_rect = R1 X_left = R2 X_right, so R2ᵀ R1 is the rotation between the raw cameras
    rel, _ = cv2.Rodrigues(np.asarray(RawStereoConfig().rotation_rad))
    assert np.allclose(cal.R2.T @ cal.R1, rel, atol=1e-12)
    assert RawStereoConfig().rotation_deg == pytest.approx(0.373, abs=1e-3)


def test_camera_info_is_a_raw_calibration():
    rig = RigConfig(raw=RawStereoConfig())  # with the default calibration error
    left, right = rig.camera_infos(123)
    assert left.stamp_ns == right.stamp_ns == 123
    assert (left.distortion_model, right.distortion_model) == ("plumb_bob", "plumb_bob")
    assert np.array_equal(left.D, RawStereoConfig().left.D)
    assert np.array_equal(right.K, RawStereoConfig().right.K)
    assert needs_rectification(left) and needs_rectification(right)
    # the recorded baseline (0.200 m), not the true one (0.206 m)
    assert -right.P[0, 3] / right.P[0, 0] == pytest.approx(0.2, abs=1e-12)
    check_stereo_calibration(left, right, rectified=False)  # usable: no error
    meta = rig.as_metadata()
    assert meta["raw_left_lens"].endswith("plumb_bob=-0.281,0.0712,0.00031,-0.00024,-0.0087")


def test_raw_config_errors():
    with pytest.raises(ConfigError, match=r"rotation under 5° between the cameras.*found 5.73"):
        RawStereoConfig(rotation_rad=(0.1, 0.0, 0.0))
    with pytest.raises(ConfigError, match="baseline_direction: expected T mostly along −x"):
        RawStereoConfig(baseline_direction=(1.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"raw lens: expected finite fx.*5 plumb_bob"):
        Lens(400.0, 400.0, 320.0, 240.0, (0.1, 0.0, 0.0, 0.0))
    # a lens too narrow for the rectified camera: stereoRectify cannot reach fx 460
    narrow = Lens(900.0, 900.0, 319.5, 239.5, (-0.1, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"rectified fx of 460 px needs stereoRectify alpha"):
        RigConfig(raw=RawStereoConfig(left=narrow, right=narrow))


# --------------------------------------------------------------------------------------------
# Rows after rectification: ground-truth points and image features
# --------------------------------------------------------------------------------------------


def _rectify_points(uv: np.ndarray, info, new_k: np.ndarray) -> np.ndarray:
    """Raw pixels → rectified pixels through a CameraInfo, as the remap tables do."""
    out = cv2.undistortPoints(uv.reshape(-1, 1, 2), info.K, info.D, None, info.R, new_k, CONVERGED)
    return out.reshape(-1, 2)


def _gt_points(rig: RigConfig, n: int = 400):
    """Known 3-D points 1–10 m ahead (base_link) and their raw pixels in both true cameras,
    kept where both cameras see them."""
    rng = np.random.default_rng(7)
    depth = rng.uniform(1.0, 10.0, n)
    lateral, up = rng.uniform(-0.6, 0.6, n), rng.uniform(-0.4, 0.4, n)
    pts = np.stack([depth, lateral * depth, 0.55 + up * depth], axis=1)
    uv = {}
    for side in ("left", "right"):
        pose = rig.optical_pose(side, true=True)
        uv[side] = rig.true_camera(side).project((pts - pose[:3, 3]) @ pose[:3, :3])
    w, h = rig.camera.width, rig.camera.height
    ok = np.ones(n, dtype=bool)
    for p in uv.values():
        ok &= (p[:, 0] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= h - 1)
    return pts[ok], uv["left"][ok], uv["right"][ok]


@pytest.mark.parametrize(
    ("calibration", "row_tol"),
    [(EXACT, 1e-6), (CalibrationError(), 0.5)],
    ids=["exact-calibration", "calibration-error"],
)
def test_known_points_share_a_row_after_rectification(calibration, row_tol):
    rig = raw_rig(calibration, camera=PinholeCamera())
    pts, uv_l, uv_r = _gt_points(rig)
    assert len(pts) > 150
    left, right = rig.camera_infos(0)
    new_k = left.P[:, :3]  # both onto the left's rectified intrinsics, as stereoviz does
    rl, rr = _rectify_points(uv_l, left, new_k), _rectify_points(uv_r, right, new_k)
    assert np.abs(rl[:, 1] - rr[:, 1]).max() < row_tol
    # before rectification the rows disagree by pixels: the test can fail
    assert np.abs(uv_l[:, 1] - uv_r[:, 1]).max() > 3.0
    if calibration.is_exact:
        # and the disparity is exactly fx·B/Z in the rectified (= nominal optical) frame
        z = pts[:, 0] - rig.camera_position[0]
        assert np.allclose(rl[:, 0] - rr[:, 0], 460.0 * 0.2 / z, rtol=1e-9)


def _subpixel_peak(scores: np.ndarray) -> tuple[float, float]:
    """(dy, dx) of a score map's maximum with a parabola fit in each direction."""
    iy, ix = np.unravel_index(int(np.argmax(scores)), scores.shape)
    off = []
    for axis, i in ((0, iy), (1, ix)):
        line = scores[:, ix] if axis == 0 else scores[iy, :]
        if 0 < i < len(line) - 1:
            a, b, c = line[i - 1], line[i], line[i + 1]
            off.append(i + 0.5 * (a - c) / (a - 2 * b + c))
        else:
            off.append(float(i))
    return off[0], off[1]


def test_image_features_share_a_row_after_rectification(scene):
    """Corners of the rectified left image (full 640 × 480), found again in the rectified right
    one by sub-pixel template matching around where the true depth puts them: same row within
    0.5 px. Corners whose window spans two objects (an occlusion edge: the two cameras see
    different backgrounds there) are left out."""
    rig = raw_rig(EXACT, camera=PinholeCamera())
    rect = rectify_pair(_pair(scene, rig))
    left, right = (
        cv2.cvtColor(x, cv2.COLOR_RGB2GRAY).astype(np.float32)
        for x in (rect.left.data, rect.right.data)
    )
    # true depth and object per rectified-left pixel: the pinhole camera of P1, nominal pose
    p = rect.left_info.P
    pin = PinholeCamera(640, 480, p[0, 0], p[1, 1], p[0, 2], p[1, 2])
    truth = render_view(scene, pin, rig.optical_pose("left", true=False), shade=False)
    corners = cv2.goodFeaturesToTrack(left.astype(np.uint8), 200, 0.01, 6, blockSize=5)
    fb = p[0, 0] * 0.2
    half, search = 9, 4
    m = half + search
    dys = []
    for x, y in corners.reshape(-1, 2):
        xi, yi = int(round(x)), int(round(y))
        z = truth.depth[yi, xi]
        if not np.isfinite(z) or not m <= yi < 480 - m or not half <= xi < 640 - half:
            continue
        xr = int(round(x - fb / z))
        ids = truth.ids[yi - half : yi + half + 1, xi - half : xi + half + 1]
        if not m <= xr < 640 - m or np.any(ids != ids[half, half]):
            continue
        tpl = left[yi - half : yi + half + 1, xi - half : xi + half + 1]
        win = right[yi - m : yi + m + 1, xr - m : xr + m + 1]
        scores = cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED)
        if tpl.std() < 4.0 or scores.max() < 0.9:
            continue
        dy, _ = _subpixel_peak(scores)
        dys.append(dy - search)
    dys = np.abs(np.array(dys))
    assert len(dys) >= 20
    assert np.median(dys) < 0.15 and dys.max() < 0.5


def test_rectified_raw_render_is_the_pinhole_view(scene):
    """Rectifying the raw render with the recorded CameraInfo gives what an ideal pinhole camera
    with the rectified intrinsics sees from the nominal pose: the render is exactly distorted."""
    rig = raw_rig(EXACT)
    pair = _pair(scene, rig)
    rect = rectify_pair(pair)
    p = rect.left_info.P
    pin = PinholeCamera(320, 240, p[0, 0], p[1, 1], p[0, 2], p[1, 2])
    inner = (slice(16, -16), slice(16, -16))
    for side, got, raw in (
        ("left", rect.left.data, pair.left.data),
        ("right", rect.right.data, pair.right.data),
    ):
        ideal = _rgb(scene, pin, rig.optical_pose(side, true=False))
        a, b, r = (
            cv2.cvtColor(x, cv2.COLOR_RGB2GRAY).astype(np.float32)[inner] for x in (got, ideal, raw)
        )
        (dx, dy), _ = cv2.phaseCorrelate(b, a)
        assert abs(dx) < 0.15 and abs(dy) < 0.15, side
        err, err_raw = np.abs(a - b).mean(), np.abs(r - b).mean()
        assert err < 1.5 and err_raw > 3 * err, side


def test_ground_truth_boxes_are_in_raw_pixels(scene):
    rig = raw_rig(EXACT)
    cam, pose = rig.true_camera("left"), rig.optical_pose("left", true=True)
    res = render_view(scene, cam, pose, shade=False)
    boxes = {b.object_id: b for b in object_boxes(scene, res, cam, pose)}
    obj = scene.object(4)  # the box near the image's left edge, unoccluded
    b = boxes[4]
    assert b.occlusion < 0.02
    uv = cam.project((obj.vertices.astype(np.float64) - pose[:3, 3]) @ pose[:3, :3])
    expect = (
        uv[:, 0].min() + 0.5,
        uv[:, 1].min() + 0.5,
        uv[:, 0].max() + 0.5,
        uv[:, 1].max() + 0.5,
    )
    assert np.allclose(b.box, expect, atol=1.5)
    # where a pinhole camera would have put it: many pixels off
    pc = (obj.vertices.astype(np.float64) - pose[:3, 3]) @ pose[:3, :3]
    u_pin = cam.fx * pc[:, 0] / pc[:, 2] + cam.cx
    assert abs(u_pin.min() + 0.5 - b.box[0]) > 4.0


# --------------------------------------------------------------------------------------------
# The 3-D LiDAR
# --------------------------------------------------------------------------------------------

LIDAR_OBJECTS = [
    {"class": "box", "position": [2.0, 0.0], "size": [0.4, 0.6, 0.15]},  # 1: below 0.25 m
    {"class": "glass_pane", "position": [0.0, 2.0], "size": [1.0, 0.01, 1.2]},  # 2
    {"class": "smoke", "position": [-2.0, 0.0], "size": [0.6, 1.5]},  # 3
    {"class": "box", "position": [0.0, -3.0], "size": [0.4, 0.4, 0.6]},  # 4: tall
]


@pytest.fixture(scope="module")
def lidar_scene(world_factory):
    world = world_factory(LIDAR_OBJECTS, room=(16.0, 12.0))
    band = RigConfig(lidar3d=Lidar3DConfig()).lidar_band
    return build_scene(world, textures=False, lidar_band=band)


def test_beam_layout_is_a_16_beam_spinning_lidar():
    cfg = Lidar3DConfig()
    assert np.allclose(np.degrees(cfg.elevations()), np.arange(-15.0, 15.1, 2.0))
    assert cfg.azimuths()[1] - cfg.azimuths()[0] == pytest.approx(2 * np.pi / 1024)
    d = cloud_directions(Lidar3DConfig(beams=4, columns=16))
    assert d.shape == (64, 3) and np.allclose(np.linalg.norm(d, axis=1), 1.0)
    # firing order: the beams of column 0 (azimuth −π), lowest first, then column 1
    assert np.allclose(np.degrees(np.arcsin(d[:4, 2])), [-15.0, -5.0, 5.0, 15.0])
    assert np.allclose(d[:4, 0] / np.cos(np.arcsin(d[:4, 2])), -1.0)


def test_lidar3d_config_errors():
    with pytest.raises(ConfigError, match="3-D LiDAR beams: expected 2…128; found 0"):
        Lidar3DConfig(beams=0)
    with pytest.raises(ConfigError, match="3-D LiDAR columns: expected 16…4096; found 8"):
        Lidar3DConfig(columns=8)
    with pytest.raises(ConfigError, match=r"vertical_fov_deg: expected -90 < low < high < 90"):
        Lidar3DConfig(vertical_fov_deg=(10.0, -10.0))


def _cloud(scene, cfg=None, rng=None):
    cfg = cfg or Lidar3DConfig(quantum_m=0.0)
    pose = RobotState(0.0, 0.0, 0.0, 0.0, 0.0).matrix() @ cfg.pose()
    return simulate_cloud(scene, pose, cfg, 42, rng), pose


def test_cloud_sees_the_low_box_the_2d_scan_misses(lidar_scene):
    cloud, pose = _cloud(lidar_scene)
    assert cloud.frame_id == "velodyne" and cloud.stamp_ns == 42
    world = cloud.xyz.astype(np.float64) + pose[:3, 3]
    on_box = (np.abs(world[:, 0] - 2.0) < 0.21) & (np.abs(world[:, 1]) < 0.31)
    on_box &= (world[:, 2] > 0.02) & (world[:, 2] < 0.16)
    assert on_box.sum() >= 10
    # the box's front face is at x = 1.8: every return there is on it
    assert np.all(world[on_box, 0] >= 1.8 - 1e-3)
    # the 2-D scan at 0.25 m passes over it: the beam straight ahead hits the far wall
    scan = simulate_scan(lidar_scene, np.eye(4) @ RigConfig().laser_pose(), LidarConfig(), 0, None)
    ahead = scan.ranges[np.argmin(np.abs(LidarConfig().angles()))]
    assert ahead > 7.0
    # ground truth agrees: a 3-D LiDAR (band above 5 cm) sees it, the 2-D plane does not
    assert lidar_scene.object(1).ground_truth.lidar_visible
    assert not build_scene(lidar_scene.world, textures=False).object(1).ground_truth.lidar_visible


def test_cloud_passes_through_glass_and_smoke(lidar_scene):
    cloud, pose = _cloud(lidar_scene)
    world = cloud.xyz.astype(np.float64) + pose[:3, 3]
    above_floor = world[:, 2] > 0.02  # beams through glass and smoke reach the floor beyond
    glass = (np.abs(world[:, 1] - 2.0) < 0.05) & (np.abs(world[:, 0]) < 0.5) & above_floor
    smoke = (np.hypot(world[:, 0] + 2.0, world[:, 1]) < 0.3) & above_floor
    assert not glass.any() and not smoke.any()
    # the beams went on: the wall behind the glass (y = 5.94) is hit in that direction
    behind = (np.abs(world[:, 0]) < 0.3) & (world[:, 1] > 5.5)
    assert behind.any()
    tall = (np.abs(world[:, 0]) < 0.21) & (np.abs(world[:, 1] + 3.0) < 0.21)
    assert tall.sum() >= 10  # the tall box is a solid for the LiDAR


def test_cloud_points_lie_on_their_beams(lidar_scene):
    cfg = Lidar3DConfig(quantum_m=0.0)
    cloud, _ = _cloud(lidar_scene, cfg)
    r = np.linalg.norm(cloud.xyz, axis=1)
    el = np.degrees(np.arcsin(cloud.xyz[:, 2] / r))
    assert np.abs(el[:, None] - np.degrees(cfg.elevations())[None]).min(axis=1).max() < 1e-3
    assert r.min() >= cfg.range_min and r.max() <= cfg.range_max
    assert cloud.intensity.min() >= 0 and cloud.intensity.max() <= 255
    assert np.array_equal(cloud.intensity, np.round(cloud.intensity))
    # the room has a ceiling and walls all round: every ray returns
    assert len(r) == cfg.beams * cfg.columns


def test_cloud_noise_and_quantisation(lidar_scene):
    exact, _ = _cloud(lidar_scene)
    noisy, _ = _cloud(lidar_scene, Lidar3DConfig(), np.random.default_rng(0))
    assert exact.xyz.shape == noisy.xyz.shape
    dr = np.linalg.norm(noisy.xyz, axis=1) - np.linalg.norm(exact.xyz, axis=1)
    assert 0.012 < dr.std() < 0.018  # σ 1.5 cm (plus 2 mm steps)
    steps = noisy.xyz.astype(np.float64) * 512.0
    assert np.array_equal(steps, np.round(steps))  # on the 1/512 m grid


# --------------------------------------------------------------------------------------------
# A recording with both options
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def raw_recording(tmp_path_factory, world_factory):
    from stereoviz.sim.simulate import SimulationConfig, simulate_recording

    small = PinholeCamera(width=160, height=120, fx=115.0, fy=115.0, cx=79.5, cy=59.5)
    rig = RigConfig(
        camera=small, raw=RawStereoConfig(), lidar3d=Lidar3DConfig(columns=128, rate_hz=10.0)
    )
    world = world_factory(LIDAR_OBJECTS, room=(16.0, 12.0), waypoints=((-1.0, 0.0), (1.0, 0.0)))
    path = tmp_path_factory.mktemp("raw") / "raw.mcap"
    simulate_recording(world, path, SimulationConfig(duration_s=0.25, seed=4, rig=rig))
    return path, rig


def test_recording_has_raw_topics_and_a_point_cloud(raw_recording):
    from stereoviz.io.mcap_reader import Recording
    from stereoviz.sim.simulate import TOPICS

    path, rig = raw_recording
    with Recording(path) as rec:
        topics = {t.name: (t.schema_name, t.count) for t in rec.topics}
        assert topics[TOPICS["points"]] == ("sensor_msgs/msg/PointCloud2", 3)  # .037, .137, .237
        assert TOPICS["scan"] not in topics
        assert topics[TOPICS["left_image"]] == ("sensor_msgs/msg/CompressedImage", 3)
        tm = rec.topic_map
        assert (tm.lidar, tm.lidar_kind) == ("/velodyne_points", "pointcloud")
        edges = set(rec.tf_buffer().edges())
        assert ("base_link", "velodyne") in edges and ("base_link", "laser") not in edges
        raw = next(iter(rec.frames(rectify=False)))
        assert needs_rectification(raw.stereo.left_info)
        assert raw.stereo.left_info.distortion_model == "plumb_bob"
        rect = next(iter(rec.frames()))
        assert not needs_rectification(rect.stereo.left_info)
        assert rect.stereo.left.data.shape == (120, 160, 3)
        # the cloud of the first frame: x, y, z, intensity in the velodyne frame
        cloud = rect.lidar
        assert cloud.frame_id == "velodyne" and cloud.intensity is not None
        assert 0 < len(cloud.xyz) <= 16 * 128
        gt = rec.ground_truth()
        assert [g.lidar_visible for g in gt] == [True, False, False, True]
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}["stereoviz"]
    assert meta["lidar"].startswith("16-beam 3-D, 128 columns, -15…15°")
    assert meta["images"].startswith("raw (plumb_bob distortion")
    assert float(meta["raw_rectify_alpha"]) == pytest.approx(
        rig.stereo_calibration().alpha, abs=1e-6
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--lidar3d", "0"], "3-D LiDAR beams: expected 2…128; found 0"),
        (["--lidar3d", "16", "--lidar3d-columns", "4"], "3-D LiDAR columns: expected 16…4096"),
        (["--lidar3d", "16", "--lidar-rate", "500"], "rig lidar.rate_hz: expected 0.1…200 Hz"),
    ],
)
def test_command_option_errors(args, message, capsys, tmp_path):
    from stereoviz.cli import main

    out = str(tmp_path / "x.mcap")
    assert main(["simulate", "default", "-o", out, "--raw-images", *args]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_command_refuses_raw_options_for_datasets(capsys, tmp_path):
    from stereoviz.cli import main

    argv = ["simulate", "--dataset", "detector", "-o", str(tmp_path / "d"), "--lidar3d", "16"]
    assert main(argv) == 1
    assert "--raw-images and --lidar3d apply to recordings only" in capsys.readouterr().err
