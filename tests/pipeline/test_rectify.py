"""Rectification of raw stereo images (stereoviz.pipeline.rectify) and CameraInfo checks.

The raw pairs are made here: a scene of two fronto-parallel planes (a textured box at 2 m in
front of a background at 6 m) is defined in the RECTIFIED cameras, with known disparities;
each raw pixel is traced back to its rectified coordinates through the raw camera's K, D, R
(``cv2.undistortPoints`` iterated to convergence) and the scene is evaluated there. So the raw
images are exact, and the "rectified twin" (the scene evaluated on the rectified grid) is what
a perfect rectification must give.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.pipeline.rectify import (
    RectifyMaps,
    check_stereo_calibration,
    describe_distortion,
    needs_rectification,
    plan_rectification,
    rectified_info,
    rectify_image,
    rectify_pair,
)
from stereoviz.pipeline.stereo import StereoRig, refine_disparity, to_gray
from stereoviz.types import CameraInfo, ImageFrame, StereoPair

W, H = 320, 240
FX = 200.0
BASELINE = 0.12
PC = np.array([[FX, 0.0, 160.0], [0.0, FX, 120.0], [0.0, 0.0, 1.0]])
BOX = (130.0, 90.0, 190.0, 150.0)  # the object in the rectified left image, px
Z_OBJECT, Z_BACKGROUND = 2.0, 6.0
D_OBJECT, D_BACKGROUND = FX * BASELINE / Z_OBJECT, FX * BASELINE / Z_BACKGROUND  # 12, 4 px

_K_LEFT = np.array([[214.0, 0.0, 163.5], [0.0, 212.0, 117.0], [0.0, 0.0, 1.0]])
_K_RIGHT = np.array([[209.0, 0.0, 157.0], [0.0, 210.5, 124.2], [0.0, 0.0, 1.0]])
_R_LEFT = cv2.Rodrigues(np.array([0.012, -0.025, 0.006]))[0]
_R_RIGHT = cv2.Rodrigues(np.array([-0.010, -0.022, -0.004]))[0]
#: Per model: (left D, right D), of the size and magnitude real calibrations have.
DISTORTION = {
    "plumb_bob": (
        np.array([-0.28, 0.09, 0.0008, -0.0006, -0.012]),
        np.array([-0.26, 0.07, -0.0005, 0.0009, -0.008]),
    ),
    "rational_polynomial": (
        np.array([0.30, -0.05, 0.0006, -0.0004, 0.002, 0.58, 0.01, 0.003]),
        np.array([0.25, -0.04, -0.0003, 0.0005, 0.001, 0.52, 0.02, 0.002]),
    ),
    "equidistant": (
        np.array([-0.02, 0.01, -0.004, 0.001]),
        np.array([-0.015, 0.008, -0.003, 0.0005]),
    ),
}
MODELS = tuple(DISTORTION)
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)


def _P(tx: float, intrinsics: np.ndarray = PC) -> np.ndarray:
    P = np.zeros((3, 4))
    P[:, :3] = intrinsics
    P[0, 3] = tx
    return P


def _info(side: str, model: str, **changes: object) -> CameraInfo:
    """The raw camera's CameraInfo as camera_calibration writes it: raw K, D, the rectification
    R and the rectified P (right: P[0, 3] = -fx * B)."""
    K, R = (_K_LEFT, _R_LEFT) if side == "left" else (_K_RIGHT, _R_RIGHT)
    D = DISTORTION[model][0 if side == "left" else 1]
    fields: dict[str, object] = dict(
        stamp_ns=0,
        frame_id=f"cam_{side}_optical",
        width=W,
        height=H,
        distortion_model=model,
        D=D,
        K=K,
        R=R,
        P=_P(0.0 if side == "left" else -FX * BASELINE),
    )
    fields.update(changes)
    return CameraInfo(**fields)  # type: ignore[arg-type]


def _rect_info(side: str, **changes: object) -> CameraInfo:
    """A rectified camera's CameraInfo (image_proc form)."""
    P = _P(0.0 if side == "left" else -FX * BASELINE)
    fields: dict[str, object] = dict(
        stamp_ns=0,
        frame_id=f"cam_{side}_optical",
        width=W,
        height=H,
        distortion_model="plumb_bob",
        D=np.zeros(5),
        K=P[:, :3].copy(),
        R=np.eye(3),
        P=P,
    )
    fields.update(changes)
    return CameraInfo(**fields)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# Scenes, in rectified left-image coordinates
