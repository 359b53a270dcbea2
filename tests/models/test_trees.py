"""The numpy tree walker against XGBoost's own predictor: bit-identical on the shipped models
(random, threshold and real inputs, NaN and inf included) and on boosters of every structure it
compiles; everything else is refused with a reason, so the regressors keep XGBoost for it."""

from __future__ import annotations

import copy
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
import xgboost as xgb

from stereoviz.models import trees as T
from stereoviz.models.estimator import Estimator, load_models
from stereoviz.models.trees import UnsupportedModel, compile_booster, compile_model_json
from stereoviz.pipeline.stereo import corner_disparities, polynomial_features
from stereoviz.types import Detection

RECORDING = Path(__file__).resolve().parents[2] / "recordings" / "default.mcap"


def xgb_predict(booster: xgb.Booster, x: np.ndarray) -> np.ndarray:
    """What the regressors called before the compiled path (the reference)."""
    x32 = np.ascontiguousarray(x, dtype=np.float32)
    return booster.inplace_predict(x32, validate_features=False)


def assert_same(trees: T.CompiledTrees, booster: xgb.Booster, x: np.ndarray) -> None:
    mine, ref = trees.predict(x), xgb_predict(booster, x)
    assert mine.dtype == np.float32 and mine.shape == ref.shape
    np.testing.assert_array_equal(mine, ref)  # bit for bit (NaN never appears in outputs)
    np.testing.assert_allclose(mine, ref, rtol=1e-5)  # what the brief asks, trivially


