"""YOLO pre- and post-processing exactly as Ultralytics does it, on plain numpy arrays.

Everything here is pure (numpy + cv2): ``models.detector`` feeds it images and raw ONNX outputs.
The reference behaviour is Ultralytics 8.x: ``data/augment.py::LetterBox``,
``utils/ops.py::scale_boxes``/``clip_boxes`` and ``utils/nms.py::non_max_suppression``.

Two output layouts are decoded:

- raw Detect head ``(B, 4 + nc, A)``: rows ``cx, cy, w, h`` in model-input pixels, then ``nc``
  class scores already passed through a sigmoid (no objectness);
- end-to-end ``(B, N, 6)``: ``x1, y1, x2, y2, score, class`` in model-input pixels (YOLOv10/YOLO26
  heads, or any export with ``nms=True``).

Decoded detections are ``(n, 6) float32`` arrays: ``x1, y1, x2, y2, score, class_id``, sorted by
decreasing score.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

#: Ultralytics pads letterboxed images with this grey.
PAD_VALUE = 114


@dataclass(frozen=True)
class Letterbox:
    """Where an image landed inside the model input.

    ``shape``: (h, w) of the padded model input; ``new_unpad``: (w, h) of the resized image inside
    it (cv2 order, as Ultralytics stores it); ``left``/``top``/``right``/``bottom``: padding in
    pixels; ``gain``: (x, y) scale from original to resized pixels, ``new_unpad / original``.
    """

    shape: tuple[int, int]
    new_unpad: tuple[int, int]
    left: int
    top: int
    right: int
    bottom: int
    gain: tuple[float, float]

    @property
    def pad(self) -> tuple[int, int]:
        """(left, top) padding in pixels: what ``scale_boxes`` subtracts."""
        return self.left, self.top


def letterbox_params(
    image_shape: tuple[int, int],
    new_shape: int | tuple[int, int],
    *,
    auto: bool = False,
    stride: int = 32,
    scaleup: bool = True,
) -> Letterbox:
    """Compute Ultralytics' letterbox geometry for an image of ``image_shape`` = (h, w).

    ``new_shape``: (h, w) target, or an int for a square one. ``auto=True`` is Ultralytics'
    "minimum rectangle" (padding only up to a multiple of ``stride``), which its predictor uses
    for dynamic-shape exports; ``auto=False`` pads to exactly ``new_shape`` (static exports).
    Rounding follows ``LetterBox.get_params``: ``round(w * r)``, then ``round(d - 0.1)`` on the
    left/top and ``round(d + 0.1)`` on the right/bottom of half the padding ``d``.
    """
    h0, w0 = int(image_shape[0]), int(image_shape[1])
    if h0 < 1 or w0 < 1:
        raise ValueError(f"image shape must be positive (h, w), got {image_shape}")
    if isinstance(new_shape, int):
        new_shape = (new_shape, new_shape)
    nh, nw = int(new_shape[0]), int(new_shape[1])
    r = min(nh / h0, nw / w0)
    if not scaleup:
        r = min(r, 1.0)
    # Each side stays at least one pixel, as in LetterBox, so a 1x3000 strip still works.
    new_unpad = (max(round(w0 * r), 1), max(round(h0 * r), 1))
    dw: float = nw - new_unpad[0]
    dh: float = nh - new_unpad[1]
    if auto:
        dw, dh = dw % stride, dh % stride
    dw /= 2
    dh /= 2
    top, bottom = round(dh - 0.1), round(dh + 0.1)
    left, right = round(dw - 0.1), round(dw + 0.1)
    shape = (new_unpad[1] + top + bottom, new_unpad[0] + left + right)
    gain = (new_unpad[0] / w0, new_unpad[1] / h0)
    return Letterbox(shape, new_unpad, left, top, right, bottom, gain)


def apply_letterbox(
    image: np.ndarray, params: Letterbox, *, pad_value: int = PAD_VALUE
) -> np.ndarray:
    """Resize (bilinear, as Ultralytics) and pad ``image`` (H, W, 3) uint8 into the model input.

    Returns a new (h, w, 3) uint8 array with the channel order of ``image`` unchanged.
    """
    if image.shape[1::-1] != params.new_unpad:
        image = cv2.resize(image, params.new_unpad, interpolation=cv2.INTER_LINEAR)
        if not (params.top or params.bottom or params.left or params.right):
            return image  # already a fresh array: padding by zero would only copy it
    return cv2.copyMakeBorder(
        image,
        params.top,
        params.bottom,
        params.left,
        params.right,
        cv2.BORDER_CONSTANT,
        value=(pad_value,) * 3,
    )


def letterbox(
    image: np.ndarray,
    new_shape: int | tuple[int, int],
    *,
    auto: bool = False,
    stride: int = 32,
    pad_value: int = PAD_VALUE,
) -> tuple[np.ndarray, tuple[float, float], tuple[int, int]]:
    """Letterbox ``image`` (H, W, 3) uint8 like Ultralytics' ``LetterBox``.

    Returns ``(padded, gain, pad)``: the (h, w, 3) uint8 model input, the (x, y) scale from
    original to resized pixels and the (left, top) padding. A box in model-input pixels maps back
    with ``(x - pad_x) / gain_x``, which is what :func:`scale_boxes` does.
    """
    params = letterbox_params(image.shape[:2], new_shape, auto=auto, stride=stride)
    return apply_letterbox(image, params, pad_value=pad_value), params.gain, params.pad


def to_input_tensor(images: Sequence[np.ndarray], dtype: type = np.float32) -> np.ndarray:
    """Stack letterboxed (h, w, 3) uint8 RGB images into a (B, 3, h, w) tensor scaled to 0…1.

    ``dtype``: float32 or float16. Values are ``uint8 / dtype(255)``, as Ultralytics computes them.
    """
    if not images:
        raise ValueError("to_input_tensor needs at least one image, got none")
    shape = images[0].shape
    for im in images:
        if im.dtype != np.uint8 or im.ndim != 3 or im.shape[2] != 3 or im.shape != shape:
            raise ValueError(
                f"to_input_tensor needs (h, w, 3) uint8 images of one shape {shape}, "
                f"found {im.dtype} {im.shape}"
            )
    out: np.ndarray = np.empty((len(images), 3, shape[0], shape[1]), dtype=dtype)
    planes = np.empty((3, shape[0], shape[1]), dtype=np.uint8)
    for b, im in enumerate(images):
        _split_into(im, list(planes))
        _scale_into(planes, out[b])
    return out


class TensorBuffers:
    """Arrays that :func:`letterbox_tensor` reuses from call to call while shapes repeat.

    A fresh 2.6 MB tensor, its uint8 planes and the resized images each frame cost hundreds of
    page faults per 640x480 pair as glibc maps and unmaps them; reused, they cost none. The
    tensor returned with a ``TensorBuffers`` is overwritten by the next call given the same
    one: use it first (the detector hands it to onnxruntime at once) or copy it. One per
    thread: nothing here is locked.
    """

    def __init__(self) -> None:
        self._arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
        """The array called ``name`` with this shape and dtype (contents undefined)."""
        a = self._arrays.get(name)
        if a is None or a.shape != shape or a.dtype != dtype:
            a = self._arrays[name] = np.empty(shape, dtype=dtype)
        return a


def letterbox_tensor(
    images: Sequence[np.ndarray],
    params: Sequence[Letterbox],
    *,
    dtype: type = np.float32,
    pad_value: int = PAD_VALUE,
    buffers: TensorBuffers | None = None,
) -> np.ndarray:
    """Letterbox images straight into the (B, 3, h, w) model input tensor, scaled to 0…1.

    ``images``: uint8 (H, W, 3) RGB, (H, W, 4) RGBA (alpha is dropped) or (H, W) mono (copied to
    all three channels), each with its :func:`letterbox_params` (one ``shape`` for all).
    ``buffers``: reuse these arrays, the returned tensor included (see :class:`TensorBuffers`);
    without, every array is new.

    Bit for bit ``to_input_tensor([apply_letterbox(rgb, p) ...], dtype)`` of the RGB images, in
    fewer passes: each image is resized once in its own channel count (cv2's 8-bit bilinear
    resize is fixed-point, each channel computed as it would be alone), deinterleaved by
    ``cv2.split`` into contiguous uint8 planes with the padding around them, and divided into
    its slice of the tensor by one contiguous ``np.divide`` while the planes are in cache. The
    transposing divide and the ``copyMakeBorder`` copy of every pixel are what this saves.
    """
    if not images or len(images) != len(params):
        raise ValueError(
            f"letterbox_tensor needs one Letterbox per image, got {len(images)} images "
            f"and {len(params)} letterboxes"
        )
    h, w = params[0].shape
    if any(p.shape != (h, w) for p in params):
        found = sorted({p.shape for p in params})
        raise ValueError(f"letterbox_tensor needs one padded shape for all images, got {found}")
    for im in images:
        if im.dtype != np.uint8 or not (im.ndim == 2 or (im.ndim == 3 and im.shape[2] in (3, 4))):
            raise ValueError(
                "letterbox_tensor needs uint8 (H, W, 3), (H, W, 4) or (H, W) images, "
                f"found {im.dtype} {im.shape}"
            )
    bufs = buffers if buffers is not None else TensorBuffers()
    out = bufs.get("tensor", (len(images), 3, h, w), dtype)
    planes = bufs.get("planes", (3, h, w), np.uint8)
    for b, (image, p) in enumerate(zip(images, params, strict=True)):
        _letterbox_planes(image, p, planes, pad_value, bufs)
        _scale_into(planes, out[b])
    return out


def _letterbox_planes(
    image: np.ndarray, p: Letterbox, dst: np.ndarray, pad_value: int, bufs: TensorBuffers
) -> None:
    """Resize ``image`` (H, W[, C]) uint8 into ``dst`` (3, h, w) uint8 planes, padding around."""
    nw, nh = p.new_unpad
    top, left = p.top, p.left
    if p.top or p.bottom or p.left or p.right:
        dst[:, :top] = pad_value
        dst[:, top + nh :] = pad_value
        dst[:, top : top + nh, :left] = pad_value
        dst[:, top : top + nh, left + nw :] = pad_value
    roi = [dst[c, top : top + nh, left : left + nw] for c in range(3)]
    resize = image.shape[1::-1] != p.new_unpad
    if image.ndim == 2:
        if resize:
            _resize_into(image, roi[0])
        else:
            np.copyto(roi[0], image)
        np.copyto(roi[1], roi[0])
        np.copyto(roi[2], roi[0])
        return
    if resize:
        image = _resize_into(image, bufs.get("resized", (nh, nw, image.shape[2]), np.uint8))
    _split_into(image, roi)


def _resize_into(image: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Bilinear resize (Ultralytics' cv2.INTER_LINEAR) of ``image`` into ``dst``; returns dst."""
    got = cv2.resize(image, dst.shape[1::-1], dst=dst, interpolation=cv2.INTER_LINEAR)
    if got is not dst:  # cv2's dst contract is "may reallocate": keep the values either way
        np.copyto(dst, got)
    return dst


