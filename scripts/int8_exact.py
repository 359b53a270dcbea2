#!/usr/bin/env python3
"""Run any stereoviz command with an INT8 (QDQ) model computed as exact integer arithmetic.

onnxruntime fuses a QDQ model's DequantizeLinear → Conv → QuantizeLinear into integer kernels.
On x86 CPUs with VNNI their u8 × s8 sums are exact; on x86 CPUs without it (AVX2
or AVX-512 alone) the U8S8 kernels add pairs of products in 16 bits (``vpmaddubsw``), which
saturates on full-range 8-bit weights. With graph optimisations off, onnxruntime runs the graph
as written instead — dequantise, float convolution, quantise — which is what exact integer
arithmetic gives, up to float rounding: the figures a VNNI machine would see, measured here.
Slower (float convolutions plus the Q/DQ nodes); for evaluation only.

    .venv/bin/python scripts/int8_exact.py evaluate-detector REC.mcap… --model M.onnx --every 3
"""

from __future__ import annotations

import sys

import onnxruntime as ort


class ExactSessionOptions(ort.SessionOptions):
    """SessionOptions whose graph optimisation level stays ORT_DISABLE_ALL whatever is set."""

    def __init__(self) -> None:
        super().__init__()
        super().__setattr__("graph_optimization_level", ort.GraphOptimizationLevel.ORT_DISABLE_ALL)

    def __setattr__(self, name: str, value) -> None:
        if name == "graph_optimization_level":
            value = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
        super().__setattr__(name, value)


def install() -> None:
    """Make every onnxruntime session created from now on run its graph unoptimised."""
    ort.SessionOptions = ExactSessionOptions


def main(argv: list[str]) -> int:
    install()
    from stereoviz.cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
