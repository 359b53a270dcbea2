"""Ray-cast rendering of one camera view: shaded, textured colour plus per-pixel object ids.

Per pixel: one ray through the pixel centre of the (true) pinhole camera, cast against the opaque
scene; the hit is textured (procedural textures, mip-mapped by footprint) and lit (ambient +
Lambert + Blinn-Phong highlights from point/directional lights, hard shadows from point lights
by a shadow ray). Glass in front of the opaque hit adds a tint, a Fresnel reflection and
highlights over what lies behind; smoke/steam/fire cylinders are integrated analytically along
the ray (chord through a 1 − r²/R² density profile, modulated by drifting 3-D noise), clipped by
the first solid, and blended back to front.

Directions are scaled so the optical-frame z component is 1: the ray parameter ``t`` of a hit
*is* its depth Z in the camera optical frame. A :class:`~stereoviz.sim.lens.RawCamera` (a raw,
distorted camera) casts each pixel's undistorted ray instead of the pinhole one, so its render is
exactly the distorted view (rectangles that bound what a pixel can see are found per pixel too).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from stereoviz.sim.lens import RawCamera
from stereoviz.sim.rig import PinholeCamera
from stereoviz.sim.scene import SimScene, Volume
from stereoviz.sim.textures import sample

BACKGROUND = np.array([0.62, 0.68, 0.75], dtype=np.float32)  # seen only through gaps
VOLUME_HIDES = 0.7  # a solid behind volumes of this combined alpha counts as hidden


@dataclass
class VolumeLayer:
    """One volume's footprint in a view: ``rect`` = (y0, y1, x0, x1) pixel slice;
    ``alpha``: (y1-y0, x1-x0) float32 opacity after clipping by solids."""

    object_id: int
    rect: tuple[int, int, int, int]
    alpha: np.ndarray


@dataclass
class RenderResult:
    """One rendered view.

    ``rgb``: (H, W, 3) float32 0…1 (before sensor noise; see :mod:`stereoviz.sim.imaging`);
    ``depth``: (H, W) float32 Z of the first opaque hit in the optical frame (inf = none);
    ``ids``: (H, W) int32 object id of the first opaque hit (0 = environment/none);
    ``glass_ids``: (H, W) int32 object id of glass in front of that hit (0 = none);
    ``volume_alpha``: (H, W) float32 combined opacity of volumes in front of the opaque hit;
    ``volumes``: per-volume layers (for ground truth).
    """

    rgb: np.ndarray | None
    depth: np.ndarray
    ids: np.ndarray
    glass_ids: np.ndarray
    volume_alpha: np.ndarray
    volumes: list[VolumeLayer]


@lru_cache(maxsize=16)
def _pixel_offsets(camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates of pixel centres: x (W,) and y (H,) float32."""
    x = ((np.arange(camera.width) - camera.cx) / camera.fx).astype(np.float32)
    y = ((np.arange(camera.height) - camera.cy) / camera.fy).astype(np.float32)
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


def make_rays(
    camera: PinholeCamera | RawCamera, pose: np.ndarray, rows=None, cols=None
) -> np.ndarray:
    """(N, 6) float32 world rays for ``camera`` at ``pose`` ((4, 4) optical → world), one per
    pixel centre, row-major. Directions are ``R @ (x, y, 1)`` (optical z = 1, not unit), with
    ``(x, y)`` the pixel's normalised (for a raw camera: undistorted) coordinates.

    ``rows``/``cols``: optional slices selecting a sub-rectangle (row-major inside it).
    """
    if isinstance(camera, RawCamera):
        grid = camera.normalised()[rows if rows is not None else slice(None)]
        grid = grid[:, cols if cols is not None else slice(None)]
        r = pose[:3, :3].astype(np.float32)
        rays = np.empty((*grid.shape[:2], 6), dtype=np.float32)
        rays[..., :3] = pose[:3, 3].astype(np.float32)
        rays[..., 3:] = grid[..., 0:1] * r[:, 0] + grid[..., 1:2] * r[:, 1] + r[:, 2]
        return rays.reshape(-1, 6)
    x, y = _pixel_offsets(camera)
    x = x[cols] if cols is not None else x
    y = y[rows] if rows is not None else y
    r = pose[:3, :3].astype(np.float32)
    rays = np.empty((y.size, x.size, 6), dtype=np.float32)
    rays[..., :3] = pose[:3, 3].astype(np.float32)
    # separable: the direction is a row term plus a column term (no per-pixel matrix product)
    rays[..., 3:] = (y[:, None, None] * r[:, 1] + r[:, 2]) + (x[:, None] * r[:, 0])[None]
    return rays.reshape(-1, 6)


