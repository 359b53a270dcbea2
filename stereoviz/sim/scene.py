"""A world turned into ray-castable geometry (Open3D ``RaycastingScene``) plus per-part tables.

Three scenes share one table of parts:

* ``camera``: every opaque solid the cameras see (environment, furniture, objects);
* ``glass``: transparent solids the cameras see (glass panes, glass bottles, drinking glasses);
* ``lidar``: every solid the LiDAR sees (glass and volumes excluded unless a world overrides it).

Each scene holds one merged mesh; a hit's ``primitive_id`` indexes ``tri_part`` to find the part,
and the part tables give its object, textures, mapping and shading. Volumes (smoke, steam, fire)
are not meshes: the renderer integrates them analytically along each ray.

Object ids are 1-based (the index in the world's ``objects`` list + 1); 0 means environment/none.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import open3d as o3d

from stereoviz.pipeline.transforms import quaternion_from_yaw
from stereoviz.sim import meshes as mk
from stereoviz.sim.catalog import CLASSES, BuiltObject, PartSpec, build_object, draw_size
from stereoviz.sim.materials import MAPPING_CYLINDER, Surface, TextureBank, environment_surface
from stereoviz.sim.meshes import Mesh
from stereoviz.sim.worlds import FurnitureSpec, SurfaceSpec, World
from stereoviz.types import GroundTruthObject


@dataclass(frozen=True)
class Part:
    """One placed mesh part: world-frame ``mesh``, ``object_id`` (0 = environment)."""

    mesh: Mesh
    surface: Surface
    object_id: int
    camera: bool
    lidar: bool
    axis: tuple[float, float] = (0.0, 0.0)  # cylinder axis (x, y) in the part's local frame


@dataclass(frozen=True)
class Volume:
    """A placed smoke/steam/fire cylinder: axis at ``center`` (x, y) world, ``z0``…``z1``."""

    object_id: int
    kind: str
    center: tuple[float, float]
    radius: float
    z0: float
    z1: float
    density: float
    colour: tuple[float, float, float]
    seed: int


@dataclass(frozen=True)
class SceneObject:
    """An object of the world as placed: its ground truth and which parts/volume render it."""

    object_id: int
    class_name: str
    name: str
    ground_truth: GroundTruthObject
    part_indices: tuple[int, ...]
    volume: Volume | None
    vertices: np.ndarray  # (N, 3) float32 world: every vertex of its parts (bbox projection)


class CastScene:
    """One Open3D scene over a subset of parts; ``cast(rays)`` → hit distance and part index."""

    def __init__(self, parts: list[Part], indices: list[int]):
        self.empty = not indices
        self.scene = o3d.t.geometry.RaycastingScene()
        if self.empty:
            self.tri_part = np.zeros(0, dtype=np.int32)
            return
        verts, tris, tri_part, base = [], [], [], 0
        for i in indices:
            m = parts[i].mesh
            verts.append(m.vertices)
            tris.append(m.triangles.astype(np.int64) + base)
            tri_part.append(np.full(len(m.triangles), i, dtype=np.int32))
            base += len(m.vertices)
        v = np.ascontiguousarray(np.concatenate(verts), dtype=np.float32)
        t = np.ascontiguousarray(np.concatenate(tris), dtype=np.uint32)
        self.scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(t))
        self.tri_part = np.concatenate(tri_part)

    def cast(self, rays: np.ndarray, normals: bool = True):
        """``rays``: (N, 6) float32 (origin, direction). Returns ``t`` (N,) float32 (inf = miss,
        in units of the direction's length), ``part`` (N,) int32 (-1 = miss) and, if asked,
        ``normal`` (N, 3) float32 world-frame triangle normals (unoriented)."""
        n = rays.shape[0]
        if self.empty:
            t = np.full(n, np.inf, dtype=np.float32)
            part = np.full(n, -1, dtype=np.int32)
            return t, part, (np.zeros((n, 3), np.float32) if normals else None)
        ans = self.scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)))
        t = ans["t_hit"].numpy()
        prim = ans["primitive_ids"].numpy()
        hit = np.isfinite(t)
        part = np.full(n, -1, dtype=np.int32)
        part[hit] = self.tri_part[prim[hit]]
        nrm = ans["primitive_normals"].numpy() if normals else None
        return t, part, nrm

    def occluded(self, rays: np.ndarray, tnear: float, tfar: float) -> np.ndarray:
        """(N,) bool: does each ray hit anything between ``tnear`` and ``tfar``?"""
        if self.empty:
            return np.zeros(rays.shape[0], dtype=bool)
        ans = self.scene.test_occlusions(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)), tnear=tnear, tfar=tfar
        )
        return ans.numpy().astype(bool)


@dataclass
class PartTable:
    """Per-part arrays the shader gathers from (index = part index)."""

    object_id: np.ndarray  # (P,) int32
    tex: np.ndarray  # (P, 3) int32 texture per face axis
    uv: np.ndarray  # (P, 3, 4) float32 (su, sv, ou, ov) per axis
    origin: np.ndarray  # (P, 3) float32
    cos_yaw: np.ndarray  # (P,) float32
    sin_yaw: np.ndarray  # (P,) float32
    axis: np.ndarray  # (P, 2) float32 cylinder axis in local frame
    cylinder: np.ndarray  # (P,) bool
    tint: np.ndarray  # (P, 3) float32
    specular: np.ndarray  # (P,) float32
    shininess: np.ndarray  # (P,) float32
    reflectivity: np.ndarray  # (P,) float32
    glass_tint: np.ndarray  # (P, 3) float32
    glass_opacity: np.ndarray  # (P,) float32

    @classmethod
    def from_parts(cls, parts: list[Part]) -> PartTable:
        s = [p.surface for p in parts]
        return cls(
            object_id=np.array([p.object_id for p in parts], dtype=np.int32),
            tex=np.array([x.textures for x in s], dtype=np.int32).reshape(-1, 3),
            uv=np.array([x.uv for x in s], dtype=np.float32).reshape(-1, 3, 4),
            origin=np.array([x.origin for x in s], dtype=np.float32).reshape(-1, 3),
            cos_yaw=np.cos([x.yaw for x in s]).astype(np.float32),
            sin_yaw=np.sin([x.yaw for x in s]).astype(np.float32),
            axis=np.array([p.axis for p in parts], dtype=np.float32).reshape(-1, 2),
            cylinder=np.array([x.mapping == MAPPING_CYLINDER for x in s], dtype=bool),
            tint=np.array([x.tint for x in s], dtype=np.float32).reshape(-1, 3),
            specular=np.array([x.specular for x in s], dtype=np.float32),
            shininess=np.array([x.shininess for x in s], dtype=np.float32),
            reflectivity=np.array([x.reflectivity for x in s], dtype=np.float32),
            glass_tint=np.array([x.glass_tint for x in s], dtype=np.float32).reshape(-1, 3),
            glass_opacity=np.array([x.glass_opacity for x in s], dtype=np.float32),
        )


@dataclass
class Light:
    """Shading light: point (``position``) or directional (``direction`` it travels)."""

    kind: str
    colour: np.ndarray  # (3,) float32, intensity folded in
    position: np.ndarray | None = None
    direction: np.ndarray | None = None
    shadows: bool = True
    range_m: float = 6.0


@dataclass
class SimScene:
    """Everything the renderer and the LiDAR need about one world."""

    world: World
    bank: TextureBank
    parts: list[Part]
    table: PartTable
    camera: CastScene
    glass: CastScene
    lidar: CastScene
    objects: list[SceneObject]
    volumes: list[Volume]
    lights: list[Light]
    ambient: float
    laser_height: float
    _alone: dict[int, CastScene] = field(default_factory=dict)

    def object(self, object_id: int) -> SceneObject:
        return self.objects[object_id - 1]

    def alone(self, object_id: int) -> CastScene:
        """A scene holding only the camera-visible parts of one object (cached)."""
        if object_id not in self._alone:
            obj = self.object(object_id)
            idx = [i for i in obj.part_indices if self.parts[i].camera]
            self._alone[object_id] = CastScene(self.parts, idx)
        return self._alone[object_id]

    def ground_truth(self) -> list[GroundTruthObject]:
        return [o.ground_truth for o in self.objects]


# --------------------------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------------------------


def build_scene(
    world: World,
    laser_height: float = 0.25,
    *,
    textures: bool = True,
    lidar_band: tuple[float, float] | None = None,
) -> SimScene:
    """Meshes, textures and casting scenes of ``world``; deterministic given ``world.seed``.

    ``laser_height``: the LiDAR scan plane above the floor, metres (decides ``lidar_visible``).
    ``lidar_band``: instead, the heights ``(low, high)`` a LiDAR-visible part must reach into
    to count as seen (a 3-D LiDAR: everything above its floor gate).
    ``textures=False`` skips texture images (for id/depth-only renders; geometry is the same).
    """
    band = lidar_band if lidar_band is not None else (laser_height, laser_height)
    bank = TextureBank(enabled=textures)
    parts: list[Part] = []
    env_rng = np.random.default_rng([world.seed, 0])
    _environment(world, bank, env_rng, parts)
    for f in world.furniture:
        _furniture(f, bank, env_rng, parts)

    objects: list[SceneObject] = []
    volumes: list[Volume] = []
    for i, spec in enumerate(world.objects):
        oid = i + 1
        rng = np.random.default_rng([world.seed, oid, 1])
        info = CLASSES[spec.class_name]
        size = spec.size if spec.size is not None else draw_size(info, rng)
        built = build_object(
            spec.class_name,
            size,
            rng,
            bank,
            colour=spec.color,
            material=spec.material,
            variant=spec.variant,
            density=spec.density,
        )
        origin = np.asarray(spec.position, dtype=np.float64)
        first = len(parts)
        for p in built.parts:
            camera, lidar = p.camera, p.lidar
            if spec.sensors is not None:
                camera, lidar = "camera" in spec.sensors, "lidar" in spec.sensors
            parts.append(_place(p, origin, spec.yaw, oid, camera, lidar))
        idx = tuple(range(first, len(parts)))
        vol = None
        if built.volume is not None:
            v = built.volume
            vol = Volume(
                oid,
                v.kind,
                (float(origin[0]), float(origin[1])),
                v.radius,
                float(origin[2] + v.z0),
                float(origin[2] + v.z1),
                v.density,
                v.colour,
                v.seed,
            )
            volumes.append(vol)
        gt = _ground_truth(oid, built, origin, spec.yaw, [parts[k] for k in idx], band)
        verts = (
            np.concatenate([parts[k].mesh.vertices for k in idx]) if idx else _volume_corners(vol)
        )
        objects.append(SceneObject(oid, spec.class_name, spec.name, gt, idx, vol, verts))

    table = PartTable.from_parts(parts)
    glass_mask = [p.surface.glass for p in parts]
    cam_idx = [i for i, p in enumerate(parts) if p.camera and not glass_mask[i]]
    glass_idx = [i for i, p in enumerate(parts) if p.camera and glass_mask[i]]
    lidar_idx = [i for i, p in enumerate(parts) if p.lidar]
    lights = [_light(s) for s in world.lights]
    return SimScene(
        world=world,
        bank=bank,
        parts=parts,
        table=table,
        camera=CastScene(parts, cam_idx),
        glass=CastScene(parts, glass_idx),
        lidar=CastScene(parts, lidar_idx),
        objects=objects,
        volumes=volumes,
        lights=lights,
        ambient=world.ambient,
        laser_height=laser_height,
    )


def _place(
    p: PartSpec, origin: np.ndarray, yaw: float, oid: int, camera: bool, lidar: bool
) -> Part:
    axis = (0.0, 0.0)
    if p.surface.mapping == MAPPING_CYLINDER:
        c = p.mesh.vertices[:, :2].mean(axis=0)
        axis = (float(c[0]), float(c[1]))
    return Part(
        p.mesh.transformed(origin, yaw), p.surface.placed(origin, yaw), oid, camera, lidar, axis
    )


def _ground_truth(
    oid: int,
    built: BuiltObject,
    origin: np.ndarray,
    yaw: float,
    parts: list[Part],
    band: tuple[float, float],
) -> GroundTruthObject:
    c, s = np.cos(yaw), np.sin(yaw)
    lc = np.asarray(built.gt_center, dtype=np.float64)
    centre = origin + np.array([c * lc[0] - s * lc[1], s * lc[0] + c * lc[1], lc[2]])
    lo, hi = band
    visible = any(p.lidar and p.mesh.z_range[0] <= hi and lo <= p.mesh.z_range[1] for p in parts)
    return GroundTruthObject(
        object_id=oid,
        class_name=built.class_name,
        frame_id="world",
        position=centre,
        orientation=quaternion_from_yaw(yaw),
        size=np.asarray(built.gt_size, dtype=np.float64),
        shape=built.gt_shape,
        lidar_visible=bool(visible),
    )


def _volume_corners(v: Volume | None) -> np.ndarray:
    assert v is not None
    x, y = v.center
    r = v.radius
    pts = [(x + dx, y + dy, z) for dx in (-r, r) for dy in (-r, r) for z in (v.z0, v.z1)]
    return np.asarray(pts, dtype=np.float32)


def _light(s) -> Light:
    col = np.asarray(s.color, dtype=np.float32) * np.float32(s.intensity)
    if s.type == "point":
        return Light(
            "point",
            col,
            position=np.asarray(s.position, np.float64),
            shadows=s.shadows,
            range_m=s.range_m,
        )
    d = np.asarray(s.direction, dtype=np.float64)
    return Light("directional", col, direction=d / np.linalg.norm(d), shadows=s.shadows)


def _env_surface(bank: TextureBank, spec: SurfaceSpec, rng, where: str) -> Surface:
    return environment_surface(bank, spec.material, spec.color, rng, spec.tile_m, where)


def _environment(world: World, bank: TextureBank, rng, parts: list[Part]) -> None:
    xmin, ymin, xmax, ymax = world.bounds()
    margin = 1.0
    sx, sy = xmax - xmin + 2 * margin, ymax - ymin + 2 * margin
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    floor = _env_surface(bank, world.floor, rng, "floor.material")
    parts.append(Part(mk.box((sx, sy, 0.05), (cx, cy, -0.025)), floor, 0, True, True))
    if world.ceiling is not None:
        ceil = _env_surface(bank, world.ceiling, rng, "ceiling.material")
        h = world.ceiling_height
        parts.append(Part(mk.box((sx, sy, 0.05), (cx, cy, h + 0.025)), ceil, 0, True, True))
    wall_surfaces: dict[SurfaceSpec, Surface] = {}
    for w in world.walls:
        if w.surface not in wall_surfaces:
            wall_surfaces[w.surface] = _env_surface(bank, w.surface, rng, "wall_material")
        surf = wall_surfaces[w.surface]
        mesh, origin, yaw = mk.wall(w.start, w.end, w.height, w.thickness)
        parts.append(Part(mesh.transformed(origin, yaw), surf.placed(origin, yaw), 0, True, True))
        # a skirting board: real walls have one, and it gives the wall-floor edge contrast
        wc = np.asarray(w.surface.color)
        skirt_c = (0.95, 0.95, 0.93) if wc.mean() < 0.75 else (0.35, 0.25, 0.18)
        length = float(np.hypot(*np.subtract(w.end, w.start))) + w.thickness
        skirt = mk.box((length, w.thickness + 0.024, 0.08), (0.0, 0.0, 0.04))
        ssurf = Surface((bank.solid(skirt_c),) * 3, ((1, 1, 0, 0),) * 3, specular=0.1)
        parts.append(Part(skirt.transformed(origin, yaw), ssurf.placed(origin, yaw), 0, True, True))


def _furniture(f: FurnitureSpec, bank: TextureBank, rng, parts: list[Part]) -> None:
    surf = _env_surface(bank, f.surface, rng, "furniture.material")
    origin = np.array([f.position[0], f.position[1], 0.0])
    pieces: list[Mesh] = []
    cyl = False
    if f.type == "table":
        length, depth, h = f.size
        top = 0.04
        pieces.append(mk.box((length, depth, top), (0, 0, h - top / 2)))
        leg = 0.05
        for sx in (-1, 1):
            for sy in (-1, 1):
                pieces.append(
                    mk.box(
                        (leg, leg, h - top),
                        (sx * (length / 2 - leg), sy * (depth / 2 - leg), (h - top) / 2),
                    )
                )
    elif f.type == "cabinet":
        length, depth, h = f.size
        pieces.append(mk.box((length, depth, h), (0, 0, h / 2)))
    elif f.type == "shelf":
        length, depth, h = f.size
        board = 0.02
        for sx in (-1, 1):
            pieces.append(mk.box((board, depth, h), (sx * (length / 2 - board / 2), 0, h / 2)))
        pieces.append(mk.box((length, 0.01, h), (0, -depth / 2 + 0.005, h / 2)))
        n = max(2, int(h / 0.38))
        for k in range(n + 1):
            z = 0.06 + k * (h - 0.08) / n
            pieces.append(mk.box((length - 2 * board, depth, board), (0, 0, z)))
    else:  # pillar
        d, h = f.size
        pieces.append(mk.cylinder(d / 2, 0.0, h, 32))
        cyl = True
    mesh = mk.merge(pieces).transformed(origin, f.yaw)
    placed = surf.placed(origin, f.yaw)
    if cyl:
        placed = replace(placed, mapping=MAPPING_CYLINDER)
    parts.append(Part(mesh, placed, 0, True, True))
