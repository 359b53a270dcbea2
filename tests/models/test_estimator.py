"""The per-frame Estimator and default_estimator, on a synthetic rig (fx = 500 px, B = 0.2 m:
analytic Z = 100 / D)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from stereoviz.errors import ConfigError, ModelError
from stereoviz.models.estimator import (
    DEPTH_MODEL_FILE,
    SIZE_MODEL_FILE,
    Estimator,
    default_estimator,
    default_model_dir,
    fuse_front_and_box,
    load_models,
)
from stereoviz.models.regressor import DepthModel, ModelWarning, SizeModel
from stereoviz.pipeline.stereo import StereoRig
from stereoviz.pipeline.transforms import make_transform
from stereoviz.types import CameraInfo, Detection

RIG = StereoRig(fx=500.0, fy=500.0, cx=320.0, cy=240.0, baseline_m=0.2, width=640, height=480)
FB = 100.0


def camera_info(fx=500.0, baseline=0.2, right=False, width=640, height=480) -> CameraInfo:
    p = np.array([[fx, 0, 320, 0], [0, fx, 240, 0], [0, 0, 1, 0]], dtype=float)
    if right:
        p[0, 3] = -fx * baseline
    return CameraInfo(0, "cam", width, height, "plumb_bob", np.zeros(5), p[:, :3], np.eye(3), p)


LEFT_INFO, RIGHT_INFO = camera_info(), camera_info(right=True)
WIDE_L, WIDE_R = camera_info(fx=800.0), camera_info(fx=800.0, right=True)


def biased_disparity(z: np.ndarray) -> np.ndarray:
    """A detector whose boxes overstate disparity by 5 % plus half a pixel."""
    return 1.05 * FB / z + 0.5


@pytest.fixture(scope="module")
def depth_model():
    z = np.random.default_rng(0).uniform(0.5, 12.0, 2000)
    return DepthModel(RIG).fit(biased_disparity(z), z)


@pytest.fixture(scope="module")
def size_model():
    rng = np.random.default_rng(1)
    z = rng.uniform(0.5, 10.0, 2000)
    w, h = rng.uniform(0.2, 1.2, 2000), rng.uniform(0.3, 2.0, 2000)
    # Boxes 10 % tighter than the object (a detector habit the model must undo).
    return SizeModel(RIG).fit(z, w * 500 / z / 1.1, h * 500 / z / 1.1, w, h)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory, depth_model, size_model):
    folder = tmp_path_factory.mktemp("models")
    depth_model.save(folder / DEPTH_MODEL_FILE)
    size_model.save(folder / SIZE_MODEL_FILE)
    return folder


def person(cx: float, cy: float = 240.0, w: float = 40.0, h: float = 100.0) -> Detection:
    return Detection(0, "person", 0.9, (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))


def textured_pair(d: float, h: int = 480, w: int = 640) -> tuple[np.ndarray, np.ndarray]:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)

    def tex(x):
        rng = np.random.default_rng(3)
        out = np.zeros_like(x)
        for _ in range(30):
            f, th, ph = rng.uniform(0.05, 0.5), rng.uniform(0, np.pi), rng.uniform(0, 6.28)
            out += np.sin(f * (np.cos(th) * x + np.sin(th) * yy) + ph) / (1 + 5 * f)
        return np.round(128 + 60 * out / np.abs(out).max()).astype(np.uint8)

    return tex(xx), tex(xx + d)


# --------------------------------------------------------------------------------------------
# Estimator
# --------------------------------------------------------------------------------------------


def test_analytic_estimates_are_exact():
    est = Estimator(method="analytic")
    # D = 20 px → Z = 5 m; 40 x 100 px → 0.4 x 1.0 m; centre column 420 → x = 1 m.
    out = est.estimate([person(420), person(100, w=10)], [person(400)], LEFT_INFO, RIGHT_INFO)
    (obj,) = out.objects
    assert (obj.depth_m, obj.width_m, obj.height_m, obj.method) == (5.0, 0.4, 1.0, "analytic")
    np.testing.assert_allclose(obj.position_camera, [1.0, 0.0, 5.0])
    assert obj.position_odom is None
    assert out.left_indices == [0] and out.unmatched_left == [1] and out.unmatched_right == []
    assert out.reasons_left == ["no same-class box at a plausible disparity"]


def test_xgboost_estimates_with_tf(depth_model, size_model):
    est = Estimator(depth_model=depth_model, size_model=size_model)
    t_odom_cam = make_transform([0, 0, 0.5], np.array([-0.5, 0.5, -0.5, 0.5]))
    d = float(biased_disparity(np.array([5.0]))[0])  # 21.5 px: the model maps it back to 5 m
    out = est.estimate(
        [person(420 + d / 2, w=44)],
        [person(420 - d / 2, w=44)],
        LEFT_INFO,
        RIGHT_INFO,
        fixed_from_camera=t_odom_cam,
    )
    (obj,) = out.objects
    assert obj.method == "xgboost" and obj.disparity_px == pytest.approx(d)
    assert obj.depth_m == pytest.approx(5.0, rel=0.005)
    assert obj.width_m == pytest.approx(44 * 5.0 / 500 * 1.1, rel=0.02)
    assert obj.position_odom[0] == pytest.approx(5.0, rel=0.005)
    assert obj.position_odom[2] == pytest.approx(0.5)


def test_a_pair_cut_by_the_border_gets_the_uncut_columns_disparity():
    # D = 50 px (Z = 2 m), cut by the right border: the left box is 140 px wide, the right one
    # 190 px. Eq. 1 over both columns would give 25 px (4 m), and the widths fail the size gate.
    left = [Detection(0, "pane", 0.9, (500.0, 190.0, 640.0, 290.0))]
    right = [Detection(0, "pane", 0.9, (450.0, 190.0, 640.0, 290.0))]
    (obj,) = Estimator(method="analytic").estimate(left, right, LEFT_INFO, RIGHT_INFO).objects
    assert (obj.disparity_px, obj.depth_m, obj.width_m) == (50.0, 2.0, 140 * 2.0 / 500)
    plain = Estimator(method="analytic", border_margin_px=None)
    out = plain.estimate(left, right, LEFT_INFO, RIGHT_INFO)
    assert out.objects == [] and out.reasons_left == ["no same-class box of similar size"]
    with pytest.raises(ConfigError, match="border_margin_px"):
        Estimator(method="analytic", border_margin_px=-1)


def test_an_estimate_under_the_floor_is_dropped_with_its_reason():
    t_odom_cam = make_transform([0, 0, 0.5], np.array([-0.5, 0.5, -0.5, 0.5]))  # 0.5 m up, level
    # A: D = 20 px (5 m), its foot (row 290) meets the floor at 0.5 / (50 / 500) = 5 m: kept.
    # B: D = 10 px (10 m), 2 m wide, but its bottom edge (row 480) meets the floor at
    # 0.5 / (240 / 500) = 1.04 m: its front (9 m) would be 8.6 times as far — dropped.
    left = [person(420), Detection(1, "box", 0.5, (100.0, 400.0, 200.0, 480.0))]
    right = [person(400), Detection(1, "box", 0.5, (90.0, 400.0, 190.0, 480.0))]
    est = Estimator(method="analytic")
    out = est.estimate(left, right, LEFT_INFO, RIGHT_INFO, fixed_from_camera=t_odom_cam)
    assert [o.class_name for o in out.objects] == ["person"] and out.left_indices == [0]
    assert out.unmatched_left == [1]
    assert out.reasons_left == [
        "under the floor: estimated 10.00 m away, its box's bottom edge meets the floor at "
        "1.04 m (8.6x, limit 1.75x)"
    ]
    # Without TF (no floor to check against), or with the check off, both are kept.
    assert len(est.estimate(left, right, LEFT_INFO, RIGHT_INFO).objects) == 2
    off = Estimator(method="analytic", max_floor_depth_factor=None)
    assert (
        len(off.estimate(left, right, LEFT_INFO, RIGHT_INFO, fixed_from_camera=t_odom_cam).objects)
        == 2
    )
    loose = Estimator(method="analytic", max_floor_depth_factor=9.0)
    assert (
        len(
            loose.estimate(left, right, LEFT_INFO, RIGHT_INFO, fixed_from_camera=t_odom_cam).objects
        )
        == 2
    )
    with pytest.raises(ConfigError, match="max_floor_depth_factor"):
        Estimator(method="analytic", max_floor_depth_factor=1.0)


def test_fuse_front_and_box():
    zf, zb = np.array([4.0, 4.0, 4.0, 4.0, 4.0]), np.array([4.1, 4.1, 4.1, 3.0, 4.05])
    sigma = np.array([1e-4, 100.0, 0.05, 0.05, 0.02])
    b = np.array([0.2, 0.2, 0.2, 0.2, 0.1])
    z, ok = fuse_front_and_box(zf, zb, sigma, b)
    assert ok.tolist() == [True, True, True, False, True]
    assert z[0] == pytest.approx(4.1, abs=1e-6)  # a precise box decides
    assert z[1] == pytest.approx(4.1, abs=1e-3)  # an uninformative box: the prior's mean b/2
    assert z[2] == pytest.approx(4.1, abs=1e-9)  # measured offset at the range's middle
    assert z[3] == 3.0  # the surface lies 20 sigma behind the box: NCC rejected, box kept
    # Offset 0.05 at the middle of [0, 0.1]: symmetric, so exactly the middle.
    assert z[4] == pytest.approx(4.05, abs=1e-9)
    z, ok = fuse_front_and_box([4.0], [4.5], [0.05], [0.2])  # 6 sigma beyond the far end
    assert not ok[0] and z[0] == 4.5
    # A noisy front too: with no room for an offset the result is the inverse-variance mean
    # of the two measurements, (4.06 / 0.03² + 4.0 / 0.06²) / (1 / 0.03² + 1 / 0.06²) = 4.048.
    z, ok = fuse_front_and_box([4.0], [4.06], [0.03], [0.0], [0.06])
    assert ok[0] and z[0] == pytest.approx(4.048, abs=1e-12)
    # Symmetric case: offset 0.1 (middle of [0, 0.2]), equal σ: mean of 4.1 and 4.0 + 0.1.
    z, _ = fuse_front_and_box([4.0], [4.1], [0.05], [0.2], [0.05])
    assert z[0] == pytest.approx(4.1, abs=1e-9)


def test_refined_and_left_only_estimates():
    d_true = 24.6  # Z surface = 100 / 24.6 = 4.065 m
    left_img, right_img = textured_pair(d_true)
    images = {"left_image": left_img, "right_image": right_img}
    box_l = person(420, w=60, h=120)
    box_r = person(420 - 24, w=60, h=120)  # detector boxes: Eq. 1 gives 24 px, Z = 4.167 m
    (obj,) = Estimator(method="refined").estimate([box_l], [box_r], LEFT_INFO, RIGHT_INFO,
                                                  **images).objects  # fmt: skip
    assert obj.method == "refined" and abs(obj.disparity_px - d_true) < 0.1
    # The centre: the NCC front fused with the pair's box depth.
    z_front, z_box = FB / obj.disparity_px, FB / 24.0
    expected, ok = fuse_front_and_box(
        [z_front],
        [z_box],
        [z_box / 24.0 * 0.5],  # box_disparity_sigma_px 0.5
        [0.5 * 60 * z_box / 500],
        [z_front / obj.disparity_px * 0.4],  # ncc_disparity_sigma_px 0.4
    )
    assert ok[0] and obj.depth_m == pytest.approx(expected[0], rel=1e-9)
    assert z_front < obj.depth_m < z_front + 0.25  # at most half the width behind the front
    # No right detections at all: the left box alone is enough; its centre sits 0.4 x width
    # behind the matched front.
    alone = Estimator(method="analytic").estimate([box_l], None, LEFT_INFO, RIGHT_INFO, **images)
    assert alone.match is None and alone.objects[0].right_box is None
    o = alone.objects[0]
    assert o.method == "refined" and abs(o.disparity_px - d_true) < 0.1
    assert o.depth_m == pytest.approx(FB / o.disparity_px + 0.4 * o.width_m, rel=1e-4)
    flat = Estimator(method="analytic", center_offset_frac=0.0)
    (f,) = flat.estimate([box_l], None, LEFT_INFO, RIGHT_INFO, **images).objects
    assert f.depth_m == pytest.approx(FB / f.disparity_px, rel=1e-9)


def test_refined_rejects_a_match_behind_the_object():
    """Glass: the patch shows the background (here 8 px of disparity) while the boxes say
    12 px. The NCC peak lies metres behind the box depth, so the boxes win."""
    left_img, right_img = textured_pair(8.0)
    images = {"left_image": left_img, "right_image": right_img}
    box_l, box_r = person(300, w=60, h=120), person(288, w=60, h=120)
    (obj,) = Estimator(method="refined").estimate([box_l], [box_r], LEFT_INFO, RIGHT_INFO,
                                                  **images).objects  # fmt: skip
    assert obj.method == "analytic" and obj.disparity_px == 12.0
    assert obj.depth_m == pytest.approx(FB / 12.0)


def test_refined_disparity_goes_through_the_depth_model(depth_model):
    """On a miscalibrated rig fx*B/D of a perfect disparity is still wrong; the depth model
    knows the rig's real curve (here Z = 105 / (D - 0.5)) and corrects it."""
    d_true = 24.6
    left_img, right_img = textured_pair(d_true)
    box_l = person(420, w=60, h=120)
    images = {"left_image": left_img, "right_image": right_img}
    plain = Estimator(method="refined", center_offset_frac=0.0)
    learned = Estimator(method="refined", depth_model=depth_model, center_offset_frac=0.0)
    (a,) = plain.estimate([box_l], None, LEFT_INFO, RIGHT_INFO, **images).objects
    (b,) = learned.estimate([box_l], None, LEFT_INFO, RIGHT_INFO, **images).objects
    assert a.method == b.method == "refined" and a.disparity_px == b.disparity_px
    assert a.depth_m == pytest.approx(FB / a.disparity_px, rel=1e-9)
    assert b.depth_m == pytest.approx(1.05 * FB / (b.disparity_px - 0.5), rel=0.005)
    assert b.depth_m / a.depth_m > 1.06  # the 5 % scale plus the 0.5 px offset


