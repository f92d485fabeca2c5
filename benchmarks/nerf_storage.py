"""NerfTree file size and held-out quality: the file as given against the compact format.

    python benchmarks/nerf_storage.py [--nerf data/nerf] [--heldout data/heldout]
                                      [--out reports/nerf_fit/storage_benchmark.json]

Loads the tree file in `--nerf` (any version), writes it again in the current format to a
temporary file, and evaluates on the held-out views (drwlc.nerf.report.evaluate): the SH
coefficients as the file holds them (float16 in a version-1 file) on the torch path, and the
tree loaded back from the compact file on the torch path and on the compiled path. The
compact format keeps each fine-lattice vertex once (bricks share faces) and SH as uint8 codes
with a per-channel scale; its cost in dB is the difference of the held-out PSNRs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drwlc.io import write_json  # noqa: E402
from drwlc.nerf import march  # noqa: E402
from drwlc.nerf.artifact import TREE_FILE, WHITE, read_meta  # noqa: E402
from drwlc.nerf.render import Renderer, SamplingConfig  # noqa: E402
from drwlc.nerf.report import evaluate, load_heldout  # noqa: E402
from drwlc.nerf.tree import NerfTree  # noqa: E402


def heldout_psnr(tree: NerfTree, sampling: SamplingConfig, held, compiled: bool) -> float:
    r = Renderer(tree, tree.occupancy, sampling, background=WHITE)
    if not compiled:
        os.environ[march.DISABLE_ENV] = "1"
    try:
        return float(evaluate(r, held)["psnr"])
    finally:
        os.environ.pop(march.DISABLE_ENV, None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nerf", default="data/nerf")
    ap.add_argument("--heldout", default="data/heldout")
    ap.add_argument("--out", default="reports/nerf_fit/storage_benchmark.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    src = Path(args.nerf) / TREE_FILE
    doc = torch.load(src, map_location="cpu", weights_only=True)
    tree, extra = NerfTree.load(src)
    sampling = SamplingConfig(**(extra.get("sampling") or read_meta(args.nerf)["sampling"]))
    held = load_heldout(args.heldout)
    as_given = NerfTree.load(src)[0]
    if doc.get("version", 1) == 1:  # the file's own float16 SH, not the uint8 codes
        as_given._sh_pool = doc["sh_pool"].float().contiguous()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / TREE_FILE
        tree.save(path, extra)
        size = path.stat().st_size
        compact = NerfTree.load(path)[0]
    result = {"source": str(src), "source_version": int(doc.get("version", 1)),
              "source_mb": round(src.stat().st_size / 1e6, 2), "compact_mb": round(size / 1e6, 2),
              "heldout_views": held.count,
              "psnr_source_torch": round(heldout_psnr(as_given, sampling, held, False), 4),
              "psnr_compact_torch": round(heldout_psnr(compact, sampling, held, False), 4),
              "psnr_compact_compiled": round(heldout_psnr(compact, sampling, held, True), 4)}
    result["compact_minus_source_db"] = round(result["psnr_compact_torch"] - result["psnr_source_torch"], 4)
    result["compiled_minus_source_db"] = round(result["psnr_compact_compiled"] - result["psnr_source_torch"], 4)
    write_json(args.out, result)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
