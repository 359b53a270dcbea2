"""The viewer in a real browser: Debian's Chromium, headless, WebGL through SwiftShader.

The viewer runs in this process (so the tests can read the server's scene state) on a recording
written with the project's writer; the browser is driven with Playwright. Screenshots go to
``test-artifacts/``. Skips when /usr/bin/chromium is missing, unless STEREOVIZ_REQUIRE_BROWSER=1
(CI), where a missing browser fails.
"""

from __future__ import annotations

import colorsys
import io
import os
import re
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "ui"))
import fakes  # noqa: E402

from stereoviz.ui.headless import CHROMIUM, dismiss_notifications, launch_chromium  # noqa: E402

ARTIFACTS = REPO / "test-artifacts"
VIEWPORT = {"width": 1280, "height": 800}

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _require_browser() -> None:
    reason = None
    if not CHROMIUM.exists():
        reason = f"{CHROMIUM} not found (install Debian's chromium: bash scripts/setup.sh --test)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            reason = "playwright is not installed (pip install -e '.[test]')"
    if reason is None:
        return
    if os.environ.get("STEREOVIZ_REQUIRE_BROWSER") == "1":
        pytest.fail(f"browser tests required (STEREOVIZ_REQUIRE_BROWSER=1) but {reason}")
    pytest.skip(reason)


def wait_for(cond: Callable[[], Any], timeout: float = 30.0, what: str = "condition") -> Any:
    end = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


# --------------------------------------------------------------------------------------------
# Fixtures: one viewer and one browser for the module, a fresh tab per test
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    _require_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = launch_chromium(pw)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def viewer(tmp_path_factory: pytest.TempPathFactory, browser: Any) -> Iterator[Any]:
    root = tmp_path_factory.mktemp("recordings")
    fakes.write_recording(root / "default.mcap", 30, (320, 240))
    fakes.write_recording(root / "second.mcap", 10, (320, 240))
    app = fakes.viewer_app(
        root,
        tmp_path_factory.mktemp("exports"),
        host="127.0.0.1",
        pipeline_factory=lambda layout: fakes.pipeline(),
    )
    try:
        wait_for(lambda: app.source.progress.done == 30, what="background processing")
        yield app
    finally:
        app.stop()


@pytest.fixture(scope="module")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


class Tab:
    """One browser tab on the viewer, with the page errors it logged."""

    def __init__(self, browser: Any, viewer: Any, viewport: dict[str, int] = VIEWPORT) -> None:
        self.viewer = viewer
        self.context = browser.new_context(viewport=viewport, accept_downloads=True)
        self.page = self.context.new_page()
        self.errors: list[str] = []
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        before = set(viewer.server.get_clients())
        self.page.goto(viewer.url)
        new = wait_for(
            lambda: set(viewer.server.get_clients()) - before, 60.0, "the tab to connect"
        )
        self.client = viewer.server.get_clients()[next(iter(new))]
        self.page.get_by_text("Time (s)").wait_for(timeout=60_000)
        dismiss_notifications(self.page)

    def status(self) -> str:
        return self.page.get_by_text(re.compile(r"frame \d+ / \d+")).inner_text()

    def expand(self, folder: str) -> None:
        button = self.page.get_by_role("button", name="Export costmap snapshot")
        if not button.is_visible():
            self.page.get_by_text(folder, exact=True).click()
            button.wait_for()

    def screenshot(self, path: Path) -> np.ndarray:
        import cv2

        time.sleep(1.0)  # let a few frames render after the last update
        data = self.page.screenshot(path=str(path))
        return cv2.cvtColor(
            cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB
        )

    def close(self) -> None:
        self.context.close()


@pytest.fixture(scope="module")
def tab(browser: Any, viewer: Any) -> Iterator[Tab]:
    """One tab for the module (a page load costs seconds under SwiftShader)."""
    t = Tab(browser, viewer)
    try:
        yield t
    finally:
        t.close()


def hue_pixels(rgb: np.ndarray, target: tuple[int, int, int], tol_deg: float = 12.0) -> int:
    """Pixels whose hue is within ``tol_deg`` of ``target``'s and that are clearly coloured
    (saturation > 0.2): how a semi-transparent, lit surface of that colour shows up."""
    import cv2

    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL).astype(np.float32)
    h = hsv[..., 0] * 360.0 / 256.0
    th = colorsys.rgb_to_hsv(*(c / 255.0 for c in target))[0] * 360.0
    dh = np.abs((h - th + 180.0) % 360.0 - 180.0)
    return int(np.count_nonzero((dh < tol_deg) & (hsv[..., 1] > 0.2 * 255) & (hsv[..., 2] > 40)))


