"""Average the weights of several detect ONNX exports of one network (a "model soup").

Networks fine-tuned from one starting point can be averaged weight by weight, and the mean often
scores better than each of them (Wortsman et al., "Model soups", ICML 2022; Izmailov et al.,
"Averaging weights leads to wider optima", UAI 2018). An Ultralytics export has each batch norm
folded into its convolution, so the network's parameters are exactly its convolutions' weights
and biases (:func:`stereoviz.models.onnx_weights.read_export`); the mean is taken over those, in
float64, and written into a copy of the first *float* export among the sources (an INT8 copy has
no float graph to write into, but it may be a source: its weights are dequantised). Quantise the
result afterwards with :func:`stereoviz.models.quantize.quantize_detector`.

numpy and onnx only, like :mod:`stereoviz.models.onnx_weights`: no torch, no Ultralytics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereoviz.errors import ConfigError, ModelError
from stereoviz.models.onnx_weights import (
    conv_parameters,
    export_weights,
    graph_constants,
    load_export,
)
from stereoviz.models.quantize import _QUANT_OPS, INSTALL_HINT, _set_metadata, save_detector


@dataclass(frozen=True)
class AverageResult:
    """``path``: the averaged float export; ``template``: the source whose graph it copies;
    ``weights``: each source's share (summing to 1); ``tensors``: convolution tensors averaged."""

    path: Path
    template: Path
    sources: tuple[Path, ...]
    weights: tuple[float, ...]
    tensors: int
    size_bytes: int


def _shares(n: int, weights: Sequence[float] | None) -> tuple[float, ...]:
    if weights is None:
        return tuple(1.0 / n for _ in range(n))
    if len(weights) != n:
        raise ConfigError(f"weights: {len(weights)} given for {n} models (one a model)")
    if any(not np.isfinite(w) or w < 0 for w in weights):
        raise ConfigError(f"weights: expected finite numbers >= 0, found {list(weights)}")
    total = float(sum(weights))
    if total <= 0:
        raise ConfigError("weights: all zero")
    return tuple(float(w) / total for w in weights)


def average_exports(
    models: Sequence[str | Path],
    output: str | Path,
    *,
    weights: Sequence[float] | None = None,
) -> AverageResult:
    """Write to ``output`` the export whose convolution weights and biases are the weighted mean
    of ``models``' (``weights``: one a model, normalised to sum 1; default equal).

    The sources must be exports of one architecture with one class list (same convolutions,
    same shapes, same names), else :class:`ModelError` names the file that differs. Every other
    stored tensor of the template (the DFL and anchor constants) must be equal in the other float
    sources. The output keeps the template's graph and metadata and adds an ``averaged`` entry
    listing the sources; it is written atomically.
    """
    try:
        from onnx import numpy_helper
    except ImportError:
        raise ModelError(INSTALL_HINT) from None

    paths = tuple(Path(m) for m in models)
    if len(paths) < 2:
        raise ConfigError(f"averaging needs at least two models, found {len(paths)}")
    shares = _shares(len(paths), weights)
    out = Path(output)
    if out.suffix != ".onnx":
        raise ConfigError(f"output {out}: expected a .onnx path")

    loaded = [load_export(p) for p in paths]
    exports = [export_weights(proto, p) for proto, p in zip(loaded, paths, strict=True)]
    first = exports[0]
    shapes = {k: v.shape for k, v in first.weights.items()}
    for path, exp in zip(paths[1:], exports[1:], strict=True):
        if exp.names != first.names:
            raise ModelError(
                f"{path}: its classes {exp.names} differ from {paths[0]}'s {first.names}"
            )
        other = {k: v.shape for k, v in exp.weights.items()}
        if other != shapes:
            key = next(
                (k for k in sorted(set(shapes) | set(other)) if shapes.get(k) != other.get(k)), ""
            )
            raise ModelError(
                f"{path}: not the same network as {paths[0]} (convolution '{key}': "
                f"{other.get(key, 'missing')} against {shapes.get(key, 'missing')})"
            )

    protos = {
        path: proto
        for path, proto in zip(paths, loaded, strict=True)
        if not {n.op_type for n in proto.graph.node} & _QUANT_OPS
    }
    if not protos:
        raise ModelError(
            "no float export among the models (all are quantised): give at least one float "
            "export, whose graph the average is written into, and quantise the result"
        )
    template = next(p for p in paths if p in protos)
    proto = protos[template]
    graph = proto.graph

    mean = {
        key: sum(
            (s * e.weights[key].astype(np.float64) for s, e in zip(shares, exports, strict=True)),
            start=np.zeros(shape),
        )
        for key, shape in shapes.items()
    }

    stored = {t.name: t for t in graph.initializer}
    constants = graph_constants(graph)
    written: set[str] = set()
    for key, name in conv_parameters(graph, template):
        target = stored[name] if name in stored else constants.get(name)
        if target is None:  # pragma: no cover - export_weights would have raised
            raise ModelError(f"{template}: convolution input '{name}' is not a stored tensor")
        dtype = numpy_helper.to_array(target).dtype
        target.CopyFrom(numpy_helper.from_array(mean[key].astype(dtype), name))
        written.add(name)

    # The rest of the template's stored tensors (initialisers and constants) are not trained;
    # they must agree.
    for path, other in protos.items():
        if path == template:
            continue
        theirs = {t.name: t for t in other.graph.initializer} | graph_constants(other.graph)
        for name, tensor in (stored | constants).items():
            if name in written or name not in theirs:
                continue
            a, b = numpy_helper.to_array(tensor), numpy_helper.to_array(theirs[name])
            if a.shape != b.shape or not np.array_equal(a, b):
                raise ModelError(
                    f"{path}: its tensor '{name}' differs from {template}'s, and only "
                    "convolution weights are averaged"
                )

    _set_metadata(
        proto,
        averaged="weighted mean of the convolution weights of "
        + ", ".join(f"{p.name} ({s:.3g})" for p, s in zip(paths, shares, strict=True)),
    )
    save_detector(proto, out, "averaged")
    return AverageResult(
        path=out,
        template=template,
        sources=paths,
        weights=shares,
        tensors=len(written),
        size_bytes=out.stat().st_size,
    )
