"""NerfTree rendering speed: the compiled tree, the torch tree and the network side by side.

    python benchmarks/nerf_render.py [--nerf data/nerf] [--views 16] [--size 128] [--repeats 5]
                                     [--threads 1] [--r5000 5000] [--jacobian-rays 5000]
                                     [--out reports/nerf_fit/render_benchmark.json]

All three renderers use the tree's coarse occupancy grid and the fitted sampling, so they place
the same coarse samples; the compiled tree (drwlc.nerf.march) marches each ray in one numba
kernel, the torch tree and the network run the torch path (the network's grids and MLP in
place of the tree's bricks). Views are at the rig radius and field of view of
data/nerf/meta.json, spread over azimuth and elevation. Each repeat renders every view through
all three, interleaved, so a busy machine slows them alike; medians over repeats are reported,
with the PSNR of the compiled against the torch tree render.

Then, at the check stage's size (`--size`, the rig's field of view, random viewpoints at
0.85-1.15 x the rig radius, batches of 16), the time the compiled tree takes to render
`--r5000` views, and the forward-mode pose Jacobian (P = 6) on `--jacobian-rays` rays of an
object crop. Targets (issue 14): <= 8 ms a 128 x 128 view, >= 10x the network, >= 40 dB
compiled vs torch, R = 5000 views in <= 90 s of rendering.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drwlc.core.io import write_json  # noqa: E402
from drwlc.geometry.viewpoint import viewpoint_to_c2w  # noqa: E402
from drwlc.nerf import load_renderer, march, read_meta  # noqa: E402
from drwlc.nerf.rays import Intrinsics, camera_rays  # noqa: E402
from drwlc.nerf.render import Renderer  # noqa: E402


def viewpoints(n: int, gamma: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(0, 360, n), rng.uniform(0, 80, n), np.full(n, gamma)], -1)


def check_viewpoints(n: int, gamma: float, seed: int = 1) -> np.ndarray:
    """As the check stage draws them: uniform azimuth and elevation, 0.85-1.15 x the radius."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(0, 360, n), rng.uniform(0, 90, n), gamma * rng.uniform(0.85, 1.15, n)], -1)


CPU_MS = {}  # process CPU ms a view by renderer name (less sensitive to a busy machine than wall time)


def timed(renderer, vp, size, fov, batch, torch_path: bool = False, name: str | None = None):
    """Wall ms a view and the render; `torch_path` forces the torch path of a tree renderer."""
    saved = march.available
    if torch_path:
        march.available = lambda: False
    try:
        t, c = time.perf_counter(), time.process_time()
        out = renderer.render_viewpoints(vp, size, fov, batch)
        if name:
            CPU_MS.setdefault(name, []).append((time.process_time() - c) * 1000.0 / len(vp))
        return (time.perf_counter() - t) * 1000.0 / len(vp), out
    finally:
        march.available = saved


def psnr(a, b) -> float:
    return float(-10 * np.log10(max(float(((a - b) ** 2).mean()), 1e-12)))


def render_many(renderer, vp, size, fov, batch) -> float:
    """Seconds to render all of `vp` in batches (as check's RenderPool)."""
    t = time.perf_counter()
    with torch.no_grad():
        for i in range(0, len(vp), batch):
            renderer.render_viewpoints(vp[i:i + batch], size, fov, batch)
    return time.perf_counter() - t


