"""From rendered radiance to what a camera driver publishes: lens blur, sensor noise, JPEG.

The renderer casts one ray per pixel, so edges are aliased; a small Gaussian (the lens' point
spread) softens them as real optics do. Sensor noise is Gaussian read noise plus shot noise that
grows with the square root of the signal, in 8-bit digital numbers. Each camera may have a small
gain difference, as real pairs do.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from stereoviz.errors import ConfigError


@dataclass(frozen=True)
class SensorModel:
    """``read_noise_dn``: σ of the signal-independent noise; ``shot_noise``: σ² per DN of signal
    (σ = sqrt(shot_noise · signal)); ``blur_sigma_px``: lens PSF; ``gain``: exposure multiplier."""

    read_noise_dn: float = 1.2
    shot_noise: float = 0.02
    blur_sigma_px: float = 0.55
    gain: float = 1.0


def expose(rgb: np.ndarray, rng: np.random.Generator | None, sensor: SensorModel) -> np.ndarray:
    """(H, W, 3) float32 radiance 0…1 → (H, W, 3) uint8 RGB with blur, gain and noise.

    ``rng`` None gives the noiseless image (blur and gain still apply).
    """
    img = np.asarray(rgb, dtype=np.float32) * np.float32(255.0 * sensor.gain)
    if sensor.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), sensor.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    if rng is not None and (sensor.read_noise_dn > 0 or sensor.shot_noise > 0):
        sigma = np.sqrt(sensor.read_noise_dn**2 + sensor.shot_noise * np.maximum(img, 0.0))
        img = img + sigma * rng.standard_normal(img.shape, dtype=np.float32)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 RGB image (baseline, 4:2:0, optimised Huffman tables)."""
    if not 1 <= int(quality) <= 100:
        raise ConfigError(f"jpeg quality: expected 1…100; found {quality}")
    ok, buf = cv2.imencode(
        ".jpg",
        cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
        [cv2.IMWRITE_JPEG_QUALITY, int(quality), cv2.IMWRITE_JPEG_OPTIMIZE, 1],
    )
    if not ok:  # pragma: no cover - cv2 fails only on invalid input shapes
        raise ConfigError(f"jpeg encoding failed for an image of shape {rgb.shape}")
    return buf.tobytes()