# --------------------------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------------------------


def test_page_loads_and_connects(tab: Tab, artifacts: Path) -> None:
    assert tab.client.client_id in tab.viewer.server.get_clients()
    tab.page.get_by_text("default.mcap").first.wait_for()
    tab.page.get_by_text("Processed 30 / 30 frames").wait_for()
    tab.screenshot(artifacts / "viewer_loaded.png")
    assert tab.errors == []


def test_panel_has_timeline_layer_toggles_and_exports(tab: Tab) -> None:
    from stereoviz.ui.panels import LAYER_LABELS

    page = tab.page
    for name in ("−1 frame", "Play", "+1 frame"):
        assert page.get_by_role("button", name=name).is_visible()
    assert page.get_by_text("Speed", exact=True).is_visible()
    assert page.locator('[role="slider"]').first.is_visible()
    for label in LAYER_LABELS.values():
        assert page.get_by_text(label, exact=True).is_visible(), label
    assert page.get_by_role("checkbox").count() == len(LAYER_LABELS)
    tab.expand("Export")
    assert page.get_by_role("button", name="Export costmap snapshot").is_visible()
    assert page.get_by_role("button", name="Export scene as HTML").is_visible()


def test_moving_the_timeline_changes_the_shown_time(tab: Tab, viewer: Any) -> None:
    viewer.step(-100)
    page = tab.page
    wait_for(lambda: "frame 1 / 30" in tab.status(), what="frame 1")
    page.get_by_role("button", name="+1 frame").click()
    wait_for(lambda: "frame 2 / 30" in tab.status(), what="frame 2 after +1")
    assert viewer.current_index == 1
    assert "t = 0.100 s" in tab.status()
    # The slider itself, from the keyboard: End jumps to the last frame.
    slider_id = page.locator('label:text-is("Time (s)")').get_attribute("for")
    thumb = page.locator(f'[id="{slider_id}"] [role="slider"]')
    thumb.focus()
    page.keyboard.press("End")
    wait_for(lambda: "frame 30 / 30" in tab.status(), what="the last frame")
    assert viewer.current_index == 29
    page.keyboard.press("Home")
    wait_for(lambda: viewer.current_index == 0, what="back to the first frame")


def test_export_costmap_download_loads_back(tab: Tab, viewer: Any, tmp_path: Path) -> None:
    from stereoviz.io.export import read_map_server

    viewer.seek_time(1.2)
    wait_for(lambda: "frame 13 / 30" in tab.status(), what="frame 13")
    tab.expand("Export")
    with tab.page.expect_download(timeout=30_000) as info:
        tab.page.get_by_role("button", name="Export costmap snapshot").click()
    download = info.value
    assert download.suggested_filename == "default_fused_t001.200s.zip"
    with zipfile.ZipFile(io.BytesIO(Path(download.path()).read_bytes())) as zf:
        zf.extractall(tmp_path)
        names = zf.namelist()
    assert {Path(n).suffix for n in names} == {".yaml", ".pgm", ".png", ".npy", ".json"}
    layers = viewer.source.view(12).costmaps
    expected = layers["fused"]
    assert int(np.count_nonzero(layers["lidar"] == 254)) == 13  # 13 LiDAR returns by frame 12
    raw = read_map_server(next(tmp_path.glob("*_raw.yaml")))
    np.testing.assert_array_equal(raw.raw, expected)
    trinary = read_map_server(next(p for p in tmp_path.glob("*.yaml") if "_raw" not in p.name))
    assert np.all(trinary.occupancy[expected == 254] == 100)  # lethal loads as occupied
    assert np.all(trinary.occupancy[expected == 0] == 0)  # free as free
    g = trinary.grid
    assert (g.resolution, g.width, g.height, g.origin_x, g.origin_y) == (0.05, 120, 100, -1.0, -1.0)


