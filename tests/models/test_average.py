"""Weight averaging of detect exports (stereoviz.models.average, `stereoviz average-detector`).

The fixture is the tiny Ultralytics YOLOv8 export of the Ultralytics-equivalence test; its
"fine-tuned" siblings are copies with noise added to every convolution tensor, written here with
onnx's own helpers.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _cli import run_cli  # noqa: E402

from stereoviz.errors import ConfigError, ModelError  # noqa: E402

onnx = pytest.importorskip("onnx", reason="averaging needs the onnx package ([test] extra)")
from onnx import numpy_helper  # noqa: E402

from stereoviz.models.average import average_exports  # noqa: E402
from stereoviz.models.detector import Detector  # noqa: E402
from stereoviz.models.onnx_weights import graph_constants, read_export  # noqa: E402

TINY = Path(__file__).resolve().parent / "fixtures" / "ultralytics_tiny_dynamic.onnx"


def _sibling(path: Path, seed: int, *, names: str | None = None) -> Path:
    """TINY with N(0, 0.05·|w|max) noise on every initialiser (all of them are convolution
    weights and biases in this export); ``names``: replaces the metadata's class names."""
    rng = np.random.default_rng(seed)
    model = onnx.load(str(TINY))
    for t in model.graph.initializer:
        a = numpy_helper.to_array(t)
        noisy = a + rng.normal(scale=0.05 * float(np.abs(a).max()) + 1e-6, size=a.shape)
        t.CopyFrom(numpy_helper.from_array(noisy.astype(a.dtype), t.name))
    if names is not None:
        for p in model.metadata_props:
            if p.key == "names":
                p.value = names
    onnx.save(model, str(path))
    return path


def _raw(path: Path, x: np.ndarray) -> np.ndarray:
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return sess.run(None, {sess.get_inputs()[0].name: x})[0]


def _metadata(path: Path) -> dict[str, str]:
    return {p.key: p.value for p in onnx.load(str(path)).metadata_props}


def test_a_model_averaged_with_itself_is_that_model(tmp_path: Path):
    out = average_exports([TINY, TINY], tmp_path / "self.onnx").path
    a, b = read_export(TINY).weights, read_export(out).weights
    assert a.keys() == b.keys()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    x = np.random.default_rng(0).random((1, 3, 64, 96), dtype=np.float32)
    assert np.array_equal(_raw(TINY, x), _raw(out, x))


def test_the_average_is_the_weighted_mean_of_every_convolution(tmp_path: Path):
    b_path = _sibling(tmp_path / "b.onnx", 1)
    result = average_exports([TINY, b_path], tmp_path / "avg.onnx", weights=[1, 3])
    assert result.weights == (0.25, 0.75)
    assert result.template == TINY
    a, b = read_export(TINY).weights, read_export(b_path).weights
    avg = read_export(result.path)
    assert result.tensors == len(a) == len(avg.weights)
    for k in a:
        assert not np.allclose(a[k], b[k]), k  # the sibling differs everywhere
        expected = 0.25 * a[k].astype(np.float64) + 0.75 * b[k].astype(np.float64)
        np.testing.assert_allclose(avg.weights[k], expected, rtol=1e-6, atol=1e-7, err_msg=k)
    # Graph, metadata and class names are the template's, plus the sources.
    meta, src = _metadata(result.path), _metadata(TINY)
    assert {k: v for k, v in meta.items() if k != "averaged"} == src
    assert meta["averaged"] == (
        "weighted mean of the convolution weights of ultralytics_tiny_dynamic.onnx (0.25), "
        "b.onnx (0.75)"
    )
    assert avg.names == read_export(TINY).names
    # It runs as a detector, on a dynamic input, like its sources.
    det = Detector(result.path, threads=1, mode="sequential")
    try:
        assert det.names == Detector(TINY, threads=1, mode="sequential").names
        det.detect(np.zeros((120, 200, 3), np.uint8))
    finally:
        det.close()


def test_three_models_default_to_equal_shares(tmp_path: Path):
    paths = [TINY, _sibling(tmp_path / "b.onnx", 1), _sibling(tmp_path / "c.onnx", 2)]
    result = average_exports(paths, tmp_path / "avg.onnx")
    assert result.weights == pytest.approx((1 / 3, 1 / 3, 1 / 3))
    ws = [read_export(p).weights for p in paths]
    avg = read_export(result.path).weights
    for k in avg:
        np.testing.assert_allclose(avg[k], sum(w[k].astype(np.float64) for w in ws) / 3,
                                   rtol=1e-6, atol=1e-7)  # fmt: skip


@pytest.fixture(scope="module")
def int8_tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from make_ultralytics_fixture import draw, random_recipe

    from stereoviz.models.quantize import quantize_detector

    rng = np.random.default_rng(0)
    images = [draw(random_recipe(rng, 240, 320)) for _ in range(8)]
    out = tmp_path_factory.mktemp("q") / "tiny_int8.onnx"
    return quantize_detector(TINY, out, images, imgsz=(192, 256)).path


