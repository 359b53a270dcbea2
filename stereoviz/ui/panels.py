"""The control panel (viser GUI): widgets created once, and the text/plots they show.

:class:`Panel` only builds widgets and formats what they display; :mod:`stereoviz.ui.app`
wires their events to the session. GUI state is server-wide, so every browser tab sees the
same timeline, layers and parameters (a shared session, like one RViz window on a big screen);
downloads go to the tab that asked.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from stereoviz.ui.images import placeholder
from stereoviz.ui.layout import COSTMAP_LAYERS, LIDAR_COLOR_MODES, PLAYBACK_SPEEDS, PLOTS, Layout

STEP_BACK, PLAY, PAUSE, STEP_FWD = "−1 frame", "Play", "Pause", "+1 frame"
TRANSPORT_PAUSED: tuple[str, ...] = (STEP_BACK, PLAY, STEP_FWD)
TRANSPORT_PLAYING: tuple[str, ...] = (STEP_BACK, PAUSE, STEP_FWD)
SPEED_LABELS: tuple[str, ...] = tuple(f"{s:g}×" for s in PLAYBACK_SPEEDS)
PLOT_LABELS: dict[str, str] = {
    "counts": "Obstacle counts per source",
    "depth_error": "Depth error vs ground truth",
}
LAYER_LABELS: dict[str, str] = {
    "lidar": "LiDAR scan",
    "lidar_history": "LiDAR history",
    "cylinders": "Stereo cylinders",
    "obstacle_points": "Stereo point clouds",
    "labels": "Labels",
    "costmap": "Costmap",
    "robot": "Robot",
    "path": "Path",
    "frustum": "Camera frustum",
    "ground_truth": "Ground truth",
    "grid": "Floor grid",
}


def speed_from_label(label: str) -> float:
    """``"0.25×"`` → 0.25 (only the offered speeds are accepted; others give 1.0)."""
    for s, lab in zip(PLAYBACK_SPEEDS, SPEED_LABELS, strict=True):
        if lab == label:
            return s
    return 1.0


def format_time_status(t_s: float, duration_s: float, index: int, n: int, state: str) -> str:
    """The timeline's status line: current time, frame number and ``state`` (``processed``,
    ``processing`` while the worker has not reached the frame, ``raw`` without processing)."""
    state = {"processing": "raw (processing…)", "raw": "raw data"}.get(state, state)
    return (
        f"**t = {t_s:.3f} s** / {duration_s:.2f} s &nbsp;·&nbsp; frame {index + 1} / {n}"
        f" &nbsp;·&nbsp; {state}"
    )


def format_progress(
    done: int, total: int, seconds: float, error: str | None, available: bool
) -> str:
    if not available:
        return "Processing unavailable: raw data only."
    if error:
        return f"Processing stopped: {html.escape(error)}"
    if total and done >= total:
        return f"Processed {done} / {total} frames in {seconds:.1f} s."
    rate = done / seconds if seconds > 0 else 0.0
    return f"Processing {done} / {total} frames ({rate:.1f} frames/s)…"


def format_recording_info(name: str, source: Any) -> str:
    gt = len(getattr(source, "ground_truth", []) or [])
    lines = [
        f"**{html.escape(name)}**",
        f"{source.n_frames} frames · {source.duration_s:.1f} s"
        + (f" · {gt} ground-truth objects" if gt else ""),
    ]
    return "  \n".join(lines)


def _cell(v: Any) -> str:
    return html.escape(str(v))


def _m(v: Any, signed: bool = False) -> str:
    if isinstance(v, (int, float)) and math.isfinite(v):
        return f"{v:+.2f}" if signed else f"{v:.2f}"
    return "–"


_TABLE = '<table style="width:100%;font-size:0.8em;border-collapse:collapse;margin-top:4px">'
_SOURCE_LABEL = {"both": "both", "stereo_only": "stereo only", "lidar_only": "LiDAR only"}


def comparison_html(
    frame_counts: Mapping[str, int] | None,
    total_counts: Mapping[str, int] | None,
    rows: Sequence[Mapping[str, Any]],
    gt_rows: Sequence[Mapping[str, Any]] = (),
    gt_summary: Mapping[str, Any] | None = None,
    highlight: str = "#d81b60",
) -> str:
    """The comparison panel: obstacles seen by both / stereo only / LiDAR only for this frame
    and the whole recording; the frame's obstacles (LiDAR-invisible ones highlighted); with
    ground truth, each true object in view with hits and errors, and the recording's hit/miss
    counts and mean errors."""
    hl = f" style='color:{highlight};font-weight:600'"

    def count(m: Mapping[str, int] | None, k: str) -> str:
        return "–" if m is None else str(int(m.get(k, 0)))

    parts = [
        _TABLE,
        "<tr><th style='text-align:left'>Seen by</th><th>This frame</th><th>All frames</th></tr>",
    ]
    for k in ("both", "stereo_only", "lidar_only"):
        style = hl if k == "stereo_only" else ""
        label = _SOURCE_LABEL[k] + (" (LiDAR-invisible)" if k == "stereo_only" else "")
        parts.append(
            f"<tr{style}><td>{label}</td><td style='text-align:center'>{count(frame_counts, k)}"
            f"</td><td style='text-align:center'>{count(total_counts, k)}</td></tr>"
        )
    parts.append("</table>")
    if rows:
        parts.append(
            _TABLE + "<tr><th style='text-align:left'>Obstacle</th><th>Seen by</th>"
            "<th>x, y (m)</th></tr>"
        )
        for r in rows:
            style = hl if r["source"] == "stereo_only" else ""
            xy = r["xy"]
            parts.append(
                f"<tr{style}><td>{_cell(r['label'])}</td><td>{_SOURCE_LABEL[r['source']]}</td>"
                f"<td style='text-align:center'>{xy[0]:.2f}, {xy[1]:.2f}</td></tr>"
            )
        parts.append("</table>")
    if gt_rows:
        parts.append(
            _TABLE + "<tr><th style='text-align:left'>True object</th><th>Stereo</th>"
            "<th>LiDAR</th><th>depth err</th><th>pos err</th></tr>"
        )
        for r in gt_rows:
            style = hl if not r["lidar_visible"] else ""
            name = r["label"] + ("" if r["lidar_visible"] else " ⚠")
            parts.append(
                f"<tr{style}><td>{_cell(name)}</td>"
                f"<td style='text-align:center'>{'hit' if r['stereo_hit'] else 'miss'}</td>"
                f"<td style='text-align:center'>{'hit' if r['lidar_hit'] else 'miss'}</td>"
                f"<td style='text-align:center'>{_m(r['depth_error_m'], True)}</td>"
                f"<td style='text-align:center'>{_m(r['position_error_m'])}</td></tr>"
            )
        parts.append("</table>")
    if gt_summary:
        g = gt_summary
        parts.append(
            "<div style='font-size:0.8em;margin-top:6px'>Ground truth over the recording: "
            f"stereo hit {g['hits']} of {g['in_view']} objects in view ({g['misses']} missed), "
            f"LiDAR hit {g['lidar_hits']}; LiDAR-invisible caught by stereo "
            f"{g['lidar_invisible_hits']} of {g['lidar_invisible']}; mean |depth error| "
            f"{_m(g['mean_depth_error_m'])} m, position error {_m(g['mean_position_error_m'])} m"
            "</div>"
        )
    return "".join(parts)


def detections_markdown(
    estimates: Sequence[Any], unestimated: Sequence[tuple[Any, str]] = ()
) -> str:
    """One line per stereo estimate: class, confidence, depth, size; then one per left detection
    without an estimate (``unestimated``: (detection, reason) pairs) saying why."""
    if not estimates:
        lines = ["_No stereo estimates in this frame._"]
    else:
        lines = ["| class | conf | depth | w × h |", "|---|---|---|---|"]
        for e in estimates:
            lines.append(
                f"| {e.class_name} | {e.score:.2f} | {e.depth_m:.2f} m | "
                f"{e.width_m:.2f} × {e.height_m:.2f} m |"
            )
    if unestimated:
        lines += ["", "Not estimated:", ""]
        lines += [f"- {d.class_name} {d.score:.2f}: {why}" for d, why in unestimated]
    return "\n".join(lines)


class Panel:
    """Every widget of the control panel. ``recordings``/``layouts``: names offered by the
    pickers (never paths: the server resolves them inside their directories)."""

    def __init__(
        self,
        gui: Any,
        layout: Layout,
        recordings: Sequence[str],
        layouts: Sequence[str],
        current_recording: str,
        current_layout: str,
    ) -> None:
        self.gui = gui
        expanded = set(layout.panel.expanded)
        lay = layout.layers

        def folder(key: str, label: str) -> Any:
            return gui.add_folder(label, expand_by_default=key in expanded)

        with folder("recording", "Recording"):
            self.recording = gui.add_dropdown(
                "Recording", list(recordings) or ["(none)"], initial_value=current_recording
            )
            self.recording_info = gui.add_markdown("")
            self.progress = gui.add_progress_bar(0.0, animated=True)
            self.progress_text = gui.add_markdown("")
            self.layout_choice = gui.add_dropdown(
                "Layout", list(layouts) or [current_layout], initial_value=current_layout
            )
            self.layout_name = gui.add_text("Save as", initial_value=layout.name + "-copy")
            self.save_layout = gui.add_button("Save layout", icon="device-floppy")
            self.layout_status = gui.add_markdown("")

        with folder("timeline", "Timeline"):
            self.time = gui.add_slider("Time (s)", 0.0, 1.0, 0.01, 0.0)
            self.transport = gui.add_button_group("Play", TRANSPORT_PAUSED)
            self.speed = gui.add_dropdown(
                "Speed",
                SPEED_LABELS,
                initial_value=SPEED_LABELS[PLAYBACK_SPEEDS.index(layout.panel.playback_speed)],
            )
            self.time_status = gui.add_markdown("")

        with folder("images", "Images"):
            blank = placeholder("no image")
            self.left_image = gui.add_image(blank, label="Left", jpeg_quality=80)
            self.right_image = gui.add_image(blank, label="Right", jpeg_quality=80)
            self.detections = gui.add_markdown("")

        with folder("comparison", "Comparison: LiDAR vs stereo"):
            self.comparison = gui.add_html(comparison_html(None, None, []))

        with folder("plot", "Plot"):
            self.plot_choice = gui.add_dropdown(
                "Plot",
                [PLOT_LABELS[p] for p in PLOTS],
                initial_value=PLOT_LABELS[layout.panel.plot],
            )
            self.plots = {
                key: gui.add_uplot(
                    *empty_plot(key),
                    title=PLOT_LABELS[key],
                    scales={"x": {"time": False}},
                    aspect=1.6,
                    visible=key == layout.panel.plot,
                )
                for key in PLOTS
            }

        with folder("layers", "Layers"):
            self.layers = {
                key: gui.add_checkbox(label, getattr(lay, key))
                for key, label in LAYER_LABELS.items()
            }
            self.lidar_color = gui.add_dropdown(
                "LiDAR colour", LIDAR_COLOR_MODES, initial_value=layout.lidar.color_by
            )
            self.history_s = gui.add_slider("History (s)", 0.0, 20.0, 0.5, layout.lidar.history_s)
            self.costmap_layer = gui.add_dropdown(
                "Costmap layer", COSTMAP_LAYERS, initial_value=layout.costmap.layer
            )
            self.costmap_opacity = gui.add_slider(
                "Costmap opacity", 0.0, 1.0, 0.05, layout.costmap.opacity
            )

        with folder("costmap", "Costmap parameters"):
            c = layout.costmap
            self.inflation_radius = gui.add_slider(
                "Inflation radius (m)", 0.0, 3.0, 0.05, c.inflation_radius
            )
            self.cost_scaling = gui.add_slider(
                "Cost scaling factor", 0.0, 30.0, 0.5, c.cost_scaling_factor
            )
            self.min_height = gui.add_slider(
                "Min obstacle height (m)", -0.5, 2.0, 0.05, c.min_obstacle_height
            )
            self.max_height = gui.add_slider(
                "Max obstacle height (m)", 0.1, 5.0, 0.05, c.max_obstacle_height
            )
            self.params_status = gui.add_markdown("")

        with folder("export", "Export"):
            self.export_costmap = gui.add_button("Export costmap snapshot", icon="download")
            self.export_html = gui.add_button("Export scene as HTML", icon="file-export")
            self.export_status = gui.add_markdown("")

    # -- updates --------------------------------------------------------------------------

    def set_timeline(self, duration_s: float, step_s: float) -> None:
        """Slider range for a recording: 0 … duration, one frame interval per step."""
        step = max(round(step_s, 3), 0.001)
        top = max(duration_s, step)
        self.time.max = top
        self.time.step = min(step, top)
        self.time.value = 0.0

    def set_playing(self, playing: bool) -> None:
        self.transport.options = TRANSPORT_PLAYING if playing else TRANSPORT_PAUSED

    def set_images(self, left: np.ndarray | None, right: np.ndarray | None) -> None:
        self.left_image.image = left if left is not None else placeholder("no left image")
        self.right_image.image = right if right is not None else placeholder("no right image")

    def set_layout_widgets(self, layout: Layout) -> None:
        """Move every widget to ``layout``'s values (when a layout is picked)."""
        for key, box in self.layers.items():
            box.value = getattr(layout.layers, key)
        self.lidar_color.value = layout.lidar.color_by
        self.history_s.value = layout.lidar.history_s
        self.costmap_layer.value = layout.costmap.layer
        self.costmap_opacity.value = layout.costmap.opacity
        self.inflation_radius.value = layout.costmap.inflation_radius
        self.cost_scaling.value = layout.costmap.cost_scaling_factor
        self.min_height.value = layout.costmap.min_obstacle_height
        self.max_height.value = layout.costmap.max_obstacle_height
        self.speed.value = SPEED_LABELS[PLAYBACK_SPEEDS.index(layout.panel.playback_speed)]
        self.plot_choice.value = PLOT_LABELS[layout.panel.plot]

    def plot_key(self) -> str:
        return next((k for k, v in PLOT_LABELS.items() if v == self.plot_choice.value), "counts")

    def set_plot(self, key: str, x: np.ndarray, ys: Sequence[np.ndarray]) -> None:
        """Show plot ``key`` with data x (s) and ys; the other plot is hidden."""
        data, _ = plot_payload(key, x, ys)
        for k, handle in self.plots.items():
            handle.visible = k == key
        self.plots[key].data = data


_PLOT_SERIES: dict[str, tuple[tuple[str, str], ...]] = {
    "counts": (("both", "#6a1b9a"), ("stereo only", "#d81b60"), ("LiDAR only", "#e8453c")),
    "depth_error": (("mean |depth error| (m)", "#1e88e5"),),
}


def plot_payload(key: str, x: np.ndarray, ys: Sequence[np.ndarray]) -> tuple[tuple, tuple]:
    """uPlot data and series for plot ``key``: x is time in s, one y per series."""
    names = _PLOT_SERIES[key]
    series = ({"label": "t (s)"},) + tuple({"label": n, "stroke": c, "width": 2} for n, c in names)
    if len(x) == 0:
        x = np.array([0.0])
        ys = [np.array([0.0]) for _ in names]
    data = (np.asarray(x, dtype=np.float64),) + tuple(np.asarray(y, dtype=np.float64) for y in ys)
    return data, series


def empty_plot(key: str) -> tuple[tuple, tuple]:
    return plot_payload(key, np.zeros(0), [])
