"""The per-frame pipeline: detections → estimates → cylinders → costmap layers.

:class:`FrameProcessor` is what ``stereoviz process`` and the viewer run over a recording.
:meth:`FrameProcessor.perceive` is stateless per frame (its results can be cached and
reused in any order); :class:`CostmapTimeline` folds perceptions into the LiDAR and stereo
obstacle layers in recording order, keeping snapshots so the costmap at any earlier frame is
rebuilt by replaying at most ``snapshot_every`` frames.

Frames (REP 105): every output is in ``fixed_frame`` (default ``odom``), z up; the costmap grid
lies in the same frame.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.pipeline.compare import Comparison, ViewCone, compare_frame
from stereoviz.pipeline.costmap import (
    CostmapLayers,
    GridSpec,
    Observation,
    ObstacleLayerParams,
    SensorCostmaps,
    scan_observation,
)
from stereoviz.pipeline.cylinders import cylinder_from_estimate, sample_cylinders
from stereoviz.pipeline.inflation import InflationParams
from stereoviz.pipeline.transforms import TfBuffer, TransformError, transform_points
from stereoviz.types import (
    Cylinder,
    Detection,
    GroundTruthObject,
    LaserScan,
    ObjectEstimate,
    PointCloud,
)

#: nav2_bringup's scan source (clearing and marking on), with ranges that suit a 12 m LiDAR
#: and a stereo pair that sizes objects out to ~10 m.
DEFAULT_LIDAR_SOURCE = ObstacleLayerParams(
    min_obstacle_height=0.0,
    max_obstacle_height=2.0,
    obstacle_max_range=5.5,
    raytrace_max_range=6.0,
    clearing=True,
    marking=True,
)
DEFAULT_STEREO_SOURCE = DEFAULT_LIDAR_SOURCE
#: Largest global costmap (cells): 4096² is 200 m square at 5 cm, ~17 MB per layer. A path
#: needing more (or one wild TF sample) gets a rolling window instead.
MAX_GLOBAL_CELLS = 4096 * 4096


@dataclass(frozen=True)
class EngineParams:
    """Everything the per-frame pipeline can be tuned with (layouts and the CLI set these).

    ``resolution`` (m/cell) and ``padding_m`` of the global grid around the robot's path;
    ``rolling``: a rolling window of ``rolling_size_m`` around the robot instead;
    ``cylinder_spacing`` (m) of the sampled obstacle surfaces; ``fixed_frame`` / ``base_frame``.
    ``cloud_floor_gate_m``: when the LiDAR is a 3-D PointCloud2, its layer's
    ``min_obstacle_height`` is raised to at least this (m above the fixed frame's floor), so
    floor returns are not obstacles, as a nav2 user configures a 3-D LiDAR source; None: the
    height gates as given (the CLI sets None when ``--min-obstacle-height`` is given).
    """

    resolution: float = 0.05
    padding_m: float = 6.0
    rolling: bool = False
    rolling_size_m: float = 10.0
    track_unknown_space: bool = False
    lidar: ObstacleLayerParams = DEFAULT_LIDAR_SOURCE
    stereo: ObstacleLayerParams = DEFAULT_STEREO_SOURCE
    inflation: InflationParams = field(
        default_factory=lambda: InflationParams.from_robot_radius(0.22)
    )
    cylinder_spacing: float = 0.02
    fixed_frame: str = "odom"
    base_frame: str = "base_link"
    snapshot_every: int = 10
    cloud_floor_gate_m: float | None = 0.05

    def with_(self, **changes: Any) -> EngineParams:
        return replace(self, **changes)


@dataclass(frozen=True)
class Perception:
    """What one stereo frame yields before any costmap state (cacheable per frame).

    Points are (N, 3) float32 in the fixed frame. ``*_origin``: (3,) sensor positions (fixed
    frame) for ray tracing; None when TF was missing at this stamp.
    """

    stamp_ns: int
    left_detections: list[Detection]
    right_detections: list[Detection]
    estimates: list[ObjectEstimate]
    unmatched_left: list[int]
    unmatched_right: list[int]
    cylinders: list[Cylinder]
    obstacle_points: np.ndarray
    obstacle_index: np.ndarray
    lidar_points: np.ndarray
    lidar_origin: np.ndarray | None
    camera_origin: np.ndarray | None
    robot_pose: np.ndarray | None
    camera_pose: np.ndarray | None
    comparison: Comparison
    notes: list[str]
    timings: dict[str, float]
    #: Why each of ``unmatched_left`` got no estimate (same order): no stereo partner, under
    #: the floor, … (empty when the frame was not estimated at all).
    unmatched_reasons: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class FrameResult:
    """A processed frame: its perception plus the costmap layers the robot had at that time."""

    perception: Perception
    layers: CostmapLayers

    def __getattr__(self, name: str) -> Any:  # convenience: result.estimates, result.cylinders …
        return getattr(self.perception, name)

    @property
    def costmaps(self) -> dict[str, np.ndarray]:
        return {
            "lidar": self.layers.lidar,
            "stereo": self.layers.stereo,
            "fused": self.layers.fused,
            "diff": self.layers.diff,
        }

    @property
    def grid(self) -> GridSpec:
        return self.layers.grid


def _size(image: np.ndarray) -> str:
    return f"{image.shape[1]}x{image.shape[0]}"


def stereo_problems(stereo: Any) -> tuple[str | None, str | None]:
    """What keeps a ``StereoPair`` from being detected in, and from being estimated.

    Returns ``(image problem, calibration problem)``, each None when there is none: images of
    different sizes or channel counts, or not 8-bit, cannot go through the detector; a pair
    whose CameraInfo sizes disagree with its images, or whose projection matrices are not a
    rectified pair (zero focal length, no ``P``, NaN), cannot be turned into depths. The texts
    name the frame ids, not the time, so each is reported once per recording."""
    from stereoviz.pipeline.stereo import StereoRig

    left, right = stereo.left.data, stereo.right.data
    li, ri = stereo.left_info, stereo.right_info
    if left.shape != right.shape:
        return (
            f"stereo pair {li.frame_id or stereo.left.frame_id!r} / "
            f"{ri.frame_id or stereo.right.frame_id!r}: left image {_size(left)} "
            f"{stereo.left.encoding} ({left.shape}) and right image {_size(right)} "
            f"{stereo.right.encoding} ({right.shape}) differ; such frames are not detected in",
            None,
        )
    if left.dtype != np.uint8:
        return (
            f"stereo pair {li.frame_id!r}: expected 8-bit camera images, found "
            f"{stereo.left.encoding} ({left.dtype}); such frames are not detected in",
            None,
        )
    for side, img, info in (("left", left, li), ("right", right, ri)):
        # CameraInfo sizes are of the full sensor; binning divides them (REP 104).
        w = info.width // max(info.binning_x, 1)
        h = info.height // max(info.binning_y, 1)
        if info.width and info.height and (w, h) != (img.shape[1], img.shape[0]):
            return None, (
                f"{side} image {_size(img)} px but its CameraInfo {info.frame_id!r} is for "
                f"{w}x{h} px; such frames are detected in but not estimated"
            )
    try:
        StereoRig.from_camera_info(li, ri)
    except RecordingError as exc:
        return None, f"{exc}; such frames are detected in but not estimated"
    return None, None


def _yaw_of_optical_axis(camera_pose: np.ndarray) -> float:
    z_axis = camera_pose[:3, 2]
    return math.atan2(float(z_axis[1]), float(z_axis[0]))


@dataclass(frozen=True)
class FrameDetections:
    """One frame's detections: ``left``/``right`` lists of ``Detection`` (``right`` empty
    when detecting in the left image only); ``ms``: the detector's wall time."""

    left: list[Detection]
    right: list[Detection]
    ms: float


