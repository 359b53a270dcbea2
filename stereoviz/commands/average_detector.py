"""``stereoviz average-detector``: the weight average of fine-tuned YOLO exports of one network."""

from __future__ import annotations

import argparse

HELP = "average the weights of YOLO ONNX exports of one network (fine-tuned from one start)"

EPILOG = """\
The models must be exports of one architecture with one class list, best fine-tuned from one
starting point (for instance the shipped detector and a run of train-detector --model on it).
INT8 copies may be among them (their weights are dequantised), but the average is written into
the graph of the first float export, so at least one must be float. The result is float:
quantise it with `stereoviz quantize-detector OUT.onnx DATA -o OUT_int8.onnx` and score it with
`stereoviz evaluate-detector --model`. Needs the onnx package (the [test] or [train] extra).
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument(
        "models", nargs="+", metavar="MODEL.onnx", help="detect exports to average (two or more)"
    )
    parser.add_argument(
        "--output", "-o", required=True, metavar="OUT.onnx", help="where to write the average"
    )
    parser.add_argument(
        "--weights",
        type=float,
        nargs="+",
        metavar="W",
        help="each model's weight, in order (normalised to sum 1; default equal)",
    )


def run(args: argparse.Namespace) -> int:
    from stereoviz.models.average import average_exports

    result = average_exports(args.models, args.output, weights=args.weights)
    shares = ", ".join(f"{p} {s:.3f}" for p, s in zip(result.sources, result.weights, strict=True))
    print(
        f"wrote {result.path} ({result.size_bytes / 1e6:.1f} MB): {result.tensors} convolution "
        f"tensors averaged ({shares}) in the graph of {result.template}"
    )
    return 0