def _look_at_first_cylinder(tab: Tab, viewer: Any) -> dict[str, Any]:
    state = viewer.scene.state()
    assert state.cylinders, "the frame on screen has no cylinder"
    c = state.cylinders[0]
    cx, cy, _ = c["center"]
    tab.client.camera.up_direction = (0.0, 0.0, 1.0)
    tab.client.camera.position = (cx - 2.2, cy - 1.6, 1.6)
    tab.client.camera.look_at = (cx, cy, c["height"] / 2)
    return c


def test_scene_shows_cylinders_and_lidar_points(tab: Tab, viewer: Any, artifacts: Path) -> None:
    from stereoviz.ui.palette import hex_to_rgb

    viewer.seek_time(0.5)
    wait_for(lambda: viewer.current_index == 5 and viewer.scene.state().cylinders, what="frame 5")
    # Server side: the scene holds the cylinder and the LiDAR points of this frame.
    state = viewer.scene.state()
    assert state.lidar_points == 1  # the scan's one finite return
    assert state.obstacle_points == len(viewer.source.view(5).obstacle_points) > 50
    c = state.cylinders[0]
    assert c["label"] == "bottle" and c["center"] == pytest.approx((2.5, 0.0, 0.0))
    handle = viewer.server.scene.get_handle_by_name("/stereo/cylinders/0")
    assert handle.visible and tuple(handle.position) == pytest.approx((2.5, 0.0, 0.4))
    scan = viewer.server.scene.get_handle_by_name("/lidar/scan")
    assert scan.visible and scan.points.shape == (1, 3)

    # Browser side: the cylinder's class colour is on screen, and goes when the layer is off.
    viewer.panel.layers["costmap"].value = False
    viewer.panel.lidar_color.value = "source"
    try:
        _look_at_first_cylinder(tab, viewer)
        on = tab.screenshot(artifacts / "scene_cylinders_on.png")
        viewer.panel.layers["cylinders"].value = False
        off = tab.screenshot(artifacts / "scene_cylinders_off.png")
        n_on, n_off = hue_pixels(on, c["color"]), hue_pixels(off, c["color"])
        assert n_on > 500 and n_off < n_on / 20, (n_on, n_off)

        # LiDAR points in the source colour, looked at from above the hit point.
        viewer.panel.layers["cylinders"].value = True
        p = scan.points[0]
        tab.client.camera.position = (p[0] - 0.8, p[1] - 0.8, 1.2)
        tab.client.camera.look_at = (p[0], p[1], p[2])
        lidar_rgb = hex_to_rgb(viewer.layout.colors.lidar)
        lit = tab.screenshot(artifacts / "scene_lidar_on.png")
        viewer.panel.layers["lidar"].value = False
        dark = tab.screenshot(artifacts / "scene_lidar_off.png")
        assert hue_pixels(lit, lidar_rgb, 8) > hue_pixels(dark, lidar_rgb, 8) + 50
    finally:
        viewer.panel.layers["cylinders"].value = True
        viewer.panel.layers["lidar"].value = True
        viewer.panel.layers["costmap"].value = True
        viewer.panel.lidar_color.value = "height"
    assert tab.errors == []


def test_two_tabs_share_the_timeline_without_cross_talk(
    tab: Tab, browser: Any, viewer: Any
) -> None:
    a, b = tab, Tab(browser, viewer, viewport={"width": 800, "height": 500})
    try:
        viewer.step(-100)
        wait_for(lambda: "frame 1 / 30" in a.status() and "frame 1 / 30" in b.status())
        a.page.get_by_role("button", name="+1 frame").click()
        # One shared timeline (documented): the other tab follows.
        wait_for(lambda: "frame 2 / 30" in b.status(), what="tab B to follow tab A")
        downloads_b: list[Any] = []
        b.page.on("download", downloads_b.append)
        a.expand("Export")
        with a.page.expect_download(timeout=30_000) as info:
            a.page.get_by_role("button", name="Export costmap snapshot").click()
        assert info.value.suggested_filename.endswith(".zip")
        time.sleep(1.0)
        assert downloads_b == []  # the download went to the tab that asked, only
        # Each tab keeps its own camera.
        b.client.camera.position = (5.0, 5.0, 5.0)
        wait_for(lambda: tuple(np.round(b.client.camera.position, 3)) == (5.0, 5.0, 5.0))
        assert tuple(np.round(a.client.camera.position, 3)) != (5.0, 5.0, 5.0)
        assert a.errors == [] and b.errors == []
    finally:
        b.close()


