"""The paper's Table 1: the three watching strategies x the four step configurations, as DVC experiments.

    python benchmarks/table1.py run [--profile reduced|default] [--jobs 2]   # queue the 12 experiments, run them
    python benchmarks/table1.py table [--out reports/table1.md]             # build the table from `dvc exp show`

`run` queues one experiment a (strategy, theta_step, phi_step) with
``dvc exp run --queue -S watch.strategy=... -S watch.theta_step=... -S watch.phi_step=...``
(plus the profile's overrides), starts the queue with ``dvc queue start`` and waits for it.
The NeRF and the test sets come from the run cache, so only watch .. evaluate run per
experiment. `table` reads ``dvc exp show --json`` and writes the table with each strategy's
global average over the four configurations, as the paper does, next to the paper's numbers
where they are known.

The reduced profile (1000 learn steps instead of 1500, one Checking step, the paper and
clean sets only) costs about 6 minutes an experiment on one core (learn about 260 s,
watch + label_boxes + evaluate 60-120 s by the view count); with ``--jobs 2`` the two
cores run two experiments at once, so the twelve take about 40-45 minutes (measured:
see reports/table1.md). A fixed step count is not a fixed number of epochs: the larger
view sets get fewer passes over each view, and at 1000 steps DETR-DR's matching had not
yet locked in on some of them (class loss still high, AP50 near 0). The default
profile (1500 learn steps, the full check) is the one to compare strategies with, on a
bigger machine.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

STRATEGIES = ("loop", "helix", "random")
STEPS = ((10, 30), (5, 30), (10, 15), (5, 15))  # 144, 288, 252 and 504 views
PROFILES = {
    "default": [],
    "reduced": ["learn.steps=1000", "check.steps=1", "check.R=64", "check.log_every=1", "evaluate.sets=[paper,clean]",
                "evaluate.paper_count=200", "label_boxes.audit=false"],
}
METRICS_FILE = "reports/evaluate/metrics.json"
# The paper's Table 1 values were not available offline; None cells print as "n/a".
PAPER_TABLE1: dict = {}
COLUMNS = (("learn", "paper", "map"), ("learn", "paper", "theta_mean_deg"), ("learn", "paper", "phi_mean_deg"),
           ("learn", "clean", "map"), ("learn", "clean", "ap50"), ("learn", "clean", "theta_mean_deg"),
           ("learn", "clean", "phi_mean_deg"))


def dvc(*args: str, capture: bool = False) -> str:
    proc = subprocess.run([sys.executable, "-m", "dvc", *args], capture_output=capture, text=True)
    if proc.returncode != 0:
        sys.exit(f"dvc {' '.join(args)} failed: {(proc.stderr or '').strip()}")
    return proc.stdout or ""


def run(profile: str, jobs: int, strategies=STRATEGIES) -> None:
    for strategy in strategies:
        for theta_step, phi_step in STEPS:
            sets = [f"watch.strategy={strategy}", f"watch.theta_step={theta_step}", f"watch.phi_step={phi_step}",
                    *PROFILES[profile]]
            name = f"t1-{strategy}-{theta_step}-{phi_step}"
            dvc("exp", "run", "--queue", "-n", name, *[a for s in sets for a in ("-S", s)])
    start = time.time()
    dvc("queue", "start", "-j", str(jobs))
    while True:
        status = dvc("queue", "status", capture=True)
        if not any(word in status for word in ("Queued", "Running")):
            break
        time.sleep(30)
    print(f"table1: queue finished in {(time.time() - start) / 60:.1f} min", file=sys.stderr)


def experiment_rows(doc) -> list[dict]:
    """(name, params, metrics) of every experiment in `dvc exp show --json` output."""
    rows = []

    def visit(node):
        if isinstance(node, dict):
            data = node.get("data")
            if isinstance(data, dict) and "params" in data and node.get("name"):
                params = (data.get("params") or {}).get("params.yaml", {}).get("data", {})
                metrics = (data.get("metrics") or {}).get(METRICS_FILE, {}).get("data", {})
                rows.append({"name": node["name"], "params": params, "metrics": metrics,
                             "timestamp": str(data.get("timestamp") or "")})
            for value in node.values():
                visit(value)
        elif isinstance(node, list):
            for value in node:
                visit(value)

    visit(doc)
    return rows


def lookup(metrics: dict, path: tuple) -> float | None:
    for key in path:
        if not isinstance(metrics, dict) or key not in metrics:
            return None
        metrics = metrics[key]
    return metrics if isinstance(metrics, (int, float)) else None


def table(rows: list[dict]) -> str:
    chosen: dict[tuple, dict] = {}
    # Only this script's experiments; one still running shows its baseline's metrics: skip it.
    # Of repeated runs of one cell (e.g. across commits) the newest counts.
    baselines = [r["metrics"] for r in rows if not str(r["name"]).startswith("t1-")]
    for r in rows:
        if not str(r["name"]).startswith("t1-") or r["metrics"] in baselines:
            continue
        w = r["params"].get("watch", {})
        key = (w.get("strategy"), w.get("theta_step"), w.get("phi_step"))
        if key[0] in STRATEGIES and (key[1], key[2]) in STEPS and r["metrics"]:
            if key not in chosen or r.get("timestamp", "") >= chosen[key].get("timestamp", ""):
                chosen[key] = r
    best = {key: r["metrics"] for key, r in chosen.items()}
    steps_used = sorted({r["params"].get("learn", {}).get("steps") for r in chosen.values()} - {None})
    head = " | ".join(f"{m} {s} {k}" for m, s, k in COLUMNS)
    lines = ["# Table 1: watching strategies", "",
             "Each row: watch with the strategy and steps, label_boxes, learn (and check), evaluate.",
             "`paper` is the paper's protocol (NerfTree renders boxed by label_boxes); `clean` has exact",
             "ground truth. The paper's own Table 1 values were not available offline (n/a).",
             f"learn.steps in these runs: {steps_used} (see PROFILES in benchmarks/table1.py).", "",
             f"| strategy | steps (theta, phi) | views | {head} |", "|---|---|---|" + "---|" * len(COLUMNS)]
    counts = {(10, 30): 144, (5, 30): 288, (10, 15): 252, (5, 15): 504}
    fmt = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
    for strategy in STRATEGIES:
        values = []
        for steps in STEPS:
            m = best.get((strategy, *steps))
            cells = [lookup(m, c) if m else None for c in COLUMNS]
            values.append(cells)
            lines.append(f"| {strategy} | {steps} | {counts[steps]} | " + " | ".join(fmt(v) for v in cells) + " |")
        avg = []
        for j in range(len(COLUMNS)):
            col = [v[j] for v in values if v[j] is not None]
            avg.append(sum(col) / len(col) if col else None)
        lines.append(f"| **{strategy} average** | | | " + " | ".join(fmt(v) for v in avg) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("--profile", choices=sorted(PROFILES), default="reduced")
    r.add_argument("--jobs", type=int, default=2, help="experiments at once (each stage runs one torch thread)")
    r.add_argument("--strategies", nargs="+", choices=STRATEGIES, default=list(STRATEGIES),
                   help="a part of the grid (the rest of the table stays n/a until run)")
    t = sub.add_parser("table")
    t.add_argument("--out", default="reports/table1.md")
    args = ap.parse_args(argv)
    if args.command == "run":
        run(args.profile, args.jobs, args.strategies)
        args.out = "reports/table1.md"
    rows = experiment_rows(json.loads(dvc("exp", "show", "--json", "--all-commits", capture=True) or "[]"))
    text = table(rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
