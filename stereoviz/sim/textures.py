"""Procedural texture images and their sampling.

Every texture is a tileable RGB image, float32 in 0…1, generated once per world from a seeded
``numpy.random.Generator`` (so a world renders identically every time) and stored with a small mip
pyramid. The renderer maps each hit point to texture coordinates ``(u, v)`` (1 unit = one tile)
and samples the pyramid level whose texel matches the pixel's footprint, which keeps distant
floors from shimmering (aliasing noise also costs JPEG bytes).

Generators return ``(H, W, 3) float32`` images; row 0 is the *top* of the texture (``v = 1``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Texture:
    """A mip pyramid: ``levels[0]`` is (H, W, 3) float32 0…1, each next level half the size."""

    name: str
    levels: tuple[np.ndarray, ...]

    @property
    def size(self) -> int:
        return int(self.levels[0].shape[1])


def make_texture(name: str, image: np.ndarray, min_size: int = 4) -> Texture:
    """Wrap an (H, W, 3) image (float 0…1 or uint8) into a :class:`Texture` with mips."""
    img = np.asarray(image)
    if img.dtype == np.uint8:
        img = img.astype(np.float32) / 255.0
    img = np.ascontiguousarray(np.clip(img, 0.0, 1.0), dtype=np.float32)
    levels = [img]
    while min(levels[-1].shape[:2]) >= 2 * min_size:
        levels.append(cv2.pyrDown(levels[-1], borderType=cv2.BORDER_WRAP))
    return Texture(name, tuple(levels))


def sample(tex: Texture, u: np.ndarray, v: np.ndarray, footprint_tiles: np.ndarray) -> np.ndarray:
    """Sample ``tex`` at tile coordinates, wrapping (textures tile).

    ``u``, ``v``: (N,) float, 1 unit = the whole texture, ``v`` up. ``footprint_tiles``: (N,) the
    pixel's footprint in the same units; it picks the mip level whose texel is closest to it,
    and the nearest texel of that level is returned (the level is already prefiltered, so this
    costs a fifth of a bilinear lookup and looks the same after the lens blur).
    Returns (N, 3) float32.
    """
    n_levels = len(tex.levels)
    size0 = tex.levels[0].shape[1]
    lev = np.log2(np.maximum(footprint_tiles * size0, 1e-6))
    lev = np.clip(np.floor(lev + 0.5), 0, n_levels - 1).astype(np.int8)
    present = np.unique(lev) if n_levels > 1 else np.zeros(1, dtype=np.int8)
    if present.size == 1:
        return _nearest(tex, int(present[0]), u, v)
    out = np.empty((u.shape[0], 3), dtype=np.float32)
    for level in present:
        sel = np.flatnonzero(lev == level)
        out[sel] = _nearest(tex, int(level), u[sel], v[sel])
    return out


def _nearest(tex: Texture, level: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    img = tex.levels[level]
    h, w = img.shape[:2]
    x = ((u % 1.0) * w).astype(np.int32)
    y = ((1.0 - v % 1.0) * h).astype(np.int32)
    np.clip(x, 0, w - 1, out=x)
    np.clip(y, 0, h - 1, out=y)
    return np.take(img.reshape(-1, 3), y * w + x, axis=0)


# --------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------


def fractal_noise(rng: np.random.Generator, size: int, beta: float = 2.0, aniso=(1.0, 1.0)):
    """Tileable (size, size) float32 noise with a 1/f^beta spectrum, normalised to mean 0, std 1.

    Built in the frequency domain, so it tiles exactly. ``aniso`` stretches the spectrum
    (e.g. ``(1, 8)`` gives streaks along x, as in wood grain or brushed metal).
    """
    white = rng.standard_normal((size, size))
    fy = np.fft.fftfreq(size)[:, None] * aniso[1]
    fx = np.fft.rfftfreq(size)[None, :] * aniso[0]
    f = np.sqrt(fx**2 + fy**2)
    f[0, 0] = 1.0
    spec = np.fft.rfft2(white) / f ** (beta / 2.0)
    spec[0, 0] = 0.0
    out = np.fft.irfft2(spec, s=(size, size))
    out = (out - out.mean()) / (out.std() + 1e-12)
    return out.astype(np.float32)


def _jitter(rng: np.random.Generator, colour: RGB, amount: float) -> np.ndarray:
    c = np.asarray(colour, dtype=np.float32) * (1.0 + rng.uniform(-amount, amount, 3))
    return np.clip(c, 0.0, 1.0).astype(np.float32)


def _shade(base: np.ndarray, field: np.ndarray, strength: float) -> np.ndarray:
    """Modulate a colour (3,) or image (H, W, 3) by a scalar field (H, W) around 1."""
    return np.clip(base * (1.0 + strength * field[..., None]), 0.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------------------------
# Surfaces of the environment (tiled; the caller chooses the metres per tile)
# --------------------------------------------------------------------------------------------


def wood_floor(rng: np.random.Generator, colour: RGB, size: int = 1024, planks: int = 12):
    """Floorboards: ``planks`` rows of long staggered boards with grain and fine dark joints.

    Board tones vary in brightness and slightly in hue, as one species of wood does.
    """
    base = np.asarray(colour, dtype=np.float32)
    img = np.empty((size, size, 3), dtype=np.float32)
    grain = fractal_noise(rng, size, beta=2.0, aniso=(1.0, 12.0))
    fine = fractal_noise(rng, size, beta=1.0)
    edges = np.linspace(0, size, planks + 1).astype(int)  # every row belongs to a board
    for r in range(planks):
        ys = slice(edges[r], edges[r + 1])
        cut = int(rng.integers(0, size))  # one butt joint per row, staggered
        tone_a = base * np.float32(rng.uniform(0.85, 1.12)) * (1 + rng.uniform(-0.03, 0.03, 3))
        tone_b = base * np.float32(rng.uniform(0.85, 1.12)) * (1 + rng.uniform(-0.03, 0.03, 3))
        img[ys, :cut] = tone_a
        img[ys, cut:] = tone_b
        img[ys, max(cut - 1, 0) : cut + 1] *= 0.7
        img[edges[r] : edges[r] + 2, :] *= 0.72
    img = _shade(np.clip(img, 0, 1), 0.6 * grain + 0.15 * fine, 0.1)
    return img


def tiles(rng: np.random.Generator, colour: RGB, grout: RGB, size: int = 512, n: int = 2):
    """``n`` × ``n`` square tiles per texture with grout lines and per-tile tone."""
    cell = size // n
    size = cell * n
    img = np.empty((size, size, 3), dtype=np.float32)
    speck = fractal_noise(rng, size, beta=0.8)
    cloud = fractal_noise(rng, size, beta=2.5)
    for i in range(n):
        for j in range(n):
            tone = np.asarray(colour, np.float32) * np.float32(rng.uniform(0.92, 1.06))
            img[i * cell : (i + 1) * cell, j * cell : (j + 1) * cell] = _jitter(rng, tone, 0.015)
    img = _shade(img, 0.35 * speck + 0.6 * cloud, 0.08)
    g = max(2, size // 128)
    gcol = np.asarray(grout, dtype=np.float32)
    for k in range(n):
        img[k * cell : k * cell + g, :] = gcol
        img[:, k * cell : k * cell + g] = gcol
    return img


def concrete(rng: np.random.Generator, colour: RGB, size: int = 512):
    """Grey mottled concrete with pores."""
    field = 0.7 * fractal_noise(rng, size, beta=2.6) + 0.3 * fractal_noise(rng, size, beta=1.0)
    img = _shade(np.broadcast_to(np.asarray(colour, np.float32), (size, size, 3)), field, 0.12)
    pores = rng.random((size, size)) < 0.004
    img[pores] *= 0.6
    return img


def carpet(rng: np.random.Generator, colour: RGB, size: int = 512):
    """Short-pile carpet: strong fine noise over a slow colour drift."""
    field = 0.8 * fractal_noise(rng, size, beta=0.6) + 0.5 * fractal_noise(rng, size, beta=2.5)
    return _shade(np.broadcast_to(np.asarray(colour, np.float32), (size, size, 3)), field, 0.14)


def paint(rng: np.random.Generator, colour: RGB, size: int = 512, strength: float = 0.035):
    """Painted plaster: a slow cloud plus a fine roller stipple (real walls have little texture)."""
    field = 0.5 * fractal_noise(rng, size, beta=2.8) + 0.5 * fractal_noise(rng, size, beta=0.9)
    img = np.broadcast_to(np.asarray(colour, np.float32), (size, size, 3))
    return _shade(img, field, strength)


def brushed_metal(rng: np.random.Generator, colour: RGB, size: int = 256):
    field = fractal_noise(rng, size, beta=1.5, aniso=(1.0, 16.0))
    img = np.broadcast_to(np.asarray(colour, np.float32), (size, size, 3))
    return _shade(img, field, 0.08)


def plastic(rng: np.random.Generator, colour: RGB, size: int = 128):
    field = fractal_noise(rng, size, beta=2.0)
    img = np.broadcast_to(np.asarray(colour, np.float32), (size, size, 3))
    return _shade(img, field, 0.03)


def cardboard(rng: np.random.Generator, colour: RGB, size: int = 256, tape: bool = True):
    """Corrugated board: fibres, faint flute stripes and (``tape``) a band of packing tape."""
    fibres = fractal_noise(rng, size, beta=1.2, aniso=(1.0, 4.0))
    flutes = np.sin(np.linspace(0, 2 * np.pi * 24, size, endpoint=False))[None, :]
    img = np.broadcast_to(np.asarray(colour, np.float32), (size, size, 3))
    img = _shade(img, 0.6 * fibres + 0.15 * flutes, 0.12)
    if not tape:
        return img
    tape_w = size // 8
    mid = size // 2
    img[:, mid - tape_w // 2 : mid + tape_w // 2] = _shade(
        np.asarray((0.78, 0.66, 0.45), np.float32), fibres[:, :tape_w] * 0.3, 0.1
    )[:, : 2 * (tape_w // 2)]
    return img


# --------------------------------------------------------------------------------------------
# Decals fitted to one face (labels, covers, signs)
# --------------------------------------------------------------------------------------------

_LETTERS = "ABCDEFGHIJKLMNOPRSTUVWXYZ"


def _random_word(rng: np.random.Generator, n: int) -> str:
    return "".join(rng.choice(list(_LETTERS), n))


def _bgr(c) -> tuple[int, int, int]:
    """An RGB colour 0…1 as an OpenCV BGR tuple 0…255 (cv2 draws only on uint8 images)."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0) * 255.0
    return (int(round(c[2])), int(round(c[1])), int(round(c[0])))