class FrameProcessor:
    """Detection + estimation + cylinders for single frames.

    ``detector``: a :class:`stereoviz.models.detector.Detector` (or anything with
    ``detect_pair(left_rgb, right_rgb)``); ``estimator``: an estimator with the signature of
    :class:`stereoviz.models.estimator.Estimator`; ``tf``: the recording's TF buffer;
    ``ground_truth``: true objects for the comparison (never used by the estimates).
    ``left_only``: detect in the left image only (the estimator then refines disparity by
    template matching, halving the detector's cost).
    """

    def __init__(
        self,
        *,
        detector: Any,
        estimator: Any,
        tf: TfBuffer,
        params: EngineParams | None = None,
        ground_truth: Iterable[GroundTruthObject] = (),
        left_only: bool = False,
    ) -> None:
        self.detector = detector
        self.estimator = estimator
        self.tf = tf
        self.params = params or EngineParams()
        self.ground_truth = list(ground_truth)
        self.left_only = left_only
        self._warned: set[str] = set()

    def _note_once(self, notes: list[str], text: str, key: str | None = None) -> None:
        """Note ``text`` for this frame; warn once per ``key`` (default: the text)."""
        notes.append(text)
        key = text if key is None else key
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(text, RecordingWarning, stacklevel=3)

    def _lookup(self, notes: list[str], source: str, stamp_ns: int) -> np.ndarray | None:
        try:
            return self.tf.lookup(self.params.fixed_frame, source, stamp_ns)
        except TransformError as exc:
            # The text names the stamp; warn once per link and kind of failure, not per frame.
            link = f"TF {self.params.fixed_frame} <- {source}"
            self._note_once(notes, f"{link}: {exc}", key=f"{link}: {type(exc).__name__}")
            return None

    def _detector_images(self, stereo: Any) -> tuple[np.ndarray, np.ndarray]:
        left_rgb, right_rgb = stereo.left.data, stereo.right.data
        # Mono/IR: a detector that takes only three channels gets copies; ours reads mono
        # directly (the same detections, without copying every pixel three times).
        if left_rgb.ndim == 2 and not getattr(self.detector, "accepts_mono", False):
            left_rgb = np.repeat(left_rgb[..., None], 3, axis=2)
            right_rgb = np.repeat(right_rgb[..., None], 3, axis=2)
        return left_rgb, right_rgb

    def prepare(self, frame: Any) -> Any:
        """The detector's preprocessing of a ``SensorFrame``'s pair, when the detector splits
        it off (``prepare_pair``/``detect_prepared``, as :class:`Detector` does), else None:
        stateless, so it may run in the read thread, ahead of :meth:`detect` (which then takes
        the result as ``prepared``)."""
        prepare_pair = getattr(self.detector, "prepare_pair", None)
        if self.left_only or prepare_pair is None or stereo_problems(frame.stereo)[0] is not None:
            return None
        return prepare_pair(*self._detector_images(frame.stereo))

    def detect(self, frame: Any, prepared: Any = None) -> FrameDetections:
        """Only the detector's part of :meth:`perceive` for one ``SensorFrame``: no TF, no
        notes, no shared state, so it may run in another thread, a frame ahead of
        :meth:`perceive` (which then takes the result as ``detections``). ``prepared``: the
        frame's :meth:`prepare` result when it already ran (its time counts in ``ms``)."""
        stereo = frame.stereo
        t0 = time.perf_counter()
        if stereo_problems(stereo)[0] is not None:
            return FrameDetections([], [], 0.0)
        extra_ms = 0.0
        if prepared is not None:
            left_dets, right_dets = self.detector.detect_prepared(prepared)
            extra_ms = float(getattr(prepared, "preprocess_ms", 0.0))
        elif self.left_only:
            left_dets, right_dets = self.detector.detect(self._detector_images(stereo)[0]), []
        else:
            left_dets, right_dets = self.detector.detect_pair(*self._detector_images(stereo))
        ms = (time.perf_counter() - t0) * 1e3 + extra_ms
        return FrameDetections(list(left_dets), list(right_dets), ms)

    def perceive(self, frame: Any, detections: FrameDetections | None = None) -> Perception:
        """Run the stateless part of the pipeline on one ``SensorFrame``; ``detections``: the
        frame's :meth:`detect` result when it already ran (default: run it here)."""
        p = self.params
        notes: list[str] = []
        timings: dict[str, float] = {}
        stereo = frame.stereo
        # A frame that cannot be detected in or estimated is noted (once per problem) and
        # goes on without objects; its LiDAR, poses and the costmaps still count.
        image_problem, calibration_problem = stereo_problems(stereo)
        for problem in (image_problem, calibration_problem):
            if problem is not None:
                self._note_once(notes, problem)
        if detections is None:
            detections = self.detect(frame)
        left_dets, right_dets = detections.left, detections.right
        timings["detect_ms"] = detections.ms
        t1 = time.perf_counter()

        camera_pose = self._lookup(
            notes, stereo.left_info.frame_id or stereo.left.frame_id, frame.stamp_ns
        )
        robot_pose = self._lookup(notes, p.base_frame, frame.stamp_ns)
        if image_problem is None and calibration_problem is None:
            est = self.estimator.estimate(
                left_dets,
                None if self.left_only else right_dets,
                stereo.left_info,
                stereo.right_info,
                left_image=stereo.left.data,
                right_image=stereo.right.data,
                fixed_from_camera=camera_pose,
            )
            objects, unmatched_left = list(est.objects), list(est.unmatched_left)
            unmatched_right = list(est.unmatched_right)
            unmatched_reasons = list(est.reasons_left)
        else:
            objects, unmatched_left = [], list(range(len(left_dets)))
            unmatched_right = list(range(len(right_dets)))
            unmatched_reasons = []
        t2 = time.perf_counter()
        timings["estimate_ms"] = (t2 - t1) * 1e3

        cylinders: list[Cylinder] = []
        estimates: list[ObjectEstimate] = []
        if camera_pose is not None:
            for e in objects:
                cylinders.append(cylinder_from_estimate(e, frame_id=p.fixed_frame, floor_z=0.0))
                estimates.append(e)
        else:
            estimates = objects
        pts, idx = sample_cylinders(cylinders, p.cylinder_spacing)
        t3 = time.perf_counter()
        timings["cylinders_ms"] = (t3 - t2) * 1e3

        lidar_pts = np.zeros((0, 3), dtype=np.float32)
        lidar_origin = None
        if frame.lidar is not None:
            lidar_pts, lidar_origin = self._lidar_points(frame.lidar, notes)
        camera_origin = None if camera_pose is None else camera_pose[:3, 3].copy()

        view = None
        camera_from_fixed = None
        if camera_pose is not None:
            info = stereo.left_info
            half_fov = math.atan2(info.width / 2.0, info.fx) if info.fx > 0 else math.pi / 4
            view = ViewCone(
                origin=camera_pose[:2, 3].copy(),
                yaw=_yaw_of_optical_axis(camera_pose),
                half_fov=half_fov,
                max_range=p.lidar.obstacle_max_range,
            )
            camera_from_fixed = np.linalg.inv(camera_pose)
        # The comparison sees the LiDAR points the costmap can mark: for a 3-D cloud the
        # floor and ceiling returns are outside the height gates, as in nav2.
        z = lidar_pts[:, 2]
        gated = (z >= p.lidar.min_obstacle_height) & (z <= p.lidar.max_obstacle_height)
        comparison = compare_frame(
            cylinders,
            lidar_pts[gated, :2],
            view=view,
            estimates=estimates if camera_pose is not None else None,
            ground_truth=self.ground_truth,
            camera_from_fixed=camera_from_fixed,
        )
        timings["compare_ms"] = (time.perf_counter() - t3) * 1e3
        return Perception(
            stamp_ns=frame.stamp_ns,
            left_detections=list(left_dets),
            right_detections=list(right_dets),
            estimates=estimates,
            unmatched_left=unmatched_left,
            unmatched_right=unmatched_right,
            cylinders=cylinders,
            obstacle_points=pts,
            obstacle_index=idx,
            lidar_points=lidar_pts,
            lidar_origin=lidar_origin,
            camera_origin=camera_origin,
            robot_pose=robot_pose,
            camera_pose=camera_pose,
            comparison=comparison,
            notes=notes,
            timings=timings,
            unmatched_reasons=unmatched_reasons,
        )

    def _lidar_points(
        self, lidar: LaserScan | PointCloud, notes: list[str]
    ) -> tuple[np.ndarray, np.ndarray | None]:
        t = self._lookup(notes, lidar.frame_id, lidar.stamp_ns)
        if t is None:
            return np.zeros((0, 3), dtype=np.float32), None
        if isinstance(lidar, LaserScan):
            obs = scan_observation(lidar, t, self.params.lidar)
            return np.asarray(obs.points, dtype=np.float32), np.asarray(obs.origin)
        xyz = np.asarray(lidar.xyz, dtype=np.float64)
        # Organised clouds mark missing returns as NaN (Velodyne) or as (0, 0, 0) (Ouster).
        xyz = xyz[np.isfinite(xyz).all(axis=1) & xyz.any(axis=1)]
        return transform_points(t, xyz).astype(np.float32), t[:3, 3].copy()


