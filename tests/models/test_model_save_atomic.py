"""The depth + size model pair lands together: written to temporary files beside the targets,
renamed only when both are written, and any failure leaves the old pair byte-identical with no
temporary files behind. Synthetic rig: fx = 500 px, B = 0.2 m (analytic Z = 100 / D)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from stereoviz.errors import ConfigError, ModelError
from stereoviz.models import regressor
from stereoviz.models.calibration import CalibrationResult
from stereoviz.models.estimator import DEPTH_MODEL_FILE, SIZE_MODEL_FILE, load_models
from stereoviz.models.regressor import CrossValidation, DepthModel, SizeModel, save_models
from stereoviz.pipeline.stereo import StereoRig

RIG = StereoRig(fx=500.0, fy=500.0, cx=320.0, cy=240.0, baseline_m=0.2, width=640, height=480)
ROUNDS = 8  # enough trees for distinct predictions, fast to fit


def _depth(scale: float) -> DepthModel:
    """A depth model on Z = scale * 100 / D, so two scales give distinguishable files."""
    z = np.random.default_rng(0).uniform(0.5, 10.0, 300)
    return DepthModel(RIG, num_rounds=ROUNDS).fit(scale * 100.0 / z, z)


def _size(scale: float) -> SizeModel:
    rng = np.random.default_rng(1)
    z, w, h = rng.uniform(0.5, 8.0, 300), rng.uniform(0.2, 1.0, 300), rng.uniform(0.3, 1.5, 300)
    return SizeModel(RIG, num_rounds=ROUNDS).fit(z, w * 500 / z, h * 500 / z, scale * w, scale * h)


def _cv(targets: tuple[str, ...]) -> CrossValidation:
    t = len(targets)
    return CrossValidation(targets, (1, 1), np.zeros((2, t)), np.zeros((2, t)))


def _result(scale: float, *, with_size: bool = True) -> CalibrationResult:
    return CalibrationResult(
        depth_model=_depth(scale),
        size_model=_size(scale) if with_size else None,
        depth_cv=_cv(("depth_m",)),
        size_cv=_cv(("width_m", "height_m")) if with_size else None,
        n_rows=300,
        n_depth=300,
        n_size=300 if with_size else 0,
        excluded={},
        per_class={},
    )


@pytest.fixture(scope="module")
def old_and_new() -> tuple[CalibrationResult, CalibrationResult]:
    return _result(1.0), _result(1.5)


def _snapshot(folder) -> dict[str, bytes]:
    """Every entry of ``folder`` (hidden temporaries included) with its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _fail_on_call(monkeypatch, target, name: str, n: int, exc: BaseException) -> list[int]:
    """Make ``target.name`` raise ``exc`` on its ``n``-th call (1-based); returns the counter."""
    real = getattr(target, name)
    calls = [0]

    def wrapper(*args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            raise exc
        return real(*args, **kwargs)

    monkeypatch.setattr(target, name, wrapper)
    return calls


def test_good_save_replaces_both_and_round_trips(tmp_path, old_and_new):
    old, new = old_and_new
    folder = tmp_path / "models"
    assert [p.name for p in old.save(folder)] == [DEPTH_MODEL_FILE, SIZE_MODEL_FILE]
    before = _snapshot(folder)
    written = new.save(folder)
    assert written == [folder / DEPTH_MODEL_FILE, folder / SIZE_MODEL_FILE]
    after = _snapshot(folder)
    assert sorted(after) == [DEPTH_MODEL_FILE, SIZE_MODEL_FILE]  # no temporaries, no backups
    assert after[DEPTH_MODEL_FILE] != before[DEPTH_MODEL_FILE]
    assert after[SIZE_MODEL_FILE] != before[SIZE_MODEL_FILE]
    depth, size = load_models(folder, rig=RIG)
    d = np.array([10.0, 25.0, 60.0, 150.0])
    np.testing.assert_array_equal(depth.predict(d), new.depth_model.predict(d))
    assert size is not None
    args = ([2.0, 4.0], [100.0, 50.0], [150.0, 80.0])
    for a, b in zip(size.predict(*args), new.size_model.predict(*args), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "exc", [OSError(28, "No space left on device"), KeyboardInterrupt()], ids=["enospc", "ctrl-c"]
)
def test_failing_second_write_leaves_old_pair(tmp_path, monkeypatch, old_and_new, exc):
    old, new = old_and_new
    folder = tmp_path / "models"
    old.save(folder)
    before = _snapshot(folder)
    # The size model is written second: the depth model's temporary is complete by then.
    calls = _fail_on_call(monkeypatch, SizeModel, "_write", 1, exc)
    with pytest.raises(type(exc)):
        new.save(folder)
    assert calls[0] == 1
    assert _snapshot(folder) == before  # byte-identical, nothing else left in the folder


def test_failing_second_rename_puts_first_back(tmp_path, monkeypatch, old_and_new):
    old, new = old_and_new
    folder = tmp_path / "models"
    old.save(folder)
    before = _snapshot(folder)
    # Rename 1: depth temporary onto depth_model.json (done); rename 2: size fails.
    calls = _fail_on_call(monkeypatch, regressor.os, "replace", 2, OSError(5, "Input/output error"))
    with pytest.raises(OSError, match="Input/output error"):
        new.save(folder)
    assert calls[0] == 3  # the failed rename, then the depth model's restore
    assert _snapshot(folder) == before


def test_failure_into_an_empty_folder_leaves_it_empty(tmp_path, monkeypatch, old_and_new):
    folder = tmp_path / "models"
    folder.mkdir()
    _fail_on_call(monkeypatch, regressor.os, "replace", 2, OSError(5, "Input/output error"))
    with pytest.raises(OSError):
        old_and_new[1].save(folder)
    assert list(folder.iterdir()) == []  # the new depth model was taken out again


def test_failure_without_hard_links_still_restores(tmp_path, monkeypatch, old_and_new):
    old, new = old_and_new
    folder = tmp_path / "models"
    old.save(folder)
    before = _snapshot(folder)

    def no_links(src, dst):
        raise OSError(1, "Operation not permitted")

    monkeypatch.setattr(regressor.os, "link", no_links)  # e.g. FAT or some network shares
    _fail_on_call(monkeypatch, SizeModel, "_write", 1, OSError(28, "No space left on device"))
    with pytest.raises(OSError, match="No space left"):
        new.save(folder)
    assert _snapshot(folder) == before
    monkeypatch.undo()
    monkeypatch.setattr(regressor.os, "link", no_links)
    _fail_on_call(monkeypatch, regressor.os, "replace", 2, OSError(5, "Input/output error"))
    with pytest.raises(OSError, match="Input/output"):
        new.save(folder)
    assert _snapshot(folder) == before  # restored from the byte copy


def test_depth_only_result_leaves_size_model_alone(tmp_path, old_and_new):
    old, _ = old_and_new
    folder = tmp_path / "models"
    old.save(folder)
    size_before = (folder / SIZE_MODEL_FILE).read_bytes()
    written = _result(1.5, with_size=False).save(folder)
    assert written == [folder / DEPTH_MODEL_FILE]
    assert (folder / SIZE_MODEL_FILE).read_bytes() == size_before
    assert sorted(_snapshot(folder)) == [DEPTH_MODEL_FILE, SIZE_MODEL_FILE]


def test_single_model_save_is_atomic(tmp_path, monkeypatch, old_and_new):
    old, new = old_and_new
    path = old.depth_model.save(tmp_path / "depth.json")
    before = path.read_bytes()
    # XGBoost writing half a file and then failing must not touch the target.
    real = regressor.xgb.Booster.save_model

    def half_then_fail(self, fname):
        real(self, fname)
        with open(fname, "r+b") as f:
            f.truncate(os.path.getsize(fname) // 2)
        raise regressor.xgb.core.XGBoostError("disk went away")

    monkeypatch.setattr(regressor.xgb.Booster, "save_model", half_then_fail)
    with pytest.raises(regressor.xgb.core.XGBoostError):
        new.depth_model.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["depth.json"]


def test_save_errors_change_nothing(tmp_path, old_and_new):
    old, new = old_and_new
    folder = tmp_path / "models"
    old.save(folder)
    before = _snapshot(folder)
    with pytest.raises(ConfigError, match=r"model.ubj: expected a .json model file name"):
        save_models([(new.depth_model, folder / "depth_model.json"), (new.size_model,
                     folder / "model.ubj")])  # fmt: skip
    with pytest.raises(ConfigError, match=r"depth_model.json: expected one file name per model"):
        save_models([(new.depth_model, folder / DEPTH_MODEL_FILE),
                     (new.size_model, folder / "." / DEPTH_MODEL_FILE)])  # fmt: skip
    with pytest.raises(ModelError, match=r"size model: not fitted or loaded yet"):
        save_models([(new.depth_model, folder / DEPTH_MODEL_FILE),
                     (SizeModel(RIG), folder / SIZE_MODEL_FILE)])  # fmt: skip
    (folder / "sub.json").mkdir()
    with pytest.raises(ConfigError, match=r"sub.json: expected a model file name, found a folder"):
        new.depth_model.save(folder / "sub.json")
    (folder / "sub.json").rmdir()
    assert _snapshot(folder) == before
    a_file = tmp_path / "not_a_folder"
    a_file.write_bytes(b"x")
    with pytest.raises(ConfigError, match=r"not_a_folder: expected a folder for the models"):
        new.save(a_file)
    assert a_file.read_bytes() == b"x"
