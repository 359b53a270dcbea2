"""The scene keeps its handles: one atomic update per step, pools that only grow, exact poses."""

from __future__ import annotations

import contextlib
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from stereoviz.types import GroundTruthObject
from stereoviz.ui.frame import ViewFrame
from stereoviz.ui.layout import LayersConfig, Layout, LidarConfig
from stereoviz.ui.palette import class_color, height_colors
from stereoviz.ui.scene import SceneView
from stereoviz.ui.shapes import ground_truth_segments, label_text, upsampled_texture, wxyz_of


def yaw_pose(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    t[:3, 3] = (x, y, z)
    return t


def make_frame(build: SimpleNamespace, index: int, cylinders: list, **kw: object) -> ViewFrame:
    lidar = np.array([[1.0, 0.0, 0.25], [2.0, 1.0, 0.25], [3.0, -1.0, 0.25]], dtype=np.float32)
    return ViewFrame(
        index=index,
        stamp_ns=index * 100_000_000,
        processed=True,
        lidar_points=lidar,
        robot_pose=yaw_pose(0.5 * index, 0.0, 0.0),
        camera_pose=yaw_pose(0.5 * index, 0.0, 0.0, 0.55),
        left_image=build.image(),
        left_info=build.camera_info(),
        cylinders=tuple(cylinders),
        **kw,
    )


def node_count(server: object) -> int:
    return len(server.scene._handle_from_node_name)  # type: ignore[attr-defined]


def test_cylinders_are_pooled_and_placed(server: object, build: SimpleNamespace) -> None:
    view = SceneView(server, Layout())
    two = [
        build.cylinder(2.0, 1.0, 0.25, 1.2, "bottle"),
        build.cylinder(4.0, -1.0, 0.1, 0.3, "book"),
    ]
    state = view.update(make_frame(build, 0, two))
    assert [c["label"] for c in state.cylinders] == ["bottle", "book"]
    h0 = server.scene.get_handle_by_name("/stereo/cylinders/0")
    # viser's cylinder is centred on its position; ours stands on the floor.
    np.testing.assert_allclose(h0.position, (2.0, 1.0, 0.6))
    assert h0.radius == 0.25 and h0.height == 1.2 and h0.visible
    assert tuple(h0.color) == class_color("bottle")
    assert h0.opacity == pytest.approx(0.45)
    nodes = node_count(server)

    view.update(make_frame(build, 1, two[:1]))
    assert node_count(server) == nodes  # nothing added for a smaller frame
    assert not server.scene.get_handle_by_name("/stereo/cylinders/1").visible
    assert not server.scene.get_handle_by_name("/stereo/labels/1").visible
    for i in range(2, 12):
        view.update(make_frame(build, i, two))
    assert node_count(server) == nodes  # ... nor for any later frame of the same size

    three = [*two, build.cylinder(6.0, 0.0)]
    view.update(make_frame(build, 12, three))
    assert node_count(server) == nodes + 2  # one cylinder and one label more, once
    assert server.scene.get_handle_by_name("/stereo/cylinders/2").visible


def test_one_atomic_group_per_step(
    server: object, build: SimpleNamespace, monkeypatch: pytest.MonkeyPatch
) -> None:
    view = SceneView(server, Layout())
    calls = []
    real = server.atomic

    @contextlib.contextmanager
    def counting():  # type: ignore[no-untyped-def]
        calls.append(1)
        with real():
            yield

    monkeypatch.setattr(server, "atomic", counting)
    view.update(make_frame(build, 0, [build.cylinder(2.0, 0.0)]))
    assert len(calls) == 1


def test_labels_carry_class_depth_and_size(server: object, build: SimpleNamespace) -> None:
    view = SceneView(server, Layout())
    frame = make_frame(
        build, 0, [build.cylinder(2.0, 1.0, 0.25, 1.2)], estimates=(build.estimate(3.21, 0.5, 1.2),)
    )
    view.update(frame, lidar_blind=[True])
    label = server.scene.get_handle_by_name("/stereo/labels/0")
    assert label.text == "bottle · 3.2 m\n0.50×1.20 m · LiDAR-blind"
    np.testing.assert_allclose(label.position, (2.0, 1.0, 1.25))
    rings = server.scene.get_handle_by_name("/stereo/lidar_blind")
    assert rings.visible
    # The ring around the LiDAR-blind obstacle: radius + 8 cm around its centre.
    r = np.linalg.norm(rings.points[:, 0, :2] - np.array([2.0, 1.0]), axis=1)
    np.testing.assert_allclose(r, 0.33, atol=1e-5)


def test_label_text() -> None:
    assert label_text("jug", 1.234, 0.15, 0.25) == "jug · 1.2 m\n0.15×0.25 m"
    assert label_text("", None, 0.4, 1.0, True) == "object\n0.40×1.00 m · LiDAR-blind"


def test_lidar_points_and_colours(server: object, build: SimpleNamespace) -> None:
    layout = Layout()
    view = SceneView(server, layout)
    frame = make_frame(build, 0, [])
    state = view.update(frame, history=np.zeros((5, 3), np.float32))
    scan = server.scene.get_handle_by_name("/lidar/scan")
    assert state.lidar_points == 3 and scan.visible
    np.testing.assert_allclose(scan.points, frame.lidar_points, atol=2e-3)  # float16 on the wire
    np.testing.assert_array_equal(scan.colors, height_colors(frame.lidar_points[:, 2], 0.0, 2.0))
    assert state.history_points == 0  # history is off in the default layout

    src = replace(
        layout, lidar=LidarConfig(color_by="source"), layers=LayersConfig(lidar_history=True)
    )
    view.apply_layout(src)
    state = view.update(frame, history=np.ones((5, 3), np.float32))
    np.testing.assert_array_equal(scan.colors[0], (232, 69, 60))  # colors.lidar "#e8453c"
    assert state.history_points == 5
    assert server.scene.get_handle_by_name("/lidar/history").visible


def test_layers_off_hide_everything(server: object, build: SimpleNamespace) -> None:
    off = LayersConfig(**{k: False for k in LayersConfig.__dataclass_fields__})
    view = SceneView(server, replace(Layout(), layers=off))
    state = view.update(make_frame(build, 3, [build.cylinder(2.0, 0.0)]), path=np.ones((4, 3)))
    for name in (
        "/lidar/scan",
        "/stereo/cylinders/0",
        "/robot",
        "/robot_path",
        "/camera",
        "/floor_grid",
    ):
        handle = server.scene.get_handle_by_name(name)
        assert handle is None or not handle.visible, name
    assert state.cylinders == [] and state.lidar_points == 0 and state.robot_position is None


def test_robot_path_and_frustum(server: object, build: SimpleNamespace) -> None:
    view = SceneView(server, Layout())
    frame = replace(make_frame(build, 0, []), robot_pose=yaw_pose(1.0, 2.0, math.pi / 2))
    path = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [np.nan, np.nan, np.nan], [1.0, 2.0, 0.0]])
    state = view.update(frame, path=path)
    robot = server.scene.get_handle_by_name("/robot")
    np.testing.assert_allclose(robot.position, (1.0, 2.0, 0.0))
    np.testing.assert_allclose(
        robot.wxyz, (math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)), atol=1e-9
    )
    assert state.path_points == 3  # the NaN sample is skipped
    segs = server.scene.get_handle_by_name("/robot_path").points
    assert segs.shape == (2, 2, 3)
    np.testing.assert_allclose(segs[1], [[0.5, 0.0, 0.012], [1.0, 2.0, 0.012]], atol=1e-6)
    cam = server.scene.get_handle_by_name("/camera")
    assert cam.visible
    assert cam.fov == pytest.approx(2 * math.atan(240 / 460))
    assert cam.aspect == pytest.approx(640 / 480)
    assert cam.image.shape == (240, 320, 3)  # the left image, downscaled for the frustum


