"""Watching: the viewpoints the NeRF is rendered from, and the rendered watch set.

Three strategies, all over theta in [0, 360) and phi in [0, 90] at one radius gamma,
with N = 360 / theta_step azimuths and M = 90 / phi_step + 1 elevations (phi inclusive
of 0 and 90), so every strategy yields M x N viewpoints:

* ``loop``: M elevation loops phi = 0, phi_step, ..., 90, each with the N azimuths
  0, theta_step, ..., 360 - theta_step (loop by loop, azimuth fastest);
* ``helix``: one route of M x N points; point k has azimuth (k * theta_step) mod 360
  and elevation 90 * k / (M N - 1), so the azimuth advances by the step at every
  point while the elevation rises evenly from exactly 0 to exactly 90;
* ``random``: M x N viewpoints drawn from a seeded generator. With
  ``random_distribution: angles`` (the default) theta ~ U[0, 360) and phi ~ U[0, 90):
  uniform in the angles, the same ranges as the paper's grids, so views crowd toward
  the pole as the grid strategies' do. ``sphere`` draws sin(phi) ~ U[0, 1), uniform
  over the area of the upper hemisphere of view directions.

The paper's configurations: steps (theta, phi) = (10, 30) -> 144, (5, 30) -> 288,
(10, 15) -> 252, (5, 15) -> 504; and (2, 5) -> 3420.

The watch folder `render_views` writes (atomically, as one folder):

* ``images/000000.png``: RGB renders composited on the white backdrop;
* ``alpha/000000.png``: the renderer's opacity as 8-bit gray;
* ``viewpoints.csv``: ``index,file_name,theta,phi,gamma``, one row a render;
* ``watch.json``: size, fov_deg, count and whatever ``meta`` the caller adds.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Protocol

import numpy as np
from tqdm import tqdm

from drwlc.config import knob
from drwlc.errors import InputError
from drwlc.io import atomic_dir, atomic_write_text, read_json, write_json, write_png
from drwlc.poses import rig_geometry  # the rig's radius and field of view, as the capture recorded them

STRATEGIES = ("loop", "helix", "random")
RANDOM_DISTRIBUTIONS = ("angles", "sphere")
CSV_COLUMNS = ("index", "file_name", "theta", "phi", "gamma")
META_FILE = "watch.json"
VIEWPOINTS_FILE = "viewpoints.csv"
DEFAULT_WHERE = "params.yaml: watch"


class Renderer(Protocol):
    """What watch needs of a renderer (the fitted NeRF, or a fake in tests).

    `render_viewpoints` takes an (N, 3) float64 numpy array of (theta, phi, gamma), the
    square image size, the field of view in degrees and its camera batch size, and returns
    an object with `rgb` and `alpha` attributes (drwlc.nerf's RenderResult), a mapping
    with those keys, or a tuple (rgb, alpha, depth): rgb (N, H, W, 3) floats in [0, 1]
    composited on white, alpha (N, H, W) in [0, 1]; numpy arrays or torch tensors.
    """

    def render_viewpoints(self, viewpoints, size, fov_deg, batch_size): ...


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _steps(total: float, step, name: str, where: str) -> int:
    if not _is_number(step) or step <= 0:
        raise InputError(f"{where}.{name}={step!r} must be a positive number of degrees")
    n = total / step
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise InputError(f"{where}.{name}={step!r} must divide {total:g}")
    return int(round(n))


def view_counts(theta_step, phi_step, where: str = DEFAULT_WHERE) -> tuple[int, int]:
    """(N azimuths a loop, M elevations) for the steps; InputError naming a bad step."""
    n = _steps(360.0, theta_step, "theta_step", where)
    m = _steps(90.0, phi_step, "phi_step", where) + 1
    return n, m


def loop_viewpoints(theta_step, phi_step, gamma: float, where: str = DEFAULT_WHERE) -> np.ndarray:
    """M loops of constant elevation, each with N evenly spaced azimuths: (M N, 3)."""
    n, m = view_counts(theta_step, phi_step, where)
    theta = np.arange(n) * (360.0 / n)
    phi = np.arange(m) * (90.0 / (m - 1))
    t, p = np.meshgrid(theta, phi)  # rows: loops (phi), columns: azimuths
    return np.stack([t.ravel(), p.ravel(), np.full(m * n, float(gamma))], 1)


def helix_viewpoints(theta_step, phi_step, gamma: float, where: str = DEFAULT_WHERE) -> np.ndarray:
    """One route of M N points: azimuth + step each point, elevation 0 -> 90 evenly."""
    n, m = view_counts(theta_step, phi_step, where)
    k = np.arange(m * n)
    theta = np.remainder(k * (360.0 / n), 360.0)
    phi = 90.0 * k / (m * n - 1)
    return np.stack([theta, phi, np.full(m * n, float(gamma))], 1)


def random_viewpoints(theta_step, phi_step, gamma: float, seed: int = 0,
                      distribution: str = "angles", where: str = DEFAULT_WHERE) -> np.ndarray:
    """M N seeded random viewpoints, uniform in (theta, phi) or over the hemisphere."""
    n, m = view_counts(theta_step, phi_step, where)
    if distribution not in RANDOM_DISTRIBUTIONS:
        raise InputError(f"{where}.random_distribution={distribution!r} must be one of "
                         f"{', '.join(RANDOM_DISTRIBUTIONS)}")
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, 360.0, m * n)
    u = rng.uniform(0.0, 1.0, m * n)
    phi = 90.0 * u if distribution == "angles" else np.degrees(np.arcsin(u))
    return np.stack([theta, phi, np.full(m * n, float(gamma))], 1)


@dataclass(frozen=True)
class WatchConfig:
    """The `watch` section of params.yaml. `gamma` / `fov_deg` None: the capture rig's."""

    strategy: str = knob("loop", choices=STRATEGIES)
    # Degrees between views in azimuth / loops in elevation; `view_counts` checks they divide 360 / 90.
    theta_step: object = knob(2.0)
    phi_step: object = knob(5.0)
    gamma: float | None = knob(None, 1e-6, 1e6)   # camera distance; null: the rig radius
    fov_deg: float | None = knob(None, 1e-3, 179.999)  # null: the rig's field of view
    size: int = knob(128, 8, 4096)
    batch_size: int = knob(8, 1, None)            # views a renderer call (the NeRF's camera batch)
    random_distribution: str = knob("angles", choices=RANDOM_DISTRIBUTIONS)
    seed: int = knob(0, 0, 2**31 - 1)
    threads: int = knob(1, 1, 256)                # torch threads while rendering

    def validate(self, where) -> None:
        view_counts(self.theta_step, self.phi_step, str(where))

    def resolve(self, rig_radius: float | None, rig_fov_deg: float | None,
                where: str = DEFAULT_WHERE) -> "WatchConfig":
        """A copy with gamma and fov_deg filled from the rig where they are null."""
        gamma = self.gamma if self.gamma is not None else rig_radius
        fov = self.fov_deg if self.fov_deg is not None else rig_fov_deg
        if gamma is None:
            raise InputError(f"{where}.gamma is null and no rig radius is known: set watch.gamma")
        if fov is None:
            raise InputError(f"{where}.fov_deg is null and no rig field of view is known: set watch.fov_deg")
        check_render_args(self.size, fov, self.batch_size, where)
        return replace(self, gamma=float(gamma), fov_deg=float(fov))

    def viewpoints(self) -> np.ndarray:
        if self.gamma is None:
            raise InputError("watch.gamma is unresolved: call WatchConfig.resolve first")
        return watch_viewpoints(self.strategy, self.theta_step, self.phi_step, self.gamma,
                                seed=self.seed, random_distribution=self.random_distribution)


def watch_viewpoints(strategy: str, theta_step, phi_step, gamma: float, seed: int = 0,
                     random_distribution: str = "angles", where: str = DEFAULT_WHERE) -> np.ndarray:
    """The (M N, 3) viewpoints (theta, phi, gamma) of a strategy; InputError on bad params."""
    if strategy == "loop":
        return loop_viewpoints(theta_step, phi_step, gamma, where)
    if strategy == "helix":
        return helix_viewpoints(theta_step, phi_step, gamma, where)
    if strategy == "random":
        return random_viewpoints(theta_step, phi_step, gamma, seed, random_distribution, where)
    raise InputError(f"{where}.strategy={strategy!r} must be one of {', '.join(STRATEGIES)}")


def check_render_args(size, fov_deg, batch_size, where: str = DEFAULT_WHERE) -> None:
    if isinstance(size, bool) or not isinstance(size, int) or not 8 <= size <= 4096:
        raise InputError(f"{where}.size={size!r} must be an integer number of pixels in [8, 4096]")
    if not _is_number(fov_deg) or not 0 < fov_deg < 180:
        raise InputError(f"{where}.fov_deg={fov_deg!r} must be degrees in (0, 180)")
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise InputError(f"{where}.batch_size={batch_size!r} must be a positive integer")


def _numpy(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _to_uint8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x.astype(np.float32) * 255.0), 0, 255).astype(np.uint8)