# --------------------------------------------------------------------------------------------


def _texture(u: np.ndarray, v: np.ndarray, seed: int) -> np.ndarray:
    """Smooth random texture: a sum of sinusoids with periods 7–40 px."""
    rng = np.random.default_rng(seed)
    out = np.full(np.shape(u), 128.0)
    for _ in range(24):
        f, a, ph = rng.uniform(1 / 40, 1 / 7), rng.uniform(0, np.pi), rng.uniform(0, 2 * np.pi)
        out += rng.uniform(5, 14) * np.sin(2 * np.pi * f * (np.cos(a) * u + np.sin(a) * v) + ph)
    return out


def _textured(u: np.ndarray, v: np.ndarray, side: str) -> np.ndarray:
    """Intensity seen at rectified pixel (u, v) of ``side``: the box (disparity 12 px) occludes
    the background (4 px). A right pixel sees the scene point at left column u + disparity."""
    x1, y1, x2, y2 = BOX
    u_obj = u + (D_OBJECT if side == "right" else 0.0)
    u_bg = u + (D_BACKGROUND if side == "right" else 0.0)
    on = (u_obj >= x1) & (u_obj < x2) & (v >= y1) & (v < y2)
    return np.where(on, _texture(u_obj - x1, v - y1, 1), _texture(u_bg, v, 2))


#: Dots (left rectified position, disparity): on the box and on the background.
DOTS = [(x, y, D_OBJECT) for x in (140.0, 160.5, 180.0) for y in (100.0, 119.3, 140.0)] + [
    (x, y, D_BACKGROUND) for x in (50.0, 95.0, 230.0, 275.0) for y in (45.0, 75.0, 165.0, 195.0)
]
_DOT_SIGMA = 1.6
_DOT_BASE = 20.0


def _dots(u: np.ndarray, v: np.ndarray, side: str) -> np.ndarray:
    out = np.full(np.shape(u), _DOT_BASE)
    for x, y, d in DOTS:
        xs = x - d if side == "right" else x
        out += 200.0 * np.exp(-((u - xs) ** 2 + (v - y) ** 2) / (2 * _DOT_SIGMA**2))
    return out


def _grid() -> tuple[np.ndarray, np.ndarray]:
    return np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))


def _to_u8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x), 0, 255).astype(np.uint8)


def _rectified_coords(side: str, model: str) -> np.ndarray:
    """(H, W, 2): where each raw pixel of ``side`` lies in its rectified image (intrinsics PC)."""
    info = _info(side, model)
    u, v = _grid()
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    undistort = cv2.fisheye.undistortPoints if model == "equidistant" else cv2.undistortPoints
    rect = undistort(pts, info.K, info.D, R=info.R, P=PC, criteria=_CRITERIA)
    return rect.reshape(H, W, 2)


_CACHE: dict[tuple[str, str], np.ndarray] = {}


def _raw_image(side: str, model: str, scene=_textured) -> np.ndarray:
    key = (side, model + scene.__name__)
    if key not in _CACHE:
        rc = _CACHE.setdefault(("coords", side + model), _rectified_coords(side, model))
        _CACHE[key] = _to_u8(scene(rc[..., 0], rc[..., 1], side))
    return _CACHE[key]


def _twin_image(side: str, scene=_textured) -> np.ndarray:
    u, v = _grid()
    return _to_u8(scene(u, v, side))


def _raw_pair(model: str, scene=_textured, stamp: int = 0) -> StereoPair:
    left = ImageFrame(stamp, "cam_left_optical", "mono8", _raw_image("left", model, scene))
    right = ImageFrame(stamp, "cam_right_optical", "mono8", _raw_image("right", model, scene))
    return StereoPair(stamp, left, right, _info("left", model), _info("right", model))


