"""Layout files: the shipped ones load, every field is validated by name, save round-trips."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stereoviz.errors import ConfigError
from stereoviz.ui.layout import (
    CostmapConfig,
    Layout,
    load_layout,
    parse_layout,
    save_layout,
    shipped_layouts_dir,
)


@pytest.mark.parametrize("name", ["default", "compare", "costmap"])
def test_shipped_layouts_load(name: str) -> None:
    layout = load_layout(shipped_layouts_dir() / f"{name}.json")
    assert layout.name == name
    assert layout.costmap.layer in ("lidar", "stereo", "fused", "diff")


def test_shipped_layouts_differ_where_they_should() -> None:
    d = load_layout(shipped_layouts_dir() / "default.json")
    c = load_layout(shipped_layouts_dir() / "compare.json")
    m = load_layout(shipped_layouts_dir() / "costmap.json")
    assert c.lidar.color_by == "source" and c.layers.lidar_history and c.costmap.layer == "diff"
    assert "comparison" in c.panel.expanded
    assert m.costmap.opacity == 0.9 and not m.layers.cylinders and "costmap" in m.panel.expanded
    assert d.layers.cylinders and d.costmap.layer == "fused"


def test_empty_document_is_all_defaults() -> None:
    assert parse_layout({}) == Layout()


def test_partial_section_keeps_other_defaults() -> None:
    layout = parse_layout({"costmap": {"inflation_radius": 1.25}})
    assert layout.costmap == CostmapConfig(inflation_radius=1.25)


@pytest.mark.parametrize(
    ("doc", "pattern"),
    [
        (
            {"layers": {"lidar": "yes"}},
            r"x\.json: field 'layers\.lidar': expected true or false, found \"yes\"",
        ),
        ({"layers": {"lidr": True}}, r"unknown field 'layers\.lidr'; expected one of lidar, "),
        ({"costmap": {"layer": "global"}}, r"field 'costmap\.layer': expected one of \"lidar\""),
        (
            {"costmap": {"opacity": 1.5}},
            r"field 'costmap\.opacity': expected a number in \[0, 1\], found 1\.5",
        ),
        (
            {"costmap": {"inflation_radius": True}},
            r"field 'costmap\.inflation_radius': expected a number",
        ),
        (
            {"costmap": {"min_obstacle_height": 1.0, "max_obstacle_height": 0.5}},
            r"field .costmap\.max_obstacle_height.: expected a height above costmap\.min_obs",
        ),
        (
            {"colors": {"lidar": "red"}},
            r"field 'colors\.lidar': expected a colour \"#rrggbb\", found \"red\"",
        ),
        ({"colors": {"classes": {"person": "#12345"}}}, r"field 'colors\.classes\.person'"),
        (
            {"camera": {"position": [1, 2]}},
            r"field 'camera\.position': expected a list of 3 numbers",
        ),
        ({"camera": {"look_at": [1, "a", 2]}}, r"field 'camera\.look_at\[1\]'"),
        ({"panel": {"expanded": ["timeline", "nope"]}}, r"field 'panel\.expanded\[1\]'"),
        (
            {"panel": {"playback_speed": 3.0}},
            r"field 'panel\.playback_speed': expected one of 0\.25, 0\.5, 1, 2, 4",
        ),
        (
            {"topics": {"lidar": "scan"}},
            r"field 'topics\.lidar': expected a topic name starting with '/'",
        ),
        (
            {"topics": {"left_img": "/a"}},
            r"unknown field 'topics\.left_img'; expected one of left_image",
        ),
        ({"version": 2}, r"field 'version': expected 1, found 2"),
        ({"extra": 1}, r"unknown field 'extra'"),
        ([1, 2], r"field '\(top level\)': expected a JSON object"),
        ({"lidar": []}, r"field 'lidar': expected a JSON object, found \[\]"),
    ],
)
def test_bad_fields_are_named(doc: object, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        parse_layout(doc, source="x.json")


def test_save_then_load_round_trips(tmp_path: Path) -> None:
    layout = parse_layout(
        {
            "name": "mine",
            "topics": {"lidar": "/front/scan"},
            "colors": {"classes": {"bottle": "#00FF00"}},
            "camera": {"position": [1, 2, 3], "look_at": [0, 0, 0], "fov_deg": 40},
            "panel": {"expanded": ["plot"], "playback_speed": 0.25},
            "costmap": {"layer": "stereo", "cost_scaling_factor": 7.5},
        }
    )
    path = save_layout(layout, tmp_path / "sub" / "mine.json")
    assert load_layout(path) == layout
    data = json.loads(path.read_text())
    assert data["version"] == 1
    assert data["colors"]["classes"] == {"bottle": "#00ff00"}  # normalised to lower case
    assert [p.name for p in path.parent.iterdir()] == ["mine.json"]  # no temp file left


def test_load_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"missing\.json: layout file not found"):
        load_layout(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"layers": {\n  "lidar": tru }}')
    with pytest.raises(ConfigError, match=r"bad\.json: not valid JSON at line 2 column"):
        load_layout(bad)
    wrong = tmp_path / "wrong.json"
    wrong.write_text('{"lidar": {"color_by": "intensity"}}')
    with pytest.raises(ConfigError, match=r"wrong\.json: field 'lidar\.color_by'"):
        load_layout(wrong)
