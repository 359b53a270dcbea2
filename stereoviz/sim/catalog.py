"""The object classes the simulator can place, at realistic sizes, and their mesh builders.

Class names are exact strings (the detector is trained on them): the paper's ``bottle``, ``book``,
``jug``, ``glass``, ``scissors``; the LiDAR-invisible ``smoke``, ``steam``, ``fire`` (volumes) and
``glass_pane`` (transparent solid); ``sign`` (a navigation sign on a post) and ``box`` (a low
cardboard box, below the LiDAR plane).

Each class has ``size`` parameters (what a world file's ``size`` list means, in metres) with a
realistic range that un-sized objects are drawn from. Builders return parts in the object's local
frame (origin on the floor-contact point, z up, yaw applied later) and the ground-truth bounding
shape.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from stereoviz.sim import meshes as mk
from stereoviz.sim import textures as tx
from stereoviz.sim.materials import (
    MAPPING_BOX,
    MAPPING_CYLINDER,
    REFLECTIVITY,
    Surface,
    TextureBank,
    fitted_box,
    tiled,
    wrapped_cylinder,
)
from stereoviz.sim.meshes import Mesh


@dataclass(frozen=True)
class ClassInfo:
    """One object class. ``size_names``/``size_range``: the world file's ``size`` list."""

    name: str
    kind: str  # "solid" | "volume"
    shape: str  # ground-truth marker shape: "cylinder" | "box"
    size_names: tuple[str, ...]
    size_range: tuple[tuple[float, float], ...]
    variants: tuple[str, ...] = ()
    materials: tuple[str, ...] = ("plastic",)


CLASSES: dict[str, ClassInfo] = {
    c.name: c
    for c in (
        ClassInfo("bottle", "solid", "cylinder", ("diameter", "height"),
                  ((0.06, 0.09), (0.22, 0.32)), (), ("plastic", "glass")),
        ClassInfo("book", "solid", "box", ("width", "thickness", "height"),
                  ((0.12, 0.19), (0.015, 0.05), (0.18, 0.26)), ("standing", "lying"), ("paper",)),
        ClassInfo("jug", "solid", "cylinder", ("diameter", "height"),
                  ((0.13, 0.17), (0.2, 0.25)), (), ("ceramic", "plastic")),
        ClassInfo("glass", "solid", "cylinder", ("diameter", "height"),
                  ((0.06, 0.085), (0.1, 0.15)), (), ("glass",)),
        ClassInfo("scissors", "solid", "box", ("length", "width", "thickness"),
                  ((0.16, 0.24), (0.07, 0.09), (0.012, 0.02)), (), ("metal",)),
        ClassInfo("smoke", "volume", "cylinder", ("diameter", "height"),
                  ((0.4, 0.8), (1.0, 1.8))),
        ClassInfo("steam", "volume", "cylinder", ("diameter", "height"),
                  ((0.35, 0.7), (0.8, 1.5))),
        ClassInfo("fire", "volume", "cylinder", ("diameter", "height"),
                  ((0.3, 0.6), (0.4, 0.9))),
        ClassInfo("glass_pane", "solid", "box", ("width", "thickness", "height"),
                  ((0.6, 1.2), (0.008, 0.012), (1.0, 1.4)), (), ("glass",)),
        ClassInfo("sign", "solid", "box", ("board_width", "board_height", "height"),
                  ((0.4, 0.6), (0.28, 0.42), (1.2, 1.6)), tx.SIGN_KINDS, ("metal",)),
        ClassInfo("box", "solid", "box", ("length", "width", "height"),
                  ((0.3, 0.5), (0.25, 0.4), (0.08, 0.2)), (), ("cardboard",)),
    )
}  # fmt: skip

#: Class names in detector label order.
CLASS_NAMES: tuple[str, ...] = tuple(CLASSES)

#: Classes the LiDAR never sees whatever their height (non-tangible or transparent).
LIDAR_INVISIBLE_CLASSES = ("smoke", "steam", "fire", "glass_pane")


