"""``stereoviz view``: browse a recording (or a directory of them) in the web viewer."""

from __future__ import annotations

import argparse
import sys
from typing import Any

HELP = "open the web viewer (viser) on a recording or a directory of recordings"

EPILOG = """\
With no argument the viewer opens the shipped default recording (recordings/default.mcap beside
the stereoviz package) and lists the other shipped recordings in its picker. It binds 127.0.0.1
unless --host says otherwise and never opens a public share link. All browser tabs share one
session (timeline, layers, parameters); exports are downloaded by the tab that asks and also
written under --export-dir.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument(
        "recording",
        nargs="?",
        metavar="RECORDING | DIRECTORY",
        help="an .mcap file, or a directory whose .mcap files the picker lists "
        "(default: the shipped recordings/default.mcap)",
    )
    parser.add_argument(
        "--layout",
        metavar="FILE",
        help="viewer layout JSON (default: layouts/default.json); see layouts/*.json",
    )
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1; 0.0.0.0 exposes the viewer to the network)",
    )
    parser.add_argument(
        "--port",
        type=int,
        default=8080,
        help="port (default 8080; the next free one is used when it is taken)",
    )
    from stereoviz.commands._common import add_model_arguments

    add_model_arguments(parser.add_argument_group("pipeline"))
    parser.add_argument(
        "--export-dir",
        metavar="DIR",
        default="out/viewer",
        help="where exports and saved layouts are written (default: out/viewer)",
    )


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from stereoviz.commands._common import imgsz_arg
    from stereoviz.errors import ConfigError
    from stereoviz.ui.app import ViewerApp, default_recordings_dir
    from stereoviz.ui.layout import Layout, load_layout, shipped_layouts_dir
    from stereoviz.ui.processing import default_pipeline_factory

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port: expected 0..65535 (0: any free port), found {args.port}")
    if args.recording is None:
        target = default_recordings_dir() / "default.mcap"
        if not target.is_file():
            raise ConfigError(
                f"{target}: the shipped default recording is missing; pass a RECORDING or DIRECTORY"
            )
    else:
        target = Path(args.recording)
        if not target.exists():
            raise ConfigError(f"{target}: no such recording or directory")
        if target.is_file() and target.suffix != ".mcap":
            raise ConfigError(f"{target}: expected an .mcap file or a directory")

    for flag, path, kind in (("--model", args.model, "file"), ("--models", args.models, "dir")):
        # Checked now: in the viewer a bad path would only show as a panel error later.
        if path is not None and not (
            Path(path).is_file() if kind == "file" else Path(path).is_dir()
        ):
            what = "an ONNX model file" if kind == "file" else "a folder of depth/size models"
            raise ConfigError(f"{flag} {path}: expected {what}, found nothing there")

    imgsz = imgsz_arg(args.imgsz)
    layouts_dir = shipped_layouts_dir()
    if args.layout is not None:
        layout = load_layout(args.layout)
    elif (layouts_dir / "default.json").is_file():
        layout = load_layout(layouts_dir / "default.json")
    else:
        layout = Layout()

    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(
            f"stereoviz: warning: binding {args.host}: anyone who can reach this machine on port "
            f"{args.port} can see the recordings in {target if target.is_dir() else target.parent} "
            "and trigger exports",
            file=sys.stderr,
        )

    def pipeline_factory(current: Layout) -> Any:
        return default_pipeline_factory(
            current,
            detector_model=args.model,
            models_dir=args.models,
            method=args.method,
            detector_mode=args.detector_mode,
            detector_imgsz=imgsz,
        )

    app = ViewerApp(
        target,
        layout=layout,
        pipeline_factory=pipeline_factory,
        layouts_dir=layouts_dir if layouts_dir.is_dir() else None,
        export_dir=Path(args.export_dir),
        host=args.host,
        port=args.port,
    )
    print(f"stereoviz: viewer at {app.url}  (Ctrl+C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    finally:
        app.stop()
