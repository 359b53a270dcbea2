"""The 3-D scene: viser handles created once, updated in place every timeline step.

World frame is ``odom`` (REP 105, +z up). Node names:

- ``/floor_grid``, ``/costmap`` (the selected layer as a texture on the floor)
- ``/lidar/scan`` (current scan), ``/lidar/history`` (the last N seconds)
- ``/stereo/cylinders/<k>`` (semi-transparent, coloured by class), ``/stereo/labels/<k>``,
  ``/stereo/points`` (sampled cylinder surfaces), ``/stereo/lidar_blind`` (rings around the
  obstacles the LiDAR does not see)
- ``/robot`` (axes) with ``/robot/body`` and ``/robot/footprint``, ``/robot_path``
- ``/camera`` (left camera frustum showing the current left image)
- ``/ground_truth`` (wireframes of the simulator's true objects)

Cylinders and labels live in pools that only grow: a frame with fewer obstacles hides the
spare handles instead of removing them, so no node is added per frame once the pool is big
enough. :meth:`SceneView.update` sends one step inside one ``server.atomic()`` block.
"""

from __future__ import annotations

import math
import threading
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from stereoviz.types import GroundTruthObject
from stereoviz.ui.frame import ViewFrame
from stereoviz.ui.layout import Layout
from stereoviz.ui.palette import class_color, costmap_table, diff_table, height_colors, hex_to_rgb
from stereoviz.ui.shapes import (
    circle_segments,
    content_box,
    costmap_center,
    ground_truth_segments,
    label_text,
    small_rgb,
    upsampled_texture,
    wxyz_of,
)

H = TypeVar("H")

CYLINDER_OPACITY = 0.45
MAX_OBSTACLE_POINTS = 8_000  # sampled surface points drawn per step (a random subset above)
FRUSTUM_IMAGE_WIDTH = 320  # px; the frustum texture is small on screen, no need for more
DEFAULT_FOOTPRINT = np.array([[0.3, 0.22], [0.3, -0.22], [-0.3, -0.22], [-0.3, 0.22]])
_NO_SEGMENTS = np.zeros((1, 2, 3), dtype=np.float32)
_ONE_POINT = np.zeros((1, 3), dtype=np.float32)


def _assign(handle: Any, **props: Any) -> None:
    """Set ``props`` on a viser handle, skipping the ones unchanged since the last call (a
    pooled handle usually shows the same obstacle step after step; viser's own check runs
    after a costly cast)."""
    last = handle.__dict__.setdefault("_stereoviz_last", {})
    for name, value in props.items():
        if last.get(name) != value:
            setattr(handle, name, value)
            last[name] = value


class HandlePool(Generic[H]):
    """Handles made on demand by ``make(k)`` and kept: :meth:`take` returns ``n`` of them
    (growing the pool only when it is too small) and hides the rest."""

    def __init__(self, make: Callable[[int], H]) -> None:
        self._make = make
        self.handles: list[H] = []

    def take(self, n: int) -> list[H]:
        while len(self.handles) < n:
            self.handles.append(self._make(len(self.handles)))
        for h in self.handles[n:]:
            _assign(h, visible=False)
        return self.handles[:n]


@dataclass
class SceneState:
    """What the scene shows right now, for tests and the benchmark (numbers, not handles)."""

    index: int
    lidar_points: int
    history_points: int
    cylinders: list[dict[str, Any]]
    obstacle_points: int
    costmap_layer: str | None
    costmap_shape: tuple[int, int] | None
    robot_position: tuple[float, float, float] | None
    path_points: int
    ground_truth_edges: int
    lidar_only: int = 0


