"""World files: the shipped ones load, and every bad field is named in the error."""

from __future__ import annotations

import json

import pytest

from stereoviz.errors import ConfigError
from stereoviz.sim.catalog import CLASS_NAMES, CLASSES, LIDAR_INVISIBLE_CLASSES
from stereoviz.sim.worlds import load_world, parse_world, shipped_worlds

BASE = {"room": {"size": [6, 4]}, "path": {"waypoints": [[-2, 0], [2, 0]]}}


def _with(**kw) -> dict:
    d = json.loads(json.dumps(BASE))
    d.update(kw)
    return d


def test_shipped_worlds_load_and_cover_every_class():
    worlds = shipped_worlds()
    assert {"default", "smoke_glass", "low_obstacles"} <= set(worlds)
    held_out = [n for n in worlds if load_world(n).held_out]
    assert len(held_out) >= 2
    seen = set()
    for name in worlds:
        w = load_world(name)
        assert w.name == name and w.description
        seen |= {o.class_name for o in w.objects}
    assert seen == set(CLASS_NAMES)


def test_class_catalogue_is_the_agreed_one():
    assert CLASS_NAMES == (
        "bottle",
        "book",
        "jug",
        "glass",
        "scissors",
        "smoke",
        "steam",
        "fire",
        "glass_pane",
        "sign",
        "box",
    )
    assert set(LIDAR_INVISIBLE_CLASSES) == {"smoke", "steam", "fire", "glass_pane"}
    lo, hi = CLASSES["bottle"].size_range[1]
    assert 0.22 <= lo < hi <= 0.32  # bottle heights as in the paper's rig


def test_room_shorthand_makes_four_walls_and_defaults():
    w = parse_world(BASE)
    assert len(w.walls) == 4
    assert w.bounds() == (-3.0, -2.0, 3.0, 2.0)
    assert w.floor.material == "wood" and w.ceiling is not None
    assert w.path.at_end == "reverse" and w.path.speed == 0.6


def test_object_position_gets_floor_z():
    w = parse_world(_with(objects=[{"class": "jug", "position": [1, 1]}]))
    assert w.objects[0].position == (1.0, 1.0, 0.0)
    assert w.objects[0].size is None  # drawn from the class range when the scene is built


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        (
            {"objects": [{"class": "bottel", "position": [0, 0]}]},
            r"objects\[0\]\.class: expected one of bottle, book",
        ),
        (
            {"objects": [{"class": "bottle", "position": [0, 0], "size": [0.07]}]},
            r"objects\[0\]\.size: expected a list of 2 numbers",
        ),
        (
            {"objects": [{"class": "bottle", "position": [9, 0]}]},
            r"objects\[0\]\.position: expected inside the walls",
        ),
        (
            {"objects": [{"class": "book", "position": [0, 0], "variant": "flying"}]},
            r"objects\[0\]\.variant: expected one of standing, lying",
        ),
        (
            {"objects": [{"class": "jug", "position": [0, 0], "sensors": ["radar"]}]},
            r"objects\[0\]\.sensors: expected a list of \"camera\"",
        ),
        (
            {"objects": [{"class": "jug", "position": [0, 0], "colour": [1, 0, 0]}]},
            r"objects\[0\]\.colour: unknown field",
        ),
        ({"floor": {"material": "lava"}}, r"floor\.material: expected one of wood"),
        ({"path": {"waypoints": [[0, 0]]}}, r"path\.waypoints: expected a list of at least 2"),
        ({"path": {"waypoints": [[0, 0], [9, 0]]}}, r"path\.waypoints\[1\]: expected inside"),
        (
            {"lighting": {"lights": [{"type": "directional", "direction": [0, 0, 1]}]}},
            r"lighting\.lights\[0\]\.direction: expected a direction pointing down",
        ),
        ({"format": "other/2"}, r"format: expected 'stereoviz-world/1'"),
        ({"room": None}, r"room: expected a room or at least one wall"),
    ],
)
def test_errors_name_the_field(patch, match):
    with pytest.raises(ConfigError, match=match):
        parse_world(_with(**patch), "my.json")


def test_error_names_the_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(_with(objects=[{"class": "x", "position": [0, 0]}])))
    with pytest.raises(ConfigError, match=r"bad\.json: objects\[0\]\.class"):
        load_world(p)
    p.write_text("{not json")
    with pytest.raises(ConfigError, match=r"bad\.json: expected a JSON world file"):
        load_world(p)
    with pytest.raises(ConfigError, match=r"missing\.json: world file not found"):
        load_world(tmp_path / "missing.json")
    with pytest.raises(ConfigError, match=r"world 'nowhere': expected a shipped world"):
        load_world("nowhere")


@pytest.mark.parametrize("name", ["default", "smoke_glass", "low_obstacles"])
def test_robot_never_drives_through_an_object(name):
    import numpy as np

    from stereoviz.sim.robot import Trajectory
    from stereoviz.sim.scene import build_scene

    world = load_world(name)
    scene = build_scene(world, textures=False)
    traj = Trajectory(world.path, 22.0)
    xy = np.array([[traj.state(t).x, traj.state(t).y] for t in np.arange(0.0, 22.0, 0.05)])
    robot_radius = 0.18
    for obj in scene.objects:
        g = obj.ground_truth
        reach = 0.5 * float(np.hypot(g.size[0], g.size[1]))  # the footprint's circumradius
        gap = np.hypot(xy[:, 0] - g.position[0], xy[:, 1] - g.position[1]).min() - reach
        assert gap > robot_radius, f"{name}: drives through object {obj.object_id}"
