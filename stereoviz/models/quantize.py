"""Static INT8 quantisation of a YOLO detect export, for the 2-core CPUs stereoviz runs on.

onnxruntime's static quantiser in QDQ form: weights signed 8-bit per output channel, activations
unsigned 8-bit (the U8S8 pair that onnxruntime's x86 kernels, VNNI included, run fastest; the
weights kept to 7 bits by default, as x86 CPUs without VNNI saturate on full-range ones), the
activation ranges calibrated on real frames at the input size the model will run at. The detect
head's decoding (DFL softmax, anchor grid, box arithmetic, class sigmoid) stays in float: it is
cheap and a box is only as exact as those last steps; the head's box and class branches are
quantised like the rest of the network. The result is an ordinary ONNX model with the source's
Ultralytics metadata (``imgsz`` set to the calibrated size, a ``quantization`` entry added), so
:class:`Detector` runs it as it runs the float export. docs/detector.md measures speed and
accuracy against the float model.

Build-time only: needs the ``onnx`` package (the ``test`` and ``train`` extras carry it);
nothing here is imported at run time.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.errors import ConfigError, ModelError
from stereoviz.files import mkstemp_beside
from stereoviz.models.detector_eval import IMAGE_SUFFIXES, _dataset_yaml, _rgb, _split_images

METHODS: tuple[str, ...] = ("percentile", "minmax", "entropy")
#: Ops whose presence means a model is already quantised.
_QUANT_OPS = {"QuantizeLinear", "DequantizeLinear", "QLinearConv", "ConvInteger", "MatMulInteger"}
INSTALL_HINT = "quantisation needs the onnx package: pip install onnx (or the [test] extra)"


@dataclass(frozen=True)
class QuantizeResult:
    """``path``: the INT8 model written; ``input_size``: the (h, w) it was calibrated at and
    will run at by default; ``images``: calibration images used; ``excluded``: nodes kept in
    float (the head's decoding); ``seconds``: wall time of the calibration and conversion;
    ``reduce_range``: whether the weights are 7-bit."""

    path: Path
    input_size: tuple[int, int]
    images: int
    method: str
    excluded: int
    seconds: float
    size_bytes: int
    reduce_range: bool = True


# --------------------------------------------------------------------------------------------
# Calibration images
# --------------------------------------------------------------------------------------------


def calibration_images(
    sources: Sequence[str | Path], count: int, *, split: str = "train"
) -> list[np.ndarray]:
    """``count`` RGB images spread evenly over the sources, split between them equally.

    A source is a YOLO dataset (``data.yaml`` or a folder holding one: images of ``split``), a
    folder of images (``.jpg``, ``.png``, …, searched recursively) or a ``.mcap`` recording
    (left and right image of evenly spaced stereo frames). Images are taken at an even step
    through the sorted list, so the same sources give the same calibration set.
    """
    if count < 1:
        raise ConfigError(f"calibration: expected at least 1 image, asked for {count}")
    if not sources:
        raise ConfigError("calibration: no sources given (a data.yaml, image folder or .mcap)")
    share = [count // len(sources) + (i < count % len(sources)) for i in range(len(sources))]
    out: list[np.ndarray] = []
    for source, n in zip(sources, share, strict=True):
        if n:
            out += _source_images(Path(source), n, split)
    return out


def _source_images(path: Path, n: int, split: str) -> list[np.ndarray]:
    if path.suffix.lower() == ".mcap":
        if not path.is_file():
            raise ConfigError(f"calibration source {path}: not found")
        return _recording_images(path, n)
    if path.is_dir() and not (path / "data.yaml").is_file():
        files = sorted(f for f in path.rglob("*") if f.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise ConfigError(
                f"calibration source {path}: no images ({', '.join(IMAGE_SUFFIXES)}) in it and "
                "no data.yaml"
            )
    elif path.is_dir() or path.suffix.lower() in (".yaml", ".yml"):
        yaml_path, doc = _dataset_yaml(path)
        files = _split_images(yaml_path, doc, split)
    elif not path.exists():
        raise ConfigError(f"calibration source {path}: not found")
    else:
        raise ConfigError(
            f"calibration source {path}: expected a .mcap recording, a YOLO data.yaml or a "
            f"folder of images; found a {path.suffix or 'suffix-less'} file"
        )
    return [_read_image(f) for f in files[:: max(1, len(files) // n)][:n]]


def _read_image(path: Path) -> np.ndarray:
    import cv2

    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ConfigError(f"calibration image {path}: OpenCV cannot decode it")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _recording_images(path: Path, n: int) -> list[np.ndarray]:
    from stereoviz.io.mcap_reader import Recording

    with Recording(path) as rec:
        left = rec.topic_map.left_image
        counts = {t.name: t.count for t in rec.topics}
        pairs = max(1, (n + 1) // 2)
        step = max(1, counts.get(left or "", pairs) // pairs)
        out: list[np.ndarray] = []
        for k, frame in enumerate(rec.frames()):
            if k % step:
                continue
            for image in (frame.stereo.left, frame.stereo.right):
                if len(out) < n:
                    out.append(_rgb(image.data, f"calibration image {path}@{frame.stamp_ns}"))
            if len(out) >= n:
                break
    if not out:
        raise ConfigError(f"calibration source {path}: no stereo frames in it")
    return out


# --------------------------------------------------------------------------------------------
# Quantisation
# --------------------------------------------------------------------------------------------


def head_decode_nodes(model: Any) -> list[str]:
    """Names of the detect head's decoding nodes, to keep in float: the nodes of the module
    (``/model.N/``, Ultralytics' export naming) that writes the graph's output, less its box and
    class branches (``cv2.i``/``cv3.i``, ``one2one_`` in end-to-end heads: convolutions and
    their activations, quantised like the rest of the network)."""
    out_name = model.graph.output[0].name
    producer = next((nd for nd in model.graph.node if out_name in nd.output), None)
    match = re.match(r"(/model\.\d+/)", producer.name if producer is not None else "")
    if match is None:
        raise ModelError(
            "expected an Ultralytics export (the output written by a /model.N/ head node), "
            f"found output '{out_name}' written by "
            f"'{producer.name if producer is not None else 'no node'}'"
        )
    prefix = match.group(1)
    branch = re.compile(re.escape(prefix) + r"(one2one_)?cv[23]\.\d+/")
    return [
        nd.name
        for nd in model.graph.node
        if nd.name.startswith(prefix) and not branch.match(nd.name) and nd.op_type != "Conv"
    ]


def fixed_batches(tensors: Sequence[np.ndarray], batch: int) -> list[np.ndarray]:
    """(1, 3, h, w) tensors grouped into (batch, 3, h, w) ones for a fixed-batch export, which
    takes only full batches: the last group is filled up with repeats of its first frame (a
    repeat brings no value the calibration has not seen)."""
    groups = [list(tensors[i : i + batch]) for i in range(0, len(tensors), batch)]
    groups[-1] += [groups[-1][0]] * (batch - len(groups[-1]))
    return [np.concatenate(g) for g in groups]


class _Reader:
    """onnxruntime's CalibrationDataReader protocol over prepared input tensors."""

    def __init__(self, name: str, tensors: Sequence[np.ndarray]) -> None:
        self._name = name
        self._it: Iterator[np.ndarray] = iter(tensors)

    def get_next(self) -> dict[str, np.ndarray] | None:
        t = next(self._it, None)
        return None if t is None else {self._name: t}


def quantize_detector(
    model: str | Path,
    output: str | Path,
    images: Sequence[np.ndarray],
    *,
    imgsz: int | tuple[int, int] | None = None,
    method: str = "percentile",
    reduce_range: bool = True,
) -> QuantizeResult:
    """Write an INT8 copy of the float detect export ``model`` to ``output``.

    ``images``: calibration frames (RGB uint8, as the detector will see them; see
    :func:`calibration_images`), letterboxed exactly as :class:`Detector` letterboxes them at
    ``imgsz`` (default: the export's own). ``method``: how activation ranges are chosen from
    them: ``percentile`` (99.999 % of each histogram, the default: it ignores the rare outliers
    that widen a min/max range), ``minmax`` or ``entropy``. ``reduce_range`` (the default): 7-bit
    weights (−64…64), so that x86 CPUs without VNNI (AVX2 or AVX-512 alone), whose U8S8 kernels
    add pairs of u8 × s8 products in 16 bits (``vpmaddubsw``), cannot saturate; ``False`` uses
    all 8 bits, for models that will only run where those sums are exact (x86 with VNNI). The
    output is written atomically.
    """
    try:
        import onnx
        from onnxruntime.quantization import (
            CalibrationMethod,
            QuantFormat,
            QuantType,
            quantize_static,
        )
        from onnxruntime.quantization.shape_inference import quant_pre_process
    except ImportError:
        raise ModelError(INSTALL_HINT) from None
    from stereoviz.models.detector import Detector

    if method not in METHODS:
        raise ConfigError(
            f"calibration method must be one of {', '.join(METHODS)}, found {method!r}"
        )
    if not images:
        raise ConfigError("calibration: no images")
    src, out = Path(model), Path(output)
    t0 = time.perf_counter()
    det = Detector(src, threads=1, mode="sequential", imgsz=imgsz)
    try:
        graph = onnx.load(str(src))
        found = sorted({nd.op_type for nd in graph.graph.node} & _QUANT_OPS)
        if found:
            raise ModelError(f"{src}: already quantised (found {', '.join(found)} nodes)")
        if det._input_dtype != np.float32:
            raise ModelError(f"{src}: a float16 export; quantise the float32 export instead")
        tensors = [det._preprocess([im], reuse=False)[0] for im in images]
        if isinstance(det.batch, int) and det.batch > 1:
            tensors = fixed_batches(tensors, det.batch)
        input_name, input_size = det._input_name, det.input_size
    finally:
        det.close()

    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="stereoviz-quant-", dir=out.parent) as tmp:
        pre = Path(tmp) / "pre.onnx"
        # Shape inference and onnxruntime's graph fusions first, as onnxruntime recommends;
        # the symbolic pass cannot follow the anchor grid of a dynamic-shape export: skipped.
        with _quiet():
            quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
        excluded = head_decode_nodes(onnx.load(str(pre)))
        raw = Path(tmp) / "int8.onnx"
        methods = {
            "percentile": CalibrationMethod.Percentile,
            "minmax": CalibrationMethod.MinMax,
            "entropy": CalibrationMethod.Entropy,
        }
        with _quiet():
            quantize_static(
                str(pre),
                str(raw),
                _Reader(input_name, tensors),
                quant_format=QuantFormat.QDQ,
                per_channel=True,
                activation_type=QuantType.QUInt8,
                weight_type=QuantType.QInt8,
                nodes_to_exclude=excluded,
                reduce_range=reduce_range,
                calibrate_method=methods[method],
                extra_options={"ActivationSymmetric": False, "CalibMovingAverage": True},
            )
        q = onnx.load(str(raw))
        bits = " (7-bit, reduce_range)" if reduce_range else ""
        _set_metadata(
            q,
            imgsz=f"[{input_size[0]}, {input_size[1]}]",
            quantization=(
                f"int8 QDQ by onnxruntime static quantisation: U8 activations, S8 per-channel "
                f"weights{bits}, {method} calibration on {len(images)} images at "
                f"{input_size[0]}x{input_size[1]}; head decoding in float"
            ),
        )
        save_detector(q, out, "quantised")
    return QuantizeResult(
        path=out,
        input_size=(int(input_size[0]), int(input_size[1])),
        images=len(images),
        method=method,
        excluded=len(excluded),
        reduce_range=reduce_range,
        seconds=time.perf_counter() - t0,
        size_bytes=out.stat().st_size,
    )


def save_detector(model: Any, out: Path, what: str) -> None:
    """Write the ONNX ``model`` to ``out`` atomically (a temporary file beside it, then
    ``os.replace``: readers see the old file or the new one) and check that it loads as a
    detector (``what``: the kind of model, for the error)."""
    import onnx

    from stereoviz.models.detector import Detector

    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = mkstemp_beside(out)
    os.close(fd)
    try:
        onnx.save(model, tmp)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:
        Detector(out, threads=1, mode="sequential").close()
    except ModelError as exc:  # pragma: no cover - would be a bug in the writing
        raise ModelError(f"{out}: the {what} model does not load ({exc})") from None


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """onnxruntime's quantiser prints its histogram settings and logs advice at WARNING: neither
    is for stereoviz's users (errors still raise)."""
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        root.setLevel(level)


def _set_metadata(model: Any, **entries: str) -> None:
    props = {p.key: p.value for p in model.metadata_props}
    # The quantiser's own bookkeeping entries say nothing a user needs.
    for key in ("onnx.infer", "onnx.quant.pre_process"):
        props.pop(key, None)
    props.update(entries)
    del model.metadata_props[:]
    for key, value in props.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
