"""XGBoost depth/size regressors on a synthetic rig (fx = 500 px, B = 0.2 m: analytic
Z = 100 / D). The per-frame Estimator is tested in test_estimator.py."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import xgboost as xgb

from stereoviz.errors import ConfigError, ModelError
from stereoviz.models.regressor import COMPILED_MAX_ROWS, DepthModel, ModelWarning, SizeModel
from stereoviz.pipeline.stereo import StereoRig

RIG = StereoRig(fx=500.0, fy=500.0, cx=320.0, cy=240.0, baseline_m=0.2, width=640, height=480)
FB = 100.0


def biased_disparity(z: np.ndarray) -> np.ndarray:
    """A detector whose boxes overstate disparity by 5 % plus half a pixel."""
    return 1.05 * FB / z + 0.5


@pytest.fixture(scope="module")
def depth_data():
    z = np.random.default_rng(0).uniform(0.5, 12.0, 2000)
    return biased_disparity(z), z


@pytest.fixture(scope="module")
def depth_model(depth_data):
    return DepthModel(RIG).fit(*depth_data)


def size_data(n=2000, seed=1):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, 10.0, n)
    w, h = rng.uniform(0.2, 1.2, n), rng.uniform(0.3, 2.0, n)
    # Boxes 10 % tighter than the object (a detector habit the model must undo).
    return z, w * 500 / z / 1.1, h * 500 / z / 1.1, w, h


@pytest.fixture(scope="module")
def size_model():
    return SizeModel(RIG).fit(*size_data())


# --------------------------------------------------------------------------------------------
# DepthModel
# --------------------------------------------------------------------------------------------


def test_depth_regression_recovers_a_known_curve(depth_model):
    z = np.linspace(0.6, 11.5, 200)
    pred = depth_model.predict(biased_disparity(z))
    assert np.max(np.abs(pred - z) / z) < 0.005  # within 0.5 % across 0.6–11.5 m
    # The analytic model on the same biased disparities is 5–8 % short.
    assert np.min(np.abs(FB / biased_disparity(z) - z) / z) > 0.04


def test_depth_model_extrapolates_along_the_physical_curve(depth_model):
    z = np.array([0.3, 15.0, 20.0])  # outside the 0.5–12 m training range
    pred = depth_model.predict(biased_disparity(z))
    assert np.max(np.abs(pred - z) / z) < 0.05


def test_depth_predict_invalid_and_empty(depth_model):
    out = depth_model.predict([0.0, -2.0, np.nan, 10.0])
    assert np.isnan(out[:3]).all() and np.isfinite(out[3])
    assert depth_model.predict([]).shape == (0,)


def test_depth_cross_validation_reports_each_fold(depth_data):
    d, z = (a[:600] for a in depth_data)
    cv = DepthModel(RIG, num_rounds=150).cross_validate(d, z, k=5)
    assert cv.targets == ("depth_m",)
    assert cv.mae.shape == (5, 1) and cv.mse.shape == (5, 1)
    assert cv.fold_sizes == (120,) * 5
    np.testing.assert_allclose(cv.mean_mae, cv.mae.mean(axis=0))
    assert 0 < cv.mean_mae[0] < 0.05
    assert np.all(cv.mse >= cv.mae**2)  # Jensen: MSE >= MAE^2
    table = cv.format().splitlines()
    assert len(table) == 7 and table[-1].lstrip().startswith("mean")
    with pytest.raises(ConfigError, match=r"expected 2 <= k <= 600 folds, got k=1"):
        DepthModel(RIG).cross_validate(d, z, k=1)


def test_depth_fit_needs_valid_samples():
    with pytest.raises(ConfigError, match=r"expected at least 10 valid training samples"):
        DepthModel(RIG).fit(np.zeros(20), np.ones(20))
    with pytest.raises(ConfigError, match=r"expected inputs of one length"):
        DepthModel(RIG).fit(np.ones(20), np.ones(19))
    with pytest.raises(ModelError, match="not fitted or loaded yet"):
        DepthModel(RIG).predict([1.0])


# --------------------------------------------------------------------------------------------
# SizeModel
# --------------------------------------------------------------------------------------------


def test_size_regression_recovers_sizes(size_model):
    z, wpx, hpx, w, h = size_data(300, seed=7)
    pw, ph = size_model.predict(z, wpx, hpx)
    assert np.mean(np.abs(pw - w)) < 0.01 and np.mean(np.abs(ph - h)) < 0.01
    pw, ph = size_model.predict([5.0, 0.0], [100.0, 10.0], [200.0, 10.0])
    assert pw[0] == pytest.approx(1.1, rel=0.01) and ph[0] == pytest.approx(2.2, rel=0.01)
    assert math.isnan(pw[1]) and math.isnan(ph[1])


def test_size_cross_validation_per_target():
    cv = SizeModel(RIG, num_rounds=60).cross_validate(*size_data(400), k=5)
    assert cv.targets == ("width_m", "height_m") and cv.mae.shape == (5, 2)
    assert np.all(cv.mean_mae < 0.03)


# --------------------------------------------------------------------------------------------
# Save / load
# --------------------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path, depth_data):
    model = DepthModel(RIG, num_rounds=60).fit(*depth_data)
    model.cross_validate(*(a[:300] for a in depth_data), k=2)  # recorded in the metadata
    path = model.save(tmp_path / "depth.json")
    loaded = DepthModel.load(path, rig=RIG)
    d = np.linspace(5, 150, 50)
    np.testing.assert_array_equal(loaded.predict(d), model.predict(d))
    assert loaded.rig == RIG and loaded.degree == 5 and loaded.num_rounds == 60
    meta = loaded.metadata
    assert meta["kind"] == "depth" and meta["degree"] == 5 and meta["n_samples"] == 2000
    assert meta["features"] == ["D", "D^2", "D^3", "D^4", "D^5"]
    assert meta["rig"]["baseline_m"] == 0.2 and meta["fitted"].endswith("+00:00")
    assert len(meta["cross_validation"]["mae"]) == 2
    # XGBoost's own JSON: any XGBoost can read it, and our metadata is a Booster attribute.
    doc = json.loads(path.read_text())
    assert "stereoviz" in doc["learner"]["attributes"]
    assert xgb.Booster(model_file=str(path)).num_boosted_rounds() == 60


def test_size_model_round_trip(tmp_path, size_model):
    path = size_model.save(tmp_path / "sub" / "size.json")
    loaded = SizeModel.load(path)
    args = ([2.0, 4.0], [100.0, 50.0], [150.0, 80.0])
    for a, b in zip(loaded.predict(*args), size_model.predict(*args), strict=True):
        np.testing.assert_array_equal(a, b)


def test_loading_for_another_rig_warns(tmp_path, depth_model):
    path = depth_model.save(tmp_path / "depth.json")
    other = StereoRig(700.0, 700.0, 320.0, 240.0, 0.12, 1280, 720)
    with pytest.warns(
        ModelWarning,
        match=r"depth.json: depth model was fitted for another stereo rig \(fx 500 px vs 700 px; "
        r"baseline 0.2 m vs 0.12 m; width 640 px vs 1280 px; height 480 px vs 720 px",
    ):
        DepthModel.load(path, rig=other)
    near = StereoRig(502.0, 502.0, 321.0, 240.0, 0.2005, 640, 480)  # within 1 %
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DepthModel.load(path, rig=near)


def test_load_errors(tmp_path, depth_model, size_model):
    with pytest.raises(ModelError, match=r"missing.json: depth model file not found"):
        DepthModel.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("this is not a model")
    with pytest.raises(ModelError, match=r"bad.json: not a readable XGBoost model"):
        DepthModel.load(bad)
    plain = tmp_path / "plain.json"
    xgb.train({}, xgb.DMatrix(np.ones((10, 1)), label=np.ones(10)), 2).save_model(str(plain))
    with pytest.raises(ModelError, match=r"without the 'stereoviz' metadata attribute"):
        DepthModel.load(plain)
    size_path = size_model.save(tmp_path / "size.json")
    with pytest.raises(ModelError, match=r"expected a depth model, found kind 'size'"):
        DepthModel.load(size_path)
    with pytest.raises(ConfigError, match=r"model.ubj: expected a .json model file name"):
        depth_model.save(tmp_path / "model.ubj")


# --------------------------------------------------------------------------------------------
# Inference path: compiled trees, XGBoost for what they do not cover
# --------------------------------------------------------------------------------------------


def _xgboost_only(model, *inputs):
    """The model's predictions through ``inplace_predict`` (the path before compiled trees)."""
    cols = tuple(np.asarray(a, dtype=np.float64).reshape(-1) for a in inputs)
    return model._predict_with(model.booster, cols, compiled=False)


