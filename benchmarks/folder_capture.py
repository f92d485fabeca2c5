"""Photos in, detector out: the default pipeline on a person-style capture, scored against the renderer.

    python benchmarks/folder_capture.py [--work DIR] [--frames 60] [--size 320x240] [--seed 0]
    python benchmarks/folder_capture.py --rotated FROM_WORK [--work DIR] [--scale 3.7]
    python benchmarks/folder_capture.py ... --until capture   # `dvc repro capture` only, no scoring
    python benchmarks/folder_capture.py --work DIR --compare OTHER  # DIR's rig frames against OTHER's

The first form copies the repository (its tracked files) into `--work`, renders a person-style
capture there (`drwlc.capture.demo.make_person_capture`: the racecar on a textured table in a
room, a hand-held camera, photos only; the renderer's poses and masks go to `<work>/truth`,
outside the repository, where no stage looks), sets `capture.source: photos` and runs `dvc
repro` with every other parameter at its default. `--rotated` takes such a finished run's
structure-from-motion folder (`data/sfm`: photos, masks, poses), moves its poses by a random
rotation and translation and scales them by `--scale`, and runs the pipeline on it as a folder
capture (`capture.source: folder`): the same capture in another world. Then it scores:

* registered photos (share), and the rotation error of the recovered camera poses against the
  renderer's after a similarity alignment (median, max; and the up axis' error);
* the masks cut from the geometry against the renderer's masks (IoU mean, median, min);
* nerf_fit's PSNR on the held-out capture frames (reports/nerf_fit/metrics.json);
* each model on `capture_heldout` and `capture_composite` (evaluate's metrics), after writing the
  racecar's mesh moved into the capture's frame by that alignment (data/test/models) and running
  evaluate again, so capture_heldout has ADD-0.1d (the pipeline itself has no model of a real object).

Writes `<work>/benchmark.json` and prints it. A run takes about as long as `make run`. The stages
import `drwlc` from the copy in `--work` (PYTHONPATH), not from this clone: an edit here while a
run goes on does not reach it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drwlc.capture.demo import make_person_capture  # noqa: E402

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


def similarity(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) with b ~ s R a + t, least squares over the point pairs (Umeyama's closed form)."""
    ma, mb = a.mean(0), b.mean(0)
    u, d, vt = np.linalg.svd((b - mb).T @ (a - ma) / len(a))
    sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    r = u @ sign @ vt
    s = float((d * np.diag(sign)).sum() / ((a - ma) ** 2).sum(1).mean())
    return s, r, mb - s * r @ ma


def rotation_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1.0) / 2.0, -1.0, 1.0))))


def truth_poses(truth: Path) -> dict:
    return {Path(f["file_path"]).name: np.array(f["transform_matrix"])
            for f in json.loads((truth / "truth.json").read_text())["frames"]}


def pose_scores(sfm_dir: Path, truth: Path) -> dict:
    """Registration, and the recovered poses (data/sfm, before the rig aims its cameras) against
    the renderer's after a similarity alignment of the camera centres."""
    doc = json.loads((sfm_dir / "transforms.json").read_text())
    true = truth_poses(truth)
    est = np.stack([np.array(f["transform_matrix"]) for f in doc["frames"]])
    gt = np.stack([true[Path(f["file_path"]).name] for f in doc["frames"]])
    s, r, t = similarity(gt[:, :3, 3], est[:, :3, 3])
    errors = [rotation_deg(r @ g[:3, :3], e[:3, :3]) for g, e in zip(gt, est)]
    miss = np.linalg.norm(s * gt[:, :3, 3] @ r.T + t - est[:, :3, 3], axis=1)
    return {"photos": len(true), "registered": len(est), "registered_share": len(est) / len(true),
            "rotation_error_median_deg": float(np.median(errors)), "rotation_error_max_deg": float(np.max(errors)),
            "position_error_median_share": float(np.median(miss) / np.median(np.linalg.norm(est[:, :3, 3], axis=1)))}