def _raw_position(side: str, model: str, x: float, y: float) -> np.ndarray:
    """Forward model: where rectified pixel (x, y) of ``side`` was seen in the raw image."""
    info = _info(side, model)
    ray = (np.linalg.inv(PC) @ np.array([x, y, 1.0])).reshape(1, 1, 3)
    rvec = cv2.Rodrigues(np.asarray(info.R).T)[0]  # rectified → raw camera
    project = cv2.fisheye.projectPoints if model == "equidistant" else cv2.projectPoints
    return project(ray, rvec, np.zeros(3), info.K, info.D)[0].reshape(2)


def _centroid(img: np.ndarray, x: float, y: float, r: int = 5) -> tuple[float, float]:
    x0, y0 = int(round(x)), int(round(y))
    patch = img[y0 - r : y0 + r + 1, x0 - r : x0 + r + 1].astype(np.float64) - _DOT_BASE
    patch = np.clip(patch, 0.0, None)
    ys, xs = np.mgrid[y0 - r : y0 + r + 1, x0 - r : x0 + r + 1]
    return float((patch * xs).sum() / patch.sum()), float((patch * ys).sum() / patch.sum())


# --------------------------------------------------------------------------------------------
# needs_rectification, rectified_info
# --------------------------------------------------------------------------------------------


def test_rectified_camera_info_needs_nothing() -> None:
    assert not needs_rectification(_rect_info("left"))
    assert not needs_rectification(_rect_info("right"))
    assert describe_distortion(_rect_info("left")) == ""


@pytest.mark.parametrize(
    ("changes", "why"),
    [
        ({"D": np.array([-0.1, 0.0, 0.0, 0.0, 0.0])}, "plumb_bob distortion"),
        ({"R": _R_LEFT}, "R ≠ I"),
        ({"K": _K_LEFT}, "K ≠ P"),
        ({"D": np.array([0.0, 0.0, 0.0, 0.001]), "R": _R_LEFT}, "plumb_bob distortion, R ≠ I"),
    ],
)
def test_raw_camera_info_needs_rectification(changes: dict, why: str) -> None:
    info = _rect_info("left", **changes)
    assert needs_rectification(info)
    assert describe_distortion(info) == why


def test_unset_matrices_are_not_distortion() -> None:
    # Drivers without a stereo calibration publish R and P as zeros: nothing to remap.
    info = _rect_info("left", R=np.zeros((3, 3)), P=np.zeros((3, 4)))
    assert not needs_rectification(info)
    assert needs_rectification(replace(info, D=np.array([0.01, 0.0, 0.0, 0.0, 0.0])))


def test_rectified_info_is_the_image_proc_form() -> None:
    raw = _info("right", "rational_polynomial")
    out = rectified_info(raw)
    assert out.distortion_model == "plumb_bob"
    np.testing.assert_array_equal(out.D, np.zeros(5))
    np.testing.assert_array_equal(out.R, np.eye(3))
    np.testing.assert_array_equal(out.K, raw.P[:, :3])
    np.testing.assert_array_equal(out.P, raw.P)
    assert (out.width, out.height, out.frame_id) == (W, H, raw.frame_id)
    assert not needs_rectification(out)


# --------------------------------------------------------------------------------------------
# Rows and depth after rectification
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", MODELS)
def test_scene_points_share_a_row_after_rectification(model: str) -> None:
    out = rectify_pair(_raw_pair(model, _dots))
    row_err, col_err, raw_row_err = [], [], []
    for x, y, d in DOTS:
        xl, yl = _centroid(out.left.data, x, y)
        xr, yr = _centroid(out.right.data, x - d, y)
        row_err.append(abs(yl - yr))
        col_err.append(abs((xl - xr) - d))
        # The same scene point in the raw images: rows apart by the lens and the rotation.
        raw_row_err.append(
            abs(_raw_position("left", model, x, y)[1] - _raw_position("right", model, x - d, y)[1])
        )
    assert max(row_err) < 0.5, row_err
    assert max(col_err) < 0.5, col_err
    assert max(raw_row_err) > 3.0  # without rectification the rows do not match


