"""One opened recording for the viewer: raw frames on demand, results filled in behind.

:class:`RecordingSource` answers "what does step *i* show?" at once from the raw recording
(LiDAR, poses, images) and, once the background :class:`ProcessingWorker` has reached frame *i*,
with the engine's perception (detections, estimates, cylinders, comparison) and costmaps.

Each frame is perceived once (the detector is the expensive part) and the perception is kept.
Costmaps are state that builds up over time (mark and clear), so the costmap at step *i* is what
the robot had at that instant: the worker folds perceptions into the engine's
:class:`~stereoviz.engine.CostmapTimeline` in frame order and keeps every step's un-inflated
obstacle layers as a compressed snapshot (:class:`CostmapSnapshots`, ~2 kB a step), and its
inflated layers in a bounded cache, so scrubbing back is a lookup or one inflation, never a
replay. Changing the inflation only re-inflates (per step, on demand); changing the obstacle
height band re-folds the kept perceptions into a new timeline, without detecting again.

Memory on long recordings: what is kept for every step is small — the perception without its
sampled cylinder surfaces (regenerated from the cylinders when a step is shown, when the
processor says how it samples them: ``processor.params.cylinder_spacing``) and the obstacle
snapshot, ~12 kB a step with a 720-ray scan. Everything bigger (decoded frames, annotated
images, inflated layers, LiDAR points of visited steps) is an LRU cache bounded by count. The
viewer's pipeline uses a timeline without history (``history=False``): the snapshots here are
the history.

Threads: the worker owns its own reader; raw random access goes through a second reader behind
a lock; the timeline and every cache are guarded by one lock. Nothing here imports viser.
"""

from __future__ import annotations

import threading
import time
import traceback
import zlib
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.ui.frame import FIXED_FRAME, ViewFrame, base_frame_of, from_raw, with_result

PipelineFactory = Callable[[Any], tuple[Any, Any]]
"""Builds ``(processor, timeline)`` for an opened recording (called in the worker thread):
``processor.perceive(frame) -> Perception``, ``timeline`` a ``CostmapTimeline``."""


class CostmapSnapshots:
    """Per-step costmap layers, zlib-compressed: ``put(i, {"fused": (H, W) uint8, ...}, grid)``.

    Typical costmaps are mostly free space, so a snapshot is 10-50x smaller than the raw layers.
    ``max_items``: keep at most this many steps, the least recently used dropped first (None:
    all). ``raw_bytes`` / ``stored_bytes``: uncompressed / compressed size of what is held.
    """

    def __init__(self, max_items: int | None = None) -> None:
        self._data: OrderedDict[int, tuple[dict[str, tuple[tuple[int, int], bytes]], Any]] = (
            OrderedDict()
        )
        self._lock = threading.Lock()
        self.max_items = max_items
        self.raw_bytes = 0
        self.stored_bytes = 0

    @staticmethod
    def _sizes(packed: Mapping[str, tuple[tuple[int, int], bytes]]) -> tuple[int, int]:
        raw = sum(shape[0] * shape[1] for shape, _ in packed.values())
        return raw, sum(len(blob) for _, blob in packed.values())

    def put(self, index: int, layers: Mapping[str, np.ndarray], grid: Any = None) -> None:
        packed = {}
        for name, costs in layers.items():
            g = np.ascontiguousarray(costs, dtype=np.uint8)
            packed[name] = ((int(g.shape[0]), int(g.shape[1])), zlib.compress(g.tobytes(), 1))
        raw, stored = self._sizes(packed)
        with self._lock:
            old = self._data.pop(index, None)
            if old is not None:
                r, b = self._sizes(old[0])
                self.raw_bytes, self.stored_bytes = self.raw_bytes - r, self.stored_bytes - b
            self._data[index] = (packed, grid)
            self.raw_bytes, self.stored_bytes = self.raw_bytes + raw, self.stored_bytes + stored
            while self.max_items is not None and len(self._data) > self.max_items:
                _, (gone, _) = self._data.popitem(last=False)
                r, b = self._sizes(gone)
                self.raw_bytes, self.stored_bytes = self.raw_bytes - r, self.stored_bytes - b

    def get(self, index: int) -> tuple[dict[str, np.ndarray], Any]:
        """(layer name → (H, W) uint8, grid) of step ``index``; ({}, None) when not stored."""
        with self._lock:
            entry = self._data.get(index)
            if entry is not None:
                self._data.move_to_end(index)
        if entry is None:
            return {}, None
        packed, grid = entry
        layers = {
            name: np.frombuffer(zlib.decompress(blob), dtype=np.uint8).reshape(shape)
            for name, (shape, blob) in packed.items()
        }
        return layers, grid

    def __contains__(self, index: int) -> bool:
        with self._lock:
            return index in self._data

    def __len__(self) -> int:
        with self._lock:
            return len(self._data)

    def clear(self) -> None:
        with self._lock:
            self._data.clear()
        self.raw_bytes = self.stored_bytes = 0