def rig_alignment(work: Path, truth: Path) -> tuple[dict, tuple]:
    """(s, R, t) taking the renderer's rig frame to the pipeline's (x_rig = s R x + t), from the
    camera centres of the rig's frames and its held-out ones (the capture's frames in order, the
    held-out ones at `heldout_frames`), and the error of the pipeline's up axis."""
    rig = json.loads((work / "data/rig/transforms.json").read_text())
    held = json.loads((work / "data/heldout/transforms.json").read_text())
    source = json.loads((Path(rig["source"]) if Path(rig["source"]).is_absolute() else work / rig["source"]
                         ).joinpath("transforms.json").read_text())["frames"]
    kept = [i for i in range(len(source)) if i not in set(rig["heldout_frames"])]
    pairs = list(zip(kept, rig["frames"])) + list(zip(held["capture_frames"], held["frames"]))
    true = truth_poses(truth)
    gt = np.stack([true[Path(source[i]["file_path"]).name][:3, 3] for i, _ in pairs])
    est = np.stack([np.array(f["transform_matrix"])[:3, 3] for _, f in pairs])
    s, r, t = similarity(gt, est)
    up = float(np.degrees(np.arccos(np.clip((r @ [0.0, 0.0, 1.0])[2], -1.0, 1.0))))
    return {"up_error_deg": up}, (s, r, t)


def mask_scores(sfm_dir: Path, truth: Path) -> dict:
    import cv2

    ious = []
    for path in sorted((sfm_dir / "masks").glob("*.png")):
        cut = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) >= 128
        true = cv2.imread(str(truth / "masks" / path.name), cv2.IMREAD_GRAYSCALE) > 127
        ious.append(float((cut & true).sum() / max((cut | true).sum(), 1)))
    return {"mask_iou_mean": float(np.mean(ious)), "mask_iou_median": float(np.median(ious)),
            "mask_iou_min": float(np.min(ious)), "masks": len(ious)}


def write_aligned_model(work: Path, object_urdf: str, alignment: tuple) -> None:
    """The object's mesh in the capture's rig frame (data/test/models, BOP millimetres)."""
    from drwlc.formats.bop import write_bop_model
    from drwlc.formats.ply import ObjectMesh
    from drwlc.sim.mesh import object_mesh

    s, r, t = alignment
    mesh = object_mesh(object_urdf)
    write_bop_model(work / "data/test/models", ObjectMesh(s * mesh.vertices @ r.T + t, mesh.faces))


