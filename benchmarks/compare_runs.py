"""Did a change move a weight? Two runs compared: their models' tensors and data, and evaluate's numbers.

    python benchmarks/compare_runs.py OLD_REPO NEW_REPO [--ignore-metric top3_recall_15deg ...]

OLD_REPO and NEW_REPO are checkouts after a `make run` each (on the same kind of machine: another
CPU gives other bytes from the rig on). For every data/<stage>/*.pt the tensors are hashed, the
config a checkpoint echoes left out (a refactor may rename or drop a setting without moving a
weight); every other data/ folder is hashed file by file (a folder of one run only, a stage the
change added or removed, is listed, not compared); reports/evaluate/metrics.json is compared
value by value without its times, and the tables evaluate writes byte for byte. Prints a line a
thing, `same` or `DIFFERS`, and exits 1 when anything differs (2 on a missing input).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

ECHOES = ("config", "model_config", "fingerprint", "meta", "cfg")  # a checkpoint's copy of its settings
TIME_WORDS = ("ms", "seconds", "time", "per_s", "minutes")
TABLES = ("pose_errors.csv", "pr_curve.csv", "theta_error_hist.csv", "phi_error_hist.csv")


def tensors(obj, prefix: str = ""):
    """(name, tensor) of every tensor in a loaded checkpoint, its settings' echo left out."""
    import torch

    if isinstance(obj, torch.Tensor):
        yield prefix, obj
    elif isinstance(obj, dict):
        for key in sorted(obj, key=str):
            if key not in ECHOES:
                yield from tensors(obj[key], f"{prefix}/{key}")
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            yield from tensors(value, f"{prefix}/{i}")


def weights_hash(path: Path) -> str:
    import torch

    h = hashlib.sha256()
    for name, t in tensors(torch.load(path, map_location="cpu", weights_only=False)):
        h.update(name.encode())
        h.update(t.detach().contiguous().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


def folder_hash(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def fingerprint(repo: Path) -> dict[str, str]:
    """{data/...: hash}: the .pt files' tensors, the other data folders' files."""
    out = {}
    for folder in sorted(p for p in (repo / "data").iterdir() if p.is_dir()):
        models = sorted(folder.glob("*.pt"))
        for pt in models:
            out[str(pt.relative_to(repo))] = weights_hash(pt)
        if not models:
            out[str(folder.relative_to(repo))] = folder_hash(folder)
    return out


def quality(metrics, ignore: tuple = ()) -> dict:
    """{path: value} of every number of evaluate's metrics but the times and `ignore`d keys."""
    out = {}

    def walk(node, path):
        if isinstance(node, dict):
            for key, value in node.items():
                if not any(w in key for w in TIME_WORDS) and key not in ignore:
                    walk(value, f"{path}/{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{path}[{i}]")
        else:
            out[path] = node

    walk(metrics, "")
    return out


def compare(old: Path, new: Path, ignore: tuple = ()) -> list[str]:
    """The lines of the report; a line that differs starts with DIFFERS."""
    lines = []
    a, b = fingerprint(old), fingerprint(new)
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:  # a stage the change added or removed
            lines.append(f"only in {'new' if key in b else 'old'} {key}")
        else:
            lines.append(f"{'same   ' if a[key] == b[key] else 'DIFFERS'} {key} {a[key]} {b[key]}")
    metrics = "reports/evaluate/metrics.json"
    qa, qb = (quality(json.loads((repo / metrics).read_text()), ignore) for repo in (old, new))
    differ = sorted(k for k in set(qa) | set(qb) if qa.get(k) != qb.get(k))
    lines.append(f"{'DIFFERS' if differ else 'same   '} {metrics}: {len(qa)} and {len(qb)} values, "
                 f"{len(differ)} differ{': ' + ', '.join(differ[:5]) if differ else ''}")
    for name in TABLES:
        pa, pb = old / "reports/evaluate" / name, new / "reports/evaluate" / name
        same = pa.is_file() and pb.is_file() and pa.read_bytes() == pb.read_bytes()
        lines.append(f"{'same   ' if same else 'DIFFERS'} reports/evaluate/{name}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("old", type=Path, help="the checkout before the change, after its make run")
    ap.add_argument("new", type=Path, help="the checkout after the change, after its make run")
    ap.add_argument("--ignore-metric", nargs="*", default=[], metavar="KEY",
                    help="metric keys the change removed on purpose")
    args = ap.parse_args(argv)
    for repo in (args.old, args.new):
        if not (repo / "reports/evaluate/metrics.json").is_file() or not (repo / "data").is_dir():
            print(f"{repo}: no data/ or reports/evaluate/metrics.json (run `make run` there)", file=sys.stderr)
            return 2
    lines = compare(args.old, args.new, tuple(args.ignore_metric))
    print("\n".join(lines))
    return 1 if any(line.startswith("DIFFERS") for line in lines) else 0


if __name__ == "__main__":
    sys.exit(main())