def test_wxyz_of() -> None:
    np.testing.assert_allclose(wxyz_of(np.eye(4)), (1, 0, 0, 0))
    np.testing.assert_allclose(wxyz_of(yaw_pose(0, 0, math.pi)), (0, 0, 0, 1), atol=1e-12)


def test_ground_truth_wireframes(server: object) -> None:
    box = GroundTruthObject(
        1,
        "box",
        "odom",
        np.array([1.0, 2.0, 0.1]),
        np.array([0, 0, 0, 1.0]),
        np.array([0.4, 0.2, 0.2]),
        "box",
        False,
    )
    cyl = GroundTruthObject(
        2,
        "bottle",
        "odom",
        np.array([3.0, 0.0, 0.15]),
        np.array([0, 0, 0, 1.0]),
        np.array([0.07, 0.07, 0.3]),
        "cylinder",
        True,
    )
    segs = ground_truth_segments([box])
    assert segs.shape == (12, 2, 3)
    np.testing.assert_allclose(segs[:, :, 2].min(), 0.0, atol=1e-6)
    np.testing.assert_allclose(segs[:, :, 2].max(), 0.2, atol=1e-6)
    np.testing.assert_allclose(segs[:, :, 0].min(), 0.8, atol=1e-6)
    assert ground_truth_segments([cyl]).shape == (24 + 24 + 4, 2, 3)
    view = SceneView(server, Layout())
    view.set_ground_truth([box, cyl])
    handle = server.scene.get_handle_by_name("/ground_truth")
    assert handle.visible and handle.points.shape == (64, 2, 3)


