"""The capture stage: simulate the rig (default) or import a user's folder, then the contact sheet."""

from __future__ import annotations

from pathlib import Path

from drwlc.capture.config import CaptureConfig
from drwlc.capture.folder import import_capture, write_no_ground_truth
from drwlc.capture.simulate import render_heldout, simulate_capture
from drwlc.core.io import read_rgb, save_figure
from drwlc.formats.transforms_json import read_transforms, rig_geometry


def contact_sheet(rig_dir: Path, path: Path, columns: int = 8) -> None:
    """A grid of every rig view, labelled with its (theta, phi), as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    transforms = read_transforms(rig_dir / "transforms.json")
    n = len(transforms.frames)
    rows = -(-n // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 1.3, rows * 1.4))
    for ax in axes.flat:
        ax.axis("off")
    for ax, frame in zip(axes.flat, transforms.frames):
        theta, phi, _ = frame.viewpoint
        ax.imshow(read_rgb(rig_dir / frame.file_path))
        ax.set_title(f"θ={theta:.1f} φ={phi:.0f}", fontsize=6)
    fig.suptitle(f"rig capture: {n} views", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def run_capture(cfg: CaptureConfig, rig, rig_gt, heldout, sheet) -> None:
    """The capture stage: simulate (default) or import a real capture, then the contact sheet."""
    rig_dir, gt_dir, heldout_dir, sheet = Path(rig), Path(rig_gt), Path(heldout), Path(sheet)
    if cfg.source == "simulate":
        simulate_capture(cfg, rig_dir, gt_dir)
        render_heldout(cfg, heldout_dir, rig_geometry(rig_dir / "transforms.json")[0])
    else:
        import_capture(Path(cfg.folder), rig_dir, cfg.size, cfg.fov_deg, heldout_dir, cfg.heldout_share)
        write_no_ground_truth(gt_dir, f"real capture from {cfg.folder}: no exact ground truth of the rig frames")
    contact_sheet(rig_dir, sheet)
