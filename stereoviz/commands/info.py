"""``stereoviz info RECORDING``: topics, time span, stereo pair, LiDAR, TF tree and damage."""

from __future__ import annotations

import argparse

HELP = "show a recording's topics, time span, stereo pair, LiDAR, TF tree and damage"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="an MCAP file (or a rosbag2 folder holding one)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="ROLE=TOPIC",
        help=(
            "use TOPIC for ROLE instead of the one discovered (repeatable); roles: left_image, "
            "right_image, left_info, right_info, lidar, odom, tf, tf_static, gt_objects, "
            "gt_left_boxes, gt_right_boxes; TOPIC 'none' disables a role"
        ),
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="read every message: find damage anywhere in the file and count stereo pairs",
    )


def run(args: argparse.Namespace) -> int:
    from stereoviz.io.discovery import parse_topic_overrides
    from stereoviz.io.info import format_text, summarize, to_json

    report = summarize(
        args.recording, overrides=parse_topic_overrides(args.topic), check=args.check
    )
    print(to_json(report) if args.json else format_text(report))
    return 0