def _split_into(image: np.ndarray, planes: list[np.ndarray]) -> None:
    """Deinterleave the first three channels of (h, w, C) uint8 ``image`` into ``planes``."""
    extra = [np.empty(image.shape[:2], np.uint8) for _ in range(image.shape[2] - 3)]
    got = cv2.split(image, planes + extra)
    # cv2 writes in place when the views fit; else copy what it returned.
    for g, plane in zip(got[:3], planes, strict=True):
        if g is not plane:
            np.copyto(plane, g)


def _scale_into(planes: np.ndarray, out: np.ndarray) -> None:
    """``out = planes / 255`` in ``out``'s dtype: contiguous in, contiguous out."""
    # Divide (not multiply by 1/255) so values match Ultralytics' float division bit for bit.
    np.divide(planes, out.dtype.type(255.0), out=out, dtype=out.dtype)


def scale_boxes(boxes: np.ndarray, params: Letterbox, image_shape: tuple[int, int]) -> np.ndarray:
    """Map (n, 4) xyxy boxes from model-input pixels back to the original image, clipped to it.

    ``image_shape``: (h, w) of the original image. Returns a new (n, 4) float32 array; clipping
    is to [0, w] and [0, h], as Ultralytics' ``clip_boxes``.

    This inverts the letterbox that was applied. Ultralytics' ``scale_boxes`` instead re-derives
    the gain from the padded shape, which for a minimum-rectangle letterbox can miss the resize
    by a pixel (101x403 at 256: LetterBox makes it 256 px wide, scale_boxes assumes 255), moving
    its boxes by up to half a pixel; for static exports both are identical.
    """
    # Column pairs, not one broadcast clip: numpy's SIMD and scalar clip loops disagree on the
    # sign of a clipped -0.0, and this is the form the boxes were always computed in.
    out = np.asarray(boxes, dtype=np.float32).copy()
    left, top = params.pad
    gx, gy = params.gain
    out[:, [0, 2]] = (out[:, [0, 2]] - left) / np.float32(gx)
    out[:, [1, 3]] = (out[:, [1, 3]] - top) / np.float32(gy)
    h, w = image_shape[:2]
    out[:, [0, 2]] = out[:, [0, 2]].clip(0, w)
    out[:, [1, 3]] = out[:, [1, 3]].clip(0, h)
    return out