def test_upsampled_texture_keeps_cells_square() -> None:
    small = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    big = upsampled_texture(small, min_size=12)
    assert big.shape == (8, 12, 4)
    np.testing.assert_array_equal(big[::4, ::4], small)
    assert upsampled_texture(np.zeros((600, 600, 4), np.uint8)).shape == (600, 600, 4)


def test_costmap_texture_is_cropped_and_placed_on_its_cells(
    server: object, build: SimpleNamespace
) -> None:
    from stereoviz.pipeline.costmap import GridSpec

    view = SceneView(server, Layout())
    grid = GridSpec(0.5, 8, 4, -1.0, -1.0)
    costs = np.zeros((4, 8), dtype=np.uint8)
    costs[1, 5], costs[1, 6] = 254, 253
    frame = replace(make_frame(build, 0, []), costmaps={"fused": costs}, grid=grid)
    state = view.update(frame)
    assert state.costmap_layer == "fused" and state.costmap_shape == (4, 8)
    tex = server.scene.get_handle_by_name("/costmap")
    assert tex.visible
    # Only cells (row 1, columns 5-6) go out: 1.0 x 0.5 m centred on them.
    assert (tex.render_width, tex.render_height) == (1.0, 0.5)
    np.testing.assert_allclose(tex.position, (2.0, -0.25, 0.003))
    img = tex.image
    assert img.shape[0] * 2 == img.shape[1]  # two cells wide, one high, upsampled alike
    np.testing.assert_array_equal(img[0, 0], (255, 0, 255, 114))  # lethal, at opacity 0.45
    np.testing.assert_array_equal(img[0, -1], (0, 255, 255, 114))  # inscribed
    view.update(replace(frame, costmaps={"fused": np.zeros((4, 8), np.uint8)}))
    assert not tex.visible  # all free: nothing drawn


def test_diff_layer_uses_source_colours(server: object, build: SimpleNamespace) -> None:
    from stereoviz.pipeline.costmap import GridSpec

    layout = Layout()
    view = SceneView(
        server, replace(layout, costmap=replace(layout.costmap, layer="diff", opacity=1.0))
    )
    diff = np.zeros((2, 2), dtype=np.uint8)
    diff[0, 0], diff[1, 1] = 1, 2  # stereo only, LiDAR only
    frame = replace(make_frame(build, 0, []), costmaps={"diff": diff}, grid=GridSpec(1.0, 2, 2))
    view.update(frame)
    img = server.scene.get_handle_by_name("/costmap").image
    np.testing.assert_array_equal(img[0, 0], (216, 27, 96, 255))  # colors.lidar_invisible
    np.testing.assert_array_equal(img[-1, -1], (232, 69, 60, 255))  # colors.lidar
