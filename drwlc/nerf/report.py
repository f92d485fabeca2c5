"""Held-out quality of a fitted NeRF: PSNR, SSIM and foreground-mask IoU, and the figure.

The held-out set (data/heldout) holds exact simulator renders at poses not in the rig, with
true masks. A real capture has no such set: its folder holds only a NO_GROUND_TRUTH marker,
and `heldout_available` says so, so the stage skips the ground-truth metrics instead of failing.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from drwlc.core.io import save_figure
from drwlc.nerf.data import Capture, load_capture


def heldout_available(folder) -> bool:
    folder = Path(folder)
    return (folder / "transforms.json").is_file() and not (folder / "NO_GROUND_TRUTH").is_file()


def load_heldout(folder) -> Capture:
    """The held-out views with their true masks (any number of frames; no centre check needed)."""
    return load_capture(folder, min_frames=1, centre_tolerance=None, masks=True)


def psnr(pred: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    """PSNR in dB per image of (N, H, W, 3) images in [0, 1]."""
    mse = ((pred - true) ** 2).mean((1, 2, 3)).clamp(min=1e-12)
    return -10.0 * torch.log10(mse)


def _gaussian(size: int = 11, sigma: float = 1.5) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float32) - (size - 1) / 2.0
    g = torch.exp(-x ** 2 / (2 * sigma ** 2))
    return g / g.sum()


def ssim(pred: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    """SSIM per image of (N, H, W, 3) images in [0, 1]: 11-pixel Gaussian window (sigma 1.5),
    K1 = 0.01, K2 = 0.03, computed per channel over valid windows and averaged, the usual
    definition (Wang et al. 2004) that NeRF papers report."""
    x = pred.permute(0, 3, 1, 2).float()
    y = true.permute(0, 3, 1, 2).float()
    c = x.shape[1]
    g = _gaussian()
    win = (g[:, None] * g[None, :]).expand(c, 1, -1, -1).contiguous()
    blur = lambda t: F.conv2d(t, win, groups=c)  # noqa: E731
    mx, my = blur(x), blur(y)
    sxx = blur(x * x) - mx ** 2
    syy = blur(y * y) - my ** 2
    sxy = blur(x * y) - mx * my
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx ** 2 + my ** 2 + c1) * (sxx + syy + c2))
    return s.mean((1, 2, 3))


def mask_iou(alpha: torch.Tensor, mask: torch.Tensor, threshold: float = 0.5) -> torch.Tensor:
    """IoU per image of alpha (N, H, W) > threshold against true masks (N, H, W) bool."""
    a = alpha > threshold
    inter = (a & mask).sum((1, 2)).float()
    union = (a | mask).sum((1, 2)).float()
    return torch.where(union > 0, inter / union.clamp(min=1), torch.ones_like(union))


@torch.no_grad()
def evaluate(renderer, heldout: Capture, batch_size: int = 8) -> dict:
    """Render every held-out view through `renderer`; mean metrics plus the renders.

    Returns {"psnr", "ssim", "mask_iou", "ms_per_view", "per_view": [...], "rgb": (N, H, W, 3)}.
    """
    t = time.perf_counter()
    out = renderer.render_c2w(heldout.c2w, (heldout.intrinsics.width, heldout.intrinsics.height),
                              intrinsics=heldout.intrinsics, batch_size=batch_size)
    ms = (time.perf_counter() - t) * 1000.0 / heldout.count
    rgb = out.rgb.clamp(0, 1)
    p, s, iou = psnr(rgb, heldout.images), ssim(rgb, heldout.images), mask_iou(out.alpha, heldout.masks)
    per_view = [{"file": f, "psnr": float(a), "ssim": float(b), "mask_iou": float(c)}
                for f, a, b, c in zip(heldout.files, p, s, iou)]
    return {"psnr": float(p.mean()), "ssim": float(s.mean()), "mask_iou": float(iou.mean()),
            "ms_per_view": ms, "per_view": per_view, "rgb": rgb}


def heldout_figure(heldout: Capture, rgb: torch.Tensor, metrics: list[dict], path: Path, views: int = 6) -> None:
    """Ground truth (top row) beside the NerfTree render (bottom row) for `views` held-out views,
    evenly spread over the set, each titled with its PSNR."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(views, heldout.count)
    if n == 0:
        return
    idx = np.linspace(0, heldout.count - 1, n).round().astype(int)
    fig, axes = plt.subplots(2, n, figsize=(1.9 * n, 4.1), squeeze=False)
    for col, i in enumerate(idx):
        axes[0, col].imshow(heldout.images[i].numpy())
        axes[0, col].set_title(Path(heldout.files[i]).stem, fontsize=7)
        axes[1, col].imshow(rgb[i].numpy())
        axes[1, col].set_title(f"{metrics[i]['psnr']:.1f} dB", fontsize=7)
        for r in range(2):
            axes[r, col].axis("off")
    axes[0, 0].text(-0.08, 0.5, "ground truth", transform=axes[0, 0].transAxes, rotation=90,
                    va="center", ha="right", fontsize=8)
    axes[1, 0].text(-0.08, 0.5, "NerfTree", transform=axes[1, 0].transAxes, rotation=90,
                    va="center", ha="right", fontsize=8)
    fig.suptitle("nerf_fit: held-out views", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def no_heldout_figure(path: Path, note: str) -> None:
    """The held-out figure's place when there is nothing to show (a capture with no frame held
    out): one panel saying so, so the declared output always exists."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 1.2))
    ax.axis("off")
    ax.text(0.5, 0.5, f"nerf_fit: no held-out figure\n{note}", ha="center", va="center", fontsize=8, wrap=True)
    save_figure(fig, path)
