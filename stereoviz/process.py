"""Whole-recording jobs: ``stereoviz process`` (annotated MCAP out) and ``stereoviz export``.

Both stream the recording frame by frame (memory flat in its length) through
:class:`stereoviz.engine.FrameProcessor` and :class:`stereoviz.engine.CostmapTimeline`.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.engine import (
    MAX_GLOBAL_CELLS,
    CostmapTimeline,
    EngineParams,
    FrameProcessor,
    grid_for_path,
    resolve_fixed_frame,
    robot_path,
)
from stereoviz.errors import ConfigError, RecordingError, RecordingWarning
from stereoviz.pipeline.costmap import LAYER_NAMES, CostmapLayers, diff_to_costs, to_occupancy_grid
from stereoviz.pipeline.stereo import StereoRig
from stereoviz.pipeline.transforms import TransformError, invert_transform, transform_points

OUTPUT_LAYERS = ("lidar", "stereo", "fused")


@dataclass
class ProcessSummary:
    """What a run did: counts, timing per stage (ms, medians) and the files written."""

    frames: int = 0
    objects: int = 0
    seconds: float = 0.0
    stage_ms: dict[str, float] = field(default_factory=dict)
    outputs: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def pairs_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


class Progress:
    """A one-line progress bar on stderr: frames, frames/s and ETA."""

    def __init__(self, total: int, enabled: bool = True, label: str = "processing") -> None:
        self.total = max(total, 1)
        self.enabled = enabled and sys.stderr.isatty() or enabled == "always"
        self.label = label
        self.start = time.perf_counter()
        self._last = 0.0

    def update(self, done: int) -> None:
        now = time.perf_counter()
        if not self.enabled or (now - self._last < 0.2 and done < self.total):
            return
        self._last = now
        rate = done / max(now - self.start, 1e-9)
        eta = (self.total - done) / rate if rate > 0 else math.inf
        width = 28
        filled = int(width * min(done / self.total, 1.0))
        bar = "#" * filled + "-" * (width - filled)
        eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ? s"
        print(
            f"\r{self.label} [{bar}] {done}/{self.total} frames  {rate:5.1f} frames/s  ETA {eta_s}",
            end="",
            file=sys.stderr,
            flush=True,
        )

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


def build_processor(
    recording: Any,
    *,
    params: EngineParams | None = None,
    detector_model: str | Path | None = None,
    models_dir: str | Path | None = None,
    method: str = "xgboost",
    left_only: bool = False,
    detector: Any = None,
    history: bool = True,
    detector_mode: str = "auto",
    detector_imgsz: int | tuple[int, int] | None = None,
) -> tuple[FrameProcessor, CostmapTimeline]:
    """The processor and an empty costmap timeline for ``recording`` (a ``Recording``).

    The global costmap grid covers the robot's path (from TF) plus ``params.padding_m``.
    ``history=False``: a timeline that keeps only the current layers (single-pass jobs: memory
    flat in the recording's length). ``detector_mode``: how the shipped or ``detector_model``
    detector runs a pair (``Detector``'s ``mode``), ``detector_imgsz`` its input size (a
    dynamic-shape export's; default the export's); both ignored with ``detector``.
    """
    from stereoviz.models.detector import Detector
    from stereoviz.models.estimator import default_estimator

    params = params or EngineParams()
    tf = recording.tf_buffer()
    params = resolve_fixed_frame(tf, params)
    params = _floor_gate_for_clouds(recording, params)
    stamps = recording.frame_stamps()
    if not stamps:
        raise RecordingError(f"{recording.path}: no synchronised stereo pairs to process")
    info = recording.first_camera_info("left"), recording.first_camera_info("right")
    if info[0] is None or info[1] is None:
        tm = recording.topic_map
        raise RecordingError(
            f"{recording.path}: expected CameraInfo on {tm.left_info} and {tm.right_info}, "
            "found none"
        )
    rig = StereoRig.from_camera_info(*info)
    estimator = default_estimator(rig=rig, method=method, model_dir=models_dir)
    if detector is None:
        detector = Detector(
            detector_model,
            mode=detector_mode,  # type: ignore[arg-type]
            imgsz=detector_imgsz,
        )
    processor = FrameProcessor(
        detector=detector,
        estimator=estimator,
        tf=tf,
        params=params,
        ground_truth=recording.ground_truth(),
        left_only=left_only,
    )
    path = robot_path(tf, stamps[:: max(1, len(stamps) // 200)] + [stamps[-1]], params)
    grid = grid_for_path(path, params)
    if not params.rolling and grid.width * grid.height > MAX_GLOBAL_CELLS:
        # A path this long (or one wild TF sample) would need gigabytes of global grid.
        warnings.warn(
            f"{recording.path}: the robot's path spans {grid.width * params.resolution:.0f} x "
            f"{grid.height * params.resolution:.0f} m, a global costmap of {grid.width} x "
            f"{grid.height} cells (cap {MAX_GLOBAL_CELLS}); using a rolling window of "
            f"{params.rolling_size_m} m instead",
            RecordingWarning,
            stacklevel=2,
        )
        params = params.with_(rolling=True)
        grid = grid_for_path(path, params)
    timeline = CostmapTimeline(grid, params, history=history)
    return processor, timeline


def _floor_gate_for_clouds(recording: Any, params: EngineParams) -> EngineParams:
    """A 3-D LiDAR sees the floor: raise its layer's min_obstacle_height to
    ``params.cloud_floor_gate_m`` (said once) unless the user chose the gates."""
    gate = params.cloud_floor_gate_m
    tm = recording.topic_map
    if gate is None or tm.lidar_kind != "pointcloud" or params.lidar.min_obstacle_height >= gate:
        return params
    warnings.warn(
        f"{recording.path}: LiDAR {tm.lidar} is a 3-D PointCloud2; its returns below {gate:g} m "
        f"(the floor) are not obstacles (LiDAR min_obstacle_height {gate:g} m; give "
        "--min-obstacle-height to choose)",
        RecordingWarning,
        stacklevel=3,
    )
    return params.with_(lidar=replace(params.lidar, min_obstacle_height=gate))


def _parse_time(recording: Any, value: float | None) -> int | None:
    """Seconds from the recording's start (log time, as Foxglove's timeline shows it) → a
    header stamp in ns (None stays None).

    Header stamps may run on another clock than log times (simulation time in a bag recorded
    in wall time): the offset between the clocks is taken from the first stereo frame.
    """
    if value is None:
        return None
    if not 0 <= value <= recording.duration_s + 1e-9:  # NaN fails too
        raise ConfigError(
            f"time {value} s: expected 0 … {recording.duration_s:.3f} s (the recording's span)"
        )
    stamps = recording.frame_stamps()
    offset = 0
    if stamps and abs(stamps[0] - recording.start_ns) > 60 * 10**9:
        offset = stamps[0] - recording.start_ns
    return recording.start_ns + offset + int(round(value * 1e9))


def _layer_costs(layers: CostmapLayers, name: str) -> np.ndarray:
    """A layer as nav2 costs (``diff``: stereo-only cells lethal, the rest free)."""
    if name == "diff":
        return diff_to_costs(layers.diff)
    return layers.layer(name)


def _write_frame_outputs(
    writer: Any, frame: Any, per: Any, layers: CostmapLayers | None, names: Sequence[str]
) -> None:
    """One frame's derived topics; the costmap topics only when ``layers`` is given."""
    from stereoviz.io import ros_encode as enc
    from stereoviz.types import PointCloud

    stamp = frame.stamp_ns
    left_frame = frame.stereo.left_info.frame_id or frame.stereo.left.frame_id
    right_frame = frame.stereo.right_info.frame_id or frame.stereo.right.frame_id
    writer.write(
        "/stereo/left/detections",
        enc.DETECTION2D_ARRAY,
        enc.encode_detections(per.left_detections, stamp, left_frame),
        stamp,
    )
    writer.write(
        "/stereo/right/detections",
        enc.DETECTION2D_ARRAY,
        enc.encode_detections(per.right_detections, stamp, right_frame),
        stamp,
    )
    labels = [
        f"{e.class_name} {e.score:.2f} | {e.depth_m:.2f} m | {e.width_m * 100:.0f}x"
        f"{e.height_m * 100:.0f} cm"
        for e in per.estimates
    ]
    boxes = [e.left_box for e in per.estimates]
    raw_info = frame.raw_left_info
    if raw_info is not None:
        # Foxglove overlays the annotations on the recorded (raw) image: draw them there.
        from stereoviz.pipeline.rectify import unrectify_box

        P = np.asarray(frame.stereo.left_info.P, dtype=np.float64).reshape(3, 4)
        boxes = [unrectify_box(b, raw_info, P) for b in boxes]
    writer.write(
        "/stereo/left/annotations",
        enc.IMAGE_ANNOTATIONS,
        enc.encode_image_annotations(boxes, labels, None, stamp),
        stamp,
    )
    # The virtual sensor: cylinder surfaces published from the left camera's frame, so a
    # nav2 obstacle layer ray-traces from the camera as it does for a real depth sensor.
    if per.camera_pose is not None:
        pts = transform_points(invert_transform(per.camera_pose), per.obstacle_points)
        writer.write_value(
            "/stereo/obstacles/points",
            PointCloud(stamp, left_frame, pts.astype(np.float32)),
            stamp,
        )
    writer.write(
        "/stereo/obstacles/markers",
        enc.MARKER_ARRAY,
        enc.encode_marker_array_cylinders(per.cylinders, stamp, clear_previous=True),
        stamp,
    )
    if layers is not None:
        g = layers.grid
        for name in names:
            writer.write(
                f"/costmap/{name}",
                enc.OCCUPANCY_GRID,
                enc.encode_occupancy_grid(
                    to_occupancy_grid(_layer_costs(layers, name)),
                    g.resolution,
                    (g.origin_x, g.origin_y, 0.0),
                    stamp,
                    g.frame_id,
                ),
                stamp,
            )