def random_rows(rng: np.random.Generator, n: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Uniform rows inside (and 20 % beyond) [lo, hi] per column, 5 % NaN, a few ±inf."""
    span = hi - lo
    x = rng.uniform(lo - 0.2 * span, hi + 0.2 * span, (n, len(lo)))
    x[rng.random(x.shape) < 0.05] = np.nan
    x[rng.random(x.shape) < 0.005] = np.inf
    x[rng.random(x.shape) < 0.005] = -np.inf
    return x


@pytest.fixture(scope="module")
def shipped():
    depth, size = load_models()
    assert size is not None
    return depth, size


@pytest.fixture(scope="module")
def recording_frames():
    """Every frame of the shipped recording as (true left boxes, true right boxes, left
    CameraInfo, right CameraInfo)."""
    from stereoviz.io.mcap_reader import Recording

    with Recording(RECORDING) as rec:
        return [
            (list(f.gt_left or []), list(f.gt_right or []), f.stereo.left_info, f.stereo.right_info)
            for f in rec.frames()
        ]


@pytest.fixture(scope="module")
def recording_inputs(shipped, recording_frames):
    """Real inputs: Eq. 1 disparities of the true box pairs of every frame of the shipped
    recording, and (depth from the shipped model, box width px, box height px)."""
    left, right = [], []
    for gt_left, gt_right, _, _ in recording_frames:
        by_id = {b.object_id: b.box for b in gt_right}
        for b in gt_left:
            if b.object_id in by_id:
                left.append(b.box)
                right.append(by_id[b.object_id])
    lb, rb = np.array(left, dtype=np.float64), np.array(right, dtype=np.float64)
    d = corner_disparities(lb, rb)
    z = shipped[0].predict(d)
    return d, np.stack([z, lb[:, 2] - lb[:, 0], lb[:, 3] - lb[:, 1]], axis=1)


# --------------------------------------------------------------------------------------------
# The shipped models
# --------------------------------------------------------------------------------------------


def test_shipped_models_compile(shipped):
    depth, size = shipped
    assert depth.predictor == "numpy" and size.predictor == "numpy"
    d_trees, s_trees = (compile_booster(m.booster)[0] for m in shipped)
    assert d_trees is not None and s_trees is not None
    assert (d_trees.num_trees, d_trees.num_targets, d_trees.num_feature) == (200, 1, 5)
    # The size model is one booster for two targets: trees alternate width, height.
    assert (s_trees.num_trees, s_trees.group_sizes, s_trees.num_feature) == (400, (200, 200), 3)
    assert d_trees.depth == s_trees.depth == 4  # DEFAULT_PARAMS max_depth


def test_shipped_models_bit_identical_on_random_threshold_and_real_inputs(
    shipped, recording_inputs
):
    rng = np.random.default_rng(0)
    d_real, size_real = recording_inputs
    assert len(d_real) > 1000  # every true pair of the recording
    depth, size = shipped
    d_trees, s_trees = (compile_booster(m.booster)[0] for m in shipped)
    assert d_trees is not None and s_trees is not None
    d_rand = random_rows(rng, 10_000, np.array([0.0]), np.array([120.0]))[:, 0]
    extremes = np.array([0.0, -3.0, 1e-30, 1e30, np.nan, np.inf])  # 1e30^5: inf in float32
    for d in (d_real, d_rand, extremes):
        with np.errstate(over="ignore"):
            assert_same(d_trees, depth.booster, polynomial_features(d, 5))
    assert_same(d_trees, depth.booster, T.probe_rows(d_trees, seed=1))
    s_rand = random_rows(rng, 10_000, np.array([0.2, 2.0, 2.0]), np.array([20.0, 400, 480]))
    for x in (size_real, s_rand, T.probe_rows(s_trees, seed=1)):
        assert_same(s_trees, size.booster, x)


def test_regressors_predict_as_xgboost_did(shipped, recording_inputs):
    """DepthModel/SizeModel.predict against the old code path: XGBoost, then the decode."""
    depth, size = shipped
    d, (z, w, h) = recording_inputs[0], recording_inputs[1].T
    d = np.concatenate([d, [0.0, -1.0, np.nan, 500.0]])
    fb = depth.rig.focal_baseline
    raw = xgb_predict(depth.booster, polynomial_features(d, 5)).astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    old = np.where(valid, raw * fb / np.where(valid, d, 1.0), np.nan)
    frames = np.array_split(np.arange(len(d)), len(d) // 5)  # frame-sized: compiled trees
    np.testing.assert_array_equal(np.concatenate([depth.predict(d[f]) for f in frames]), old)
    raw2 = xgb_predict(size.booster, np.stack([z, w, h], axis=1)).astype(np.float64)
    ok = (z > 0) & (w > 0) & (h > 0) & np.isfinite(z + w + h)
    ph = np.where(ok[:, None], np.stack([w * z / size.rig.fx, h * z / size.rig.fy], 1), np.nan)
    frames = np.array_split(np.arange(len(z)), len(z) // 5)
    got = np.concatenate([np.stack(size.predict(z[f], w[f], h[f]), 1) for f in frames])
    np.testing.assert_array_equal(got, raw2 * ph)


def test_estimates_of_the_recording_equal_those_through_xgboost(shipped, recording_frames):
    """The Estimator over every frame of the shipped recording (true boxes as detections):
    compiled trees and XGBoost give the same objects to the last bit."""
    fast = Estimator(method="xgboost", depth_model=shipped[0], size_model=shipped[1])
    depth, size = copy.copy(shipped[0]), copy.copy(shipped[1])
    for m in (depth, size):  # the same boosters, with the compiled trees switched off
        m._compiled = (m.booster, None, "xgboost: switched off for the test")
    assert depth.predictor.startswith("xgboost") and shipped[0].predictor == "numpy"
    slow = Estimator(method="xgboost", depth_model=depth, size_model=size)
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 0.3]
    objects = 0
    for gt_left, gt_right, li, ri in recording_frames:
        dl = [Detection(0, b.class_name, 0.9, b.box) for b in gt_left]
        dr = [Detection(0, b.class_name, 0.9, b.box) for b in gt_right]
        a = fast.estimate(dl, dr, li, ri, fixed_from_camera=pose)
        b = slow.estimate(dl, dr, li, ri, fixed_from_camera=pose)
        assert (a.left_indices, a.unmatched_left, a.reasons_left, a.unmatched_right) == (
            b.left_indices, b.unmatched_left, b.reasons_left, b.unmatched_right
        )  # fmt: skip
        for oa, ob in zip(a.objects, b.objects, strict=True):
            for f in dataclasses.fields(oa):
                va, vb = getattr(oa, f.name), getattr(ob, f.name)
                if isinstance(va, np.ndarray):
                    np.testing.assert_array_equal(va, vb)
                else:
                    assert va == vb, f.name  # floats exactly equal
        objects += len(a.objects)
    assert objects > 1000


# --------------------------------------------------------------------------------------------
# Boosters of every structure the compiler covers
# --------------------------------------------------------------------------------------------


def _data(n: int = 400, f: int = 3, targets: int = 1, seed: int = 0, missing: float = 0.0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2, 2, (n, f))
    y = (
        np.sin(x[:, :1] * np.arange(1, targets + 1))
        + 0.3 * x[:, 1:2] ** 2
        + 0.05 * rng.normal(size=(n, targets))
    )
    if missing:
        x[rng.random(x.shape) < missing] = np.nan  # trains default directions both ways
    return x, (y[:, 0] if targets == 1 else y)


COMPILED = {
    "squared error, depth 6": ({"objective": "reg:squarederror", "max_depth": 6}, {}),
    "absolute error": ({"objective": "reg:absoluteerror", "max_depth": 4}, {}),
    "pseudo-Huber": ({"objective": "reg:pseudohubererror", "max_depth": 3}, {}),
    "three quantiles": (
        {"objective": "reg:quantileerror", "quantile_alpha": [0.1, 0.5, 0.9]},
        {},
    ),
    "two targets, one output per tree": ({"objective": "reg:squarederror"}, {"targets": 2}),
    "random forest rounds": (
        {"num_parallel_tree": 3, "subsample": 0.7, "colsample_bynode": 0.7, "eta": 0.5},
        {},
    ),
    "lossguide, unbounded depth": (
        {"grow_policy": "lossguide", "max_leaves": 48, "max_depth": 0},
        {"n": 1500},
    ),
    "missing values in training": ({"max_depth": 5}, {"missing": 0.2}),
    "exact tree method": ({"tree_method": "exact", "max_depth": 3}, {}),
    "explicit base score": ({"base_score": 0.25, "max_depth": 2}, {}),
}


@pytest.mark.parametrize("name", list(COMPILED))
def test_compiled_boosters_match_xgboost_bit_for_bit(name):
    params, data = COMPILED[name]
    x, y = _data(**data)
    booster = xgb.train({"nthread": 1, "seed": 0, **params}, xgb.DMatrix(x, label=y), 25)
    trees, why = compile_booster(booster)
    assert why == "numpy" and trees is not None
    rng = np.random.default_rng(1)
    rows = random_rows(rng, 5000, np.full(x.shape[1], -2.0), np.full(x.shape[1], 2.0))
    for probe in (rows, x, T.probe_rows(trees, seed=2)):
        assert_same(trees, booster, probe)


def test_constant_target_gives_single_leaf_trees():
    x, _ = _data()
    booster = xgb.train({"nthread": 1}, xgb.DMatrix(x, label=np.full(len(x), 3.5)), 5)
    trees, why = compile_booster(booster)
    assert why == "numpy" and trees is not None and trees.depth == 0
    assert_same(trees, booster, x)
    np.testing.assert_allclose(trees.predict(x[:3]), 3.5)


def test_predict_shapes_and_errors(shipped):
    trees = compile_booster(shipped[1].booster)[0]
    assert trees is not None
    assert trees.predict(np.zeros((0, 3))).shape == (0, 2)
    assert trees.predict(np.ones((4, 3))).shape == (4, 2)
    with pytest.raises(ValueError, match=r"features: expected \(N, 3\) values, got shape \(4, 2\)"):
        trees.predict(np.ones((4, 2)))


# --------------------------------------------------------------------------------------------
# What is not compiled: XGBoost keeps it
# --------------------------------------------------------------------------------------------


def _categorical_booster() -> xgb.Booster:
    rng = np.random.default_rng(0)
    x = np.stack([rng.integers(0, 5, 300), rng.uniform(0, 1, 300)], axis=1).astype(np.float64)
    y = x[:, 0] * 0.5 + x[:, 1]
    dm = xgb.DMatrix(x, label=y, feature_types=["c", "q"], enable_categorical=True)
    return xgb.train({"nthread": 1, "tree_method": "hist", "max_cat_to_onehot": 1}, dm, 5)


def _booster(params: dict, targets: int = 1, positive: bool = False) -> xgb.Booster:
    x, y = _data(targets=targets)
    if positive:
        y = (y > 0).astype(np.float64) if params.get("objective") == "binary:logistic" else y**2
    return xgb.train({"nthread": 1, **params}, xgb.DMatrix(x, label=y), 5)


UNSUPPORTED = {
    "dart": (lambda: _booster({"booster": "dart", "rate_drop": 0.3}), r"booster 'dart'"),
    "gblinear": (lambda: _booster({"booster": "gblinear"}), r"booster 'gblinear'"),
    "categorical": (_categorical_booster, r"categorical splits \(tree 0\)"),
    "vector leaves": (
        lambda: _booster({"tree_method": "hist", "multi_strategy": "multi_output_tree"}, 2),
        r"vector-leaf trees",
    ),
    "logistic": (
        lambda: _booster({"objective": "binary:logistic"}, positive=True),
        r"objective 'binary:logistic'",
    ),
    "poisson": (
        lambda: _booster({"objective": "count:poisson"}, positive=True),
        r"objective 'count:poisson'",
    ),
}


@pytest.mark.parametrize("name", list(UNSUPPORTED))
def test_unsupported_boosters_are_refused_with_a_reason(name):
    make, reason = UNSUPPORTED[name]
    trees, why = compile_booster(make())
    assert trees is None
    assert re.match(rf"xgboost: {reason}", why), why


def test_probe_check_refuses_a_compile_that_disagrees(shipped, monkeypatch):
    """Thresholds one float32 step too high: only inputs exactly at a threshold go the other
    way, and the probe rows hold exactly those inputs."""
    real = T.compile_model_json

    def nudged(doc):
        t = real(doc)
        up = np.nextafter(t.threshold, np.float32(np.inf)).astype(np.float32)
        return dataclasses.replace(t, threshold=up)

    monkeypatch.setattr(T, "compile_model_json", nudged)
    trees, why = compile_booster(shipped[0].booster)
    assert trees is None
    assert why.startswith("xgboost: numpy evaluation disagrees with XGBoost on probe rows")
    # Without the check the nudged trees compile (and would be wrong at the thresholds).
    assert compile_booster(shipped[0].booster, check=False)[0] is not None


def _doc(booster: xgb.Booster) -> dict:
    return json.loads(bytes(booster.save_raw("json")))


def test_malformed_documents_are_refused():
    booster = _booster({"max_depth": 3})
    with pytest.raises(UnsupportedModel, match=r"not an XGBoost model document \(no 'learner'\)"):
        compile_model_json({})
    doc = _doc(booster)
    doc["learner"]["gradient_booster"]["model"]["trees"][2]["left_children"][0] = 999
    with pytest.raises(UnsupportedModel, match=r"tree 2: child index outside 1\.\."):
        compile_model_json(doc)
    doc = _doc(booster)
    doc["learner"]["gradient_booster"]["model"]["trees"][1]["split_indices"][0] = 7
    with pytest.raises(UnsupportedModel, match=r"tree 1: split feature outside 0\.\.2"):
        compile_model_json(doc)
    doc = _doc(booster)
    doc["learner"]["gradient_booster"]["model"]["tree_info"].pop()
    with pytest.raises(UnsupportedModel, match=r"5 trees but 4 tree_info entries"):
        compile_model_json(doc)
    two = _doc(_booster({"max_depth": 2}, targets=2))
    model = two["learner"]["gradient_booster"]["model"]
    model["trees"].pop()  # the last round's second target
    model["tree_info"].pop()
    with pytest.raises(UnsupportedModel, match=r"unequal tree counts per target \(5, 4\)"):
        compile_model_json(two)
    doc = _doc(booster)
    tree = doc["learner"]["gradient_booster"]["model"]["trees"][0]
    first_leaf = tree["left_children"].index(-1)
    tree["left_children"][first_leaf] = 1  # a leaf that points back up: a cycle
    tree["right_children"][first_leaf] = 1
    with pytest.raises(UnsupportedModel, match=r"deeper than 64 levels \(or a cycle\)"):
        compile_model_json(doc)
