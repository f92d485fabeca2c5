"""A real camera's imperfections: exposure, white balance, blur and sensor noise.

The simulated capture, backgrounds and test sets put these on exact renders so they
look like photographs; learn's augmentation can put them on NeRF renders, which come
out clean, so the detector sees the look of a real capture while it trains.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drwlc.config import knob


@dataclass(frozen=True)
class CameraEffects:
    """Per-camera imperfections of a real capture; jitters are relative (0.05 = 5%).

    The defaults are the capture rig's (params.yaml capture.effects); other sections that
    carry effects (backgrounds, testsets, learn.augment) give their own defaults.
    """

    exposure_jitter: float = knob(0.05, 0.0, 0.5)
    white_balance_jitter: float = knob(0.03, 0.0, 0.5)
    noise_std: float = knob(0.012, 0.0, 0.5)  # sensor noise std (fraction of full scale)
    blur_sigma: float = knob(0.5, 0.0, 5.0)   # Gaussian blur in pixels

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