def _copy_inputs(recording: Any, writer: Any, start_ns: int | None, end_ns: int | None) -> int:
    n = 0
    for raw in recording.raw_messages(start_ns=start_ns, end_ns=end_ns):
        schema_name, schema_encoding, schema_data, message_encoding = recording.channel_schema(
            raw.channel_id
        )
        writer.write_raw(
            raw.topic,
            schema_name,
            schema_encoding,
            schema_data,
            message_encoding,
            raw.data,
            raw.log_time_ns,
            raw.publish_time_ns,
        )
        n += 1
    return n


def process_recording(
    input_path: str | Path,
    output_path: str | Path,
    *,
    layers: Sequence[str] = OUTPUT_LAYERS,
    start_s: float | None = None,
    end_s: float | None = None,
    costmap_rate_hz: float = 1.0,
    copy_inputs: bool = True,
    params: EngineParams | None = None,
    detector_model: str | Path | None = None,
    models_dir: str | Path | None = None,
    method: str = "xgboost",
    left_only: bool = False,
    progress: bool = True,
    detector: Any = None,
    overrides: dict[str, str] | None = None,
    pipelined: bool = True,
    detector_mode: str = "auto",
    detector_imgsz: int | tuple[int, int] | None = None,
) -> ProcessSummary:
    """Run the pipeline over a recording and write an annotated MCAP (see the README).

    ``pipelined``: read + decode (with the detector's preprocessing) and detection run in two
    background threads, a frame or two ahead of the main thread's estimation, costmaps and
    writing (same output, in the same order; see :mod:`stereoviz.background`); False runs
    every stage in turn in this thread.
    """
    from stereoviz.background import background_map
    from stereoviz.io.mcap_reader import Recording
    from stereoviz.io.mcap_writer import RecordingWriter

    for name in layers:
        if name not in LAYER_NAMES:
            raise ConfigError(f"--layers: expected some of {', '.join(LAYER_NAMES)}, got {name!r}")
    inp, out = Path(input_path), Path(output_path)
    if inp.resolve() == out.resolve():
        raise ConfigError(f"{out}: the output must not be the input recording")
    if start_s is not None and end_s is not None and not end_s > start_s:
        raise ConfigError(f"--end {end_s} s: expected after --start {start_s} s")
    summary = ProcessSummary()
    t_start = time.perf_counter()
    with Recording(inp, overrides=overrides) as rec:
        start_ns, end_ns = _parse_time(rec, start_s), _parse_time(rec, end_s)
        processor, timeline = build_processor(
            rec,
            params=params,
            detector_model=detector_model,
            models_dir=models_dir,
            method=method,
            left_only=left_only,
            detector=detector,
            history=False,
            detector_mode=detector_mode,
            detector_imgsz=detector_imgsz,
        )
        stamps = [
            s
            for s in rec.frame_stamps()
            if (start_ns is None or s >= start_ns) and (end_ns is None or s < end_ns)
        ]
        bar = Progress(len(stamps), progress)
        stage: dict[str, list[float]] = {}
        period_ns = int(1e9 / costmap_rate_hz) if costmap_rate_hz > 0 else None
        layers_out = tuple(layers)
        with RecordingWriter(out, metadata={"stereoviz": "process", "input": inp.name}) as writer:
            if copy_inputs:
                _copy_inputs(rec, writer, start_ns, end_ns)
            frames = rec.frames(start_ns, end_ns)
            if pipelined:
                # The detector's preprocessing runs with the reading, so the network starts
                # on the next pair as soon as it is done with this one.
                read = background_map(lambda f: (f, processor.prepare(f)), frames, name="read")
                detected = background_map(
                    lambda fp: (fp[0], processor.detect(*fp)), read, name="detect"
                )
            else:
                detected = ((f, None) for f in frames)
            with contextlib.closing(detected):  # stops the threads on an error or ^C
                _process_frames(
                    detected,
                    processor,
                    timeline,
                    writer,
                    summary,
                    stage,
                    bar,
                    layers_out,
                    period_ns,
                )
            bar.close()
        summary.notes.extend(n for n in rec.damage if n not in summary.notes)
    summary.seconds = time.perf_counter() - t_start
    summary.stage_ms = {k: float(np.median(v)) for k, v in stage.items()}
    summary.outputs.append(str(out))
    return summary


