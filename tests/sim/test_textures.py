"""Procedural textures: tileable, finite, in range, and the same for the same seed."""

from __future__ import annotations

import numpy as np
import pytest

from stereoviz.sim import textures as tx
from stereoviz.sim.materials import ENV_MATERIALS, TextureBank, environment_surface

GENERATORS = {
    "wood": lambda r: tx.wood_floor(r, (0.5, 0.35, 0.2), size=200, planks=12),
    "tiles": lambda r: tx.tiles(r, (0.8, 0.8, 0.75), (0.6, 0.6, 0.6), size=130, n=3),
    "concrete": lambda r: tx.concrete(r, (0.6, 0.6, 0.6), size=64),
    "carpet": lambda r: tx.carpet(r, (0.3, 0.3, 0.4), size=64),
    "paint": lambda r: tx.paint(r, (0.9, 0.9, 0.85), size=64),
    "cardboard": lambda r: tx.cardboard(r, (0.6, 0.45, 0.3), size=64),
    "label": lambda r: tx.bottle_label(r, (0.2, 0.4, 0.8)),
    "cover": lambda r: tx.book_cover(r, (0.7, 0.1, 0.1)),
    "pages": lambda r: tx.page_edges(r, size=64),
}


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_generators_are_deterministic_and_in_range(name):
    a = GENERATORS[name](np.random.default_rng(3))
    b = GENERATORS[name](np.random.default_rng(3))
    assert a.dtype == np.float32 and a.ndim == 3 and a.shape[2] == 3
    assert np.all(np.isfinite(a)) and a.min() >= 0.0 and a.max() <= 1.0
    assert np.array_equal(a, b)  # also catches rows left uninitialised
    assert a.std() > 0.005  # textured, not flat


@pytest.mark.parametrize("kind", tx.SIGN_KINDS)
def test_sign_faces(kind):
    face = tx.sign_face(kind)
    assert face.shape == (256, 384, 3) and face.std() > 0.1


def test_fractal_noise_tiles_and_is_normalised():
    n = tx.fractal_noise(np.random.default_rng(0), 64, beta=2.0)
    assert n.mean() == pytest.approx(0.0, abs=1e-5) and n.std() == pytest.approx(1.0, abs=1e-4)
    # periodic: the jump across the seam is like any neighbouring step
    seam = np.abs(n[:, 0] - n[:, -1]).mean()
    inner = np.abs(np.diff(n, axis=1)).mean()
    assert seam < 2 * inner


def test_sampling_picks_mip_level_and_wraps():
    img = np.zeros((8, 8, 3), np.float32)
    img[:, 4:] = 1.0  # right half white
    tex = tx.make_texture("t", img, min_size=2)
    assert [lv.shape[0] for lv in tex.levels] == [8, 4, 2]
    u = np.array([0.1, 0.9, 1.9, -0.1])
    v = np.full(4, 0.5)
    fine = tx.sample(tex, u, v, np.full(4, 1 / 8))
    assert fine[:, 0].tolist() == [0.0, 1.0, 1.0, 1.0]  # 1.9 and -0.1 wrap to 0.9
    coarse = tx.sample(tex, u, v, np.full(4, 1.0))  # footprint = whole tile: coarsest level
    assert np.all((coarse > 0.0) & (coarse < 1.0))


def test_environment_materials_and_lazy_bank():
    bank = TextureBank()
    for m in ENV_MATERIALS:
        s = environment_surface(bank, m, (0.5, 0.5, 0.5), np.random.default_rng(1))
        assert s.textures[0] == len(bank.textures) - 1
    off = TextureBank(enabled=False)
    calls = []
    off.add("x", lambda: calls.append(1) or np.zeros((4, 4, 3), np.float32))
    assert calls == [] and off.textures[0].levels[0].shape == (1, 1, 3)