@pytest.mark.parametrize("model", MODELS)
def test_depth_on_the_rectified_raw_pair_matches_the_rectified_twin(model: str) -> None:
    out = rectify_pair(_raw_pair(model))
    twin_l, twin_r = _twin_image("left"), _twin_image("right")
    # The rectification reproduces the twin (except at the box's aliased edges).
    inner = np.s_[30:-30, 30:-30]
    assert np.abs(out.left.data.astype(int) - twin_l)[inner].mean() < 2.0
    d_twin, _ = refine_disparity(to_gray(twin_l), to_gray(twin_r), BOX, min_disparity_px=1.0)
    d_rect, score = refine_disparity(
        to_gray(out.left.data), to_gray(out.right.data), BOX, min_disparity_px=1.0
    )
    rig = StereoRig.from_camera_info(out.left_info, out.right_info)
    z_twin, z_rect = rig.focal_baseline / d_twin, rig.focal_baseline / d_rect
    assert z_twin == pytest.approx(Z_OBJECT, rel=0.005)
    assert z_rect == pytest.approx(z_twin, rel=0.02)
    assert score > 0.95
    # The raw pair itself gives no trustworthy match: rectification is what makes depth work.
    d_raw, _ = refine_disparity(
        to_gray(_raw_image("left", model)), to_gray(_raw_image("right", model)), BOX
    )
    assert not abs(rig.focal_baseline / d_raw - Z_OBJECT) < 0.02 * Z_OBJECT


def test_rectified_camera_info_and_rig() -> None:
    out = rectify_pair(_raw_pair("plumb_bob"))
    for info in (out.left_info, out.right_info):
        assert not needs_rectification(info)
        np.testing.assert_array_equal(info.K, PC)
        np.testing.assert_array_equal(info.R, np.eye(3))
        np.testing.assert_array_equal(info.D, np.zeros(5))
    assert out.right_info.P[0, 3] == pytest.approx(-FX * BASELINE)
    rig = StereoRig.from_camera_info(out.left_info, out.right_info)
    assert (rig.fx, rig.baseline_m, rig.width, rig.height) == (FX, pytest.approx(BASELINE), W, H)
    assert out.left.encoding == "mono8" and out.left.data.dtype == np.uint8
    assert out.left.data.shape == (H, W)


def test_right_camera_is_put_on_the_left_intrinsics() -> None:
    # A calibration without CALIB_ZERO_DISPARITY: the right P has its own cx and cy. Both
    # images come out on the left's intrinsics, the baseline kept.
    own = PC.copy()
    own[0, 2], own[1, 2] = 171.0, 118.0
    right = _info("right", "plumb_bob", P=_P(-FX * BASELINE, own))
    raw = _raw_pair("plumb_bob")
    pair = replace(raw, right_info=right)
    out = rectify_pair(pair)
    np.testing.assert_array_equal(out.right_info.P[:, :3], PC)
    assert StereoRig.from_camera_info(out.left_info, out.right_info).baseline_m == pytest.approx(
        BASELINE
    )
    # The rays are what they were, so the right image is the one a zero-offset calibration
    # gives; image_proc's way (onto the right's own P) would shift it by (+11, -2) px.
    ref = rectify_pair(raw)
    np.testing.assert_array_equal(out.right.data, ref.right.data)
    own_way, _ = rectify_image(raw.right, right, right.P, RectifyMaps())
    a = ref.right.data[60:180, 60:260].astype(np.float64)
    b = own_way.data[58:178, 71:271].astype(np.float64)
    assert np.abs(a - b).mean() < 1.5


# --------------------------------------------------------------------------------------------
# Never twice; maps cached
# --------------------------------------------------------------------------------------------