@dataclass(frozen=True)
class PartSpec:
    """One mesh part of an object, in the object's local frame."""

    mesh: Mesh
    surface: Surface
    camera: bool = True
    lidar: bool = True


@dataclass(frozen=True)
class VolumeSpec:
    """A semi-transparent vertical cylinder of smoke, steam or fire (object-local centre 0, 0).

    ``density``: peak extinction in 1/m on the axis (falls off as 1 − r²/R² across and smoothly
    towards the top); ``colour``: (3,) 0…1 (emitted colour for fire).
    """

    kind: str
    radius: float
    z0: float
    z1: float
    density: float
    colour: tuple[float, float, float]
    seed: int


@dataclass(frozen=True)
class BuiltObject:
    """Parts (and a volume, for non-tangible classes) plus the true bounding shape.

    ``gt_size``: (3,) full extent (x, y, z) in the object frame; ``gt_center``: (3,) the
    bounding shape's centre in the object frame.
    """

    class_name: str
    parts: tuple[PartSpec, ...]
    volume: VolumeSpec | None
    gt_shape: str
    gt_size: tuple[float, float, float]
    gt_center: tuple[float, float, float]


_PLASTIC_COLOURS = ((0.15, 0.45, 0.22), (0.12, 0.28, 0.6), (0.8, 0.82, 0.86), (0.55, 0.14, 0.1),
                    (0.92, 0.55, 0.08), (0.1, 0.55, 0.6), (0.7, 0.7, 0.15))  # fmt: skip
_BOOK_COLOURS = ((0.6, 0.1, 0.1), (0.1, 0.2, 0.5), (0.1, 0.4, 0.2), (0.9, 0.8, 0.2),
                 (0.1, 0.1, 0.1), (0.85, 0.85, 0.8), (0.5, 0.2, 0.5), (0.9, 0.45, 0.1))  # fmt: skip
_CERAMIC_COLOURS = ((0.92, 0.9, 0.85), (0.2, 0.35, 0.65), (0.7, 0.35, 0.2), (0.3, 0.55, 0.35),
                    (0.85, 0.8, 0.3))  # fmt: skip
_HANDLE_COLOURS = ((0.8, 0.1, 0.1), (0.05, 0.05, 0.05), (0.1, 0.3, 0.8), (0.95, 0.5, 0.05))
_GLASS_TINTS = ((0.88, 0.95, 0.92), (0.75, 0.88, 0.78), (0.9, 0.9, 0.95), (0.8, 0.65, 0.45))


def _pick(rng: np.random.Generator, palette, jitter: float = 0.12) -> tuple[float, float, float]:
    c = np.asarray(palette[int(rng.integers(len(palette)))], dtype=np.float64)
    c = np.clip(c * (1.0 + rng.uniform(-jitter, jitter, 3)), 0.0, 1.0)
    return (float(c[0]), float(c[1]), float(c[2]))


def draw_size(info: ClassInfo, rng: np.random.Generator) -> tuple[float, ...]:
    """A size drawn uniformly from the class's realistic range."""
    return tuple(float(rng.uniform(lo, hi)) for lo, hi in info.size_range)


def build_object(
    class_name: str,
    size: tuple[float, ...],
    rng: np.random.Generator,
    bank: TextureBank,
    *,
    colour=None,
    material: str | None = None,
    variant: str | None = None,
    density: float | None = None,
) -> BuiltObject:
    """Build one object of ``class_name`` (a key of :data:`CLASSES`; callers validate)."""
    builder = _BUILDERS[class_name]
    return builder(size, rng, bank, colour, material, variant, density)


# --------------------------------------------------------------------------------------------
# Builders: (size, rng, bank, colour, material, variant, density) -> BuiltObject
# --------------------------------------------------------------------------------------------


def _glass_surface(bank: TextureBank, tint, opacity: float = 0.12) -> Surface:
    return tiled(
        bank.solid((1, 1, 1)),
        1.0,
        glass=True,
        glass_tint=tuple(tint),
        glass_opacity=opacity,
        specular=1.0,
        shininess=800.0,
        reflectivity=REFLECTIVITY["glass"],
    )


