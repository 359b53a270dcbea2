"""XGBoost regressors of the paper: disparity → depth, and (depth, box size) → metric size.

**Depth.** Input: the paper's polynomial features of the Eq. 1 disparity, ``[D, D^2, …, D^5]``.
Target: not raw Z but the correction factor ``c = Z·D / (fx·B)`` of the analytic model, and
``Z = c(D)·fx·B / D`` on prediction. Trees are piecewise constant, so a raw-Z model is flat
outside its training range; a correction factor stays on the physical ``1/D`` curve there.
Measured on a synthetic rig (fx 500 px, B 0.12 m, D biased 3 % + 0.4 px, jitter 0.3 px; trained
on 0.5–10 m, tested on 0.3–12 m; default 200 rounds), MAE within / outside the training range:
raw Z 0.130 / 1.22 m, 1/Z 0.128 / 1.22 m, log Z 0.130 / 1.22 m, **c 0.129 / 0.86 m**; under 1 m
0.043–0.047 m vs **0.002 m** (analytic ``fx·B/D`` alone: 0.36 / 0.96 m).

**Size.** Input: ``(Z, box width px, box height px)`` as in the paper. Targets: the factors
``k_w = W·fx / (w_px·Z)``, ``k_h = H·fy / (h_px·Z)`` on the pinhole size, one two-output
booster. Measured likewise (sizes 0.1–1.6 m tested, 0.2–1.2 m trained), MAE width / height:
raw targets 0.075 / 0.088 m, pinhole alone 0.043 / 0.070 m, **factors 0.019 / 0.029 m**.
``benchmarks/bench_estimation.py --targets`` reproduces both comparisons (squared error).

**Loss.** Both boosters minimise the absolute error (``reg:absoluteerror``): calibration rows
have outliers — at close range the two cameras see different silhouettes, box-shaped objects
give asymmetric boxes — and the median curve is the one estimates should follow. Measured on
the shipped recordings with true boxes (models fitted on the simulator's calibration table),
depth MAE 1-2 m: squared error 0.0295 m, absolute error 0.0211 m (analytic ``fx·B/D`` 0.0226 m);
other bins within 3 mm of each other.

Models are saved in XGBoost's own JSON format; our metadata (kind, feature definition,
degree, target, the rig fitted for, date, sample count, last cross-validation) is a JSON string
in the Booster attribute ``stereoviz``. Saving is atomic (a temporary file beside the target,
renamed into place); :func:`save_models` writes a depth + size pair so that both land or neither
does. Inference per frame walks the trees in numpy (:mod:`stereoviz.models.trees`, compiled
once per booster, bit-identical to XGBoost's CPU predictor and checked against it at compile
time): for a frame's 3 objects a call to the shipped models costs 3-5x less than
``inplace_predict``, whose cost at this size is mostly fixed per-call overhead (depth 79 vs
252 µs, size 76 vs 390 µs on a loaded 2-core machine); batches of more than
``COMPILED_MAX_ROWS`` rows (calibration tables) stay with XGBoost, faster there. Models the
compiler does not cover (another booster, categorical splits, vector leaves, a link function)
keep ``inplace_predict`` on one thread; :attr:`~_BoostedModel.predictor` says which path a
model takes.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import xgboost as xgb

from stereoviz.errors import ConfigError, ModelError
from stereoviz.files import mkstemp_beside
from stereoviz.models.trees import CompiledTrees, compile_booster
from stereoviz.pipeline.stereo import StereoRig, polynomial_features

__all__ = [
    "CrossValidation",
    "DepthModel",
    "ModelWarning",
    "SizeModel",
    "save_models",
]

FORMAT_VERSION = 1
ATTR = "stereoviz"

DEFAULT_PARAMS: dict[str, Any] = {
    # L1: calibration rows carry outliers (a silhouette one camera sees differently at close
    # range, boxes of box-shaped objects); the median curve is what estimates should follow.
    "objective": "reg:absoluteerror",
    "tree_method": "hist",
    "max_depth": 4,
    "eta": 0.1,
    "subsample": 0.8,
    "min_child_weight": 3,
    "seed": 0,
    # Calibration tables are thousands of rows: OpenMP threads cost more than they save, and
    # far more on a busy machine (1290 rows x 80 rounds: 0.16 s on one thread, 7.0 s with the
    # default threads on a loaded 2-core machine).
    "nthread": 1,
}
# Up to this many rows (objects) the compiled trees beat inplace_predict; beyond, XGBoost's
# C++ walk wins (shipped models, one thread: 3 rows 31 vs 122 µs depth, 43 vs 311 µs size;
# 30 rows 140 vs 370, 455 vs 458 µs; 100 rows 745 vs 479, 1663 vs 904 µs). Same bits either way.
COMPILED_MAX_ROWS = 32
# 200 rounds at eta 0.1 score as 400 at 0.05 (MAE within 1 mm on the synthetic rig above) and
# predict ~35 % faster: each round is one tree to walk per object and target.
DEFAULT_ROUNDS = 200


_M = TypeVar("_M", bound="_BoostedModel")


class ModelWarning(UserWarning):
    """A model is usable but was fitted for other conditions (e.g. another stereo rig)."""


@dataclass(frozen=True)
class CrossValidation:
    """k-fold scores in metres on held-out folds. ``mae``, ``mse``: (k, T) for T targets
    (``targets`` names them); ``fold_sizes``: (k,) held-out samples per fold."""

    targets: tuple[str, ...]
    fold_sizes: tuple[int, ...]
    mae: np.ndarray
    mse: np.ndarray

    @property
    def mean_mae(self) -> np.ndarray:
        """(T,) mean over folds of the MAE, metres."""
        return self.mae.mean(axis=0)

    @property
    def mean_mse(self) -> np.ndarray:
        """(T,) mean over folds of the MSE, square metres."""
        return self.mse.mean(axis=0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "targets": list(self.targets),
            "fold_sizes": list(self.fold_sizes),
            "mae": self.mae.tolist(),
            "mse": self.mse.tolist(),
            "mean_mae": self.mean_mae.tolist(),
            "mean_mse": self.mean_mse.tolist(),
        }

    def format(self) -> str:
        """A table: one line per fold, then the mean (what ``calibrate`` prints)."""
        head = "fold      n " + " ".join(f"{f'MAE {t}':>16} {f'MSE {t}':>16}" for t in self.targets)
        lines = [head]
        rows = [(str(i + 1), n, self.mae[i], self.mse[i]) for i, n in enumerate(self.fold_sizes)]
        rows.append(("mean", sum(self.fold_sizes), self.mean_mae, self.mean_mse))
        for name, n, mae, mse in rows:
            cells = " ".join(f"{a:16.4f} {s:16.5f}" for a, s in zip(mae, mse, strict=True))
            lines.append(f"{name:>4} {n:6d} {cells}")
        return "\n".join(lines)


def _column(values: Any) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).reshape(-1)


def _rig_dict(rig: StereoRig) -> dict[str, Any]:
    return asdict(rig)


class _BoostedModel:
    """Shared fit / predict / cross-validate / save / load of the two regressors."""

    kind: ClassVar[str]
    feature_names: ClassVar[tuple[str, ...]]
    target_names: ClassVar[tuple[str, ...]]

    def __init__(
        self,
        rig: StereoRig,
        *,
        params: dict[str, Any] | None = None,
        num_rounds: int = DEFAULT_ROUNDS,
    ) -> None:
        self.rig = rig
        self.params = {**DEFAULT_PARAMS, **(params or {})}
        self.num_rounds = int(num_rounds)
        self.booster: xgb.Booster | None = None
        self.metadata: dict[str, Any] = {}
        self.last_cv: CrossValidation | None = None
        self.path: Path | None = None  # where it was loaded from, for messages
        # (booster, its compiled trees or None, why): compiled on first use per booster.
        self._compiled: tuple[xgb.Booster, CompiledTrees | None, str] | None = None

    # -- to be provided per model ---------------------------------------------------------

    def _features(self, inputs: tuple[np.ndarray, ...]) -> np.ndarray:
        raise NotImplementedError

    def _encode(self, inputs: tuple[np.ndarray, ...], truth: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _decode(self, inputs: tuple[np.ndarray, ...], raw: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _definition(self) -> dict[str, Any]:
        raise NotImplementedError

    # -- shared ---------------------------------------------------------------------------

    def _train(self, inputs: tuple[np.ndarray, ...], truth: np.ndarray) -> xgb.Booster:
        x = self._features(inputs)
        y = self._encode(inputs, truth)
        ok = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(y.reshape(len(y), -1)), axis=1)
        if ok.sum() < 10:
            raise ConfigError(
                f"{self.kind} model: expected at least 10 valid training samples (positive "
                f"disparities, depths and sizes), found {int(ok.sum())} of {len(ok)}"
            )
        booster = xgb.train(self.params, xgb.DMatrix(x[ok], label=y[ok]), self.num_rounds)
        # Inference is per frame, a few rows: threads would cost more than they save.
        booster.set_param({"nthread": 1})
        return booster

    def _compile(self, booster: xgb.Booster) -> tuple[xgb.Booster, CompiledTrees | None, str]:
        """``(booster, its numpy form or None, why)``, compiled once per booster."""
        if self._compiled is None or self._compiled[0] is not booster:
            self._compiled = (booster, *compile_booster(booster))
        return self._compiled

    @property
    def predictor(self) -> str:
        """How :meth:`predict` evaluates the trees: ``"numpy"`` (compiled, bit-identical to
        XGBoost) or ``"xgboost: <why not compiled>"``."""
        return self._compile(self._require())[2]

    def _predict_with(
        self, booster: xgb.Booster, inputs: tuple[np.ndarray, ...], *, compiled: bool = True
    ) -> np.ndarray:
        """Decoded predictions of ``booster``: compiled trees for a frame's few rows,
        ``inplace_predict`` for more than :data:`COMPILED_MAX_ROWS` or with ``compiled=False``
        (cross-validation folds: a booster predicted once is not worth compiling)."""
        x = self._features(inputs)
        if len(x) == 0:  # XGBoost rejects empty input; an empty frame is common
            shape = (0,) if len(self.target_names) == 1 else (0, len(self.target_names))
            return self._decode(inputs, np.zeros(shape))
        x32 = np.ascontiguousarray(x, dtype=np.float32)
        trees = self._compile(booster)[1] if compiled and len(x) <= COMPILED_MAX_ROWS else None
        if trees is not None and x32.shape[1] == trees.num_feature:
            raw = trees.predict(x32)
        else:  # a large batch, or another column count (XGBoost reports it as it always has)
            raw = booster.inplace_predict(x32, validate_features=False)
        return self._decode(inputs, np.asarray(raw, dtype=np.float64))

    def _require(self) -> xgb.Booster:
        if self.booster is None:
            raise ModelError(f"{self.kind} model: not fitted or loaded yet")
        return self.booster

    def _fit(self, inputs: tuple[np.ndarray, ...], truth: np.ndarray) -> None:
        self.booster = self._train(inputs, truth)
        self.metadata = {
            "format": FORMAT_VERSION,
            "kind": self.kind,
            **self._definition(),
            "rig": _rig_dict(self.rig),
            "fitted": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "n_samples": int(len(truth)),
            "params": self.params,
            "num_rounds": self.num_rounds,
            "xgboost": xgb.__version__,
        }

    def _cross_validate(
        self, inputs: tuple[np.ndarray, ...], truth: np.ndarray, k: int, seed: int
    ) -> CrossValidation:
        n = len(truth)
        if not 2 <= k <= n:
            raise ConfigError(f"{self.kind} model: expected 2 <= k <= {n} folds, got k={k}")
        order = np.random.default_rng(seed).permutation(n)
        folds = np.array_split(order, k)
        maes, mses = [], []
        truth2 = truth.reshape(n, -1)
        for test in folds:
            train = np.setdiff1d(order, test, assume_unique=True)
            booster = self._train(tuple(a[train] for a in inputs), truth[train])
            held_out = tuple(a[test] for a in inputs)
            pred = self._predict_with(booster, held_out, compiled=False).reshape(len(test), -1)
            err = pred - truth2[test]
            # NaN predictions (invalid inputs) are excluded, as they are from estimates.
            maes.append(np.nanmean(np.abs(err), axis=0))
            mses.append(np.nanmean(err**2, axis=0))
        self.last_cv = CrossValidation(
            targets=self.target_names,
            fold_sizes=tuple(len(f) for f in folds),
            mae=np.array(maes),
            mse=np.array(mses),
        )
        return self.last_cv

    def save(self, path: str | Path) -> Path:
        """Write the model as XGBoost JSON (``.json``) with our metadata attribute, atomically:
        a failure or a crash leaves either the old file or the new one (see :func:`save_models`)."""
        return save_models([(self, path)])[0]

    def _write(self, path: Path) -> None:
        """Serialise to ``path`` (XGBoost picks JSON by the ``.json`` suffix)."""
        booster = self._require()
        meta = dict(self.metadata)
        if self.last_cv is not None:
            meta["cross_validation"] = self.last_cv.to_dict()
        booster.set_attr(**{ATTR: json.dumps(meta)})
        booster.save_model(str(path))

    @classmethod
    def load(
        cls: type[_M], path: str | Path, *, rig: StereoRig | None = None, rtol: float = 0.01
    ) -> _M:
        """Read a model saved by :meth:`save`. Raises :class:`~stereoviz.errors.ModelError` for
        a missing, unreadable or foreign file (or the other kind of model); warns
        (:class:`ModelWarning`) when ``rig`` differs from the fitted rig by more than ``rtol``."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: {cls.kind} model file not found")
        try:
            booster = xgb.Booster(model_file=str(path))
        except xgb.core.XGBoostError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ModelError(f"{path}: not a readable XGBoost model ({first[:160]})") from None
        raw = booster.attr(ATTR)
        if raw is None:
            raise ModelError(
                f"{path}: expected a stereoviz {cls.kind} model, found an XGBoost "
                f"model without the {ATTR!r} metadata attribute"
            )
        try:
            meta = json.loads(raw)
            fitted_rig = StereoRig(**meta["rig"])
        except (ValueError, TypeError, KeyError) as exc:
            raise ModelError(f"{path}: malformed {ATTR!r} metadata ({exc})") from None
        if meta.get("kind") != cls.kind:
            raise ModelError(
                f"{path}: expected a {cls.kind} model, found kind {meta.get('kind')!r}"
            )
        if meta.get("format", 0) > FORMAT_VERSION:
            raise ModelError(
                f"{path}: model format {meta['format']} is newer than this stereoviz "
                f"understands ({FORMAT_VERSION})"
            )
        model = cls._from_metadata(fitted_rig, meta)
        booster.set_param({"nthread": 1})
        model.booster = booster
        model.metadata = meta
        model.path = path
        model._compile(booster)  # at load, not in the first frame
        if rig is not None:
            model.check_rig(rig, rtol=rtol, source=str(path))
        return model

    @classmethod
    def _from_metadata(cls: type[_M], rig: StereoRig, meta: dict[str, Any]) -> _M:
        return cls(
            rig, params=meta.get("params"), num_rounds=meta.get("num_rounds", DEFAULT_ROUNDS)
        )

    def check_rig(self, rig: StereoRig, *, rtol: float = 0.01, source: str | None = None) -> bool:
        """Warn (:class:`ModelWarning`) and return False when ``rig`` is not the rig the model
        was fitted for (focal length, baseline or resolution off by more than ``rtol``)."""
        diffs = self.rig.differences(rig, rtol=rtol)
        if diffs:
            where = source or self.path or f"{self.kind} model"
            warnings.warn(
                f"{where}: {self.kind} model was fitted for another stereo rig "
                f"({'; '.join(diffs)}, fitted vs this recording); its estimates will be biased "
                "— refit it for this rig",
                ModelWarning,
                stacklevel=3,
            )
            return False
        return True


