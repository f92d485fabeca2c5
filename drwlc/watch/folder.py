"""The watch folder: what `drwlc.watch.render.render_views` writes (atomically, as one folder), read back.

* ``images/000000.png``: RGB renders composited on the white backdrop;
* ``alpha/000000.png``: the renderer's opacity as 8-bit gray;
* ``viewpoints.csv``: ``index,file_name,theta,phi,gamma``, one row a render;
* ``watch.json``: size, fov_deg, count and whatever ``meta`` the caller adds.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError
from drwlc.core.io import read_json

CSV_COLUMNS = ("index", "file_name", "theta", "phi", "gamma")
META_FILE = "watch.json"
VIEWPOINTS_FILE = "viewpoints.csv"


@dataclass
class WatchSet:
    """A watch folder read back: rows of (index, file_name, theta, phi, gamma) and meta."""

    root: Path
    indices: list[int]
    file_names: list[str]
    viewpoints: np.ndarray  # (N, 3)
    meta: dict

    def __len__(self) -> int:
        return len(self.file_names)


def read_watch(folder: str | os.PathLike) -> WatchSet:
    """Read and check a watch folder's viewpoints.csv (and watch.json when present)."""
    root = Path(folder)
    path = root / VIEWPOINTS_FILE
    if not path.is_file():
        raise InputError(f"{path}: watch viewpoints file not found")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or any(c not in reader.fieldnames for c in CSV_COLUMNS):
            raise InputError(f"{path}: header must have columns {','.join(CSV_COLUMNS)}")
        indices, names, vps = [], [], []
        for line, row in enumerate(reader, start=2):
            try:
                idx = int(row["index"])
                vp = [float(row[k]) for k in ("theta", "phi", "gamma")]
            except (TypeError, ValueError):
                raise InputError(f"{path}: line {line} has a non-numeric index, theta, phi or gamma") from None
            theta, phi, gamma = vp
            if not (all(math.isfinite(v) for v in vp) and 0 <= theta < 360 and -1e-9 <= phi <= 90 + 1e-9
                    and gamma > 0):
                raise InputError(f"{path}: line {line} viewpoint ({theta:g}, {phi:g}, {gamma:g}) is outside "
                                 f"theta in [0, 360), phi in [0, 90], gamma > 0")
            indices.append(idx)
            names.append(row["file_name"])
            vps.append(vp)
    if not names:
        raise InputError(f"{path}: the watch set is empty")
    meta = read_watch_meta(root) if (root / META_FILE).is_file() else {}
    return WatchSet(root=root, indices=indices, file_names=names,
                    viewpoints=np.asarray(vps, dtype=np.float64), meta=meta)


def read_watch_meta(folder: str | os.PathLike, require: tuple = (), stage: str = "") -> dict:
    """A watch folder's watch.json (size, fov_deg, count, gamma, strategy, ...); InputError if it
    is missing, does not parse, or lacks a key of `require` (naming the `stage` that needs it)."""
    path = Path(folder) / META_FILE
    meta = read_json(path, "watch metadata", "run the watch stage")
    if not isinstance(meta, dict):
        raise InputError(f"{path}: expected a JSON object")
    for key in require:
        if meta.get(key) is None:
            raise InputError(f"{path}: has no {key}, which {stage or 'this stage'} needs")
    return meta
