"""What the panel's widgets do: callbacks that turn browser input into session changes.

Every callback ignores changes the server makes itself (``app.programmatic``), runs under the
session lock, and turns a :class:`~stereoviz.errors.StereovizError` into a notification for the
tab that caused it. Values from the browser are never trusted as paths: pickers map the chosen
label back to a path the server listed itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from stereoviz.errors import ConfigError, StereovizError
from stereoviz.ui.layout import LayersConfig, load_layout
from stereoviz.ui.panels import PAUSE, PLAY, STEP_BACK, STEP_FWD, speed_from_label

if TYPE_CHECKING:
    from stereoviz.ui.app import ViewerApp


def notify(event: Any, body: str) -> None:
    """Show ``body`` to the tab behind ``event`` (a warning on the console without a tab)."""
    client = getattr(event, "client", None)
    if client is not None:
        client.add_notification("stereoviz", body, color="red", auto_close_seconds=8.0)
    else:
        import warnings

        warnings.warn(body, stacklevel=3)


def apply_param_widgets(app: ViewerApp) -> None:
    """Read the costmap-parameter sliders and apply them (called once they settle)."""
    p = app.panel
    lo, hi = float(p.min_height.value), float(p.max_height.value)
    if lo >= hi:
        p.params_status.content = (
            f"Min obstacle height ({lo:g} m) must be below max ({hi:g} m); not applied."
        )
        return
    costmap = replace(
        app.layout.costmap,
        inflation_radius=float(p.inflation_radius.value),
        cost_scaling_factor=float(p.cost_scaling.value),
        min_obstacle_height=lo,
        max_obstacle_height=hi,
    )
    if costmap != app.layout.costmap:
        app.set_costmap_params(costmap)
        p.params_status.content = (
            f"Applied: inflation {costmap.inflation_radius:g} m, scaling "
            f"{costmap.cost_scaling_factor:g}, heights {lo:g}…{hi:g} m."
        )


def wire_panel(app: ViewerApp) -> None:
    """Attach every widget's callback."""
    p = app.panel

    def guarded(fn: Callable[[Any], None]) -> Callable[[Any], None]:
        def run(event: Any) -> None:
            if app.programmatic:
                return
            try:
                with app._lock:
                    fn(event)
            except StereovizError as exc:
                notify(event, str(exc))

        return run

    def move_timeline(event: Any) -> None:
        if getattr(event, "client", None) is not None:  # a tab's move: resent once they pause
            app.timeline_moved_at = time.perf_counter()
        app.seek_time(float(p.time.value))

    p.time.on_update(guarded(move_timeline))

    def transport(event: Any) -> None:
        clicked = str(event.target.value)
        if clicked == STEP_BACK:
            app.step(-1)
        elif clicked == STEP_FWD:
            app.step(+1)
        elif clicked == PLAY:
            app.play()
        elif clicked == PAUSE:
            app.pause()

    p.transport.on_click(guarded(transport))

    def set_speed(_: Any) -> None:
        panel = replace(app.layout.panel, playback_speed=speed_from_label(str(p.speed.value)))
        app.layout = replace(app.layout, panel=panel)

    p.speed.on_update(guarded(set_speed))

    def pick_recording(_: Any) -> None:
        name = str(p.recording.value)
        if name not in p.recording.options:
            raise ConfigError(f"recording {name!r} is not offered")
        if name != app.recording_name:
            app.open(name)

    p.recording.on_update(guarded(pick_recording))

    def pick_layout(_: Any) -> None:
        path = app.layout_paths.get(str(p.layout_choice.value))
        if path is None:
            raise ConfigError(f"layout {p.layout_choice.value!r} is not offered")
        app.apply_layout(load_layout(path))
        p.layout_status.content = f"Layout **{path.stem}** applied."

    p.layout_choice.on_update(guarded(pick_layout))

    def do_save(event: Any) -> None:
        client = getattr(event, "client", None)
        camera = client.camera if client is not None else None
        path = app.save_layout(str(p.layout_name.value), camera)
        p.layout_status.content = f"Saved `{path.name}` in the export directory."

    p.save_layout.on_click(guarded(do_save))

    def set_layers(_: Any) -> None:
        layout = app.layout
        layers = LayersConfig(**{k: bool(b.value) for k, b in p.layers.items()})
        lidar = replace(
            layout.lidar, color_by=str(p.lidar_color.value), history_s=float(p.history_s.value)
        )
        costmap = replace(
            layout.costmap,
            layer=str(p.costmap_layer.value),
            opacity=float(p.costmap_opacity.value),
        )
        app.layout = replace(layout, layers=layers, lidar=lidar, costmap=costmap)
        app.scene.apply_layout(app.layout)
        app.redraw()

    for box in p.layers.values():
        box.on_update(guarded(set_layers))
    for w in (p.lidar_color, p.history_s, p.costmap_layer, p.costmap_opacity):
        w.on_update(guarded(set_layers))

    def params_changed(_: Any) -> None:
        # Sliders send a stream of values while dragged: apply once they settle.
        app.params_dirty_at = time.perf_counter()

    for w in (p.inflation_radius, p.cost_scaling, p.min_height, p.max_height):
        w.on_update(guarded(params_changed))

    p.plot_choice.on_update(guarded(lambda e: app.update_plot()))

    def do_export_costmap(event: Any) -> None:
        name, data, path = app.export_costmap()
        if event.client is not None:
            event.client.send_file_download(name, data, save_immediately=True)
        p.export_status.content = f"Costmap snapshot written: `{path.name}`"

    def do_export_html(event: Any) -> None:
        name, data, path = app.export_html()
        if event.client is not None:
            event.client.send_file_download(name, data, save_immediately=True)
        p.export_status.content = f"Scene written: `{path.name}` ({len(data) / 1e6:.1f} MB)"

    p.export_costmap.on_click(guarded(do_export_costmap))
    p.export_html.on_click(guarded(do_export_html))
