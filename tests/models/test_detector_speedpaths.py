"""The detector's fast pre/post-processing paths give bit-identical results to the plain ones.

The references below are the straightforward implementations the fast paths replaced (RGB
conversion by copy, ``cv2.copyMakeBorder``, a stacked transposing divide, a full ``argmax`` over
every anchor, column-by-column box scaling). They live here, not in the package, so the package
keeps one implementation and these tests pin it to the plain one, bit for bit.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _onnx_models as om  # noqa: E402

from stereoviz.models.detector import Detector  # noqa: E402
from stereoviz.pipeline import detect_decode as dd  # noqa: E402

# ------------------------------------------------------------------------------------------------
# References
# ------------------------------------------------------------------------------------------------


def ref_rgb(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    return np.ascontiguousarray(image[:, :, :3])


def ref_letterbox(image: np.ndarray, p: dd.Letterbox) -> np.ndarray:
    if image.shape[1::-1] != p.new_unpad:
        image = cv2.resize(image, p.new_unpad, interpolation=cv2.INTER_LINEAR)
    return cv2.copyMakeBorder(
        image, p.top, p.bottom, p.left, p.right, cv2.BORDER_CONSTANT, value=(114, 114, 114)
    )


def ref_tensor(images: list[np.ndarray], dtype: type = np.float32) -> np.ndarray:
    batch = np.stack(images)
    out = np.empty((batch.shape[0], 3, batch.shape[1], batch.shape[2]), dtype=dtype)
    np.divide(batch.transpose(0, 3, 1, 2), dtype(255.0), out=out, dtype=dtype)
    return out


def ref_input(images: list[np.ndarray], params: list[dd.Letterbox], dtype: type) -> np.ndarray:
    return ref_tensor(
        [ref_letterbox(ref_rgb(im), p) for im, p in zip(images, params, strict=True)], dtype
    )


def ref_decode(
    output, conf=0.25, iou=0.7, max_det=300, classes=None, agnostic=False, max_nms=30000
):
    results = []
    for pred in np.asarray(output, dtype=np.float32):
        cls_scores = pred[4:]
        best = cls_scores.argmax(0)
        score = cls_scores[best, np.arange(pred.shape[1])]
        keep = score > conf
        if classes is not None:
            keep &= np.isin(best, np.asarray(list(classes)))
        idx = np.flatnonzero(keep)
        if len(idx) > max_nms:
            idx = idx[np.argsort(-score[idx], kind="stable")[:max_nms]]
        cx, cy, w, h = pred[0, idx], pred[1, idx], pred[2, idx], pred[3, idx]
        dets = np.empty((len(idx), 6), dtype=np.float32)
        dets[:, 0] = cx - w / 2
        dets[:, 1] = cy - h / 2
        dets[:, 2] = cx + w / 2
        dets[:, 3] = cy + h / 2
        dets[:, 4] = score[idx]
        dets[:, 5] = best[idx]
        cls_for_nms = np.zeros(len(idx), dtype=np.int64) if agnostic else best[idx]
        kept = dd.nms_class_aware(dets[:, :4], dets[:, 4], cls_for_nms, iou)[:max_det]
        results.append(dets[kept])
    return results


def ref_scale_boxes(boxes: np.ndarray, p: dd.Letterbox, image_shape) -> np.ndarray:
    out = np.asarray(boxes, dtype=np.float32).copy()
    left, top = p.pad
    gx, gy = p.gain
    out[:, [0, 2]] = (out[:, [0, 2]] - left) / np.float32(gx)
    out[:, [1, 3]] = (out[:, [1, 3]] - top) / np.float32(gy)
    h, w = image_shape[:2]
    out[:, [0, 2]] = out[:, [0, 2]].clip(0, w)
    out[:, [1, 3]] = out[:, [1, 3]].clip(0, h)
    return out


def assert_bit_identical(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape and a.dtype == b.dtype
    # Compare the bytes: equal values with another sign of zero or NaN payload would differ.
    assert a.tobytes() == b.tobytes()


def image(rng: np.random.Generator, h: int, w: int, channels: int) -> np.ndarray:
    shape = (h, w) if channels == 1 else (h, w, channels)
    return rng.integers(0, 256, shape, dtype=np.uint8)


# ------------------------------------------------------------------------------------------------
# Input tensor
# ------------------------------------------------------------------------------------------------

# (image h, w), model input (h, w), auto: odd sizes, exact 0.6 and 2x downscales, upscaling,
# no resize at all, padding on top/bottom or left/right or none.
GEOMETRIES = [
    ((480, 640), (288, 384), True),  # the shipped model's VGA case: resize, no padding
    ((480, 640), (288, 384), False),
    ((576, 768), (288, 384), False),  # exactly half: cv2's fast area path
    ((333, 517), (256, 320), False),  # odd, padded top and bottom
    ((517, 333), (320, 320), False),  # tall, padded left and right
    ((517, 333), (320, 320), True),
    ((97, 200), (64, 64), True),  # minimum rectangle with one row of padding
    ((31, 45), (64, 64), False),  # upscaling
    ((1, 3000), (64, 64), False),  # one row survives
    ((288, 384), (288, 384), False),  # no resize, no padding
    ((31, 64), (64, 64), False),  # no resize, padding only
]


@pytest.mark.parametrize(("shape", "new", "auto"), GEOMETRIES)
@pytest.mark.parametrize("channels", [3, 1, 4])
def test_letterbox_tensor_matches_reference(shape, new, auto, channels):
    rng = np.random.default_rng(hash((shape, new, auto, channels)) % 2**32)
    images = [image(rng, *shape, channels) for _ in range(2)]
    params = [dd.letterbox_params(shape, new, auto=auto) for _ in images]
    for batch in (1, 2):
        for dtype in (np.float32, np.float16):
            got = dd.letterbox_tensor(images[:batch], params[:batch], dtype=dtype)
            assert_bit_identical(got, ref_input(images[:batch], params[:batch], dtype))


def test_letterbox_tensor_mixed_inputs_in_one_batch():
    """Images of different sizes and channel counts, letterboxed to one static input."""
    rng = np.random.default_rng(7)
    images = [image(rng, 333, 517, 3), image(rng, 480, 640, 1), image(rng, 200, 97, 4)]
    params = [dd.letterbox_params(im.shape[:2], (256, 320)) for im in images]
    assert_bit_identical(dd.letterbox_tensor(images, params), ref_input(images, params, np.float32))


def test_letterbox_tensor_non_contiguous_rgb_view():
    """An RGB view of an RGBA frame (strides 4) works as a copy of it would."""
    rng = np.random.default_rng(8)
    rgba = image(rng, 121, 163, 4)
    view = rgba[:, :, :3]
    p = dd.letterbox_params(view.shape[:2], 64)
    assert_bit_identical(dd.letterbox_tensor([view], [p]), ref_input([rgba], [p], np.float32))


def test_tensor_buffers_are_reused_and_reshaped():
    rng = np.random.default_rng(9)
    bufs = dd.TensorBuffers()
    a, b = image(rng, 480, 640, 3), image(rng, 480, 640, 3)
    p = dd.letterbox_params((480, 640), (288, 384), auto=True)
    first = dd.letterbox_tensor([a, b], [p, p], buffers=bufs)
    expected_b = ref_input([b], [p], np.float32)
    second = dd.letterbox_tensor([b], [p], buffers=bufs)
    # Batch 1 after batch 2: a new tensor shape, so a new array (the old one is untouched) ...
    assert second is not first
    assert_bit_identical(second, expected_b)
    third = dd.letterbox_tensor([a], [p], buffers=bufs)
    # ... and the same shape again: the same array, overwritten, as documented.
    assert third is second
    assert_bit_identical(third, ref_input([a], [p], np.float32))
    # A padded geometry and a mono image through the same buffers: still exact.
    q = dd.letterbox_params((333, 517), (320, 320))
    mono = image(rng, 333, 517, 1)
    assert_bit_identical(
        dd.letterbox_tensor([mono], [q], buffers=bufs), ref_input([mono], [q], np.float32)
    )
    # The padding is refilled, not left from an earlier unpadded image.
    assert_bit_identical(
        dd.letterbox_tensor([a], [p], buffers=bufs), ref_input([a], [p], np.float32)
    )


def test_letterbox_tensor_without_buffers_returns_new_arrays():
    rng = np.random.default_rng(10)
    im = image(rng, 48, 64, 3)
    p = dd.letterbox_params(im.shape[:2], 64)
    first = dd.letterbox_tensor([im], [p])
    assert dd.letterbox_tensor([im], [p]) is not first


def test_letterbox_tensor_errors():
    p = dd.letterbox_params((48, 64), 64)
    q = dd.letterbox_params((48, 64), 32)
    im = np.zeros((48, 64, 3), np.uint8)
    with pytest.raises(ValueError, match="one Letterbox per image, got 1 images and 2"):
        dd.letterbox_tensor([im], [p, p])
    with pytest.raises(ValueError, match="got 0 images"):
        dd.letterbox_tensor([], [])
    with pytest.raises(ValueError, match=r"one padded shape.*\(32, 32\), \(64, 64\)"):
        dd.letterbox_tensor([im, im], [p, q])
    with pytest.raises(ValueError, match=r"uint8 \(H, W, 3\).*found float32 \(48, 64, 3\)"):
        dd.letterbox_tensor([im.astype(np.float32)], [p])
    with pytest.raises(ValueError, match=r"found uint8 \(48, 64, 1\)"):
        dd.letterbox_tensor([im[:, :, :1]], [p])


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_to_input_tensor_matches_reference(dtype):
    rng = np.random.default_rng(11)
    images = [image(rng, 37, 53, 3) for _ in range(3)]
    assert_bit_identical(dd.to_input_tensor(images, dtype), ref_tensor(images, dtype))
    # Every uint8 value, at every position modulo any SIMD width: the division is exact.
    every = np.arange(256 * 3 * 7, dtype=np.int64).astype(np.uint8).reshape(1, 1792, 3)
    assert_bit_identical(dd.to_input_tensor([every], dtype), ref_tensor([every], dtype))


def test_to_input_tensor_errors():
    a = np.zeros((4, 5, 3), np.uint8)
    with pytest.raises(ValueError, match="at least one image, got none"):
        dd.to_input_tensor([])
    with pytest.raises(ValueError, match=r"one shape \(4, 5, 3\), found uint8 \(4, 6, 3\)"):
        dd.to_input_tensor([a, np.zeros((4, 6, 3), np.uint8)])
    with pytest.raises(ValueError, match=r"found float32 \(4, 5, 3\)"):
        dd.to_input_tensor([a.astype(np.float32)])


@pytest.mark.parametrize(("shape", "new", "auto"), GEOMETRIES)
def test_apply_letterbox_matches_reference_and_never_aliases(shape, new, auto):
    rng = np.random.default_rng(12)
    im = image(rng, *shape, 3)
    p = dd.letterbox_params(shape, new, auto=auto)
    out = dd.apply_letterbox(im, p)
    assert_bit_identical(out, ref_letterbox(im, p))
    assert not np.shares_memory(out, im)


# ------------------------------------------------------------------------------------------------
# Decoding and box scaling
# ------------------------------------------------------------------------------------------------


def random_raw(rng: np.random.Generator, b: int, nc: int, a: int) -> np.ndarray:
    """(b, 4 + nc, a): plausible boxes, scores mostly low with some above 0.25."""
    out = np.empty((b, 4 + nc, a), dtype=np.float32)
    out[:, 0:2] = rng.uniform(-10, 330, (b, 2, a))
    out[:, 2:4] = rng.uniform(2, 80, (b, 2, a))
    out[:, 4:] = rng.beta(0.6, 6.0, (b, nc, a))
    return out


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"conf": 0.0},
        {"conf": 0.5, "iou": 0.3},
        {"classes": [1, 3]},
        {"agnostic": True},
        {"max_nms": 17, "max_det": 5},
        {"conf": 1.0},
    ],
)
def test_decode_matches_reference(seed, kwargs):
    rng = np.random.default_rng(seed)
    raw = random_raw(rng, 2, 11, 2268)
    # Ties between classes (the first maximum wins), NaN and infinite scores.
    raw[:, 7, :50] = raw[:, 6, :50] = 0.9
    raw[0, 4, 60:64] = np.nan
    raw[1, 5, 70:72] = np.inf
    got = dd.decode_yolo_raw(raw, **kwargs)
    want = ref_decode(raw, **kwargs)
    assert len(got) == len(want) == 2
    for g, w in zip(got, want, strict=True):
        assert_bit_identical(g, w)
    if kwargs == {}:
        assert all(len(g) > 5 for g in got)  # the case has real work in it


def test_decode_matches_reference_for_one_class_and_batch_one():
    rng = np.random.default_rng(5)
    raw = random_raw(rng, 1, 1, 500)
    (got,), (want,) = dd.decode_yolo_raw(raw, conf=0.2), ref_decode(raw, conf=0.2)
    assert_bit_identical(got, want)
    assert len(got) > 0


@pytest.mark.parametrize(("shape", "new", "auto"), GEOMETRIES)
def test_scale_boxes_matches_reference(shape, new, auto):
    rng = np.random.default_rng(13)
    p = dd.letterbox_params(shape, new, auto=auto)
    boxes = rng.uniform(-30, max(new) + 30, (64, 4)).astype(np.float32)
    boxes[0] = [-0.0, -0.0, 0.0, np.nan]
    assert_bit_identical(dd.scale_boxes(boxes, p, shape), ref_scale_boxes(boxes, p, shape))
    assert dd.scale_boxes(np.zeros((0, 4), np.float32), p, shape).shape == (0, 4)


# ------------------------------------------------------------------------------------------------
# The Detector on these paths
# ------------------------------------------------------------------------------------------------

ANCHORS = np.array([[32, 20], [32, 40], [20, 10], [20, 10]], dtype=np.float32)
WEIGHTS = np.array([[0.9, 0.5], [0.3, 0.8], [0.6, 0.4]], dtype=np.float32)


@pytest.fixture
def static_onnx(tmp_path: Path) -> Path:
    return om.colour_model(
        tmp_path / "static.onnx",
        ANCHORS,
        WEIGHTS,
        metadata=om.ultralytics_metadata({0: "a", 1: "b", 2: "c"}),
    )


@pytest.fixture
def dynamic_onnx(tmp_path: Path) -> Path:
    meta = om.ultralytics_metadata({0: "a", 1: "b", 2: "c"}, imgsz=(96, 128), dynamic=True)
    return om.colour_model(
        tmp_path / "dynamic.onnx", ANCHORS, WEIGHTS, input_hw=("h", "w"), metadata=meta
    )


@pytest.mark.parametrize("model", ["static_onnx", "dynamic_onnx"])
@pytest.mark.parametrize("sizes", [[(480, 640)], [(480, 640), (480, 640)], [(97, 131), (55, 60)]])
@pytest.mark.parametrize("channels", [3, 1, 4])
def test_detector_tensor_is_the_reference_tensor(request, model, sizes, channels):
    det = Detector(request.getfixturevalue(model))
    rng = np.random.default_rng(14)
    images = [image(rng, h, w, channels) for h, w in sizes]
    tensor, params, _ = det._preprocess(images)
    # The reference: Ultralytics' minimum rectangle for a free-shape export and one image size.
    auto = det.dynamic_shape and len(set(sizes)) == 1
    expected = [dd.letterbox_params(s, det.input_size, auto=auto) for s in sizes]
    assert params == expected
    assert_bit_identical(tensor, ref_input(images, expected, np.float32))


def test_detector_detections_for_mono_and_rgba_equal_their_rgb(dynamic_onnx: Path):
    det = Detector(dynamic_onnx, conf=0.0)
    rng = np.random.default_rng(15)
    grey = image(rng, 97, 131, 1)
    rgba = image(rng, 97, 131, 4)
    assert det.detect(grey) == det.detect(ref_rgb(grey))
    assert det.detect(rgba) == det.detect(ref_rgb(rgba))
    # Grey: equal channel means, so anchor 0 is best as class 0 (0.9) and anchor 1 as class 1.
    assert [d.class_id for d in det.detect(grey)] == [0, 1]


@pytest.mark.parametrize("mode", ["sequential", "parallel", "batched"])
def test_pair_modes_keep_both_tensors_apart(dynamic_onnx: Path, mode: str):
    """Two images of a pair are preprocessed before either is run: separate buffers."""
    red = np.zeros((48, 64, 3), np.uint8)
    red[..., 0] = 255
    green = np.zeros((48, 64, 3), np.uint8)
    green[..., 1] = 255
    det = Detector(dynamic_onnx, mode=mode, threads=2)
    single = Detector(dynamic_onnx)
    for _ in range(2):  # the second round runs on reused buffers
        left, right = det.detect_pair(red, green)
        assert left == single.detect(red) and right == single.detect(green)
        assert left[0].class_name == "a" and right[0].class_name == "b"
    det.close()


def test_threads_sharing_a_detector_use_their_own_buffers(dynamic_onnx: Path):
    det = Detector(dynamic_onnx, conf=0.0)
    rng = np.random.default_rng(16)
    images = [image(rng, 48, 64, 3) for _ in range(4)]
    expected = [Detector(dynamic_onnx, conf=0.0).detect(im) for im in images]
    errors: list[str] = []

    def work(k: int) -> None:
        for _ in range(30):
            if det.detect(images[k]) != expected[k]:
                errors.append(f"thread {k}")
                return

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


def test_bench_detector_times_pre_and_post_per_input_encoding(static_onnx: Path):
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_detector.py"
    spec = importlib.util.spec_from_file_location("bench_detector", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    pair = bench.make_pair(np.random.default_rng(0))
    figures = bench.bench_prepost(Detector(static_onnx), pair, 2)
    assert list(figures) == ["rgb8", "mono8", "rgba8"]
    assert all(f["pre"] > 0 and f["post"] > 0 for f in figures.values())