def nms_class_aware(
    boxes: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, iou: float
) -> np.ndarray:
    """Greedy NMS per class with ``cv2.dnn.NMSBoxes``, like ``torchvision.ops.batched_nms``.

    ``boxes``: (n, 4) xyxy; ``scores``: (n,); ``class_ids``: (n,) int. A box is dropped when its
    IoU with a higher-scoring kept box of the same class is *greater* than ``iou``. Returns kept
    indices, highest score first.

    Classes are separated by shifting each class's boxes by ``class * (span + 1)`` so boxes of
    different classes never overlap. This is torchvision's trick; ``cv2.dnn.NMSBoxesBatched``
    offsets by ``class * (max_coord + 1)``, which lets boxes with negative coordinates (YOLO boxes
    can poke out of the input) of one class touch another class's boxes.
    """
    n = len(scores)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    xyxy = np.asarray(boxes, dtype=np.float64)
    span = float(xyxy.max() - xyxy.min()) + 1.0
    offset = np.asarray(class_ids, dtype=np.float64)[:, None] * span
    xywh = np.empty_like(xyxy)
    xywh[:, :2] = xyxy[:, :2] + offset
    xywh[:, 2:] = xyxy[:, 2:] - xyxy[:, :2]
    # cv2 drops scores <= score_threshold and wants it >= 0; callers pass boxes already
    # filtered by ``score > conf >= 0``, so 0 keeps every candidate.
    scores32 = np.asarray(scores, dtype=np.float32)
    # cv2's stubs say Sequence; it takes (n, 4) float64 arrays as Rect2d (no int rounding).
    keep = cv2.dnn.NMSBoxes(xywh, scores32, 0.0, float(iou))  # type: ignore[arg-type]
    return np.asarray(keep, dtype=np.int64).reshape(-1)


