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


#: Clicks every notification's close button from inside the page; returns how many there were.
_DISMISS_JS = """() => {
  const buttons = [...document.querySelectorAll('.mantine-Notification-closeButton')];
  buttons.forEach((b) => b.click());
  return buttons.length;
}"""


def dismiss_notifications(page: Any) -> int:
    """Close the viewer's open notifications (under SwiftShader viser shows "Software WebGL
    rendering detected") and return how many were open. The clicks run in the page, without
    Playwright's wait for a visible, stable element, so a notification that is sliding in or
    closing by itself never stalls the caller."""
    return int(page.evaluate(_DISMISS_JS))
