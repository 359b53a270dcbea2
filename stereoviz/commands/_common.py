"""Arguments shared by the commands that run the pipeline (process, export, view)."""

from __future__ import annotations

import argparse
from typing import Any


def add_model_arguments(g: Any) -> None:
    """``--model``, ``--detector-mode``, ``--models``, ``--method`` (also the viewer's)."""
    g.add_argument(
        "--model", metavar="MODEL.onnx", help="YOLO detector (default: the shipped model)"
    )
    g.add_argument(
        "--detector-mode",
        choices=("auto", "parallel", "batched", "sequential"),
        default="auto",
        help="how the detector runs a stereo pair: two sessions at once, one batch of two, or "
        "one image after the other (auto: parallel with 2+ cores; benchmarks/bench_detector.py "
        "measures them)",
    )
    g.add_argument(
        "--imgsz",
        type=int,
        nargs="+",
        metavar="N",
        help="detector input size (N or H W) for a dynamic-shape export (default: the export's; "
        "larger finds smaller objects and costs more: docs/detector.md measures it)",
    )
    g.add_argument(
        "--models",
        metavar="DIR",
        help="depth/size models from `stereoviz calibrate` (default: the shipped ones)",
    )
    g.add_argument(
        "--method",
        choices=("xgboost", "analytic", "refined"),
        default="xgboost",
        help="depth estimation: the paper's XGBoost regression (default), f·B/D, or "
        "sub-pixel refined disparity",
    )


def add_pipeline_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="ROLE=TOPIC",
        help="override topic discovery, e.g. lidar=/front/scan or left_image=/cam0/image_raw "
        "(repeatable; roles as in `stereoviz info`)",
    )
    g = parser.add_argument_group("pipeline")
    add_model_arguments(g)
    g.add_argument(
        "--left-only",
        action="store_true",
        help="detect in the left image only (disparity by template matching; half the "
        "detector cost)",
    )
    g.add_argument("--resolution", type=float, default=0.05, help="costmap m/cell (0.05)")
    g.add_argument(
        "--inflation-radius", type=float, default=0.55, help="nav2 inflation_radius, m (0.55)"
    )
    g.add_argument(
        "--cost-scaling-factor",
        type=float,
        default=10.0,
        help="nav2 cost_scaling_factor (10.0)",
    )
    g.add_argument(
        "--robot-radius", type=float, default=0.22, help="robot radius for the inscribed cost, m"
    )
    g.add_argument(
        "--rolling", action="store_true", help="rolling-window costmap instead of a global one"
    )
    g.add_argument(
        "--min-obstacle-height",
        type=float,
        default=None,
        metavar="M",
        help="nav2 min_obstacle_height for both sources (default 0.0, and 0.05 for a 3-D "
        "PointCloud2 LiDAR so that its floor returns are not obstacles)",
    )
    g.add_argument(
        "--max-obstacle-height",
        type=float,
        default=2.0,
        metavar="M",
        help="nav2 max_obstacle_height for both sources (2.0)",
    )


def topic_overrides(args: argparse.Namespace) -> dict[str, str]:
    from stereoviz.io.discovery import parse_topic_overrides

    return parse_topic_overrides(args.topic)


def engine_params(args: argparse.Namespace) -> Any:
    import math
    from dataclasses import replace

    from stereoviz.engine import DEFAULT_LIDAR_SOURCE, EngineParams
    from stereoviz.errors import ConfigError
    from stereoviz.pipeline.inflation import InflationParams

    explicit_min = args.min_obstacle_height is not None
    if not explicit_min:
        args.min_obstacle_height = 0.0
    for flag, value in (
        ("--resolution", args.resolution),
        ("--inflation-radius", args.inflation_radius),
        ("--cost-scaling-factor", args.cost_scaling_factor),
        ("--robot-radius", args.robot_radius),
        ("--min-obstacle-height", args.min_obstacle_height),
        ("--max-obstacle-height", args.max_obstacle_height),
    ):
        if not math.isfinite(value):
            raise ConfigError(f"{flag}: expected a finite number, got {value}")
    if not args.resolution > 0:
        raise ConfigError(f"--resolution: expected > 0 m/cell, got {args.resolution}")
    if not args.min_obstacle_height < args.max_obstacle_height:
        raise ConfigError(
            f"--min-obstacle-height {args.min_obstacle_height}: expected below "
            f"--max-obstacle-height {args.max_obstacle_height}"
        )
    source = replace(
        DEFAULT_LIDAR_SOURCE,
        min_obstacle_height=args.min_obstacle_height,
        max_obstacle_height=args.max_obstacle_height,
    )
    return EngineParams(
        resolution=args.resolution,
        rolling=args.rolling,
        lidar=source,
        stereo=source,
        inflation=InflationParams.from_robot_radius(
            args.robot_radius,
            inflation_radius=args.inflation_radius,
            cost_scaling_factor=args.cost_scaling_factor,
        ),
        cloud_floor_gate_m=None if explicit_min else EngineParams.cloud_floor_gate_m,
    )


def progress_reporter(label: str, unit: str, every: int) -> tuple[Any, bool]:
    """A progress callback ``report(n)`` for stderr: an updating line on a terminal, else one
    line every ``every`` items. Returns the callback and whether stderr is a terminal."""
    import sys

    tty = sys.stderr.isatty()

    def report(n: int) -> None:
        if tty:
            print(f"\r{label}: {n} {unit}", end="", file=sys.stderr, flush=True)
        elif n % every == 0:
            print(f"{label}: {n} {unit}", file=sys.stderr, flush=True)

    return report, tty


def imgsz_arg(values: list[int] | None) -> int | tuple[int, int] | None:
    """``--imgsz N`` or ``--imgsz H W`` as ``Detector`` takes it; None when not given."""
    from stereoviz.errors import ConfigError

    if not values:
        return None
    if len(values) > 2:
        raise ConfigError(f"--imgsz takes N or H W, found {len(values)} numbers")
    return values[0] if len(values) == 1 else (values[0], values[1])
