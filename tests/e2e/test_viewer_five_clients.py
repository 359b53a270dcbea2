"""Five browser tabs on one viewer, scrubbing the timeline at once (issue #9).

The viewer is one shared session (documented in ``stereoviz.ui.app``): the timeline is the
same for every tab, like one RViz window on a big screen, and each tab keeps its own camera.
So "no cross-talk" means: every request a tab makes is applied (none dropped, none applied
twice), every tab ends on the state of the last request, and in every tab the slider, its
number box, the time label and the two images name the same frame — the server's. A tab's
own time, asked for last, is what every tab shows. No page or console errors in any tab, no
exception on the server.

Uses the fixtures and helpers of ``test_viewer_browser.py`` (Chromium with SwiftShader; a
missing browser fails under STEREOVIZ_REQUIRE_BROWSER=1). The recording: 40 frames at 10 Hz
(frame i at i / 10 s), each image a flat grey of level 40 + i, so a tab's pixels say which
frame it was sent.
"""

from __future__ import annotations

import logging
import re
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_viewer_browser import (  # noqa: E402
    Tab,
    browser,  # noqa: F401 - the module-scoped Chromium fixture
    fakes,
    wait_for,
)

from stereoviz.ui.headless import dismiss_notifications  # noqa: E402

pytestmark = [pytest.mark.browser, pytest.mark.slow]

N_FRAMES = 40
N_TABS = 5
GREY0 = 40  # frame i's images are grey 40 + i
VIEWPORT = {"width": 800, "height": 600}

# One read of everything a tab shows for the timeline, in a single evaluate (one instant).
PROBE_JS = """async (sliderId) => {
  const root = document.querySelector(`[id="${sliderId}"]`);
  const out = {
    thumb: root.querySelector('[role="slider"]').getAttribute("aria-valuenow"),
    box: root.parentElement.querySelector('input:not([type="hidden"])').value,
    status: ([...document.querySelectorAll("p")].map((p) => p.innerText)
      .find((t) => /frame \\d+ \\/ \\d+/.test(t))) || "",
  };
  for (const label of ["Left", "Right"]) {
    const p = [...document.querySelectorAll("p")].find(
      (e) => e.textContent === label && e.nextElementSibling
        && e.nextElementSibling.querySelector("img"));
    const img = p && p.nextElementSibling.querySelector("img");
    if (!img) { out[label] = null; continue; }
    try { await img.decode(); } catch (e) { out[label] = null; continue; }
    const c = document.createElement("canvas");
    c.width = img.naturalWidth; c.height = img.naturalHeight;
    const g = c.getContext("2d");
    g.drawImage(img, 0, 0);
    const d = g.getImageData((c.width >> 1) - 8, (c.height >> 1) - 8, 16, 16).data;
    let s = 0;
    for (let i = 0; i < d.length; i += 4) s += d[i] + d[i + 1] + d[i + 2];
    out[label] = s / (3 * d.length / 4);
  }
  return out;
}"""
STATUS_RE = re.compile(r"t = (\d+\.\d{3}) s / [\d.]+ s\s+·\s+frame (\d+) / (\d+)")


