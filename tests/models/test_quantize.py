"""INT8 quantisation of a YOLO export (stereoviz.models.quantize, `stereoviz quantize-detector`).

The fixture is the tiny Ultralytics YOLOv8 export the Ultralytics-equivalence test uses: a real
export's graph (node names, detect head, dynamic shapes), small enough to calibrate in seconds.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import _onnx_models as om  # noqa: E402
from _cli import run_cli  # noqa: E402
from make_ultralytics_fixture import draw, random_recipe  # noqa: E402

from stereoviz.errors import ConfigError, ModelError  # noqa: E402
from stereoviz.models.detector import Detector  # noqa: E402

onnx = pytest.importorskip("onnx", reason="quantisation needs the onnx package ([test] extra)")

from stereoviz.models import quantize as qm  # noqa: E402

FIXTURES = Path(__file__).resolve().parent / "fixtures"
TINY = FIXTURES / "ultralytics_tiny_dynamic.onnx"
REPO = Path(__file__).resolve().parents[2]


def _images(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [draw(random_recipe(rng, 240, 320)) for _ in range(n)]


@pytest.fixture(scope="module")
def quantised(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, qm.QuantizeResult]:
    out = tmp_path_factory.mktemp("q") / "tiny_int8.onnx"
    return out, qm.quantize_detector(TINY, out, _images(24), imgsz=(192, 256))


def _ops(path: Path) -> dict[str, str]:
    return {nd.name: nd.op_type for nd in onnx.load(str(path)).graph.node}


def test_quantised_model_is_int8_with_the_head_decoding_in_float(quantised):
    path, result = quantised
    model = onnx.load(str(path))
    nodes = list(model.graph.node)
    convs = [nd for nd in nodes if nd.op_type == "Conv"]
    producers = {out: nd for nd in nodes for out in nd.output}
    # Every convolution reads dequantised int8 activations and weights.
    for conv in convs:
        assert all(producers[i].op_type == "DequantizeLinear" for i in conv.input[:2]), conv.name
    # The head's decoding (DFL softmax, box arithmetic, class sigmoid) reads float tensors.
    head = qm.head_decode_nodes(onnx.load(str(TINY)))
    softmax = next(nd for nd in nodes if nd.op_type == "Softmax")
    assert softmax.name in head and producers[softmax.input[0]].op_type != "DequantizeLinear"
    assert 10 < result.excluded <= len(head)  # onnxruntime's pre-pass folds the constants
    # The head's class and box branches are quantised like the rest (activations included).
    branch_act = [nd for nd in nodes if "/cv3.0/" in nd.name and nd.op_type == "Sigmoid"]
    assert branch_act and all(
        producers[nd.input[0]].op_type == "DequantizeLinear" for nd in branch_act
    )
    assert not any("/cv3.0/" in name for name in head)
    assert result.input_size == (192, 256) and result.images == 24
    assert result.size_bytes == path.stat().st_size < TINY.stat().st_size


def test_metadata_carries_over_with_the_calibrated_size(quantised):
    path, _ = quantised
    src = Detector(TINY)
    det = Detector(path)
    assert det.names == src.names and det.task == "detect" and det.dynamic_shape
    assert det.input_size == (192, 256)  # the calibration size is the new default
    assert src.input_size != det.input_size
    note = det.metadata["quantization"]
    assert "int8 QDQ" in note and "percentile calibration on 24 images at 192x256" in note
    assert "onnx.quant.pre_process" not in det.metadata


def test_int8_outputs_follow_the_float_model(quantised):
    """Same images through both: box rows within a few input pixels, class scores within a few
    hundredths (8-bit activations), and the int8 model's top-scoring anchors are the float's."""
    path, _ = quantised
    f32, i8 = Detector(TINY, imgsz=(192, 256)), Detector(path)
    for image in _images(6, seed=1):
        tensor = f32._preprocess([image], reuse=False)[0]
        a = f32._infer(f32._sessions[0], tensor)[0]
        b = i8._infer(i8._sessions[0], tensor)[0]
        assert a.shape == b.shape
        assert np.abs(a[4:] - b[4:]).max() < 0.08
        assert np.median(np.abs(a[:4] - b[:4])) < 2.0
        top_a = set(np.argsort(a[4:].max(axis=0))[-5:])
        top_b = set(np.argsort(b[4:].max(axis=0))[-20:])
        assert top_a <= top_b


def test_quantisation_is_reproducible(quantised, tmp_path: Path):
    path, _ = quantised
    again = qm.quantize_detector(TINY, tmp_path / "again.onnx", _images(24), imgsz=(192, 256))
    assert again.path.read_bytes() == path.read_bytes()


def _conv_weight_codes(path: Path) -> np.ndarray:
    """Every int8 code of the convolution weights (the DequantizeLinear inputs feeding Conv)."""
    from onnx import numpy_helper

    model = onnx.load(str(path))
    inits = {t.name: t for t in model.graph.initializer}
    producers = {out: nd for nd in model.graph.node for out in nd.output}
    codes = []
    for conv in (nd for nd in model.graph.node if nd.op_type == "Conv"):
        deq = producers[conv.input[1]]
        codes.append(numpy_helper.to_array(inits[deq.input[0]]).ravel())
    return np.concatenate(codes)


def test_weights_are_7_bit_unless_full_range(quantised, tmp_path: Path):
    """By default weight codes lie in -64..64, so a u8 × s8 pair sum fits 16 bits
    (255 · 64 · 2 < 32768, the AVX2 kernels' vpmaddubsw); ``reduce_range=False`` uses all 8."""
    path, result = quantised
    codes = _conv_weight_codes(path).astype(int)
    assert result.reduce_range and codes.min() >= -64 and codes.max() <= 64
    assert codes.max() - codes.min() >= 120  # the 7 bits are used, not fewer
    note = Detector(path).metadata["quantization"]
    assert "S8 per-channel weights (7-bit, reduce_range)" in note
    out = tmp_path / "full.onnx"
    full = qm.quantize_detector(TINY, out, _images(24), imgsz=(192, 256), reduce_range=False)
    assert not full.reduce_range
    assert np.abs(_conv_weight_codes(out).astype(int)).max() == 127
    assert "7-bit" not in Detector(out).metadata["quantization"]
    # The 7-bit model's outputs follow the 8-bit model's.
    a7, a8 = Detector(path), Detector(out)
    tensor = a8._preprocess(_images(1, seed=3), reuse=False)[0]
    x8 = a8._infer(a8._sessions[0], tensor)[0]
    x7 = a7._infer(a7._sessions[0], tensor)[0]
    assert np.abs(x8[4:] - x7[4:]).max() < 0.1


def test_refuses_models_it_cannot_quantise(quantised, tmp_path: Path):
    path, _ = quantised
    with pytest.raises(ModelError, match=r"tiny_int8.onnx: already quantised \(found .*Quantize"):
        qm.quantize_detector(path, tmp_path / "x.onnx", _images(2))
    foreign = om.constant_model(
        tmp_path / "c.onnx", np.zeros((1, 6, 4), np.float32), metadata=om.ultralytics_metadata()
    )
    with pytest.raises(ModelError, match="expected an Ultralytics export"):
        qm.quantize_detector(foreign, tmp_path / "y.onnx", _images(2))
    with pytest.raises(ConfigError, match="method must be one of percentile, minmax, entropy"):
        qm.quantize_detector(TINY, tmp_path / "z.onnx", _images(2), method="kl")
    with pytest.raises(ModelError, match=r"nope.onnx not found"):
        qm.quantize_detector(tmp_path / "nope.onnx", tmp_path / "z.onnx", _images(2))
    assert not (tmp_path / "x.onnx").exists() and not (tmp_path / "y.onnx").exists()


def test_refuses_a_float16_export(tmp_path: Path):
    anchors = np.array([[32, 20], [32, 40], [20, 10], [20, 10]], dtype=np.float32)
    half = om.colour_model(
        tmp_path / "half.onnx",
        anchors,
        np.array([[0.9, 0.5], [0.3, 0.8]], dtype=np.float32),
        half_input=True,
        metadata=om.ultralytics_metadata(),
    )
    with pytest.raises(ModelError, match="half.onnx: a float16 export; quantise the float32"):
        qm.quantize_detector(half, tmp_path / "q.onnx", _images(2))


def test_fixed_batch_calibration_groups_fill_the_last_batch():
    frames = [np.full((1, 3, 2, 2), v, np.float32) for v in range(5)]
    groups = qm.fixed_batches(frames, 2)
    assert [g.shape for g in groups] == [(2, 3, 2, 2)] * 3
    assert [g[:, 0, 0, 0].tolist() for g in groups] == [[0, 1], [2, 3], [4, 4]]
    assert [g.shape[0] for g in qm.fixed_batches(frames, 5)] == [5]


def test_failed_quantisation_leaves_the_old_output(tmp_path: Path):
    out = tmp_path / "model.onnx"
    out.write_bytes(b"previous model")
    foreign = om.constant_model(
        tmp_path / "c.onnx", np.zeros((1, 6, 4), np.float32), metadata=om.ultralytics_metadata()
    )
    with pytest.raises(ModelError):
        qm.quantize_detector(foreign, out, _images(2))
    assert out.read_bytes() == b"previous model"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.onnx", "model.onnx"]


# --------------------------------------------------------------------------------------------
# Calibration sources
# --------------------------------------------------------------------------------------------


def _write_images(folder: Path, n: int) -> list[np.ndarray]:
    folder.mkdir(parents=True)
    images = _images(n, seed=2)
    for i, im in enumerate(images):
        cv2.imwrite(str(folder / f"{i:03d}.png"), cv2.cvtColor(im, cv2.COLOR_RGB2BGR))
    return images


def test_calibration_images_from_folders_and_datasets(tmp_path: Path):
    drawn = _write_images(tmp_path / "plain", 9)
    got = qm.calibration_images([tmp_path / "plain"], 3)
    # Evenly spaced through the sorted files (step 9 // 3 = 3), read back as RGB.
    assert [np.array_equal(g, drawn[i]) for i, g in zip((0, 3, 6), got, strict=True)] == [True] * 3

    ds = tmp_path / "ds"
    _write_images(ds / "images" / "train", 4)
    _write_images(ds / "images" / "val", 2)
    (ds / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames: [a]\n")
    assert len(qm.calibration_images([ds], 10)) == 4  # all a split has
    assert len(qm.calibration_images([ds / "data.yaml"], 10, split="val")) == 2
    # Shared between sources: 5 asked of two sources = 3 + 2.
    both = qm.calibration_images([tmp_path / "plain", ds], 5)
    assert len(both) == 5 and np.array_equal(both[0], drawn[0])


def test_calibration_images_from_a_recording():
    rec = REPO / "recordings" / "default.mcap"
    if not rec.is_file():
        pytest.skip(f"{rec} is not there")
    got = qm.calibration_images([rec], 5)
    assert len(got) == 5
    assert all(im.dtype == np.uint8 and im.ndim == 3 and im.shape[2] == 3 for im in got)
    assert not np.array_equal(got[0], got[2])  # different frames, not one repeated


def test_calibration_source_errors(tmp_path: Path):
    with pytest.raises(ConfigError, match=r"calibration source .*missing.mcap: not found"):
        qm.calibration_images([tmp_path / "missing.mcap"], 4)
    with pytest.raises(ConfigError, match=r"calibration source .*gone: not found"):
        qm.calibration_images([tmp_path / "gone"], 4)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match=r"empty: no images .* and no data.yaml"):
        qm.calibration_images([tmp_path / "empty"], 4)
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ConfigError, match=r"notes.txt: expected a .mcap recording, a YOLO"):
        qm.calibration_images([tmp_path / "notes.txt"], 4)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "a.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(ConfigError, match=r"a.jpg: OpenCV cannot decode it"):
        qm.calibration_images([tmp_path / "bad"], 1)
    with pytest.raises(ConfigError, match="at least 1 image, asked for 0"):
        qm.calibration_images([tmp_path / "empty"], 0)