def test_fitted_models_predict_through_compiled_trees_bit_identically(depth_model, size_model):
    assert depth_model.predictor == "numpy" and size_model.predictor == "numpy"
    rng = np.random.default_rng(5)
    d = rng.uniform(-5, 250, 3000)
    d[::17] = np.nan
    # Frame-sized batches (compiled trees) against one XGBoost call over all rows.
    batches = np.array_split(np.arange(3000), 150)
    got = np.concatenate([depth_model.predict(d[b]) for b in batches])
    np.testing.assert_array_equal(got, _xgboost_only(depth_model, d))
    z, wpx, hpx, _, _ = size_data(3000, seed=9)
    wpx[::13] = np.nan
    ref = _xgboost_only(size_model, z, wpx, hpx)
    got = np.concatenate([np.stack(size_model.predict(z[b], wpx[b], hpx[b]), 1) for b in batches])
    np.testing.assert_array_equal(got, ref)


def test_small_batches_use_compiled_trees_large_ones_xgboost(depth_model, monkeypatch):
    calls = []
    real = depth_model.booster.inplace_predict

    def counted(*args, **kwargs):
        calls.append(len(args[0]))
        return real(*args, **kwargs)

    monkeypatch.setattr(depth_model.booster, "inplace_predict", counted)
    d = np.linspace(5, 150, COMPILED_MAX_ROWS + 1)
    small = depth_model.predict(d[:-1])
    assert calls == []  # compiled
    large = depth_model.predict(d)
    assert calls == [COMPILED_MAX_ROWS + 1]
    np.testing.assert_array_equal(small, large[:-1])


