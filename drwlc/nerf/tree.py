"""NerfTree (E-NeRF's two-depth tree): a coarse dense voxel grid and fine sparse voxels.

Depth 1 is the coarse `OccupancyGrid`: a dense grid whose occupied voxels are the only
places samples go. Depth 2 exists only inside occupied coarse voxels: each holds a brick of
``subdiv`` ^ 3 fine voxels, stored at their (subdiv + 1) ^ 3 vertices as raw density and
27 degree-2 SH coefficients. A query finds the coarse voxel, its brick and the fine voxel,
and interpolates the 8 vertices trilinearly (so renders are differentiable with respect to
the sample positions, hence the camera pose); no network is evaluated.

The tree implements the same `Field` interface as the network (`density`, `query`), so it
replaces the network behind the same `Renderer`.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
import torch.nn.functional as F

from drwlc.core.errors import InputError
from drwlc.nerf.field import density_activation
from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.sh import SH_CHANNELS

FORMAT = "drwlc-nerftree"
# 1: per-brick pools, raw density float32 and SH float16 (74 MB for the demo object);
# 2: the fine lattice's vertices once each (bricks share their faces), SH as uint8 codes
#    (19 MB; the in-memory tree is exactly what was saved). Both load.
VERSION = 2
RAW_EMPTY = -30.0


SH_LEVELS = 255  # SH coefficients are held as uint8 codes, per channel: offset + code x scale


def quantize_sh(sh: torch.Tensor):
    """uint8 codes (V, 27) and per-channel scale, offset (27,) of SH coefficients (V, 27): each
    channel's range split in 255 steps (measured: -3e-5 dB held-out PSNR on the demo tree)."""
    sh = sh.float()
    if sh.shape[0] == 0:
        return torch.zeros(0, SH_CHANNELS, dtype=torch.uint8), torch.ones(SH_CHANNELS), torch.zeros(SH_CHANNELS)
    lo, hi = sh.amin(0), sh.amax(0)
    scale = torch.where(hi > lo, (hi - lo) / SH_LEVELS, torch.ones_like(lo))
    codes = torch.round((sh - lo) / scale).clamp(0, SH_LEVELS).to(torch.uint8)
    return codes, scale, lo