def run(args, cwd: Path, env: dict) -> dict:
    """`dvc repro` in `cwd`, streaming its output; returns each stage's wall seconds."""
    seconds, stage, start = {}, None, time.perf_counter()
    proc = subprocess.Popen(args, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for line in proc.stdout:
        sys.stdout.write(line)
        if line.startswith("Running stage '"):
            now = time.perf_counter()
            if stage is not None:
                seconds[stage] = now - start
            stage, start = line.split("'")[1], now
    if proc.wait() != 0:
        raise SystemExit(f"{' '.join(args)} failed in {cwd}")
    if stage is not None:
        seconds[stage] = time.perf_counter() - start
    return seconds


def axis_angle_deg(r: np.ndarray) -> float:
    """The angle of rotation `r`, degrees, accurate near zero too (atan2 of the skew part and the
    trace, where arccos of the trace alone turns a 1e-10 rounding into 1e-3 degrees)."""
    skew = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return float(np.degrees(np.arctan2(np.linalg.norm(skew), np.trace(r) - 1.0)))


def compare(work: Path, other: Path) -> dict:
    """`work`'s rig and held-out frames (data/rig, data/heldout) against `other`'s: the images
    byte for byte, and the poses: one rotation G about the origin (`work`'s = G `other`'s; its
    up-axis part) and what is left after it. Everything after the capture stage reads only these."""
    import hashlib

    out = {}
    for sub in ("rig", "heldout"):
        docs = [json.loads((w / "data" / sub / "transforms.json").read_text()) for w in (other, work)]
        names = [[f["file_path"] for f in d["frames"]] for d in docs]
        if names[0] != names[1]:
            out[sub] = {"frames": "differ", "only_here": sorted(set(names[1]) - set(names[0]))}
            continue
        files = sorted(p.relative_to(other / "data" / sub) for p in (other / "data" / sub).rglob("*")
                       if p.is_file() and p.name != "transforms.json")
        same = sum((other / "data" / sub / f).is_file() and (work / "data" / sub / f).is_file() and
                   hashlib.sha256((other / "data" / sub / f).read_bytes()).digest() ==
                   hashlib.sha256((work / "data" / sub / f).read_bytes()).digest() for f in files)
        a, b = (np.stack([np.array(f["transform_matrix"]) for f in d["frames"]]) for d in docs)
        u, _, vt = np.linalg.svd(sum(y[:3, :3] @ x[:3, :3].T for x, y in zip(a, b)))
        g = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
        angles = [[f[k] for f in d["frames"]] for k in ("theta", "phi") for d in docs]
        out[sub] = {"frames": len(a), "files": len(files), "files_identical": int(same),
                    "transforms_identical": docs[0] == docs[1],
                    "keys_differing": sorted(k for k in set(docs[0]) | set(docs[1])
                                             if k != "frames" and docs[0].get(k) != docs[1].get(k)),
                    "rotation_deg_max": max(axis_angle_deg(y[:3, :3] @ x[:3, :3].T) for x, y in zip(a, b)),
                    "centre_shift_max": float(np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1).max()),
                    "G_deg": axis_angle_deg(g), "G_up_tilt_deg": float(np.degrees(np.arccos(np.clip(g[2, 2], -1, 1)))),
                    "after_G_rotation_deg_max": max(axis_angle_deg(g @ x[:3, :3] @ y[:3, :3].T) for x, y in zip(a, b)),
                    "after_G_centre_max": float(np.linalg.norm(a[:, :3, 3] @ g.T - b[:, :3, 3], axis=1).max()),
                    "theta_change_deg_max": float(np.abs((np.subtract(angles[1], angles[0]) + 180) % 360 - 180).max()),
                    "phi_change_deg_max": float(np.abs(np.subtract(angles[3], angles[2])).max())}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/drwlc-folder-capture"))
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="320x240", help="the photos' width x height, px")
    ap.add_argument("--seed", type=int, default=0, help="the capture's seed (room, textures, cameras)")
    ap.add_argument("--rotated", type=Path, help="a finished run's work folder: its data/sfm moved and scaled")
    ap.add_argument("--scale", type=float, default=3.7, help="--rotated: the poses scaled by this")
    ap.add_argument("--params", default="", help="extra params as section.key=value,... (e.g. learn.seed=1)")
    ap.add_argument("--score-only", action="store_true", help="score a finished run in --work again")
    ap.add_argument("--until", metavar="STAGE", help="`dvc repro STAGE` (and what it needs) only, not scored")
    ap.add_argument("--compare", type=Path, metavar="OTHER", help="print --work's rig frames against OTHER's")
    args = ap.parse_args(argv)
    if args.compare is not None:
        return print(json.dumps(compare(args.work, args.compare), indent=1))
    started = time.perf_counter()
    if args.score_only:
        seconds = json.loads((args.work / "benchmark.json").read_text())["seconds"] if (
            args.work / "benchmark.json").is_file() else {}
        return score(args, yaml.safe_load((args.work / "params.yaml").read_text()), seconds, started)
    if args.work.exists():
        sys.exit(f"{args.work}: exists; remove it or give another --work")
    args.work.mkdir(parents=True)
    copy_repo(args.work)
    params = yaml.safe_load((args.work / "params.yaml").read_text())
    capture_in = args.work / "data" / "capture_in"
    if args.rotated is None:
        truth = args.work / "truth"
        width, height = (int(v) for v in args.size.split("x"))
        make_person_capture(capture_in, truth, count=args.frames, width=width, height=height, seed=args.seed)
        params["capture"].update({"source": "photos", "folder": "data/capture_in"})
    else:
        truth = args.rotated / "truth"
        shutil.copytree(args.rotated / "data" / "sfm", capture_in, ignore=shutil.ignore_patterns("points.ply"),
                        dirs_exist_ok=True)
        doc = json.loads((capture_in / "transforms.json").read_text())
        rng = np.random.default_rng(41)
        q = rng.normal(size=4)
        w, x, y, z = q / np.linalg.norm(q)
        rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        shift = rng.normal(size=3) * 10.0
        for frame in doc["frames"]:
            m = np.array(frame["transform_matrix"])
            m[:3, :3] = rot @ m[:3, :3]
            m[:3, 3] = args.scale * rot @ m[:3, 3] + shift
            frame["transform_matrix"] = m.tolist()
        (capture_in / "transforms.json").write_text(json.dumps(doc, indent=1))
        params["capture"].update({"source": "folder", "folder": "data/capture_in"})
    for item in filter(None, args.params.split(",")):
        key, value = item.split("=")
        *path, name = key.split(".")
        section = params
        for part in path:
            section = section.setdefault(part, {})
        section[name] = yaml.safe_load(value)
    (args.work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    seconds = run([sys.executable, "-m", "dvc", "repro", *([args.until] if args.until else [])], args.work,
                  stage_env(args.work))
    if args.until is None:
        score(args, params, seconds, started)


def stage_env(work: Path) -> dict:
    """The environment the stages run in: this interpreter's venv first on PATH, and the work copy's
    `drwlc` before the editable install's (which points at this clone)."""
    return dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
                PYTHONPATH=os.pathsep.join([str(work.resolve()), *filter(None, [os.environ.get("PYTHONPATH")])]))


