"""How far from the image border the detector's boxes end when the border cuts the object.

    .venv/bin/python scripts/border_distances.py recordings/default.mcap \\
        recordings/smoke_glass.mcap recordings/low_obstacles.mcap build/heldout/*.mcap

For every detection (the shipped detector, both images of every 3rd frame) that matches a true
box of its class at IoU >= 0.5, each of its vertical edges is *cut* when the true box's edge is
within 1 px of the border. Prints the detections' distances to the border on cut edges, and for
margins of 2-12 px how many cut edges a margin takes and how many uncut edges it flags — what
``stereoviz.pipeline.stereo.DEFAULT_BORDER_MARGIN_PX`` was chosen on.
"""

from __future__ import annotations

import sys

import numpy as np

from stereoviz.models.detector import Detector
from stereoviz.models.ground_truth import ground_truth_frames
from stereoviz.pipeline.detection_metrics import box_iou


def main() -> None:
    det = Detector()
    cut, uncut = [], []
    for path in sys.argv[1:]:
        for tf in ground_truth_frames(path, every=3):
            width = tf.rig.width
            left, right = det.detect_pair(tf.frame.stereo.left.data, tf.frame.stereo.right.data)
            for dets, gts in ((left, tf.gt_left), (right, tf.gt_right)):
                for d in dets:
                    same = [g for g in gts if g.class_name == d.class_name]
                    if not same:
                        continue
                    ious = box_iou(np.array([d.box]), np.array([g.box for g in same]))[0]
                    if ious.max() < 0.5:
                        continue
                    g = same[int(ious.argmax())].box
                    for e, t in ((d.box[0], g[0]), (width - d.box[2], width - g[2])):
                        (cut if t <= 1 else uncut).append((e, t))
    c, u = np.array(cut).reshape(-1, 2), np.array(uncut).reshape(-1, 2)
    q = np.percentile(c[:, 0], [50, 90, 95, 99, 100]).round(1)
    print(f"cut edges: {len(c)}; detection's distance to the border, p50/90/95/99/max: {q}")
    for m in (2, 3, 4, 6, 8, 12):
        flagged = u[u[:, 0] <= m]
        med = f"{np.median(flagged[:, 1]):.0f} px" if len(flagged) else "-"
        print(
            f"margin {m:2d} px: takes {np.mean(c[:, 0] <= m):.1%} of the cut edges, flags "
            f"{len(flagged)} of {len(u)} uncut ones (their objects end a median {med} from it)"
        )


if __name__ == "__main__":
    main()
