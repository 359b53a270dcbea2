"""The floor factor of every stereo estimate, true objects against false ones.

    .venv/bin/python scripts/floor_factors.py recordings/default.mcap recordings/smoke_glass.mcap \\
        recordings/low_obstacles.mcap build/heldout/*.mcap --every 2

Runs the default pipeline (the shipped detector and models, the border rule on) with the floor
rule off on every ``--every``-th stereo frame, and computes each estimate's
:func:`~stereoviz.pipeline.geometry.floor_depth_factor` — how many times as far as the floor
under its box's bottom edge its front lies. An estimate is *true* when its left box matches a
true box of its class at IoU >= 0.5, else *false*. Prints the factor's percentiles for both, how
many of each a limit of 1.2-2.0 drops (what ``Estimator(max_floor_depth_factor=...)`` was chosen
on), and the true estimates above 1.5 (recording, time, class, estimated depth, floor distance).
"""

from __future__ import annotations

import argparse

import numpy as np

from stereoviz.io.mcap_reader import Recording
from stereoviz.pipeline.detection_metrics import box_iou
from stereoviz.pipeline.geometry import floor_depth_factor
from stereoviz.pipeline.stereo import StereoRig
from stereoviz.process import build_processor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+")
    ap.add_argument("--every", type=int, default=2)
    args = ap.parse_args()
    rows = []  # (recording, t, class, depth, floor distance, factor, true)
    for path in args.recordings:
        rec = Recording(path)
        proc, _ = build_processor(rec)
        proc.estimator.max_floor_depth_factor = None
        for k, frame in enumerate(rec.frames()):
            if k % args.every:
                continue
            per = proc.perceive(frame)
            if per.camera_pose is None or not per.estimates:
                continue
            rig = StereoRig.from_camera_info(frame.stereo.left_info, frame.stereo.right_info)
            boxes = np.array([e.left_box for e in per.estimates])
            depth = np.array([e.depth_m for e in per.estimates])
            width = np.array([e.width_m for e in per.estimates])
            factor = floor_depth_factor(boxes, depth, width, rig, per.camera_pose)
            for e, f, front in zip(per.estimates, factor, depth - width / 2, strict=True):
                same = [g.box for g in frame.gt_left or [] if g.class_name == e.class_name]
                true = bool(same) and box_iou(np.array([e.left_box]), np.array(same)).max() >= 0.5
                t = (frame.stamp_ns - rec.start_ns) / 1e9
                rows.append((path, t, e.class_name, e.depth_m, front / f, f, true))
    f = np.array([r[5] for r in rows], dtype=np.float64)
    true = np.array([r[6] for r in rows], dtype=bool)
    below = np.isfinite(f)
    print(f"{len(rows)} estimates ({true.sum()} true, {(~true).sum()} false); factor defined for "
          f"{below.sum()} (box bottom below the horizon)")  # fmt: skip
    for name, m in (("true", true & below), ("false", ~true & below)):
        q = np.percentile(f[m], [50, 90, 95, 99, 99.5, 100]).round(2)
        print(f"{name:5s} factor p50/90/95/99/99.5/max: {q}")
    for limit in (1.2, 1.3, 1.4, 1.5, 1.75, 2.0):
        drop = below & (np.nan_to_num(f) > limit)
        print(
            f"limit {limit:4.2f}: drops {int((drop & true).sum())} of {int(true.sum())} true, "
            f"{int((drop & ~true).sum())} of {int((~true).sum())} false estimates"
        )
    print("true estimates with a factor above 1.5:")
    for r in rows:
        if r[6] and r[5] > 1.5:
            print(
                f"  {r[0]} {r[1]:6.2f} s {r[2]:10s} depth {r[3]:5.2f} m, "
                f"floor at {r[4]:5.2f} m: {r[5]:.2f}"
            )


if __name__ == "__main__":
    main()
