"""A tiny scatter-plot helper drawn with OpenCV (matplotlib is not a dependency), for the figures
``stereoviz evaluate`` writes: axes with "nice" ticks, points per series, a legend, optional
``y = x`` and ``y = 0`` reference lines. Images are (H, W, 3) uint8 RGB.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stereoviz.errors import ConfigError

__all__ = ["Series", "hstack", "nice_ticks", "save_png", "scatter_panel"]

#: Colours per estimation method (RGB), also used for the legend.
METHOD_COLOURS: dict[str, tuple[int, int, int]] = {
    "analytic": (214, 39, 40),
    "xgboost": (31, 119, 180),
    "refined": (44, 160, 44),
}

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_GRID = (225, 225, 225)
_AXIS = (60, 60, 60)


@dataclass(frozen=True)
class Series:
    """Points to scatter: ``x``, ``y`` (N,) float in data units; ``colour`` RGB."""

    x: np.ndarray
    y: np.ndarray
    colour: tuple[int, int, int]
    label: str


def nice_ticks(lo: float, hi: float, target: int = 6) -> np.ndarray:
    """Tick values covering [lo, hi] at a 1/2/5 × 10^k step giving about ``target`` ticks."""
    if not hi > lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(target, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    return np.arange(first, hi + step * 1e-6, step)


def _label(v: float) -> str:
    return f"{v:.3g}" if abs(v) >= 1e-9 else "0"


def scatter_panel(
    series: Sequence[Series],
    *,
    title: str,
    xlabel: str,
    ylabel: str,
    xlim: tuple[float, float],
    ylim: tuple[float, float],
    size: tuple[int, int] = (520, 480),
    diagonal: bool = False,
    zero_line: bool = False,
    radius: int = 2,
) -> np.ndarray:
    """One panel, (size[1], size[0], 3) uint8 RGB (size is (width, height) pixels). Points
    outside the limits are clipped to the frame edge so outliers stay visible."""
    w, h = size
    left, right, top, bottom = 74, 14, 30, 44
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    x0, x1 = xlim
    y0, y1 = ylim
    if not (x1 > x0 and y1 > y0):
        raise ConfigError(f"plot {title!r}: expected increasing limits, got {xlim} and {ylim}")
    pw, ph = w - left - right, h - top - bottom

    def px(x: np.ndarray) -> np.ndarray:
        return left + (np.clip(x, x0, x1) - x0) / (x1 - x0) * pw

    def py(y: np.ndarray) -> np.ndarray:
        return top + ph - (np.clip(y, y0, y1) - y0) / (y1 - y0) * ph

    for t in nice_ticks(x0, x1):
        u = int(round(float(px(np.array(t)))))
        cv2.line(img, (u, top), (u, top + ph), _GRID, 1)
        cv2.putText(img, _label(t), (u - 10, top + ph + 16), _FONT, 0.4, _AXIS, 1, cv2.LINE_AA)
    for t in nice_ticks(y0, y1):
        v = int(round(float(py(np.array(t)))))
        cv2.line(img, (left, v), (left + pw, v), _GRID, 1)
        cv2.putText(img, _label(t), (26, v + 4), _FONT, 0.4, _AXIS, 1, cv2.LINE_AA)
    if diagonal:
        a, b = max(x0, y0), min(x1, y1)
        if b > a:
            p = (int(px(np.array(a))), int(py(np.array(a))))
            q = (int(px(np.array(b))), int(py(np.array(b))))
            cv2.line(img, p, q, (120, 120, 120), 1, cv2.LINE_AA)
    if zero_line and y0 < 0 < y1:
        v = int(round(float(py(np.array(0.0)))))
        cv2.line(img, (left, v), (left + pw, v), (120, 120, 120), 1, cv2.LINE_AA)
    for s in series:
        x, y = np.asarray(s.x, dtype=np.float64), np.asarray(s.y, dtype=np.float64)
        ok = np.isfinite(x) & np.isfinite(y)
        for u, v in zip(px(x[ok]), py(y[ok]), strict=True):
            cv2.circle(img, (int(round(u)), int(round(v))), radius, s.colour, -1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (left + pw, top + ph), _AXIS, 1)
    cv2.putText(img, title, (left, 20), _FONT, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    (tw, _), _ = cv2.getTextSize(xlabel, _FONT, 0.45, 1)
    cv2.putText(img, xlabel, (left + (pw - tw) // 2, h - 8), _FONT, 0.45, _AXIS, 1, cv2.LINE_AA)
    # The y label runs up the axis: drawn horizontally on a strip, then rotated.
    (tw, th), base = cv2.getTextSize(ylabel, _FONT, 0.45, 1)
    strip = np.full((th + base + 4, tw + 4, 3), 255, dtype=np.uint8)
    cv2.putText(strip, ylabel, (2, th + 2), _FONT, 0.45, _AXIS, 1, cv2.LINE_AA)
    strip = np.ascontiguousarray(np.rot90(strip))[:ph, :]
    sy = top + (ph - strip.shape[0]) // 2
    img[sy : sy + strip.shape[0], 2 : 2 + strip.shape[1]] = strip
    ly = top + 14
    for s in series:
        cv2.circle(img, (left + 12, ly - 4), 4, s.colour, -1, cv2.LINE_AA)
        text = f"{s.label} ({int(np.count_nonzero(np.isfinite(s.x) & np.isfinite(s.y)))})"
        cv2.putText(img, text, (left + 22, ly), _FONT, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        ly += 16
    return img


def hstack(panels: Sequence[np.ndarray]) -> np.ndarray:
    """Panels side by side (padded to the tallest), (H, sum W, 3) uint8."""
    hmax = max(p.shape[0] for p in panels)
    padded = [
        np.vstack([p, np.full((hmax - p.shape[0], p.shape[1], 3), 255, dtype=np.uint8)])
        for p in panels
    ]
    return np.hstack(padded)


def save_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB image as PNG; raises ConfigError when it cannot."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ConfigError(f"{path}: PNG encoding failed")
    try:
        path.write_bytes(buf.tobytes())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write the plot ({exc.strerror})") from None
    return path