def test_an_int8_source_is_dequantised_into_the_float_graph(tmp_path: Path, int8_tiny: Path):
    result = average_exports([int8_tiny, TINY], tmp_path / "avg.onnx")
    assert result.template == TINY  # the first float export, not the first source
    q, f = read_export(int8_tiny).weights, read_export(TINY).weights
    avg = read_export(result.path).weights
    for k in f:
        np.testing.assert_allclose(avg[k], (q[k].astype(np.float64) + f[k]) / 2, rtol=1e-6,
                                   atol=1e-7)  # fmt: skip
    ops = {n.op_type for n in onnx.load(str(result.path)).graph.node}
    assert "DequantizeLinear" not in ops
    with pytest.raises(ModelError, match="no float export"):
        average_exports([int8_tiny, int8_tiny], tmp_path / "q.onnx")
    assert not (tmp_path / "q.onnx").exists()


def test_refuses_exports_of_other_networks(tmp_path: Path):
    other_names = _sibling(tmp_path / "names.onnx", 3, names="{0: 'a', 1: 'b', 2: 'c'}")
    with pytest.raises(ModelError, match=r"names\.onnx: its classes .* differ from"):
        average_exports([TINY, other_names], tmp_path / "x.onnx")

    model = onnx.load(str(TINY))
    t = model.graph.initializer[0]
    a = numpy_helper.to_array(t)
    t.CopyFrom(numpy_helper.from_array(a[:-1].copy(), t.name))
    onnx.save(model, str(tmp_path / "shape.onnx"))
    with pytest.raises(ModelError, match=r"shape\.onnx: not the same network as .*convolution"):
        average_exports([TINY, tmp_path / "shape.onnx"], tmp_path / "x.onnx")

    # A stored tensor that is not a convolution's (here a float constant of the head) must
    # agree: it is not averaged.
    model = onnx.load(str(TINY))
    name, tensor = next(
        (n, t)
        for n, t in graph_constants(model.graph).items()
        if t.data_type == onnx.TensorProto.FLOAT and numpy_helper.to_array(t).size > 1
    )
    tensor.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(tensor) + 1.0, tensor.name))
    onnx.save(model, str(tmp_path / "const.onnx"))
    with pytest.raises(ModelError, match=rf"const\.onnx: its tensor '{name}' differs"):
        average_exports([TINY, tmp_path / "const.onnx"], tmp_path / "x.onnx")
    assert not (tmp_path / "x.onnx").exists()


@pytest.mark.parametrize(
    ("weights", "match"),
    [([1.0], "1 given for 2 models"), ([1.0, -1.0], ">= 0"), ([0.0, 0.0], "all zero")],
)
def test_weight_errors(tmp_path: Path, weights, match):
    with pytest.raises(ConfigError, match=match):
        average_exports([TINY, TINY], tmp_path / "x.onnx", weights=weights)


def test_argument_errors_and_the_old_output_survives(tmp_path: Path):
    with pytest.raises(ConfigError, match="at least two models, found 1"):
        average_exports([TINY], tmp_path / "x.onnx")
    with pytest.raises(ConfigError, match="expected a .onnx path"):
        average_exports([TINY, TINY], tmp_path / "x.pt")
    with pytest.raises(ModelError, match="missing.onnx: not found"):
        average_exports([TINY, tmp_path / "missing.onnx"], tmp_path / "x.onnx")
    out = tmp_path / "keep.onnx"
    out.write_bytes(b"previous")
    bad = _sibling(tmp_path / "bad.onnx", 4, names="{0: 'z'}")
    with pytest.raises(ModelError):
        average_exports([TINY, bad], out)
    assert out.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.onnx", "keep.onnx"]


def test_cli_averages_and_reports(tmp_path: Path):
    b = _sibling(tmp_path / "b.onnx", 5)
    out = tmp_path / "avg.onnx"
    res = run_cli("average-detector", str(TINY), str(b), "-o", str(out), "--weights", "3", "1")
    assert res.returncode == 0, res.stderr
    assert f"wrote {out}" in res.stdout
    assert "127 convolution tensors averaged" in res.stdout
    assert "0.750" in res.stdout and "0.250" in res.stdout
    w = read_export(out).weights
    k = next(iter(w))
    np.testing.assert_allclose(
        w[k],
        0.75 * read_export(TINY).weights[k].astype(np.float64) + 0.25 * read_export(b).weights[k],
        rtol=1e-6,
        atol=1e-7,
    )
    bad = run_cli("average-detector", str(TINY), str(tmp_path / "nope.onnx"), "-o", str(out))
    assert bad.returncode == 1
    assert bad.stderr.strip().splitlines() == [
        f"stereoviz: error: {tmp_path / 'nope.onnx'}: not found"
    ]
