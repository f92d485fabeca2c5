"""A real camera's imperfections: exposure, white balance, blur and sensor noise.

The simulated capture, backgrounds and test sets put these on exact renders so they
look like photographs; learn's augmentation can put them on NeRF renders, which come
out clean, so the detector sees the look of a real capture while it trains.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drwlc.core.config import knob


@dataclass(frozen=True)
class CameraEffects:
    """Per-camera imperfections of a real capture; jitters are relative (0.05 = 5%).

    The defaults are the capture rig's (params.yaml capture.effects); other sections that
    carry effects (backgrounds, testsets, learn.augment) give their own defaults.
    """

    exposure_jitter: float = knob(0.05, 0.0, 0.5, help="exposure gain in 1 +- this")
    white_balance_jitter: float = knob(0.03, 0.0, 0.5, help="per-channel gain in 1 +- this")
    noise_std: float = knob(0.012, 0.0, 0.5, help="sensor noise std, share of full scale")
    blur_sigma: float = knob(0.5, 0.0, 5.0, help="Gaussian blur, px")

    def apply(self, rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Expose, white-balance, blur and add sensor noise to one uint8 RGB image."""
        x = self.apply_float(rgb.astype(np.float32) / 255.0, rng)
        return np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)

    @property
    def active(self) -> bool:
        return any((self.exposure_jitter, self.white_balance_jitter, self.noise_std, self.blur_sigma))

    def apply_float(self, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """`apply` on a float (H, W, 3) image in [0, 1]; the result is float32, unclipped."""
        x = np.asarray(x, dtype=np.float32)
        gain = 1.0 + rng.uniform(-self.exposure_jitter, self.exposure_jitter)
        balance = 1.0 + rng.uniform(-self.white_balance_jitter, self.white_balance_jitter, size=3)
        x = x * np.float32(gain) * balance.astype(np.float32)
        if self.blur_sigma > 0:
            x = cv2.GaussianBlur(x, (0, 0), self.blur_sigma)
        # Read noise plus shot noise that grows with the signal, as a real sensor.
        std = self.noise_std * np.sqrt(0.25 + 0.75 * np.clip(x, 0, 1))
        return x + rng.standard_normal(x.shape).astype(np.float32) * std


@dataclass(frozen=True)
class EvalCameraEffects:
    """Camera effects of the evaluation part of the split (`drwlc.sim.assets.EVAL_CAMERA_EFFECTS`):
    none of them is `CameraEffects`' (exposure, white balance, blur, noise), so a held-out set
    shows a camera no training input imitates. Each applies with probability `chance`:
    JPEG compression, vignetting, a tone curve (gamma and contrast), chromatic aberration
    (red and blue shifted apart by a pixel)."""

    chance: float = 0.5
    jpeg_quality: tuple = (25, 70)
    vignette: tuple = (0.2, 0.5)      # light lost at the corners
    tone_gamma: tuple = (0.7, 1.4)

    def apply(self, rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The effects drawn for one uint8 RGB image, in a camera's order (optics, tone, codec)."""
        x = rgb.astype(np.float32) / 255.0
        h, w = x.shape[:2]
        if rng.random() < self.chance:
            shift = int(rng.choice([-1, 1]))
            x = np.stack([np.roll(x[..., 0], shift, axis=1), x[..., 1], np.roll(x[..., 2], -shift, axis=1)], -1)
        if rng.random() < self.chance:
            yy, xx = np.mgrid[:h, :w].astype(np.float32)
            r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
            x = x * (1.0 - rng.uniform(*self.vignette) * np.clip(r2 / 2.0, 0, 1))[..., None]
        if rng.random() < self.chance:
            g, contrast = rng.uniform(*self.tone_gamma), rng.uniform(0.8, 1.25)
            x = np.clip((np.clip(x, 0, 1) ** g - 0.5) * contrast + 0.5, 0, 1)
        out = np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)
        if rng.random() < self.chance:
            quality = int(rng.integers(*self.jpeg_quality))
            ok, data = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
            out = cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        return out