class DepthModel(_BoostedModel):
    """Depth Z (metres, optical axis) from the Eq. 1 disparity D (pixels), for one rig.

    ``predict`` gives NaN for non-positive or non-finite disparities.
    """

    kind = "depth"
    feature_names = ("D", "D^2", "D^3", "D^4", "D^5")
    target_names = ("depth_m",)

    def __init__(
        self,
        rig: StereoRig,
        *,
        degree: int = 5,
        params: dict[str, Any] | None = None,
        num_rounds: int = DEFAULT_ROUNDS,
    ) -> None:
        super().__init__(rig, params=params, num_rounds=num_rounds)
        polynomial_features(1.0, degree)  # validates the degree
        self.degree = int(degree)

    @classmethod
    def _from_metadata(cls, rig: StereoRig, meta: dict[str, Any]) -> DepthModel:
        return cls(
            rig,
            degree=int(meta.get("degree", 5)),
            params=meta.get("params"),
            num_rounds=int(meta.get("num_rounds", DEFAULT_ROUNDS)),
        )

    def _definition(self) -> dict[str, Any]:
        return {
            "features": [f"D^{k}" if k > 1 else "D" for k in range(1, self.degree + 1)],
            "feature_definition": "polynomial features [D, D^2, ..., D^degree] of the Eq. 1 "
            "disparity D = mean of the 4 corner offsets x_left - x_right, pixels",
            "degree": self.degree,
            "target": "c = Z * D / (fx * B); depth Z = c * fx * B / D, metres",
        }

    def _features(self, inputs: tuple[np.ndarray, ...]) -> np.ndarray:
        return polynomial_features(inputs[0], self.degree)

    def _encode(self, inputs: tuple[np.ndarray, ...], truth: np.ndarray) -> np.ndarray:
        d = inputs[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            c = truth * d / self.rig.focal_baseline
        return np.where((d > 0) & (truth > 0), c, np.nan)

    def _decode(self, inputs: tuple[np.ndarray, ...], raw: np.ndarray) -> np.ndarray:
        d = inputs[0]
        valid = np.isfinite(d) & (d > 0)
        return np.where(valid, raw * self.rig.focal_baseline / np.where(valid, d, 1.0), np.nan)

    def fit(self, disparity: np.ndarray, depth_m: np.ndarray) -> DepthModel:
        """Fit on (N,) disparities (pixels) and (N,) true depths (metres); returns self."""
        d, z = _column(disparity), _column(depth_m)
        _same_length(self.kind, d=d, depth=z)
        self._fit((d,), z)
        return self

    def predict(self, disparity: np.ndarray) -> np.ndarray:
        """(N,) depths in metres for (N,) disparities in pixels, one batched call."""
        return self._predict_with(self._require(), (_column(disparity),))

    def cross_validate(
        self, disparity: np.ndarray, depth_m: np.ndarray, *, k: int = 5, seed: int = 0
    ) -> CrossValidation:
        """k-fold CV with this model's settings (the fitted booster is left as it is)."""
        d, z = _column(disparity), _column(depth_m)
        _same_length(self.kind, d=d, depth=z)
        return self._cross_validate((d,), z, k, seed)


class SizeModel(_BoostedModel):
    """Real width and height (metres) from depth (metres) and box width/height (pixels).

    ``predict`` gives NaN rows where depth or box size is not positive.
    """

    kind = "size"
    feature_names = ("depth_m", "width_px", "height_px")
    target_names = ("width_m", "height_m")

    def _definition(self) -> dict[str, Any]:
        return {
            "features": list(self.feature_names),
            "feature_definition": "depth Z (metres, optical axis), left box width and height "
            "(pixels)",
            "target": "k_w = W * fx / (w_px * Z), k_h = H * fy / (h_px * Z); "
            "W = k_w * w_px * Z / fx, H = k_h * h_px * Z / fy, metres",
        }

    def _features(self, inputs: tuple[np.ndarray, ...]) -> np.ndarray:
        return np.stack(inputs, axis=1)

    def _pinhole(self, inputs: tuple[np.ndarray, ...]) -> np.ndarray:
        z, w, h = inputs
        valid = (z > 0) & (w > 0) & (h > 0) & np.isfinite(z + w + h)
        ph = np.stack([w * z / self.rig.fx, h * z / self.rig.fy], axis=1)
        return np.where(valid[:, None], ph, np.nan)

    def _encode(self, inputs: tuple[np.ndarray, ...], truth: np.ndarray) -> np.ndarray:
        return truth / self._pinhole(inputs)

    def _decode(self, inputs: tuple[np.ndarray, ...], raw: np.ndarray) -> np.ndarray:
        return raw.reshape(-1, 2) * self._pinhole(inputs)

    def fit(
        self,
        depth_m: np.ndarray,
        width_px: np.ndarray,
        height_px: np.ndarray,
        width_m: np.ndarray,
        height_m: np.ndarray,
    ) -> SizeModel:
        """Fit on (N,) depths, box widths/heights in pixels and true widths/heights in
        metres; returns self."""
        cols = [_column(a) for a in (depth_m, width_px, height_px, width_m, height_m)]
        _same_length(self.kind, **dict(zip(("depth", "w_px", "h_px", "w", "h"), cols, strict=True)))
        self._fit(tuple(cols[:3]), np.stack(cols[3:], axis=1))
        return self

    def predict(
        self, depth_m: np.ndarray, width_px: np.ndarray, height_px: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N,) widths and (N,) heights in metres, one batched call."""
        cols = tuple(_column(a) for a in (depth_m, width_px, height_px))
        _same_length(self.kind, depth=cols[0], w_px=cols[1], h_px=cols[2])
        out = self._predict_with(self._require(), cols)
        return out[:, 0], out[:, 1]

    def cross_validate(
        self,
        depth_m: np.ndarray,
        width_px: np.ndarray,
        height_px: np.ndarray,
        width_m: np.ndarray,
        height_m: np.ndarray,
        *,
        k: int = 5,
        seed: int = 0,
    ) -> CrossValidation:
        """k-fold CV with this model's settings; scores per target (width, height)."""
        cols = [_column(a) for a in (depth_m, width_px, height_px, width_m, height_m)]
        _same_length(self.kind, **dict(zip(("depth", "w_px", "h_px", "w", "h"), cols, strict=True)))
        return self._cross_validate(tuple(cols[:3]), np.stack(cols[3:], axis=1), k, seed)


# --------------------------------------------------------------------------------------------
# Saving several models together
# --------------------------------------------------------------------------------------------


def _temp_beside(target: Path, tag: str) -> Path:
    """An empty, hidden, uniquely named file in ``target``'s folder (same file system, so
    ``os.replace`` onto ``target`` is atomic), ending in ``.json`` as XGBoost needs."""
    fd, path = mkstemp_beside(target, suffix=f".{tag}{target.suffix}")
    os.close(fd)
    return path


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def _fsync_dir(folder: Path) -> None:
    # Makes the renames themselves durable; not every platform lets a folder be opened.
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _keep_old(target: Path) -> Path | None:
    """A copy of an existing ``target`` beside it, to put back if a later rename fails: a hard
    link (no bytes copied, ``target`` stays in place), else a byte copy."""
    if not target.exists():
        return None
    backup = _temp_beside(target, "old")
    try:
        backup.unlink()
        try:
            os.link(target, backup)
        except OSError:  # file systems without hard links
            shutil.copy2(target, backup)
    except BaseException:
        backup.unlink(missing_ok=True)
        raise
    return backup


def save_models(items: Sequence[tuple[_BoostedModel, str | Path]]) -> list[Path]:
    """Write each ``(model, path)`` so that the set lands together, e.g. a depth model and the
    size model fitted with it.

    Every model is first written to a hidden temporary file beside its target and flushed to
    disk; only when all are written are they renamed into place (``os.replace``, atomic per
    file). Any error — a failed write, a full disk, a failed rename, an interrupt — removes the
    temporary files and puts back every target already replaced, so existing files are left
    byte-identical. (A power cut between two renames can still leave one new and one old file:
    POSIX has no multi-file rename.) Returns the target paths, in order.
    """
    targets: list[Path] = []
    for model, p in items:
        path = Path(p)
        if path.suffix != ".json":
            raise ConfigError(f"{path}: expected a .json model file name (XGBoost JSON format)")
        if path.exists() and path.is_dir():
            raise ConfigError(f"{path}: expected a model file name, found a folder")
        model._require()
        targets.append(path)
    if len(set(t.resolve() for t in targets)) != len(targets):
        raise ConfigError(f"{', '.join(map(str, targets))}: expected one file name per model")
    temps: list[Path] = []
    backups: list[tuple[Path, Path | None]] = []  # (target, its old bytes) once replaced
    try:
        for (model, _), target in zip(items, targets, strict=True):
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = _temp_beside(target, "tmp")
            temps.append(tmp)
            model._write(tmp)
            _fsync_file(tmp)
        for tmp, target in zip(temps, targets, strict=True):
            old = _keep_old(target)
            try:
                os.replace(tmp, target)
            except BaseException:
                if old is not None:
                    old.unlink(missing_ok=True)
                raise
            backups.append((target, old))
    except BaseException:
        # Best effort: one failed restore must not stop the others or hide the first error.
        for target, old in reversed(backups):
            try:
                if old is not None:
                    os.replace(old, target)
                else:
                    target.unlink(missing_ok=True)
            except OSError:
                pass
        for tmp in temps:
            tmp.unlink(missing_ok=True)
        raise
    for _, old in backups:
        if old is not None:
            old.unlink(missing_ok=True)
    for folder in {t.parent for t in targets}:
        _fsync_dir(folder)
    return targets


def _same_length(kind: str, **arrays: np.ndarray) -> None:
    lengths = {name: len(a) for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise ConfigError(f"{kind} model: expected inputs of one length, got {lengths}")