class CostmapTimeline:
    """The LiDAR and stereo obstacle layers over a recording, with snapshots for scrubbing.

    Feed perceptions in frame order with :meth:`append`; :meth:`layers_at` gives the inflated
    layers the robot had after frame ``i`` (replaying from the nearest earlier snapshot).
    Changing obstacle parameters invalidates the history (:meth:`reset`); inflation parameters
    apply at query time, so changing them costs one inflation.

    ``history=False`` keeps only the current layers (no perceptions, no snapshots), so memory
    stays flat however long the recording: what a single pass (``stereoviz process``) needs;
    :meth:`layers_at` then serves only the latest frame.
    """

    def __init__(self, grid: GridSpec, params: EngineParams, *, history: bool = True) -> None:
        self.params = params
        self.history = history
        self._count = 0
        self._grid = grid
        self._perceptions: list[Perception] = []
        self._snapshots: dict[int, tuple[np.ndarray, np.ndarray, GridSpec]] = {}
        self.reset(grid)

    def reset(self, grid: GridSpec | None = None, params: EngineParams | None = None) -> None:
        """Forget every frame (and optionally change the grid or parameters)."""
        self._perceptions = []
        self._count = 0
        if grid is not None:
            self._grid = grid
        if params is not None:
            self.params = params
        self._maps = SensorCostmaps(
            self._grid,
            rolling=self.params.rolling,
            track_unknown_space=self.params.track_unknown_space,
        )
        self._applied = 0
        self._snapshots = {}

    def __len__(self) -> int:
        return self._count

    def _apply(self, maps: SensorCostmaps, per: Perception) -> None:
        if per.robot_pose is not None:
            maps.recentre(float(per.robot_pose[0, 3]), float(per.robot_pose[1, 3]))
        if per.lidar_origin is not None and len(per.lidar_points):
            maps.update_lidar([Observation(per.lidar_origin, per.lidar_points, self.params.lidar)])
        if per.camera_origin is not None and len(per.obstacle_points):
            maps.update_stereo(
                [Observation(per.camera_origin, per.obstacle_points, self.params.stereo)]
            )

    def append(self, per: Perception) -> int:
        """Add the next frame's perception; returns its index."""
        i = self._count
        self._count += 1
        if not self.history:
            self._apply(self._maps, per)
            self._applied += 1
            return i
        self._perceptions.append(per)
        if self._applied == i:
            self._apply(self._maps, per)
            self._applied += 1
            if i % self.params.snapshot_every == 0:
                self._snapshots[i] = (
                    self._maps.lidar.costs.copy(),
                    self._maps.stereo.costs.copy(),
                    self._maps.grid,
                )
        return i

    def layers_now(self, inflation: InflationParams | None = None) -> CostmapLayers:
        return self._maps.layers(inflation or self.params.inflation)

    def obstacles_now(self) -> tuple[np.ndarray, np.ndarray, GridSpec]:
        """The un-inflated LiDAR and stereo obstacle layers after the latest frame ((H, W)
        uint8 copies) and their grid: what any inflation of this step needs, without
        inflating now (keeping these per step is a history without ``history=True``)."""
        return self._maps.lidar.costs.copy(), self._maps.stereo.costs.copy(), self._maps.grid

    def layers_at(self, index: int, inflation: InflationParams | None = None) -> CostmapLayers:
        """Layers after frame ``index`` (0-based), inflated with ``inflation`` (default: params)."""
        if not 0 <= index < len(self):
            raise IndexError(f"costmap timeline: frame {index} not processed (have {len(self)})")
        infl = inflation or self.params.inflation
        if index == self._applied - 1:
            return self._maps.layers(infl)
        if not self.history:
            raise IndexError(
                f"costmap timeline: frame {index} is past (kept without history: only the "
                f"latest frame, {len(self) - 1})"
            )
        base = max((k for k in self._snapshots if k <= index), default=None)
        maps = SensorCostmaps(
            self._grid,
            rolling=self.params.rolling,
            track_unknown_space=self.params.track_unknown_space,
        )
        start = 0
        if base is not None:
            lidar, stereo, grid = self._snapshots[base]
            maps.lidar.grid = maps.stereo.grid = grid  # type: ignore[misc]
            maps.lidar.costs = lidar.copy()
            maps.stereo.costs = stereo.copy()
            start = base + 1
        for per in self._perceptions[start : index + 1]:
            self._apply(maps, per)
        return maps.layers(infl)


