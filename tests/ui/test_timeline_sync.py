"""The timeline's slider, its number box and the time label always name the frame on screen.

Three ways they came apart: ``show(i)`` drew frame i but left the slider (and the playback
clock) where it was — a screenshot had the number box at 8 and the label at 18.2 s; a tab's
slider move that landed while another thread was moving widgets was dropped, because the
"server is moving widgets" flag was shared by every thread; and viser relays a tab's move to
the other tabs only, so a tab whose own value was overwritten by an older move still in flight
stayed on it. No
browser here: a real viser server, an in-memory recording of 20 frames at 10 Hz (frame i at
i / 10 s).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fakes  # noqa: E402

from stereoviz.ui.app import ViewerApp  # noqa: E402


@pytest.fixture()
def app(tmp_path: Path) -> Iterator[ViewerApp]:
    viewer = fakes.fake_recording_viewer(
        tmp_path, 20, lambda layout: None
    )  # raw frames: nothing runs behind
    try:
        yield viewer
    finally:
        viewer.stop()


def browser_moves_slider(app: ViewerApp, value: float) -> None:
    """What viser does with a tab's slider message: set the value, then run the callbacks on
    its thread pool with the tab as the event's client."""
    slider = app.panel.time
    slider._impl.value = value
    event = SimpleNamespace(client=SimpleNamespace(client_id=7), client_id=7, target=slider)
    for cb in slider._impl.update_cb:
        cb(event)


def test_show_moves_the_slider_to_the_frame(app: ViewerApp) -> None:
    app.seek_time(0.8)
    assert (app.current_index, app.panel.time.value) == (8, 0.8)
    app.show(15)
    assert app.current_index == 15
    assert app.panel.time.value == pytest.approx(1.5)  # was left at 0.8
    assert "**t = 1.500 s**" in app.panel.time_status.content
    assert "frame 16 / 20" in app.panel.time_status.content
    # The playback clock follows too: a step back from here is frame 14, not 7.
    app.step(-1)
    assert app.current_index == 14 and app.panel.time.value == pytest.approx(1.4)


def test_show_keeps_a_time_between_frames(app: ViewerApp) -> None:
    app.seek_time(1.23)  # the slider can sit between frames: frame 12 is at 1.2 s
    assert app.current_index == 12
    app.show(12)  # a redraw of the same frame
    assert app.panel.time.value == pytest.approx(1.23)


def test_play_resumes_from_the_shown_frame(app: ViewerApp) -> None:
    app.seek_time(0.2)
    app.show(18)
    app.panel.speed.value = "0.25×"
    app.play()
    try:
        time.sleep(0.3)
        assert app.current_index >= 18  # not back near frame 2
    finally:
        app.pause()


def test_server_moves_are_ignored_tab_moves_are_not(app: ViewerApp) -> None:
    with app.moving_widgets():
        assert app.programmatic
        app.panel.time.value = 1.7  # the server placing the slider: no seek
    assert not app.programmatic
    assert app.current_index == 0
    app.panel.time.value = 0.9  # outside moving_widgets: as if from a tab
    assert app.current_index == 9


def test_tab_move_while_another_thread_moves_widgets_is_not_dropped(app: ViewerApp) -> None:
    inside, release = threading.Event(), threading.Event()

    def server_thread() -> None:  # e.g. the playback clock placing the slider
        with app.moving_widgets():
            inside.set()
            release.wait(10.0)

    mover = threading.Thread(target=server_thread)
    mover.start()
    assert inside.wait(10.0)
    tab = threading.Thread(target=browser_moves_slider, args=(app, 1.2))
    tab.start()
    tab.join(0.3)
    assert tab.is_alive()  # waits for the mover instead of returning
    release.set()
    mover.join(10.0)
    tab.join(10.0)
    assert not tab.is_alive()
    assert app.current_index == 12  # the tab's move was applied
    assert app.panel.time.value == pytest.approx(1.2)
    assert "**t = 1.200 s**" in app.panel.time_status.content


def _slider_messages(app: ViewerApp) -> list[Any]:
    from viser import _messages

    uuid = app.panel.time._impl.uuid
    buffer = app.server._websock_server._broadcast_buffer.message_from_id.values()
    return [m for m in list(buffer) if isinstance(m, _messages.GuiUpdateMessage) and m.uuid == uuid]


def test_a_tabs_moves_are_resent_to_every_tab_once_they_pause(app: ViewerApp) -> None:
    browser_moves_slider(app, 1.2)
    assert app.current_index == 12
    assert app.timeline_moved_at is not None

    def resent() -> bool:
        return any(
            m.updates == {"value": 1.2} and m.excluded_self_client is None
            for m in _slider_messages(app)
        )

    deadline = time.monotonic() + 10.0
    while not resent():  # the clock resends it TIMELINE_RESYNC_S after the last move
        assert time.monotonic() < deadline, "slider value never resent to every tab"
        time.sleep(0.02)
    assert app.timeline_moved_at is None
    # A move the server makes itself reaches every tab anyway: nothing to resend.
    app.seek_time(0.5)
    assert app.timeline_moved_at is None