def test_cli_quantizes_and_reports(tmp_path: Path):
    _write_images(tmp_path / "frames", 6)
    out = tmp_path / "out" / "int8.onnx"
    res = run_cli(
        "quantize-detector", str(TINY), str(tmp_path / "frames"), "-o", str(out),
        "--images", "6", "--imgsz", "160", "224", "--method", "minmax", "--full-range",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "calibrating on 6 images (minmax, 8-bit weights)" in res.stdout
    assert f"wrote {out}" in res.stdout and "input 160x224" in res.stdout
    assert "Number of histogram bins" not in res.stdout  # onnxruntime's chatter is hidden
    det = Detector(out)
    assert "minmax calibration on 6 images at 160x224" in det.metadata["quantization"]
    assert "7-bit" not in det.metadata["quantization"]
    assert det.names == {0: "red", 1: "green", 2: "blue"}
    bad = run_cli("quantize-detector", str(TINY), str(tmp_path / "none"), "-o", str(out))
    assert bad.returncode == 1 and "none: not found" in bad.stderr


def test_quantisation_writes_nothing_but_its_output(tmp_path: Path, monkeypatch):
    """onnxruntime's passes write temporary models; none may land in the working folder or
    beside the output."""
    work, out_dir = tmp_path / "cwd", tmp_path / "out"
    work.mkdir()
    monkeypatch.chdir(work)
    qm.quantize_detector(TINY, out_dir / "m.onnx", _images(3), imgsz=(96, 128))
    assert list(work.iterdir()) == []
    assert [p.name for p in out_dir.iterdir()] == ["m.onnx"]
