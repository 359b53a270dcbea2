"""Eq. 1, analytic depth, the rig from CameraInfo, and NCC sub-pixel refinement."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.errors import RecordingError
from stereoviz.pipeline.stereo import (
    StereoRig,
    analytic_depth,
    border_cut_sides,
    corner_disparities,
    corner_disparity,
    edge_disparities,
    polynomial_features,
    refine_disparity,
    to_gray,
)
from stereoviz.types import CameraInfo


def camera_info(fx=500.0, baseline=0.2, width=640, height=480, right=False, frame="cam"):
    p = np.array([[fx, 0, width / 2, 0], [0, fx, height / 2, 0], [0, 0, 1, 0]], dtype=float)
    if right:
        p[0, 3] = -fx * baseline
    k = p[:, :3].copy()
    return CameraInfo(0, frame, width, height, "plumb_bob", np.zeros(5), k, np.eye(3), p)


# --------------------------------------------------------------------------------------------
# Eq. 1 and analytic depth
# --------------------------------------------------------------------------------------------


def test_eq1_on_hand_computed_boxes():
    # tl/bl: 100 - 90 = 10; tr/br: 140 - 128 = 12; D = (10 + 12 + 10 + 12) / 4 = 11.
    assert corner_disparity((100, 50, 140, 120), (90, 51, 128, 119)) == 11.0
    # A pure shift of 7.25 px.
    assert corner_disparity((20.5, 0, 60.5, 10), (13.25, 0, 53.25, 10)) == 7.25


def test_eq1_batched_matches_scalar():
    left = np.array([[100, 50, 140, 120], [300, 10, 310, 40.0]])
    right = np.array([[90, 51, 128, 119], [301, 10, 305, 40.0]])
    np.testing.assert_array_equal(corner_disparities(left, right), [11.0, 2.0])
    assert corner_disparities(np.zeros((0, 4)), np.zeros((0, 4))).shape == (0,)
    with pytest.raises(ValueError, match=r"equal \(N, 4\) shapes"):
        corner_disparities(left, right[:1])


def test_border_cut_sides_within_margin():
    boxes = np.array([[8, 0, 300, 10], [8.5, 0, 631.5, 10], [0, 0, 640, 10], [100, 0, 632, 10.0]])
    np.testing.assert_array_equal(
        border_cut_sides(boxes, 640, 8.0),
        [[True, False], [False, False], [True, True], [False, True]],
    )
    assert border_cut_sides(np.zeros((0, 4)), 640, 8.0).shape == (0, 2)


def test_edge_disparities_leave_cut_columns_out():
    # An object at D = 60 px whose right part the right border (640) cuts in both images:
    # Eq. 1 averages 60 (left column) with 640 - 640 = 0 and halves it.
    left = np.array(
        [
            [347, 0, 640, 425],  # cut on the right in both images
            [37, 0, 279, 434],  # the right image cuts its left column (x1 = 0)
            [100, 50, 140, 120],  # not cut: Eq. 1 exactly
            [0, 0, 640, 480],  # cut on both sides: no box disparity
        ],
        dtype=float,
    )
    right = np.array(
        [[287, 0, 636, 422], [0, 0, 215, 432], [90, 51, 128, 119], [0, 0, 637, 480]],
        dtype=float,
    )
    assert corner_disparities(left[:1], right[:1])[0] == 32.0
    d = edge_disparities(left, right, 640)
    np.testing.assert_array_equal(d[:3], [60.0, 64.0, 11.0])
    assert np.isnan(d[3])
    # Uncut pairs agree bit for bit with Eq. 1; a zero margin only takes the exact border.
    assert (
        edge_disparities(left[2:3], right[2:3], 640)[0]
        == corner_disparities(left[2:3], right[2:3])[0]
    )
    np.testing.assert_array_equal(edge_disparities(left[:2], right[:2], 640, margin_px=0)[1], 64.0)
    # 636 is cut within the default 8 px, not within 2 px: then Eq. 1 takes both columns.
    near = np.array([[347, 0, 630, 425.0]]), np.array([[287, 0, 636, 422.0]])
    assert edge_disparities(*near, 640)[0] == 60.0
    assert edge_disparities(*near, 640, margin_px=2)[0] == 27.0
    with pytest.raises(ValueError, match=r"equal \(N, 4\) shapes"):
        edge_disparities(left, right[:1], 640)


def test_analytic_depth_is_exact_on_synthetic_rig():
    # fx = 500 px, B = 0.2 m: Z = 100 / D.
    np.testing.assert_array_equal(
        analytic_depth([10.0, 4.0, 400.0], 500.0, 0.2), [10.0, 25.0, 0.25]
    )
    assert float(analytic_depth(8.0, 500.0, 0.2)) == 12.5
    out = analytic_depth([0.0, -3.0, np.nan, np.inf], 500.0, 0.2)
    assert np.isnan(out).all()


def test_polynomial_features():
    np.testing.assert_array_equal(polynomial_features(2.0), [[2, 4, 8, 16, 32]])
    np.testing.assert_array_equal(polynomial_features([1.0, 3.0], degree=2), [[1, 1], [3, 9]])
    with pytest.raises(ValueError, match="degree: expected 1..10, got 0"):
        polynomial_features(1.0, 0)


# --------------------------------------------------------------------------------------------
# The rig
# --------------------------------------------------------------------------------------------


def test_rig_from_camera_info():
    rig = StereoRig.from_camera_info(camera_info(), camera_info(right=True))
    assert rig == StereoRig(500.0, 500.0, 320.0, 240.0, 0.2, 640, 480)
    assert rig.focal_baseline == pytest.approx(100.0)


def test_rig_rejects_missing_baseline_and_mismatched_cameras():
    with pytest.raises(RecordingError, match=r"CameraInfo 'r': expected P\[0, 3\] = -fx\*B < 0"):
        StereoRig.from_camera_info(camera_info(), camera_info(frame="r"))
    with pytest.raises(RecordingError, match=r"expected one rectified focal length and size"):
        StereoRig.from_camera_info(camera_info(), camera_info(width=320, right=True))
    with pytest.raises(RecordingError, match=r"expected P\[0, 0\] = fx > 0"):
        StereoRig.from_camera_info(camera_info(fx=0.0), camera_info(right=True))


def test_rig_differences():
    a = StereoRig(500.0, 500.0, 320.0, 240.0, 0.2, 640, 480)
    assert a.differences(StereoRig(502.0, 500.0, 300.0, 240.0, 0.2, 640, 480)) == []
    b = StereoRig(700.0, 700.0, 320.0, 240.0, 0.12, 1280, 480)
    assert a.differences(b) == [
        "fx 500 px vs 700 px",
        "baseline 0.2 m vs 0.12 m",
        "width 640 px vs 1280 px",
    ]


# --------------------------------------------------------------------------------------------
# NCC refinement
# --------------------------------------------------------------------------------------------

H, W = 200, 320


def texture(x: np.ndarray, y: np.ndarray, seed: int = 0) -> np.ndarray:
    """A smooth random texture defined everywhere, so a fractional shift is exact."""
    rng = np.random.default_rng(seed)
    out = np.zeros_like(x)
    for _ in range(40):
        f, th, ph = rng.uniform(0.05, 0.6), rng.uniform(0, np.pi), rng.uniform(0, 2 * np.pi)
        out += np.sin(f * (np.cos(th) * x + np.sin(th) * y) + ph) / (1 + 5 * f)
    return 128 + 60 * out / np.abs(out).max()


def stereo_pair(disparity: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """uint8 left/right images of a fronto-parallel textured plane at ``disparity`` px:
    right(x) = left(x + d)."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    left = np.round(texture(xx, yy, seed)).astype(np.uint8)
    right = np.round(texture(xx + disparity, yy, seed)).astype(np.uint8)
    return left, right


