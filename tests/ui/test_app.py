"""ViewerApp without a browser: a real viser server, an in-memory recording and processor."""

from __future__ import annotations

import io
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fakes  # noqa: E402

from stereoviz.errors import ConfigError  # noqa: E402
from stereoviz.ui.app import ViewerApp  # noqa: E402
from stereoviz.ui.layout import load_layout  # noqa: E402
from stereoviz.ui.panels import PLAY, STEP_FWD  # noqa: E402


def wait_for(cond: Callable[[], bool], timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("condition not reached")
        time.sleep(0.02)


@pytest.fixture()
def recordings(tmp_path: Path) -> Path:
    root = tmp_path / "recordings"
    (root / "sub").mkdir(parents=True)
    for name in ("default.mcap", "other.mcap", "sub/third.mcap"):
        (root / name).write_bytes(b"\x89MCAP0\r\n")  # the fake reader ignores the bytes
    return root


@pytest.fixture()
def app(recordings: Path, tmp_path: Path) -> Iterator[ViewerApp]:
    perceivers: list[fakes.FakePerceiver] = []

    viewer = fakes.viewer_app(
        recordings,
        tmp_path / "exports",
        open_recording=lambda path, layout: fakes.FakeRecording(path, 20),
        pipeline_factory=lambda layout: fakes.pipeline(perceivers),
    )
    viewer.perceivers = perceivers  # type: ignore[attr-defined]
    try:
        yield viewer
    finally:
        viewer.stop()


def processed(app: ViewerApp) -> bool:
    src = app.source
    return src is not None and src.progress.done == src.n_frames and not src.progress.running


def test_binds_localhost_without_share_tunnel(app: ViewerApp) -> None:
    from viser import _messages

    assert app.host == "127.0.0.1"
    assert app.url == f"http://127.0.0.1:{app.port}/"
    handlers = app.server._websock_server._incoming_handlers
    assert _messages.ShareUrlRequest not in handlers  # a browser cannot ask for a tunnel
    assert app.server._share_tunnel is None
    buffer = app.server._websock_server._broadcast_buffer.message_from_id.values()
    themes = [m for m in buffer if isinstance(m, _messages.ThemeConfigurationMessage)]
    assert themes and not themes[-1].show_share_button  # and the button is not shown


def test_opens_default_and_processes_in_background(app: ViewerApp) -> None:
    assert app.recording_name == "default.mcap"
    assert app.panel.recording.options == ("default.mcap", "other.mcap", "sub/third.mcap")
    assert app.current_index == 0
    wait_for(lambda: processed(app))
    wait_for(lambda: "Processed 20 / 20 frames" in app.panel.progress_text.content)
    assert app.panel.progress.value == 100.0
    wait_for(lambda: app.scene.state().cylinders != [])  # frame 0 redrawn with its result
    assert set(app.perceivers[0].calls.values()) == {1}


def test_timeline_steps_and_seeks(app: ViewerApp) -> None:
    app.step(+1)
    assert app.current_index == 1
    assert app.panel.time.value == pytest.approx(0.1)
    assert "frame 2 / 20" in app.panel.time_status.content
    app.seek_time(1.05)
    assert app.current_index == 10
    app.panel.time.value = 0.42  # as if dragged in a browser: the callback seeks
    assert app.current_index == 4
    app.step(-10)
    assert app.current_index == 0
    assert "t = 0.000 s" in app.panel.time_status.content


def test_play_advances_and_stops_at_the_end(app: ViewerApp) -> None:
    app.seek_time(1.5)
    app.panel.speed.value = "4×"
    app.play()
    assert app.panel.transport.options[1] == "Pause"
    wait_for(lambda: app.current_index == 19)
    wait_for(lambda: not app._playing)
    # the clock's last tick pauses, then draws frame 19 and moves the slider, all under the
    # app's lock: take it so the tick has finished (under load, drawing takes a while)
    with app._lock:
        assert app.panel.transport.options[1] == PLAY
        assert app.panel.time.value == pytest.approx(1.9)


def test_picker_opens_only_listed_names(app: ViewerApp) -> None:
    app.panel.recording.value = "sub/third.mcap"
    assert app.recording_name == "sub/third.mcap"
    with pytest.raises(ConfigError, match=r"'\.\.' would leave the directory"):
        app.open("../default.mcap")
    with pytest.raises(ConfigError, match=r"absolute path"):
        app.open("/etc/passwd")
    assert app.recording_name == "sub/third.mcap"


def test_layers_toggle_live(app: ViewerApp) -> None:
    wait_for(lambda: processed(app))
    app.step(+1)
    assert app.scene.state().cylinders
    app.panel.layers["cylinders"].value = False
    assert app.scene.state().cylinders == []
    assert not app.server.scene.get_handle_by_name("/stereo/cylinders/0").visible
    app.panel.layers["cylinders"].value = True
    assert app.scene.state().cylinders
    app.panel.costmap_layer.value = "lidar"
    assert app.scene.state().costmap_layer == "lidar"
    assert app.layout.costmap.layer == "lidar"


def test_costmap_parameters_apply_live_without_reprocessing(app: ViewerApp) -> None:
    wait_for(lambda: processed(app))
    app.seek_time(0.5)
    before = app.source.view(5).costmaps["lidar"].copy()
    gen = app.source.costmap_generation
    app.panel.inflation_radius.value = 1.5
    app.panel.cost_scaling.value = 1.0
    wait_for(lambda: app.source.costmap_generation > gen)
    assert app.layout.costmap.inflation_radius == 1.5
    wait_for(lambda: "Applied: inflation 1.5 m" in app.panel.params_status.content)
    after = app.source.view(5).costmaps["lidar"]
    assert np.count_nonzero(after) > np.count_nonzero(before)
    # The obstacle height band re-folds the kept perceptions: nothing is detected again.
    app.panel.min_height.value = 0.5
    wait_for(lambda: app.layout.costmap.min_obstacle_height == 0.5)
    wait_for(lambda: not np.any(app.source.view(5).costmaps["lidar"] == 254))
    assert set(app.perceivers[0].calls.values()) == {1} and len(app.perceivers) == 1
    app.panel.min_height.value = 1.5
    app.panel.max_height.value = 1.0
    wait_for(lambda: "must be below max" in app.panel.params_status.content)
    assert app.layout.costmap.min_obstacle_height == 0.5  # not applied


def test_save_and_pick_layout(app: ViewerApp, tmp_path: Path) -> None:
    import math
    from types import SimpleNamespace

    app.panel.costmap_opacity.value = 0.3
    camera = SimpleNamespace(
        position=np.array([1.0, -2.0, 3.0]), look_at=np.array([4.0, 0.5, 0.0]), fov=math.radians(40)
    )
    path = app.save_layout("my layout/../x!", camera)
    assert path == tmp_path / "exports" / "layouts" / "my_layout_x.json"
    saved = load_layout(path)
    assert saved.costmap.opacity == 0.3 and saved.name == "my_layout_x"
    assert saved.camera.position == (1.0, -2.0, 3.0) and saved.camera.look_at == (4.0, 0.5, 0.0)
    assert saved.camera.fov_deg == 40.0
    assert "saved/my_layout_x" in app.panel.layout_choice.options
    app.panel.layout_choice.value = "compare"
    assert app.layout.name == "compare" and app.layout.lidar.color_by == "source"
    assert app.panel.costmap_layer.value == "diff"
    app.panel.layout_choice.value = "saved/my_layout_x"
    assert app.layout.costmap.opacity == 0.3 and app.panel.costmap_opacity.value == 0.3


def test_export_costmap_zip_round_trips(app: ViewerApp, tmp_path: Path) -> None:
    from stereoviz.io.export import read_map_server

    wait_for(lambda: processed(app))
    app.seek_time(0.5)
    name, data, path = app.export_costmap()
    assert name == "default_fused_t000.500s.zip" and path.read_bytes() == data
    assert path.parent == tmp_path / "exports"
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        names = zf.namelist()
        assert {Path(n).suffix for n in names} >= {".pgm", ".yaml", ".png", ".npy", ".json"}
        out = tmp_path / "unzipped"
        zf.extractall(out)
    view = app.source.view(5)
    expected = view.costmaps["fused"]
    assert np.count_nonzero(expected == 254) > 6  # six LiDAR returns and the cylinder
    np.testing.assert_array_equal(np.load(next(out.glob("*.npy"))), expected)
    raw = read_map_server(next(out.glob("*_raw.yaml")))
    np.testing.assert_array_equal(raw.raw, expected)  # raw mode: the costs themselves
    trinary = read_map_server(next(p for p in out.glob("*.yaml") if "_raw" not in p.name))
    assert np.all(trinary.occupancy[expected == 254] == 100)  # lethal loads as occupied
    assert np.all(trinary.occupancy[expected == 0] == 0)  # free as free
    g = trinary.grid
    assert (g.resolution, g.width, g.height, g.origin_x, g.origin_y) == (0.05, 120, 100, -1.0, -1.0)
    # The same files sit in the export directory, beside the zip.
    assert sorted(f.name for f in (path.parent / path.stem).iterdir()) == sorted(names)


def test_export_refuses_unprocessed_frame(recordings: Path, tmp_path: Path) -> None:
    with ViewerApp(
        recordings,
        export_dir=tmp_path / "e",
        port=0,
        open_recording=lambda p, layout: fakes.FakeRecording(p, 5),
        pipeline_factory=lambda layout: None,
    ) as viewer:
        assert viewer.processing_available is False
        assert "raw data only" in viewer.panel.progress_text.content
        with pytest.raises(ConfigError, match=r"the fused costmap of frame 1 is not processed yet"):
            viewer.export_costmap()


def test_export_html_is_self_contained(app: ViewerApp) -> None:
    wait_for(lambda: processed(app))
    app.step(+1)
    name, data, path = app.export_html()
    text = data.decode("utf-8")
    assert name.endswith(".html") and path.exists()
    assert "window.__VISER_EMBED_DATA__=" in text
    for external in ('src="http', "src='http", 'href="http', "href='http"):
        assert external not in text  # nothing to fetch: it opens offline


def test_transport_buttons_from_a_client_event(app: ViewerApp) -> None:
    """The button group's callback, as a browser click triggers it."""
    from types import SimpleNamespace

    handle = app.panel.transport
    handle._impl.value = STEP_FWD
    for cb in handle._impl.update_cb:
        cb(SimpleNamespace(client=None, client_id=None, target=handle))
    assert app.current_index == 1