@dataclass
class Progress:
    """Background processing state, for the progress bar."""

    done: int = 0
    total: int = 0
    running: bool = False
    error: str | None = None
    seconds: float = 0.0
    generation: int = 0

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 1.0


def _layers_dict(layers: Any) -> dict[str, np.ndarray]:
    return {
        "lidar": layers.lidar,
        "stereo": layers.stereo,
        "fused": layers.fused,
        "diff": layers.diff,
    }


class RecordingSource:
    """Viewer access to one recording. ``open_recording(path)`` returns a reader (a context
    manager with the ``Recording`` interface); ``pipeline`` builds the engine for it (None:
    raw data only). ``inflation``: the ``InflationParams`` the costmaps are shown with.
    ``raw_cache_size``: decoded frames kept (LRU); ``panel_cache_size``: processed steps whose
    annotated images are kept (LRU, ~60 kB each), so seeking to them reads nothing;
    ``lidar_cache_size``: steps whose LiDAR points (fixed frame) are kept for the history layer
    and for seeks without reading (LRU, ~9 kB each for 720 rays); ``costmap_cache_size``:
    steps whose inflated layers are kept (LRU, ~15 kB each; others are re-inflated from their
    obstacle snapshot when shown)."""

    def __init__(
        self,
        path: Path,
        open_recording: Callable[[Path], Any],
        pipeline: PipelineFactory | None = None,
        *,
        inflation: Any = None,
        raw_cache_size: int = 32,
        panel_cache_size: int = 3000,
        lidar_cache_size: int = 3000,
        costmap_cache_size: int = 3000,
    ) -> None:
        self.path = Path(path)
        self._open = open_recording
        self._pipeline = pipeline
        self._inflation = inflation
        self._raw_lock = threading.Lock()
        self._lock = threading.RLock()
        self._rec = open_recording(self.path)
        self._rec.__enter__()
        try:
            self.stamps = np.asarray(self._rec.frame_stamps(), dtype=np.int64)
            self.tf = self._rec.tf_buffer()
            try:
                self.ground_truth = list(self._rec.ground_truth())
            except Exception:  # noqa: BLE001 - no ground truth is normal for real recordings
                self.ground_truth = []
        except BaseException:
            self._rec.__exit__(None, None, None)
            raise
        self.robot_positions = self._robot_positions()
        self._raw: OrderedDict[int, Any] = OrderedDict()
        self._seq: Iterator[Any] | None = None  # an open frames() stream for sequential reads
        self._seq_next = -1
        self._raw_cache_size = raw_cache_size
        self._prefetch: threading.Thread | None = None
        self._prefetch_cv = threading.Condition()
        self._prefetch_want: int | None = None
        self._closed = False
        self._perceptions: dict[int, Any] = {}
        # Annotated images of processed steps, JPEG (~60 kB a step), the most recent kept.
        self._panels: OrderedDict[int, tuple[bytes, bytes]] = OrderedDict()
        self._panel_cache_size = panel_cache_size
        self._class_colors: dict[str, str] = {}
        self._left_info: Any = None
        self._lidar: OrderedDict[int, np.ndarray] = OrderedDict()
        self._lidar_cache_size = lidar_cache_size
        # Sample spacing (m) of the processor's cylinder surfaces: kept perceptions drop their
        # points and view() samples them again (None: the points are kept as they came).
        self._spacing: float | None = None
        self._spacing_checked = False
        self._timeline: Any = None
        self._grid: Any = None
        self._positions: dict[int, int] = {}  # frame index → position in the timeline
        # Inflated layers shown, current inflation (a cache); un-inflated obstacle layers of
        # every processed step (the history: any inflation is one inflate() away).
        self.snapshots = CostmapSnapshots(max_items=costmap_cache_size)
        self._obstacles = CostmapSnapshots()
        self.costmap_generation = 0  # bumped whenever the costmaps of the steps change
        self.progress = Progress(total=len(self.stamps))
        self._worker: ProcessingWorker | None = None
        self._refold: threading.Thread | None = None
        self._refold_seq = 0

    # -- metadata -------------------------------------------------------------------------

    @property
    def n_frames(self) -> int:
        return int(len(self.stamps))

    @property
    def duration_s(self) -> float:
        if self.n_frames == 0:
            return 0.0
        return float(self.stamps[-1] - self.stamps[0]) / 1e9

    def time_of(self, index: int) -> float:
        """Seconds from the first frame to frame ``index``."""
        return float(self.stamps[index] - self.stamps[0]) / 1e9 if self.n_frames else 0.0

    def index_at(self, t_s: float) -> int:
        """The frame at or just before ``t_s`` seconds after the first frame (clamped)."""
        if self.n_frames == 0:
            return 0
        target = self.stamps[0] + int(round(t_s * 1e9))
        i = int(np.searchsorted(self.stamps, target, side="right")) - 1
        return min(max(i, 0), self.n_frames - 1)

    def index_of_stamp(self, stamp_ns: int) -> int | None:
        """Index of the frame stamped exactly ``stamp_ns`` (``frames()`` yields the stamps
        ``frame_stamps()`` lists); None when no frame has that stamp."""
        i = int(np.searchsorted(self.stamps, stamp_ns))
        if i < self.n_frames and int(self.stamps[i]) == int(stamp_ns):
            return i
        return None

    def _robot_positions(self) -> np.ndarray:
        """(N, 3) float64 base-frame positions in odom at every frame stamp; NaN where TF
        cannot answer. One vectorised TF query, so the whole path exists before processing."""
        out = np.full((self.n_frames, 3), np.nan)
        base = base_frame_of(self.tf)
        if base is None or self.n_frames == 0:
            return out
        try:
            mats = self.tf.lookup_many(FIXED_FRAME, base, self.stamps)
            return np.asarray(mats[:, :3, 3], dtype=np.float64)
        except Exception:  # noqa: BLE001 - fall back to per-stamp queries (gaps become NaN)
            for i, s in enumerate(self.stamps):
                try:
                    out[i] = self.tf.lookup(FIXED_FRAME, base, int(s))[:3, 3]
                except Exception:  # noqa: BLE001
                    pass
            return out

    # -- raw access -------------------------------------------------------------------------

    def raw(self, index: int) -> Any:
        """The ``SensorFrame`` of step ``index`` (LRU-cached; reads the recording on a miss)."""
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame index {index} outside 0..{self.n_frames - 1}")
        with self._raw_lock:
            if self._closed:
                from stereoviz.errors import RecordingError

                raise RecordingError(f"{self.path.name}: recording closed")
            if index in self._raw:
                self._raw.move_to_end(index)
                return self._raw[index]
            stamp = int(self.stamps[index])
            frame = None
            if self._seq is not None and index == self._seq_next:
                # Playback and "+1 frame" read on from where the last read stopped.
                frame = next(self._seq, None)
            if frame is None or int(frame.stamp_ns) != stamp:
                self._seq = iter(self._rec.frames(start_ns=stamp))
                frame = next(self._seq, None)
            self._seq_next = index + 1
            if frame is None or int(frame.stamp_ns) != stamp:
                self._seq = None
                from stereoviz.errors import RecordingError

                raise RecordingError(
                    f"{self.path.name}: frame {index} (stamp {stamp} ns) listed by frame_stamps() "
                    "but not returned by frames()"
                )
            self._raw[index] = frame
            while len(self._raw) > self._raw_cache_size:
                self._raw.popitem(last=False)
            return frame

    def prefetch(self, index: int) -> None:
        """Read step ``index`` into the raw cache in the background, so playback and
        "+1 frame" find the next frame decoded. One long-lived thread; the latest request
        wins."""
        if not 0 <= index < self.n_frames or index in self._raw:
            return
        with self._prefetch_cv:
            self._prefetch_want = index
            if self._prefetch is None:
                self._prefetch = threading.Thread(
                    target=self._prefetch_loop, name="stereoviz-prefetch", daemon=True
                )
                self._prefetch.start()
            self._prefetch_cv.notify()

    def _prefetch_loop(self) -> None:
        while True:
            with self._prefetch_cv:
                while self._prefetch_want is None and not self._closed:
                    self._prefetch_cv.wait()
                if self._closed:
                    return
                index, self._prefetch_want = self._prefetch_want, None
            try:
                self.raw(index)
            except Exception:  # noqa: BLE001 - the foreground read reports it
                pass

    def view(self, index: int) -> ViewFrame:
        """Everything step ``index`` shows: raw data, completed by the perception and the
        costmaps once processed. A processed step comes from the caches alone (its scan, its
        annotated images), without reading the recording: a seek costs no decoding."""
        cached = self._cached_view(index)
        if cached is not None:
            return cached
        frame = self.raw(index)
        v = from_raw(index, frame, self.tf)
        with self._lock:
            per = self._perceptions.get(index)
            if index not in self._lidar:
                self._keep_lidar(index, v.lidar_points)
        if per is None:
            return v
        panels = self._panel_images(frame, per)  # cached again for the next visit
        with self._lock:
            self._keep_panels(index, panels)
        layers, grid = self.costmaps(index)
        return with_result(v, self._full(per), layers, grid)

    def _cached_view(self, index: int) -> ViewFrame | None:
        with self._lock:
            per = self._perceptions.get(index)
            panels = self._panels.get(index)
            if panels is not None:
                self._panels.move_to_end(index)
            lidar = self._lidar.get(index)
            if lidar is not None:
                self._lidar.move_to_end(index)
            info = self._left_info
        if per is None or panels is None or lidar is None:
            return None
        import cv2

        left, right = (
            cv2.cvtColor(
                cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB
            )
            for b in panels
        )
        robot = per.robot_pose
        if robot is None and np.all(np.isfinite(self.robot_positions[index])):
            robot = np.eye(4)
            robot[:3, 3] = self.robot_positions[index]
        v = ViewFrame(
            index=index,
            stamp_ns=int(self.stamps[index]),
            lidar_points=lidar,
            robot_pose=robot,
            camera_pose=per.camera_pose,
            left_info=info,
            left_panel=left,
            right_panel=right,
        )
        layers, grid = self.costmaps(index)
        return with_result(v, self._full(per), layers, grid)

    def _keep_panels(self, index: int, panels: tuple[bytes, bytes]) -> None:
        self._panels[index] = panels
        self._panels.move_to_end(index)
        while len(self._panels) > self._panel_cache_size:
            self._panels.popitem(last=False)

    def _keep_lidar(self, index: int, points: np.ndarray) -> None:
        self._lidar[index] = points
        self._lidar.move_to_end(index)
        while len(self._lidar) > self._lidar_cache_size:
            self._lidar.popitem(last=False)

    def _slim(self, per: Any) -> Any:
        """``per`` as kept: without its sampled cylinder surfaces when they can be sampled
        again (they are most of a perception's bytes: ~130 kB for a few objects)."""
        if self._spacing is None or not len(per.obstacle_points):
            return per
        return replace(
            per,
            obstacle_points=np.zeros((0, 3), np.float32),
            obstacle_index=np.zeros(0, np.int32),
        )

    def _full(self, per: Any) -> Any:
        """A kept perception with its cylinder surfaces sampled again (as the processor did)."""
        if self._spacing is None or not per.cylinders or len(per.obstacle_points):
            return per
        from stereoviz.pipeline.cylinders import sample_cylinders

        pts, idx = sample_cylinders(per.cylinders, self._spacing)
        return replace(per, obstacle_points=pts, obstacle_index=idx)

    def set_class_colors(self, colors: Mapping[str, str]) -> None:
        """Class colours of the annotated images; a change drops the cached images (processed
        steps are then drawn from the recording again)."""
        with self._lock:
            if dict(colors) != self._class_colors:
                self._class_colors = dict(colors)
                self._panels.clear()

    def _panel_images(self, frame: Any, per: Any) -> tuple[bytes, bytes]:
        """JPEG bytes of the annotated left and right images of a processed frame."""
        import cv2

        from stereoviz.ui.images import annotate

        out = []
        for side, image, dets in (
            ("left", frame.stereo.left.data, per.left_detections),
            ("right", frame.stereo.right.data, per.right_detections),
        ):
            rgb = annotate(image, dets, per.estimates, side, self._class_colors)
            ok, buf = cv2.imencode(
                ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85]
            )
            out.append(buf.tobytes() if ok else b"")
        return out[0], out[1]

    def perception(self, index: int) -> Any | None:
        """The kept perception of step ``index`` (None before it is processed); its
        ``obstacle_points`` may be empty: :meth:`view` gives them."""
        with self._lock:
            return self._perceptions.get(index)

    def perceptions(self) -> dict[int, Any]:
        """A copy of index → kept perception for every processed step (see :meth:`perception`)."""
        with self._lock:
            return dict(self._perceptions)

    def costmaps(self, index: int) -> tuple[dict[str, np.ndarray], Any]:
        """(layer → (H, W) uint8, grid) the robot had after step ``index``, inflated with the
        current inflation; ({}, None) before the step is processed."""
        layers, grid = self.snapshots.get(index)
        if layers:
            return layers, grid
        obstacles, grid = self._obstacles.get(index)
        with self._lock:
            pos = self._positions.get(index)
            if pos is None or self._timeline is None:
                return {}, None
            generation = self.costmap_generation
            inflation = self._inflation or self._timeline.params.inflation
            if not obstacles:  # replay from the timeline's nearest snapshot (with history)
                if not getattr(self._timeline, "history", True) and pos != len(self._timeline) - 1:
                    return {}, None
                result = self._timeline.layers_at(pos, inflation)
        if obstacles:  # re-inflate the step's obstacle layers: no replay
            from stereoviz.pipeline.costmap import build_layers

            result = build_layers(
                grid, obstacles["lidar_obstacles"], obstacles["stereo_obstacles"], inflation
            )
        out = _layers_dict(result)
        with self._lock:
            if generation == self.costmap_generation:
                self.snapshots.put(index, out, result.grid)
        return out, result.grid

    def history(self, index: int, seconds: float) -> np.ndarray:
        """(K, 3) float32 LiDAR points (odom) of the known frames in the ``seconds`` before
        step ``index`` (the current scan excluded)."""
        if seconds <= 0 or index <= 0:
            return np.zeros((0, 3), np.float32)
        lo = int(np.searchsorted(self.stamps, self.stamps[index] - int(seconds * 1e9)))
        with self._lock:
            parts = [self._lidar[i] for i in range(lo, index) if i in self._lidar]
        return np.concatenate(parts) if parts else np.zeros((0, 3), np.float32)

    def path_until(self, index: int) -> np.ndarray:
        """(index + 1, 3) robot positions from the first step to ``index`` (NaN gaps)."""
        return self.robot_positions[: index + 1]

    # -- processing -----------------------------------------------------------------------

    def start_processing(self, pipeline: PipelineFactory | None = None) -> None:
        """(Re)start the background worker with ``pipeline`` (or the one given at open),
        dropping everything the previous one computed."""
        if pipeline is not None:
            self._pipeline = pipeline
        self.stop_processing()
        with self._lock:
            self._perceptions.clear()
            self._panels.clear()
            self._positions.clear()
            self._timeline = None
            self.snapshots.clear()
            self._obstacles.clear()
            self.costmap_generation += 1
            gen = self.progress.generation + 1
            running = self._pipeline is not None
            self.progress = Progress(total=self.n_frames, running=running, generation=gen)
        if self._pipeline is not None:
            self._worker = ProcessingWorker(self, self._pipeline, gen)
            self._worker.start()

    def stop_processing(self) -> None:
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.stop()

    def wait_processed(self, timeout: float | None = None) -> bool:
        """Block until the worker (and any re-fold) has finished (True) or ``timeout`` s."""
        end = None if timeout is None else time.monotonic() + timeout
        for t in (self._worker, self._refold):
            if t is not None:
                t.join(None if end is None else max(0.0, end - time.monotonic()))
                if t.is_alive():
                    return False
        return True

    def set_inflation(self, inflation: Any) -> None:
        """Show the costmaps inflated with ``inflation`` from now on (re-inflated per step on
        demand; nothing is perceived or folded again)."""
        with self._lock:
            self._inflation = inflation
            self.snapshots.clear()
            self.costmap_generation += 1

    def set_obstacle_params(self, make_params: Callable[[Any], Any]) -> None:
        """Re-fold every kept perception into a new timeline whose params are
        ``make_params(old_params)`` (e.g. a new obstacle height band), in the background."""
        from stereoviz.engine import CostmapTimeline

        with self._lock:
            if self._timeline is None:
                return
            params = make_params(self._timeline.params)
            grid = self._grid
            order = sorted(self._positions, key=self._positions.__getitem__)
            items = [(i, self._perceptions[i]) for i in order]
            generation = self.progress.generation
            self._refold_seq += 1
            seq = self._refold_seq

        def fold(tl: Any, obstacles: CostmapSnapshots, i: int, per: Any) -> int:
            pos = tl.append(self._full(per))
            lidar, stereo, g = tl.obstacles_now()
            obstacles.put(i, {"lidar_obstacles": lidar, "stereo_obstacles": stereo}, g)
            return pos

        def refold() -> None:
            # No history in the timeline: the obstacle snapshot of every step is the history.
            tl = CostmapTimeline(grid, params, history=False)
            obstacles = CostmapSnapshots()
            pos = {i: fold(tl, obstacles, i, per) for i, per in items}
            with self._lock:
                if generation != self.progress.generation or seq != self._refold_seq:
                    return  # a restart, or a newer change, replaced this one meanwhile
                # Perceptions the worker folded into the old timeline while this ran.
                rest = sorted(
                    (k for k in self._positions if k not in pos), key=self._positions.__getitem__
                )
                for i in rest:
                    pos[i] = fold(tl, obstacles, i, self._perceptions[i])
                self._timeline, self._positions = tl, pos
                self.snapshots.clear()
                self._obstacles = obstacles
                self.costmap_generation += 1

        self._refold = threading.Thread(target=refold, name="stereoviz-refold", daemon=True)
        self._refold.start()

    def _attach(self, gen: int, timeline: Any, spacing: float | None = None) -> bool:
        with self._lock:
            if gen != self.progress.generation:
                return False
            self._spacing, self._spacing_checked = spacing, False
            self._timeline = timeline
            self._grid = timeline.layers_now().grid  # the grid before the first update
            return True

    def _store(self, gen: int, index: int, frame: Any, per: Any) -> None:
        lidar = from_raw(index, frame, self.tf).lidar_points
        if np.array_equal(lidar, per.lidar_points):
            lidar = per.lidar_points  # the same points: held once, not twice
        panels = self._panel_images(frame, per)
        with self._lock:
            if gen != self.progress.generation:
                return  # a stale worker finishing after a restart
            if self._spacing is not None and not self._spacing_checked and per.cylinders:
                # Once per run: the points must come back exactly as the processor sampled them.
                self._spacing_checked = True
                again = self._full(replace(per, obstacle_points=np.zeros((0, 3), np.float32)))
                if not np.array_equal(again.obstacle_points, per.obstacle_points):
                    self._spacing = None
            self._perceptions[index] = self._slim(per)
            self._keep_panels(index, panels)
            if self._left_info is None:
                self._left_info = frame.stereo.left_info
            self._positions[index] = self._timeline.append(per)
            self._keep_lidar(index, lidar)
            layers = self._timeline.layers_now(self._inflation)
            self.snapshots.put(index, _layers_dict(layers), layers.grid)
            self._obstacles.put(
                index,
                {
                    "lidar_obstacles": layers.lidar_obstacles,
                    "stereo_obstacles": layers.stereo_obstacles,
                },
                layers.grid,
            )
            self.progress.done = len(self._perceptions)

    def snapshot_bytes(self) -> tuple[int, int]:
        """(raw, stored) bytes of the costmap snapshots."""
        return self.snapshots.raw_bytes, self.snapshots.stored_bytes

    def memory_report(self) -> dict[str, tuple[int, int, int | None]]:
        """What is held, per store: name → (entries, bytes of array data and blobs, most
        entries kept). ``perceptions`` and ``obstacle snapshots`` grow with the processed steps
        (bound None); every other store is an LRU cache bounded by count."""

        def arrays(per: Any) -> int:
            return sum(
                int(getattr(per, k).nbytes)
                for k in ("obstacle_points", "obstacle_index", "lidar_points")
                if getattr(per, k, None) is not None
            )

        with self._lock:
            pers = list(self._perceptions.values())
            shared = {id(p.lidar_points) for p in pers}
            out: dict[str, tuple[int, int, int | None]] = {
                "perceptions": (len(pers), sum(arrays(p) for p in pers), None),
                "annotated images": (
                    len(self._panels),
                    sum(len(a) + len(b) for a, b in self._panels.values()),
                    self._panel_cache_size,
                ),
                # Points shared with a perception (processed steps) are counted there.
                "lidar points": (
                    len(self._lidar),
                    sum(a.nbytes for a in self._lidar.values() if id(a) not in shared),
                    self._lidar_cache_size,
                ),
                "obstacle snapshots": (len(self._obstacles), self._obstacles.stored_bytes, None),
                "inflated layers": (
                    len(self.snapshots),
                    self.snapshots.stored_bytes,
                    self.snapshots.max_items,
                ),
            }
        with self._raw_lock:
            out["decoded frames"] = (
                len(self._raw),
                sum(_frame_bytes(f) for f in self._raw.values()),
                self._raw_cache_size,
            )
        return out

    def close(self) -> None:
        with self._prefetch_cv:
            self._closed = True
            self._prefetch_cv.notify()
        self.stop_processing()
        with self._raw_lock:
            self._raw.clear()
            self._seq = None
            self._rec.__exit__(None, None, None)


