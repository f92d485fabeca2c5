"""The fitted NeRF on disk (nerf_fit's `data/nerf/`), and loading it back as a frozen renderer.

The folder holds

* ``tree.pt``: the baked NerfTree (what every later stage renders from);
* ``network.pt``: the fitted network field with its occupancy grid, for comparison and
  for anything that wants to keep training it;
* ``meta.json``: the sampling both were rendered with, the capture's field of view and rig
  radius (so later stages can fill defaults), the scene box and the fit's summary.

Both files carry the same sampling, so a tree render and a network render of one view
take the same samples.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import torch

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_write_bytes, read_json, write_json
from drwlc.nerf.field import GridField
from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.render import Renderer, SamplingConfig
from drwlc.nerf.tree import NerfTree

TREE_FILE = "tree.pt"
NETWORK_FILE = "network.pt"
META_FILE = "meta.json"
NETWORK_FORMAT = "drwlc-nerf-network"
WHITE = (1.0, 1.0, 1.0)  # the rig's backdrop, so renders composite like the capture


def save_network(path, field: GridField, occupancy: OccupancyGrid, sampling: SamplingConfig,
                 log_gain: torch.Tensor | None = None) -> None:
    """Write the network field, its occupancy grid and sampling atomically (plain tensors only)."""
    doc = {"format": NETWORK_FORMAT, "version": 1, "field_config": field.config(),
           "state_dict": {k: v.detach().cpu() for k, v in field.state_dict().items()},
           "occupancy": occupancy.state_dict(), "sampling": sampling.to_dict(),
           "log_gain": None if log_gain is None else log_gain.detach().cpu()}
    buf = io.BytesIO()
    torch.save(doc, buf)
    atomic_write_bytes(path, buf.getvalue())


def write_artifact(folder: Path, tree: NerfTree, field: GridField, occupancy: OccupancyGrid,
                   sampling: SamplingConfig, meta: dict, log_gain: torch.Tensor | None = None) -> None:
    """Fill `folder` (normally a temporary one that `atomic_dir` renames into place)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tree.save(folder / TREE_FILE, extra={"sampling": sampling.to_dict()})
    save_network(folder / NETWORK_FILE, field, occupancy, sampling, log_gain)
    # Which NeRF this is: the watch renders and the models trained on them carry it, so a model
    # is never refined against another object's NeRF (`drwlc.refine.check_nerf`).
    nerf_id = hashlib.sha256((folder / TREE_FILE).read_bytes()).hexdigest()[:16]
    write_json(folder / META_FILE, {**meta, "nerf_id": nerf_id, "sampling": sampling.to_dict(),
                                    "tree": tree.describe()})


def read_meta(path="data/nerf") -> dict:
    """meta.json of a fitted NeRF folder; InputError if missing or unreadable."""
    p = Path(path) / META_FILE
    meta = read_json(p, "NeRF metadata", f"{Path(path)} is not a fitted NeRF; run the nerf_fit stage")
    if not isinstance(meta, dict) or not isinstance(meta.get("sampling"), dict):
        raise InputError(f"{p}: missing field sampling (not written by nerf_fit?)")
    return meta


def _sampling(d: dict, where: Path) -> SamplingConfig:
    try:
        return SamplingConfig(**d)
    except TypeError as e:
        raise InputError(f"{where}: bad sampling record ({e})") from None


def load_network(path) -> tuple[GridField, OccupancyGrid, SamplingConfig]:
    """The network field (frozen, eval mode), its occupancy grid and sampling from network.pt."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: network checkpoint not found (run the nerf_fit stage)")
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unreadable file is bad input here
        raise InputError(f"{path}: not a readable network checkpoint ({type(e).__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != NETWORK_FORMAT:
        raise InputError(f"{path}: not a drwlc network checkpoint")
    cfg = doc["field_config"]
    field = GridField(cfg["aabb"], cfg["levels"], cfg["features"], cfg["hidden"])
    try:
        field.load_state_dict(doc["state_dict"])
    except RuntimeError as e:
        raise InputError(f"{path}: checkpoint does not match its field config ({str(e).splitlines()[0]})") from None
    field.eval().requires_grad_(False)
    return field, OccupancyGrid.from_state(doc["occupancy"]), _sampling(doc["sampling"], path)


def load_renderer(path="data/nerf", network: bool = False, background=WHITE) -> Renderer:
    """A frozen `Renderer` of the fitted NeRF in `path`: the NerfTree (default) or the network.

    ``renderer.render_viewpoints(viewpoints (N, 3), size, fov_deg, batch_size)`` returns rgb
    (N, H, W, 3) in [0, 1] composited on white, alpha (N, H, W) and z-depth (N, H, W).
    Nothing is trainable; renders are still differentiable with respect to a pose tensor
    that requires grad.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise InputError(f"{folder}: fitted NeRF folder not found (run the nerf_fit stage)")
    meta = read_meta(folder)
    if network:
        field, occ, sampling = load_network(folder / NETWORK_FILE)
        return Renderer(field, occ, sampling, background=background)
    tree, extra = NerfTree.load(folder / TREE_FILE)
    sampling = _sampling(extra.get("sampling") or meta["sampling"], folder / TREE_FILE)
    return Renderer(tree, tree.occupancy, sampling, background=background)
