"""``stereoviz evaluate-detector``: the detector's mAP50, per-class AP, recall and precision on
recordings with ground truth or YOLO datasets, against issue 4's targets."""

from __future__ import annotations

import argparse

HELP = "score the YOLO detector (mAP50, per-class AP, recall, precision) on labelled images"

EPILOG = """\
Sources: recordings with ground truth (.mcap from `stereoviz simulate`: both images of every
N-th frame) and YOLO datasets (a data.yaml or its folder; --split, default val), scored
together. The detector runs with Ultralytics' val settings (conf 0.001, NMS IoU 0.7, 300
detections); AP per class uses Ultralytics' matching and 101-point AP, mAP50 is the mean over
the classes with true boxes. Recall and precision are at the deployed --conf (0.25); recall
also for objects at least --min-height px tall. In recordings, true boxes more than
--max-occlusion hidden or under --min-box px are ignore regions (neither demanded nor
penalised). Several sources are scored pooled, and each also on its own (mAP50, recall and
LiDAR-invisible recall per source). Targets: mAP50 >= 0.90; recall >= 0.95 for objects
>= 20 px tall, overall, per class and for the objects the LiDAR cannot see.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument(
        "sources",
        nargs="+",
        metavar="SOURCE",
        help="recording(s) with ground truth (.mcap) and/or YOLO dataset(s) (data.yaml or its "
        "folder)",
    )
    parser.add_argument(
        "--model", metavar="MODEL.onnx", help="YOLO ONNX export (default: the shipped detector)"
    )
    parser.add_argument(
        "--names",
        metavar="FILE",
        help="class names overriding the model's: a data.yaml or a text file, one name a line",
    )
    parser.add_argument(
        "--imgsz",
        type=int,
        nargs="+",
        metavar="N",
        help="input size (N or H W) for a dynamic-shape export; default: the export's imgsz",
    )
    parser.add_argument(
        "--every", type=int, default=1, metavar="N", help="use every N-th frame of a recording"
    )
    parser.add_argument(
        "--max-frames", type=int, default=None, metavar="N", help="at most N frames a recording"
    )
    parser.add_argument("--split", default="val", help="dataset split to score (default val)")
    parser.add_argument(
        "--conf",
        type=float,
        default=0.25,
        help="confidence threshold of the recall/precision figures (default 0.25, the "
        "detector's default)",
    )
    parser.add_argument(
        "--min-height",
        type=float,
        default=20.0,
        metavar="PX",
        help="recall target applies to true boxes at least this tall (default 20)",
    )
    parser.add_argument(
        "--max-occlusion",
        type=float,
        default=0.7,
        metavar="F",
        help="recordings: true boxes more hidden than this are ignore regions (default 0.7)",
    )
    parser.add_argument(
        "--min-box",
        type=float,
        default=3.0,
        metavar="PX",
        help="recordings: true boxes narrower or shorter than this are ignore regions "
        "(default 3, as the training labels)",
    )
    parser.add_argument(
        "--matching",
        choices=("ultralytics", "coco"),
        default="ultralytics",
        help="match rule: Ultralytics val's (default) or pycocotools' greedy by score",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the report as JSON instead of tables"
    )
    parser.add_argument(
        "-o", "--output", metavar="REPORT.md", help="also write the report as Markdown"
    )
    parser.add_argument(
        "--strict", action="store_true", help="exit with status 3 when a target is missed"
    )


def _progress():  # noqa: ANN202
    from stereoviz.commands._common import progress_reporter

    return progress_reporter("evaluate-detector", "images", 100)


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    from stereoviz.errors import ConfigError
    from stereoviz.models.detector import Detector, load_names_file
    from stereoviz.models.detector_eval import evaluate_detector, source_kind
    from stereoviz.pipeline.detection_metrics import AP_CONF

    if args.every < 1:
        raise ConfigError(f"--every: expected at least 1, found {args.every}")
    if args.max_frames is not None and args.max_frames < 1:
        raise ConfigError(f"--max-frames: expected at least 1, found {args.max_frames}")
    if not 0.0 <= args.conf < 1.0:
        raise ConfigError(f"--conf: expected 0 <= conf < 1, found {args.conf}")
    if not 0.0 <= args.max_occlusion <= 1.0:
        raise ConfigError(f"--max-occlusion: expected 0…1, found {args.max_occlusion}")
    if args.min_height < 0 or args.min_box < 0:
        raise ConfigError(
            f"--min-height/--min-box: expected >= 0 px, found {args.min_height}/{args.min_box}"
        )
    from stereoviz.commands._common import imgsz_arg

    imgsz = imgsz_arg(args.imgsz)
    for s in args.sources:  # a bad path fails before the detector loads
        source_kind(s)
    names = load_names_file(args.names) if args.names else None
    detector = Detector(args.model, names=names, conf=AP_CONF, iou=0.7, max_det=300, imgsz=imgsz)

    progress, tty = _progress()
    report = evaluate_detector(
        args.sources,
        detector=detector,
        every=args.every,
        max_frames=args.max_frames,
        split=args.split,
        conf=args.conf,
        min_height_px=args.min_height,
        max_occlusion=args.max_occlusion,
        min_box_px=args.min_box,
        method=args.matching,
        progress=progress,
    )
    if tty:
        print(file=sys.stderr)
    if args.output:
        out = Path(args.output)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(report.to_markdown(), encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"-o {out}: cannot write the report ({exc.strerror})") from None
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(report.format())
        if args.output:
            print(f"wrote {args.output}")
    return 3 if args.strict and not report.passed() else 0
