"""Ground truth: true 2-D boxes of visible objects from a render's per-pixel ids.

A pixel shows an object when its first opaque hit belongs to the object and the volumes in front
of it are not too dense (``VOLUME_HIDES``), when the object's glass is the first glass in front,
or, for smoke/steam/fire, when the volume's own opacity exceeds ``volume_alpha``. The box is the
visible pixels' extent in pixel-edge coordinates (a pixel (u, v) covers [u, u+1) × [v, v+1), as
YOLO labels and detector outputs use), so it is truncated at the image border by construction.

Occlusion = 1 − visible pixels / pixels of the object rendered alone (rays cast only inside the
object's projected bounding rectangle, against a scene holding just that object).

For a raw (distorted) camera everything is in raw-image pixels: the render's ids are per raw
pixel, and the bounding rectangle is the set of raw pixels whose rays pass inside the object's
normalised-coordinate bounds.
"""

from __future__ import annotations

import numpy as np

from stereoviz.sim.lens import RawCamera
from stereoviz.sim.render import VOLUME_HIDES, RenderResult, make_rays, volume_alpha
from stereoviz.sim.rig import PinholeCamera
from stereoviz.sim.scene import SceneObject, SimScene
from stereoviz.types import BoxAnnotation

VISIBLE_ALPHA = 0.15  # a volume pixel counts as visible above this opacity


def projected_rect(camera: PinholeCamera | RawCamera, pose: np.ndarray, points: np.ndarray):
    """Pixel rectangle ``(y0, y1, x0, x1)`` (clipped) covering ``points`` (N, 3) world, and
    whether the unclipped projection leaves the image; None when nothing is in front.

    ``pose``: (4, 4) optical → world. For a raw camera the rectangle holds every pixel whose ray
    passes inside the points' normalised bounds, and "leaves the image" means it reaches the
    border (the distorted projection outside the image is not defined by the calibration).
    """
    pc = (np.asarray(points, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]
    z = pc[:, 2]
    if np.all(z <= 0.01):
        return None
    if np.any(z <= 0.01):
        # straddles the camera plane: the projection is unbounded on some side
        return (0, camera.height, 0, camera.width), True
    if isinstance(camera, RawCamera):
        xn, yn = pc[:, 0] / z, pc[:, 1] / z
        rect = camera.pixel_rect(xn.min(), xn.max(), yn.min(), yn.max())
        if rect is None:
            return None
        y0, y1, x0, x1 = rect
        truncated = x0 == 0 or y0 == 0 or x1 == camera.width or y1 == camera.height
        return rect, truncated
    u = camera.fx * pc[:, 0] / z + camera.cx + 0.5  # + 0.5: pixel-centre → pixel-edge coords
    v = camera.fy * pc[:, 1] / z + camera.cy + 0.5
    x0, x1 = int(np.floor(u.min())), int(np.ceil(u.max()))
    y0, y1 = int(np.floor(v.min())), int(np.ceil(v.max()))
    truncated = x0 < 0 or y0 < 0 or x1 > camera.width or y1 > camera.height
    x0, x1 = max(x0 - 1, 0), min(x1 + 1, camera.width)
    y0, y1 = max(y0 - 1, 0), min(y1 + 1, camera.height)
    if x1 <= x0 or y1 <= y0:
        return None
    return (y0, y1, x0, x1), truncated


def _alone_pixels(
    scene: SimScene,
    obj: SceneObject,
    camera: PinholeCamera | RawCamera,
    pose: np.ndarray,
    rect,
    time_s: float,
) -> int:
    y0, y1, x0, x1 = rect
    rays = make_rays(camera, pose, slice(y0, y1), slice(x0, x1))
    if obj.volume is not None:
        inf = np.full(rays.shape[0], np.inf, dtype=np.float32)
        alpha, _, _ = volume_alpha(obj.volume, rays, inf, time_s, shape=(y1 - y0, x1 - x0))
        return int(np.count_nonzero(alpha > VISIBLE_ALPHA))
    _, part, _ = scene.alone(obj.object_id).cast(rays, normals=False)
    return int(np.count_nonzero(part >= 0))


def object_boxes(
    scene: SimScene,
    result: RenderResult,
    camera: PinholeCamera | RawCamera,
    pose: np.ndarray,
    *,
    time_s: float = 0.0,
    min_pixels: int = 4,
) -> list[BoxAnnotation]:
    """True boxes of every object with at least ``min_pixels`` visible pixels in ``result``.

    ``camera``/``pose`` must be those ``result`` was rendered with. ``BoxAnnotation.extra``
    holds ``visible_px``, ``alone_px``, ``truncated`` (0/1) and ``depth_m`` (median optical-frame
    Z of the visible opaque pixels; NaN for volumes and glass-only views).
    """
    layers = {lay.object_id: lay for lay in result.volumes}
    clear = result.volume_alpha < VOLUME_HIDES
    out: list[BoxAnnotation] = []
    for obj in scene.objects:
        pr = projected_rect(camera, pose, obj.vertices)
        if pr is None:
            continue
        rect, truncated = pr
        y0, y1, x0, x1 = rect
        if obj.volume is not None:
            lay = layers.get(obj.object_id)
            if lay is None:
                continue
            ly0, ly1, lx0, lx1 = lay.rect
            mask = lay.alpha > VISIBLE_ALPHA
            oy, ox = ly0, lx0
            depth = np.nan
        else:
            ids = result.ids[y0:y1, x0:x1]
            solid = (ids == obj.object_id) & clear[y0:y1, x0:x1]
            mask = solid | (result.glass_ids[y0:y1, x0:x1] == obj.object_id)
            oy, ox = y0, x0
            depth = float(np.median(result.depth[y0:y1, x0:x1][solid])) if solid.any() else np.nan
        n_vis = int(np.count_nonzero(mask))
        if n_vis < min_pixels:
            continue
        rows = np.flatnonzero(mask.any(axis=1))
        cols = np.flatnonzero(mask.any(axis=0))
        box = (
            float(ox + cols[0]),
            float(oy + rows[0]),
            float(ox + cols[-1] + 1),
            float(oy + rows[-1] + 1),
        )
        n_alone = max(_alone_pixels(scene, obj, camera, pose, rect, time_s), n_vis)
        out.append(
            BoxAnnotation(
                object_id=obj.object_id,
                class_name=obj.class_name,
                box=box,
                occlusion=float(np.clip(1.0 - n_vis / n_alone, 0.0, 1.0)),
                extra={
                    "visible_px": float(n_vis),
                    "alone_px": float(n_alone),
                    "truncated": float(truncated),
                    "depth_m": depth,
                },
            )
        )
    return out
