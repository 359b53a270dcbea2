"""Small worlds built in code for the simulator tests."""

from __future__ import annotations

import pytest

from stereoviz.sim.rig import CalibrationError, PinholeCamera, RigConfig
from stereoviz.sim.worlds import World, parse_world


def make_world(
    objects: list[dict],
    *,
    room=(20.0, 20.0),
    lights=None,
    ambient=0.5,
    waypoints=((0.0, 0.0), (2.0, 0.0)),
    **extra,
) -> World:
    """A plain room (concrete floor, painted walls) holding ``objects``."""
    data = {
        "name": "test",
        "seed": 5,
        "room": {"size": list(room), "height": 3.0},
        "floor": {"material": "concrete", "color": [0.5, 0.5, 0.5]},
        "wall_material": {"material": "paint", "color": [0.8, 0.8, 0.8]},
        "lighting": {
            "ambient": ambient,
            "lights": lights
            if lights is not None
            else [{"type": "point", "position": [1.0, 0.0, 2.5], "intensity": 0.6}],
        },
        "objects": objects,
        "path": {"waypoints": [list(p) for p in waypoints], "at_end": "stop"},
    }
    data.update(extra)
    return parse_world(data, "<test>")


@pytest.fixture(scope="session")
def world_factory():
    return make_world


@pytest.fixture(scope="session")
def exact_rig() -> RigConfig:
    """The default rig without calibration error (B = 0.2 m, fx = 460)."""
    return RigConfig(calibration=CalibrationError.none(0.2))


@pytest.fixture(scope="session")
def small_rig() -> RigConfig:
    """A 160 × 120 rig (fx = 115) so recording tests render fast."""
    cam = PinholeCamera(width=160, height=120, fx=115.0, fy=115.0, cx=79.5, cy=59.5)
    return RigConfig(camera=cam)
