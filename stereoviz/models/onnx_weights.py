"""Read the convolution weights back out of an Ultralytics detect ONNX export (float or QDQ INT8).

An Ultralytics export folds each batch norm into the convolution before it, so the file holds one
weight and one bias per convolution, named after the fused module (``model.0.conv.weight``). The
INT8 copy made by :mod:`stereoviz.models.quantize` stores them as ``DequantizeLinear`` of
integers, which :func:`read_export` dequantises (``(q - zero_point) * scale`` per output
channel). :func:`batchnorm_for` then gives a batch norm that reproduces a fused convolution's
bias in inference and matches the statistics it sees in training, so the network can be trained
further (:func:`stereoviz.models.train_detector.checkpoint_from_onnx`): this is how the shipped
detector, which ships only as ONNX, is fine-tuned.

numpy and onnx only (``onnx`` is in the test and training extras, not needed at run time).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.errors import ModelError
from stereoviz.models.detector import _check_names, _parse_metadata

_SUFFIXES = ("_DequantizeLinear_Output", "_quantized")


@dataclass(frozen=True)
class ExportWeights:
    """What :func:`read_export` takes from an export: ``weights`` (float32, keyed like a fused
    state dict) and the class ``names`` from its metadata (empty when it has none)."""

    weights: dict[str, np.ndarray]
    names: dict[int, str]


def read_export(path: str | Path) -> ExportWeights:
    """Float32 weight and bias of every ``Conv`` node, keyed like a fused PyTorch state dict,
    and the class names Ultralytics wrote into the metadata.

    Keys come from the weight tensor's name when it is a parameter name (``….weight``), else from
    the node's scope (``/model.22/cv3.2/cv3.2.2/Conv`` → ``model.22.cv3.2.2``). A convolution
    without a bias (Ultralytics' DFL) has only its weight.
    """
    return export_weights(load_export(path), path)


def load_export(path: str | Path) -> Any:
    """The ``onnx.ModelProto`` in ``path``, or :class:`ModelError` saying why not."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: not found")
    try:
        import onnx
    except ImportError:
        raise ModelError(
            f"{path}: reading ONNX weights needs the onnx package (pip install onnx)"
        ) from None
    try:
        return onnx.load(str(path))
    except Exception as exc:  # noqa: BLE001 - onnx raises DecodeError, OSError, ValueError
        raise ModelError(f"{path}: not an ONNX model ({type(exc).__name__}: {exc})") from None


def export_weights(proto: Any, path: str | Path) -> ExportWeights:
    """:func:`read_export` of an already loaded ``proto`` (``path``: for the errors)."""
    from onnx import numpy_helper

    graph = proto.graph
    meta = _parse_metadata({p.key: p.value for p in proto.metadata_props}, path)
    names = _check_names(meta["names"], f"{path} metadata") if "names" in meta else {}
    inits = {t.name: t for t in graph.initializer}
    producers = {out: node for node in graph.node for out in node.output}
    constants = graph_constants(graph)

    def tensor(name: str) -> np.ndarray:
        if name in inits:
            return numpy_helper.to_array(inits[name])
        if name in constants:
            return numpy_helper.to_array(constants[name])
        node = producers.get(name)
        if node is not None and node.op_type == "DequantizeLinear":
            return _dequantize(node, tensor)
        raise ModelError(
            f"{path}: convolution input '{name}' is computed by "
            f"{node.op_type if node else 'nothing'}, not a stored weight "
            "(supported: float initialisers and DequantizeLinear of initialisers)"
        )

    out = {key: tensor(name).astype(np.float32) for key, name in conv_parameters(graph, path)}
    return ExportWeights(out, names)


def graph_constants(graph: Any) -> dict[str, Any]:
    """Output name → ``TensorProto`` of each ``Constant`` node of ``graph`` holding a tensor."""
    return {
        node.output[0]: node.attribute[0].t
        for node in graph.node
        if node.op_type == "Constant" and node.attribute and node.attribute[0].name == "value"
    }


