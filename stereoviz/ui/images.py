"""The two camera images with their detection boxes, as shown in the panel.

Boxes are drawn in the class colour; a box the stereo pipeline turned into an estimate also
carries the estimated depth and size. Drawing happens on a downscaled copy (the panel is a few
hundred pixels wide), so a step costs a few milliseconds whatever the camera resolution.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from stereoviz.types import Detection, ObjectEstimate
from stereoviz.ui.palette import class_color

PANEL_IMAGE_WIDTH = 480  # px


def _box_iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def estimate_for(
    det: Detection, estimates: Sequence[ObjectEstimate], side: str
) -> ObjectEstimate | None:
    """The estimate whose ``left_box`` (or ``right_box``) is this detection's box (IoU > 0.9)."""
    best, best_iou = None, 0.9
    for est in estimates:
        box = est.left_box if side == "left" else est.right_box
        if box is None:
            continue
        iou = _box_iou(det.box, box)
        if iou > best_iou:
            best, best_iou = est, iou
    return best


def box_caption(det: Detection, est: ObjectEstimate | None) -> str:
    """``person 0.87`` or, with an estimate, ``person 0.87 | 3.2 m | 0.50x1.70 m`` (ASCII:
    OpenCV's Hershey fonts have no ``×``)."""
    text = f"{det.class_name} {det.score:.2f}"
    if est is not None:
        text += f" | {est.depth_m:.1f} m | {est.width_m:.2f}x{est.height_m:.2f} m"
    return text


def annotate(
    image: np.ndarray,
    detections: Sequence[Detection],
    estimates: Sequence[ObjectEstimate],
    side: str,
    class_colors: Mapping[str, str] | None = None,
    width: int = PANEL_IMAGE_WIDTH,
) -> np.ndarray:
    """Downscale ``image`` ((H, W, 3) uint8 RGB, or mono) to ``width`` px and draw every
    detection box with its caption. Returns (h, w, 3) uint8 RGB; the input is not modified."""
    import cv2

    from stereoviz.ui.shapes import small_rgb

    src_w = int(np.asarray(image).shape[1])
    out = small_rgb(image, width).copy()
    s = out.shape[1] / max(src_w, 1)
    thickness = 2 if out.shape[1] >= 400 else 1
    for det in detections:
        color = class_color(det.class_name, class_colors)
        x1, y1, x2, y2 = (int(round(v * s)) for v in det.box)
        cv2.rectangle(out, (x1, y1), (x2, y2), color, thickness, cv2.LINE_8)
        caption = box_caption(det, estimate_for(det, estimates, side))
        scale = 0.38
        (tw, th), base = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        ty = y1 - 3 if y1 - th - base - 3 >= 0 else min(y2 + th + 3, out.shape[0] - 2)
        cv2.rectangle(out, (x1, ty - th - 2), (x1 + tw + 4, ty + base - 1), color, -1)
        cv2.putText(
            out,
            caption,
            (x1 + 2, ty - 1),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return out


def placeholder(text: str, width: int = PANEL_IMAGE_WIDTH, height: int = 270) -> np.ndarray:
    """A grey (height, width, 3) uint8 image with ``text`` in the middle (no camera data)."""
    import cv2

    img = np.full((height, width, 3), 225, dtype=np.uint8)
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1)
    cv2.putText(
        img,
        text,
        ((width - tw) // 2, (height + th) // 2),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.6,
        (90, 90, 90),
        1,
        cv2.LINE_AA,
    )
    return img
