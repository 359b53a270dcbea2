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


def test_variety_2_widens_the_worlds():
    one, two = worlds(1), worlds(2)
    assert VARIETIES == (1, 2)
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


def test_unknown_variety():
    with pytest.raises(ValueError, match=r"variety: expected one of \(1, 2\); found 3"):
        random_world(np.random.default_rng(0), variety=3)