def test_exported_html_opens_offline(browser: Any, viewer: Any, artifacts: Path) -> None:
    viewer.seek_time(0.5)
    wait_for(lambda: viewer.current_index == 5 and viewer.scene.state().cylinders)
    viewer.panel.layers["costmap"].value = False
    try:
        color = viewer.scene.state().cylinders[0]["color"]
        viewer.server.initial_camera.position = (0.3, -1.6, 1.6)
        viewer.server.initial_camera.look_at = (2.5, 0.0, 0.4)
        _, _, path = viewer.export_html()
    finally:
        viewer.panel.layers["costmap"].value = True
        viewer.scene.set_camera()
    context = browser.new_context(viewport=VIEWPORT, offline=True)
    try:
        page = context.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        requests: list[str] = []
        page.on("request", lambda r: requests.append(r.url))
        page.goto(path.as_uri())
        import cv2

        def drawn() -> bool:  # the embedded scene fades in once decoded
            shot = page.screenshot(path=str(artifacts / "exported_scene.png"))
            rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(shot, np.uint8), 1), cv2.COLOR_BGR2RGB)
            return hue_pixels(rgb, color) > 500

        wait_for(drawn, what="the exported scene to show the cylinder")
        assert errors == []
        assert all(u.startswith(("file:", "data:", "blob:")) for u in requests), requests
    finally:
        context.close()


def test_picker_switches_recordings_from_the_browser(tab: Tab, viewer: Any) -> None:
    page = tab.page
    try:
        page.get_by_role("combobox", name="Recording").click()
        page.get_by_role("option", name="second.mcap").click()
        wait_for(lambda: viewer.recording_name == "second.mcap", what="the second recording")
        wait_for(lambda: "frame 1 / 10" in tab.status(), what="its first frame")
        page.get_by_text("10 frames · 0.9 s").wait_for()
    finally:
        viewer.open("default.mcap")
    wait_for(lambda: viewer.source.progress.done == 30, what="reprocessing the default")


@pytest.mark.skipif(
    not (REPO / "recordings" / "default.mcap").is_file(), reason="shipped recording not generated"
)
def test_shipped_recording_with_the_shipped_pipeline(
    browser: Any, artifacts: Path, tmp_path: Path
) -> None:
    """The real thing: the shipped default recording, the real reader and, when the shipped
    models are present, the real detector and estimator."""
    from stereoviz.ui.app import ViewerApp, default_recordings_dir
    from stereoviz.ui.layout import load_layout, shipped_layouts_dir

    with ViewerApp(
        default_recordings_dir(),
        layout=load_layout(shipped_layouts_dir() / "default.json"),
        layouts_dir=shipped_layouts_dir(),
        export_dir=tmp_path,
        port=0,
    ) as app:
        assert app.recording_name == "default.mcap"
        assert set(app.panel.recording.options) >= {"default.mcap"}
        t = Tab(browser, app)
        try:
            app.seek_time(min(8.0, app.source.duration_s))
            state = app.scene.state()
            assert state.lidar_points > 100  # a real 720-ray scan, most rays hit a wall
            assert state.robot_position is not None and state.path_points > 10
            assert state.ground_truth_edges > 0
            assert app.server.scene.get_handle_by_name("/camera").visible
            src = app.source

            # Processing runs behind: wait for a few frames, or for the worker to stop (at once
            # when the shipped models are missing: the panel says so and raw viewing goes on).
            wait_for(lambda: src.progress.done >= 10 or not src.progress.running, 600.0)
            if src.progress.error is None:
                done = sorted(src.perceptions())
                app.show(done[-1])
                state = app.scene.state()
                assert state.costmap_layer == "fused" and state.costmap_shape is not None
                assert "processed" in app.panel.time_status.content
                with_cylinders = [i for i in done if src.perception(i).cylinders]
                if with_cylinders:
                    app.show(with_cylinders[-1])
                    assert len(app.scene.state().cylinders) == len(
                        src.perception(with_cylinders[-1]).cylinders
                    )
            else:
                t.page.get_by_text("Processing stopped").wait_for()
            t.screenshot(artifacts / "shipped_default.png")
            assert t.errors == []
        finally:
            t.close()