class ClientTab(Tab):
    """A :class:`Tab` that also keeps the console errors its page logged (the listener is on
    the context before the page loads) and reads the timeline as the tab shows it.

    Opens like :class:`Tab`, except that the "Software WebGL rendering detected" notice is
    closed without waiting for it to hold still: with five tabs rendering under SwiftShader
    on a loaded machine, Playwright's wait for a stable element can outlast its timeout."""

    def __init__(self, chromium: Any, viewer: Any, name: str) -> None:
        self.name = name
        self.viewer = viewer
        self.console_errors: list[str] = []
        self.errors: list[str] = []
        self.context = chromium.new_context(viewport=VIEWPORT)
        self.context.on(
            "console", lambda m: m.type == "error" and self.console_errors.append(m.text)
        )
        self.page = self.context.new_page()
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        before = set(viewer.server.get_clients())
        self.page.goto(viewer.url)
        new = wait_for(
            lambda: set(viewer.server.get_clients()) - before, 60.0, "the tab to connect"
        )
        self.client = viewer.server.get_clients()[next(iter(new))]
        self.page.get_by_text("Time (s)").wait_for(timeout=60_000)
        dismiss_notifications(self.page)
        self.slider_id = self.page.locator('label:text-is("Time (s)")').get_attribute("for")
        self.thumb = self.page.locator(f'[id="{self.slider_id}"] [role="slider"]')
        self.box = (
            self.page.locator(f'[id="{self.slider_id}"]')
            .locator("xpath=..")
            .locator('input:not([type="hidden"])')
        )

    def probe(self) -> dict[str, Any]:
        """What this tab shows: slider and number-box values (s), the label's time (s) and
        frame index, and the frame index each image's grey level encodes."""
        raw = self.page.evaluate(PROBE_JS, self.slider_id)
        m = STATUS_RE.search(raw["status"].replace("\xa0", " "))
        return {
            "thumb": float(raw["thumb"]),
            "box": float(raw["box"]) if raw["box"] else None,
            "label_t": float(m.group(1)) if m else None,
            "label_index": int(m.group(2)) - 1 if m else None,
            "left_index": None if raw["Left"] is None else round(raw["Left"] - GREY0),
            "right_index": None if raw["Right"] is None else round(raw["Right"] - GREY0),
            "left_grey": raw["Left"],
        }

    def type_time(self, t_s: float) -> None:
        """Ask for ``t_s`` by typing it into the slider's number box."""
        self.box.fill(f"{t_s:g}")

    def press(self, key: str) -> None:
        """A key on the slider's thumb. Home and End only: viser's camera controls also take
        the arrow keys pressed on the thumb (it is not a form element), turning the tab's
        camera."""
        self.thumb.focus()
        self.page.keyboard.press(key)

    def drag(self, frac_from: float, frac_to: float, steps: int = 6) -> None:
        """Drag along the slider's track from one fraction of its length to another."""
        box = self.page.locator(f'[id="{self.slider_id}"] .mantine-Slider-track').bounding_box()
        assert box is not None
        y = box["y"] + box["height"] / 2
        mouse = self.page.mouse
        mouse.move(box["x"] + frac_from * box["width"], y)
        mouse.down()
        mouse.move(box["x"] + frac_to * box["width"], y, steps=steps)
        mouse.up()


def expected(viewer: Any, t_s: float) -> dict[str, Any]:
    """What every tab must show once the session's time is ``t_s``."""
    src = viewer.source
    i = src.index_at(t_s)
    return {
        "thumb": t_s,
        "box": t_s,
        "label_t": round(src.time_of(i), 3),
        "label_index": i,
        "left_index": i,
        "right_index": i,
    }


def _matches(state: dict[str, Any], want: dict[str, Any]) -> bool:
    for k, v in want.items():
        got = state[k]
        if got is None:
            return False
        if isinstance(v, float) and abs(got - v) > 1e-6:
            return False
        if isinstance(v, int) and got != v:
            return False
    return True


def settle(tabs: list[ClientTab], viewer: Any, timeout: float = 45.0) -> float:
    """Wait until the server's slider names the frame it shows and every tab shows exactly
    that; return the session's time. Fails with each tab's state when they never agree."""
    last: dict[str, Any] = {}

    def agreed() -> bool:
        t = float(viewer.panel.time.value)
        if viewer.source.index_at(t) != viewer.current_index:
            last["server"] = (t, viewer.current_index)
            return False
        want = expected(viewer, t)
        last.clear()
        last["server"] = (t, viewer.current_index)
        ok = True
        for tab in tabs:
            state = tab.probe()
            last[tab.name] = state
            ok &= _matches(state, want)
        return ok

    try:
        wait_for(agreed, timeout, "every tab to show the server's frame")
    except AssertionError as exc:
        raise AssertionError(f"tabs disagree: {last}") from exc
    return float(viewer.panel.time.value)


