"""Generated training worlds: the generator versions (varieties) and what each draws."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from stereoviz.sim.catalog import CLASS_NAMES
from stereoviz.sim.procedural import VARIETIES, random_world

PLUMES_AND_SIGNS = ("smoke", "steam", "fire", "sign")


def worlds(variety: int, n: int = 60):
    return [
        random_world(np.random.default_rng([7, 10, k]), name=f"w{k}", variety=variety)
        for k in range(n)
    ]


def test_variety_1_is_pinned():
    # Measured on the generator before varieties existed (the phase 1-12 datasets and the
    # calibration table): variety 1 must keep drawing these worlds.
    world, view = random_world(np.random.default_rng([0, 10, 0]), name="t")
    assert len(world.objects) == 9 and len(world.furniture) == 1
    assert world.floor.material == "tiles"
    assert world.floor.color == pytest.approx((0.319, 0.197, 0.762))
    assert random_world(np.random.default_rng([0, 10, 0]), name="t", variety=1)[0] == world
    assert (view.x, view.y) != (0.0, 0.0)


def test_variety_2_is_pinned():
    # Measured before variety 3 was added (the phase 13-18 datasets ds3-ds6): variety 3's
    # draws must not shift variety 2's.
    world, view = random_world(np.random.default_rng([0, 10, 0]), name="t", variety=2)
    assert len(world.objects) == 9 and len(world.furniture) == 4
    assert world.floor.material == "tiles"
    assert world.floor.color == pytest.approx((0.53, 0.543, 0.491))
    assert world.floor.tile_m == pytest.approx(0.6365942251086558)
    assert (view.x, view.y, view.yaw) == pytest.approx((-1.29444159, 0.43291152, -3.00201160))
    assert world.objects[0].class_name == "smoke"
    assert world.objects[0].size == pytest.approx((0.4110429093997661, 1.3085713392425498))


def test_variety_2_widens_the_worlds():
    one, two = worlds(1), worlds(2)
    assert VARIETIES == (1, 2, 3)
    n1 = [len(w.objects) for w, _ in one]
    n2 = [len(w.objects) for w, _ in two]
    assert max(n2) <= 18 and np.mean(n2) > np.mean(n1) + 2

    # free-standing furniture: some pieces are not against a wall (v1 puts all 0.4 m from one)
    def free(w):
        x0, y0, x1, y1 = w.bounds()
        hx, hy = (x1 - x0) / 2, (y1 - y0) / 2
        return [
            f
            for f in w.furniture
            if abs(f.position[0]) < hx - 0.5 and abs(f.position[1]) < hy - 0.5
        ]

    assert sum(len(free(w)) for w, _ in one) == 0
    assert sum(len(free(w)) for w, _ in two) >= 20
    for w, view in two:
        for f in free(w):  # at least 1 m clear of the camera, objects clear of it
            assert np.hypot(f.position[0] - view.x, f.position[1] - view.y) > 1.0
            for o in w.objects:
                assert np.hypot(o.position[0] - f.position[0], o.position[1] - f.position[1]) > 0.1
    # floors: more distinct tints per material (terracotta, dark tiles, coloured carpets)
    reds = [w.floor.color for w, _ in two if w.floor.material == "tiles"]
    assert any(c[0] > c[2] + 0.15 for c in reds)


def test_variety_2_draws_hard_classes_twice_as_often():
    counts = Counter(o.class_name for w, _ in worlds(2, 150) for o in w.objects)
    assert set(counts) == set(CLASS_NAMES)
    easy = np.mean([counts[c] for c in PLUMES_AND_SIGNS])
    hard = np.mean([counts[c] for c in CLASS_NAMES if c not in PLUMES_AND_SIGNS])
    assert 1.6 < hard / easy < 2.6  # weights 1 : 0.5 (placement can drop a few large ones)
    flat = Counter(o.class_name for w, _ in worlds(1, 150) for o in w.objects)
    easy1 = np.mean([flat[c] for c in PLUMES_AND_SIGNS])
    hard1 = np.mean([flat[c] for c in CLASS_NAMES if c not in PLUMES_AND_SIGNS])
    assert hard1 / easy1 < 1.3


def test_variety_3_widens_variety_2():
    two, three = worlds(2, 150), worlds(3, 150)
    n2 = [len(w.objects) for w, _ in two]
    n3 = [len(w.objects) for w, _ in three]
    assert max(n3) <= 22 and np.mean(n3) > np.mean(n2) + 1.5
    # finer floor tiles, finely tiled walls, a wider ambient range
    assert min(w.floor.tile_m for w, _ in two) >= 0.6
    assert any(w.floor.tile_m < 0.5 for w, _ in three)
    assert not any(wall.surface.tile_m for w, _ in two for wall in w.walls)
    fine = [w for w, _ in three if any(wall.surface.tile_m for wall in w.walls)]
    assert fine and all(0.2 <= wall.surface.tile_m <= 0.6 for w in fine for wall in w.walls)
    amb2 = [w.ambient for w, _ in two]
    amb3 = [w.ambient for w, _ in three]
    assert min(amb2) >= 0.2 and max(amb2) <= 0.55
    assert min(amb3) < 0.2 and max(amb3) > 0.55

    # more objects off the camera's axis: bearing from the view, relative to its yaw
    def bearings(ws):
        out = []
        for w, v in ws:
            for o in w.objects:
                b = np.arctan2(o.position[1] - v.y, o.position[0] - v.x) - v.yaw
                out.append(abs((b + np.pi) % (2 * np.pi) - np.pi))
        return np.array(out)

    b2, b3 = bearings(two), bearings(three)
    assert np.mean((b3 > 0.6) & (b3 < 0.75)) > np.mean((b2 > 0.6) & (b2 < 0.75)) + 0.02

    # sizes jittered further beyond the catalogue's range (±20 %, not ±10 %)
    def spread(ws):
        return np.ptp([o.size[-1] for w, _ in ws for o in w.objects if o.class_name == "bottle"])

    assert spread(three) > spread(two)


def test_unknown_variety():
    with pytest.raises(ValueError, match=r"variety: expected one of \(1, 2, 3\); found 4"):
        random_world(np.random.default_rng(0), variety=4)
