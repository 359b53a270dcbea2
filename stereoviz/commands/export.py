"""``stereoviz export``: a costmap snapshot at one instant, as map_server/PNG/NPY/JSON files."""

from __future__ import annotations

import argparse

from stereoviz.commands._common import (
    add_pipeline_arguments,
    engine_params,
    imgsz_arg,
    topic_overrides,
)

HELP = "export the costmap the robot had at a time: map_server PGM+YAML, PNG, NPY, JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="input MCAP recording")
    parser.add_argument(
        "--at", type=float, required=True, metavar="S", help="seconds from the recording's start"
    )
    parser.add_argument(
        "--layer",
        default="fused",
        help="lidar, stereo, fused or diff; several separated by commas (default fused)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_pipeline_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from stereoviz.process import export_at

    files = export_at(
        args.recording,
        args.at,
        args.output,
        layer_names=[s.strip() for s in args.layer.split(",") if s.strip()],
        params=engine_params(args),
        detector_model=args.model,
        models_dir=args.models,
        method=args.method,
        progress=not args.quiet,
        overrides=topic_overrides(args),
        detector_mode=args.detector_mode,
        detector_imgsz=imgsz_arg(args.imgsz),
    )
    for f in files:
        for path in (f.yaml, f.pgm, f.raw_yaml, f.raw_pgm, f.png, f.npy, f.json):
            print(path)
    return 0
