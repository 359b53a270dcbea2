"""Detector accuracy as Ultralytics' ``val`` computes it: AP50, AP50-95, mAP, precision, recall.

Pure numpy. Per image, detections are matched to true boxes of their own class at each IoU
threshold of :data:`IOU_THRESHOLDS` (0.50, 0.55 … 0.95):

- ``method="ultralytics"`` (default) reproduces ``BaseValidator.match_predictions``: every
  (true box, detection) pair of one class with IoU >= t, taken by descending IoU; each detection
  keeps its best-IoU true box, then each true box keeps the highest-scored of the detections
  that chose it. A detection whose best box went to another gets no second choice.
- ``method="coco"`` is pycocotools' greedy rule: detections by descending score, each takes the
  unmatched true box of its class with the highest IoU >= t.

Ignore regions (true boxes flagged ``ignore``: objects too hidden or too small to demand) are
COCO's ``iscrowd=0`` ignores: after the matching above, detections still unmatched are matched
the same way, one to one, to the ignored boxes, and those that match are dropped at that
threshold — neither true nor false positives. Ignored boxes are never counted as missed.

AP per class is Ultralytics' ``ap_per_class`` / ``compute_ap``: detections of all images by
descending score, the precision envelope, 101-point interpolation (COCO) integrated with the
trapezoid rule. mAP is the mean over the classes that have (non-ignored) true boxes; a class
with true boxes and no detection scores 0.

Precision and recall at a confidence threshold use the IoU 0.5 matching of the detections
scoring ``> conf`` (the detector's own rule). Filtering by score after matching gives the same
pairs as matching only the detections above the threshold, because under both methods a
detection's match depends only on the higher-scored detections; so one low-threshold run
(Ultralytics' val uses 0.001) serves AP and the recall at 0.25 alike.

Boxes are (x1, y1, x2, y2) pixels, any consistent convention (pixel-edge or not).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "AP_CONF",
    "IOU_THRESHOLDS",
    "METHODS",
    "ClassMetrics",
    "DetectionAccumulator",
    "DetectionMetrics",
    "ImageMatch",
    "average_precision",
    "box_iou",
    "compute_ap",
    "match_detections",
    "match_image",
]

#: IoU thresholds 0.50:0.05:0.95 (COCO, Ultralytics ``iouv``); column 0 is IoU 0.5.
IOU_THRESHOLDS: np.ndarray = np.linspace(0.5, 0.95, 10)
#: Ultralytics' validation confidence threshold: AP is computed from detections above it.
AP_CONF = 0.001
METHODS = ("ultralytics", "coco")
_IOU_EPS = 1e-7  # Ultralytics' box_iou eps
_EPS = 1e-16  # Ultralytics' ap_per_class eps


def box_iou(a: np.ndarray, b: np.ndarray, eps: float = _IOU_EPS) -> np.ndarray:
    """IoU of every box of ``a`` (N, 4) with every box of ``b`` (M, 4): (N, M) float64.

    ``inter / (area_a + area_b - inter + eps)`` as Ultralytics' ``box_iou``; degenerate boxes
    (x2 < x1) have area 0.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0.0, None).prod(axis=2)
    area_a = np.clip(a[:, 2:] - a[:, :2], 0.0, None).prod(axis=1)
    area_b = np.clip(b[:, 2:] - b[:, :2], 0.0, None).prod(axis=1)
    return inter / (area_a[:, None] + area_b[None, :] - inter + eps)


