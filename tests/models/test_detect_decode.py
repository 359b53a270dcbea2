"""Ultralytics-exact letterbox, box scaling, raw/end-to-end decoding and NMS (pure numpy)."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.pipeline import detect_decode as dd

# ------------------------------------------------------------------------------------------------
# Letterbox
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("shape", "new", "auto", "expected"),
    [
        # VGA into 640: no resize, 160 rows of padding split 80/80.
        ((480, 640), 640, False, ((640, 640), (640, 480), 0, 80, 0, 80)),
        # Minimum rectangle: 160 % 32 == 0, so no padding at all.
        ((480, 640), 640, True, ((480, 640), (640, 480), 0, 0, 0, 0)),
        # 97x200 into 64: r = 0.32, h = round(31.04) = 31, 33 rows of padding: 16.5 split as
        # round(16.4) = 16 on top and round(16.6) = 17 below (plain round would give 16/16).
        ((97, 200), 64, False, ((64, 64), (64, 31), 0, 16, 0, 17)),
        ((97, 200), 64, True, ((32, 64), (64, 31), 0, 0, 0, 1)),
        # Non-square export (h, w) = (256, 320): r = min(256/480, 320/640) = 0.5 -> 320x240,
        # 16 rows split 8/8.
        ((480, 640), (256, 320), False, ((256, 320), (320, 240), 0, 8, 0, 8)),
        # Odd everything: 333x517 into (256, 320): r = min(0.76877, 0.61896) -> 320x206, dh 50.
        ((333, 517), (256, 320), False, ((256, 320), (320, 206), 0, 25, 0, 25)),
        # Tall image: 517x333 into 320: r = 0.61896 -> 206x320, dw = 114 -> 57/57.
        ((517, 333), 320, False, ((320, 320), (206, 320), 57, 0, 57, 0)),
        # A 1x3000 strip keeps at least one row.
        ((1, 3000), 64, False, ((64, 64), (64, 1), 0, 31, 0, 32)),
    ],
)
def test_letterbox_params_match_ultralytics_rounding(shape, new, auto, expected):
    p = dd.letterbox_params(shape, new, auto=auto, stride=32)
    out_shape, unpad, left, top, right, bottom = expected
    assert (p.shape, p.new_unpad, p.left, p.top, p.right, p.bottom) == (
        out_shape,
        unpad,
        left,
        top,
        right,
        bottom,
    )
    assert p.gain == (unpad[0] / shape[1], unpad[1] / shape[0])


def test_letterbox_pads_with_114_and_keeps_pixels_when_not_resized():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (31, 64, 3), dtype=np.uint8)
    out, gain, pad = dd.letterbox(img, 64)
    assert gain == (1.0, 1.0) and pad == (0, 16)  # 33 rows: 16 above, 17 below
    np.testing.assert_array_equal(out[16:47], img)
    assert (out[:16] == 114).all() and (out[47:] == 114).all()


def test_letterbox_resizes_bilinear_like_cv2():
    import cv2

    img = np.arange(40 * 80 * 3, dtype=np.uint8).reshape(40, 80, 3)
    out, gain, pad = dd.letterbox(img, 32)
    np.testing.assert_array_equal(
        out[8:24], cv2.resize(img, (32, 16), interpolation=cv2.INTER_LINEAR)
    )
    assert gain == (0.4, 0.4) and pad == (0, 8)


@pytest.mark.parametrize(
    ("shape", "new", "auto"),
    [
        ((333, 517), 320, False),
        ((517, 333), (256, 320), False),
        ((479, 641), 640, False),
        ((479, 641), 640, True),
        ((97, 200), 64, True),
        ((1, 3000), 320, False),
        ((1080, 1920), (384, 640), False),
    ],
)
def test_box_round_trip_through_letterbox(shape, new, auto):
    """Original → letterboxed pixels (x * gain + pad) → scale_boxes gives the original back."""
    h, w = shape
    p = dd.letterbox_params(shape, new, auto=auto)
    boxes = np.array(
        [[0, 0, w, h], [w * 0.25, h * 0.1, w * 0.75, h * 0.9], [1.5, 0.5, 2.5, 1.0]],
        dtype=np.float32,
    )
    gx, gy = p.gain
    fwd = boxes.copy()
    fwd[:, [0, 2]] = fwd[:, [0, 2]] * gx + p.left
    fwd[:, [1, 3]] = fwd[:, [1, 3]] * gy + p.top
    # The letterboxed box lies inside the resized image area.
    assert fwd[0, 0] == p.left and fwd[0, 2] == pytest.approx(p.left + p.new_unpad[0])
    back = dd.scale_boxes(fwd, p, shape)
    np.testing.assert_allclose(back, boxes, rtol=1e-5, atol=1e-3)


def test_scale_boxes_clips_to_image():
    p = dd.letterbox_params((480, 640), 640)  # pad top 80
    boxes = np.array([[-10, 60, 700, 600], [100, 180, 200, 280]], dtype=np.float32)
    out = dd.scale_boxes(boxes, p, (480, 640))
    np.testing.assert_array_equal(out, [[0, 0, 640, 480], [100, 100, 200, 200]])


def test_to_input_tensor_is_nchw_rgb_scaled():
    a = np.zeros((2, 3, 3), dtype=np.uint8)
    a[0, 1] = (255, 0, 51)
    t = dd.to_input_tensor([a, a[::-1].copy()])
    assert t.shape == (2, 3, 2, 3) and t.dtype == np.float32
    assert t[0, :, 0, 1].tolist() == [1.0, 0.0, np.float32(51) / np.float32(255)]
    assert t[1, 0, 1, 1] == 1.0 and t[1, 0, 0, 1] == 0.0
    assert dd.to_input_tensor([a], dtype=np.float16).dtype == np.float16


# ------------------------------------------------------------------------------------------------
# Raw head decoding
# ------------------------------------------------------------------------------------------------


def raw(anchors: list[tuple[float, float, float, float, list[float]]]) -> np.ndarray:
    """(1, 4 + nc, A) from [(cx, cy, w, h, [scores...]), ...]."""
    cols = [[cx, cy, w, h, *s] for cx, cy, w, h, s in anchors]
    return np.array(cols, dtype=np.float32).T[None]


def test_decode_raw_exact_boxes_scores_classes():
    out = raw(
        [
            (50, 40, 20, 10, [0.1, 0.9, 0.0]),  # class 1
            (200, 100, 40, 60, [0.6, 0.2, 0.3]),  # class 0
            (10, 10, 4, 4, [0.2, 0.1, 0.25]),  # best 0.25 is not > 0.25: dropped
            (300, 300, 10, 10, [0.0, 0.0, 0.26]),  # class 2, just above the threshold
        ]
    )
    (dets,) = dd.decode_yolo_raw(out, conf=0.25, iou=0.7)
    np.testing.assert_allclose(
        dets,
        [
            [40, 35, 60, 45, 0.9, 1],
            [180, 70, 220, 130, 0.6, 0],
            [295, 295, 305, 305, 0.26, 2],
        ],
        rtol=1e-6,
    )
    assert dets.dtype == np.float32


def test_decode_raw_uses_only_best_class_per_anchor():
    """multi_label=False: a box scoring 0.8 and 0.7 on two classes gives one detection."""
    (dets,) = dd.decode_yolo_raw(raw([(10, 10, 4, 4, [0.8, 0.7])]))
    assert dets.shape == (1, 6) and dets[0, 5] == 0


def test_nms_is_class_aware():
    same = (100, 100, 50, 50)
    shifted = (105, 100, 50, 50)  # IoU with `same` = 45*50 / (2*2500 - 2250) = 0.818
    out = raw([(*same, [0.9, 0.0]), (*shifted, [0.8, 0.0]), (*same, [0.0, 0.7])])
    (dets,) = dd.decode_yolo_raw(out, iou=0.7)
    # The shifted class-0 box is suppressed by the better class-0 box; the class-1 box survives.
    np.testing.assert_allclose(dets[:, 4:], [[0.9, 0], [0.7, 1]], rtol=1e-6)
    (agn,) = dd.decode_yolo_raw(out, iou=0.7, agnostic=True)
    assert agn.shape[0] == 1
    (loose,) = dd.decode_yolo_raw(out, iou=0.85)
    assert loose.shape[0] == 3


def test_nms_keeps_iou_equal_to_threshold():
    """torchvision drops only IoU > threshold: IoU exactly 0.5 stays."""
    out = raw([(5, 5, 10, 10, [0.9]), (5, 10, 10, 20, [0.8])])  # IoU = 100 / 200
    (dets,) = dd.decode_yolo_raw(out, iou=0.5)
    assert dets.shape[0] == 2
    (dets,) = dd.decode_yolo_raw(out, iou=0.49)
    assert dets.shape[0] == 1


def test_nms_classes_with_negative_coordinates_stay_apart():
    """A box poking out of the image must not land on another class's boxes.

    cv2.dnn.NMSBoxesBatched shifts class 1 by max_coord + 1 = 301, which puts the class-1 box
    (-40, -40, 10, 10) at (261, 261, 311, 311), IoU 0.437 with the class-0 box, and drops it.
    """
    out = raw([(275, 275, 50, 50, [0.9, 0.0]), (-15, -15, 50, 50, [0.0, 0.8])])
    (dets,) = dd.decode_yolo_raw(out, iou=0.4)
    np.testing.assert_allclose(dets[:, 4:], [[0.9, 0], [0.8, 1]], rtol=1e-6)


def reference_nms(boxes: np.ndarray, scores: np.ndarray, thr: float) -> list[int]:
    """torchvision.ops.nms semantics, written plainly: greedy by score, drop IoU > thr."""
    order = list(np.argsort(-scores, kind="stable"))
    keep = []
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    while order:
        i = order.pop(0)
        keep.append(int(i))
        rest = []
        for j in order:
            iw = max(0.0, min(boxes[i, 2], boxes[j, 2]) - max(boxes[i, 0], boxes[j, 0]))
            ih = max(0.0, min(boxes[i, 3], boxes[j, 3]) - max(boxes[i, 1], boxes[j, 1]))
            inter = iw * ih
            if inter / (area[i] + area[j] - inter) <= thr:
                rest.append(j)
        order = rest
    return keep


@pytest.mark.parametrize("seed", range(5))
def test_nms_matches_torchvision_semantics_on_random_boxes(seed):
    rng = np.random.default_rng(seed)
    n = 200
    xy = rng.uniform(-20, 300, (n, 2))
    wh = rng.uniform(5, 80, (n, 2))
    boxes = np.concatenate([xy, xy + wh], 1)
    scores = rng.permutation(n).astype(np.float32) / n + 0.001  # distinct scores
    classes = rng.integers(0, 3, n)
    keep = dd.nms_class_aware(boxes, scores, classes, 0.45)
    expected = []
    for c in range(3):
        idx = np.flatnonzero(classes == c)
        expected += [int(idx[k]) for k in reference_nms(boxes[idx], scores[idx], 0.45)]
    expected.sort(key=lambda i: -scores[i])
    assert keep.tolist() == expected


def test_decode_raw_max_det_classes_and_batch():
    out = np.concatenate(
        [
            raw([(10 + 30 * i, 10, 20, 20, [0.3 + 0.05 * i, 0.0]) for i in range(6)]),
            raw([(10 + 30 * i, 10, 20, 20, [0.0, 0.9]) for i in range(6)]),
        ]
    )
    first, second = dd.decode_yolo_raw(out, max_det=4)
    assert first.shape[0] == 4 and second.shape[0] == 4
    np.testing.assert_allclose(first[:, 4], [0.55, 0.5, 0.45, 0.4], rtol=1e-6)  # best first
    assert (second[:, 5] == 1).all()
    first, second = dd.decode_yolo_raw(out, classes=[1])
    assert first.shape[0] == 0 and second.shape[0] == 6


def test_decode_raw_max_nms_keeps_best_candidates():
    out = raw([(10 + 30 * i, 10, 20, 20, [0.3 + 0.01 * i]) for i in range(10)])
    (dets,) = dd.decode_yolo_raw(out, max_nms=3)
    np.testing.assert_allclose(dets[:, 4], [0.39, 0.38, 0.37], rtol=1e-6)


def test_decode_raw_empty_and_bad_input():
    (dets,) = dd.decode_yolo_raw(raw([(10, 10, 4, 4, [0.1])]))
    assert dets.shape == (0, 6)
    with pytest.raises(ValueError, match=r"must be \(B, 4 \+ nc, A\).*\(1, 4, 3\)"):
        dd.decode_yolo_raw(np.zeros((1, 4, 3), np.float32))
    with pytest.raises(ValueError, match=r"confidence threshold must be in \[0, 1\], got 1.5"):
        dd.decode_yolo_raw(np.zeros((1, 6, 3), np.float32), conf=1.5)
    with pytest.raises(ValueError, match="IoU threshold"):
        dd.decode_yolo_raw(np.zeros((1, 6, 3), np.float32), iou=-0.1)


# ------------------------------------------------------------------------------------------------
# End-to-end outputs
# ------------------------------------------------------------------------------------------------


def test_decode_end2end_filters_without_nms():
    rows = np.array(
        [
            [0, 0, 10, 10, 0.9, 2],
            [0, 0, 10, 10, 0.8, 2],  # same box, same class: the model did NMS, we keep it
            [5, 5, 9, 9, 0.25, 0],  # not > 0.25
            [1, 2, 3, 4, 0.3, 1],
            [0, 0, 0, 0, 0.0, 0],  # zero padding rows of an NMS export
        ],
        dtype=np.float32,
    )[None]
    (dets,) = dd.decode_end2end(rows, conf=0.25)
    np.testing.assert_array_equal(dets, rows[0, [0, 1, 3]])
    (dets,) = dd.decode_end2end(rows, conf=0.25, max_det=1)
    assert dets.shape == (1, 6) and dets[0, 4] == np.float32(0.9)
    (dets,) = dd.decode_end2end(rows, conf=0.0, classes=[0, 1])
    np.testing.assert_array_equal(dets, rows[0, [2, 3]])
    with pytest.raises(ValueError, match=r"end-to-end output must be \(B, N, 6\), got \(1, 5\)"):
        dd.decode_end2end(np.zeros((1, 5), np.float32))