def test_rectified_pair_comes_back_as_is() -> None:
    out = rectify_pair(_raw_pair("plumb_bob"))
    assert rectify_pair(out) is out
    twin = StereoPair(
        0,
        ImageFrame(0, "l", "mono8", _twin_image("left")),
        ImageFrame(0, "r", "mono8", _twin_image("right")),
        _rect_info("left"),
        _rect_info("right"),
    )
    assert rectify_pair(twin) is twin
    assert plan_rectification(twin.left_info, twin.right_info) == {"left": False, "right": False}


def test_sides_rectified_by_name_keep_their_images() -> None:
    # image_proc layout: image_rect beside the raw camera_info. The images are used as they
    # are; the CameraInfo is normalised so nothing downstream rectifies them again.
    pair = _raw_pair("plumb_bob")
    out = rectify_pair(pair, rectified_sides={"left", "right"})
    assert out.left is pair.left and out.right is pair.right
    assert not needs_rectification(out.left_info) and not needs_rectification(out.right_info)
    np.testing.assert_array_equal(out.right_info.P, pair.right_info.P)
    assert plan_rectification(pair.left_info, pair.right_info) == {"left": True, "right": True}
    with pytest.raises(ValueError, match="rectified_sides: expected 'left'/'right'"):
        rectify_pair(pair, rectified_sides={"centre"})


def test_maps_are_computed_once_per_calibration() -> None:
    maps = RectifyMaps()
    first = rectify_pair(_raw_pair("plumb_bob", stamp=1), maps)
    for stamp in (2, 3, 4):
        again = rectify_pair(_raw_pair("plumb_bob", stamp=stamp), maps)
        np.testing.assert_array_equal(again.left.data, first.left.data)
        assert again.stamp_ns == stamp
    assert maps.computed == 2 and len(maps) == 2
    rectify_pair(_raw_pair("equidistant"), maps)  # another calibration: two more tables
    assert maps.computed == 4 and len(maps) == 4
    small = RectifyMaps(max_entries=1)
    rectify_pair(_raw_pair("plumb_bob"), small)
    assert len(small) == 1 and small.computed == 2