def file_name(index: int) -> str:
    return f"images/{index:06d}.png"


def alpha_name(index: int) -> str:
    return f"alpha/{index:06d}.png"


def render_views(renderer: Renderer, viewpoints, size: int, fov_deg: float, batch_size: int,
                 out_dir: str | os.PathLike, meta: dict | None = None, progress: bool = True) -> Path:
    """Render every viewpoint in batches and write the watch folder atomically.

    The folder replaces `out_dir` only when every render has been written; a failure
    leaves an earlier `out_dir` as it was. Returns `out_dir`.
    """
    vp = np.asarray(viewpoints, dtype=np.float64)
    if vp.ndim != 2 or vp.shape[1] != 3 or len(vp) == 0:
        raise InputError(f"watch: viewpoints must be a non-empty (N, 3) array, got shape {vp.shape}")
    check_render_args(size, fov_deg, batch_size, "watch")
    out_dir = Path(out_dir)
    rows = []
    try:
        import torch

        no_grad = torch.no_grad()
    except ImportError:  # a renderer without torch
        no_grad = contextlib.nullcontext()
    with atomic_dir(out_dir) as tmp, no_grad, tqdm(total=len(vp), desc="watch", unit="view",
                                                   disable=not progress) as bar:
        for start in range(0, len(vp), batch_size):
            chunk = vp[start:start + batch_size]
            out = renderer.render_viewpoints(chunk, size=size, fov_deg=fov_deg, batch_size=batch_size)
            if hasattr(out, "rgb") and hasattr(out, "alpha"):  # drwlc.nerf's RenderResult
                rgb, alpha = out.rgb, out.alpha
            elif isinstance(out, Mapping):
                rgb, alpha = out["rgb"], out["alpha"]
            else:
                rgb, alpha = out[0], out[1]
            rgb, alpha = _numpy(rgb), _numpy(alpha)
            if rgb.ndim != 4 or rgb.shape[0] != len(chunk) or rgb.shape[-1] != 3:
                raise ValueError(f"renderer returned rgb of shape {rgb.shape} for {len(chunk)} viewpoints")
            if alpha.ndim == 4 and alpha.shape[-1] == 1:
                alpha = alpha[..., 0]
            if alpha.shape != rgb.shape[:3]:
                raise ValueError(f"renderer returned alpha of shape {alpha.shape}, rgb {rgb.shape}")
            for j in range(len(chunk)):
                i = start + j
                if not (np.all(np.isfinite(rgb[j])) and np.all(np.isfinite(alpha[j]))):
                    theta, phi, gamma = chunk[j]
                    raise InputError(f"watch: the renderer produced non-finite values at viewpoint {i} "
                                     f"(theta={theta:g}, phi={phi:g}, gamma={gamma:g})")
                write_png(tmp / file_name(i), _to_uint8(rgb[j]))
                write_png(tmp / alpha_name(i), _to_uint8(alpha[j]))
                rows.append((i, file_name(i), *(float(v) for v in chunk[j])))
            bar.update(len(chunk))
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        for i, name, theta, phi, gamma in rows:
            writer.writerow([i, name, repr(theta), repr(phi), repr(gamma)])
        atomic_write_text(tmp / VIEWPOINTS_FILE, buf.getvalue())
        write_json(tmp / META_FILE, {**(meta or {}), "count": len(rows), "size": size,
                                     "fov_deg": float(fov_deg)})
    return out_dir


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


