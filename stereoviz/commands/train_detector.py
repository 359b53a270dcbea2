"""``stereoviz train-detector``: train a YOLO detector with Ultralytics and export it to ONNX.

Ultralytics (AGPL-3.0) is an optional extra, imported only when this command runs.
"""

from __future__ import annotations

import argparse

HELP = "train a YOLOv8 detector on a YOLO dataset with Ultralytics (optional extra), export ONNX"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "data",
        metavar="DATA.yaml",
        help="YOLO dataset: data.yaml beside images/ and labels/ (train, val, names)",
    )
    parser.add_argument(
        "--output",
        "-o",
        default="detector.onnx",
        metavar="MODEL.onnx",
        help="where to write the ONNX export (default detector.onnx); names go beside it",
    )
    parser.add_argument(
        "--model",
        default="yolov8n.yaml",
        help="Ultralytics model yaml, trained from scratch (default yolov8n.yaml), or a .pt "
        "checkpoint or detect ONNX export (the shipped stereoviz/assets/detector.onnx, say) "
        "to continue training from (fine-tuning)",
    )
    parser.add_argument(
        "--arch",
        default="yolov8n.yaml",
        metavar="YAML",
        help="the architecture an ONNX --model was exported from (default yolov8n.yaml)",
    )
    parser.add_argument("--imgsz", type=int, default=640, help="training size (default 640)")
    parser.add_argument(
        "--export-imgsz",
        type=int,
        nargs=2,
        metavar=("H", "W"),
        help="export input size (default imgsz x imgsz)",
    )
    parser.add_argument("--epochs", type=int, default=100, help="epochs (default 100)")
    parser.add_argument("--batch", type=int, default=16, help="batch size (default 16)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--device", default="cpu", help="cpu, 0, 0,1 … (default cpu)")
    parser.add_argument("--workers", type=int, default=2, help="data loader workers (default 2)")
    parser.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="torch threads when training on the CPU (default: every available core; "
        "Ultralytics alone would use one fewer)",
    )
    parser.add_argument(
        "--project", default="runs/stereoviz-detector", help="folder for Ultralytics' run files"
    )
    parser.add_argument("--name", default="train", help="run name inside --project")
    parser.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    parser.add_argument(
        "--static", action="store_true", help="export a fixed batch 1 and input size"
    )


def run(args: argparse.Namespace) -> int:
    from stereoviz.errors import ConfigError
    from stereoviz.models.train_detector import train_detector

    for flag in ("imgsz", "epochs", "batch"):
        if getattr(args, flag) < 1:
            raise ConfigError(f"--{flag} must be >= 1, found {getattr(args, flag)}")
    result = train_detector(
        args.data,
        args.output,
        model=args.model,
        imgsz=args.imgsz,
        export_imgsz=tuple(args.export_imgsz) if args.export_imgsz else None,
        epochs=args.epochs,
        batch=args.batch,
        seed=args.seed,
        device=args.device,
        workers=args.workers,
        threads=args.threads,
        project=args.project,
        name=args.name,
        opset=args.opset,
        dynamic=not args.static,
        arch=args.arch,
    )
    print(f"model: {result.onnx}")
    print(f"names: {result.names_file} ({len(result.names)} classes)")
    print(f"run:   {result.run_dir}")
    for key in ("metrics/mAP50(B)", "metrics/mAP50-95(B)"):
        if key in result.metrics:
            print(f"{key}: {result.metrics[key]:.4f}")
    return 0
