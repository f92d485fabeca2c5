"""Random viewpoints rendered by the frozen NerfTree, held in a pool that training draws from.

The pool holds `pool_size` renders; every few steps the oldest `render_batch` are replaced
by new ones, so over a run `R` viewpoints are rendered in batches (one renderer call per
batch) while each step still draws a full training batch. The viewpoints of chunk k are a
function of (seed, rank, k) alone, so a resumed run renders the same views; `state_dict`
records which chunk each slot holds, the Rects and the counters, and `load_state_dict`
re-renders exactly that pool (the Rects were predicted by earlier weights: they are kept).

Each render keeps the two boxes the Checking stage needs: the object's box from the
render's own opacity (alpha > 0.5), which matches renders to queries for the pose
loss, and Rect, the box DETR-DR itself predicts on the render, which the composites cut
the object out of (the paper's procedure).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from drwlc.geometry.boxes import mask_to_box


def draw_viewpoints(rng: np.random.Generator, n: int, gamma_min: float, gamma_max: float) -> np.ndarray:
    """(n, 3) viewpoints: theta in [0, 360), phi in [0, 90], gamma in [gamma_min, gamma_max]."""
    theta = rng.uniform(0.0, 360.0, n)
    phi = rng.uniform(0.0, 90.0, n)
    gamma = rng.uniform(gamma_min, gamma_max, n)
    return np.stack([theta, phi, gamma], -1)


def chunk_rng(seed: int, rank: int, chunk: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), 7919, int(rank), int(chunk)])


def refresh_steps(steps: int, refreshes: int) -> set[int]:
    """The steps (0-based) before which a chunk is re-rendered: `refreshes` spread evenly."""
    if refreshes <= 0:
        return set()
    return {int(np.floor(i * steps / refreshes)) for i in range(refreshes)}


class RenderPool:
    """Renders of random viewpoints: rgb (N, S, S, 3) float, alpha (N, S, S), viewpoints (N, 3),
    alpha boxes and Rect boxes [x, y, w, h] (N, 4; NaN where there is none)."""

    def __init__(self, renderer, size: int, fov_deg: float, gamma_range: tuple[float, float],
                 pool_size: int, render_batch: int, seed: int, rank: int = 0):
        self.renderer, self.size, self.fov_deg = renderer, int(size), float(fov_deg)
        self.gamma_range = gamma_range
        self.pool_size, self.render_batch = int(pool_size), int(render_batch)
        self.seed, self.rank = int(seed), int(rank)
        self.rgb = np.zeros((0, size, size, 3), np.float32)
        self.alpha = np.zeros((0, size, size), np.float32)
        self.viewpoints = np.zeros((0, 3))
        self.boxes = np.zeros((0, 4))
        self.rects = np.zeros((0, 4))
        self.slot_chunk = np.zeros(0, np.int64)   # the chunk each slot's render came from
        self.slot_index = np.zeros(0, np.int64)   # its place in that chunk
        self.chunk_sizes: dict[int, int] = {}     # views drawn for each chunk in the pool
        self.next_chunk = 0
        self.cursor = 0     # the oldest slot once the pool is full
        self.rendered = 0
        self.render_seconds = 0.0
        self._ahead = None  # (chunk, n, its renders) from `prerender`, for the next `render_chunk`

    def __len__(self) -> int:
        return int(self.viewpoints.shape[0])

    def _render(self, chunk: int, n: int) -> tuple:
        """Chunk `chunk`'s n views: viewpoints (n, 3), rgb, alpha and alpha boxes."""
        vp = draw_viewpoints(chunk_rng(self.seed, self.rank, chunk), n, *self.gamma_range)
        start = time.perf_counter()
        with torch.no_grad():
            out = self.renderer.render_viewpoints(vp, self.size, self.fov_deg, batch_size=n)
        rgb = out["rgb"].cpu().numpy().astype(np.float32)
        alpha = out["alpha"].cpu().numpy().astype(np.float32)
        self.render_seconds += time.perf_counter() - start
        boxes = np.array([mask_to_box(a > 0.5) or [np.nan] * 4 for a in alpha], dtype=np.float64).reshape(n, 4)
        return vp, rgb, alpha, boxes

    def prerender(self, n: int | None = None) -> None:
        """Render the next chunk now, for the next `render_chunk` to put in the pool without
        rendering (a chunk's renders depend on its index alone, so they are the same bits)."""
        n = self.render_batch if n is None else n
        self._ahead = (self.next_chunk, n, self._render(self.next_chunk, n))

    def render_chunk(self, n: int | None = None) -> slice:
        """Render the next chunk (or take `prerender`'s) and put it in the pool (replacing the
        oldest); its slice."""
        n = self.render_batch if n is None else n
        chunk = self.next_chunk
        ahead, self._ahead = self._ahead, None
        vp, rgb, alpha, boxes = ahead[2] if ahead is not None and ahead[:2] == (chunk, n) \
            else self._render(chunk, n)
        self.next_chunk += 1
        self.rendered += n
        if len(self) + n <= self.pool_size:
            at = len(self)
            self._grow(at + n)
        else:
            # Full: overwrite the oldest slots, cycling through the pool.
            n = min(n, self.pool_size)
            at = self.cursor if self.cursor + n <= self.pool_size else 0
            self.cursor = at + n
        sl = slice(at, at + n)
        self.rgb[sl], self.alpha[sl], self.viewpoints[sl] = rgb[:n], alpha[:n], vp[:n]
        self.boxes[sl], self.rects[sl] = boxes[:n], np.nan
        self.slot_chunk[sl], self.slot_index[sl] = chunk, np.arange(n)
        self.chunk_sizes[chunk] = len(vp)
        self.chunk_sizes = {c: k for c, k in self.chunk_sizes.items() if c in set(self.slot_chunk.tolist())}
        return sl

    def _grow(self, n: int) -> None:
        """Room for `n` renders (new slots empty)."""
        extra = n - len(self)
        if extra <= 0:
            return
        s = self.size
        self.rgb = np.concatenate([self.rgb, np.zeros((extra, s, s, 3), np.float32)])
        self.alpha = np.concatenate([self.alpha, np.zeros((extra, s, s), np.float32)])
        self.viewpoints = np.concatenate([self.viewpoints, np.zeros((extra, 3))])
        self.boxes = np.concatenate([self.boxes, np.full((extra, 4), np.nan)])
        self.rects = np.concatenate([self.rects, np.full((extra, 4), np.nan)])
        self.slot_chunk = np.concatenate([self.slot_chunk, np.full(extra, -1, np.int64)])
        self.slot_index = np.concatenate([self.slot_index, np.zeros(extra, np.int64)])

    def state_dict(self) -> dict:
        """What `load_state_dict` needs to rebuild this pool exactly (no pixels: they re-render)."""
        return {"slot_chunk": self.slot_chunk.tolist(), "slot_index": self.slot_index.tolist(),
                "chunk_sizes": {int(c): int(k) for c, k in self.chunk_sizes.items()},
                "rects": self.rects.tolist(), "next_chunk": self.next_chunk, "cursor": self.cursor,
                "rendered": self.rendered}

    def load_state_dict(self, state: dict) -> None:
        """Re-render the pool `state` describes, slot for slot, with its Rects and counters.

        Each chunk is rendered as it was the first time (all its views in one call), so the
        pixels are the same bits; re-rendering does not count in `rendered`."""
        self._grow(len(state["slot_chunk"]))
        self.slot_chunk = np.asarray(state["slot_chunk"], np.int64)
        self.slot_index = np.asarray(state["slot_index"], np.int64)
        self.chunk_sizes = {int(c): int(k) for c, k in state["chunk_sizes"].items()}
        for chunk, n in sorted(self.chunk_sizes.items()):
            vp, rgb, alpha, boxes = self._render(chunk, n)
            slots = np.nonzero(self.slot_chunk == chunk)[0]
            at = self.slot_index[slots]
            self.rgb[slots], self.alpha[slots], self.viewpoints[slots] = rgb[at], alpha[at], vp[at]
            self.boxes[slots] = boxes[at]
        self.rects = np.asarray(state["rects"], np.float64).reshape(-1, 4)
        self.next_chunk, self.cursor = int(state["next_chunk"]), int(state["cursor"])
        self.rendered = int(state["rendered"])

    def fill(self) -> None:
        while len(self) < self.pool_size:
            self.render_chunk(min(self.render_batch, self.pool_size - len(self)))

    def usable(self) -> np.ndarray:
        """Indices of renders in which the object is visible (an alpha box exists)."""
        return np.nonzero(np.isfinite(self.boxes[:, 0]))[0]

    def with_rect(self) -> np.ndarray:
        return np.nonzero(np.isfinite(self.rects[:, 0]))[0]