def test_refined_falls_back_and_reports_failures():
    flat = np.full((480, 640), 100, dtype=np.uint8)
    est = Estimator(method="refined")
    out = est.estimate(
        [person(420), person(200)],
        [person(400)],
        LEFT_INFO,
        RIGHT_INFO,
        left_image=flat,
        right_image=flat,
    )
    assert [o.method for o in out.objects] == ["analytic"]
    assert out.objects[0].depth_m == 5.0
    assert out.unmatched_left == [1]
    assert out.reasons_left[0].endswith("refinement found no reliable match (NCC 0.00)")


def test_estimator_configuration_errors_and_rig_warning(depth_model):
    with pytest.raises(ConfigError, match=r"method: expected one of"):
        Estimator(method="magic")
    with pytest.raises(ConfigError, match=r"'xgboost': expected a depth model, got none"):
        Estimator()
    with pytest.raises(ConfigError, match=r"on_rig_mismatch: expected one of .*got 'never'"):
        Estimator(method="analytic", on_rig_mismatch="never")
    with pytest.raises(ConfigError, match=r"expected the left and right images, got none"):
        Estimator(method="analytic").estimate([person(1)], None, LEFT_INFO, RIGHT_INFO)
    est = Estimator(depth_model=depth_model)
    with pytest.warns(ModelWarning, match=r"fx 500 px vs 800 px"):
        est.estimate([], [], WIDE_L, WIDE_R)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per rig, not per frame
        assert est.estimate([], [], WIDE_L, WIDE_R).objects == []
    assert est.active_method == "xgboost"  # "warn" keeps the models


