"""``stereoviz evaluate``: score detection and depth/size estimation against a recording's
ground truth, per range bin and method, and draw the paper's Fig. 3."""

from __future__ import annotations

import argparse

HELP = "score detection and depth/size estimates against a recording's ground truth"

EPILOG = """\
For each method — analytic (fx*B/D from CameraInfo, pinhole size), xgboost (the paper's depth
and size models) and refined (NCC sub-pixel disparity through the depth model) — prints per
range bin of true depth (0-1, 1-2, 2-4, 4-7, 7-12 m): count, depth MAE/MSE, MAE/Z, width and
height MAE; plus detection recall/precision and the stereo pairing rate, and the issue's
targets. Counted objects: true box in both images, not cut by the border (unless
--truncated), occlusion at most --max-occlusion. Writes depth.png (estimated vs true depth
per method) and size_error.png.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument(
        "recordings",
        nargs="+",
        metavar="RECORDING",
        help="recording(s) with ground truth (.mcap); several are scored together",
    )
    parser.add_argument(
        "--models",
        metavar="DIR",
        help="depth_model.json / size_model.json folder from `stereoviz "
        "calibrate` (default: the shipped models)",
    )
    parser.add_argument(
        "--boxes",
        choices=("detector", "gt"),
        default="detector",
        help="detector: run the YOLO detector (default); gt: use the true boxes, "
        "isolating the estimation error",
    )
    parser.add_argument(
        "--detector", metavar="MODEL.onnx", help="YOLO ONNX export (default: the shipped detector)"
    )
    parser.add_argument(
        "--conf", type=float, default=0.25, help="detector confidence threshold (default 0.25)"
    )
    parser.add_argument(
        "--every", type=int, default=1, metavar="N", help="use every N-th frame (default 1)"
    )
    parser.add_argument(
        "--max-frames",
        type=int,
        default=None,
        metavar="N",
        help="stop after N frames per recording",
    )
    parser.add_argument(
        "--max-occlusion",
        type=float,
        default=0.3,
        metavar="F",
        help="count objects at most this hidden in either image (default 0.3)",
    )
    parser.add_argument(
        "--truncated",
        action="store_true",
        help="count objects cut by the image border too (their boxes show part of the "
        "object: depth is scored as usual, size errors grow)",
    )
    parser.add_argument(
        "--iou",
        type=float,
        default=0.5,
        help="IoU for a detection to match a true box (default 0.5)",
    )
    parser.add_argument(
        "-o",
        "--plots",
        default="evaluation",
        metavar="DIR",
        help="folder for depth.png and size_error.png (default ./evaluation)",
    )
    parser.add_argument("--no-plots", action="store_true", help="do not write the plots")
    parser.add_argument("--json", action="store_true",
                        help="print the report as JSON instead of tables")  # fmt: skip


def _progress():  # noqa: ANN202
    from stereoviz.commands._common import progress_reporter

    return progress_reporter("evaluate", "frames", 50)


def run(args: argparse.Namespace) -> int:
    import json
    import math
    import sys

    from stereoviz.errors import ConfigError
    from stereoviz.models.evaluation import evaluate_recording, write_plots

    if args.every < 1:
        raise ConfigError(f"--every: expected at least 1, found {args.every}")
    if args.max_frames is not None and args.max_frames < 1:
        raise ConfigError(f"--max-frames: expected at least 1, found {args.max_frames}")
    if not 0.0 <= args.max_occlusion <= 1.0:
        raise ConfigError(f"--max-occlusion: expected 0…1, found {args.max_occlusion}")
    if not 0.0 < args.iou <= 1.0:
        raise ConfigError(f"--iou: expected 0 < IoU <= 1, found {args.iou}")
    if args.boxes == "gt" and args.detector:
        raise ConfigError("--detector: only used with --boxes detector; found --boxes gt")
    from stereoviz.io.mcap_reader import Recording

    for path in args.recordings:  # a bad path fails before the detector loads
        Recording(path).close()
    detector = None
    if args.boxes == "detector":
        from stereoviz.models.detector import Detector

        detector = Detector(args.detector, conf=args.conf)
    progress, tty = _progress()
    report = evaluate_recording(
        args.recordings,
        model_dir=args.models,
        boxes=args.boxes,
        detector=detector,
        every=args.every,
        max_frames=args.max_frames,
        max_occlusion=args.max_occlusion,
        iou_threshold=args.iou,
        progress=progress,
        include_truncated=args.truncated,
    )
    if tty:
        print(file=sys.stderr)
    plots = [] if args.no_plots else write_plots(report, args.plots)
    if args.json:

        def clean(x):  # JSON has no NaN
            if isinstance(x, float) and math.isnan(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, list):
                return [clean(v) for v in x]
            return x

        doc = clean({**report.to_dict(), "plots": [str(p) for p in plots]})
        print(json.dumps(doc, indent=2))
    else:
        print(report.format())
        if plots:
            print("\nplots: " + ", ".join(str(p) for p in plots))
    return 0