class SceneView:
    """Owns every scene handle of one viewer. Thread-safe: updates are serialised."""

    def __init__(self, server: Any, layout: Layout, footprint: np.ndarray | None = None) -> None:
        self._server = server
        self._scene = scene = server.scene
        self._lock = threading.Lock()
        self.layout = layout
        self.footprint = DEFAULT_FOOTPRINT if footprint is None else np.asarray(footprint)
        self._costmap_key: tuple[Any, ...] | None = None
        self._costmap_box: tuple[int, int, int, int] | None = None
        self._frustum_key: tuple[Any, ...] | None = None
        self._state = SceneState(-1, 0, 0, [], 0, None, None, None, 0, 0)

        scene.set_up_direction("+z")
        self.grid = scene.add_grid(
            "/floor_grid",
            40.0,
            40.0,
            plane="xy",
            cell_size=0.5,
            section_size=1.0,
            position=(0.0, 0.0, -0.002),
        )
        blank = np.zeros((2, 2, 4), dtype=np.uint8)
        self.costmap = scene.add_image(
            "/costmap",
            blank,
            1.0,
            1.0,
            format="png",
            cast_shadow=False,
            receive_shadow=False,
            visible=False,
        )
        self.lidar = scene.add_point_cloud(
            "/lidar/scan",
            _ONE_POINT,
            (255, 0, 0),
            point_size=0.04,
            point_shape="circle",
            point_shading="flat",
            visible=False,
        )
        self.lidar_history = scene.add_point_cloud(
            "/lidar/history",
            _ONE_POINT,
            (255, 0, 0),
            point_size=0.025,
            point_shape="circle",
            point_shading="flat",
            visible=False,
        )
        self.obstacle_points = scene.add_point_cloud(
            "/stereo/points",
            _ONE_POINT,
            (0, 0, 255),
            # Surfaces are sampled every ~2 cm: smaller points keep the cylinder readable
            # through its cloud instead of painting it solid.
            point_size=0.015,
            point_shape="circle",
            point_shading="flat",
            visible=False,
        )
        self.cylinders: HandlePool[Any] = HandlePool(
            lambda k: scene.add_cylinder(
                f"/stereo/cylinders/{k}",
                radius=0.2,
                height=1.0,
                color=(30, 136, 229),
                radial_segments=32,
                opacity=CYLINDER_OPACITY,
                cast_shadow=False,
                receive_shadow=False,
                visible=False,
            )
        )
        self.labels: HandlePool[Any] = HandlePool(
            lambda k: scene.add_label(
                f"/stereo/labels/{k}",
                "",
                anchor="bottom-center",
                font_screen_scale=0.8,
                visible=False,
            )
        )
        self.lidar_blind = scene.add_line_segments(
            "/stereo/lidar_blind", _NO_SEGMENTS, (216, 27, 96), thickness=0.03, visible=False
        )
        self.lidar_only = scene.add_line_segments(
            "/lidar/only", _NO_SEGMENTS, (232, 69, 60), thickness=0.03, visible=False
        )
        self.robot = scene.add_frame("/robot", axes_length=0.35, axes_radius=0.015, visible=False)
        self.robot_body = scene.add_box(
            "/robot/body",
            (69, 90, 100),
            dimensions=(0.5, 0.36, 0.22),
            opacity=0.55,
            position=(0.0, 0.0, 0.11),
            cast_shadow=False,
            receive_shadow=False,
        )
        self.robot_footprint = scene.add_line_segments(
            "/robot/footprint", self._footprint_segments(), (69, 90, 100), thickness=0.02
        )
        self.path = scene.add_line_segments(
            "/robot_path", _NO_SEGMENTS, (251, 140, 0), thickness=0.025, visible=False
        )
        self.camera = scene.add_camera_frustum(
            "/camera",
            fov=math.radians(60.0),
            aspect=4.0 / 3.0,
            scale=0.25,
            thickness=0.01,
            color=(30, 30, 30),
            visible=False,
        )
        self.ground_truth = scene.add_line_segments(
            "/ground_truth", _NO_SEGMENTS, (46, 125, 50), thickness=0.015, visible=False
        )
        self._gt_count = 0
        self.apply_layout(layout)

    # -- configuration ------------------------------------------------------------------

    def _footprint_segments(self) -> np.ndarray:
        fp = np.asarray(self.footprint, dtype=np.float64)
        closed = np.vstack([fp, fp[:1]])
        pts = np.column_stack([closed, np.full(len(closed), 0.01)])
        return np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)

    def apply_layout(self, layout: Layout) -> None:
        """Colours and static visibility from ``layout``; the next :meth:`update` redraws."""
        self.layout = layout
        colors = layout.colors
        with self._server.atomic():
            self.grid.visible = layout.layers.grid
            self.robot_body.color = hex_to_rgb(colors.robot)
            self.robot_footprint.colors = np.array(hex_to_rgb(colors.robot), dtype=np.uint8)
            self.path.colors = np.array(hex_to_rgb(colors.path), dtype=np.uint8)
            self.ground_truth.colors = np.array(hex_to_rgb(colors.ground_truth), dtype=np.uint8)
            self.ground_truth.visible = layout.layers.ground_truth and self._gt_count > 0
            self.lidar_blind.colors = np.array(hex_to_rgb(colors.lidar_invisible), dtype=np.uint8)
            self.lidar_only.colors = np.array(hex_to_rgb(colors.lidar), dtype=np.uint8)
            self.lidar.point_size = layout.lidar.point_size
            self.lidar_history.point_size = layout.lidar.point_size * 0.6
        self._costmap_key = None

    def set_ground_truth(self, objects: Sequence[GroundTruthObject]) -> None:
        """Draw the recording's true objects (static over the recording) as wireframes."""
        segs = ground_truth_segments(objects)
        with self._lock, self._server.atomic():
            self._gt_count = len(segs)
            if len(segs):
                self.ground_truth.points = segs
            self.ground_truth.visible = self.layout.layers.ground_truth and len(segs) > 0
            self._state.ground_truth_edges = len(segs)

    def set_camera(self, clients: Sequence[Any] = ()) -> None:
        """Initial camera of new clients (and of the HTML export) from the layout; also moves
        the cameras of ``clients`` already connected."""
        cam = self.layout.camera
        self._server.initial_camera.position = cam.position
        self._server.initial_camera.look_at = cam.look_at
        self._server.initial_camera.up = (0.0, 0.0, 1.0)
        self._server.initial_camera.fov = math.radians(cam.fov_deg)
        for client in clients:
            client.camera.up_direction = (0.0, 0.0, 1.0)
            client.camera.position = cam.position
            client.camera.look_at = cam.look_at
            client.camera.fov = math.radians(cam.fov_deg)

    # -- per step -------------------------------------------------------------------------

    def _lidar_colors(self, points: np.ndarray, faded: bool) -> np.ndarray | tuple[int, ...]:
        if self.layout.lidar.color_by == "height":
            return height_colors(points[:, 2], 0.0, 2.0)
        rgb = np.array(hex_to_rgb(self.layout.colors.lidar), dtype=np.float32)
        if faded:
            rgb = rgb + (255.0 - rgb) * 0.55  # history: the same hue, lighter
        return tuple(int(v) for v in rgb)

    def _obstacle_colors(self, frame: ViewFrame) -> np.ndarray | tuple[int, ...]:
        """Sampled surfaces in their cylinder's class colour (or the stereo source colour)."""
        idx = frame.obstacle_index
        if (
            self.layout.lidar.color_by == "source"
            or not frame.cylinders
            or len(idx) != len(frame.obstacle_points)
        ):
            return hex_to_rgb(self.layout.colors.stereo)
        table = np.array(
            [class_color(c.label, self.layout.colors.classes) for c in frame.cylinders],
            dtype=np.uint8,
        )
        return table[np.clip(idx, 0, len(table) - 1)]

    def _update_points(self, handle: Any, points: np.ndarray, colors: Any, on: bool) -> None:
        if not on or len(points) == 0:
            handle.visible = False
            return
        handle.points = np.ascontiguousarray(points, dtype=np.float32)
        if isinstance(colors, tuple):
            colors = np.broadcast_to(np.array(colors, dtype=np.uint8), (len(points), 3))
        handle.colors = np.ascontiguousarray(colors, dtype=np.uint8)
        handle.visible = True

    def _update_costmap(self, frame: ViewFrame) -> None:
        cfg = self.layout.costmap
        grid = frame.grid
        cost = frame.costmaps.get(cfg.layer) if frame.costmaps else None
        if not self.layout.layers.costmap or cost is None or grid is None:
            self.costmap.visible = False
            self._state.costmap_layer = None
            self._state.costmap_shape = None
            return
        key = (cfg.layer, round(cfg.opacity, 3), zlib.crc32(cost.tobytes()), cost.shape, grid)
        if key != self._costmap_key:
            table = self._costmap_table(cfg.layer)
            # Value 0 (free space, or "neither" in a diff) is the only see-through cell value.
            box = content_box(cost != 0) if cfg.opacity > 0 and cost.size else None
            self._costmap_key = key
            self._costmap_box = box
            if box is None:  # nothing but free space: nothing to draw
                self.costmap.visible = False
                self._state.costmap_layer = cfg.layer
                self._state.costmap_shape = (int(cost.shape[0]), int(cost.shape[1]))
                return
            # Only the part with cells to show goes out: most of a padded global grid is free
            # (transparent), and the PNG encoding is the costly part of a step.
            r0, r1, c0, c1 = box
            self.costmap.image = upsampled_texture(table[cost[r0 : r1 + 1, c0 : c1 + 1]])
            self.costmap.render_width = (c1 - c0 + 1) * grid.resolution
            self.costmap.render_height = (r1 - r0 + 1) * grid.resolution
            self.costmap.position = costmap_center(grid, box)
        if self._costmap_box is None:
            self.costmap.visible = False
            return
        self.costmap.visible = True
        self._state.costmap_layer = cfg.layer
        self._state.costmap_shape = (int(cost.shape[0]), int(cost.shape[1]))

    def _costmap_table(self, layer: str) -> np.ndarray:
        """(256, 4) RGBA per cell value of ``layer`` at the layout's opacity."""
        opacity = self.layout.costmap.opacity
        if layer == "diff":
            c = self.layout.colors
            return diff_table(
                opacity, hex_to_rgb(c.lidar_invisible), hex_to_rgb(c.lidar), (106, 27, 154)
            )
        return costmap_table(opacity)

    def _update_cylinders(self, frame: ViewFrame, blind: Sequence[bool]) -> None:
        layers = self.layout.layers
        cyls = frame.cylinders if layers.cylinders or layers.labels else ()
        handles = self.cylinders.take(len(cyls) if layers.cylinders else 0)
        labels = self.labels.take(len(cyls) if layers.labels else 0)
        est = frame.estimates if len(frame.estimates) == len(frame.cylinders) else ()
        rows = []
        rings = []
        for k, cyl in enumerate(cyls):
            c = np.asarray(cyl.center, dtype=np.float64)
            color = class_color(cyl.label, self.layout.colors.classes)
            if handles:
                _assign(
                    handles[k],
                    radius=float(cyl.radius),
                    height=float(cyl.height),
                    color=color,
                    position=(float(c[0]), float(c[1]), float(c[2] + cyl.height / 2.0)),
                    visible=True,
                )
            depth = est[k].depth_m if est else None
            width = est[k].width_m if est else 2.0 * cyl.radius
            if labels:
                text = label_text(
                    cyl.label, depth, width, cyl.height, bool(k < len(blind) and blind[k])
                )
                _assign(
                    labels[k],
                    text=text,
                    position=(float(c[0]), float(c[1]), float(c[2] + cyl.height + 0.05)),
                    visible=True,
                )
            if k < len(blind) and blind[k]:
                rings.append(circle_segments(c, cyl.radius + 0.08, 0.02))
            rows.append(
                {
                    "label": cyl.label,
                    "center": (float(c[0]), float(c[1]), float(c[2])),
                    "radius": float(cyl.radius),
                    "height": float(cyl.height),
                    "color": color,
                    "lidar_blind": bool(k < len(blind) and blind[k]),
                }
            )
        if rings and layers.cylinders:
            self.lidar_blind.points = np.concatenate(rings)
            self.lidar_blind.visible = True
        else:
            self.lidar_blind.visible = False
        self._state.cylinders = rows if layers.cylinders else []

    def _update_lidar_only(self, centres: np.ndarray | None) -> None:
        layers = self.layout.layers
        if centres is None or len(centres) == 0 or not (layers.lidar and layers.cylinders):
            self.lidar_only.visible = False
            self._state.lidar_only = 0
            return
        rings = [circle_segments(np.asarray(c), 0.25, 0.02, 24) for c in centres]
        self.lidar_only.points = np.concatenate(rings)
        self.lidar_only.visible = True
        self._state.lidar_only = int(len(centres))

    def _update_robot(self, frame: ViewFrame, path: np.ndarray) -> None:
        layers = self.layout.layers
        if frame.robot_pose is not None and layers.robot:
            self.robot.position = frame.robot_pose[:3, 3]
            self.robot.wxyz = wxyz_of(frame.robot_pose)
            self.robot.visible = True
            p = frame.robot_pose[:3, 3]
            self._state.robot_position = (float(p[0]), float(p[1]), float(p[2]))
        else:
            self.robot.visible = False
            self._state.robot_position = None
        finite = path[np.all(np.isfinite(path), axis=1)] if len(path) else path
        if layers.path and len(finite) >= 2:
            pts = np.column_stack([finite[:, 0], finite[:, 1], np.full(len(finite), 0.012)])
            self.path.points = np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)
            self.path.visible = True
        else:
            self.path.visible = False
        self._state.path_points = int(len(finite))

    def _update_frustum(self, frame: ViewFrame) -> None:
        if not self.layout.layers.frustum or frame.camera_pose is None:
            self.camera.visible = False
            return
        info = frame.left_info
        if info is not None and info.fy > 0 and info.height > 0:
            key = (info.width, info.height, round(info.fy, 3))
            if key != self._frustum_key:
                self.camera.fov = 2.0 * math.atan(info.height / (2.0 * info.fy))
                self.camera.aspect = info.width / info.height
                self._frustum_key = key
        image = frame.left_image.data if frame.left_image is not None else frame.left_panel
        if image is not None:
            self.camera.image = small_rgb(image, FRUSTUM_IMAGE_WIDTH)
        self.camera.position = frame.camera_pose[:3, 3]
        self.camera.wxyz = wxyz_of(frame.camera_pose)
        self.camera.visible = True

    def update(
        self,
        frame: ViewFrame,
        *,
        history: np.ndarray | None = None,
        path: np.ndarray | None = None,
        lidar_blind: Sequence[bool] = (),
        lidar_only: np.ndarray | None = None,
    ) -> SceneState:
        """Show ``frame``. ``history``: (K, 3) float32 LiDAR points of the previous
        ``layout.lidar.history_s`` seconds (odom); ``path``: (P, 3) robot positions so far
        (NaN rows skipped); ``lidar_blind``: per cylinder, True when the LiDAR does not see it;
        ``lidar_only``: (K, 2) centres of LiDAR clusters no cylinder explains (ringed).
        Everything goes out in one atomic message group."""
        layers = self.layout.layers
        hist = np.zeros((0, 3), np.float32) if history is None else history
        path_arr = np.zeros((0, 3)) if path is None else np.asarray(path, dtype=np.float64)
        with self._lock, self._server.atomic():
            pts = frame.lidar_points
            self._update_points(self.lidar, pts, self._lidar_colors(pts, False), layers.lidar)
            self._update_points(
                self.lidar_history,
                hist,
                self._lidar_colors(hist, True),
                layers.lidar and layers.lidar_history,
            )
            obs = frame.obstacle_points
            colors = self._obstacle_colors(frame) if len(obs) else (0, 0, 0)
            # The engine samples surfaces every ~2 cm (tens of thousands of points): a fixed
            # random subset is enough on screen (a stride would draw stripes), and keeps the
            # semi-transparent cylinder readable.
            if len(obs) > MAX_OBSTACLE_POINTS:
                keep = np.random.default_rng(0).choice(len(obs), MAX_OBSTACLE_POINTS, False)
                keep.sort()
                obs = obs[keep]
                colors = colors if isinstance(colors, tuple) else colors[keep]
            self._update_points(self.obstacle_points, obs, colors, layers.obstacle_points)
            self._update_cylinders(frame, lidar_blind)
            self._update_lidar_only(lidar_only)
            self._update_costmap(frame)
            self._update_robot(frame, path_arr)
            self._update_frustum(frame)
            self.ground_truth.visible = layers.ground_truth and self._gt_count > 0
            self._state.index = frame.index
            self._state.lidar_points = int(len(pts)) if layers.lidar else 0
            self._state.history_points = (
                int(len(hist)) if layers.lidar and layers.lidar_history else 0
            )
            self._state.obstacle_points = int(len(obs)) if layers.obstacle_points else 0
        return self.state()

    def state(self) -> SceneState:
        """A copy of what is on screen."""
        s = self._state
        return SceneState(
            s.index,
            s.lidar_points,
            s.history_points,
            [dict(c) for c in s.cylinders],
            s.obstacle_points,
            s.costmap_layer,
            s.costmap_shape,
            s.robot_position,
            s.path_points,
            s.ground_truth_edges,
        )