def test_loading_compiles_once_per_booster(tmp_path, depth_model):
    loaded = DepthModel.load(depth_model.save(tmp_path / "depth.json"))
    compiled = loaded._compiled
    assert compiled is not None and compiled[0] is loaded.booster and compiled[2] == "numpy"
    loaded.predict([10.0, 20.0])
    assert loaded._compiled is compiled  # not recompiled per call
    loaded.booster = depth_model.booster  # a new booster gets its own compile
    loaded.predict([10.0])
    assert loaded._compiled is not None and loaded._compiled[0] is depth_model.booster


def test_models_the_compiler_does_not_cover_keep_xgboost(depth_data):
    d, z = (a[:600] for a in depth_data)
    dart = DepthModel(RIG, params={"booster": "dart", "rate_drop": 0.2}, num_rounds=15).fit(d, z)
    assert dart.predictor == "xgboost: booster 'dart' (only 'gbtree' is compiled)"
    np.testing.assert_array_equal(dart.predict(d[:50]), _xgboost_only(dart, d[:50]))
    zs, wpx, hpx, w, h = size_data(600, seed=3)
    vector = SizeModel(RIG, params={"multi_strategy": "multi_output_tree"}, num_rounds=15)
    vector.fit(zs, wpx, hpx, w, h)
    assert vector.predictor.startswith("xgboost: vector-leaf trees")
    head = tuple(a[:40] for a in (zs, wpx, hpx))
    pw, ph = vector.predict(*head)
    np.testing.assert_array_equal(np.stack([pw, ph], 1), _xgboost_only(vector, *head))
    assert np.mean(np.abs(pw - w[:40])) < 0.05  # still a working model
    with pytest.raises(ModelError, match="not fitted or loaded yet"):
        _ = DepthModel(RIG).predictor