def render_view(
    scene: SimScene,
    camera: PinholeCamera | RawCamera,
    pose: np.ndarray,
    *,
    time_s: float = 0.0,
    shade: bool = True,
    shadows: bool = True,
) -> RenderResult:
    """Render ``scene`` from a camera whose optical frame sits at ``pose`` (4, 4) in the world.

    ``shade=False`` skips colour (ids, depth and volumes only: what ground truth needs).
    ``time_s`` animates smoke and flames.
    """
    h, w = camera.height, camera.width
    rays = make_rays(camera, pose)
    t, part, nrm = scene.camera.cast(rays, normals=shade)
    ids = np.zeros(t.shape[0], dtype=np.int32)
    hit = part >= 0
    ids[hit] = scene.table.object_id[part[hit]]

    tg = np.full(t.shape[0], np.inf, dtype=np.float32)
    glass_ids = np.zeros(t.shape[0], dtype=np.int32)
    gpart = np.full(t.shape[0], -1, dtype=np.int32)
    gnrm = None
    if not scene.glass.empty:
        tg_all, gp, gnrm = scene.glass.cast(rays, normals=shade)
        front = (gp >= 0) & (tg_all < t)
        tg[front] = tg_all[front]
        gpart[front] = gp[front]
        glass_ids[front] = scene.table.object_id[gp[front]]

    layers, vol_alpha, vol_shading = _volumes(scene, camera, pose, rays, t, time_s)

    rgb = None
    if shade:
        colour = np.empty((t.shape[0], 3), dtype=np.float32)
        colour[~hit] = BACKGROUND
        if hit.any():
            colour[hit] = _shade_opaque(
                scene, rays[hit], t[hit], part[hit], nrm[hit], camera.fx, shadows
            )
        img = colour.reshape(h, w, 3)
        level = min(1.2, scene.ambient + 0.5 * sum(float(lt.colour.mean()) for lt in scene.lights))
        _composite_volumes(img, vol_shading, tg.reshape(h, w), level, behind=True)
        g = gpart >= 0
        if g.any():
            colour = img.reshape(-1, 3)
            colour[g] = _shade_glass(scene, rays[g], tg[g], gpart[g], gnrm[g], colour[g])
        _composite_volumes(img, vol_shading, tg.reshape(h, w), level, behind=False)
        rgb = img
    return RenderResult(
        rgb, t.reshape(h, w), ids.reshape(h, w), glass_ids.reshape(h, w), vol_alpha, layers
    )


# --------------------------------------------------------------------------------------------
# Opaque shading
# --------------------------------------------------------------------------------------------


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _normalise(a: np.ndarray) -> np.ndarray:
    """Rows of ``a`` (N, 3) scaled to unit length (in place); returns ``a``."""
    a /= np.maximum(np.sqrt(_dot(a, a)), 1e-9)[:, None]
    return a


