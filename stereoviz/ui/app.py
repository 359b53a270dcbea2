"""The viewer application: one viser server, one shared session over a recordings directory.

:class:`ViewerApp` binds the server (127.0.0.1 unless told otherwise; never a share tunnel),
builds the scene and the panel, opens a recording picked from its directory, starts the
background processing and runs the playback clock. Every browser tab sees the same session
(timeline, layers, parameters): a shared timeline is the documented behaviour, and all state
changes go through one lock so tabs acting at once cannot corrupt it, and once a tab's timeline
moves pause the slider's value is sent to every tab again (:func:`resend_value`), so no tab is
left on another time. Downloads go only to the tab that clicked; each tab keeps its own camera.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.errors import ConfigError, StereovizError
from stereoviz.ui import comparison as cmp
from stereoviz.ui.controls import wire_panel
from stereoviz.ui.images import annotate
from stereoviz.ui.layout import CameraConfig, CostmapConfig, Layout, save_layout
from stereoviz.ui.panels import (
    Panel,
    comparison_html,
    detections_markdown,
    format_progress,
    format_recording_info,
    format_time_status,
)
from stereoviz.ui.paths import confined_path, list_files, sanitize_filename
from stereoviz.ui.processing import default_pipeline_factory, inflation_params, with_height_band
from stereoviz.ui.scene import SceneView
from stereoviz.ui.snapshot import costmap_snapshot, write_export
from stereoviz.ui.source import PipelineFactory, RecordingSource

TICK_S = 1.0 / 30.0
PROGRESS_EVERY_S = 0.25
PARAMS_SETTLE_S = 0.4
# A tab's timeline moves are sent back to every tab once they pause this long (see resend_value).
TIMELINE_RESYNC_S = 0.3
# While processing runs, the recording-wide totals and the plot (a pass over every processed
# frame: ~0.2 s at 18,000 frames) are redone at most this fraction of the time, under the lock.
SUMMARY_DUTY = 0.1


def default_recordings_dir() -> Path:
    """``recordings/`` beside the ``stereoviz`` package (the repository root)."""
    return Path(__file__).resolve().parents[2] / "recordings"


def _disable_share_tunnel(server: Any) -> None:
    """Make sure no browser can open a public share URL: viser registers a handler for the
    client's share request that would call ``request_share_url``; drop it (the button is
    hidden too, see ``configure_theme``)."""
    from viser import _messages

    with contextlib.suppress(AssertionError, AttributeError, KeyError):
        server._websock_server.unregister_handler(_messages.ShareUrlRequest)


def resend_value(handle: Any) -> None:
    """Send a widget's current value to every tab, the one that set it included.

    viser relays a tab's change to the other tabs only, taking the sender to hold it already.
    With several tabs scrubbing, the sender's own value can be overwritten by another tab's
    older change still on its way, after which nothing corrects it: that tab's slider and
    number box then sit on a time the session (and its time label) left. An unconditional
    value message after the moves pause puts every tab back on the session's value."""
    from viser import _messages

    impl = handle._impl
    impl.gui_api._websock_interface.queue_message(
        _messages.GuiUpdateMessage(impl.uuid, {"value": impl.value})
    )


def _open_with_reader(path: Path, layout: Layout) -> Any:
    from stereoviz.io.mcap_reader import Recording

    return Recording(path, overrides=dict(layout.topics) or None)