def run_watch(cfg: WatchConfig, nerf, rig, out, progress: bool = True) -> int:
    """The watch stage: the strategy's viewpoints rendered by the NerfTree in `nerf` into `out`;
    null gamma / fov_deg come from the rig capture in `rig`. Returns the number of views."""
    import torch

    from drwlc.nerf import load_renderer, read_meta  # lazy: torch and the NeRF only when rendering

    if cfg.gamma is None or cfg.fov_deg is None:
        cfg = cfg.resolve(*rig_geometry(Path(rig) / "transforms.json"))
    viewpoints = cfg.viewpoints()
    # One thread by default: the renderer gains little from a second and loses 5-20x when
    # the other core is busy (OpenMP spinning; measured 44 vs 213-993 ms a view).
    torch.set_num_threads(cfg.threads)
    render_views(load_renderer(nerf), viewpoints, cfg.size, cfg.fov_deg, cfg.batch_size, out,
                 meta={"strategy": cfg.strategy, "theta_step": cfg.theta_step, "phi_step": cfg.phi_step,
                       "gamma": cfg.gamma, "seed": cfg.seed, "random_distribution": cfg.random_distribution,
                       "nerf_id": read_meta(nerf).get("nerf_id")},
                 progress=progress)
    return len(viewpoints)
