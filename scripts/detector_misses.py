"""Where a detector's missed objects go: for every true box of a class (at least ``--min-height``
pixels tall, not an ignore region), what the detector reports there.

    .venv/bin/python scripts/detector_misses.py build/heldout/office_heldout.mcap \\
        build/heldout/warehouse_heldout.mcap --class jug --every 3

Each true box is put in one bucket, in this order: ``found`` (a box of its class with IoU >= 0.5
at score >= ``--conf``), ``as OTHER`` (another class there at >= ``--conf``), ``under CONF`` (its
class there, but only below ``--conf``), ``nothing``. It prints the count and median height of
each bucket, and the buckets per object of the recording, so one object seen in many frames
shows as one row. The images are those `stereoviz evaluate-detector` scores (both images of
every ``--every``-th stereo frame; the same ignore rule).
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from stereoviz.models.detector import Detector
from stereoviz.models.detector_eval import recording_images
from stereoviz.pipeline.detection_metrics import box_iou

FLOOR_CONF = 0.01  # the lowest score looked at for "under CONF"


def bucket(truth: tuple[float, ...], dets: list, cls: str, conf: float) -> str:
    """The bucket of one true box of class ``cls`` among one image's detections."""
    if not dets:
        return "nothing"
    iou = box_iou(np.array([truth]), np.array([d.box for d in dets]))[0]
    near = [d for d, v in zip(dets, iou, strict=True) if v >= 0.5]
    if any(d.class_name == cls and d.score >= conf for d in near):
        return "found"
    other = [d for d in near if d.class_name != cls and d.score >= conf]
    if other:
        return "as " + max(other, key=lambda d: d.score).class_name
    if any(d.class_name == cls for d in near):
        return f"under {conf:g}"
    return "nothing"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+", type=Path, help=".mcap recordings with true boxes")
    ap.add_argument("--class", dest="cls", required=True, help="class name, e.g. jug")
    ap.add_argument("--model", help="ONNX detector (default: the shipped one)")
    ap.add_argument("--imgsz", type=int, nargs=2, metavar=("H", "W"))
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--min-height", type=float, default=20.0)
    args = ap.parse_args()

    det = Detector(args.model, conf=FLOOR_CONF, imgsz=tuple(args.imgsz) if args.imgsz else None)
    if args.cls not in det.names.values():
        known = ", ".join(det.names.values())
        ap.error(f"--class: {args.cls!r} is not a class of the model ({known})")
    counts: Counter[str] = Counter()
    heights: dict[str, list[float]] = defaultdict(list)
    per_object: Counter[tuple[str, int, str]] = Counter()
    for path in args.recordings:
        for img in recording_images(path, every=args.every):
            boxes = [
                b
                for b, ignored in zip(img.truth, img.ignore, strict=True)
                if b.class_name == args.cls
                and not ignored
                and b.box[3] - b.box[1] >= args.min_height
            ]
            if not boxes:
                continue
            dets = det.detect(img.image)
            for b in boxes:
                k = bucket(b.box, dets, args.cls, args.conf)
                counts[k] += 1
                heights[k].append(b.box[3] - b.box[1])
                per_object[(path.name, b.object_id, k)] += 1
    total = sum(counts.values())
    print(f"{args.cls}: {total} true boxes >= {args.min_height:g} px")
    for k, n in counts.most_common():
        print(f"  {k:20s} {n:5d}  median height {np.median(heights[k]):.0f} px")
    print("per object:")
    for (rec, oid, k), n in sorted(per_object.items()):
        print(f"  {rec} object {oid}: {k} {n}")


if __name__ == "__main__":
    main()
