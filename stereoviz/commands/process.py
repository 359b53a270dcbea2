"""``stereoviz process``: the whole pipeline over a recording, written to a new MCAP."""

from __future__ import annotations

import argparse

from stereoviz.commands._common import (
    add_pipeline_arguments,
    engine_params,
    imgsz_arg,
    topic_overrides,
)

HELP = "run detection, estimation and costmaps over a recording; write an annotated MCAP"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="input MCAP recording")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="output MCAP")
    parser.add_argument(
        "--layers",
        default="lidar,stereo,fused",
        help="costmap layers to publish as /costmap/<layer> (lidar,stereo,fused,diff)",
    )
    parser.add_argument("--start", type=float, metavar="S", help="start, seconds from the start")
    parser.add_argument("--end", type=float, metavar="S", help="end, seconds from the start")
    parser.add_argument(
        "--costmap-rate",
        type=float,
        default=1.0,
        metavar="HZ",
        help="costmap publication rate (nav2's publish_frequency; default 1.0)",
    )
    parser.add_argument(
        "--no-copy", action="store_true", help="write only the derived topics, not the inputs"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--no-pipeline",
        action="store_true",
        help="run every stage in turn in one thread (default: reading and detection run a "
        "frame ahead in background threads; same output)",
    )
    add_pipeline_arguments(parser)


def run(args: argparse.Namespace) -> int:
    import math

    from stereoviz.errors import ConfigError
    from stereoviz.process import process_recording

    if not (math.isfinite(args.costmap_rate) and args.costmap_rate > 0):
        raise ConfigError(f"--costmap-rate: expected a rate > 0 Hz, got {args.costmap_rate}")
    summary = process_recording(
        args.recording,
        args.output,
        layers=[s.strip() for s in args.layers.split(",") if s.strip()],
        start_s=args.start,
        end_s=args.end,
        costmap_rate_hz=args.costmap_rate,
        copy_inputs=not args.no_copy,
        params=engine_params(args),
        detector_model=args.model,
        models_dir=args.models,
        method=args.method,
        left_only=args.left_only,
        progress=not args.quiet,
        overrides=topic_overrides(args),
        pipelined=not args.no_pipeline,
        detector_mode=args.detector_mode,
        detector_imgsz=imgsz_arg(args.imgsz),
    )
    stages = ", ".join(f"{k[:-3]} {v:.1f}" for k, v in summary.stage_ms.items())
    print(
        f"{summary.frames} stereo pairs, {summary.objects} object estimates in "
        f"{summary.seconds:.1f} s ({summary.pairs_per_s:.1f} pairs/s); median ms per frame: "
        f"{stages}"
    )
    for note in summary.notes:
        print(f"note: {note}")
    print(f"wrote {args.output}")
    return 0
