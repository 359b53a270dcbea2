"""Where a detector's missed objects go: for every true box of a class (at least ``--min-height``
pixels tall, not an ignore region), what the detector reports there.

    .venv/bin/python scripts/detector_misses.py build/heldout/office_heldout.mcap \\
        build/heldout/warehouse_heldout.mcap --class jug --every 3

Each true box is put in one bucket, in this order: ``found`` (a box of its class with IoU >= 0.5
at score >= ``--conf``), ``as OTHER`` (another class there at >= ``--conf``), ``under CONF`` (its
class there, but only below ``--conf``), ``nothing``. It prints the count and median height of
each bucket, and the buckets per object of the recording, so one object seen in many frames
shows as one row. The images are those `stereoviz evaluate-detector` scores (both images of
every ``--every``-th stereo frame; the same ignore rule). ``--save DIR`` writes every image
with a box that was not found, the true box in green and the detections near it (IoU >= 0.1,
any score >= 0.01) in red with class and score, as ``<recording>_<stamp>_<side>_obj<id>.jpg``.
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from pathlib import Path

import cv2
import numpy as np

from stereoviz.models.detector import Detector
from stereoviz.models.detector_eval import recording_images
from stereoviz.pipeline.detection_metrics import box_iou

FLOOR_CONF = 0.01  # the lowest score looked at for "under CONF"


def near(truth: tuple[float, ...], dets: list, min_iou: float) -> list:
    """The detections whose box overlaps ``truth`` with IoU >= ``min_iou``."""
    if not dets:
        return []
    iou = box_iou(np.array([truth]), np.array([d.box for d in dets]))[0]
    return [d for d, v in zip(dets, iou, strict=True) if v >= min_iou]


def bucket(truth: tuple[float, ...], dets: list, cls: str, conf: float) -> str:
    """The bucket of one true box of class ``cls`` among one image's detections."""
    near_dets = near(truth, dets, 0.5)
    if any(d.class_name == cls and d.score >= conf for d in near_dets):
        return "found"
    other = [d for d in near_dets if d.class_name != cls and d.score >= conf]
    if other:
        return "as " + max(other, key=lambda d: d.score).class_name
    if any(d.class_name == cls for d in near_dets):
        return f"under {conf:g}"
    return "nothing"


def draw_miss(image: np.ndarray, truth: tuple[float, ...], dets: list, label: str) -> np.ndarray:
    """``image`` (RGB) as BGR with the true box (green, ``label``) and detections near it (red)."""
    out = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    for d in near(truth, dets, 0.1):
        x1, y1, x2, y2 = (int(round(v)) for v in d.box)
        cv2.rectangle(out, (x1, y1), (x2, y2), (0, 0, 255), 1)
        cv2.putText(out, f"{d.class_name} {d.score:.2f}", (x1, y2 + 12),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 255), 1, cv2.LINE_AA)  # fmt: skip
    x1, y1, x2, y2 = (int(round(v)) for v in truth)
    cv2.rectangle(out, (x1, y1), (x2, y2), (0, 200, 0), 1)
    cv2.putText(out, label, (x1, max(10, y1 - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 200, 0), 1,
                cv2.LINE_AA)  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+", type=Path, help=".mcap recordings with true boxes")
    ap.add_argument("--class", dest="cls", required=True, help="class name, e.g. jug")
    ap.add_argument("--model", help="ONNX detector (default: the shipped one)")
    ap.add_argument("--imgsz", type=int, nargs=2, metavar=("H", "W"))
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--min-height", type=float, default=20.0)
    ap.add_argument("--save", type=Path, metavar="DIR", help="write images of the misses here")
    args = ap.parse_args()

    det = Detector(args.model, conf=FLOOR_CONF, imgsz=tuple(args.imgsz) if args.imgsz else None)
    if args.cls not in det.names.values():
        known = ", ".join(det.names.values())
        ap.error(f"--class: {args.cls!r} is not a class of the model ({known})")
    counts: Counter[str] = Counter()
    heights: dict[str, list[float]] = defaultdict(list)
    per_object: dict[tuple[str, int], Counter[str]] = defaultdict(Counter)
    if args.save:
        args.save.mkdir(parents=True, exist_ok=True)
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
                per_object[(path.name, b.object_id)][k] += 1
                if args.save and k != "found":
                    stamp, side = img.source.split("@", 1)[1].split(" ")
                    name = f"{path.stem}_{stamp}_{side}_obj{b.object_id}.jpg"
                    label = f"{args.cls} {b.box[3] - b.box[1]:.0f}px: {k}"
                    cv2.imwrite(str(args.save / name), draw_miss(img.image, b.box, dets, label))
    total = sum(counts.values())
    print(f"{args.cls}: {total} true boxes >= {args.min_height:g} px")
    for k, n in counts.most_common():
        print(f"  {k:20s} {n:5d}  median height {np.median(heights[k]):.0f} px")
    print("per object:")
    for (rec, oid), c in sorted(per_object.items()):
        print(f"  {rec} object {oid}: " + ", ".join(f"{k} {n}" for k, n in c.most_common()))
    if args.save:
        print(f"wrote {total - counts['found']} images to {args.save}")


if __name__ == "__main__":
    main()
