"""The default pipeline on a capture folder made the way a person's looks (`drwlc.capture.demo`).

    python benchmarks/folder_capture.py [--work /tmp/folder_bench] [--frames 60] [--simulated]

Copies the repository (its tracked files) into `--work`, writes a demo capture of the racecar
there (60 RGBA frames, 160 x 120, OPENCV camera, rough hemisphere, roll, textured backdrop),
points `capture.source: folder` at it, and runs `dvc repro` with every other param at its
default. `--simulated` also declares the simulator's racecar the captured object
(`testsets.simulated: true`): the simulated sets are rendered too, and the object's model gives
the 6-DoF metrics (ADD) on `capture_heldout`. Prints the numbers docs/your-object.md quotes:
nerf_fit's held-out PSNR on the real held-out frames, and each model on `capture_heldout` and
`capture_composite`. A whole default run: about as long as `make run`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drwlc.capture.demo import make_demo_capture  # noqa: E402

KEYS = ("map", "ap50", "theta_median_deg", "phi_median_deg", "rot_err_median_deg", "add_recall")


def copy_repo(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    for f in files.splitlines():
        if f == "dvc.lock" or not (ROOT / f).is_file():
            continue
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst / f)
    for args in (["init", "-q"], ["add", "-A"], ["-c", "user.name=b", "-c", "user.email=b@b", "commit", "-qm", "b"]):
        subprocess.run(["git", *args], cwd=dst, check=True, capture_output=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/drwlc-folder-capture"))
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--simulated", action="store_true", help="testsets.simulated: true (the racecar is the object)")
    args = ap.parse_args(argv)
    if args.work.exists():
        sys.exit(f"{args.work}: exists; remove it or give another --work")
    args.work.mkdir(parents=True)
    copy_repo(args.work)
    make_demo_capture(args.work / "data" / "capture_in", count=args.frames)
    params = yaml.safe_load((args.work / "params.yaml").read_text())
    params["capture"].update({"source": "folder", "folder": "data/capture_in"})
    params["testsets"]["simulated"] = bool(args.simulated)
    (args.work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    subprocess.run([sys.executable, "-m", "dvc", "repro"], cwd=args.work, env=env, check=True)
    nerf = json.loads((args.work / "reports/nerf_fit/metrics.json").read_text())
    print(f"nerf_fit: {nerf['heldout_views']} held-out capture frames, tree PSNR {nerf['tree']['psnr']:.2f} dB, "
          f"SSIM {nerf['tree']['ssim']:.3f}, mask IoU {nerf['tree']['mask_iou']:.3f}")
    metrics = json.loads((args.work / "reports/evaluate/metrics.json").read_text())
    for model, sets in metrics.items():
        for name, m in sets.items():
            shown = ", ".join(f"{k} {m[k]:.3f}" for k in KEYS if m.get(k) is not None)
            print(f"{model}/{name}: {shown}")


if __name__ == "__main__":
    main()
