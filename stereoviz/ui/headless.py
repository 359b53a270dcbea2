"""Debian's Chromium, headless, for driving the viewer from scripts, benchmarks and tests.

WebGL renders through SwiftShader (``--use-angle=swiftshader --enable-unsafe-swiftshader``);
the browser is the system one at ``/usr/bin/chromium`` (``apt install chromium``), never a
download. Playwright is a test extra and is imported by the caller.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = (
    "--headless=new",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)


def launch_chromium(playwright: Any) -> Any:
    """A headless Chromium browser from a started ``sync_playwright()``."""
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS))
