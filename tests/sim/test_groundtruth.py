"""True 2-D boxes match the rendered pixels; occlusion and truncation are measured."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.sim.groundtruth import VISIBLE_ALPHA, object_boxes
from stereoviz.sim.render import render_view
from stereoviz.sim.robot import RobotState
from stereoviz.sim.scene import build_scene

# Seen from the left camera at (0.1, 0.1, 0.55) looking along +x:
# 1: a box whose front face (x = 3.0) spans y -0.2…0.4  → image columns 272…367 (Z = 2.9)
# 2: a box behind it, face x = 5.0, y 0.15…0.75 → columns 259…314 (Z = 4.9): only the strip
#    258.5…271.9 shows beside box 1, i.e. 13.4 of its 56.3 columns → occlusion 0.762
# 3: a box far to the left (bearing ~60°): cut by the image border
# 4: a smoke column at x = 2, y = -1.2
# 5: a glass pane at x = 1.5, y -0.75…-0.05, and 6: a bottle seen through it
OBJECTS = [
    {"class": "box", "position": [3.1, 0.1], "size": [0.2, 0.6, 1.2]},
    {"class": "box", "position": [5.1, 0.45], "size": [0.2, 0.6, 1.2]},
    {"class": "box", "position": [2.0, 1.6], "size": [0.4, 0.4, 1.2]},
    {"class": "smoke", "position": [2.0, -1.2], "size": [0.5, 1.5]},
    {"class": "glass_pane", "position": [1.5, -0.4], "size": [0.7, 0.01, 1.0]},
    {"class": "bottle", "position": [2.4, -0.35], "size": [0.08, 0.3]},
]


@pytest.fixture(scope="module")
def view(world_factory, exact_rig):
    scene = build_scene(world_factory(OBJECTS), textures=False)
    pose = RobotState(0, 0, 0, 0, 0).matrix() @ exact_rig.optical_pose("left", true=True)
    res = render_view(scene, exact_rig.camera, pose, shade=False, time_s=2.0)
    boxes = {b.object_id: b for b in object_boxes(scene, res, exact_rig.camera, pose, time_s=2.0)}
    return scene, res, boxes


def _extent(mask: np.ndarray) -> tuple[float, float, float, float]:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))


def test_boxes_are_the_visible_pixels_extent(view):
    _, res, boxes = view
    assert set(boxes) == {1, 2, 3, 4, 5, 6}
    for oid in (1, 2, 3):
        assert boxes[oid].box == _extent(res.ids == oid)
    # the pane is glass, its base rail opaque: both count
    assert boxes[5].box == _extent((res.glass_ids == 5) | (res.ids == 5))
    assert (res.glass_ids == 5).sum() > (res.ids == 5).sum() > 0
    # pixel-edge coordinates: box 1's pixel centres 272…367 give x1 = 272, x2 = 368
    assert boxes[1].box[0] == 272.0 and boxes[1].box[2] == 368.0
    assert boxes[1].class_name == "box" and boxes[4].class_name == "smoke"


def test_occlusion_fraction(view):
    _, _, boxes = view
    assert boxes[1].occlusion == pytest.approx(0.0, abs=0.01)
    assert boxes[2].occlusion == pytest.approx(1 - 13.4 / 56.3, abs=0.03)
    assert boxes[2].box[2] == 272.0  # its visible part ends where box 1 starts
    # the bottle behind the glass pane is not hidden by it
    assert boxes[6].occlusion == pytest.approx(0.0, abs=0.01)


def test_truncation_at_the_border(view):
    _, _, boxes = view
    assert boxes[3].box[0] == 0.0
    assert boxes[3].extra["truncated"] == 1.0
    assert boxes[1].extra["truncated"] == 0.0
    # truncation is not occlusion: the part outside the image is not counted as hidden
    assert boxes[3].occlusion == pytest.approx(0.0, abs=0.01)


def test_volume_box_from_its_alpha(view):
    _, res, boxes = view
    layer = next(lay for lay in res.volumes if lay.object_id == 4)
    y0, _, x0, _ = layer.rect
    x1, yy1, x2, yy2 = _extent(layer.alpha > VISIBLE_ALPHA)
    assert boxes[4].box == (x0 + x1, y0 + yy1, x0 + x2, y0 + yy2)
    assert np.isnan(boxes[4].extra["depth_m"])
    assert boxes[1].extra["depth_m"] == pytest.approx(2.9, abs=1e-4)


def test_min_pixels_drops_tiny_objects(view, exact_rig):
    scene, res, _ = view
    pose = RobotState(0, 0, 0, 0, 0).matrix() @ exact_rig.optical_pose("left", true=True)
    big = object_boxes(scene, res, exact_rig.camera, pose, time_s=2.0, min_pixels=10**5)
    assert big == []