def _shade_opaque(
    scene: SimScene,
    rays: np.ndarray,
    t: np.ndarray,
    part: np.ndarray,
    nrm: np.ndarray,
    fx: float,
    shadows: bool,
) -> np.ndarray:
    """(N, 3) float32 lit colour of opaque hits (all arrays float32, N = hits)."""
    tb = scene.table
    o = rays[:, :3]
    d = rays[:, 3:]
    dlen = np.sqrt(_dot(d, d))
    view = d / dlen[:, None]
    p = o + d * t[:, None]
    n = np.array(nrm, dtype=np.float32)
    n[_dot(n, view) > 0] *= -1.0  # face the viewer whatever the winding

    # hit point and normal in the part's local frame
    c = np.take(tb.cos_yaw, part)
    s = np.take(tb.sin_yaw, part)
    org = np.take(tb.origin, part, axis=0)
    rx, ry = p[:, 0] - org[:, 0], p[:, 1] - org[:, 1]
    qx = c * rx + s * ry
    qy = c * ry - s * rx
    qz = p[:, 2] - org[:, 2]
    nx = c * n[:, 0] + s * n[:, 1]
    ny = c * n[:, 1] - s * n[:, 0]
    nz = n[:, 2]
    anx, any_, anz = np.abs(nx), np.abs(ny), np.abs(nz)
    ax = np.where((anx >= any_) & (anx >= anz), 0, np.where(any_ >= anz, 1, 2)).astype(np.int32)
    u = np.where(ax == 0, np.sign(nx) * qy, np.where(ax == 1, -np.sign(ny) * qx, qx))
    v = np.where(ax == 2, qy, qz)

    cyl = np.take(tb.cylinder, part)
    if cyl.any():
        k = np.flatnonzero(cyl)
        ax_xy = np.take(tb.axis, part[k], axis=0)
        cx_, cy_ = qx[k] - ax_xy[:, 0], qy[k] - ax_xy[:, 1]
        side = anz[k] < 0.7
        ks = k[side]
        r = np.hypot(cx_[side], cy_[side])
        u[ks] = np.arctan2(cy_[side], cx_[side]) * r
        v[ks] = qz[ks]
        ax[ks] = 0
        # smooth radial normal on the side (faceted cylinders look wrong in highlights)
        rl = np.maximum(r, 1e-6)
        lx, ly = cx_[side] / rl, cy_[side] / rl
        cs, ss = c[ks], s[ks]
        n[ks, 0] = cs * lx - ss * ly
        n[ks, 1] = ss * lx + cs * ly
        n[ks, 2] = 0.0
        kc = k[~side]
        ax[kc] = 2
        u[kc] = cx_[~side]
        v[kc] = cy_[~side]

    slot = part * 3 + ax
    uvp = np.take(tb.uv.reshape(-1, 4), slot, axis=0)
    uu = u * uvp[:, 0] + uvp[:, 2]
    vv = v * uvp[:, 1] + uvp[:, 3]
    cos_v = np.maximum(np.abs(_dot(n, view)), 0.25)
    foot = (t * dlen / (fx * cos_v)) * np.maximum(uvp[:, 0], uvp[:, 1])
    tex = np.take(tb.tex.reshape(-1), slot).astype(np.int16)  # int16: radix sort
    albedo = np.empty((part.shape[0], 3), dtype=np.float32)
    order = np.argsort(tex, kind="stable")
    bounds = np.flatnonzero(np.diff(tex[order])) + 1
    for sel in np.split(order, bounds):
        if sel.size:
            tid = int(tex[sel[0]])
            albedo[sel] = sample(scene.bank.textures[tid], uu[sel], vv[sel], foot[sel])
    albedo *= np.take(tb.tint, part, axis=0)

    # hemispheric ambient: surfaces facing down (ceilings, undersides) get the light bounced
    # off the floor, which a single ambient term would leave black
    amb = np.float32(scene.ambient) * (1.0 + 0.8 * np.maximum(-n[:, 2], 0.0))
    light = np.repeat(amb[:, None], 3, axis=1)
    spec = np.zeros((part.shape[0], 3), dtype=np.float32)
    ks_ = np.take(tb.specular, part)
    glossy = np.flatnonzero(ks_ >= 0.1)  # highlights only where they show
    shin = np.take(tb.shininess, part[glossy])
    p_off = p + n * np.float32(2e-3)  # shadow rays start off the surface
    for lt in scene.lights:
        if lt.kind == "point":
            to_l = lt.position.astype(np.float32) - p_off
            dist = np.sqrt(_dot(to_l, to_l))
            ldir = to_l / np.maximum(dist, 1e-6)[:, None]
            atten = (1.0 / (1.0 + (dist / np.float32(lt.range_m)) ** 2)).astype(np.float32)
        else:
            ldir = np.broadcast_to(-lt.direction.astype(np.float32), p.shape)
            to_l = ldir * np.float32(1e3)
            atten = np.ones(p.shape[0], dtype=np.float32)
        ndl = _dot(n, ldir)
        lit = ndl > 0.0
        if shadows and lt.shadows and lit.any():
            # every hit gets a shadow ray: cheaper than compacting the lit subset first
            srays = np.empty((p.shape[0], 6), dtype=np.float32)
            srays[:, :3] = p_off
            srays[:, 3:] = to_l
            lit &= ~scene.camera.occluded(srays, 0.0, 0.999)
        wgt = np.where(lit, ndl * atten, np.float32(0.0)).astype(np.float32)
        light += wgt[:, None] * lt.colour
        if glossy.size:
            half = _normalise(ldir[glossy] - view[glossy])
            ndh = np.maximum(_dot(n[glossy], half), 0.0)
            sp = np.where(lit[glossy], ks_[glossy] * ndh**shin * atten[glossy], 0.0)
            spec[glossy] += sp.astype(np.float32)[:, None] * lt.colour
    return albedo * light + spec


