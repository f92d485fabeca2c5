"""A variant of the Checking stage, scored as evaluate scores the check model, on the pipeline's data.

    python benchmarks/check_variants.py run NAME [-S check.key=value ...] [--refined]
    python benchmarks/check_variants.py table [--out reports/check_variants.md]

`run` writes params.yaml with the overrides into .cache/check_variants/NAME/, runs the check
stage's command from dvc.yaml on the pipeline's own inputs (data/learn, data/nerf, data/watch,
data/backgrounds: run `dvc repro learn backgrounds` first) into that folder, then the evaluate
stage's command for that check model alone (without the refinement unless `--refined`), and
writes summary.json there. The same seeds as the pipeline: a run without overrides reproduces
the pipeline's check metrics exactly. `table` gathers every summary into one markdown table (the
the rows of docs/experiments.md on what moved the Checking numbers). A variant takes a check run and an evaluate
run, about 7-10 minutes on the two cores, two at a time if they share them.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _experiments import parse_override  # noqa: E402

from drwlc.cli_support import load_config  # noqa: E402
from drwlc.check.config import CheckConfig  # noqa: E402

VARIANTS = ROOT / ".cache" / "check_variants"
COLUMNS = [("clean", "map"), ("clean", "theta_mean_deg"), ("clean", "theta_median_deg"), ("clean", "phi_mean_deg"),
           ("clean", "phi_median_deg"), ("paper", "map"), ("paper", "theta_mean_deg"), ("paper", "phi_mean_deg"),
           ("scenes", "ap50"), ("scenes", "theta_median_deg"), ("shadows", "ap50")]


def stage_command(stage: str, replace: dict[str, str], params: Path) -> list[str]:
    """dvc.yaml's command of `stage` with the options in `replace` given other values and `--params`."""
    cmd = shlex.split(yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"][stage]["cmd"])
    for option, value in replace.items():
        cmd[cmd.index(option) + 1] = value
    return [sys.executable if cmd[0] == "python" else cmd[0], *cmd[1:], "--params", str(params), "--no-progress"]


def variant_params(overrides: list[str], refined: bool) -> dict:
    """params.yaml with the `-S` overrides (check and evaluate keys only), checked as check reads them."""
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["evaluate"]["refine_model"] = "check" if refined else None
    for text in overrides:
        path, value = parse_override(text)
        if path[0] not in ("check", "evaluate"):
            raise SystemExit(f"-S {text}: only check.* and evaluate.* keys vary here")
        section = params
        for key in path[:-1]:
            section = section[key]
        section[path[-1]] = value
    return params


def run(name: str, overrides: list[str], refined: bool) -> dict:
    out = VARIANTS / name
    out.mkdir(parents=True, exist_ok=True)
    params_path = out / "params.yaml"
    params_path.write_text(yaml.safe_dump(variant_params(overrides, refined), sort_keys=False))
    load_config(str(params_path), "check", CheckConfig)  # a bad override: one line, before any work
    started = time.time()
    model = out / "check" / "model.pt"
    if not model.exists():
        subprocess.run(stage_command("check", {"--out": str(out / "check"), "--resume-dir": str(out / "resume"),
                                               "--reports": str(out / "check_reports")}, params_path),
                       cwd=ROOT, check=True)
    checked = time.time()
    subprocess.run(stage_command("evaluate", {"--models": f"check={model}", "--reports": str(out / "reports")},
                                 params_path), cwd=ROOT, check=True)
    metrics = json.loads((out / "reports" / "evaluate" / "metrics.json").read_text())
    summary = {"name": name, "overrides": overrides, "check_seconds": round(checked - started),
               "sets": metrics["check"]}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def table(summaries: list[dict]) -> str:
    head = "| variant | overrides | " + " | ".join(f"{s} {m.replace('_deg', '')}" for s, m in COLUMNS) + " |"
    rows = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for s in summaries:
        cells = [s["sets"].get(a, {}).get(b) for a, b in COLUMNS]
        rows.append(f"| {s['name']} | {' '.join(s['overrides']) or '(defaults)'} | "
                    + " | ".join("-" if v is None else f"{v:.3f}" if v < 1.5 else f"{v:.2f}" for v in cells) + " |")
    return "\n".join(rows) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("name")
    r.add_argument("-S", dest="overrides", action="append", default=[], metavar="check.key=value")
    r.add_argument("--refined", action="store_true", help="also score check + refinement")
    t = sub.add_parser("table")
    t.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.command == "run":
        print(json.dumps(run(args.name, args.overrides, args.refined)["sets"].get("clean", {})))
        return 0
    found = sorted(VARIANTS.glob("*/summary.json"), key=lambda p: p.stat().st_mtime)
    text = table([json.loads(p.read_text()) for p in found])
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