def _check_thresholds(conf: float, iou: float | None = None) -> None:
    if not 0.0 <= conf <= 1.0:
        raise ValueError(f"confidence threshold must be in [0, 1], got {conf}")
    if iou is not None and not 0.0 <= iou <= 1.0:
        raise ValueError(f"IoU threshold must be in [0, 1], got {iou}")


def decode_yolo_raw(
    output: np.ndarray,
    conf: float = 0.25,
    iou: float = 0.7,
    max_det: int = 300,
    classes: Sequence[int] | None = None,
    *,
    agnostic: bool = False,
    max_nms: int = 30000,
) -> list[np.ndarray]:
    """Decode a raw YOLOv8/YOLO11 Detect output (B, 4 + nc, A) into per-image detections.

    Mirrors ``non_max_suppression`` with its predict defaults (``multi_label=False``): keep
    anchors whose best class score is ``> conf``, optionally only ``classes``, the ``max_nms``
    best, class-aware NMS at ``iou`` (``agnostic=True`` ignores classes), then the ``max_det``
    best. Returns B arrays of shape (n, 6) float32: x1, y1, x2, y2, score, class in input pixels.
    """
    _check_thresholds(conf, iou)
    if output.ndim != 3 or output.shape[1] < 5:
        raise ValueError(f"raw YOLO output must be (B, 4 + nc, A) with nc >= 1, got {output.shape}")
    out = np.asarray(output, dtype=np.float32)
    # The whole batch at once, then NMS image by image: after a network run every numpy call
    # starts cold (~10 us each), so the count of calls, not their size, is what costs here.
    # A row-wise max finds each anchor's best score; argmax down the columns of the C-order
    # (nc, A) scores is a strided reduction many times slower, so it runs only on the gathered
    # candidates above conf. Same picks: argmax's first maximum, and NaN rows fail `> conf`.
    top = out[:, 4:].max(1)  # (B, A)
    img, anchor = np.nonzero(top > conf)  # by image, then anchor: the old per-image order
    cand = out[img, :, anchor]  # (n, 4 + nc)
    best = cand[:, 4:].argmax(1)
    score = top[img, anchor]
    if classes is not None:
        sel = np.isin(best, np.asarray(list(classes)))
        img, cand, best, score = img[sel], cand[sel], best[sel], score[sel]
    dets = np.empty((len(img), 6), dtype=np.float32)
    half = cand[:, 2:4] / 2
    np.subtract(cand[:, 0:2], half, out=dets[:, 0:2])  # x1 = cx - w / 2, y1 = cy - h / 2
    np.add(cand[:, 0:2], half, out=dets[:, 2:4])
    dets[:, 4] = score
    dets[:, 5] = best
    bounds = np.searchsorted(img, np.arange(out.shape[0] + 1)).tolist()
    results = []
    for lo, hi in itertools.pairwise(bounds):
        d, cls = dets[lo:hi], best[lo:hi]
        if hi - lo > max_nms:
            order = np.argsort(-d[:, 4], kind="stable")[:max_nms]
            d, cls = d[order], cls[order]
        cls_for_nms = np.zeros(len(d), dtype=np.int64) if agnostic else cls
        kept = nms_class_aware(d[:, :4], d[:, 4], cls_for_nms, iou)[:max_det]
        results.append(d[kept])
    return results


def decode_end2end(
    output: np.ndarray,
    conf: float = 0.25,
    max_det: int = 300,
    classes: Sequence[int] | None = None,
) -> list[np.ndarray]:
    """Filter an end-to-end output (B, N, 6) as Ultralytics does: no NMS, the model did that.

    Keeps rows with ``score > conf`` (and a class in ``classes``), in the model's order, at most
    ``max_det``. Returns B arrays of shape (n, 6) float32: x1, y1, x2, y2, score, class.
    """
    _check_thresholds(conf)
    if output.ndim != 3 or output.shape[2] < 6:
        raise ValueError(f"end-to-end output must be (B, N, 6), got {output.shape}")
    results = []
    for pred in np.asarray(output, dtype=np.float32):
        keep = pred[:, 4] > conf
        if classes is not None:
            keep &= np.isin(pred[:, 5], np.asarray(list(classes), dtype=np.float32))
        results.append(pred[np.flatnonzero(keep)[:max_det], :6].copy())
    return results
