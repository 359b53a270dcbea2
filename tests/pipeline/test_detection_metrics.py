"""Detection metrics: exact AP on hand-built cases, the two matching rules, ignore regions, and
equality with a direct port of Ultralytics' validator on random cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.pipeline.detection_metrics import (
    IOU_THRESHOLDS,
    DetectionAccumulator,
    average_precision,
    box_iou,
    compute_ap,
    match_detections,
    match_image,
)

A = [0.0, 0.0, 10.0, 10.0]
B = [20.0, 20.0, 30.0, 30.0]
FAR = [100.0, 100.0, 110.0, 110.0]

# Ultralytics' 101-point AP of a perfect class is 0.995, not 1: its sentinel precision 0 at
# recall 1 makes the last of the 101 samples 0, so the last 0.01-wide trapezoid counts half.
PERFECT = 0.995


def metrics_of(images, names=None, conf=0.25, min_height_px=20.0, method="ultralytics"):
    acc = DetectionAccumulator(names or {0: "a", 1: "b"}, method=method)
    for img in images:
        acc.add_image(*img)
    return acc.metrics(conf=conf, min_height_px=min_height_px)


# --------------------------------------------------------------------------------------------
# IoU and AP
# --------------------------------------------------------------------------------------------


def test_box_iou_exact_values():
    iou = box_iou([A, B], [[5.0, 0.0, 15.0, 10.0], A, [10.0, 10.0, 20.0, 20.0]])
    assert iou.shape == (2, 3)
    # Half-overlapping 10 x 10 boxes: 50 / (100 + 100 - 50); touching corners: 0.
    assert iou[0, 0] == pytest.approx(50 / 150, abs=1e-9)
    assert iou[0, 1] == pytest.approx(1.0, abs=1e-8)
    assert iou[0, 2] == 0.0 and iou[1, 0] == 0.0
    assert box_iou(np.zeros((0, 4)), [A]).shape == (0, 1)


def test_compute_ap_hand_values():
    assert compute_ap(np.array([1.0]), np.array([1.0])) == pytest.approx(PERFECT, abs=1e-12)
    # Recall 0.5 at precision 1, then the envelope falls linearly to 0 at recall 1.
    assert compute_ap(np.array([0.5]), np.array([1.0])) == pytest.approx(0.75, abs=1e-12)
    # A false positive first: precision 0.5 all the way (bar the last sample).
    fp_first = compute_ap(np.array([0.0, 1.0]), np.array([0.0, 0.5]))
    assert fp_first == pytest.approx(0.5 * 0.99 + 0.25 * 0.01, abs=1e-12)
    assert average_precision(np.array([]), 3) == 0.0
    assert average_precision(np.array([True]), 0) == 0.0


# --------------------------------------------------------------------------------------------
# Hand-built images
# --------------------------------------------------------------------------------------------


def test_perfect_detection():
    m = metrics_of([([A, B], [0.9, 0.8], [0, 1], [A, B], [0, 1])])
    assert m.map50 == pytest.approx(PERFECT) and m.map50_95 == pytest.approx(PERFECT)
    assert (m.precision, m.recall, m.tp, m.detections, m.truths) == (1.0, 1.0, 2, 2, 2)
    assert [c.name for c in m.classes] == ["a", "b"]


def test_false_positive_ranked_first_halves_ap():
    m = metrics_of([([FAR, A], [0.9, 0.8], [0, 0], [A], [0])])
    assert m.classes[0].ap50 == pytest.approx(0.4975, abs=1e-12)
    assert m.precision == 0.5 and m.recall == 1.0


def test_false_positive_ranked_last_costs_nothing():
    m = metrics_of([([A, FAR], [0.9, 0.8], [0, 0], [A], [0])])
    assert m.map50 == pytest.approx(PERFECT)
    assert m.precision == 0.5  # it still counts against precision at 0.25


def test_missed_truth():
    m = metrics_of([([A], [0.9], [0], [A, B], [0, 0])])
    assert m.map50 == pytest.approx(0.75, abs=1e-12)
    assert (m.recall, m.precision, m.truths) == (0.5, 1.0, 2)


def test_class_mismatch_is_a_miss_and_a_false_positive():
    m = metrics_of([([A], [0.9], [1], [A], [0])])
    a, b = m.classes
    assert (a.name, a.truths, a.ap50, a.recall) == ("a", 1, 0.0, 0.0)
    # Class b has no truth: listed with its false positive, not part of the mAP.
    assert (b.name, b.truths, b.detections, b.precision) == ("b", 0, 1, 0.0)
    assert math.isnan(b.ap50)
    assert m.map50 == 0.0 and m.precision == 0.0


def test_a_class_without_detections_scores_zero_in_the_mean():
    m = metrics_of([([A], [0.9], [0], [A, B], [0, 1])])
    assert [c.ap50 for c in m.classes] == [pytest.approx(PERFECT), 0.0]
    assert m.map50 == pytest.approx(PERFECT / 2)


def test_ignore_region_drops_its_detection():
    # Without the ignore flag the detection on B is a false positive ranked first.
    unflagged = metrics_of([([B, A], [0.9, 0.8], [0, 0], [A], [0])])
    assert unflagged.map50 == pytest.approx(0.4975, abs=1e-12)
    m = metrics_of([([B, A], [0.9, 0.8], [0, 0], [A, B], [0, 0], [False, True])])
    assert m.map50 == pytest.approx(PERFECT)
    assert (m.truths, m.ignored, m.detections, m.precision, m.recall) == (1, 1, 1, 1.0, 1.0)
    assert m.classes[0].ignored == 1


def test_ignore_region_matches_one_detection_only():
    dup = [B, [20.0, 20.0, 30.0, 29.0], A]
    m = metrics_of([(dup, [0.9, 0.85, 0.8], [0, 0, 0], [A, B], [0, 0], [False, True])])
    # The second box on B finds B taken: a false positive ahead of the true one.
    assert m.map50 == pytest.approx(0.4975, abs=1e-12)
    assert (m.detections, m.tp) == (2, 1)


def test_undetected_ignore_region_is_not_a_miss():
    m = metrics_of([([A], [0.9], [0], [A, B], [0, 0], [False, True])])
    assert (m.recall, m.map50) == (1.0, pytest.approx(PERFECT))


def test_ignore_region_of_another_class_does_not_absorb():
    m = metrics_of([([B, A], [0.9, 0.8], [0, 0], [A, B], [0, 1], [False, True])])
    assert m.classes[0].ap50 == pytest.approx(0.4975, abs=1e-12)


def test_detection_matched_to_truth_is_not_dropped_by_an_overlapping_ignore():
    m = metrics_of([([A], [0.9], [0], [A, A], [0, 0], [False, True])])
    assert (m.tp, m.detections, m.recall) == (1, 1, 1.0)


def test_recall_at_conf_and_minimum_height():
    tall = [0.0, 0.0, 10.0, 30.0]
    short = [50.0, 0.0, 60.0, 10.0]
    m = metrics_of([([short, tall], [0.9, 0.2], [0, 0], [tall, short], [0, 0])])
    assert (m.recall, m.recall_tall, m.truths_tall) == (0.5, 0.0, 1)
    assert (m.detections, m.precision) == (1, 1.0)
    assert m.map50 == pytest.approx(PERFECT)  # AP counts the 0.2 detection
    lower = metrics_of([([short, tall], [0.9, 0.2], [0, 0], [tall, short], [0, 0])], conf=0.1)
    assert lower.recall_tall == 1.0


def test_recall_counts_a_score_equal_to_conf_as_below():
    m = metrics_of([([A], [0.25], [0], [A], [0])], min_height_px=0)
    assert m.recall == 0.0  # the detector keeps score > conf only


def test_recall_over_flagged_subset():
    acc = DetectionAccumulator({0: "a"})
    tall_a, tall_b = [0.0, 0.0, 10.0, 30.0], [20.0, 0.0, 30.0, 30.0]
    acc.add_image([tall_a], [0.9], [0], [tall_a, tall_b], [0, 0], None, {"x": [False, True]})
    acc.add_image([], [], [], [tall_b], [0])  # no flags given: not tagged
    assert acc.recall(0.25, min_height_px=20, flag="x") == (0, 1)
    assert acc.recall(0.25, min_height_px=20) == (1, 3)
    assert acc.recall(0.25, class_id=0) == (1, 3)
    assert acc.flag_names() == {"x"}


def test_empty_images_and_no_truth():
    m = metrics_of([([], [], [], [], [])])
    assert m.images == 1 and m.classes == () and math.isnan(m.map50)
    assert math.isnan(m.precision) and math.isnan(m.recall)


def test_detections_are_sorted_by_score_inside_an_image():
    fwd = metrics_of([([FAR, A], [0.9, 0.8], [0, 0], [A], [0])])
    rev = metrics_of([([A, FAR], [0.8, 0.9], [0, 0], [A], [0])])
    assert fwd.map50 == rev.map50 == pytest.approx(0.4975, abs=1e-12)


def test_ap50_95_drops_with_a_loose_box():
    loose = [0.0, 0.0, 10.0, 13.0]  # IoU 100/130 = 0.769: a TP at 0.5…0.75, a miss above
    m = metrics_of([([loose], [0.9], [0], [A], [0])])
    assert m.map50 == pytest.approx(PERFECT)
    assert m.map50_95 == pytest.approx(PERFECT * 6 / 10)


# --------------------------------------------------------------------------------------------
# Matching rules
# --------------------------------------------------------------------------------------------


QUIRK_IOU = np.array([[0.6, 0.7], [0.55, 0.9]])  # 2 detections (by score) x 2 true boxes


def test_ultralytics_matching_gives_no_second_choice():
    # Both detections' best box is box 1; it goes to the higher-scored detection 0, and
    # detection 1 does not fall back to box 0 (IoU 0.55) — Ultralytics' match_predictions.
    out = match_detections(QUIRK_IOU, np.array([0, 0]), np.array([0, 0]), [0.5])
    assert out[:, 0].tolist() == [1, -1]


def test_coco_matching_is_greedy_by_score():
    out = match_detections(QUIRK_IOU, np.array([0, 0]), np.array([0, 0]), [0.5], method="coco")
    assert out[:, 0].tolist() == [1, 0]
    # At 0.65 only box 1 is within reach of either; the higher score takes it.
    out = match_detections(QUIRK_IOU, np.array([0, 0]), np.array([0, 0]), [0.65], method="coco")
    assert out[:, 0].tolist() == [1, -1]


def test_matching_respects_classes_and_thresholds():
    iou = np.array([[0.8, 0.9]])
    out = match_detections(iou, np.array([1]), np.array([0, 1]), IOU_THRESHOLDS)
    assert out[0].tolist() == [1] * 9 + [-1]  # IoU 0.9 >= 0.5 … 0.9, < 0.95


def test_match_image_reports_original_order():
    res = match_image([A, B], [0.1, 0.9], [0, 0], [B], [0], thresholds=[0.5])
    assert res.order.tolist() == [1, 0]
    assert res.matched[:, 0].tolist() == [0, -1]
    assert not res.dropped.any()


def test_errors_name_the_field():
    with pytest.raises(ValueError, match=r"expected 2 scores and classes for 2 boxes, got 1"):
        match_image([A, B], [0.5], [0, 0], [], [])
    with pytest.raises(ValueError, match=r"truth: expected 1 classes for 1 boxes, got 0"):
        match_image([], [], [], [A], [])
    with pytest.raises(ValueError, match=r"gt_ignore: expected shape \(1,\)"):
        match_image([], [], [], [A], [0], [True, False])
    with pytest.raises(ValueError, match=r"method: expected one of"):
        match_detections(QUIRK_IOU, np.zeros(2), np.zeros(2), method="voc")
    with pytest.raises(ValueError, match=r"thresholds: expected 0.5 first"):
        DetectionAccumulator(thresholds=np.array([0.75]))
    with pytest.raises(ValueError, match=r"gt_flags\['x'\]: expected shape \(1,\)"):
        DetectionAccumulator().add_image([], [], [], [A], [0], None, {"x": [True, True]})


# --------------------------------------------------------------------------------------------
# A direct port of Ultralytics (BaseValidator.match_predictions, ap_per_class, compute_ap)
# --------------------------------------------------------------------------------------------


def _ul_match_predictions(pred_classes, true_classes, iou):
    """``iou``: (L, D) labels x detections, as Ultralytics passes it."""
    iouv = np.linspace(0.5, 0.95, 10)
    correct = np.zeros((pred_classes.shape[0], iouv.shape[0])).astype(bool)
    correct_class = true_classes[:, None] == pred_classes
    iou = iou * correct_class
    for i, threshold in enumerate(iouv.tolist()):
        matches = np.nonzero(iou >= threshold)
        matches = np.array(matches).T
        if matches.shape[0]:
            if matches.shape[0] > 1:
                matches = matches[iou[matches[:, 0], matches[:, 1]].argsort()[::-1]]
                matches = matches[np.unique(matches[:, 1], return_index=True)[1]]
                matches = matches[np.unique(matches[:, 0], return_index=True)[1]]
            correct[matches[:, 1].astype(int), i] = True
    return correct


def _ul_compute_ap(recall, precision):
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([1.0], precision, [0.0]))
    mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
    x = np.linspace(0, 1, 101)
    return np.trapezoid(np.interp(x, mrec, mpre), x)


def _ul_ap_per_class(tp, conf, pred_cls, target_cls, eps=1e-16):
    i = np.argsort(-conf)
    tp, conf, pred_cls = tp[i], conf[i], pred_cls[i]
    unique_classes, nt = np.unique(target_cls, return_counts=True)
    ap = np.zeros((unique_classes.shape[0], tp.shape[1]))
    for ci, c in enumerate(unique_classes):
        i = pred_cls == c
        n_l, n_p = nt[ci], i.sum()
        if n_p == 0 or n_l == 0:
            continue
        fpc = (1 - tp[i]).cumsum(0)
        tpc = tp[i].cumsum(0)
        recall = tpc / (n_l + eps)
        precision = tpc / (tpc + fpc)
        for j in range(tp.shape[1]):
            ap[ci, j] = _ul_compute_ap(recall[:, j], precision[:, j])
    return ap, unique_classes


def _random_image(rng, nc=3):
    m = int(rng.integers(0, 6))
    xy = rng.uniform(0, 200, (m, 2))
    gt = np.hstack([xy, xy + rng.uniform(8, 60, (m, 2))])
    gt_cls = rng.integers(0, nc, m)
    dets, cls = [], []
    for g, c in zip(gt, gt_cls, strict=True):
        for _ in range(int(rng.integers(0, 3))):  # 0-2 jittered detections per object
            dets.append(g + rng.normal(0, 0.12 * (g[2] - g[0]), 4))
            cls.append(c if rng.random() < 0.85 else rng.integers(0, nc))
    for _ in range(int(rng.integers(0, 3))):  # background false positives
        p = rng.uniform(0, 200, 2)
        dets.append(np.concatenate([p, p + rng.uniform(8, 60, 2)]))
        cls.append(rng.integers(0, nc))
    boxes = np.array(dets, dtype=np.float64).reshape(-1, 4)
    return boxes, rng.uniform(0.001, 1.0, len(boxes)), np.array(cls, dtype=np.int64), gt, gt_cls


@pytest.mark.parametrize("seed", range(8))
def test_equals_ultralytics_port_on_random_cases(seed):
    rng = np.random.default_rng(seed)
    acc = DetectionAccumulator({0: "a", 1: "b", 2: "c"})
    tps, confs, pcls, tcls = [], [], [], []
    for _ in range(30):
        boxes, scores, cls, gt, gt_cls = _random_image(rng)
        acc.add_image(boxes, scores, cls, gt, gt_cls)
        order = np.argsort(-scores)  # NMS leaves each image's detections by score
        b, s, c = boxes[order], scores[order], cls[order]
        if len(gt):
            tps.append(_ul_match_predictions(c, gt_cls, box_iou(gt, b)))
        else:
            tps.append(np.zeros((len(b), 10), dtype=bool))
        confs.append(s)
        pcls.append(c)
        tcls.append(gt_cls)
    ap, classes = _ul_ap_per_class(
        np.concatenate(tps), np.concatenate(confs), np.concatenate(pcls), np.concatenate(tcls)
    )
    m = acc.metrics()
    ours = {c.class_id: c for c in m.classes if c.truths}
    assert sorted(ours) == classes.tolist()
    for row, k in zip(ap, classes, strict=True):
        assert ours[int(k)].ap50 == pytest.approx(row[0], abs=1e-12)
        assert ours[int(k)].ap50_95 == pytest.approx(row.mean(), abs=1e-12)
    assert m.map50 == pytest.approx(ap[:, 0].mean(), abs=1e-12)
    assert m.map50_95 == pytest.approx(ap.mean(), abs=1e-12)
    assert 0.0 < m.map50 < PERFECT  # the random cases are neither trivial nor hopeless


@pytest.mark.parametrize("method", ["ultralytics", "coco"])
def test_filtering_by_score_after_matching_equals_matching_the_kept(method):
    rng = np.random.default_rng(42)
    images = [_random_image(rng) for _ in range(40)]
    full = DetectionAccumulator(method=method)
    for img in images:
        full.add_image(*img)
    for conf in (0.3, 0.6):
        kept = DetectionAccumulator(method=method)
        for boxes, scores, cls, gt, gt_cls in images:
            sel = scores > conf
            kept.add_image(boxes[sel], scores[sel], cls[sel], gt, gt_cls)
        assert full.recall(conf) == kept.recall(conf)
        a, b = full.metrics(conf), kept.metrics(conf)
        assert (a.tp, a.detections) == (b.tp, b.detections)