def _process_frames(
    detected: Any,
    processor: FrameProcessor,
    timeline: CostmapTimeline,
    writer: Any,
    summary: ProcessSummary,
    stage: dict[str, list[float]],
    bar: Progress,
    layers_out: tuple[str, ...],
    period_ns: int | None,
) -> None:
    last_costmap: int | None = None
    for frame, detections in detected:
        t0 = time.perf_counter()
        per = processor.perceive(frame, detections)
        timeline.append(per)
        due = period_ns is not None and (
            last_costmap is None or frame.stamp_ns - last_costmap >= period_ns
        )
        t1 = time.perf_counter()
        layers = timeline.layers_now() if due else None
        t2 = time.perf_counter()
        _write_frame_outputs(writer, frame, per, layers, layers_out)
        if due:
            last_costmap = frame.stamp_ns
        t3 = time.perf_counter()
        for k, v in per.timings.items():
            stage.setdefault(k, []).append(v)
        # Timings of stages that ran in this thread (detection may have run ahead).
        here = sum(v for k, v in per.timings.items() if detections is None or k != "detect_ms")
        perceive_ms = (t1 - t0) * 1e3 - here
        stage.setdefault("costmap_ms", []).append(perceive_ms + (t2 - t1) * 1e3)
        stage.setdefault("write_ms", []).append((t3 - t2) * 1e3)
        summary.frames += 1
        summary.objects += len(per.estimates)
        for note in per.notes:
            if note not in summary.notes:
                summary.notes.append(note)
        bar.update(summary.frames)