def _canvas(h: int, w: int, rgb) -> np.ndarray:
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = _bgr(rgb)
    return img


def _to_rgb(bgr: np.ndarray) -> np.ndarray:
    return (bgr[..., ::-1].astype(np.float32) / 255.0).copy()


def bottle_label(rng: np.random.Generator, colour: RGB, w: int = 512, h: int = 128):
    """A wrap-around label: background colour, a contrasting stripe, brand text repeated twice."""
    bg = np.asarray(colour, dtype=np.float32)
    bgr = _canvas(h, w, bg)
    accent = np.clip(1.0 - bg + rng.uniform(-0.2, 0.2, 3), 0, 1)
    y0 = int(h * rng.uniform(0.55, 0.7))
    bgr[y0 : y0 + h // 8] = _bgr(accent)
    word = _random_word(rng, int(rng.integers(4, 7)))
    ink = (0.05, 0.05, 0.05) if bg.mean() > 0.5 else (0.97, 0.97, 0.97)
    for k in range(2):
        cv2.putText(
            bgr,
            word,
            (k * w // 2 + 20, int(h * 0.45)),
            cv2.FONT_HERSHEY_DUPLEX,
            h / 60.0,
            _bgr(ink),
            2,
            cv2.LINE_AA,
        )
    return _to_rgb(bgr)


def book_cover(rng: np.random.Generator, colour: RGB, w: int = 256, h: int = 384):
    """Front/back cover: coloured board, a title block with text, a border line."""
    bg = np.asarray(colour, dtype=np.float32)
    bgr = _canvas(h, w, bg)
    light = bg.mean() > 0.5
    ink = (0.1, 0.1, 0.1) if light else (0.95, 0.92, 0.85)
    cv2.rectangle(bgr, (10, 10), (w - 11, h - 11), _bgr(ink), 2)
    band = np.clip(bg * rng.uniform(0.4, 0.7), 0, 1)
    y0 = int(h * rng.uniform(0.2, 0.35))
    cv2.rectangle(bgr, (10, y0), (w - 11, y0 + h // 6), _bgr(band), -1)
    title = _random_word(rng, int(rng.integers(4, 7)))
    cv2.putText(
        bgr,
        title,
        (22, y0 + h // 9),
        cv2.FONT_HERSHEY_TRIPLEX,
        1.0,
        _bgr((0.95, 0.95, 0.95)),
        2,
        cv2.LINE_AA,
    )
    cv2.putText(
        bgr,
        _random_word(rng, 8),
        (24, int(h * 0.82)),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.6,
        _bgr(ink),
        1,
        cv2.LINE_AA,
    )
    return _to_rgb(bgr)


def page_edges(rng: np.random.Generator, size: int = 128):
    """Stacked paper seen edge-on: cream with fine horizontal lines."""
    lines = np.sin(np.linspace(0, 2 * np.pi * 40, size, endpoint=False))[:, None]
    field = 0.3 * lines + 0.3 * fractal_noise(rng, size, beta=1.0)
    img = np.broadcast_to(np.asarray((0.93, 0.9, 0.8), np.float32), (size, size, 3))
    return _shade(img, field, 0.08)


SIGN_KINDS = ("exit", "caution", "arrow", "stop", "info")


def sign_face(kind: str, w: int = 384, h: int = 256) -> np.ndarray:
    """Printed face of a navigation sign (``kind`` in :data:`SIGN_KINDS`)."""
    white = _bgr((0.97, 0.97, 0.97))
    black = _bgr((0.05, 0.05, 0.05))
    aa = cv2.LINE_AA
    if kind == "exit":
        bgr = _canvas(h, w, (0.05, 0.6, 0.25))
        cv2.putText(
            bgr, "EXIT", (int(w * 0.12), int(h * 0.68)), cv2.FONT_HERSHEY_DUPLEX, 3.2, white, 8, aa
        )
    elif kind == "caution":
        bgr = _canvas(h, w, (0.98, 0.8, 0.1))
        pts = np.array([[w // 2, 25], [w // 2 - 110, h - 25], [w // 2 + 110, h - 25]], np.int32)
        cv2.polylines(bgr, [pts], True, black, 10, aa)
        cv2.putText(bgr, "!", (w // 2 - 18, h - 50), cv2.FONT_HERSHEY_DUPLEX, 4.0, black, 10, aa)
    elif kind == "arrow":
        bgr = _canvas(h, w, (0.05, 0.35, 0.7))
        pts = np.array([[60, h // 2 - 30], [w - 170, h // 2 - 30], [w - 170, h // 2 - 80],
                        [w - 50, h // 2], [w - 170, h // 2 + 80], [w - 170, h // 2 + 30],
                        [60, h // 2 + 30]], np.int32)  # fmt: skip
        cv2.fillPoly(bgr, [pts], white, aa)
    elif kind == "stop":
        bgr = _canvas(h, w, (0.8, 0.08, 0.08))
        cv2.putText(
            bgr, "STOP", (int(w * 0.08), int(h * 0.68)), cv2.FONT_HERSHEY_DUPLEX, 3.0, white, 9, aa
        )
    elif kind == "info":
        bgr = _canvas(h, w, (0.97, 0.97, 0.97))
        cv2.circle(bgr, (w // 2, h // 2), h // 2 - 20, _bgr((0.05, 0.3, 0.6)), -1, aa)
        cv2.putText(
            bgr, "i", (w // 2 - 22, h // 2 + 45), cv2.FONT_HERSHEY_TRIPLEX, 4.0, white, 10, aa
        )
    else:
        raise ValueError(f"sign kind: expected one of {', '.join(SIGN_KINDS)}; found {kind!r}")
    cv2.rectangle(bgr, (0, 0), (w - 1, h - 1), _bgr((0.15, 0.15, 0.15)), 6)
    return _to_rgb(bgr)


def solid(colour: RGB, size: int = 8) -> np.ndarray:
    return np.broadcast_to(np.asarray(colour, np.float32), (size, size, 3)).copy()