# --------------------------------------------------------------------------------------------
# Glass
# --------------------------------------------------------------------------------------------


def _shade_glass(
    scene: SimScene,
    rays: np.ndarray,
    t: np.ndarray,
    part: np.ndarray,
    nrm: np.ndarray,
    behind: np.ndarray,
) -> np.ndarray:
    """Colour seen through the first glass surface: tinted transmission + Fresnel reflection
    of a bright diffuse surround + highlights."""
    tb = scene.table
    d = rays[:, 3:]
    view = d / np.linalg.norm(d, axis=1)[:, None]
    n = nrm.astype(np.float32, copy=True)
    flip = np.einsum("ij,ij->i", n, view) > 0
    n[flip] *= -1.0
    cos_t = np.clip(-np.einsum("ij,ij->i", n, view), 0.0, 1.0)
    fresnel = 0.04 + 0.96 * (1.0 - cos_t) ** 5
    op = tb.glass_opacity[part]
    refl = np.clip(fresnel + op, 0.0, 0.9)[:, None]
    surround = np.float32(min(1.0, scene.ambient + 0.45))
    out = behind * tb.glass_tint[part] * (1.0 - refl) + surround * refl
    p = rays[:, :3] + d * t[:, None]
    for lt in scene.lights:
        if lt.kind == "point":
            ldir = lt.position.astype(np.float32) - p
            ldir /= np.linalg.norm(ldir, axis=1)[:, None]
        else:
            ldir = np.broadcast_to(-lt.direction.astype(np.float32), p.shape)
        half = ldir - view
        half /= np.maximum(np.linalg.norm(half, axis=1), 1e-6)[:, None]
        ndh = np.maximum(np.einsum("ij,ij->i", n, half), 0.0)
        # a light mirrored in glass: a small sharp spot, as strong as Fresnel allows
        lobe = tb.specular[part] * (0.25 + fresnel) * ndh ** tb.shininess[part]
        out += lobe[:, None] * lt.colour
    return out.astype(np.float32)


# --------------------------------------------------------------------------------------------
# Volumes
# --------------------------------------------------------------------------------------------