def export_at(
    input_path: str | Path,
    at_s: float,
    out_dir: str | Path,
    *,
    layer_names: Sequence[str] = ("fused",),
    params: EngineParams | None = None,
    detector_model: str | Path | None = None,
    models_dir: str | Path | None = None,
    method: str = "xgboost",
    progress: bool = True,
    detector: Any = None,
    on_progress: Callable[[int], None] | None = None,
    overrides: dict[str, str] | None = None,
    detector_mode: str = "auto",
    detector_imgsz: int | tuple[int, int] | None = None,
) -> list[Any]:
    """The costmap the robot had at ``at_s`` seconds into the recording, exported (PGM/YAML,
    PNG, NPY, JSON per layer) under ``out_dir``. Returns the ``SnapshotFiles`` per layer."""
    from stereoviz.io.export import export_snapshot
    from stereoviz.io.mcap_reader import Recording

    for name in layer_names:
        if name not in LAYER_NAMES:
            raise ConfigError(f"--layer: expected one of {', '.join(LAYER_NAMES)}, got {name!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: expected a folder for the exported files, found a file")
    with Recording(input_path, overrides=overrides) as rec:
        at_ns = _parse_time(rec, at_s)
        processor, timeline = build_processor(
            rec,
            params=params,
            detector_model=detector_model,
            models_dir=models_dir,
            method=method,
            detector=detector,
            history=False,
            detector_mode=detector_mode,
            detector_imgsz=detector_imgsz,
        )
        stamps = [s for s in rec.frame_stamps() if s <= at_ns]  # type: ignore[operator]
        if not stamps:
            raise ConfigError(
                f"--at {at_s}: no stereo frame at or before it (first at "
                f"{(rec.frame_stamps()[0] - rec.start_ns) / 1e9:.3f} s)"
            )
        bar = Progress(len(stamps), progress, label="replaying")
        n = 0
        stamp = stamps[-1]
        for frame in rec.frames(None, stamps[-1] + 1):
            timeline.append(processor.perceive(frame))
            n += 1
            bar.update(n)
            if on_progress:
                on_progress(n)
        bar.close()
        layers = timeline.layers_now()
        try:  # only now: a run that fails earlier leaves no empty folder behind
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"{out}: cannot create the export folder ({exc.strerror})") from None
        files = []
        for name in layer_names:
            files.append(
                export_snapshot(
                    out,
                    name,
                    _layer_costs(layers, name),
                    layers.grid,
                    _params_dict(timeline.params, rec.path, at_s),
                    stamp,
                )
            )
        return files


def _params_dict(params: EngineParams, source: Path, at_s: float) -> dict[str, Any]:
    from dataclasses import asdict

    d = asdict(params)
    d["recording"] = source.name
    d["at_s"] = at_s
    return d


__all__ = [
    "OUTPUT_LAYERS",
    "ProcessSummary",
    "TransformError",
    "build_processor",
    "export_at",
    "process_recording",
]
