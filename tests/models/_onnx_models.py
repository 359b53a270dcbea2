"""Small ONNX models built in code with ``onnx.helper``, shaped like Ultralytics exports.

Nothing binary is committed: each test writes the model it needs into ``tmp_path``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17


def ultralytics_metadata(
    names: dict[int, str] | None = None,
    *,
    imgsz: tuple[int, int] = (64, 64),
    batch: int = 1,
    task: str = "detect",
    dynamic: bool = False,
    end2end: bool = False,
    nms: bool = False,
    stride: int = 32,
) -> dict[str, str]:
    """Metadata exactly as Ultralytics' exporter writes it: ``str()`` of each Python value."""
    names = names if names is not None else {0: "person", 1: "car"}
    args = {
        "batch": batch,
        "half": False,
        "dynamic": dynamic,
        "simplify": False,
        "opset": OPSET,
        "nms": nms,
    }
    meta = {
        "description": "Ultralytics YOLOv8n model trained on data.yaml",
        "author": "Ultralytics",
        "date": "2026-01-01T00:00:00+00:00",
        "version": "8.4.0",
        "license": "AGPL-3.0 License (https://ultralytics.com/license)",
        "docs": "https://docs.ultralytics.com",
        "stride": stride,
        "task": task,
        "head": "Detect",
        "batch": batch,
        "imgsz": list(imgsz),
        "names": names,
        "args": args,
        "channels": 3,
        "end2end": end2end,
    }
    return {k: str(v) for k, v in meta.items()}


def _save(graph: onnx.GraphProto, path: Path, metadata: dict[str, str] | None) -> Path:
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    for k, v in (metadata or {}).items():
        prop = model.metadata_props.add()
        prop.key, prop.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _images_input(
    batch: int | str,
    h: int | str,
    w: int | str,
    name: str = "images",
    dtype: int = TensorProto.FLOAT,
) -> onnx.ValueInfoProto:
    return helper.make_tensor_value_info(name, dtype, [batch, 3, h, w])


def constant_model(
    path: Path,
    output: np.ndarray,
    *,
    input_hw: tuple[int, int] = (64, 64),
    metadata: dict[str, str] | None = None,
    outputs: int = 1,
) -> Path:
    """A model whose output is the constant ``output`` (any shape), whatever the image.

    The input still feeds the graph (``output + 0 * mean(images)``) like a real network.
    ``outputs=2`` adds a second output (1, 32, 16, 16), as a segmentation export has.
    """
    nodes = [
        helper.make_node(
            "Constant",
            [],
            ["c"],
            value=numpy_helper.from_array(np.asarray(output, dtype=np.float32), "c"),
        ),
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node(
            "Constant",
            [],
            ["zero"],
            value=numpy_helper.from_array(np.zeros((), dtype=np.float32), "zero"),
        ),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["c", "m0"], ["output0"]),
    ]
    outs = [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(output.shape))]
    if outputs == 2:
        nodes.append(
            helper.make_node(
                "Constant",
                [],
                ["output1"],
                value=numpy_helper.from_array(np.zeros((1, 32, 16, 16), dtype=np.float32), "p"),
            )
        )
        outs.append(helper.make_tensor_value_info("output1", TensorProto.FLOAT, [1, 32, 16, 16]))
    graph = helper.make_graph(nodes, "constant", [_images_input(1, *input_hw)], outs)
    return _save(graph, path, metadata)


