"""``stereoviz calibrate``: fit the depth and size models for a stereo rig from calibration data."""

from __future__ import annotations

import argparse

HELP = "fit the XGBoost depth and size models for your rig from a calibration CSV or a recording"

EPILOG = """\
DATA is a CSV you collected (one row per object seen in both images) or a recording with ground
truth (/ground_truth/objects and per-frame true boxes, as `stereoviz simulate` writes). CSV
columns (header row, any order, other columns ignored, '#' lines are comments):
  depth_m                     true depth of the object's centre along the left optical axis, m
  disparity_px                Eq. 1 disparity (mean of the 4 corner offsets x_left - x_right),
    or left_x1 ... right_y2   the left and right boxes (x1, y1, x2, y2), pixels
  width_m, height_m           true width (across the line of sight) and height, m  [size model]
  box_w_px, box_h_px          left box size, px (else from the left box)           [size model]
  occlusion, occlusion_right  hidden fraction 0..1; truncated 0/1; class_name      [optional]
The rig the data was collected with: --rig, or a sidecar NAME.json with "recorded_rig" beside
the CSV (the simulator writes one), or a recording's CameraInfo.

Writes MODELDIR/depth_model.json and MODELDIR/size_model.json (XGBoost JSON); use them with
`stereoviz evaluate REC --models MODELDIR`.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument("data", nargs="+", metavar="DATA", help="calibration .csv or .mcap files")
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="MODELDIR",
        help="folder for depth_model.json and size_model.json",
    )
    parser.add_argument(
        "--rig",
        nargs="+",
        metavar="FILE",
        help="the rig: a recording .mcap, a rig .json (fx fy cx cy baseline_m "
        "width height), or LEFT.yaml RIGHT.yaml camera_info files",
    )
    parser.add_argument("--folds", type=int, default=5, help="cross-validation folds (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="fold shuffling seed (default 0)")
    parser.add_argument(
        "--rounds", type=int, default=None, metavar="N", help="boosting rounds (default 200)"
    )
    parser.add_argument(
        "--max-occlusion",
        type=float,
        default=0.3,
        metavar="F",
        help="leave out rows more hidden than this in either image (default 0.3)",
    )
    parser.add_argument(
        "--include-truncated",
        action="store_true",
        help="keep rows whose box is cut by the image border",
    )
    parser.add_argument(
        "--classes", metavar="A,B,...", help="fit on these classes only (default: all)"
    )
    parser.add_argument(
        "--every",
        type=int,
        default=1,
        metavar="N",
        help="recordings: use every N-th frame (default 1)",
    )
    parser.add_argument("--json", action="store_true",
                        help="print the data summary and cross-validation as JSON")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    from stereoviz.errors import ConfigError
    from stereoviz.models.calibration import (
        CalibrationSamples,
        fit_models,
        read_calibration_csv,
        read_rig,
        samples_from_recording,
    )
    from stereoviz.models.regressor import DEFAULT_ROUNDS

    if args.folds < 2:
        raise ConfigError(f"--folds: expected at least 2, found {args.folds}")
    if args.rounds is not None and args.rounds < 1:
        raise ConfigError(f"--rounds: expected at least 1, found {args.rounds}")
    parts = []
    for item in args.data:
        path = Path(item)
        suffix = path.suffix.lower()
        if suffix == ".csv":
            parts.append(read_calibration_csv(path))
        elif suffix == ".mcap" or path.is_dir():
            print(f"reading ground truth from {path} ...", file=sys.stderr, flush=True)
            parts.append(samples_from_recording(path, every=args.every))
        else:
            raise ConfigError(
                f"calibrate: {path}: expected a .csv table or an .mcap recording; found "
                f"{'no such file' if not path.exists() else repr(suffix or path.name)}"
            )
    samples = CalibrationSamples.concatenate(parts)
    rig = read_rig(args.rig) if args.rig else None
    if rig is not None and samples.rig is not None and samples.rig.differences(rig):
        raise ConfigError(
            f"--rig {' '.join(args.rig)} disagrees with the rig of {samples.source} "
            f"({'; '.join(samples.rig.differences(rig))})"
        )
    classes = [c.strip() for c in args.classes.split(",") if c.strip()] if args.classes else None
    result = fit_models(
        samples,
        rig,
        folds=args.folds,
        seed=args.seed,
        num_rounds=args.rounds or DEFAULT_ROUNDS,
        max_occlusion=args.max_occlusion,
        include_truncated=args.include_truncated,
        classes=classes,
    )
    written = result.save(args.output)
    if args.json:
        print(json.dumps({**result.to_dict(), "written": [str(p) for p in written]}, indent=2))
    else:
        print(f"calibration data: {samples.source}")
        print(result.format())
        print()
        print("wrote " + ", ".join(str(p) for p in written))
        print(f"use them with: stereoviz evaluate RECORDING --models {args.output}")
    return 0