def _hash3(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray, seed: int) -> np.ndarray:
    h = (ix * 374761393 + iy * 668265263 + iz * 2147483647 + seed * 144665) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    return ((h ^ (h >> 16)) & 0xFFFF).astype(np.float32) / 65535.0


def value_noise3(p: np.ndarray, seed: int) -> np.ndarray:
    """Smooth 3-D value noise in 0…1 at points (N, 3) (lattice spacing 1)."""
    f = np.floor(p)
    i = f.astype(np.int64)
    w = p - f
    w = w * w * (3.0 - 2.0 * w)
    out = np.zeros(p.shape[0], dtype=np.float32)
    for dx in (0, 1):
        wx = w[:, 0] if dx else 1.0 - w[:, 0]
        for dy in (0, 1):
            wy = w[:, 1] if dy else 1.0 - w[:, 1]
            for dz in (0, 1):
                wz = w[:, 2] if dz else 1.0 - w[:, 2]
                out += wx * wy * wz * _hash3(i[:, 0] + dx, i[:, 1] + dy, i[:, 2] + dz, seed)
    return out


_RISE = {"smoke": 0.35, "steam": 0.6, "fire": 1.4}  # m/s drift of the noise upwards
_NOISE_SCALE = {"smoke": 0.22, "steam": 0.18, "fire": 0.12}  # m per noise cell


def volume_rect(v: Volume, camera: PinholeCamera | RawCamera, pose: np.ndarray):
    """Pixel rectangle (y0, y1, x0, x1) that can see volume ``v``, or None if none can."""
    x, y = v.center
    r = v.radius
    corners = np.array([(x + a, y + b, z) for a in (-r, r) for b in (-r, r) for z in (v.z0, v.z1)])
    inv_r = pose[:3, :3].T
    pc = (corners - pose[:3, 3]) @ inv_r.T
    if np.any(pc[:, 2] <= 0.05):
        if np.all(pc[:, 2] <= 0.0):
            return None
        return (0, camera.height, 0, camera.width)  # camera near or inside: be conservative
    if isinstance(camera, RawCamera):
        xn, yn = pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2]
        # every pixel whose ray passes inside the corners' normalised bounds (exact, no margin)
        return camera.pixel_rect(xn.min(), xn.max(), yn.min(), yn.max())
    u = camera.fx * pc[:, 0] / pc[:, 2] + camera.cx
    w = camera.fy * pc[:, 1] / pc[:, 2] + camera.cy
    x0 = int(np.clip(np.floor(u.min()), 0, camera.width))
    x1 = int(np.clip(np.ceil(u.max()) + 1, 0, camera.width))
    y0 = int(np.clip(np.floor(w.min()), 0, camera.height))
    y1 = int(np.clip(np.ceil(w.max()) + 1, 0, camera.height))
    if x1 <= x0 or y1 <= y0:
        return None
    return (y0, y1, x0, x1)


