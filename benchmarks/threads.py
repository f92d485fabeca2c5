"""Do 2 torch threads pay on this machine? The trained stages' hot loops at 1 and 2 threads.

Each measurement runs in a fresh process (a thread pool is set once per process), and the
thread counts alternate (1, 2, 1, 2, ...) so a neighbour's load falls on both alike. The
work is the default params.yaml's, shortened:

* ``nerf_fit``: `drwlc.nerf.train.fit` on the simulated rig capture, ``--nerf-steps`` steps;
* ``learn``: `drwlc.detr.train.train` (data, augmentation, the DETR-DR step) on synthetic
  renders at the watch size, ``--learn-steps`` steps;
* ``render``: the check pool's NerfTree renders (`RenderPool.render_chunk`, render_batch
  views a call) of a tree baked from a short fit, ``--render-chunks`` chunks.

    python benchmarks/threads.py --repeats 2

prints one JSON line a measurement and a summary (median seconds a unit, 1 vs 2 threads).
On shared cores the numbers move with the neighbours' load: compare rows of one run only.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _params(section: str) -> dict:
    import yaml

    return yaml.safe_load((ROOT / "params.yaml").read_text())[section]


def _capture(work: Path) -> Path:
    from drwlc.config import from_params
    from drwlc.rig import CaptureConfig, simulate_capture

    rig = work / "rig"
    if not (rig / "transforms.json").is_file():
        simulate_capture(from_params(CaptureConfig, _params("capture"), "capture"), rig, work / "rig_gt")
    return rig


def time_nerf(work: Path, steps: int) -> dict:
    from drwlc.config import from_params
    from drwlc.nerf.config import NerfFitConfig
    from drwlc.nerf.data import load_capture
    from drwlc.nerf.train import fit

    cfg = from_params(NerfFitConfig, {**_params("nerf_fit"), "steps": steps}, "nerf_fit")
    capture = load_capture(_capture(work), cfg.min_frames, cfg.centre_tolerance)
    result = fit(capture, cfg, progress=False)
    return {"seconds": result.train_seconds, "units": steps, "unit": "step"}


def time_render(work: Path, chunks: int) -> dict:
    from drwlc.config import from_params
    from drwlc.check.views import RenderPool
    from drwlc.nerf.config import NerfFitConfig
    from drwlc.nerf.data import load_capture
    from drwlc.nerf.render import Renderer
    from drwlc.nerf.train import bake_tree, fit

    cfg = from_params(NerfFitConfig, {**_params("nerf_fit"), "steps": 200}, "nerf_fit")
    capture = load_capture(_capture(work), cfg.min_frames, cfg.centre_tolerance)
    result = fit(capture, cfg, progress=False)
    tree = bake_tree(result, capture, cfg)
    renderer = Renderer(tree, tree.occupancy, result.sampling, background=(1.0, 1.0, 1.0))
    check = _params("check")
    pool = RenderPool(renderer, capture.intrinsics.width, capture.fov_deg,
                      (0.85 * capture.radius, 1.15 * capture.radius), check["pool_size"], check["render_batch"], 0)
    pool.render_chunk()  # the marcher compiles on its first call
    start = time.perf_counter()
    for _ in range(chunks):
        pool.render_chunk()
    return {"seconds": time.perf_counter() - start, "units": chunks * check["render_batch"], "unit": "view"}


def time_learn(work: Path, steps: int, threads: int) -> dict:
    from drwlc.detr.synthetic import write_synthetic_renders
    from drwlc.detr.train import train

    renders = work / "renders"
    labels = renders / "labels.json"
    size = int(_params("watch")["size"])
    if not labels.is_file():
        labels = write_synthetic_renders(renders, 96, size=size, seed=0)
    cfg = {**_params("learn"), "steps": steps, "epochs": None, "warmup_steps": 1, "checkpoint_every": 10 ** 6,
           "threads": threads}
    summary = train(cfg, labels, renders, work / f"learn_{threads}.pt", resume=False, progress=False)
    return {"seconds": summary["seconds"], "units": steps, "unit": "step"}


def one(args) -> None:
    import torch

    torch.set_num_threads(args.threads)
    work = Path(args.work)
    if args.one == "nerf_fit":
        out = time_nerf(work, args.nerf_steps)
    elif args.one == "render":
        out = time_render(work, args.render_chunks)
    else:
        out = time_learn(work, args.learn_steps, args.threads)
    print(json.dumps({"what": args.one, "threads": args.threads, **out}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--what", nargs="+", default=["nerf_fit", "learn", "render"])
    ap.add_argument("--nerf-steps", type=int, default=150)
    ap.add_argument("--learn-steps", type=int, default=20)
    ap.add_argument("--render-chunks", type=int, default=4)
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--work", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        return one(args)
    rows = []
    with tempfile.TemporaryDirectory(prefix="drwlc-threads-") as work:
        for what in args.what:
            for _ in range(args.repeats):
                for threads in (1, 2):
                    cmd = [sys.executable, __file__, "--one", what, "--threads", str(threads), "--work", work,
                           "--nerf-steps", str(args.nerf_steps), "--learn-steps", str(args.learn_steps),
                           "--render-chunks", str(args.render_chunks)]
                    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), "HOME": str(Path.home()),
                                               "OMP_NUM_THREADS": str(threads)})
                    if proc.returncode != 0:
                        sys.exit(proc.stderr[-2000:])
                    row = json.loads(proc.stdout.strip().splitlines()[-1])
                    print(json.dumps(row), flush=True)
                    rows.append(row)
    for what in args.what:
        per = {t: statistics.median(r["seconds"] / r["units"] for r in rows if r["what"] == what and r["threads"] == t)
               for t in (1, 2)}
        unit = next(r["unit"] for r in rows if r["what"] == what)
        print(f"{what}: {1000 * per[1]:.1f} ms a {unit} at 1 thread, {1000 * per[2]:.1f} at 2 "
              f"(x{per[1] / per[2]:.2f})")


if __name__ == "__main__":
    main()