class ViewerApp:
    """``target``: a recording file or a directory of recordings (the picker lists ``*.mcap``
    inside it, two levels deep). ``pipeline_factory(layout)`` returns ``rec -> (processor,
    timeline)`` for a layout (None: raw data only); ``open_recording(path, layout)`` the reader."""

    def __init__(
        self,
        target: Path,
        *,
        layout: Layout | None = None,
        layouts_dir: Path | None = None,
        export_dir: Path,
        host: str = "127.0.0.1",
        port: int = 8080,
        open_recording: Callable[[Path, Layout], Any] | None = None,
        pipeline_factory: Callable[[Layout], PipelineFactory | None] | None = None,
    ) -> None:
        import viser

        self._t_launch = time.perf_counter()
        target = Path(target)
        if target.is_file():  # a file named on the command line: its folder is the picker's
            target = target.resolve()
        self.root = target if target.is_dir() else target.parent
        self.export_dir = Path(export_dir)
        self.layout = layout or Layout()
        self.layouts_dir = layouts_dir
        self.user_layouts_dir = self.export_dir / "layouts"
        self._open_recording = open_recording or _open_with_reader
        self._pipeline_factory = pipeline_factory or default_pipeline_factory
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._playing = False
        self._play_t = 0.0
        self._current = -1
        # What is on screen: (processed, costmap generation, worker running).
        self._shown: tuple[bool, int, bool] = (False, -1, False)
        # The thread moving widgets itself (see moving_widgets), None when none is.
        self._moving_thread: int | None = None
        self.params_dirty_at: float | None = None
        self.timeline_moved_at: float | None = None  # a tab's last slider move (perf_counter)
        self._last_progress = 0.0
        self._last_done: Any = None
        self._totals: tuple[tuple[int, int], Any] = ((-1, -1), (None, None))
        self._totals_due = 0.0  # perf_counter time before which totals are not redone
        self._plot_due = 0.0  # likewise for the plot
        self.source: RecordingSource | None = None
        self.recording_name = ""
        self.processing_available = False
        self.first_frame_s: float | None = None

        recordings = list_files(self.root, ".mcap")
        if target.is_file():
            initial = target.name
        elif recordings:
            initial = "default.mcap" if "default.mcap" in recordings else recordings[0]
        else:
            raise ConfigError(f"{self.root}: no .mcap recordings in this directory")
        if initial not in recordings:
            recordings.append(initial)

        # viser prints a banner of its own; the command prints one URL line instead.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, label="stereoviz", verbose=False)
        _disable_share_tunnel(self.server)
        self.server.gui.configure_theme(
            control_width=self.layout.panel.width,
            dark_mode=self.layout.panel.dark_mode,
            show_share_button=False,
            show_logo=False,
        )
        self.scene = SceneView(self.server, self.layout)
        self.scene.set_camera()
        self.layout_paths = self._list_layouts()
        current_layout = next(
            (k for k, p in self.layout_paths.items() if p.stem == self.layout.name),
            next(iter(self.layout_paths), self.layout.name),
        )
        self.panel = Panel(
            self.server.gui,
            self.layout,
            recordings,
            list(self.layout_paths),
            initial,
            current_layout,
        )
        wire_panel(self)
        try:
            self.open(initial)
        except BaseException:
            self._stop_server()
            raise
        self._thread = threading.Thread(target=self._run_clock, name="stereoviz-clock", daemon=True)
        self._thread.start()

    # -- public ----------------------------------------------------------------------------

    @property
    def host(self) -> str:
        return self.server.get_host()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = "localhost" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{host}:{self.port}/"

    @property
    def current_index(self) -> int:
        return self._current

    @property
    def playing(self) -> bool:
        return self._playing

    def open(self, name: str) -> None:
        """Open recording ``name`` (relative to the directory) and start processing it."""
        path = confined_path(self.root, name)
        with self._lock:
            self.pause()
            old, self.source = self.source, None
            if old is not None:
                old.close()
            source = RecordingSource(
                path,
                lambda p: self._open_recording(p, self.layout),
                inflation=inflation_params(self.layout.costmap),
            )
            source.set_class_colors(self.layout.colors.classes)
            self.source = source
            self.recording_name = name
            self._current = -1
            n = source.n_frames
            step = float(np.median(np.diff(source.stamps))) / 1e9 if n > 1 else 0.1
            with self.moving_widgets():
                self.panel.set_timeline(source.duration_s, step)
                self.panel.recording.value = name
            self.panel.recording_info.content = format_recording_info(name, source)
            self.scene.set_ground_truth(source.ground_truth)
            if n:
                self.show(0)
            self._start_processing()

    def show(self, index: int) -> None:
        """Draw step ``index`` (scene and panel) as one atomic update. The timeline follows:
        when ``index`` is not the slider's frame, the slider and the playback clock move to
        it, so the slider, its number box and the time label never disagree."""
        with self._lock:
            src = self.source
            if src is None or src.n_frames == 0:
                return
            index = min(max(int(index), 0), src.n_frames - 1)
            follow = src.index_at(self._play_t) != index
            generation = src.costmap_generation
            view = src.view(index)
            layout = self.layout
            totals, gt_summary = self._recording_totals(src)
            with self.server.atomic():
                self.scene.update(
                    view,
                    history=src.history(index, layout.lidar.history_s)
                    if layout.layers.lidar_history
                    else None,
                    path=src.path_until(index),
                    lidar_blind=cmp.lidar_blind_flags(view),
                    lidar_only=cmp.lidar_only_centres(view),
                )
                self._update_images(view)
                self.panel.time_status.content = format_time_status(
                    src.time_of(index),
                    src.duration_s,
                    index,
                    src.n_frames,
                    "processed"
                    if view.processed
                    else "processing"
                    if src.progress.running
                    else "raw",
                )
                if follow:  # in the same update as the frame it names
                    self._play_t = src.time_of(index)
                    self._set_slider(self._play_t)
                self.panel.detections.content = detections_markdown(
                    view.estimates, view.unestimated
                )
                self.panel.comparison.content = comparison_html(
                    cmp.frame_counts(view),
                    totals,
                    cmp.object_rows(view),
                    cmp.ground_truth_rows(view),
                    gt_summary,
                    highlight=layout.colors.lidar_invisible,
                )
            self._current = index
            self._shown = (view.processed, generation, src.progress.running)
            src.prefetch(index + 1)
            if self.first_frame_s is None:
                self.first_frame_s = time.perf_counter() - self._t_launch

    def seek_time(self, t_s: float) -> None:
        """Show the frame at ``t_s`` seconds into the recording (and put the slider there)."""
        with self._lock:
            if self.source is None:
                return
            self._play_t = max(0.0, min(float(t_s), self.source.duration_s))
            index = self.source.index_at(self._play_t)
            if index != self._current:
                self.show(index)
            self._set_slider(self._play_t)

    def step(self, delta: int) -> None:
        """Move ``delta`` frames (±1 from the buttons) and put the slider there."""
        with self._lock:
            if self.source is None or self.source.n_frames == 0:
                return
            self.pause()
            index = min(max(self._current + delta, 0), self.source.n_frames - 1)
            self._play_t = self.source.time_of(index)
            self.show(index)
            self._set_slider(self._play_t)

    def play(self) -> None:
        with self._lock:
            if self.source is None:
                return
            if self._play_t >= self.source.duration_s:
                self._play_t = 0.0
            self._playing = True
            self.panel.set_playing(True)

    def pause(self) -> None:
        with self._lock:
            self._playing = False
            self.panel.set_playing(False)

    def apply_layout(self, layout: Layout) -> None:
        """Switch every layer, colour, parameter and the camera to ``layout``."""
        with self._lock:
            old = self.layout
            self.layout = layout
            self.scene.apply_layout(layout)
            self.scene.set_camera(list(self.server.get_clients().values()))
            if self.source is not None:
                self.source.set_class_colors(layout.colors.classes)
            with self.moving_widgets():
                self.panel.set_layout_widgets(layout)
            if old.topics != layout.topics and self.recording_name:
                self.open(self.recording_name)
                return
            self._apply_costmap_change(old.costmap, layout.costmap)
            self.redraw()

    def set_costmap_params(self, costmap: CostmapConfig) -> None:
        """Apply new inflation / obstacle-height parameters to the open recording, live."""
        with self._lock:
            old = self.layout.costmap
            self.layout = replace(self.layout, costmap=costmap)
            self._apply_costmap_change(old, costmap)
            self.redraw()

    def save_layout(self, name: str, camera: Any = None) -> Path:
        """Save the current state as ``<export dir>/layouts/<name>.json`` (name sanitised);
        ``camera``: a viser ``CameraHandle`` whose pose the layout keeps (the saving tab's)."""
        with self._lock:
            safe = sanitize_filename(name, default="layout")
            if camera is not None:
                self.layout = replace(self.layout, camera=camera_config(camera))
            path = save_layout(
                replace(self.layout, name=safe), self.user_layouts_dir / f"{safe}.json"
            )
            self.layout_paths = self._list_layouts()
            self.panel.layout_choice.options = list(self.layout_paths)
            return path

    def export_costmap(self) -> tuple[str, bytes, Path]:
        """Zip of the current layer (map_server PGM + YAML, PNG, NPY, JSON), also written to
        the export directory. Returns (file name, zip bytes, written zip path)."""
        with self._lock:
            src = self.source
            if src is None or self._current < 0:
                raise ConfigError("export: no recording open")
            view = src.view(self._current)
            layer = self.layout.costmap.layer
            if not view.processed or layer not in view.costmaps or view.grid is None:
                raise ConfigError(
                    f"export: the {layer} costmap of frame {self._current + 1} is not processed yet"
                )
            base = sanitize_filename(
                f"{Path(self.recording_name).stem}_{layer}_t{src.time_of(self._current):07.3f}s"
            )
            data, _ = costmap_snapshot(
                self.export_dir,
                view.costmaps[layer],
                view.grid,
                base=base,
                layer=layer,
                stamp_ns=view.stamp_ns,
                recording=self.recording_name,
                params=self.layout.costmap,
            )
        path = write_export(self.export_dir, f"{base}.zip", data)
        return f"{base}.zip", data, path

    def export_html(self) -> tuple[str, bytes, Path]:
        """Self-contained HTML of the current 3-D scene (opens offline: viser's client and the
        scene are embedded), also written to the export directory. Returns (name, bytes, path)."""
        with self._lock:
            src = self.source
            t = src.time_of(self._current) if src is not None and self._current >= 0 else 0.0
            base = sanitize_filename(f"{Path(self.recording_name).stem}_scene_t{t:07.3f}s")
            text = self.server.scene.as_html(dark_mode=self.layout.panel.dark_mode)
        data = text.encode("utf-8")
        path = write_export(self.export_dir, f"{base}.html", data)
        return f"{base}.html", data, path

    def stop(self) -> None:
        """Stop the clock, the worker and the server."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        with self._lock:
            if self.source is not None:
                self.source.close()
                self.source = None
        self._stop_server()

    def _stop_server(self) -> None:
        with contextlib.redirect_stdout(io.StringIO()):  # viser says "Server stopped"
            self.server.stop()

    def __enter__(self) -> ViewerApp:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- helpers for the controls -------------------------------------------------------------

    @property
    def programmatic(self) -> bool:
        """True on the thread that is moving widgets itself (inside :meth:`moving_widgets`).
        viser calls a widget's callbacks synchronously on the thread that assigns its value,
        and a browser's changes on its thread pool: only the former are to be ignored. A
        flag shared by all threads would also drop a tab's slider move that lands while
        another thread moves the slider, leaving the slider on the tab's time and the frame
        on the other (the slider/label disagreement)."""
        return self._moving_thread == threading.get_ident()

    @contextlib.contextmanager
    def moving_widgets(self):  # noqa: ANN201 - a context manager
        """While the server sets widget values itself, their callbacks must not act."""
        with self._lock:  # one mover at a time; the lock is re-entrant
            prev, self._moving_thread = self._moving_thread, threading.get_ident()
            try:
                yield
            finally:
                self._moving_thread = prev

    def redraw(self) -> None:
        if self._current >= 0:
            self.show(self._current)

    def update_plot(self) -> None:
        src = self.source
        if src is None:
            return
        key = self.panel.plot_key()
        x, ys = cmp.plot_series(key, src.perceptions(), src.stamps)
        self.panel.set_plot(key, x, ys)

    # -- internals ---------------------------------------------------------------------------

    def _list_layouts(self) -> dict[str, Path]:
        """Picker label → layout file: shipped layouts, then the ones saved from the panel."""
        out: dict[str, Path] = {}
        if self.layouts_dir is not None:
            for n in list_files(self.layouts_dir, ".json", max_depth=1):
                out[Path(n).stem] = confined_path(self.layouts_dir, n)
        for n in list_files(self.user_layouts_dir, ".json", max_depth=1):
            out[f"saved/{Path(n).stem}"] = confined_path(self.user_layouts_dir, n)
        return out

    def _start_processing(self) -> None:
        src = self.source
        if src is None:
            return
        pipeline = self._pipeline_factory(self.layout)
        self.processing_available = pipeline is not None
        src.start_processing(pipeline)
        self._update_progress(force=True)

    def _apply_costmap_change(self, old: CostmapConfig, new: CostmapConfig) -> None:
        src = self.source
        if src is None:
            return
        if (old.inflation_radius, old.cost_scaling_factor) != (
            new.inflation_radius,
            new.cost_scaling_factor,
        ):
            src.set_inflation(inflation_params(new))
        if (old.min_obstacle_height, old.max_obstacle_height) != (
            new.min_obstacle_height,
            new.max_obstacle_height,
        ):
            src.set_obstacle_params(lambda params: with_height_band(params, new))

    def _recording_totals(self, src: RecordingSource) -> tuple[Any, Any]:
        key = (src.progress.generation, src.progress.done)
        old = self._totals[0]
        if key != old and (
            key[0] != old[0] or not src.progress.running or time.perf_counter() >= self._totals_due
        ):
            t0 = time.perf_counter()
            pers = src.perceptions()
            self._totals = (key, (cmp.recording_counts(pers), cmp.ground_truth_summary(pers)))
            self._totals_due = _next_due(t0)
        return self._totals[1]

    def _update_images(self, view: Any) -> None:
        colors = self.layout.colors.classes
        left, right = view.left_panel, view.right_panel
        if left is None and view.left_image is not None:
            left = annotate(
                view.left_image.data, view.left_detections, view.estimates, "left", colors
            )
        if right is None and view.right_image is not None:
            right = annotate(
                view.right_image.data, view.right_detections, view.estimates, "right", colors
            )
        self.panel.set_images(left, right)

    def _set_slider(self, t_s: float) -> None:
        with self.moving_widgets():
            self.panel.time.value = round(t_s, 3)

    def _update_progress(self, force: bool = False) -> None:
        src = self.source
        if src is None:
            return
        p = src.progress
        key = (p.generation, p.done, p.running, p.error)
        if not force and key == self._last_done:
            return
        self._last_done = key
        frac = 100.0 * p.fraction if self.processing_available and not p.error else 0.0
        self.panel.progress.value = float(min(max(frac, 0.0), 100.0))
        self.panel.progress.animated = bool(p.running)
        self.panel.progress_text.content = format_progress(
            p.done, p.total, p.seconds, p.error, self.processing_available
        )
        if force or not p.running or time.perf_counter() >= self._plot_due:
            t0 = time.perf_counter()
            self.update_plot()
            self._plot_due = _next_due(t0)

    def _run_clock(self) -> None:
        last = time.perf_counter()
        while not self._stop.wait(TICK_S):
            now = time.perf_counter()
            dt, last = now - last, now
            try:
                with self._lock:
                    self._tick(now, dt)
            except StereovizError as exc:
                warnings.warn(str(exc), stacklevel=1)
                self.pause()
            except Exception:  # noqa: BLE001 - the clock must outlive a bad frame
                self.pause()
                traceback.print_exc()
                time.sleep(1.0)

    def _tick(self, now: float, dt: float) -> None:
        src = self.source
        if src is None or src.n_frames == 0:
            return
        if self._playing:
            self._play_t += dt * speed_of(self.layout)
            if self._play_t >= src.duration_s:
                self._play_t = src.duration_s
                self.pause()
            index = src.index_at(self._play_t)
            if index != self._current:
                self.show(index)
                self._set_slider(self._play_t)
        if self._current >= 0:
            processed, generation, running = self._shown
            if (
                (not processed and src.perception(self._current) is not None)
                or (processed and generation != src.costmap_generation)
                or (not processed and running and not src.progress.running)
            ):
                self.show(self._current)  # results, new costmaps or a stopped worker
        if self.timeline_moved_at is not None and now - self.timeline_moved_at > TIMELINE_RESYNC_S:
            self.timeline_moved_at = None
            resend_value(self.panel.time)
        if self.params_dirty_at is not None and now - self.params_dirty_at > PARAMS_SETTLE_S:
            self.params_dirty_at = None
            from stereoviz.ui.controls import apply_param_widgets

            apply_param_widgets(self)
        if now - self._last_progress > PROGRESS_EVERY_S:
            self._last_progress = now
            self._update_progress()


def _next_due(started: float) -> float:
    """When a pass that started at ``started`` (perf_counter) and ends now may run again, to
    take at most :data:`SUMMARY_DUTY` of the time: a long recording's passes space out, so
    stepping and seeking while it processes do not wait behind them."""
    now = time.perf_counter()
    return now + (now - started) * (1.0 / SUMMARY_DUTY - 1.0)


def camera_config(camera: Any) -> CameraConfig:
    """A layout's camera section from a viser camera (position, look-at, vertical fov)."""
    import math

    def vec(v: Any) -> tuple[float, float, float]:
        a = [round(float(x), 3) for x in np.asarray(v).reshape(3)]
        return (a[0], a[1], a[2])

    fov = min(max(math.degrees(float(camera.fov)), 10.0), 120.0)
    return CameraConfig(
        position=vec(camera.position), look_at=vec(camera.look_at), fov_deg=round(fov, 1)
    )


def speed_of(layout: Layout) -> float:
    return layout.panel.playback_speed