def colour_model(
    path: Path,
    anchor_boxes: np.ndarray,
    weights: np.ndarray,
    *,
    batch: int | str = "batch",
    input_hw: tuple[int | str, int | str] = (64, 64),
    metadata: dict[str, str] | None = None,
    half_input: bool = False,
) -> Path:
    """A tiny network whose detections depend on the image colour, with a real batch dimension.

    Output (B, 4 + nc, A): rows 0-3 are ``anchor_boxes`` (4, A) (cx, cy, w, h in input pixels),
    the same for every image; class ``c`` of anchor ``a`` scores ``mean(channel c) * weights[c, a]``
    where the mean is over the letterboxed input (0…1, padding included). ``nc`` ≤ 3.
    ``half_input`` declares a float16 input (as a GPU ``half=True`` export), cast to float inside.
    """
    nc, a = weights.shape
    assert anchor_boxes.shape == (4, a) and nc <= 3
    nodes = [
        helper.make_node("GlobalAveragePool", ["images"], ["gap"]),  # (B, 3, 1, 1)
        helper.make_node(
            "Constant",
            [],
            ["shape"],
            value=numpy_helper.from_array(np.array([0, 3, 1], dtype=np.int64), "shape"),
        ),
        helper.make_node("Reshape", ["gap", "shape"], ["means"]),  # (B, 3, 1)
        helper.make_node(
            "Constant",
            [],
            ["idx"],
            value=numpy_helper.from_array(np.arange(nc, dtype=np.int64), "idx"),
        ),
        helper.make_node("Gather", ["means", "idx"], ["cm"], axis=1),  # (B, nc, 1)
        helper.make_node(
            "Constant",
            [],
            ["w"],
            value=numpy_helper.from_array(weights.astype(np.float32)[None], "w"),
        ),
        helper.make_node("Mul", ["cm", "w"], ["scores"]),  # (B, nc, A)
        helper.make_node(
            "Constant",
            [],
            ["zero"],
            value=numpy_helper.from_array(np.zeros((), dtype=np.float32), "zero"),
        ),
        helper.make_node("Gather", ["means", "zero_i"], ["m1"], axis=1),  # (B, 1)
        helper.make_node(
            "Constant",
            [],
            ["zero_i"],
            value=numpy_helper.from_array(np.zeros((1,), dtype=np.int64), "zero_i"),
        ),
        helper.make_node("Mul", ["m1", "zero"], ["z"]),  # (B, 1, 1) zeros
        helper.make_node(
            "Constant",
            [],
            ["boxes_c"],
            value=numpy_helper.from_array(anchor_boxes.astype(np.float32)[None], "boxes_c"),
        ),
        helper.make_node("Add", ["z", "boxes_c"], ["boxes"]),  # (B, 4, A)
        helper.make_node("Concat", ["boxes", "scores"], ["output0"], axis=1),
    ]
    # Constants must come before their users in a topologically sorted graph.
    order = [
        "gap",
        "shape",
        "means",
        "idx",
        "cm",
        "w",
        "scores",
        "zero",
        "zero_i",
        "m1",
        "z",
        "boxes_c",
        "boxes",
        "output0",
    ]
    nodes.sort(key=lambda n: order.index(n.output[0]))
    if half_input:
        nodes.insert(0, helper.make_node("Cast", ["images16"], ["images"], to=TensorProto.FLOAT))
        image_input = _images_input(batch, *input_hw, name="images16", dtype=TensorProto.FLOAT16)
    else:
        image_input = _images_input(batch, *input_hw)
    graph = helper.make_graph(
        nodes,
        "colour",
        [image_input],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [batch, 4 + nc, a])],
    )
    return _save(graph, path, metadata)


def end2end_model(
    path: Path,
    rows: np.ndarray,
    *,
    batch: int | str = "batch",
    input_hw: tuple[int, int] = (64, 64),
    metadata: dict[str, str] | None = None,
) -> Path:
    """An end-to-end export: output (B, N, 6) = ``rows`` (N, 6) for every image of the batch."""
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=1),
        helper.make_node(
            "Constant",
            [],
            ["shape"],
            value=numpy_helper.from_array(np.array([-1, 1, 1], dtype=np.int64), "shape"),
        ),
        helper.make_node("Reshape", ["m", "shape"], ["m3"]),  # (B, 1, 1)
        helper.make_node(
            "Constant",
            [],
            ["zero"],
            value=numpy_helper.from_array(np.zeros((), dtype=np.float32), "zero"),
        ),
        helper.make_node("Mul", ["m3", "zero"], ["z"]),
        helper.make_node(
            "Constant",
            [],
            ["rows"],
            value=numpy_helper.from_array(rows.astype(np.float32)[None], "rows"),
        ),
        helper.make_node("Add", ["z", "rows"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes,
        "end2end",
        [_images_input(batch, *input_hw)],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [batch, rows.shape[0], 6])],
    )
    return _save(graph, path, metadata)
