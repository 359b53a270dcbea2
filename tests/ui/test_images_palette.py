"""Panel images with boxes, and the viewer's colours (RViz costmap palette, classes, height)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from stereoviz.ui.images import annotate, box_caption, estimate_for, placeholder
from stereoviz.ui.palette import (
    class_color,
    costmap_rgba,
    diff_rgba,
    height_colors,
    hex_to_rgb,
    rgb_to_hex,
)


def test_annotate_draws_boxes_in_class_colour(build: SimpleNamespace) -> None:
    img = np.full((480, 640, 3), 100, dtype=np.uint8)
    det = build.detection((100.0, 100.0, 150.0, 200.0), "bottle", 0.87)
    est = build.estimate(3.2, 0.07, 0.3)
    out = annotate(img, [det], [est], "left", width=320)
    assert out.shape == (240, 320, 3) and img.max() == 100  # input untouched
    # The box's left edge, at half scale: x = 50, y = 50…100.
    assert tuple(out[75, 50]) == class_color("bottle")
    assert tuple(out[75, 62]) == (100, 100, 100)  # inside the box: the image


def test_captions_and_matching(build: SimpleNamespace) -> None:
    est = build.estimate(3.21, 0.07, 0.3)
    left = build.detection((100.0, 100.0, 150.0, 200.0))
    right = build.detection((80.0, 100.0, 130.0, 200.0))
    other = build.detection((300.0, 100.0, 350.0, 200.0))
    assert estimate_for(left, [est], "left") is est
    assert estimate_for(right, [est], "right") is est
    assert estimate_for(other, [est], "left") is None
    assert box_caption(left, est) == "bottle 0.87 | 3.2 m | 0.07x0.30 m"
    assert box_caption(other, None) == "bottle 0.87"
    assert placeholder("no image").shape == (270, 480, 3)


def test_class_colours_are_stable() -> None:
    assert class_color("person") == (214, 39, 40)
    assert class_color("jug") == class_color("jug")
    assert class_color("jug", {"jug": "#010203"}) == (1, 2, 3)
    assert rgb_to_hex(hex_to_rgb("#a0b1c2")) == "#a0b1c2"
    with pytest.raises(ValueError, match="expected '#rrggbb'"):
        hex_to_rgb("red")


def test_height_colours_clamp_to_the_ends() -> None:
    c = height_colors(np.array([-1.0, 0.0, 2.0, 5.0]), 0.0, 2.0)
    assert c.shape == (4, 3) and c.dtype == np.uint8
    np.testing.assert_array_equal(c[0], c[1])
    np.testing.assert_array_equal(c[2], c[3])
    assert c[1][2] > c[1][0]  # turbo: blue-ish at the floor
    assert c[2][0] > c[2][2]  # red-ish at the top


def test_costmap_texture_uses_rviz_palette() -> None:
    costs = np.array([[0, 254, 253], [255, 128, 1]], dtype=np.uint8)
    rgba = costmap_rgba(costs)
    assert rgba.shape == (2, 3, 4)
    assert rgba[0, 0, 3] == 0  # free: transparent
    np.testing.assert_array_equal(rgba[0, 1], (255, 0, 255, 255))  # lethal: magenta
    np.testing.assert_array_equal(rgba[0, 2], (0, 255, 255, 255))  # inscribed: cyan
    np.testing.assert_array_equal(rgba[1, 0], (0x70, 0x89, 0x86, 255))  # unknown: grey
    half = costmap_rgba(costs, 0.5)
    assert half[0, 1, 3] == 127 and half[0, 0, 3] == 0


def test_diff_texture() -> None:
    rgba = diff_rgba(np.array([[0, 1, 2, 3]], dtype=np.uint8), 1.0, (1, 2, 3), (4, 5, 6), (7, 8, 9))
    np.testing.assert_array_equal(
        rgba[0], [(0, 0, 0, 0), (1, 2, 3, 255), (4, 5, 6, 255), (7, 8, 9, 255)]
    )