def test_colour_and_16_bit_images_keep_their_layout() -> None:
    info = _info("left", "plumb_bob")
    maps = RectifyMaps()
    mono = _raw_image("left", "plumb_bob")
    rgb = np.repeat(mono[..., None], 3, axis=2)
    out_mono, _ = rectify_image(ImageFrame(0, "l", "mono8", mono), info, _P(0.0), maps)
    out_rgb, _ = rectify_image(ImageFrame(0, "l", "rgb8", rgb), info, _P(0.0), maps)
    out16, _ = rectify_image(
        ImageFrame(0, "l", "mono16", mono.astype(np.uint16) * 256), info, _P(0.0), maps
    )
    assert out_rgb.data.shape == (H, W, 3) and out_rgb.encoding == "rgb8"
    np.testing.assert_array_equal(out_rgb.data[..., 1], out_mono.data)
    assert out16.data.dtype == np.uint16
    assert np.abs(out16.data.astype(np.int64) // 256 - out_mono.data).max() <= 1
    assert maps.computed == 1


def test_binned_camera_is_rectified_with_scaled_intrinsics() -> None:
    # Binning 2x2: K and P describe the full 320x240 sensor, the image is 160x120.
    full = _info("left", "plumb_bob")
    half = np.diag([0.5, 0.5, 1.0])
    binned = replace(full, binning_x=2, binning_y=2)
    explicit = replace(full, width=W // 2, height=H // 2, K=half @ full.K, P=half @ full.P)
    img = ImageFrame(0, "l", "mono8", cv2.resize(_raw_image("left", "plumb_bob"), (W // 2, H // 2)))
    a, a_info = rectify_image(img, binned, half @ full.P, RectifyMaps())
    b, b_info = rectify_image(img, explicit, half @ full.P, RectifyMaps())
    np.testing.assert_array_equal(a.data, b.data)
    assert (a_info.width, a_info.height, a_info.binning_x) == (W // 2, H // 2, 0)
    np.testing.assert_allclose(a_info.K, half @ PC)


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------


def test_image_size_must_match_the_calibration() -> None:
    img = ImageFrame(0, "l", "mono8", np.zeros((120, 160), np.uint8))
    with pytest.raises(
        RecordingError, match=r"'cam_left_optical'.*calibrated for 320x240 px.*image is 160x120"
    ):
        rectify_image(img, _info("left", "plumb_bob"), _P(0.0), RectifyMaps())


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"distortion_model": "kb8", "D": np.array([0.1, 0.0, 0.0, 0.0])},
            r"unsupported distortion_model 'kb8'; expected one of plumb_bob",
        ),
        (
            {"distortion_model": "equidistant", "D": np.array([0.1, 0.0, 0.0, 0.0, 0.2])},
            r"'equidistant' expects 4 coefficients k1..k4, found 5",
        ),
        (
            {"D": np.full(15, 0.01)},
            r"'plumb_bob' with 15 coefficients; expected at most 14",
        ),
    ],
)
def test_unusable_distortion_is_a_clear_error(changes: dict, message: str) -> None:
    img = ImageFrame(0, "l", "mono8", _raw_image("left", "plumb_bob"))
    with pytest.raises(RecordingError, match=message):
        rectify_image(img, _info("left", "plumb_bob", **changes), _P(0.0), RectifyMaps())


def test_short_distortion_vectors_are_zero_padded() -> None:
    # Six coefficients (k1..k3, k4 of the rational model): the missing ones are zeros.
    d6 = np.array([-0.28, 0.09, 0.0008, -0.0006, -0.012, 0.0])
    info6 = _info("left", "rational_polynomial", D=d6)
    info5 = _info("left", "plumb_bob")
    img = ImageFrame(0, "l", "mono8", _raw_image("left", "plumb_bob"))
    a, _ = rectify_image(img, info6, _P(0.0), RectifyMaps())
    b, _ = rectify_image(img, info5, _P(0.0), RectifyMaps())
    np.testing.assert_array_equal(a.data, b.data)


def test_sizes_must_agree() -> None:
    right = _info("right", "plumb_bob", width=640, height=480)
    with pytest.raises(
        RecordingError, match=r"expected one image size for both cameras, found 320x240 vs 640x480"
    ):
        check_stereo_calibration(_info("left", "plumb_bob"), right)
    with pytest.raises(RecordingError, match="one image size"):
        rectify_pair(replace(_raw_pair("plumb_bob"), right_info=right))


def test_zero_focal_length_is_an_uncalibrated_camera() -> None:
    right = _info("right", "plumb_bob", P=np.zeros((3, 4)))
    with pytest.raises(
        RecordingError,
        match=r"'cam_right_optical' \(right\): expected focal lengths P\[0,0\], P\[1,1\] > 0, "
        r"found 0, 0; the camera has no stereo calibration — calibrate the pair",
    ):
        check_stereo_calibration(_info("left", "plumb_bob"), right)
    left = _info("left", "plumb_bob", K=np.zeros((3, 3)))
    with pytest.raises(RecordingError, match=r"\(left\): expected focal lengths K\[0,0\]"):
        check_stereo_calibration(left, _info("right", "plumb_bob"))


def test_negative_baseline_means_swapped_cameras() -> None:
    swapped = (_info("right", "plumb_bob"), _info("left", "plumb_bob"))
    with pytest.raises(
        RecordingError,
        match=r"expected P\[0,3\] = -fx\*B < 0, found P\[0,3\] = 0 \(baseline -0.12 m, negative\)"
        r": left and right look swapped; swap the left and right image topics",
    ):
        check_stereo_calibration(*swapped)
    with pytest.raises(RecordingError, match=r"look swapped; swap them with --topic left_image=/b"):
        check_stereo_calibration(
            *swapped, swap_hint="swap them with --topic left_image=/b --topic right_image=/a"
        )


def test_zero_baseline_is_a_monocular_calibration() -> None:
    right = _info("right", "plumb_bob", P=_P(0.0))
    with pytest.raises(
        RecordingError,
        match=r"found P\[0,3\] = 0 with left P\[0,3\] = 0: a monocular calibration, not a stereo",
    ):
        check_stereo_calibration(_info("left", "plumb_bob"), right)


def test_vertical_rig_is_refused() -> None:
    P = _P(-FX * BASELINE)
    P[1, 3] = -5.0
    with pytest.raises(RecordingError, match=r"expected a horizontal stereo pair.*P\[1,3\] = -5"):
        check_stereo_calibration(_info("left", "plumb_bob"), _info("right", "plumb_bob", P=P))


def test_non_finite_calibration_is_refused() -> None:
    D = np.array([np.nan, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(RecordingError, match=r"\(left\): expected finite values in D"):
        check_stereo_calibration(_info("left", "plumb_bob", D=D), _info("right", "plumb_bob"))


def test_rectified_pair_must_share_rows_and_focal_length() -> None:
    P = _P(-FX * BASELINE)
    P[1, 2] = 123.0
    with pytest.raises(
        RecordingError,
        match=r"expected rectified rows to align \(equal P\[1,2\] = cy\), found cy "
        r"120 vs 123 px",
    ):
        check_stereo_calibration(_rect_info("left"), _rect_info("right", P=P, K=P[:, :3]))
    P = _P(-FX * BASELINE)
    P[0, 0] = 190.0
    with pytest.raises(RecordingError, match=r"one rectified focal length.*fx 200 vs 190"):
        check_stereo_calibration(_rect_info("left"), _rect_info("right", P=P, K=P[:, :3]))
    # A raw pair may have them differ: rectification puts both on the left's intrinsics.
    check_stereo_calibration(_info("left", "plumb_bob"), _info("right", "plumb_bob", P=P))


def test_rectified_pair_with_a_principal_point_offset_warns() -> None:
    P = _P(-FX * BASELINE)
    P[0, 2] = 150.0
    with pytest.warns(RecordingWarning, match=r"principal points differ by 10 px"):
        check_stereo_calibration(_rect_info("left"), _rect_info("right", P=P, K=P[:, :3]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_stereo_calibration(_rect_info("left"), _rect_info("right"))


# --------------------------------------------------------------------------------------------
# A raw recording against its rectified twin, through the reader
# --------------------------------------------------------------------------------------------


def _write(
    path: Path,
    left: np.ndarray,
    right: np.ndarray,
    li: CameraInfo,
    ri: CameraInfo,
    left_topic: str,
    right_topic: str,
) -> Path:
    from stereoviz.io.mcap_writer import RecordingWriter

    with RecordingWriter(path) as w:
        for k in range(2):
            t = 1_000_000_000 + k * 100_000_000
            w.write_value(left_topic, ImageFrame(t, li.frame_id, "mono8", left))
            w.write_value(right_topic, ImageFrame(t, ri.frame_id, "mono8", right))
            ns = left_topic.rsplit("/", 1)[0]
            rs = right_topic.rsplit("/", 1)[0]
            w.write_value(f"{ns}/camera_info", replace(li, stamp_ns=t))
            w.write_value(f"{rs}/camera_info", replace(ri, stamp_ns=t))
    return path


def test_depth_on_a_raw_recording_matches_its_rectified_twin(tmp_path: Path) -> None:
    from stereoviz.io.mcap_reader import Recording

    raw = _write(
        tmp_path / "raw.mcap",
        _raw_image("left", "plumb_bob"),
        _raw_image("right", "plumb_bob"),
        _info("left", "plumb_bob"),
        _info("right", "plumb_bob"),
        "/stereo/left/image_raw",
        "/stereo/right/image_raw",
    )
    twin = _write(
        tmp_path / "twin.mcap",
        _twin_image("left"),
        _twin_image("right"),
        _rect_info("left"),
        _rect_info("right"),
        "/stereo/left/image_raw",
        "/stereo/right/image_raw",
    )
    depths = {}
    for name, path in (("raw", raw), ("twin", twin)):
        with Recording(path) as rec:
            frames = list(rec.frames())
            assert len(frames) == 2
            s = frames[-1].stereo
            assert not needs_rectification(s.left_info) and not needs_rectification(s.right_info)
            rig = StereoRig.from_camera_info(s.left_info, s.right_info)
            d, _ = refine_disparity(to_gray(s.left.data), to_gray(s.right.data), BOX)
            depths[name] = rig.focal_baseline / d
            if name == "raw":
                assert rec._rectifier.maps.computed == 2  # once per camera, not per frame
                as_recorded = next(iter(rec.frames(rectify=False))).stereo
                np.testing.assert_array_equal(
                    as_recorded.left.data, _raw_image("left", "plumb_bob")
                )
                assert needs_rectification(as_recorded.left_info)
            else:
                np.testing.assert_array_equal(s.left.data, _twin_image("left"))
    assert depths["twin"] == pytest.approx(Z_OBJECT, rel=0.005)
    assert depths["raw"] == pytest.approx(depths["twin"], rel=0.02)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("side", ["left", "right"])
def test_rectify_points_inverts_the_forward_model(model: str, side: str) -> None:
    from stereoviz.pipeline.rectify import rectify_points

    want = np.array([[x, y] for x in (20.0, 95.5, 160.0, 290.0) for y in (15.0, 120.0, 222.0)])
    raw = np.array([_raw_position(side, model, x, y) for x, y in want])
    assert np.abs(raw - want).max() > 5.0  # the lens moves them visibly
    got = rectify_points(raw, _info(side, model), PC)
    assert np.abs(got - want).max() < 0.01
    assert rectify_points(np.zeros((0, 2)), _info(side, model), PC).shape == (0, 2)


def test_rectify_box_bounds_the_bent_outline() -> None:
    from stereoviz.pipeline.rectify import rectify_box

    # A raw box whose rectified outline is known: map the rectified box's corners to raw.
    corners = [(BOX[0], BOX[1]), (BOX[2], BOX[1]), (BOX[0], BOX[3]), (BOX[2], BOX[3])]
    raw_corners = np.array([_raw_position("left", "plumb_bob", x, y) for x, y in corners])
    raw_box = (*raw_corners.min(axis=0), *raw_corners.max(axis=0))
    got = rectify_box(raw_box, _info("left", "plumb_bob"), _P(0.0))
    # The rectified box contains the object's box and is no more than a few px larger.
    assert got[0] <= BOX[0] + 0.01 and got[1] <= BOX[1] + 0.01
    assert got[2] >= BOX[2] - 0.01 and got[3] >= BOX[3] - 0.01
    assert max(BOX[0] - got[0], BOX[1] - got[1], got[2] - BOX[2], got[3] - BOX[3]) < 4.0
    # Clipped to the image.
    edge = rectify_box((0.0, 0.0, 30.0, 30.0), _info("left", "plumb_bob"), _P(0.0))
    assert min(edge) >= 0.0


@pytest.mark.parametrize("model", MODELS)
def test_unrectify_points_is_the_forward_model(model: str) -> None:
    from stereoviz.pipeline.rectify import rectify_points, unrectify_box, unrectify_points

    rect = np.array([[x, y] for x in (20.0, 160.0, 290.0) for y in (15.0, 120.0, 222.0)])
    want = np.array([_raw_position("right", model, x, y) for x, y in rect])
    got = unrectify_points(rect, _info("right", model), PC)
    assert np.abs(got - want).max() < 1e-6
    assert np.abs(rectify_points(got, _info("right", model), PC) - rect).max() < 0.01
    # A rectified box drawn on the raw image bounds its bent outline there.
    raw_box = unrectify_box(BOX, _info("left", model), _P(0.0))
    corners = [(BOX[0], BOX[1]), (BOX[2], BOX[1]), (BOX[0], BOX[3]), (BOX[2], BOX[3])]
    for x, y in corners:
        cx, cy = _raw_position("left", model, x, y)
        assert raw_box[0] - 1e-6 <= cx <= raw_box[2] + 1e-6
        assert raw_box[1] - 1e-6 <= cy <= raw_box[3] + 1e-6