def grid_for_path(
    positions_xy: np.ndarray, params: EngineParams, frame_id: str | None = None
) -> GridSpec:
    """The global grid covering a robot path ((N, 2) metres) plus ``params.padding_m``, or a
    rolling window at its first position."""
    frame = frame_id or params.fixed_frame
    xy = np.asarray(positions_xy, dtype=np.float64).reshape(-1, 2)
    if len(xy) == 0:
        xy = np.zeros((1, 2))
    if params.rolling:
        return GridSpec.rolling(
            float(xy[0, 0]),
            float(xy[0, 1]),
            params.rolling_size_m,
            params.rolling_size_m,
            params.resolution,
            frame,
        )
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    return GridSpec.covering(
        float(lo[0]),
        float(lo[1]),
        float(hi[0]),
        float(hi[1]),
        params.resolution,
        padding=params.padding_m,
        frame_id=frame,
    )


def robot_path(tf: TfBuffer, stamps: Iterable[int], params: EngineParams) -> np.ndarray:
    """(N, 2) robot positions (fixed frame) at the given stamps; stamps without TF are left out."""
    out = []
    for s in stamps:
        try:
            out.append(tf.lookup(params.fixed_frame, params.base_frame, s)[:2, 3])
        except TransformError:
            continue
    return np.array(out).reshape(-1, 2)