def crop_rays(renderer, gamma: float, fov: float, size: int, n: int):
    """About `n` rays of the pixels on the object (alpha > 0.5) of a few views, unit d."""
    vp = viewpoints(4, gamma, seed=3)
    intr = Intrinsics.from_fov(size, fov)
    c2w = torch.as_tensor(np.stack([viewpoint_to_c2w(*v) for v in vp]), dtype=torch.float32)
    alpha = renderer.render_c2w(c2w, size, fov).alpha.reshape(-1)
    o, d, _ = camera_rays(c2w, intr)
    o, d = o.reshape(-1, 3)[alpha > 0.5], d.reshape(-1, 3)[alpha > 0.5]
    reps = int(np.ceil(n / max(1, o.shape[0])))
    return o.repeat(reps, 1)[:n].contiguous(), d.repeat(reps, 1)[:n].contiguous()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nerf", default="data/nerf")
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (1 is fastest when the 2 cores are shared with other jobs)")
    ap.add_argument("--r5000", type=int, default=5000, help="views for the check-size render run (0: skip)")
    ap.add_argument("--jacobian-rays", type=int, default=5000, help="rays for the Jacobian timing (0: skip)")
    ap.add_argument("--out", default="reports/nerf_fit/render_benchmark.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if not march.available():
        print("the compiled marcher is unavailable (see the warning); nothing to compare", file=sys.stderr)
        return 1

    meta = read_meta(args.nerf)
    tree = load_renderer(args.nerf)
    net_loaded = load_renderer(args.nerf, network=True)
    # Same sampling: the network behind the tree's occupancy grid and sampling config.
    net = Renderer(net_loaded.field, tree.occupancy, tree.sampling, background=tree.background)
    gamma, fov = float(meta["rig_radius"]), float(meta["fov_deg"])
    vp = viewpoints(args.views, gamma)
    for torch_path in (False, True):  # warm up allocators, kernels, the lazy SH pool
        timed(tree, vp[:1], args.size, fov, 1, torch_path)
    timed(net, vp[:1], args.size, fov, 1)
    t_c, t_t, t_n = [], [], []
    for _ in range(args.repeats):
        ms, a = timed(tree, vp, args.size, fov, args.batch, name="compiled")
        t_c.append(ms)
        ms, b = timed(tree, vp, args.size, fov, args.batch, torch_path=True, name="torch_tree")
        t_t.append(ms)
        ms, c = timed(net, vp, args.size, fov, args.batch, name="network")
        t_n.append(ms)
    comp, tor, netm = statistics.median(t_c), statistics.median(t_t), statistics.median(t_n)
    result = {"size": args.size, "views": args.views, "batch": args.batch, "threads": args.threads,
              "repeats": args.repeats,
              "compiled_ms_per_view": round(comp, 2), "torch_tree_ms_per_view": round(tor, 2),
              "network_ms_per_view": round(netm, 2),
              "compiled_vs_network": round(netm / comp, 2), "compiled_vs_torch_tree": round(tor / comp, 2),
              "cpu_ms_per_view": {k: round(statistics.median(v), 2) for k, v in CPU_MS.items()},
              "compiled_vs_torch_psnr": round(psnr(a.rgb, b.rgb), 2),
              "compiled_vs_torch_alpha_max_diff": round(float((a.alpha - b.alpha).abs().max()), 4),
              "torch_tree_vs_network_psnr": round(psnr(b.rgb, c.rgb), 2),
              "compiled_samples_per_view": {k: v // args.views for k, v in a.stats.items()},
              "torch_samples_per_view": {k: v // args.views for k, v in b.stats.items()},
              "targets": {"compiled_ms_per_view": 8.0, "compiled_vs_network": 10.0, "compiled_vs_torch_psnr": 40.0,
                          "r5000_render_seconds": 90.0},
              "all_compiled_ms": [round(x, 2) for x in t_c], "all_torch_tree_ms": [round(x, 2) for x in t_t],
              "all_network_ms": [round(x, 2) for x in t_n]}
    if args.r5000 > 0:
        cvp = check_viewpoints(args.r5000, gamma)
        secs = render_many(tree, cvp, args.size, fov, 16)
        result.update({"r5000_views": args.r5000, "r5000_batch": 16, "r5000_render_seconds": round(secs, 1),
                       "r5000_ms_per_view": round(secs * 1000.0 / args.r5000, 2)})
    if args.jacobian_rays > 0:
        o, d = crop_rays(tree, gamma, fov, args.size, args.jacobian_rays)
        g = torch.Generator().manual_seed(0)
        dO, dD = torch.randn(o.shape[0], 3, 6, generator=g), 0.1 * torch.randn(o.shape[0], 3, 6, generator=g)
        tree.render_jacobian(o[:10], d[:10], dO[:10], dD[:10])
        ts = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            tree.render_jacobian(o, d, dO, dD)
            ts.append((time.perf_counter() - t) * 1000.0)
        t = time.perf_counter()
        with torch.no_grad():
            tree.render_rays(o, d)
        fwd = (time.perf_counter() - t) * 1000.0
        result.update({"jacobian_rays": int(o.shape[0]), "jacobian_params": 6,
                       "jacobian_ms": round(statistics.median(ts), 2), "forward_ms_same_rays": round(fwd, 2)})
    write_json(args.out, result)
    line = (f"{args.size}x{args.size}, {args.views} views, {args.threads} thread(s): compiled tree {comp:.1f} ms/view, "
            f"torch tree {tor:.1f}, network {netm:.1f} ({netm / comp:.1f}x the network, "
            f"{tor / comp:.1f}x the torch tree; "
            f"compiled vs torch {result['compiled_vs_torch_psnr']:.1f} dB)")
    if "r5000_render_seconds" in result:
        line += f"; R={args.r5000} views {result['r5000_render_seconds']:.1f} s"
    if "jacobian_ms" in result:
        line += f"; Jacobian {result['jacobian_rays']} rays x 6 {result['jacobian_ms']:.1f} ms"
    print(line + f" -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
