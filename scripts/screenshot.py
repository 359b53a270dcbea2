"""Make the README's screenshot: the viewer on a recording, fully processed, in headless Chromium.

    .venv/bin/python scripts/screenshot.py                       # docs/screenshot.png, default.mcap
    .venv/bin/python scripts/screenshot.py --at 12.5 --layout layouts/compare.json -o shot.png

Runs the real viewer (shipped detector and models, the layout's camera), waits until every frame
is processed, seeks to ``--at`` seconds from the recording's start, then lets Debian's Chromium
(``/usr/bin/chromium``, WebGL through SwiftShader; never a downloaded browser) render it at
1280 x 800 and saves the page.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def wait_for(cond: Callable[[], Any], timeout: float, what: str) -> Any:
    end = time.monotonic() + timeout
    while not (value := cond()):
        if time.monotonic() > end:
            sys.exit(f"screenshot: timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.1)
    return value


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recording", type=Path, default=REPO / "recordings" / "default.mcap")
    ap.add_argument("--layout", type=Path, default=REPO / "layouts" / "default.json")
    ap.add_argument("--at", type=float, default=18.2, help="seconds from the start (default 18.2)")
    ap.add_argument("-o", "--output", type=Path, default=REPO / "docs" / "screenshot.png")
    ap.add_argument("--settle", type=float, default=4.0, help="seconds to let WebGL draw")
    args = ap.parse_args()

    from playwright.sync_api import sync_playwright

    from stereoviz.ui.app import ViewerApp
    from stereoviz.ui.headless import CHROMIUM, dismiss_notifications, launch_chromium
    from stereoviz.ui.layout import load_layout, shipped_layouts_dir
    from stereoviz.ui.processing import default_pipeline_factory

    if not CHROMIUM.exists():
        sys.exit(f"screenshot: {CHROMIUM} not found (bash scripts/setup.sh --test installs it)")
    layout = load_layout(args.layout)
    with tempfile.TemporaryDirectory() as exports:
        app = ViewerApp(
            args.recording,
            layout=layout,
            layouts_dir=shipped_layouts_dir(),
            pipeline_factory=default_pipeline_factory,
            export_dir=Path(exports),
            port=0,
        )
        try:
            t0 = time.perf_counter()
            progress = app.source.progress
            wait_for(lambda: progress.total and progress.done == progress.total, 900, "processing")
            print(f"processed {progress.total} frames in {time.perf_counter() - t0:.1f} s")
            app.seek_time(args.at)
            with sync_playwright() as pw:
                browser = launch_chromium(pw)
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(app.url)
                page.get_by_text("Time (s)").wait_for(timeout=120_000)
                dismiss_notifications(page)
                want = re.compile(rf"t = {args.at:.3f} s")
                page.get_by_text(want).wait_for(timeout=60_000)
                time.sleep(args.settle)
                args.output.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(args.output))
                browser.close()
        finally:
            app.stop()
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
