"""``stereoviz detect``: run the YOLO detector on image files and print what it finds."""

from __future__ import annotations

import argparse

HELP = "run the YOLO ONNX detector on images and print each detection (class, score, box)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("images", nargs="+", metavar="IMAGE", help="image files (PNG, JPEG, …)")
    parser.add_argument(
        "--model",
        metavar="MODEL.onnx",
        help="a YOLO detect export in ONNX (YOLOv8/YOLO11 or end-to-end); "
        "default: the shipped model",
    )
    parser.add_argument(
        "--names",
        metavar="FILE",
        help="class names overriding the model's: a data.yaml or a text file, one name a line",
    )
    parser.add_argument(
        "--conf", type=float, default=0.25, help="confidence threshold (default 0.25)"
    )
    parser.add_argument("--iou", type=float, default=0.7, help="NMS IoU threshold (default 0.7)")
    parser.add_argument(
        "--max-det", type=int, default=300, help="most detections per image (default 300)"
    )
    parser.add_argument(
        "--imgsz",
        type=int,
        nargs="+",
        metavar="N",
        help="input size (N or H W) for a dynamic-shape export; default: the export's imgsz",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print JSON: a list per image of {class, class_id, score, box: [x1, y1, x2, y2]}",
    )


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import cv2

    from stereoviz.errors import ConfigError
    from stereoviz.models.detector import Detector, load_names_file

    names = load_names_file(args.names) if args.names else None
    from stereoviz.commands._common import imgsz_arg

    imgsz = imgsz_arg(args.imgsz)
    detector = Detector(
        args.model, names=names, conf=args.conf, iou=args.iou, max_det=args.max_det, imgsz=imgsz
    )

    results = []
    for name in args.images:
        path = Path(name)
        if not path.is_file():
            raise ConfigError(f"image {path} not found")
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ConfigError(f"image {path}: OpenCV cannot decode it (expected PNG, JPEG, …)")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        results.append((path, rgb.shape, detector.detect(rgb)))

    if args.json:
        doc = [
            [
                {
                    "class": d.class_name,
                    "class_id": d.class_id,
                    "score": round(d.score, 5),
                    "box": [round(v, 2) for v in d.box],
                }
                for d in dets
            ]
            for _, _, dets in results
        ]
        print(json.dumps(doc))
        return 0

    print(
        f"model: {detector.path}  input {detector.input_size[0]}x{detector.input_size[1]} (h x w)"
    )
    for path, shape, dets in results:
        plural = "" if len(dets) == 1 else "s"
        print(f"{path} ({shape[1]}x{shape[0]}): {len(dets)} detection{plural}")
        width = max((len(d.class_name) for d in dets), default=5)
        for d in dets:
            x1, y1, x2, y2 = d.box
            print(
                f"  {d.class_name:<{width}}  {d.score:.3f}  {x1:8.1f} {y1:8.1f} {x2:8.1f} {y2:8.1f}"
            )
    return 0