def test_rig_mismatch_fallback_drops_the_models(depth_model, size_model):
    est = Estimator(depth_model=depth_model, size_model=size_model, on_rig_mismatch="fallback")
    left_img, right_img = textured_pair(30.0)
    images = {"left_image": left_img, "right_image": right_img}
    # fx 800, B 0.2: analytic Z = 160 / D. A flat image makes refinement fail, so the Eq. 1
    # fallback shows which depth was used: pure fx*B/D, no model.
    flat = np.full((480, 640), 90, dtype=np.uint8)
    with pytest.warns(ModelWarning, match=r"fx 500 px vs 800 px.*stereoviz calibrate") as rec:
        out = est.estimate([person(420)], [person(400)], WIDE_L, WIDE_R, left_image=flat,
                           right_image=flat)  # fmt: skip
    assert len(rec) == 1 and est.active_method == "refined"
    (obj,) = out.objects
    assert obj.method == "analytic" and obj.depth_m == 8.0  # 160 / 20
    assert obj.width_m == pytest.approx(40 * 8.0 / 800)  # pinhole size, no size model
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # one warning per rig
        est.estimate([person(420)], [person(400)], WIDE_L, WIDE_R, **images)
    # Back on the fitted rig the models are used again, silently.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = est.estimate([person(420)], [person(400)], LEFT_INFO, RIGHT_INFO)
    assert est.active_method == "xgboost" and back.objects[0].method == "xgboost"