def dequantize_sh(codes: torch.Tensor, scale: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """SH coefficients (V, 27) float32 of uint8 codes (quantize_sh's inverse)."""
    return (codes.float() * scale.float() + offset.float()).contiguous()


class NerfTree:
    """The tree; immutable once built (the compiled marcher caches views of its arrays).

    SH coefficients are held as uint8 codes with a per-channel scale and offset (`sh_codes`,
    `sh_scale`, `sh_offset`, what the compiled marcher reads) and, for the torch path, as their
    float32 values `sh_pool` (made on first use); float SH given to the constructor are
    quantized (-3e-5 dB held-out PSNR on the demo object), so both paths see the same tree.
    """

    def __init__(self, occupancy: OccupancyGrid, subdiv: int, brick_index: torch.Tensor,
                 sigma_pool: torch.Tensor, sh_pool: torch.Tensor | None = None, sh_codes=None,
                 sh_scale=None, sh_offset=None):
        self.occupancy = occupancy
        self.aabb = occupancy.aabb
        self.subdiv = int(subdiv)
        self.brick_index = brick_index.long()
        self.sigma_pool = sigma_pool.float().contiguous()
        if sh_codes is None:
            sh_codes, sh_scale, sh_offset = quantize_sh(sh_pool)
        self.sh_codes = sh_codes.to(torch.uint8).contiguous()
        self.sh_scale, self.sh_offset = sh_scale.float(), sh_offset.float()
        self._sh_pool = None  # the codes' float32 values, made when the torch path first needs them
        k1 = self.subdiv + 1
        self._corner = torch.tensor([(a * k1 + b) * k1 + c for a in (0, 1) for b in (0, 1) for c in (0, 1)])
        self._kernel_arrays = None

    def parameters(self):
        return []

    @property
    def sh_pool(self) -> torch.Tensor:
        """SH coefficients (V, 27) float32: the codes' values (what both render paths use)."""
        if self._sh_pool is None:
            self._sh_pool = dequantize_sh(self.sh_codes, self.sh_scale, self.sh_offset)
        return self._sh_pool

    def arrays(self, occupancy: OccupancyGrid | None = None):
        """The arrays the compiled marcher reads (`drwlc.nerf.march.TreeArrays`, zero-copy),
        marched with `occupancy` (default the tree's own coarse grid)."""
        from drwlc.nerf.march import TreeArrays

        if self._kernel_arrays is None:
            self._kernel_arrays = TreeArrays.of(self)
        return self._kernel_arrays.with_occupancy(occupancy)

    @property
    def bricks(self) -> int:
        return int(self.sigma_pool.shape[0] // (self.subdiv + 1) ** 3)

    # ---- queries ------------------------------------------------------------------------
    def _locate(self, x: torch.Tensor):
        """Vertex indices (N, 8) into the pools, trilinear weights (N, 8), and validity (N,)."""
        occ = self.occupancy
        k = self.subdiv
        g = (x - occ.aabb[0]) / occ.voxel
        c = g.detach().floor().long()
        inside = ((c >= 0) & (c < occ.res_t)).all(-1)
        c = torch.minimum(c.clamp(min=0), occ.res_t - 1)
        brick = self.brick_index[occ.flat_index(c)]
        valid = inside & (brick >= 0)
        local = ((g - c) * k).clamp(0.0, float(k))
        f = local.detach().floor().long().clamp(0, k - 1)
        frac = local - f
        k1 = k + 1
        base = brick.clamp(min=0) * k1 ** 3 + (f[:, 0] * k1 + f[:, 1]) * k1 + f[:, 2]
        idx = base[:, None] + self._corner[None, :]
        # Trilinear weights (N, 8) as an outer product of per-axis (1 - frac, frac), in the
        # corner order (a, b, c) -> (a * k1 + b) * k1 + c of `_corner`.
        wx, wy, wz = (torch.stack([1.0 - frac[:, i], frac[:, i]], -1) for i in range(3))
        w = ((wx[:, :, None] * wy[:, None, :]).reshape(-1, 4, 1) * wz[:, None, :]).reshape(-1, 8)
        return idx, w, valid

    def density(self, x: torch.Tensor) -> torch.Tensor:
        idx, w, valid = self._locate(x)
        raw = (self.sigma_pool[idx] * w).sum(-1)
        return torch.where(valid, density_activation(raw), torch.zeros_like(raw))

    def log_density(self, x: torch.Tensor) -> torch.Tensor:
        """log sigma (N,): the interpolated raw density without the activation's clamp (so its
        gradient, hence `drwlc.nerf.field.density_normals`, survives in opaque voxels);
        RAW_EMPTY outside the occupied bricks."""
        idx, w, valid = self._locate(x)
        raw = (self.sigma_pool[idx] * w).sum(-1)
        return torch.where(valid, raw, torch.full_like(raw, RAW_EMPTY))

    def query(self, x: torch.Tensor):
        idx, w, valid = self._locate(x)
        raw = (self.sigma_pool[idx] * w).sum(-1)
        sigma = torch.where(valid, density_activation(raw), torch.zeros_like(raw))
        sh = F.embedding_bag(idx, self.sh_pool, per_sample_weights=w, mode="sum")
        return sigma, sh

    # ---- baking -------------------------------------------------------------------------
    @classmethod
    @torch.no_grad()
    def bake(cls, field, occupancy: OccupancyGrid, subdiv: int = 3, chunk: int = 1 << 16) -> "NerfTree":
        """Evaluate `field` at the fine vertices of every occupied coarse voxel."""
        occ = OccupancyGrid.from_state(occupancy.state_dict())
        flat = torch.nonzero(occ.mask.reshape(-1))[:, 0]
        nx, ny, nz = occ.res
        cells = torch.stack([flat // (ny * nz), (flat // nz) % ny, flat % nz], -1)
        brick_index = torch.full((nx * ny * nz,), -1, dtype=torch.long)
        brick_index[flat] = torch.arange(flat.shape[0])
        k1 = subdiv + 1
        a = torch.arange(k1, dtype=torch.float32) / subdiv
        local = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)  # (k1^3, 3)
        sig_parts, sh_parts = [], []
        per = max(1, chunk // k1 ** 3)
        for i in range(0, cells.shape[0], per):
            c = cells[i:i + per].float()
            x = (occ.aabb[0] + (c[:, None, :] + local[None]) * occ.voxel).reshape(-1, 3)
            sigma, sh = field.query(x)
            sig_parts.append(torch.log(sigma.clamp(min=1e-13)).clamp(min=RAW_EMPTY))
            sh_parts.append(sh.to(torch.float16))
        sigma_pool = torch.cat(sig_parts) if sig_parts else torch.zeros(0)
        sh_pool = torch.cat(sh_parts) if sh_parts else torch.zeros(0, SH_CHANNELS, dtype=torch.float16)
        return cls(occ, subdiv, brick_index, sigma_pool, sh_pool.float())

    # ---- files --------------------------------------------------------------------------
    def lattice_ids(self) -> torch.Tensor:
        """Each pool vertex's index (V,) in the fine lattice of the whole grid; bricks that
        share a face hold the same vertices there (baked at the same points, so equal)."""
        return _lattice_ids(self.brick_index, self.occupancy.res, self.subdiv)

    def save(self, path, extra: dict | None = None) -> None:
        """Write the tree to `path` (a .pt file; torch.save of plain tensors and numbers): each
        lattice vertex once, in lattice order (the brick pools are rebuilt from brick_index)."""
        ids = self.lattice_ids()
        uniq, inv = torch.unique(ids, return_inverse=True)
        first = torch.full((uniq.numel(),), ids.numel(), dtype=torch.long)
        first.scatter_reduce_(0, inv, torch.arange(ids.numel()), reduce="amin")
        doc = {"format": FORMAT, "version": VERSION, "occupancy": self.occupancy.state_dict(),
               "subdiv": self.subdiv, "brick_index": self.brick_index.int(),
               "lattice_sigma": self.sigma_pool[first].clone(), "lattice_sh_codes": self.sh_codes[first].clone(),
               "sh_scale": self.sh_scale, "sh_offset": self.sh_offset, "extra": extra or {}}
        torch.save(doc, path)

    @classmethod
    def load(cls, path) -> tuple["NerfTree", dict]:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: NerfTree file not found (run the nerf_fit stage)")
        try:
            doc = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # noqa: BLE001 - any unreadable file is bad input here
            raise InputError(f"{path}: not a readable NerfTree ({type(e).__name__})") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise InputError(f"{path}: not a NerfTree file "
                             f"(format {doc.get('format') if isinstance(doc, dict) else None!r})")
        try:
            occ = OccupancyGrid.from_state(doc["occupancy"])
            if doc.get("version", 1) == 1:
                tree = cls(occ, doc["subdiv"], doc["brick_index"], doc["sigma_pool"], doc["sh_pool"])
            else:
                _, inv = torch.unique(_lattice_ids(doc["brick_index"].long(), occ.res, doc["subdiv"]),
                                      return_inverse=True)
                tree = cls(occ, doc["subdiv"], doc["brick_index"], doc["lattice_sigma"][inv],
                           sh_codes=doc["lattice_sh_codes"][inv], sh_scale=doc["sh_scale"], sh_offset=doc["sh_offset"])
        except (KeyError, IndexError, RuntimeError, TypeError) as e:
            raise InputError(f"{path}: damaged NerfTree file ({type(e).__name__}: {e})") from None
        return tree, doc.get("extra", {})

    def describe(self) -> dict:
        return {"aabb": self.aabb.tolist(), "coarse_res": self.occupancy.res, "subdiv": self.subdiv,
                "occupied_coarse_voxels": self.bricks,
                "fine_res": [r * self.subdiv for r in self.occupancy.res],
                "fine_vertices": int(self.sigma_pool.shape[0])}


def _lattice_ids(brick_index: torch.Tensor, res, subdiv: int) -> torch.Tensor:
    """Fine-lattice index of every pool vertex (B * (subdiv + 1)^3,), in pool order."""
    nx, ny, nz = res
    k, k1 = subdiv, subdiv + 1
    flat = torch.nonzero(brick_index >= 0)[:, 0]
    cell = torch.empty(flat.numel(), 3, dtype=torch.long)
    cell[brick_index[flat]] = torch.stack([flat // (ny * nz), (flat // nz) % ny, flat % nz], -1)
    a = torch.arange(k1)
    local = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)
    lat = (cell[:, None, :] * k + local[None]).reshape(-1, 3)
    return (lat[:, 0] * (ny * k + 1) + lat[:, 1]) * (nz * k + 1) + lat[:, 2]


def describe_json(tree: NerfTree) -> str:
    return json.dumps(tree.describe(), indent=1)