@pytest.mark.parametrize("d", [7.3, 12.5, 23.85, 31.1])
def test_refinement_recovers_fractional_disparity(d):
    left, right = stereo_pair(d, seed=int(d * 10))
    box = (150.0, 60.0, 230.0, 150.0)
    seeded, score = refine_disparity(left, right, box, initial_disparity=round(d) + 2)
    assert abs(seeded - d) < 0.1
    assert score > 0.95
    # Left box only: the whole range is searched.
    alone, _ = refine_disparity(left, right, box, min_disparity_px=1.0, max_disparity_px=60.0)
    assert abs(alone - d) < 0.1


def test_refinement_of_textureless_patch_is_nan_with_zero_score():
    flat = np.full((H, W), 90, dtype=np.uint8)
    d, score = refine_disparity(flat, flat, (100, 50, 160, 120), initial_disparity=10)
    assert math.isnan(d) and score == 0.0


def test_refinement_at_image_borders_is_nan():
    left, right = stereo_pair(30.0)
    # The true match would start at x = 20 - 30 < 0: the best candidate sits on the border.
    d, _ = refine_disparity(left, right, (20, 50, 60, 120), initial_disparity=30)
    assert math.isnan(d)
    # A box almost entirely outside the image leaves too small a patch.
    d, score = refine_disparity(left, right, (317, 50, 360, 120), initial_disparity=5)
    assert math.isnan(d) and score == 0.0


def test_refinement_rejects_repetitive_texture():
    x = np.arange(W)
    stripes = np.tile((128 + 80 * np.sin(2 * np.pi * x / 8.0)).astype(np.uint8), (H, 1))
    right = np.roll(stripes, -3, axis=1)
    d, score = refine_disparity(stripes, right, (150, 50, 230, 120), max_disparity_px=60)
    assert math.isnan(d) and score > 0.9


def test_refinement_reports_low_score_when_nothing_matches():
    left, _ = stereo_pair(10.0, seed=1)
    rng = np.random.default_rng(5)
    noise = rng.integers(0, 255, size=(H, W)).astype(np.uint8)
    d, score = refine_disparity(left, noise, (150, 60, 230, 150), initial_disparity=10)
    assert math.isnan(d) and score < 0.6


def test_refinement_checks_image_shapes():
    with pytest.raises(ValueError, match=r"two \(H, W\) arrays of one shape"):
        refine_disparity(np.zeros((10, 10)), np.zeros((10, 11)), (0, 0, 5, 5))


def test_to_gray():
    rgb = np.zeros((2, 3, 3), dtype=np.uint8)
    rgb[..., 1] = 100
    gray = to_gray(rgb)
    assert gray.shape == (2, 3) and gray.dtype == np.float32
    np.testing.assert_allclose(gray, 58.7, atol=0.01)  # 0.587 * G
    assert to_gray(np.ones((4, 5, 1), dtype=np.uint16)).shape == (4, 5)
    with pytest.raises(ValueError, match=r"expected \(H, W\) or \(H, W, 3\)"):
        to_gray(np.zeros((2, 3, 4)))
