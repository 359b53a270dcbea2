"""What the two sanity rules of the estimator change, on recordings with ground truth.

    .venv/bin/python scripts/border_and_floor.py recordings/default.mcap \\
        recordings/smoke_glass.mcap recordings/low_obstacles.mcap --every 2

Scores the ``xgboost`` method (what ``process`` and ``view`` run) of three estimator
configurations with `stereoviz evaluate`'s machinery, on the same detections:

- ``paper``: Eq. 1 over every box column, no floor check (``border_margin_px=None,
  max_floor_depth_factor=None``), the estimator before these rules;
- ``+border``: box columns cut by the image border left out of Eq. 1 (and of the pairing's
  width gate), no floor check;
- ``+border +floor``: also drop estimates standing under the floor (the default).

Each is scored twice: on objects not cut by the border (`stereoviz evaluate`'s default set) and
with those cut by it (``--truncated``). Prints, per configuration and set: counted objects,
estimated share, depth MAE / MSE (m, m²) and the worst depth error over `evaluate`'s 0-12 m,
width MAE, and the false estimates (estimates of detections that match no true box).
"""

from __future__ import annotations

import argparse
import hashlib
from typing import Any

import numpy as np

from stereoviz.models.detector import Detector
from stereoviz.models.evaluation import evaluate_recording

CONFIGS: dict[str, dict[str, Any]] = {
    "paper": {"border_margin_px": None, "max_floor_depth_factor": None},
    "+border": {"max_floor_depth_factor": None},
    "+border +floor": {},
}


class CachedDetector:
    """The shipped detector, run once per distinct image pair (the configurations share it)."""

    def __init__(self, detector: Detector) -> None:
        self.detector = detector
        self.path = detector.path
        self.cache: dict[bytes, Any] = {}

    def detect_pair(self, left: np.ndarray, right: np.ndarray) -> Any:
        key = hashlib.sha1(left.tobytes() + right.tobytes()).digest()
        if key not in self.cache:
            self.cache[key] = self.detector.detect_pair(left, right)
        return self.cache[key]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+")
    ap.add_argument("--every", type=int, default=2)
    ap.add_argument(
        "--margin",
        type=float,
        default=None,
        help="border_margin_px of the +border configurations (default: the estimator's, 8)",
    )
    args = ap.parse_args()
    configs = {
        k: v if k == "paper" or args.margin is None else {**v, "border_margin_px": args.margin}
        for k, v in CONFIGS.items()
    }
    detector = CachedDetector(Detector())
    print(f"{', '.join(args.recordings)}, every {args.every}. frame, method xgboost")
    print(
        "| configuration | objects | counted | estimated | depth MAE (m) | depth MSE (m²) "
        "| worst (m) | width MAE (m) | false estimates |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|---:|"
    )
    for truncated in (False, True):
        for name, opts in configs.items():
            r = evaluate_recording(
                args.recordings,
                detector=detector,
                every=args.every,
                methods=("xgboost",),
                include_truncated=truncated,
                estimator_options=opts,
            )
            tz, ez, tw, ew = r.samples["xgboost"].columns()[:4]
            lo, hi = r.bins[0][0], r.bins[-1][1]  # `evaluate`'s range, 0-12 m
            k = (tz >= lo) & (tz < hi)
            err = np.abs(ez[k] - tz[k])
            worst = f"{err.max():.2f}" if len(err) else "-"
            print(
                f"| {name} | {'with cut ones' if truncated else 'not cut'} | {r.objects} "
                f"| {len(tz) / max(r.objects, 1):.1%} | {err.mean():.3f} | {np.mean(err**2):.3f} "
                f"| {worst} | {np.nanmean(np.abs(ew[k] - tw[k])):.3f} "
                f"| {r.false_estimates['xgboost']} |"
            )


if __name__ == "__main__":
    main()