# --------------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def viewer(tmp_path_factory: pytest.TempPathFactory, browser: Any) -> Iterator[Any]:  # noqa: F811
    root = tmp_path_factory.mktemp("recordings")
    fakes.write_recording(root / "default.mcap", N_FRAMES, (320, 240))
    app = fakes.viewer_app(
        root,
        tmp_path_factory.mktemp("exports"),
        host="127.0.0.1",
        pipeline_factory=lambda layout: fakes.pipeline(),
    )
    try:
        wait_for(lambda: app.source.progress.done == N_FRAMES, what="background processing")
        yield app
    finally:
        app.stop()


@pytest.fixture(scope="module")
def tabs(browser: Any, viewer: Any) -> Iterator[list[ClientTab]]:  # noqa: F811
    opened: list[ClientTab] = []
    try:
        for k in range(N_TABS):
            opened.append(ClientTab(browser, viewer, f"tab{k}"))
        yield opened
    finally:
        for t in opened:
            t.close()


# --------------------------------------------------------------------------------------------
# Test
# --------------------------------------------------------------------------------------------


def test_five_tabs_scrub_at_once_without_cross_talk(
    tabs: list[ClientTab], viewer: Any, capfd: pytest.CaptureFixture[str], caplog: Any
) -> None:
    caplog.set_level(logging.ERROR)
    assert len(set(viewer.server.get_clients())) >= N_TABS
    # Each tab its own camera: a per-tab state the shared timeline must not touch.
    for k, tab in enumerate(tabs):
        tab.client.camera.position = (2.0 + k, -3.0 - k, 2.5)
        tab.client.camera.look_at = (1.0, 0.0, 0.0)
    wait_for(
        lambda: all(
            abs(float(t.client.camera.position[0]) - (2.0 + k)) < 1e-3 for k, t in enumerate(tabs)
        ),
        what="every tab's camera",
    )
    viewer.step(-1000)
    assert settle(tabs, viewer) == 0.0

    # 1. A click from each tab at once: each of the five applied exactly once.
    start = viewer.current_index
    for tab in tabs:
        tab.page.get_by_role("button", name="+1 frame").click()
    wait_for(lambda: viewer.current_index == start + N_TABS, what="five steps applied")
    time.sleep(0.5)  # a step applied twice would show up here
    assert viewer.current_index == start + N_TABS
    assert settle(tabs, viewer) == pytest.approx(0.1 * (start + N_TABS))

    # 2. Five rounds: all five tabs scrub at once (typing a time, jumping to an end, dragging),
    # then one tab — each in turn — asks for its own time.
    owners_times = [2.35, 0.72, 3.61, 1.18, 2.94]  # between frames: the frame at or before
    for r, t_owner in enumerate(owners_times):
        for k, tab in enumerate(tabs):  # interleaved: each acts before the previous is served
            kind = (k + r) % 3
            if kind == 0:
                tab.type_time(round(0.3 + 0.37 * k + 0.05 * r, 2))
            elif kind == 1:
                tab.press("End" if (k + r) % 2 else "Home")
            else:
                tab.drag(0.1 + 0.15 * k, 0.9 - 0.12 * k - 0.05 * r)
        # Whichever request came last, every tab shows the same, consistent frame.
        settle(tabs, viewer)
        owner = tabs[r]
        owner.type_time(t_owner)
        assert settle(tabs, viewer) == pytest.approx(t_owner)
        state = owner.probe()
        want = expected(viewer, t_owner)
        assert state["label_index"] == want["label_index"] == int(t_owner * 10)
        assert abs(state["left_grey"] - (GREY0 + want["left_index"])) < 0.5  # its own images

    # 3. Every tab kept its own camera, and nothing went wrong anywhere.
    for k, tab in enumerate(tabs):
        pos = [round(float(v), 3) for v in tab.client.camera.position]
        assert pos == [2.0 + k, -3.0 - k, 2.5], (tab.name, pos)
    for tab in tabs:
        assert tab.errors == [], (tab.name, tab.errors)
        assert tab.console_errors == [], (tab.name, tab.console_errors)
    err = capfd.readouterr().err
    assert "Traceback" not in err, err
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR] == []