def volume_alpha(
    v: Volume,
    rays: np.ndarray,
    t_limit: np.ndarray,
    time_s: float,
    shape: tuple[int, int] | None = None,
):
    """Opacity (N,) float32 of volume ``v`` along ``rays`` (N, 6), clipped at ``t_limit`` (N,);
    also the entry parameter (N,) and the height fraction (N,) of the sample point.

    With ``shape`` (h, w) the rays are a row-major pixel grid: the smooth part (density noise
    and vertical profile, sampled where the ray passes closest to the axis) is evaluated on a
    4× coarser grid and interpolated, which costs a sixteenth; the chord itself stays per pixel
    so silhouettes and occluding solids keep sharp edges.
    """
    o = rays[:, :3].astype(np.float64)
    d = rays[:, 3:].astype(np.float64)
    wx, wy = o[:, 0] - v.center[0], o[:, 1] - v.center[1]
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (wx * d[:, 0] + wy * d[:, 1])
    w2 = wx**2 + wy**2
    disc = b * b - 4.0 * a * (w2 - v.radius**2)
    a_safe = np.where(a > 1e-12, a, 1.0)
    ok = (disc > 0) & (a > 1e-12)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    t0 = (-b - sq) / (2 * a_safe)
    t1 = (-b + sq) / (2 * a_safe)
    dz = d[:, 2]
    flat = np.abs(dz) < 1e-9
    dz_safe = np.where(flat, 1.0, dz)
    za = (v.z0 - o[:, 2]) / dz_safe
    zb = (v.z1 - o[:, 2]) / dz_safe
    inside_z = (o[:, 2] >= v.z0) & (o[:, 2] <= v.z1)
    tz0 = np.where(flat, np.where(inside_z, -np.inf, np.inf), np.minimum(za, zb))
    tz1 = np.where(flat, np.where(inside_z, np.inf, -np.inf), np.maximum(za, zb))
    t_in = np.maximum(np.maximum(t0, tz0), 0.0)
    t_out = np.minimum(np.minimum(t1, tz1), t_limit.astype(np.float64))
    ok &= t_out > t_in
    n = rays.shape[0]
    alpha = np.zeros(n, dtype=np.float32)
    hfrac = np.zeros(n, dtype=np.float32)
    if not ok.any():
        return alpha, t_in.astype(np.float32), hfrac

    # where the ray passes closest to the axis (the chord's midpoint), kept inside the slab:
    # smooth across pixels, so it can be sampled coarsely
    ts = np.clip(-b / (2 * a_safe), np.maximum(tz0, 0.0), np.maximum(tz1, 0.0))
    ts = np.where(np.isfinite(ts), ts, 0.0)
    if shape is not None and shape[0] * shape[1] == n and min(shape) > 8:
        h, w = shape
        grid = (slice(None, None, 4), slice(None, None, 4))
        o_c = o.reshape(h, w, 3)[grid].reshape(-1, 3)
        d_c = d.reshape(h, w, 3)[grid].reshape(-1, 3)
        ts_c = ts.reshape(h, w)[grid].reshape(-1)
        fac_c, hf_c = _volume_field(v, o_c + d_c * ts_c[:, None], time_s)
        hc, wc = (h + 3) // 4, (w + 3) // 4
        fac = _upsample(fac_c.reshape(hc, wc), h, w).reshape(-1)
        hf = _upsample(hf_c.reshape(hc, wc), h, w).reshape(-1)
    else:
        fac, hf = _volume_field(v, o + d * ts[:, None], time_s)
    k = np.flatnonzero(ok)
    ti, to = t_in[k], t_out[k]

    # ∫ (1 − r(t)²/R²) dt with r² = a t² + b t + |w|²
    def prim(tt):
        return tt - (a[k] * tt**3 / 3 + b[k] * tt**2 / 2 + w2[k] * tt) / v.radius**2

    tau = np.maximum((prim(to) - prim(ti)) * np.sqrt(a[k] + dz[k] ** 2), 0.0) * fac[k]
    alpha[k] = (1.0 - np.exp(-v.density * tau)).astype(np.float32)
    hfrac[k] = hf[k]
    return alpha, t_in.astype(np.float32), hfrac


def _upsample(img: np.ndarray, h: int, w: int) -> np.ndarray:
    """Bilinear upsampling of a grid sampled at every 4th pixel (sample i sits on pixel 4i)."""
    hc, wc = img.shape
    ys = np.minimum(np.arange(h) / 4.0, hc - 1)
    xs = np.minimum(np.arange(w) / 4.0, wc - 1)
    y0 = np.floor(ys).astype(int)
    x0 = np.floor(xs).astype(int)
    y1 = np.minimum(y0 + 1, hc - 1)
    x1 = np.minimum(x0 + 1, wc - 1)
    fy = (ys - y0)[:, None]
    fx = (xs - x0)[None, :]
    top = img[y0][:, x0] * (1 - fx) + img[y0][:, x1] * fx
    bot = img[y1][:, x0] * (1 - fx) + img[y1][:, x1] * fx
    return (top * (1 - fy) + bot * fy).astype(np.float32)


