"""The capture's pictures in reports/capture/: the cameras around the sparse points, and the masks
cut from the photos (what the user checks before fitting a NeRF to them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drwlc.core.io import read_gray, read_rgb, save_figure

SHEET_COLUMNS = 8
SHEET_MAX = 64  # frames on the masks' contact sheet


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def cameras_figure(c2ws: np.ndarray, path: Path, points: np.ndarray | None = None, colours: np.ndarray | None = None,
                   title: str = "", held: list[int] | None = None) -> None:
    """The cameras (rig frame, OpenGL c2w (N, 4, 4)) from above and from the side, each a dot and
    its viewing direction, around the sparse `points` (their `colours`) when there are any; the
    `held` frames (held out for evaluation) in another colour."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    centres = c2ws[:, :3, 3]
    look = -c2ws[:, :3, 2]
    reach = float(np.median(np.linalg.norm(centres, axis=1)))
    held = set(held or [])
    for ax, (a, b), name in zip(axes, ((0, 1), (0, 2)), ("from above (x, y)", "from the side (x, z)")):
        if points is not None and len(points):
            near = np.linalg.norm(points, axis=1) < 2.5 * reach
            rgb = colours[near] / 255.0 if colours is not None else "0.6"
            ax.scatter(points[near, a], points[near, b], s=1, c=rgb, alpha=0.6, linewidths=0)
        for i, (c, d) in enumerate(zip(centres, look)):
            colour = "tab:orange" if i in held else "tab:blue"
            ax.plot(c[a], c[b], "o", ms=3, color=colour)
            ax.plot([c[a], c[a] + 0.15 * reach * d[a]], [c[b], c[b] + 0.15 * reach * d[b]], "-", lw=0.8, color=colour)
        ax.plot(0, 0, "+", color="k", ms=10)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.set_xlim(-1.4 * reach, 1.4 * reach)
        ax.set_ylim(-1.4 * reach, 1.4 * reach)
    fig.suptitle(title or f"{len(c2ws)} cameras (blue; orange: held out), + the point they look at", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def masks_sheet(folder: Path, names: list[str], path: Path, title: str) -> None:
    """Each photo of `folder`/images with its mask (`folder`/masks, same stem) shown: what lies
    outside the mask dimmed and tinted, the cut's outline drawn."""
    import cv2

    plt = _plt()
    names = names[:SHEET_MAX]
    rows = -(-len(names) // SHEET_COLUMNS)
    fig, axes = plt.subplots(rows, SHEET_COLUMNS, figsize=(SHEET_COLUMNS * 1.6, rows * 1.3), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, name in zip(axes.flat, names):
        rgb = read_rgb(folder / "images" / name).astype(np.float32)
        mask = read_gray(folder / "masks" / f"{Path(name).stem}.png").astype(np.float32)[..., None] / 255.0
        shown = rgb * mask + (0.25 * rgb + 0.75 * np.array([40.0, 60.0, 160.0])) * (1.0 - mask)
        edge = cv2.morphologyEx((mask[..., 0] >= 0.5).astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
        shown[edge > 0] = (255.0, 220.0, 0.0)
        ax.imshow(np.clip(shown, 0, 255).astype(np.uint8))
        ax.set_title(Path(name).name, fontsize=5)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def rig_sheet(rig_dir: Path, path: Path, title: str) -> None:
    """The rig's frames as nerf_fit sees them (the object on white), when the masks were given or
    exact: the first SHEET_MAX, SHEET_COLUMNS a row."""
    plt = _plt()
    images = sorted((Path(rig_dir) / "images").glob("*.png"))[:SHEET_MAX]
    rows = max(1, -(-len(images) // SHEET_COLUMNS))
    fig, axes = plt.subplots(rows, SHEET_COLUMNS, figsize=(SHEET_COLUMNS * 1.3, rows * 1.3), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, p in zip(axes.flat, images):
        ax.imshow(read_rgb(p))
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