def match_detections(
    iou: np.ndarray,
    det_classes: np.ndarray,
    gt_classes: np.ndarray,
    thresholds: Sequence[float] | np.ndarray = IOU_THRESHOLDS,
    *,
    method: str = "ultralytics",
    available: np.ndarray | None = None,
) -> np.ndarray:
    """One-to-one matches of detections to true boxes of the same class, per IoU threshold.

    ``iou``: (N, M) detections × true boxes, the detections in descending score order;
    ``det_classes`` (N,), ``gt_classes`` (M,) integer ids. ``available``: optional (N, T) bool,
    the detections that may match at each threshold (all by default). Returns (N, T) int64: the
    true-box index each detection matched at each threshold, -1 for none.
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    thr = np.asarray(thresholds, dtype=np.float64).reshape(-1)
    n, m = iou.shape
    out = np.full((n, len(thr)), -1, dtype=np.int64)
    if n == 0 or m == 0:
        return out
    same = np.asarray(det_classes)[:, None] == np.asarray(gt_classes)[None, :]
    iou = np.where(same, iou, 0.0)  # as Ultralytics: other classes' IoU is zeroed
    for j, t in enumerate(thr):
        cand = iou >= t
        if available is not None:
            cand &= available[:, j, None]
        if not cand.any():
            continue
        if method == "ultralytics":
            d, g = np.nonzero(cand)
            # By descending IoU (stable: equal IoUs keep the lower detection/box index first).
            order = np.argsort(-iou[d, g], kind="stable")
            d, g = d[order], g[order]
            _, first = np.unique(d, return_index=True)  # each detection: its best-IoU box
            d, g = d[first], g[first]  # now in detection (= score) order
            _, first = np.unique(g, return_index=True)  # each box: its highest-scored detection
            out[d[first], j] = g[first]
        else:
            taken = np.zeros(m, dtype=bool)
            for i in np.flatnonzero(cand.any(axis=1)):
                row = np.where(cand[i] & ~taken, iou[i], -1.0)
                k = int(np.argmax(row))
                if row[k] >= 0.0:
                    out[i, j] = k
                    taken[k] = True
    return out


@dataclass(frozen=True)
class ImageMatch:
    """The matching of one image. ``order``: (N,) the detections' indices in descending score
    order (the row order of the other arrays); ``matched``: (N, T) int64 index of the true box
    each detection matched at each IoU threshold (-1: none); ``dropped``: (N, T) bool, the
    detection matched an ignored box instead (neither TP nor FP)."""

    order: np.ndarray
    matched: np.ndarray
    dropped: np.ndarray


def match_image(
    det_boxes: np.ndarray,
    det_scores: np.ndarray,
    det_classes: np.ndarray,
    gt_boxes: np.ndarray,
    gt_classes: np.ndarray,
    gt_ignore: np.ndarray | None = None,
    *,
    thresholds: Sequence[float] | np.ndarray = IOU_THRESHOLDS,
    method: str = "ultralytics",
) -> ImageMatch:
    """Match one image's detections to its true boxes, then the rest to its ignore regions.

    ``det_boxes`` (N, 4), ``det_scores`` (N,), ``det_classes`` (N,) int; ``gt_boxes`` (M, 4),
    ``gt_classes`` (M,) int, ``gt_ignore`` (M,) bool (default: none ignored). Detections are
    sorted by descending score (stable) first, as NMS leaves them.
    """
    det_boxes = np.asarray(det_boxes, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(det_scores, dtype=np.float64).reshape(-1)
    det_cls = np.asarray(det_classes, dtype=np.int64).reshape(-1)
    gt_boxes = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 4)
    gt_cls = np.asarray(gt_classes, dtype=np.int64).reshape(-1)
    n, m = len(det_boxes), len(gt_boxes)
    if len(scores) != n or len(det_cls) != n:
        raise ValueError(
            f"detections: expected {n} scores and classes for {n} boxes, got "
            f"{len(scores)} and {len(det_cls)}"
        )
    if len(gt_cls) != m:
        raise ValueError(f"truth: expected {m} classes for {m} boxes, got {len(gt_cls)}")
    ignore = np.zeros(m, dtype=bool) if gt_ignore is None else np.asarray(gt_ignore, dtype=bool)
    if ignore.shape != (m,):
        raise ValueError(f"gt_ignore: expected shape ({m},), got {ignore.shape}")
    thr = np.asarray(thresholds, dtype=np.float64).reshape(-1)

    order = np.argsort(-scores, kind="stable")
    det_boxes, det_cls = det_boxes[order], det_cls[order]
    iou = box_iou(det_boxes, gt_boxes)
    keep_gt = np.flatnonzero(~ignore)
    matched = match_detections(iou[:, keep_gt], det_cls, gt_cls[keep_gt], thr, method=method)
    if len(keep_gt):
        matched = np.where(matched >= 0, keep_gt[np.maximum(matched, 0)], -1)
    dropped = np.zeros((n, len(thr)), dtype=bool)
    ign = np.flatnonzero(ignore)
    if len(ign) and n:
        to_ignored = match_detections(
            iou[:, ign], det_cls, gt_cls[ign], thr, method=method, available=matched < 0
        )
        dropped = to_ignored >= 0
    return ImageMatch(order=order, matched=matched, dropped=dropped)


def compute_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """Ultralytics' ``compute_ap``: area under the precision envelope of a PR curve by COCO's
    101-point interpolation. ``recall``/``precision``: (K,) along descending score."""
    mrec = np.concatenate(([0.0], np.asarray(recall, dtype=np.float64), [1.0]))
    mpre = np.concatenate(([1.0], np.asarray(precision, dtype=np.float64), [0.0]))
    mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
    x = np.linspace(0.0, 1.0, 101)
    return float(np.trapezoid(np.interp(x, mrec, mpre), x))


def average_precision(tp: np.ndarray, n_truth: int) -> float:
    """AP of one class from its detections' TP flags (K,) in descending score order and its
    number of true boxes: 0 when either is empty, as Ultralytics."""
    tp = np.asarray(tp, dtype=np.float64).reshape(-1)
    if n_truth <= 0 or len(tp) == 0:
        return 0.0
    tpc = np.cumsum(tp)
    fpc = np.cumsum(1.0 - tp)
    return compute_ap(tpc / (n_truth + _EPS), tpc / (tpc + fpc))


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


def _clean(v: Any) -> Any:
    return None if isinstance(v, float) and math.isnan(v) else v


@dataclass(frozen=True)
class ClassMetrics:
    """One class. ``truths``: non-ignored true boxes, ``truths_tall`` those >= the minimum
    height, ``ignored`` ignored boxes; ``detections``/``tp``: detections scoring above the
    confidence threshold (not dropped) and how many matched at IoU 0.5; ``ap50``/``ap50_95``
    (NaN without true boxes); ``precision`` tp/detections, ``recall`` matched/truths,
    ``recall_tall`` the same for tall boxes (NaN where the denominator is 0)."""

    class_id: int
    name: str
    truths: int
    truths_tall: int
    ignored: int
    detections: int
    tp: int
    ap50: float
    ap50_95: float
    precision: float
    recall: float
    recall_tall: float

    def to_dict(self) -> dict[str, Any]:
        return {k: _clean(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class DetectionMetrics:
    """All classes. ``classes``: those with true boxes or detections, by class id. ``map50`` /
    ``map50_95``: mean AP over the classes with true boxes (NaN when there are none);
    ``precision``/``recall``/``recall_tall``: over every detection / true box (micro), at
    ``conf``; ``min_height_px`` decides "tall"; ``method`` the matching rule."""

    classes: tuple[ClassMetrics, ...]
    images: int
    truths: int
    truths_tall: int
    ignored: int
    detections: int
    tp: int
    map50: float
    map50_95: float
    precision: float
    recall: float
    recall_tall: float
    conf: float
    min_height_px: float
    method: str

    def by_name(self) -> dict[str, ClassMetrics]:
        return {c.name: c for c in self.classes}

    def to_dict(self) -> dict[str, Any]:
        d = {k: _clean(v) for k, v in self.__dict__.items() if k != "classes"}
        d["classes"] = [c.to_dict() for c in self.classes]
        return d


def _ratio(a: int, b: int) -> float:
    return a / b if b else float("nan")


@dataclass
class DetectionAccumulator:
    """Collects matched images, then scores them (:meth:`metrics`, :meth:`recall`).

    ``names``: {class id: name} for the report (ids without a name show as ``class<id>``).
    ``thresholds``: IoU thresholds (0.5 must be the first: precision and recall use it).
    """

    names: Mapping[int, str] = field(default_factory=dict)
    method: str = "ultralytics"
    thresholds: np.ndarray = field(default_factory=lambda: IOU_THRESHOLDS.copy())
    images: int = 0
    _score: list[np.ndarray] = field(default_factory=list, repr=False)
    _cls: list[np.ndarray] = field(default_factory=list, repr=False)
    _tp: list[np.ndarray] = field(default_factory=list, repr=False)
    _keep: list[np.ndarray] = field(default_factory=list, repr=False)
    _gt_cls: list[np.ndarray] = field(default_factory=list, repr=False)
    _gt_height: list[np.ndarray] = field(default_factory=list, repr=False)
    _gt_score: list[np.ndarray] = field(default_factory=list, repr=False)
    _gt_flags: list[dict[str, np.ndarray]] = field(default_factory=list, repr=False)
    _ign_cls: list[np.ndarray] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {self.method!r}")
        self.thresholds = np.asarray(self.thresholds, dtype=np.float64).reshape(-1)
        if len(self.thresholds) == 0 or not math.isclose(self.thresholds[0], 0.5):
            raise ValueError(f"thresholds: expected 0.5 first, got {self.thresholds[:3]}")

    def add_image(
        self,
        det_boxes: np.ndarray,
        det_scores: np.ndarray,
        det_classes: np.ndarray,
        gt_boxes: np.ndarray,
        gt_classes: np.ndarray,
        gt_ignore: np.ndarray | None = None,
        gt_flags: Mapping[str, np.ndarray] | None = None,
    ) -> ImageMatch:
        """Match one image (see :func:`match_image`) and keep what scoring needs.
        ``gt_flags``: named (M,) bool arrays tagging true boxes, for :meth:`recall` over a
        subset (e.g. ``lidar_invisible``). Returns the image's matching."""
        match = match_image(
            det_boxes, det_scores, det_classes, gt_boxes, gt_classes, gt_ignore,
            thresholds=self.thresholds, method=self.method,
        )  # fmt: skip
        scores = np.asarray(det_scores, dtype=np.float64).reshape(-1)[match.order]
        cls = np.asarray(det_classes, dtype=np.int64).reshape(-1)[match.order]
        gt_boxes = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 4)
        gt_cls = np.asarray(gt_classes, dtype=np.int64).reshape(-1)
        m = len(gt_boxes)
        ignore = np.zeros(m, dtype=bool) if gt_ignore is None else np.asarray(gt_ignore, bool)
        # Per true box: the score of the detection it matched at IoU 0.5 (-inf: none), so the
        # recall at any threshold c is the fraction scoring above c.
        gt_score = np.full(m, -np.inf)
        hit = match.matched[:, 0] >= 0
        gt_score[match.matched[hit, 0]] = scores[hit]
        real = ~ignore
        flags = {}
        for name, arr in (gt_flags or {}).items():
            arr = np.asarray(arr, dtype=bool).reshape(-1)
            if arr.shape != (m,):
                raise ValueError(f"gt_flags[{name!r}]: expected shape ({m},), got {arr.shape}")
            flags[name] = arr[real]
        self.images += 1
        self._score.append(scores)
        self._cls.append(cls)
        self._tp.append(match.matched >= 0)
        self._keep.append(~match.dropped)
        self._gt_cls.append(gt_cls[real])
        self._gt_height.append((gt_boxes[:, 3] - gt_boxes[:, 1])[real])
        self._gt_score.append(gt_score[real])
        self._gt_flags.append(flags)
        self._ign_cls.append(gt_cls[ignore])
        return match

    # -- scoring ------------------------------------------------------------------------------

    def _cat(self) -> dict[str, np.ndarray]:
        t = len(self.thresholds)
        return {
            "score": np.concatenate(self._score) if self._score else np.zeros(0),
            "cls": np.concatenate(self._cls) if self._cls else np.zeros(0, np.int64),
            "tp": np.concatenate(self._tp) if self._tp else np.zeros((0, t), bool),
            "keep": np.concatenate(self._keep) if self._keep else np.zeros((0, t), bool),
            "gt_cls": np.concatenate(self._gt_cls) if self._gt_cls else np.zeros(0, np.int64),
            "gt_h": np.concatenate(self._gt_height) if self._gt_height else np.zeros(0),
            "gt_score": np.concatenate(self._gt_score) if self._gt_score else np.zeros(0),
            "ign_cls": np.concatenate(self._ign_cls) if self._ign_cls else np.zeros(0, np.int64),
        }

    def _flag(self, name: str) -> np.ndarray:
        parts = []
        for flags, cls in zip(self._gt_flags, self._gt_cls, strict=True):
            parts.append(flags.get(name, np.zeros(len(cls), dtype=bool)))
        return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)

    def flag_names(self) -> set[str]:
        """The names of the ``gt_flags`` given so far."""
        return {name for flags in self._gt_flags for name in flags}

    def recall(
        self,
        conf: float = 0.25,
        *,
        min_height_px: float = 0.0,
        class_id: int | None = None,
        flag: str | None = None,
    ) -> tuple[int, int]:
        """(matched, total) non-ignored true boxes at least ``min_height_px`` tall (of
        ``class_id``, tagged ``flag`` when given) whose IoU 0.5 match scores above ``conf``."""
        c = self._cat()
        sel = c["gt_h"] >= min_height_px
        if class_id is not None:
            sel &= c["gt_cls"] == class_id
        if flag is not None:
            sel &= self._flag(flag)
        return int(np.count_nonzero(c["gt_score"][sel] > conf)), int(np.count_nonzero(sel))

    def metrics(self, conf: float = 0.25, min_height_px: float = 20.0) -> DetectionMetrics:
        """AP per class from every detection added; precision and recall at ``conf``."""
        c = self._cat()
        order = np.argsort(-c["score"], kind="stable")  # all images, by descending score
        score, cls, tp, keep = c["score"][order], c["cls"][order], c["tp"][order], c["keep"][order]
        gt_cls, tall, gt_score = c["gt_cls"], c["gt_h"] >= min_height_px, c["gt_score"]
        above = (score > conf) & keep[:, 0]
        ids = sorted(set(gt_cls.tolist()) | set(cls[above].tolist()) | set(c["ign_cls"].tolist()))
        rows = []
        for k in ids:
            n_gt = int(np.count_nonzero(gt_cls == k))
            mine = cls == k
            if n_gt:
                aps = [
                    average_precision(tp[mine & keep[:, j], j], n_gt) for j in range(tp.shape[1])
                ]
                ap50, ap_all = aps[0], float(np.mean(aps))
            else:
                ap50 = ap_all = float("nan")
            det = int(np.count_nonzero(above & mine))
            hits = int(np.count_nonzero(above & mine & tp[:, 0]))
            gk = gt_cls == k
            rows.append(
                ClassMetrics(
                    class_id=int(k),
                    name=str(self.names.get(int(k), f"class{int(k)}")),
                    truths=n_gt,
                    truths_tall=int(np.count_nonzero(gk & tall)),
                    ignored=int(np.count_nonzero(c["ign_cls"] == k)),
                    detections=det,
                    tp=hits,
                    ap50=ap50,
                    ap50_95=ap_all,
                    precision=_ratio(hits, det),
                    recall=_ratio(int(np.count_nonzero(gk & (gt_score > conf))), n_gt),
                    recall_tall=_ratio(
                        int(np.count_nonzero(gk & tall & (gt_score > conf))),
                        int(np.count_nonzero(gk & tall)),
                    ),
                )
            )
        with_truth = [r for r in rows if r.truths]
        det_all = int(np.count_nonzero(above))
        tp_all = int(np.count_nonzero(above & tp[:, 0]))
        return DetectionMetrics(
            classes=tuple(rows),
            images=self.images,
            truths=len(gt_cls),
            truths_tall=int(np.count_nonzero(tall)),
            ignored=len(c["ign_cls"]),
            detections=det_all,
            tp=tp_all,
            map50=float(np.mean([r.ap50 for r in with_truth])) if with_truth else float("nan"),
            map50_95=(
                float(np.mean([r.ap50_95 for r in with_truth])) if with_truth else float("nan")
            ),
            precision=_ratio(tp_all, det_all),
            recall=_ratio(int(np.count_nonzero(gt_score > conf)), len(gt_cls)),
            recall_tall=_ratio(
                int(np.count_nonzero(tall & (gt_score > conf))), int(np.count_nonzero(tall))
            ),
            conf=float(conf),
            min_height_px=float(min_height_px),
            method=self.method,
        )
