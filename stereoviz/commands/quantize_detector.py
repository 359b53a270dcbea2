"""``stereoviz quantize-detector``: an INT8 copy of a float YOLO export, calibrated on frames."""

from __future__ import annotations

import argparse

HELP = "quantise a YOLO ONNX export to INT8 (onnxruntime static, calibrated on your frames)"

EPILOG = """\
Calibration frames: YOLO datasets (data.yaml or its folder; --split, default train), folders of
images, or .mcap recordings (both images of evenly spaced stereo frames); --images of them in
all, shared equally. They are letterboxed as the detector letterboxes them at --imgsz, which
becomes the model's default input size. Needs the onnx package (the [test] or [train] extra).
Check the result with `stereoviz evaluate-detector --model OUT.onnx` and
benchmarks/bench_detector.py --model OUT.onnx.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument("model", metavar="MODEL.onnx", help="float YOLO detect export")
    parser.add_argument(
        "calibration",
        nargs="+",
        metavar="SOURCE",
        help="calibration frames: data.yaml / dataset folder, image folder or .mcap recording",
    )
    parser.add_argument(
        "--output", "-o", required=True, metavar="OUT.onnx", help="where to write the INT8 model"
    )
    parser.add_argument(
        "--images", type=int, default=128, metavar="N", help="calibration images (default 128)"
    )
    parser.add_argument(
        "--imgsz",
        type=int,
        nargs="+",
        metavar="N",
        help="input size (N or H W) to calibrate at and run at by default (dynamic-shape "
        "exports; default: the export's)",
    )
    parser.add_argument(
        "--method",
        choices=("percentile", "minmax", "entropy"),
        default="percentile",
        help="activation range from the calibration histograms (default percentile)",
    )
    parser.add_argument(
        "--full-range",
        action="store_true",
        help="8-bit weights instead of the default 7: only for CPUs whose U8S8 sums are exact "
        "(x86 with VNNI); x86 CPUs without VNNI saturate on them (docs/detector.md)",
    )
    parser.add_argument("--split", default="train", help="dataset split to take (default train)")


def run(args: argparse.Namespace) -> int:
    from stereoviz.commands._common import imgsz_arg
    from stereoviz.models.quantize import calibration_images, quantize_detector

    images = calibration_images(args.calibration, args.images, split=args.split)
    bits = ", 8-bit weights" if args.full_range else ""
    print(f"calibrating on {len(images)} images ({args.method}{bits}) …", flush=True)
    result = quantize_detector(
        args.model,
        args.output,
        images,
        imgsz=imgsz_arg(args.imgsz),
        method=args.method,
        reduce_range=not args.full_range,
    )
    h, w = result.input_size
    print(
        f"wrote {result.path} ({result.size_bytes / 1e6:.1f} MB, input {h}x{w}, "
        f"{result.excluded} head nodes kept in float) in {result.seconds:.0f} s"
    )
    return 0