def score(args, params: dict, seconds: dict, started: float) -> None:
    """Score the finished run in `args.work` (module docstring) into benchmark.json."""
    env = stage_env(args.work)
    truth = args.work / "truth" if args.rotated is None else args.rotated / "truth"
    sfm_dir = args.work / "data" / ("sfm" if args.rotated is None else "capture_in")
    up, alignment = rig_alignment(args.work, truth)
    result = {"variant": "photos" if args.rotated is None else f"rotated and scaled x{args.scale} (folder)",
              "command": " ".join(sys.argv), **up, **mask_scores(sfm_dir, truth)}
    if args.rotated is None:
        result.update(pose_scores(sfm_dir, truth))
    else:
        result["note"] = f"photos, masks and registration are {args.rotated}'s (structure from motion not run again)"
    nerf = json.loads((args.work / "reports/nerf_fit/metrics.json").read_text())
    result["nerf_heldout"] = {k: nerf["tree"][k] for k in ("psnr", "ssim", "mask_iou")}
    write_aligned_model(args.work, params["capture"]["object"], alignment)
    stage_cmd = yaml.safe_load((args.work / "dvc.yaml").read_text())["stages"]["evaluate"]["cmd"].split()
    start = time.perf_counter()
    subprocess.run([sys.executable, *stage_cmd[1:]], cwd=args.work, env=env, check=True)
    seconds["evaluate (with the aligned model)"] = time.perf_counter() - start
    metrics = json.loads((args.work / "reports/evaluate/metrics.json").read_text())
    result["evaluate"] = {f"{model}/{name}": {k: m.get(k) for k in KEYS} for model, sets in metrics.items()
                          for name, m in sets.items()}
    result["seconds"] = {**seconds, "total": seconds.get("total", 0.0) + time.perf_counter() - started}
    (args.work / "benchmark.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