# --------------------------------------------------------------------------------------------
# default_estimator, load_models
# --------------------------------------------------------------------------------------------


def test_default_estimator_on_the_fitted_rig(model_dir):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        est = default_estimator(RIG, model_dir=model_dir)
    assert est.method == est.active_method == "xgboost"
    assert est.depth_model is not None and est.size_model is not None
    assert est.depth_model.path == model_dir / DEPTH_MODEL_FILE
    refined = default_estimator(RIG, "refined", model_dir=model_dir, max_depth_m=12.0)
    assert refined.active_method == "refined" and refined.max_depth_m == 12.0
    analytic = default_estimator(method="analytic", model_dir=model_dir / "absent")
    assert analytic.depth_model is None and analytic.size_model is None


def test_default_estimator_falls_back_for_another_rig(model_dir):
    wide = StereoRig.from_camera_info(WIDE_L, WIDE_R)
    with pytest.warns(ModelWarning) as rec:
        est = default_estimator(wide, model_dir=model_dir)
    assert len(rec) == 1
    msg = str(rec[0].message)
    assert "depth_model.json: fitted for another stereo rig (fx 500 px vs 800 px" in msg
    assert "stereoviz calibrate DATA -o MODELDIR" in msg
    assert est.active_method == "refined"
    flat = np.full((480, 640), 90, dtype=np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the one warning was at construction
        out = est.estimate([person(420)], [person(400)], WIDE_L, WIDE_R, left_image=flat,
                           right_image=flat)  # fmt: skip
    assert out.objects[0].depth_m == 8.0


def test_default_estimator_unknown_rig_decides_at_the_first_frame(model_dir):
    est = default_estimator(model_dir=model_dir)
    assert est.on_rig_mismatch == "fallback"
    with pytest.warns(ModelWarning, match="stereoviz calibrate"):
        est.estimate([], [], WIDE_L, WIDE_R)
    assert est.active_method == "refined"


def test_load_models_errors(tmp_path, depth_model):
    with pytest.raises(ModelError, match=r"nowhere: model folder not found"):
        load_models(tmp_path / "nowhere")
    with pytest.raises(ModelError, match=r"depth_model.json: depth model file not found"):
        load_models(tmp_path)
    with pytest.raises(ConfigError, match=r"method: expected one of"):
        default_estimator(method="paper")
    depth_model.save(tmp_path / DEPTH_MODEL_FILE)
    depth, size = load_models(tmp_path)  # a size model is optional
    assert size is None and depth.rig == RIG


def test_shipped_models_are_for_the_simulated_rig():
    """The package ships models fitted for the simulator's (and recordings') nominal rig:
    640x480, fx = fy = 460 px, recorded baseline 0.2 m."""
    depth, size = load_models(default_model_dir())
    assert size is not None
    for model in (depth, size):
        assert (model.rig.width, model.rig.height) == (640, 480)
        assert model.rig.fx == 460.0 and model.rig.baseline_m == pytest.approx(0.2)
        assert model.metadata["n_samples"] > 1000
        assert len(model.metadata["cross_validation"]["fold_sizes"]) == 5
    # Sanity of the fitted curve: 460 * 0.2 / D within 10 % at 2 m (the calibration error is
    # a few per cent).
    z = float(depth.predict([46.0])[0])
    assert 1.8 < z < 2.2
