"""Reading convolution weights back out of detect ONNX exports, float and QDQ INT8."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from stereoviz.errors import ModelError
from stereoviz.models.detector import default_model_path
from stereoviz.models.onnx_weights import batchnorm_for, read_export
from stereoviz.pipeline.detection_metrics import box_iou
from tests.models._onnx_models import _save, ultralytics_metadata

RNG = np.random.default_rng(7)
NAMES = {0: "cone", 1: "pallet"}


def _two_conv_model(path: Path, *, quantized: bool) -> tuple[Path, dict[str, np.ndarray]]:
    """images -> Conv (model.0.conv, 3x3, bias) -> Conv (head's plain 1x1, constant-folded name).

    ``quantized``: the first convolution's weight and bias are ``DequantizeLinear`` of int8 and
    int32 initialisers with per-channel scales, as onnxruntime's QDQ quantiser writes them.
    Returns the path and the float tensors the file stands for.
    """
    w0 = RNG.normal(size=(4, 3, 3, 3)).astype(np.float32)
    b0 = RNG.normal(size=4).astype(np.float32)
    w1 = RNG.normal(size=(2, 4, 1, 1)).astype(np.float32)
    b1 = RNG.normal(size=2).astype(np.float32)
    inits = [numpy_helper.from_array(w1, "onnx::Conv_17"), numpy_helper.from_array(b1, "c1b")]
    nodes = []
    if quantized:
        q = RNG.integers(-127, 128, size=w0.shape).astype(np.int8)
        scale = RNG.uniform(0.001, 0.02, size=4).astype(np.float32)
        bq = RNG.integers(-5000, 5000, size=4).astype(np.int32)
        bscale = RNG.uniform(1e-5, 1e-4, size=4).astype(np.float32)
        w0 = (q.astype(np.float64) * scale[:, None, None, None]).astype(np.float32)
        b0 = (bq.astype(np.float64) * bscale).astype(np.float32)
        inits += [
            numpy_helper.from_array(q, "model.0.conv.weight_quantized"),
            numpy_helper.from_array(scale, "model.0.conv.weight_scale"),
            numpy_helper.from_array(np.zeros(4, np.int8), "model.0.conv.weight_zero_point"),
            numpy_helper.from_array(bq, "model.0.conv.bias_quantized"),
            numpy_helper.from_array(bscale, "model.0.conv.bias_quantized_scale"),
            numpy_helper.from_array(np.zeros(4, np.int32),
                                    "model.0.conv.bias_quantized_zero_point"),
        ]  # fmt: skip
        nodes += [
            helper.make_node(
                "DequantizeLinear",
                [
                    f"model.0.conv.{p}_quantized",
                    f"model.0.conv.{p}{s}_scale",
                    f"model.0.conv.{p}{s}_zero_point",
                ],
                [out],
                axis=0,
            )  # fmt: skip
            for p, s, out in (
                ("weight", "", "model.0.conv.weight_DequantizeLinear_Output"),
                ("bias", "_quantized", "model.0.conv.bias"),
            )
        ]
        w_name = "model.0.conv.weight_DequantizeLinear_Output"
    else:
        inits += [
            numpy_helper.from_array(w0, "model.0.conv.weight"),
            numpy_helper.from_array(b0, "model.0.conv.bias"),
        ]
        w_name = "model.0.conv.weight"
    nodes += [
        helper.make_node(
            "Conv", ["images", w_name, "model.0.conv.bias"], ["h"], name="/model.0/conv/Conv",
            pads=[1, 1, 1, 1],
        ),
        helper.make_node(
            "Conv", ["h", "onnx::Conv_17", "c1b"], ["output0"],
            name="/model.22/cv3.0/cv3.0.2/Conv",
        ),
    ]  # fmt: skip
    graph = helper.make_graph(
        nodes,
        "two_conv",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 8, 8])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 2, 8, 8])],
        inits,
    )
    expected = {
        "model.0.conv.weight": w0,
        "model.0.conv.bias": b0,
        "model.22.cv3.0.2.weight": w1,
        "model.22.cv3.0.2.bias": b1,
    }
    return _save(graph, path, ultralytics_metadata(NAMES)), expected


@pytest.mark.parametrize("quantized", [False, True])
def test_read_export_gives_each_convolution_its_state_dict_key(tmp_path: Path, quantized: bool):
    path, expected = _two_conv_model(tmp_path / "m.onnx", quantized=quantized)
    export = read_export(path)
    assert export.names == NAMES
    assert sorted(export.weights) == sorted(expected)
    for key, value in expected.items():
        assert export.weights[key].dtype == np.float32
        np.testing.assert_allclose(export.weights[key], value, rtol=1e-6, atol=0)


def test_dequantised_weights_compute_what_onnxruntime_computes(tmp_path: Path):
    """A float graph rebuilt from the dequantised weights gives onnxruntime's output of the
    QDQ graph: the reader applies scales and zero points as DequantizeLinear does."""
    path, _ = _two_conv_model(tmp_path / "q.onnx", quantized=True)
    w = read_export(path).weights
    float_path, _ = _two_conv_model(tmp_path / "f.onnx", quantized=False)
    model = onnx.load(str(float_path))
    for init in model.graph.initializer:
        key = {"onnx::Conv_17": "model.22.cv3.0.2.weight", "c1b": "model.22.cv3.0.2.bias"}.get(
            init.name, init.name
        )
        init.CopyFrom(numpy_helper.from_array(w[key], init.name))
    onnx.save(model, str(float_path))
    x = RNG.uniform(0, 1, size=(1, 3, 8, 8)).astype(np.float32)
    run = [ort.InferenceSession(str(p)).run(None, {"images": x})[0] for p in (path, float_path)]
    np.testing.assert_allclose(run[1], run[0], rtol=1e-5, atol=1e-5)


def test_shipped_detector_reads_as_a_fused_yolov8n():
    export = read_export(default_model_path())
    w = export.weights
    # 63 fused convolutions with a bias each, plus the bias-free DFL: a fused YOLOv8n's 127.
    assert len(w) == 127
    assert w["model.0.conv.weight"].shape == (16, 3, 3, 3)
    assert w["model.22.dfl.conv.weight"].shape == (1, 16, 1, 1)
    assert "model.22.dfl.conv.bias" not in w
    # The DFL's fixed weights are 0..15, which the shipped file's 7-bit weights (a step of
    # 15 / 64) keep to within half a step.
    np.testing.assert_allclose(
        w["model.22.dfl.conv.weight"].ravel(), np.arange(16), atol=15 / 64 / 2 + 1e-6
    )
    # Class head: one output channel per class.
    assert w["model.22.cv3.0.2.weight"].shape[0] == len(export.names) == 11


def test_batchnorm_for_restores_the_bias_in_inference_and_in_training():
    z = RNG.normal(loc=3.0, scale=2.5, size=(64, 5))  # (samples, channels)
    bias = RNG.normal(size=5)
    eps = 1e-3
    p = batchnorm_for(bias, z.mean(0), z.var(0), eps)
    inference = (z - p["running_mean"]) / np.sqrt(p["running_var"] + eps) * p["weight"] + p["bias"]
    np.testing.assert_allclose(inference, z + bias, rtol=1e-5, atol=1e-5)
    # Training normalises by the batch's own statistics: equal here, as the batch is the sample.
    training = (z - z.mean(0)) / np.sqrt(z.var(0) + eps) * p["weight"] + p["bias"]
    np.testing.assert_allclose(training, z + bias, rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="one vector each of one length"):
        batchnorm_for(bias, z.mean(0)[:3], z.var(0), eps)
    with pytest.raises(ValueError, match="negative"):
        batchnorm_for(bias, z.mean(0), -np.ones(5), eps)


def test_read_export_errors_name_the_file(tmp_path: Path):
    with pytest.raises(ModelError, match=r"nope.onnx: not found"):
        read_export(tmp_path / "nope.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x00not a protobuf\xff" * 10)
    with pytest.raises(ModelError, match=r"junk.onnx: not an ONNX model"):
        read_export(junk)
    relu = helper.make_graph(
        [helper.make_node("Relu", ["images"], ["output0"])],
        "relu",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 8, 8])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 3, 8, 8])],
    )
    with pytest.raises(ModelError, match=r"relu.onnx: has no Conv nodes"):
        read_export(_save(relu, tmp_path / "relu.onnx", None))
    computed = helper.make_graph(
        [
            helper.make_node("Relu", ["w"], ["w2"]),
            helper.make_node("Conv", ["images", "w2"], ["output0"], name="/model.0/conv/Conv"),
        ],
        "computed",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 8, 8])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 2, 8, 8])],
        [numpy_helper.from_array(np.ones((2, 3, 1, 1), np.float32), "w")],
    )
    with pytest.raises(ModelError, match=r"input 'w2' is computed by Relu, not a stored weight"):
        read_export(_save(computed, tmp_path / "computed.onnx", None))


def test_checkpoint_from_onnx_rebuilds_the_shipped_detector(tmp_path: Path):
    """With the training extra installed: the rebuilt checkpoint, run by Ultralytics, finds what
    the shipped INT8 export finds on frames of the shipped recording."""
    pytest.importorskip("ultralytics", reason="training extra (Ultralytics, torch) not installed")
    from ultralytics import YOLO

    from stereoviz.models.detector import Detector
    from stereoviz.models.train_detector import checkpoint_from_onnx

    data, frames = _recording_dataset(tmp_path, 6, ["a"])

    pt = checkpoint_from_onnx(default_model_path(), tmp_path / "rebuilt.pt", data, imgsz=512)
    net = YOLO(str(pt), task="detect")
    shipped = Detector(default_model_path())
    assert net.names == shipped.names
    found = 0
    for rgb in frames[:3]:
        ours = shipped.detect(rgb)
        theirs = net.predict(rgb[:, :, ::-1], imgsz=(384, 512), verbose=False)[0].boxes
        # INT8 activations move scores near the 0.25 threshold and boxes by a few pixels (IoU
        # down to 0.87 seen); compare the confident ones, each object's best box only (a second,
        # overlapping box of an object is fragile: IoU 0.72 with the first, NMS's limit is 0.7).
        strong: list = []
        for d in sorted(ours, key=lambda d: -d.score):
            if d.score > 0.5 and not any(
                s.class_id == d.class_id
                and box_iou(np.asarray([s.box]), np.asarray([d.box]))[0, 0] > 0.5
                for s in strong
            ):
                strong.append(d)
        for d in strong:
            # the best box of the same class (another class may claim the same pixels too)
            iou = box_iou(np.asarray([d.box]), theirs.xyxy.numpy())[0]
            iou[theirs.cls.numpy().astype(int) != d.class_id] = 0.0
            j = int(np.argmax(iou))
            assert iou[j] > 0.75
            # 7-bit weights: up to 0.077 seen (a jug that is also nearly a book)
            assert float(theirs.conf[j]) == pytest.approx(d.score, abs=0.1)
        found += len(strong)
    assert found >= 3

    with pytest.raises(ModelError, match=r"do not match yolov8s.yaml with 11 classes"):
        checkpoint_from_onnx(default_model_path(), tmp_path / "s.pt", data, arch="yolov8s.yaml")


def test_train_detector_fine_tunes_the_shipped_detector_on_other_classes(tmp_path: Path):
    """With the training extra installed: one short epoch from the shipped ONNX on a two-class
    dataset exports a two-class model whose backbone is still the shipped one."""
    pytest.importorskip("ultralytics", reason="training extra (Ultralytics, torch) not installed")
    import torch

    from stereoviz.models.detector import Detector
    from stereoviz.models.train_detector import train_detector

    data, _ = _recording_dataset(tmp_path, 4, ["cone", "cart"])

    res = train_detector(
        data, tmp_path / "mine.onnx", model=str(default_model_path()), imgsz=128, epochs=1,
        batch=4, workers=0, project=tmp_path / "runs", name="ft",
    )  # fmt: skip
    assert res.names == {0: "cone", 1: "cart"}
    assert Detector(res.onnx).names == {0: "cone", 1: "cart"}
    start = torch.load(tmp_path / "runs" / "ft.from-onnx.pt", weights_only=False)["model"]
    end = torch.load(res.weights, weights_only=False)
    end = (end.get("ema") or end["model"]).float().state_dict()
    w0, w1 = start.state_dict()["model.0.conv.weight"], end["model.0.conv.weight"]
    # One epoch of four images moves the first layer by a sliver; fresh weights would not be near.
    assert float((w1 - w0).norm() / w0.norm()) < 0.05
    assert end["model.22.cv3.0.2.weight"].shape[0] == 2


def _recording_dataset(root: Path, n: int, names: list[str]) -> tuple[Path, list[np.ndarray]]:
    """A YOLO dataset of ``n`` frames of the shipped recording, the same in train and val, each
    labelled with one box of class ``i % len(names)``. Returns data.yaml and the RGB frames."""
    import cv2

    from stereoviz.models.quantize import calibration_images

    repo = Path(__file__).resolve().parents[2]
    frames = calibration_images([repo / "recordings" / "default.mcap"], n)
    for split in ("train", "val"):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels" / split).mkdir(parents=True)
        for i, rgb in enumerate(frames):
            cv2.imwrite(str(root / "images" / split / f"{i}.jpg"), rgb[:, :, ::-1])
            label = f"{i % len(names)} 0.5 0.6 0.2 0.3\n"
            (root / "labels" / split / f"{i}.txt").write_text(label)
    data = root / "data.yaml"
    data.write_text(f"path: {root}\ntrain: images/train\nval: images/val\nnames: {names}\n")
    return data, frames
