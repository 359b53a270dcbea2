"""How good are the depth and size estimates? Detection + estimation on a recording with ground
truth, scored per range bin for each method — what ``stereoviz evaluate`` prints.

Which objects count: those whose true box is in both images, not cut by the image border and at
most ``max_occlusion`` hidden in either (their boxes show the whole object, so box disparity and
size are meaningful); ``include_truncated`` counts those cut by the border as well (the depth of
an object the robot is close to matters; their boxes show part of it, so size errors grow).
Truth: the object's centre in the left optical frame (depth = its z), its width across the line
of sight and its height (:mod:`stereoviz.models.ground_truth`).

Detections are matched to true boxes per image (same class, IoU >= ``iou_threshold``, one-to-one
by ``linear_sum_assignment``). *Recall*: counted objects whose true box a detection matched;
*pairing rate*: counted objects detected in the left image whose detection got a right partner
(and *pairing accuracy*: the partner is the same object). With ``boxes="gt"`` the true boxes are
the detections, isolating the estimation error from the detector's.

Metrics per bin of true depth (``RANGE_BINS``, metres): count, depth MAE, MSE and MAE/Z, width
and height MAE. The issue's targets are checked by :func:`check_targets`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from stereoviz.errors import ConfigError
from stereoviz.types import BoxAnnotation, Detection

__all__ = [
    "METHODS",
    "RANGE_BINS",
    "BinMetrics",
    "EvaluationReport",
    "MethodSamples",
    "TargetCheck",
    "bin_metrics",
    "box_iou",
    "check_targets",
    "evaluate_recording",
    "match_boxes",
    "range_metrics",
    "write_plots",
]

RANGE_BINS: tuple[tuple[float, float], ...] = ((0, 1), (1, 2), (2, 4), (4, 7), (7, 12))
METHODS = ("analytic", "xgboost", "refined")
LEARNED = ("xgboost", "refined")


# --------------------------------------------------------------------------------------------
# Pure numbers
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BinMetrics:
    """Errors of the estimates whose true depth lies in ``[lo, hi)`` metres. ``depth_mae``,
    ``width_mae``, ``height_mae`` metres; ``depth_mse`` m²; ``depth_rel_mae``: mean |ΔZ|/Z.
    NaN where ``count`` is 0 (or no size truth)."""

    lo: float
    hi: float
    count: int
    depth_mae: float
    depth_mse: float
    depth_rel_mae: float
    width_mae: float
    height_mae: float

    def to_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in
                self.__dict__.items()}  # fmt: skip


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def range_metrics(
    true_depth: np.ndarray,
    est_depth: np.ndarray,
    true_width: np.ndarray,
    est_width: np.ndarray,
    true_height: np.ndarray,
    est_height: np.ndarray,
    lo: float,
    hi: float,
) -> BinMetrics:
    """:class:`BinMetrics` of the rows with ``lo <= true_depth < hi``. All inputs (N,) float,
    metres."""
    z = np.asarray(true_depth, dtype=np.float64)
    m = (z >= lo) & (z < hi)
    e = np.asarray(est_depth, dtype=np.float64)[m] - z[m]
    ew = np.asarray(est_width, dtype=np.float64)[m] - np.asarray(true_width, dtype=np.float64)[m]
    eh = np.asarray(est_height, dtype=np.float64)[m] - np.asarray(true_height, dtype=np.float64)[m]
    return BinMetrics(
        lo=float(lo),
        hi=float(hi),
        count=int(m.sum()),
        depth_mae=_nanmean(np.abs(e)),
        depth_mse=_nanmean(e**2),
        depth_rel_mae=_nanmean(np.abs(e) / z[m]),
        width_mae=_nanmean(np.abs(ew)),
        height_mae=_nanmean(np.abs(eh)),
    )


def bin_metrics(
    true_depth: np.ndarray,
    est_depth: np.ndarray,
    true_width: np.ndarray,
    est_width: np.ndarray,
    true_height: np.ndarray,
    est_height: np.ndarray,
    bins: Sequence[tuple[float, float]] = RANGE_BINS,
) -> list[BinMetrics]:
    """:func:`range_metrics` for each ``(lo, hi)`` of ``bins``."""
    args = (true_depth, est_depth, true_width, est_width, true_height, est_height)
    return [range_metrics(*args, lo, hi) for lo, hi in bins]


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) intersection over union of (N, 4) and (M, 4) (x1, y1, x2, y2) pixel boxes."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    iw = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def match_boxes(
    detections: Sequence[Detection], truth: Sequence[BoxAnnotation], iou_threshold: float = 0.5
) -> dict[int, int]:
    """Detection index → true-box index, one-to-one, same class and IoU >= ``iou_threshold``,
    maximising the total IoU (``linear_sum_assignment``)."""
    if not detections or not truth:
        return {}
    iou = box_iou(np.array([d.box for d in detections]), np.array([t.box for t in truth]))
    same = np.array([[d.class_name == t.class_name for t in truth] for d in detections])
    score = np.where(same & (iou >= iou_threshold), iou, 0.0)
    rows, cols = linear_sum_assignment(-score)
    return {int(i): int(j) for i, j in zip(rows, cols, strict=True) if score[i, j] > 0}


@dataclass
class MethodSamples:
    """Per method, one row per counted object-frame it estimated: true and estimated depth,
    width and height (metres), class, and how the depth was found (``ObjectEstimate.method``)."""

    rows: list[tuple[float, float, float, float, float, float]] = field(default_factory=list)
    class_name: list[str] = field(default_factory=list)
    how: list[str] = field(default_factory=list)

    def add(self, truth: Any, est: Any) -> None:
        self.rows.append(
            (truth.depth_m, est.depth_m, truth.width_m, est.width_m, truth.height_m, est.height_m)
        )
        self.class_name.append(truth.class_name)
        self.how.append(est.method)

    def columns(self) -> tuple[np.ndarray, ...]:
        """(true depth, est depth, true width, est width, true height, est height), (N,)."""
        a = np.asarray(self.rows, dtype=np.float64).reshape(-1, 6)
        return tuple(a[:, k] for k in range(6))

    def __len__(self) -> int:
        return len(self.rows)


@dataclass(frozen=True)
class TargetCheck:
    """One target of the issue for one method: ``value`` against ``limit`` (``unit``);
    ``passed`` None when there were no samples to judge."""

    name: str
    method: str
    value: float
    limit: float
    unit: str
    passed: bool | None

    def to_dict(self) -> dict[str, Any]:
        v = None if math.isnan(self.value) else self.value
        return {**self.__dict__, "value": v}


def check_targets(samples: dict[str, MethodSamples], min_count: int = 3) -> list[TargetCheck]:
    """The issue's targets for the learned methods: depth MAE <= 2 cm within 0.5–4 m; mean
    |ΔZ|/Z <= 1.5 % within 4–10 m; width and height MAE <= 2 cm within 4 m; depth MAE below
    analytic in every range bin where both have at least ``min_count`` samples."""
    out = []

    def check(name: str, method: str, value: float, limit: float, unit: str) -> None:
        ok = None if math.isnan(value) else bool(value <= limit)
        out.append(TargetCheck(name, method, value, limit, unit, ok))

    analytic = samples.get("analytic")
    base = bin_metrics(*analytic.columns()) if analytic is not None else None
    for method in LEARNED:
        s = samples.get(method)
        if s is None:
            continue
        cols = s.columns()
        near = range_metrics(*cols, 0.5, 4.0)
        far = range_metrics(*cols, 4.0, 10.0)
        close = range_metrics(*cols, 0.0, 4.0)
        check("depth MAE 0.5-4 m", method, near.depth_mae, 0.02, "m")
        check("depth MAE/Z 4-10 m", method, far.depth_rel_mae, 0.015, "")
        check("width MAE 0-4 m", method, close.width_mae, 0.02, "m")
        check("height MAE 0-4 m", method, close.height_mae, 0.02, "m")
        if base is not None:
            mine = bin_metrics(*cols)
            pairs = [
                (m.depth_mae, b.depth_mae)
                for m, b in zip(mine, base, strict=True)
                if m.count >= min_count and b.count >= min_count
            ]
            worse = sum(1 for m, b in pairs if not m < b)
            # value = bins where analytic is not beaten; limit 0.
            out.append(
                TargetCheck(
                    f"bins not better than analytic (of {len(pairs)})",
                    method,
                    float(worse) if pairs else math.nan,
                    0.0,
                    "",
                    (worse == 0) if pairs else None,
                )
            )
    return out


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------


@dataclass
class EvaluationReport:
    """Everything ``stereoviz evaluate`` prints (``format``) or writes (``to_dict``)."""

    source: str
    boxes: str  # "detector" | "gt"
    detector: str | None
    models: str
    frames: int
    objects: int
    max_occlusion: float
    samples: dict[str, MethodSamples]
    detection: dict[str, Any]
    pairing: dict[str, Any]
    false_estimates: dict[str, int]
    bins: Sequence[tuple[float, float]] = RANGE_BINS
    include_truncated: bool = False

    def metrics(self) -> dict[str, list[BinMetrics]]:
        return {m: bin_metrics(*s.columns(), bins=self.bins) for m, s in self.samples.items()}

    def overall(self) -> dict[str, BinMetrics]:
        lo, hi = self.bins[0][0], self.bins[-1][1]
        return {m: range_metrics(*s.columns(), lo, hi) for m, s in self.samples.items()}

    def targets(self) -> list[TargetCheck]:
        return check_targets(self.samples)

    def per_class(self) -> dict[str, dict[str, BinMetrics]]:
        """Class → method → :class:`BinMetrics` over the whole range (which objects the
        estimates suit: box-shaped ones are the hard ones)."""
        lo, hi = self.bins[0][0], self.bins[-1][1]
        out: dict[str, dict[str, BinMetrics]] = {}
        for m, s in self.samples.items():
            cols, names = s.columns(), np.asarray(s.class_name)
            for c in sorted(set(s.class_name)):
                k = names == c
                out.setdefault(c, {})[m] = range_metrics(*(a[k] for a in cols), lo, hi)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "recording": self.source,
            "boxes": self.boxes,
            "detector": self.detector,
            "models": self.models,
            "frames": self.frames,
            "objects": self.objects,
            "max_occlusion": self.max_occlusion,
            "include_truncated": self.include_truncated,
            "detection": self.detection,
            "pairing": self.pairing,
            "false_estimates": self.false_estimates,
            "coverage": {m: _ratio(len(s), self.objects) for m, s in self.samples.items()},
            "bins": {m: [b.to_dict() for b in v] for m, v in self.metrics().items()},
            "overall": {m: b.to_dict() for m, b in self.overall().items()},
            "targets": [t.to_dict() for t in self.targets()],
            "classes": {
                c: {m: b.to_dict() for m, b in v.items()} for c, v in self.per_class().items()
            },
        }

    def format(self) -> str:
        lines = [f"{self.source}: {self.frames} frames, models {self.models}"]
        if self.boxes == "gt":
            lines.append(
                "boxes: GROUND TRUTH (--boxes gt): the detector is not run, so these figures "
                "isolate the estimation error"
            )
        else:
            lines.append(f"boxes: detector {self.detector}")
        cut = "cut by the border or not" if self.include_truncated else "not truncated"
        lines.append(
            f"counted objects: {self.objects} object-frames (true box in both images, {cut}, "
            f"occlusion <= {self.max_occlusion:g})"
        )
        det = self.detection
        if self.boxes != "gt":
            lines.append(
                f"detection: recall left {_pct(det['recall_left'])} ({det['found_left']}/"
                f"{self.objects}), right {_pct(det['recall_right'])} ({det['found_right']}/"
                f"{self.objects}); precision left {_pct(det['precision_left'])}, right "
                f"{_pct(det['precision_right'])} (IoU >= {det['iou_threshold']:g})"
            )
        p = self.pairing
        lines.append(
            f"pairing: {_pct(p['rate'])} of left-detected objects got a right partner "
            f"({p['paired']}/{p['detected']}); {_pct(p['accuracy'])} of those are the same object"
        )
        cov = ", ".join(
            f"{m} {_pct(_ratio(len(s), self.objects))}" for m, s in self.samples.items()
        )
        lines += [f"estimated: {cov}", ""]
        lines.append(
            f"{'method':<9} {'range':>8} {'n':>6} {'depth MAE':>10} {'depth MSE':>10} "
            f"{'MAE/Z':>7} {'width MAE':>10} {'height MAE':>11}"
        )
        metrics, overall = self.metrics(), self.overall()
        for m, bins in metrics.items():
            for b in [*bins, overall[m]]:
                rng = "all" if b is overall[m] else f"{b.lo:g}-{b.hi:g} m"
                lines.append(
                    f"{m:<9} {rng:>8} {b.count:6d} {_m(b.depth_mae, 10)} {_m(b.depth_mse, 10, 5)} "
                    f"{_p(b.depth_rel_mae, 7)} {_m(b.width_mae, 10)} {_m(b.height_mae, 11)}"
                )
            lines.append("")
        per_class = self.per_class()
        if per_class:
            names = list(self.samples)
            lines.append(
                f"{'class':<11} {'n':>6} " + " ".join(f"{'MAE/Z ' + m:>16}" for m in names)
                + f" {'width MAE':>10} {'height MAE':>11}   ({names[-1]})"
            )  # fmt: skip
            for c, v in per_class.items():
                # A class can be missing for a method (no estimate of it passed that method).
                last = v.get(names[-1]) or next(iter(v.values()))
                rel = " ".join(
                    _p(v[m].depth_rel_mae, 16) if m in v else f"{'-':>16}" for m in names
                )
                lines.append(
                    f"{c:<11} {last.count:6d} {rel} {_m(last.width_mae, 10)} "
                    f"{_m(last.height_mae, 11)}"
                )
            lines.append("")
        lines.append("targets:")
        for t in self.targets():
            mark = {True: "PASS", False: "FAIL", None: "n/a "}[t.passed]
            val = "no samples" if math.isnan(t.value) else _fmt_target(t.value, t.unit)
            miss = ""
            if t.passed is False:
                miss = (
                    f"  (missed by {t.value - t.limit:.4f} m)"
                    if t.unit == "m"
                    else f"  (missed by {_fmt_target(t.value - t.limit, t.unit)})"
                )
            lines.append(
                f"  {mark}  {t.method:<8} {t.name:<38} <= {_fmt_target(t.limit, t.unit):>8}: "
                f"{val}{miss}"
            )
        return "\n".join(lines)


def _ratio(a: int, b: int) -> float:
    return a / b if b else math.nan


def _pct(x: float) -> str:
    return "-" if x is None or math.isnan(x) else f"{100 * x:.1f} %"


def _m(x: float, w: int, prec: int = 4) -> str:
    return f"{'-':>{w}}" if math.isnan(x) else f"{x:{w}.{prec}f}"


def _p(x: float, w: int) -> str:
    return f"{'-':>{w}}" if math.isnan(x) else f"{100 * x:{w - 2}.2f} %"


def _fmt_target(v: float, unit: str) -> str:
    if unit == "m":
        return f"{v:.4f} m"
    if v < 1 and v != 0:
        return f"{100 * v:.2f} %"
    return f"{v:g}"


# --------------------------------------------------------------------------------------------
# Running it on a recording
# --------------------------------------------------------------------------------------------


def _gt_detections(boxes: Sequence[BoxAnnotation], ids: dict[str, int]) -> list[Detection]:
    out = []
    for b in boxes:
        cid = ids.setdefault(b.class_name, len(ids))
        out.append(Detection(cid, b.class_name, 1.0, tuple(float(v) for v in b.box)))  # type: ignore[arg-type]
    return out


def evaluate_recording(
    path: str | Path | Sequence[str | Path],
    *,
    model_dir: str | Path | None = None,
    boxes: str = "detector",
    detector: Any = None,
    every: int = 1,
    max_frames: int | None = None,
    max_occlusion: float = 0.3,
    iou_threshold: float = 0.5,
    methods: Sequence[str] = METHODS,
    progress: Callable[[int], None] | None = None,
    include_truncated: bool = False,
    estimator_options: dict[str, Any] | None = None,
) -> EvaluationReport:
    """Run detection (or take the true boxes, ``boxes="gt"``) and each estimation method on
    every ``every``-th frame of a recording with ground truth (or of several, scored together);
    score against the truth. ``max_frames`` applies per recording.

    ``include_truncated``: count objects cut by the image border too. ``estimator_options``:
    keyword arguments for every method's :class:`~stereoviz.models.estimator.Estimator` (e.g.
    ``border_margin_px=None``, to score a configuration).

    ``model_dir``: depth/size models (default: the shipped ones); ``detector``: a
    :class:`~stereoviz.models.detector.Detector` (default: the shipped one, when
    ``boxes="detector"``). Raises RecordingError for a recording without ground truth and
    ModelError for missing models.
    """
    from stereoviz.models.estimator import Estimator, default_model_dir, load_models
    from stereoviz.models.ground_truth import ground_truth_frames, is_truncated

    if boxes not in ("detector", "gt"):
        raise ConfigError(f"boxes: expected 'detector' or 'gt', got {boxes!r}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ConfigError(f"methods: expected some of {METHODS}, got {list(methods)}")
    paths = [Path(path)] if isinstance(path, (str, Path)) else [Path(p) for p in path]
    if not paths:
        raise ConfigError("evaluate: expected at least one recording, got none")
    from stereoviz.io.mcap_reader import Recording

    for p in paths:  # fail on a bad path before the (slower) model and detector loading
        Recording(p).close()
    depth_model, size_model = load_models(model_dir)
    models = {"depth_model": depth_model, "size_model": size_model}
    opts = dict(estimator_options or {})
    if boxes == "gt":
        # True boxes reach the border exactly where the image cuts the object (a detector's
        # fall a few pixels short of it: the estimator's default margin is for those).
        opts.setdefault("border_margin_px", 1.0)
    estimators = {
        "analytic": Estimator(method="analytic", **opts),
        # The rig is checked here once per rig, not by each estimator.
        "xgboost": Estimator(method="xgboost", on_rig_mismatch="ignore", **models, **opts),
        "refined": Estimator(
            method="refined",
            on_rig_mismatch="ignore",
            **opts,
            # True boxes are integer pixel extents: each edge ±0.5 px uniform, so the Eq. 1
            # disparity (two edge offsets averaged) has σ = 1/√12 px.
            box_disparity_sigma_px=1 / math.sqrt(12) if boxes == "gt" else 0.5,
            **models,
        ),
    }
    estimators = {m: estimators[m] for m in METHODS if m in methods}
    if boxes == "detector" and detector is None:
        from stereoviz.models.detector import Detector

        detector = Detector()
    samples = {m: MethodSamples() for m in estimators}
    false_est = dict.fromkeys(estimators, 0)
    counts = dict.fromkeys(
        ("objects", "found_left", "found_right", "dets_left", "dets_right", "tp_left",
         "tp_right", "detected", "paired", "paired_right"), 0)  # fmt: skip
    ids: dict[str, int] = {}
    frames = 0
    truth_frames = (
        tf for p in paths for tf in ground_truth_frames(p, every=every, max_frames=max_frames)
    )
    checked = set()
    for tf in truth_frames:
        frames += 1
        rig, stereo = tf.rig, tf.frame.stereo
        if rig not in checked:
            checked.add(rig)
            for model in (depth_model, size_model):
                if model is not None:
                    model.check_rig(rig)
        right_gt = {b.object_id: b for b in tf.gt_right}
        counted: set[int] = set()
        for b in tf.gt_left:
            rb, truth = right_gt.get(b.object_id), tf.truths.get(b.object_id)
            if rb is None or truth is None or truth.depth_m <= 0:
                continue
            if max(b.occlusion, rb.occlusion) > max_occlusion:
                continue
            if not include_truncated and (
                is_truncated(b.box, rig.width, rig.height)
                or is_truncated(rb.box, rig.width, rig.height)
            ):
                continue
            counted.add(b.object_id)
        if boxes == "gt":
            left, right = _gt_detections(tf.gt_left, ids), _gt_detections(tf.gt_right, ids)
            lmap, rmap = {i: i for i in range(len(left))}, {j: j for j in range(len(right))}
        else:
            left, right = detector.detect_pair(stereo.left.data, stereo.right.data)
            lmap = match_boxes(left, tf.gt_left, iou_threshold)
            rmap = match_boxes(right, tf.gt_right, iou_threshold)
        left_oid = {i: tf.gt_left[g].object_id for i, g in lmap.items()}
        right_oid = {j: tf.gt_right[g].object_id for j, g in rmap.items()}
        counts["objects"] += len(counted)
        counts["found_left"] += len(counted & set(left_oid.values()))
        counts["found_right"] += len(counted & set(right_oid.values()))
        counts["dets_left"] += len(left)
        counts["dets_right"] += len(right)
        counts["tp_left"] += len(lmap)
        counts["tp_right"] += len(rmap)
        match = None
        for m, est in estimators.items():
            fe = est.estimate(
                left,
                right,
                stereo.left_info,
                stereo.right_info,
                left_image=stereo.left.data,
                right_image=stereo.right.data,
                fixed_from_camera=tf.fixed_from_camera,
            )
            match = match or fe.match
            for obj, i in zip(fe.objects, fe.left_indices, strict=True):
                oid = left_oid.get(i)
                if oid is None:
                    false_est[m] += 1  # an estimate of something that is not there
                elif oid in counted:
                    samples[m].add(tf.truths[oid], obj)
        if match is not None:
            partner = dict(match.pairs)
            for i, oid in left_oid.items():
                if oid not in counted:
                    continue
                counts["detected"] += 1
                if i in partner:
                    counts["paired"] += 1
                    counts["paired_right"] += int(right_oid.get(partner[i]) == oid)
        if progress is not None:
            progress(frames)
    source = ", ".join(str(p) for p in paths)
    if frames == 0:
        raise ConfigError(f"{source}: no frames with ground truth to evaluate")
    c = counts
    detection = {
        "iou_threshold": iou_threshold,
        "found_left": c["found_left"],
        "found_right": c["found_right"],
        "recall_left": _ratio(c["found_left"], c["objects"]),
        "recall_right": _ratio(c["found_right"], c["objects"]),
        "precision_left": _ratio(c["tp_left"], c["dets_left"]),
        "precision_right": _ratio(c["tp_right"], c["dets_right"]),
        "detections_left": c["dets_left"],
        "detections_right": c["dets_right"],
    }
    pairing = {
        "detected": c["detected"],
        "paired": c["paired"],
        "rate": _ratio(c["paired"], c["detected"]),
        "accuracy": _ratio(c["paired_right"], c["paired"]),
    }
    return EvaluationReport(
        source=source,
        boxes=boxes,
        detector=None if detector is None else str(getattr(detector, "path", detector)),
        models=str(Path(model_dir) if model_dir is not None else default_model_dir()),
        frames=frames,
        objects=c["objects"],
        max_occlusion=max_occlusion,
        samples=samples,
        detection=detection,
        pairing=pairing,
        false_estimates=false_est,
        include_truncated=include_truncated,
    )


# --------------------------------------------------------------------------------------------
# Figures (the paper's Fig. 3)
# --------------------------------------------------------------------------------------------


def write_plots(report: EvaluationReport, out_dir: str | Path) -> list[Path]:
    """``depth.png``: estimated vs true depth, one panel per method, with y = x;
    ``size_error.png``: width (top row) and height (bottom row) error vs true depth, one panel
    per method. Returns the paths."""
    from stereoviz.models.plots import METHOD_COLOURS, Series, hstack, save_png, scatter_panel

    out = Path(out_dir)
    zmax = max(report.bins[-1][1], 1.0)
    panels = []
    for m, s in report.samples.items():
        tz, ez = s.columns()[:2]
        panels.append(
            scatter_panel(
                [Series(tz, ez, METHOD_COLOURS[m], m)],
                title=f"{m}: estimated vs true depth",
                xlabel="true depth (m)",
                ylabel="estimated depth (m)",
                xlim=(0.0, zmax),
                ylim=(0.0, zmax),
                diagonal=True,
            )
        )
    paths = [save_png(out / "depth.png", hstack(panels))]
    rows = []
    for k, what in ((2, "width"), (4, "height")):
        errors = {}
        for m, s in report.samples.items():
            cols = s.columns()
            errors[m] = (cols[0], cols[k + 1] - cols[k])
        finite = np.concatenate([e[np.isfinite(e)] for _, e in errors.values()] or [np.zeros(0)])
        # 98th percentile: a few wild estimates must not flatten everything else.
        lim = max(0.05, float(np.percentile(np.abs(finite), 98))) if finite.size else 0.05
        rows.append(
            hstack(
                [
                    scatter_panel(
                        [Series(tz, err, METHOD_COLOURS[m], m)],
                        title=f"{m}: {what} error vs true depth",
                        xlabel="true depth (m)",
                        ylabel=f"estimated - true {what} (m)",
                        xlim=(0.0, zmax),
                        ylim=(-lim * 1.1, lim * 1.1),
                        zero_line=True,
                    )
                    for m, (tz, err) in errors.items()
                ]
            )
        )
    paths.append(save_png(out / "size_error.png", np.vstack(rows)))
    return paths