def conv_parameters(graph: Any, path: str | Path) -> list[tuple[str, str]]:
    """``(key, tensor name)`` of every ``Conv`` node's weight and bias in ``graph`` (an
    ``onnx.GraphProto``): the fused state-dict key (``model.0.conv.weight``) and the graph
    tensor that feeds it. Keys as :func:`read_export` describes them."""
    convs = [n for n in graph.node if n.op_type == "Conv"]
    if not convs:
        raise ModelError(f"{path}: has no Conv nodes, so it holds no convolution weights")
    found: list[tuple[str, str]] = []
    for node in convs:
        prefix = _module_name(node.input[1]) or _scope_name(node.name)
        if not prefix:
            raise ModelError(f"{path}: cannot tell which module Conv node '{node.name}' is")
        for key, name in zip(("weight", "bias"), node.input[1:3], strict=False):
            if name:
                found.append((f"{prefix}.{key}", name))
    return found


def _dequantize(node: Any, tensor: Any) -> np.ndarray:
    """``DequantizeLinear``: ``(x - zero_point) * scale``, per-tensor or along ``axis``."""
    x = tensor(node.input[0]).astype(np.float64)
    scale = tensor(node.input[1]).astype(np.float64)
    zero = (
        tensor(node.input[2]).astype(np.float64) if len(node.input) > 2 and node.input[2] else 0.0
    )
    axis = next((a.i for a in node.attribute if a.name == "axis"), 1)
    if np.ndim(scale) == 1 and x.ndim > 1:
        shape = [1] * x.ndim
        shape[axis] = -1
        scale = scale.reshape(shape)
        zero = np.reshape(zero, shape) if np.ndim(zero) == 1 else zero
    return (x - zero) * scale


def _module_name(tensor_name: str) -> str:
    """``model.0.conv.weight_DequantizeLinear_Output`` → ``model.0.conv``; '' if not a param."""
    name = tensor_name
    for suffix in _SUFFIXES:
        name = name.removesuffix(suffix)
    return name.removesuffix(".weight") if name.endswith(".weight") else ""


def _scope_name(node_name: str) -> str:
    """Module path from a torch.onnx scope of a node: ``/model.2/m.0/cv1/conv/Conv`` gives
    ``model.2.m.0.cv1.conv``.

    A child of a Sequential repeats its parent's name (``cv3.2`` then ``cv3.2.2``) and replaces it.
    """
    parts: list[str] = []
    for part in node_name.strip("/").split("/")[:-1]:
        if parts and part.startswith(parts[-1] + "."):
            parts[-1] = part
        else:
            parts.append(part)
    return ".".join(parts)


def batchnorm_for(
    bias: np.ndarray, mean: np.ndarray, var: np.ndarray, eps: float
) -> dict[str, np.ndarray]:
    """Batch-norm parameters that turn an unbiased convolution's output ``z`` into ``z + bias``.

    ``mean`` and ``var``: per-channel statistics of ``z`` over representative inputs. With
    ``running_mean = mean``, ``running_var = var``, ``weight = sqrt(var + eps)`` and
    ``bias' = bias + mean``, inference gives ``(z - mean) / sqrt(var + eps) * weight + bias'
    = z + bias`` exactly, and in training, where the batch's own statistics replace the running
    ones, it gives nearly that as long as batches look like the inputs measured.
    """
    bias = np.asarray(bias, dtype=np.float64)
    mean = np.asarray(mean, dtype=np.float64)
    var = np.asarray(var, dtype=np.float64)
    if not (bias.shape == mean.shape == var.shape) or bias.ndim != 1:
        raise ValueError(
            f"batchnorm_for: bias, mean and var must be one vector each of one length, found "
            f"{bias.shape}, {mean.shape}, {var.shape}"
        )
    if np.any(var < 0):
        raise ValueError("batchnorm_for: a variance is negative")
    return {
        "weight": np.sqrt(var + eps).astype(np.float32),
        "bias": (bias + mean).astype(np.float32),
        "running_mean": mean.astype(np.float32),
        "running_var": var.astype(np.float32),
    }