def _bottle(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    d, h = size
    r = d / 2.0
    glass = material == "glass"
    body_c = colour or (_pick(rng, _GLASS_TINTS, 0.03) if glass else _pick(rng, _PLASTIC_COLOURS))
    label_c = _pick(rng, _BOOK_COLOURS)
    cap_c = _pick(rng, _HANDLE_COLOURS)
    z_l0, z_l1, z_b, z_s, z_n = 0.18 * h, 0.55 * h, 0.62 * h, 0.8 * h, 0.94 * h
    rn = max(0.3 * r, 0.011)
    if glass:
        body = _glass_surface(bank, body_c, 0.15)
        shell = mk.merge(
            [mk.cylinder(r, 0.0, z_b), mk.frustum(r, rn, z_b, z_s), mk.cylinder(rn, z_s, z_n)]
        )
        parts = [PartSpec(shell, body, lidar=False)]
        label_r = r * 1.01  # the label sits on the glass
    else:
        body = tiled(
            bank.add("plastic", lambda: tx.plastic(rng, body_c)),
            0.2,
            specular=0.35,
            shininess=40.0,
            reflectivity=REFLECTIVITY["plastic"],
        )
        parts = [
            PartSpec(mk.cylinder(r, 0.0, z_l0), body),
            PartSpec(mk.cylinder(r, z_l1, z_b), body),
            PartSpec(mk.frustum(r, rn, z_b, z_s), body),
            PartSpec(mk.cylinder(rn, z_s, z_n), body),
        ]
        label_r = r
    label = wrapped_cylinder(
        bank.add("label", lambda: tx.bottle_label(rng, label_c)),
        bank.solid(label_c),
        label_r,
        z_l0,
        z_l1,
        specular=0.1,
        reflectivity=REFLECTIVITY["paper"],
    )
    parts.append(PartSpec(mk.cylinder(label_r, z_l0, z_l1), label))
    cap = tiled(bank.solid(cap_c), 0.1, specular=0.3, reflectivity=REFLECTIVITY["plastic"])
    parts.append(PartSpec(mk.cylinder(rn * 1.12, z_n, h), cap))
    parts = [_cyl(p) for p in parts]
    return BuiltObject("bottle", tuple(parts), None, "cylinder", (d, d, h), (0.0, 0.0, h / 2))


def _cyl(p: PartSpec) -> PartSpec:
    """Mark a round part for cylinder mapping and smooth radial shading."""
    if p.surface.mapping != MAPPING_BOX:
        return p
    s = p.surface
    return replace(p, surface=replace(s, mapping=MAPPING_CYLINDER, textures=(s.textures[0],) * 3))


def _book(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    w, t, h = size
    c = colour or _pick(rng, _BOOK_COLOURS)
    cover = bank.add("book_cover", lambda: tx.book_cover(rng, c))
    spine = bank.add("book_spine", lambda: tx.paint(rng, tuple(0.75 * a for a in c), 64, 0.05))
    pages = bank.add("pages", lambda: tx.page_edges(rng))
    if variant == "lying":
        dims = (w, h, t)
        faces = (pages, pages, cover)
    else:
        dims = (t, w, h)
        faces = (cover, spine, pages)
    surf = fitted_box(faces, dims, 0.0, specular=0.08, reflectivity=REFLECTIVITY["paper"])
    mesh = mk.box(dims, (0.0, 0.0, dims[2] / 2))
    return BuiltObject("book", (PartSpec(mesh, surf),), None, "box", dims, (0.0, 0.0, dims[2] / 2))


def _jug(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    d, h = size
    r = d / 2.0
    c = colour or _pick(rng, _CERAMIC_COLOURS if material != "plastic" else _PLASTIC_COLOURS)
    band_c = _pick(rng, _BOOK_COLOURS)
    body = tiled(
        bank.add("ceramic", lambda: tx.plastic(rng, c)),
        0.3,
        specular=0.45,
        shininess=50.0,
        reflectivity=REFLECTIVITY["plastic"],
    )
    band = tiled(
        bank.solid(band_c), 0.3, specular=0.45, shininess=50.0, reflectivity=REFLECTIVITY["plastic"]
    )
    zb0, zb1, zt = 0.55 * h, 0.65 * h, 0.86 * h
    parts = [
        _cyl(PartSpec(mk.frustum(r * 0.92, r, 0.0, zb0, 40), body)),
        _cyl(PartSpec(mk.cylinder(r, zb0, zb1, 40), band)),
        _cyl(PartSpec(mk.frustum(r, r * 0.88, zb1, zt, 40), body)),
        _cyl(PartSpec(mk.frustum(r * 0.88, r * 0.95, zt, h, 40), body)),
    ]
    # handle on -x: a C of three bars; a spout lip on +x
    hp = 0.04  # handle protrusion beyond the body, metres
    bar = 0.016
    parts += [
        PartSpec(mk.box((bar, bar, 0.5 * h), (-(r + hp - bar / 2), 0.0, 0.55 * h)), body),
        PartSpec(mk.box((hp + 0.01, bar, bar), (-(r + hp / 2 - 0.005), 0.0, 0.78 * h)), body),
        PartSpec(mk.box((hp + 0.01, bar, bar), (-(r + hp / 2 - 0.005), 0.0, 0.32 * h)), body),
        PartSpec(mk.box((0.03, 0.04, 0.012), (r * 0.95 + 0.01, 0.0, h - 0.006)), body),
    ]
    extent = d + hp
    return BuiltObject(
        "jug", tuple(parts), None, "cylinder", (extent, extent, h), (-hp / 2, 0.0, h / 2)
    )


def _drinking_glass(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    d, h = size
    r = d / 2.0
    tint = colour or _pick(rng, _GLASS_TINTS, 0.03)
    surf = _glass_surface(bank, tint, 0.18)
    part = _cyl(PartSpec(mk.frustum(0.85 * r, r, 0.0, h, 32), surf, lidar=False))
    return BuiltObject("glass", (part,), None, "cylinder", (d, d, h), (0.0, 0.0, h / 2))


def _scissors(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    length, width, thick = size
    metal = tiled(
        bank.add("metal", lambda: tx.brushed_metal(rng, (0.72, 0.73, 0.75))),
        0.1,
        specular=0.6,
        shininess=60.0,
        reflectivity=REFLECTIVITY["metal"],
    )
    hc = colour or _pick(rng, _HANDLE_COLOURS)
    handle = tiled(bank.solid(hc), 0.1, specular=0.25, reflectivity=REFLECTIVITY["plastic"])
    blade_l = 0.58 * length
    x_piv = length / 2 - blade_l
    ang = 0.12
    parts = []
    for sgn in (1.0, -1.0):
        # blades: thin bars from the pivot to the tip, opened by ±ang
        blade = mk.box((blade_l, 0.012, thick * 0.4), (blade_l / 2, 0.0, thick * 0.2))
        v = blade.vertices.astype(np.float64)
        c, s = np.cos(sgn * ang), np.sin(sgn * ang)
        v = v @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [x_piv, 0, 0]
        parts.append(PartSpec(Mesh(v.astype(np.float32), blade.triangles), metal))
        # finger loops: flat discs behind the pivot
        hr = width / 4.0
        cx = x_piv - (length - blade_l) * 0.55
        parts.append(PartSpec(mk.cylinder(hr, 0.0, thick, 20, (cx, sgn * hr)), handle))
    return BuiltObject(
        "scissors", tuple(parts), None, "box", (length, width, thick), (0.0, 0.0, thick / 2)
    )


def _volume(kind: str):
    defaults = {
        "smoke": (4.5, ((0.2, 0.2, 0.21), (0.45, 0.45, 0.46))),
        "steam": (3.2, ((0.88, 0.9, 0.92), (0.97, 0.97, 0.98))),
        "fire": (3.5, ((1.0, 0.55, 0.12), (1.0, 0.7, 0.25))),
    }

    def build(size, rng, bank, colour, material, variant, density) -> BuiltObject:
        d, h = size
        dens, (lo, hi) = defaults[kind]
        f = float(rng.uniform())  # one blend factor: greys stay grey
        c = colour or tuple(float(a + (b - a) * f) for a, b in zip(lo, hi, strict=True))
        vol = VolumeSpec(
            kind, d / 2.0, 0.0, h, float(density or dens), tuple(c), int(rng.integers(1 << 30))
        )
        return BuiltObject(kind, (), vol, "cylinder", (d, d, h), (0.0, 0.0, h / 2))

    return build


def _glass_pane(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    w, t, h = size
    rail_h = 0.04
    tint = colour or _pick(rng, _GLASS_TINTS[:3], 0.02)
    pane = PartSpec(
        mk.box((w, t, h), (0.0, 0.0, rail_h + h / 2)), _glass_surface(bank, tint), lidar=False
    )
    dark = tiled(
        bank.add("metal", lambda: tx.brushed_metal(rng, (0.25, 0.26, 0.28))),
        0.2,
        specular=0.4,
        reflectivity=REFLECTIVITY["metal"],
    )
    rail = PartSpec(mk.box((w, 0.06, rail_h), (0.0, 0.0, rail_h / 2)), dark)
    return BuiltObject(
        "glass_pane", (pane, rail), None, "box", (w, 0.06, h + rail_h), (0.0, 0.0, (h + rail_h) / 2)
    )


def _sign(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    bw, bh, total = size
    kind = variant or tx.SIGN_KINDS[int(rng.integers(len(tx.SIGN_KINDS)))]
    face = bank.add(f"sign_{kind}", lambda: tx.sign_face(kind), key=("sign", kind))
    edge = bank.solid((0.3, 0.3, 0.32))
    board_t = 0.02
    z0 = total - bh
    board = PartSpec(
        mk.box((board_t, bw, bh), (0.0, 0.0, z0 + bh / 2)),
        fitted_box((face, edge, edge), (board_t, bw, bh), z0, specular=0.15, reflectivity=0.8),
    )
    metal = tiled(
        bank.add("metal", lambda: tx.brushed_metal(rng, (0.45, 0.46, 0.48))),
        0.2,
        specular=0.5,
        shininess=50.0,
        reflectivity=REFLECTIVITY["metal"],
    )
    base = PartSpec(mk.box((0.32, 0.32, 0.02), (0.0, 0.0, 0.01)), metal)
    post = _cyl(PartSpec(mk.cylinder(0.02, 0.02, z0, 16, (-0.02, 0.0)), metal))
    depth = 0.32
    return BuiltObject(
        "sign",
        (board, base, post),
        None,
        "box",
        (depth, max(bw, 0.32), total),
        (0.0, 0.0, total / 2),
    )


def _box(size, rng, bank, colour, material, variant, density) -> BuiltObject:
    length, width, height = size
    c = colour or _pick(rng, ((0.62, 0.47, 0.3), (0.55, 0.42, 0.28), (0.7, 0.56, 0.38)))
    plain = bank.add("cardboard", lambda: tx.cardboard(rng, c, tape=False))
    taped = bank.add("cardboard_tape", lambda: tx.cardboard(rng, c, tape=True))
    surf = fitted_box(
        (plain, plain, taped),
        (length, width, height),
        0.0,
        specular=0.03,
        reflectivity=REFLECTIVITY["cardboard"],
    )
    mesh = mk.box((length, width, height), (0.0, 0.0, height / 2))
    return BuiltObject(
        "box", (PartSpec(mesh, surf),), None, "box", (length, width, height), (0.0, 0.0, height / 2)
    )


_BUILDERS = {
    "bottle": _bottle,
    "book": _book,
    "jug": _jug,
    "glass": _drinking_glass,
    "scissors": _scissors,
    "smoke": _volume("smoke"),
    "steam": _volume("steam"),
    "fire": _volume("fire"),
    "glass_pane": _glass_pane,
    "sign": _sign,
    "box": _box,
}