def _frame_bytes(frame: Any) -> int:
    """Pixel bytes of a decoded SensorFrame (what dominates it)."""
    stereo = getattr(frame, "stereo", None)
    if stereo is None:
        return 0
    return int(stereo.left.data.nbytes + stereo.right.data.nbytes)


class ProcessingWorker(threading.Thread):
    """Perceives every frame in time order, once, and folds it into the costmap timeline."""

    def __init__(self, source: RecordingSource, pipeline: PipelineFactory, generation: int):
        super().__init__(name=f"stereoviz-processing-{generation}", daemon=True)
        self._source = source
        self._pipeline = pipeline
        self._generation = generation
        self._stop_event = threading.Event()

    def stop(self, timeout: float = 10.0) -> None:
        self._stop_event.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout)

    def run(self) -> None:
        src = self._source
        t0 = time.perf_counter()
        progress = src.progress
        try:
            with src._open(src.path) as rec:
                processor, timeline = self._pipeline(rec)
                spacing = getattr(getattr(processor, "params", None), "cylinder_spacing", None)
                if not src._attach(self._generation, timeline, spacing):
                    return
                for frame in rec.frames():
                    if self._stop_event.is_set():
                        return
                    index = src.index_of_stamp(int(frame.stamp_ns))
                    if index is None:
                        continue
                    per = processor.perceive(frame)
                    src._store(self._generation, index, frame, per)
                    progress.seconds = time.perf_counter() - t0
        except Exception as exc:  # noqa: BLE001 - shown in the panel; raw viewing goes on
            progress.error = f"{type(exc).__name__}: {exc}"
            if not isinstance(exc, _quiet_errors()):
                traceback.print_exc()
        finally:
            progress.running = False
            progress.seconds = time.perf_counter() - t0


def _quiet_errors() -> tuple[type[BaseException], ...]:
    """Errors that explain themselves in one line (no traceback on the console)."""
    from stereoviz.errors import StereovizError

    return (StereovizError,)
