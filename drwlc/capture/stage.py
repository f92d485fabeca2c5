"""The capture stage: simulate the rig (default), import a user's folder, or make one from photos;
then the contact sheet and the capture's report (reports/capture/: sfm.json, cameras.png, masks.png)."""

from __future__ import annotations

import json
from pathlib import Path

from drwlc.capture.config import CaptureConfig
from drwlc.capture.folder import import_capture, write_no_ground_truth
from drwlc.capture.simulate import render_heldout, simulate_capture
from drwlc.core.io import atomic_dir, read_rgb, save_figure, write_json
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


def _import(cfg: CaptureConfig, folder: Path, rig_dir: Path, heldout_dir: Path, name: str | None = None,
            oriented: bool = False):
    return import_capture(folder, rig_dir, cfg.size, cfg.fov_deg, heldout_dir, cfg.heldout_share,
                          orient="given" if oriented else cfg.orient, scale=None if oriented else cfg.scale,
                          radius=cfg.norm_radius, source_name=name, aim=True if oriented else None)


def run_capture(cfg: CaptureConfig, rig, rig_gt, heldout, sheet, sfm=None, report=None, progress: bool = True,
                workers: int = 1) -> dict:
    """The capture stage: simulate (default), import a real capture, or structure from motion of
    photos (`drwlc.capture.photos`, its folder written to `sfm`), then the contact sheet and, with
    `report` (a folder), sfm.json, cameras.png and masks.png. Structure from motion runs on `workers`
    threads. Returns the report."""
    rig_dir, gt_dir, heldout_dir, sheet = Path(rig), Path(rig_gt), Path(heldout), Path(sheet)
    prepared = None
    if cfg.source == "simulate":
        simulate_capture(cfg, rig_dir, gt_dir)
        render_heldout(cfg, heldout_dir, rig_geometry(rig_dir / "transforms.json")[0])
        info = {"source": "simulate", "poses": "exact (the simulator's)", "masks": "exact (the simulator's)"}
    elif cfg.source == "photos":
        from drwlc.capture.photos import prepare_photos

        sfm_dir = Path(sfm) if sfm is not None else None
        with (atomic_dir(sfm_dir) if sfm_dir is not None else _scratch()) as tmp:
            prepared = prepare_photos(cfg, Path(tmp), progress, workers)
            _import(cfg, Path(tmp), rig_dir, heldout_dir, name=str(sfm_dir or cfg.folder), oriented=True)
        info = prepared.report
        write_no_ground_truth(gt_dir, f"photos from {cfg.folder}: no exact ground truth of the rig frames")
    else:
        _import(cfg, Path(cfg.folder), rig_dir, heldout_dir)
        rig_doc = json.loads((rig_dir / "transforms.json").read_text())
        info = {"source": "folder", "folder": str(cfg.folder), "frames": len(rig_doc["frames"]),
                "masks": {"from": rig_doc["masks"]}, "orientation": rig_doc["orientation"]}
        write_no_ground_truth(gt_dir, f"real capture from {cfg.folder}: no exact ground truth of the rig frames")
    if sfm is not None and cfg.source != "photos":
        with atomic_dir(Path(sfm)) as tmp:
            (tmp / "NO_SFM").write_text(f"capture.source: {cfg.source}: no structure from motion\n")
    contact_sheet(rig_dir, sheet)
    if report is not None:
        write_report(Path(report), info, rig_dir, heldout_dir, prepared, Path(sfm) if sfm is not None else None)
    return info


def _scratch():
    import tempfile

    return tempfile.TemporaryDirectory(prefix="drwlc-photos-")


def write_report(report: Path, info: dict, rig_dir: Path, heldout_dir: Path, prepared, sfm_dir: Path | None) -> None:
    """reports/capture/: sfm.json (`info`), cameras.png (the rig's cameras, held-out ones apart,
    around the sparse points of photos) and masks.png (the photos' masks, or the rig's frames)."""
    import numpy as np

    from drwlc.capture.figures import cameras_figure, masks_sheet, rig_sheet

    rig = read_transforms(rig_dir / "transforms.json", check_images=False).c2w()
    held_path = heldout_dir / "transforms.json"
    held_doc = json.loads(held_path.read_text()) if held_path.is_file() else {}
    held = read_transforms(held_path, check_images=False).c2w() if held_doc.get("source") == "capture" else None
    c2ws = rig if held is None else np.concatenate([rig, held])
    indices = list(range(len(rig), len(c2ws)))
    source = info["source"]
    if source == "simulate":
        title = f"the simulated rig: {len(rig)} cameras, poses exact"
    elif source == "folder":
        title = f"{len(c2ws)} cameras of {info['folder']}, up from the {info['orientation']['up_from']}"
    else:
        title = f"{info['registered']} of {info['photos']} photos registered, {info['points']} sparse points"
    cameras_figure(c2ws, report / "cameras.png", None if prepared is None else prepared.points,
                   None if prepared is None else prepared.colours, title + " (orange: held out)", indices)
    if prepared is not None and sfm_dir is not None and (sfm_dir / "masks").is_dir():
        masks_sheet(sfm_dir, prepared.names, report / "masks.png",
                    f"masks ({info['masks']['from']}): what lies outside is dimmed blue")
    else:
        rig_sheet(rig_dir, report / "masks.png", f"the object on white as nerf_fit sees it (masks: "
                                                 f"{info['masks'] if source == 'simulate' else info['masks']['from']})")
    write_json(report / "sfm.json", info)