def resolve_fixed_frame(tf: TfBuffer, params: EngineParams) -> EngineParams:
    """Use ``params.fixed_frame`` when TF knows it, else the root above ``base_frame``
    (``map`` or ``odom`` in REP 105 trees); a clear error when there is no base frame at all."""
    frames = tf.frames()
    if params.base_frame not in frames:
        raise RecordingError(
            f"TF: expected the robot frame {params.base_frame!r}, found frames "
            f"{sorted(frames) or 'none'} (set base_frame in the layout)"
        )
    if params.fixed_frame in frames:
        return params
    for candidate in ("odom", "map", "world"):
        if candidate in frames and tf.can_transform(candidate, params.base_frame, None):
            return params.with_(fixed_frame=candidate)
    tried = list(dict.fromkeys([params.fixed_frame, "odom", "map", "world"]))
    raise RecordingError(
        f"TF: no fixed frame ({', '.join(repr(f) for f in tried)}) above "
        f"{params.base_frame!r}; frames: {sorted(frames)}"
    )


def process_frames(
    frames: Iterable[Any],
    processor: FrameProcessor,
    timeline: CostmapTimeline,
    on_result: Callable[[int, Any, FrameResult], None] | None = None,
) -> int:
    """Run ``processor`` over ``frames`` in order, folding each into ``timeline``; calls
    ``on_result(index, frame, result)``. Returns the number of frames processed."""
    n = 0
    for frame in frames:
        per = processor.perceive(frame)
        i = timeline.append(per)
        if on_result is not None:
            on_result(i, frame, FrameResult(per, timeline.layers_now()))
        n += 1
    return n
