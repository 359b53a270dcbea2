"""Surface appearance of mesh parts: textures, texture mapping, shading and LiDAR reflectivity.

A :class:`Surface` says which texture each face of a part shows and how local coordinates map to
texture coordinates. Two mappings exist:

* ``box``: a face whose local normal is mostly along x shows ``textures[0]`` at
  ``(u, v) = (±y, z)``, along y ``textures[1]`` at ``(∓x, z)``, along z ``textures[2]`` at
  ``(x, y)`` (signs chosen so printed faces read correctly from outside);
* ``cylinder``: the side shows ``textures[0]`` at ``(angle · radius, z)``, the caps
  ``textures[2]`` at ``(x, y)``; the side is shaded with the smooth radial normal.

Per axis, ``uv[k] = (su, sv, ou, ov)`` turns local metres into tiles: ``u' = u · su + ou``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from stereoviz.errors import ConfigError
from stereoviz.sim import textures as tx
from stereoviz.sim.textures import Texture

MAPPING_BOX = 0
MAPPING_CYLINDER = 1

#: Materials a world file may name for walls, floors, ceilings and furniture.
ENV_MATERIALS = ("wood", "tiles", "concrete", "carpet", "paint", "metal", "plastic", "cardboard")

#: Metres covered by one texture tile, per environment material.
TILE_METRES = {
    "wood": 1.6,
    "tiles": 1.2,
    "concrete": 2.0,
    "carpet": 1.0,
    "paint": 2.5,
    "metal": 0.5,
    "plastic": 0.5,
    "cardboard": 0.6,
}

#: LiDAR return strength (0…1) per material family.
REFLECTIVITY = {
    "wood": 0.5,
    "tiles": 0.6,
    "concrete": 0.45,
    "carpet": 0.3,
    "paint": 0.7,
    "metal": 0.9,
    "plastic": 0.55,
    "cardboard": 0.5,
    "paper": 0.6,
    "glass": 0.05,
}


@dataclass(frozen=True)
class Surface:
    """Appearance of one mesh part (see the module docstring for the mappings).

    ``origin``: (3,) metres and ``yaw`` rad place the part's local frame in the world.
    ``tint``: (3,) multiplies the texture. ``glass``: transparent — cameras see ``glass_tint``
    and reflections over what lies behind, the LiDAR passes through.
    """

    textures: tuple[int, int, int]
    uv: tuple[tuple[float, float, float, float], ...]
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    mapping: int = MAPPING_BOX
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    specular: float = 0.05
    shininess: float = 20.0
    reflectivity: float = 0.5
    glass: bool = False
    glass_tint: tuple[float, float, float] = (0.9, 0.95, 0.95)
    glass_opacity: float = 0.12

    def placed(self, origin, yaw: float) -> Surface:
        """A copy whose local frame is at ``origin`` (3,) with ``yaw``."""
        return replace(self, origin=tuple(float(a) for a in origin), yaw=float(yaw))


def tiled(tex: int, metres: float, **kw) -> Surface:
    """Every face shows ``tex`` repeated every ``metres``."""
    k = 1.0 / metres
    uv = ((k, k, 0.0, 0.0),) * 3
    return Surface((tex, tex, tex), uv, **kw)


def fitted_box(textures: tuple[int, int, int], size, z0: float = 0.0, **kw) -> Surface:
    """Each face's texture stretched once over that face of a box of ``size`` (sx, sy, sz)
    whose bottom is at local ``z0`` and centre at local x = y = 0."""
    sx, sy, sz = (float(a) for a in size)
    uv = (
        (1.0 / sy, 1.0 / sz, 0.5, -z0 / sz),  # ±x faces: (±y, z)
        (1.0 / sx, 1.0 / sz, 0.5, -z0 / sz),  # ±y faces: (∓x, z)
        (1.0 / sx, 1.0 / sy, 0.5, 0.5),  # ±z faces: (x, y)
    )
    return Surface(textures, uv, **kw)


def wrapped_cylinder(
    side: int, caps: int, radius: float, z0: float, z1: float, caps_metres: float = 0.1, **kw
) -> Surface:
    """``side`` wrapped once around a cylinder band z0…z1; ``caps`` tiled every ``caps_metres``."""
    h = max(z1 - z0, 1e-6)
    circ = 2.0 * np.pi * radius
    k = 1.0 / caps_metres
    uv = ((1.0 / circ, 1.0 / h, 0.0, -z0 / h), (1.0 / circ, 1.0 / h, 0.0, -z0 / h), (k, k, 0, 0))
    return Surface((side, side, caps), uv, mapping=MAPPING_CYLINDER, **kw)


@dataclass
class TextureBank:
    """The textures of one world; surfaces refer to them by index. Built once per world.

    ``enabled=False`` skips generating images (renders that need only ids and depth, such as
    calibration tables): ``add`` then never calls the image function and stores a grey texel.
    """

    textures: list[Texture] = field(default_factory=list)
    enabled: bool = True
    _keys: dict[object, int] = field(default_factory=dict)

    def add(
        self, name: str, image: np.ndarray | Callable[[], np.ndarray], key: object | None = None
    ) -> int:
        """Add a texture; ``image`` is an (H, W, 3) array or a function making one."""
        if key is not None and key in self._keys:
            return self._keys[key]
        if not self.enabled:
            image = tx.solid((0.5, 0.5, 0.5), 1)
        elif callable(image):
            image = image()
        self.textures.append(tx.make_texture(name, image))
        idx = len(self.textures) - 1
        if key is not None:
            self._keys[key] = idx
        return idx

    def solid(self, colour) -> int:
        c = tuple(round(float(a), 4) for a in colour)
        return self.add("solid", tx.solid(c), key=("solid", c))


def environment_surface(
    bank: TextureBank,
    material: str,
    colour,
    rng: np.random.Generator,
    metres: float | None = None,
    where: str = "material",
) -> Surface:
    """A tiled surface of one of :data:`ENV_MATERIALS` in ``colour`` (r, g, b 0…1).

    ``where`` names the world-file field for the error message.
    """
    colour = tuple(float(a) for a in colour)
    makers = {
        "wood": lambda: tx.wood_floor(rng, colour),
        "tiles": lambda: tx.tiles(rng, colour, tuple(min(1.0, 0.75 * a + 0.2) for a in colour)),
        "concrete": lambda: tx.concrete(rng, colour),
        "carpet": lambda: tx.carpet(rng, colour),
        "paint": lambda: tx.paint(rng, colour),
        "metal": lambda: tx.brushed_metal(rng, colour),
        "plastic": lambda: tx.plastic(rng, colour),
        "cardboard": lambda: tx.cardboard(rng, colour),
    }
    if material not in makers:
        raise ConfigError(
            f"{where}: expected one of {', '.join(ENV_MATERIALS)}; found {material!r}"
        )
    tex = bank.add(material, makers[material])
    spec = {"metal": (0.35, 40.0), "plastic": (0.2, 30.0), "tiles": (0.15, 40.0)}
    s, sh = spec.get(material, (0.03, 10.0))
    return tiled(
        tex,
        metres if metres is not None else TILE_METRES[material],
        specular=s,
        shininess=sh,
        reflectivity=REFLECTIVITY[material],
    )