def _volume_field(v: Volume, pm: np.ndarray, time_s: float):
    """Density factor (vertical profile × drifting noise) and height fraction at points (N, 3)."""
    hf = np.clip((pm[:, 2] - v.z0) / max(v.z1 - v.z0, 1e-6), 0.0, 1.0)
    if v.kind == "fire":
        prof = (1.0 - hf) ** 1.5
    else:
        prof = 1.0 - _smoothstep(0.55, 1.0, hf) * 0.95
        prof *= 0.6 + 0.4 * _smoothstep(0.0, 0.15, hf)
    cell = _NOISE_SCALE[v.kind]
    q = pm / cell
    q[:, 2] -= _RISE[v.kind] * time_s / cell
    nz = 0.65 * value_noise3(q, v.seed) + 0.35 * value_noise3(q * 2.03 + 17.0, v.seed + 1)
    return (prof * (0.25 + 1.5 * nz)).astype(np.float32), hf.astype(np.float32)


def _smoothstep(e0: float, e1: float, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _volumes(
    scene: SimScene,
    camera: PinholeCamera | RawCamera,
    pose: np.ndarray,
    rays: np.ndarray,
    t: np.ndarray,
    time_s: float,
):
    """Per-volume layers, the combined alpha in front of solids, and shading inputs."""
    h, w = camera.height, camera.width
    total_clear = np.ones((h, w), dtype=np.float32)
    layers: list[VolumeLayer] = []
    shading = []
    cam_pos = pose[:3, 3]
    order = sorted(
        scene.volumes, key=lambda v: -np.hypot(v.center[0] - cam_pos[0], v.center[1] - cam_pos[1])
    )
    rays_img = rays.reshape(h, w, 6)
    t_img = t.reshape(h, w)
    for v in order:
        rect = volume_rect(v, camera, pose)
        if rect is None:
            continue
        y0, y1, x0, x1 = rect
        sub = rays_img[y0:y1, x0:x1].reshape(-1, 6)
        alpha, t_in, hf = volume_alpha(
            v, sub, t_img[y0:y1, x0:x1].reshape(-1), time_s, shape=(y1 - y0, x1 - x0)
        )
        if not alpha.any():
            continue
        a2 = alpha.reshape(y1 - y0, x1 - x0)
        total_clear[y0:y1, x0:x1] *= 1.0 - a2
        layers.append(VolumeLayer(v.object_id, rect, a2))
        shading.append((layers[-1], (v, t_in.reshape(a2.shape), hf.reshape(a2.shape))))
    return layers, 1.0 - total_clear, shading


def _composite_volumes(
    img: np.ndarray, shading, t_glass: np.ndarray, light_level: float, behind: bool
) -> None:
    """Blend volume layers (far to near) into ``img`` in place; ``behind`` selects the pixels
    whose volume entry lies beyond the glass in front (those go before the glass)."""
    for layer, (v, t_in, hf) in shading:
        y0, y1, x0, x1 = layer.rect
        sel = (t_in > t_glass[y0:y1, x0:x1]) if behind else (t_in <= t_glass[y0:y1, x0:x1])
        a = np.where(sel, layer.alpha, 0.0)[..., None]
        region = img[y0:y1, x0:x1]
        if v.kind == "fire":
            hot = np.array([1.0, 0.95, 0.6], dtype=np.float32)
            cool = np.asarray(v.colour, dtype=np.float32)
            emit = hot + (cool - hot) * np.clip(hf * 1.6, 0, 1)[..., None]
            region[:] = region * (1 - a) + a * emit * 1.1
        else:
            # scattering media: lit about evenly from all around
            lit = np.asarray(v.colour, dtype=np.float32) * np.float32(light_level)
            region[:] = region * (1 - a) + a * np.clip(lit, 0, 1)
