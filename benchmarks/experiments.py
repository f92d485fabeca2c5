"""What the table benchmarks share: queueing DVC experiments, waiting for them, reading them back.

`benchmarks/table1.py`, `benchmarks/table2.py` and `benchmarks/objects.py` each plan a grid of
experiments (a name and ``-S section.key=value`` overrides each), `run_plan` queues the ones not
yet run and runs the queue, and their `table` reads every finished experiment back from
``dvc exp show --json --all-commits`` (`experiments`), keeps those of the profile (`matches`),
the newest of each cell and seed (`newest`), and summarises seeds as mean and half-range
(`Spread`).

The ``dvc exp show --json`` layout (DVC 3.x, read on a real repository): a list with the
workspace and each baseline commit, each ``{"rev", "name", "data", "error", "experiments"}``;
a baseline's ``experiments`` is a list of ``{"name", "executor", "revs": [{"rev", "name",
"data", "error", ...}]}``, and ``data`` holds ``timestamp``, ``params`` ({"params.yaml":
{"data": {...}}}) and ``metrics`` ({<file>: {"data": {...}}}). ``executor`` is null for a
finished experiment run outside the queue, else its ``state`` is ``queued``, ``running``,
``success`` or ``failed``; a queued experiment shows no metrics, a failed one shows its
baseline's (so the state, not the metrics, says whether an experiment finished).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from drwlc.evaluation.paper import published

METRICS_FILES = {"evaluate": "reports/evaluate/metrics.json", "learn": "reports/learn/metrics.json",
                 "check": "reports/check/metrics.json", "nerf_fit": "reports/nerf_fit/metrics.json",
                 "label_boxes": "reports/label_boxes/metrics.json"}
FINISHED = (None, "success")   # executor states of an experiment whose metrics are its own
SEED_KEYS = ("learn.seed", "check.seed", "watch.seed")  # watch.seed draws the random strategy's views
POLL_SECONDS = 30
STATUS_TRIES = 5  # consecutive failures of `dvc queue status` before a run gives up waiting


def dvc(*args: str, capture: bool = False, tries: int = 1) -> str:
    """Run ``python -m dvc <args>`` (this interpreter's DVC); exit with its message if it fails
    `tries` times in a row (a read-only command can be retried: ``dvc queue status`` fails now
    and then while a worker writes the queue's state)."""
    for attempt in range(1, tries + 1):
        proc = subprocess.run([sys.executable, "-m", "dvc", *args], capture_output=capture, text=True,
                              env=_env_with_this_dvc())
        if proc.returncode == 0:
            return proc.stdout or ""
        if attempt < tries:
            time.sleep(POLL_SECONDS)
    sys.exit(f"dvc {' '.join(args)} failed: {(proc.stderr or '').strip()}")


def parse_override(text: str) -> tuple[tuple[str, ...], object]:
    """``"learn.epochs=180"`` -> (("learn", "epochs"), 180): the value read as YAML, as DVC's
    ``-S`` reads it (``null``, ``[paper,clean]``, numbers)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ValueError(f"override {text!r} is not section.key=value")
    return tuple(key.split(".")), yaml.safe_load(value)


def seed_overrides(seed: int) -> list[str]:
    """The overrides that make an experiment seed `seed`: the training seeds and watch's (the
    random strategy's draw; loop and helix ignore it). The evaluation sets keep their seeds so
    every run is scored on the same images."""
    return [f"{key}={seed}" for key in SEED_KEYS]


@dataclass
class Experiment:
    """One experiment of ``dvc exp show --json``: its params.yaml values and its metrics files."""

    name: str
    rev: str
    params: dict
    metrics: dict = field(default_factory=dict)   # {stage: data} for the files of METRICS_FILES
    timestamp: str = ""
    state: str | None = None                      # the queue's executor state (None: run outside it)
    error: str | None = None
    folder: str | None = None                     # a run outside DVC's experiments (`folder_experiment`)

    @property
    def finished(self) -> bool:
        return self.state in FINISHED and self.error is None and bool(self.metrics)

    def param(self, dotted: str):
        return lookup(self.params, dotted.split("."), numbers_only=False)

    def metric(self, stage: str, *path: str) -> float | None:
        return lookup(self.metrics.get(stage, {}), path)


def lookup(doc, path, numbers_only: bool = True):
    """doc[path[0]][path[1]]...; None where a key is missing (or, numbers_only, not a finite number)."""
    for key in path:
        if not isinstance(doc, dict) or key not in doc:
            return None
        doc = doc[key]
    if numbers_only:
        ok = isinstance(doc, (int, float)) and not isinstance(doc, bool) and math.isfinite(doc)
        return doc if ok else None
    return doc


def committed_json(rev: str, path: str) -> dict | None:
    """The JSON file `path` as the git commit `rev` holds it (None when it does not): an
    experiment's commit carries its `cache: false` outputs, so the metrics files that dvc.yaml
    no longer declares as `metrics` (only evaluate's headline is) are read from there."""
    proc = subprocess.run(["git", "show", f"{rev}:{path}"], capture_output=True, text=True)
    if proc.returncode != 0:
        return None
    try:
        doc = json.loads(proc.stdout)
    except json.JSONDecodeError:
        return None
    return doc if isinstance(doc, dict) else None


def experiments(doc, read_file=None) -> list[Experiment]:
    """Every experiment (not the workspace or a baseline commit) of ``dvc exp show --json``;
    a metrics file it does not show is read with ``read_file(rev, path)`` when given."""
    found = []
    for baseline in doc if isinstance(doc, list) else []:
        for group in baseline.get("experiments") or []:
            executor = group.get("executor") or {}
            for rev in group.get("revs") or []:
                data = rev.get("data") or {}
                params = ((data.get("params") or {}).get("params.yaml") or {}).get("data") or {}
                files = data.get("metrics") or {}
                metrics = {stage: (files.get(path) or {}).get("data") or {} for stage, path in METRICS_FILES.items()
                           if (files.get(path) or {}).get("data")}
                for stage, path in METRICS_FILES.items():
                    if stage not in metrics and read_file is not None and rev.get("rev"):
                        data_file = read_file(str(rev["rev"]), path)
                        if data_file:
                            metrics[stage] = data_file
                error = rev.get("error")
                found.append(Experiment(name=str(rev.get("name") or group.get("name") or ""), rev=str(rev.get("rev")),
                                        params=params, metrics=metrics, timestamp=str(data.get("timestamp") or ""),
                                        state=executor.get("state"),
                                        error=(error.get("msg") or "failed") if isinstance(error, dict) else error))
    return found


def folder_experiment(name: str, folder) -> Experiment:
    """A pipeline run outside the queue, read from a folder where `dvc repro` finished (a clone
    of the repository): its params.yaml and the metrics files of `METRICS_FILES`, named `name`,
    its commit the folder's HEAD (``rev``)."""
    folder = Path(folder)
    if not (folder / "params.yaml").is_file():
        sys.exit(f"{folder}: no params.yaml (--folder takes a folder where the pipeline ran)")
    metrics = {}
    for stage, path in METRICS_FILES.items():
        if (folder / path).is_file():
            metrics[stage] = json.loads((folder / path).read_text())
    if "evaluate" not in metrics:
        sys.exit(f"{folder / METRICS_FILES['evaluate']}: missing (the pipeline has not finished there)")
    head = subprocess.run(["git", "-C", str(folder), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    stamp = max((folder / p).stat().st_mtime for p in METRICS_FILES.values() if (folder / p).is_file())
    return Experiment(name=name, rev=head.stdout.strip() or "?",
                      params=yaml.safe_load((folder / "params.yaml").read_text()),
                      metrics=metrics, timestamp=time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(stamp)),
                      folder=str(folder))


def show(all_commits: bool = True) -> list[Experiment]:
    """The repository's experiments (of every commit, or of HEAD only)."""
    args = ["exp", "show", "--json"] + (["--all-commits"] if all_commits else [])
    return experiments(json.loads(dvc(*args, capture=True) or "[]"), read_file=committed_json)


def same(a, b) -> bool:
    """Param equality with numbers compared as numbers (180 == 180.0)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def matches(exp: Experiment, overrides: list[str]) -> bool:
    """Whether the experiment's params carry every one of `overrides` (so it ran that profile)."""
    for text in overrides:
        path, value = parse_override(text)
        if not same(lookup(exp.params, path, numbers_only=False), value):
            return False
    return True


def newest(exps: list[Experiment], key) -> dict:
    """{key(exp): the newest finished experiment with that key} (key returning None: left out)."""
    chosen: dict = {}
    for exp in exps:
        k = key(exp)
        if k is None or not exp.finished:
            continue
        if k not in chosen or exp.timestamp >= chosen[k].timestamp:
            chosen[k] = exp
    return chosen


def require_committed(*files: str) -> None:
    """Queued experiments start from the workspace's params.yaml and dvc.yaml: refuse to queue
    with uncommitted changes there, which every experiment would silently carry."""
    proc = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", *files])
    if proc.returncode != 0:
        sys.exit(f"{', '.join(files)} have uncommitted changes: commit or restore them first "
                 "(every queued experiment would carry them)")


def _env_with_this_dvc() -> dict:
    """The environment with this interpreter's scripts first on PATH: the queue's workers start
    ``dvc`` by name, so a benchmark run as ``.venv/bin/python`` without the venv activated
    would otherwise spawn workers that die at once (or run another DVC)."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def _wait_for_queue(jobs: int) -> None:
    """Poll ``dvc queue status`` until nothing is queued or running. While experiments wait
    with fewer than `jobs` workers, two polls in a row, ``dvc queue start -j jobs`` tops the
    workers up: DVC's workers have exited after one task each, leaving a grid to run on one
    core, then on none."""
    short = 0
    while True:
        status = dvc("queue", "status", capture=True, tries=STATUS_TRIES)
        if "Queued" not in status and "Running" not in status:
            return
        workers = re.search(r"Worker status: (\d+) active", status)
        short = short + 1 if "Queued" in status and workers and int(workers.group(1)) < jobs else 0
        if short == 2:
            print(f"experiments queued and {workers.group(1)} of {jobs} workers: starting more", file=sys.stderr)
            dvc("queue", "start", "-j", str(jobs))
            short = 0
        time.sleep(POLL_SECONDS)


def run_plan(plan: list[tuple[str, list[str]]], jobs: int) -> None:
    """Queue each (name, overrides) of `plan` that HEAD has not run yet, run the queue with
    `jobs` workers and wait for it. A finished experiment of that name is kept (re-running a
    command resumes the grid); a failed one is removed and queued again."""
    require_committed("params.yaml", "dvc.yaml")
    existing = {e.name: e for e in show(all_commits=False)}
    queued = waiting = 0
    for name, overrides in plan:
        old = existing.get(name)
        if old is not None and (old.finished or old.state in ("queued", "running")):
            print(f"{name}: {'already run' if old.finished else old.state}, not queued again", file=sys.stderr)
            waiting += old.state == "queued"
            continue
        if old is not None:
            dvc("exp", "remove", name)
        dvc("exp", "run", "--queue", "-n", name, *[a for s in overrides for a in ("-S", s)])
        queued += 1
    print(f"queued {queued} of {len(plan)} experiments, {waiting} waiting from before", file=sys.stderr)
    if not queued + waiting:
        return
    start = time.time()
    dvc("queue", "start", "-j", str(jobs))
    _wait_for_queue(jobs)
    print(f"queue finished in {(time.time() - start) / 60:.1f} min", file=sys.stderr)
    names = {name for name, _ in plan}
    failed = [e.name for e in show(all_commits=False) if e.name in names and not e.finished]
    if failed:
        print(f"failed: {', '.join(failed)} (see `dvc queue logs <name>`)", file=sys.stderr)


@dataclass(frozen=True)
class Spread:
    """Values of one quantity over seeds: their mean and half their range."""

    values: tuple[float, ...]

    @property
    def mean(self) -> float | None:
        return sum(self.values) / len(self.values) if self.values else None

    @property
    def half_range(self) -> float | None:
        return (max(self.values) - min(self.values)) / 2 if len(self.values) > 1 else None

    def text(self, digits: int = 3) -> str:
        """``0.803 ± 0.012`` over several seeds, ``0.803`` for one, ``-`` for none."""
        if not self.values:
            return "-"
        hr = self.half_range
        return f"{self.mean:.{digits}f}" + (f" ± {hr:.{digits}f}" if hr is not None else "")


def spread(values) -> Spread:
    return Spread(tuple(v for v in values if v is not None))


def beside(ours: Spread, theirs: float | None, digits: int = 3) -> str:
    """A cell: our seeds' `Spread`, the paper's number in parentheses (as `drwlc.evaluation.paper.beside`)."""
    return ours.text(digits) if theirs is None else f"{ours.text(digits)} {published(theirs)}"


def ranking(named: dict, higher_is_better: bool, digits: int = 3) -> str:
    """A ranking of {name: Spread} that claims an order only where it is larger than the spread.

    Names are sorted best first; between neighbours ``>`` says the gap of the means exceeds the
    sum of their half-ranges (the seed intervals do not overlap), ``~`` that it does not. With
    fewer than two seeds for any name no order is claimed at all.
    """
    items = [(n, s) for n, s in named.items() if s.mean is not None]
    if len(items) < 2:
        return "too few results to rank"
    if any(s.half_range is None for _, s in items):
        return "one seed: no spread, no ranking claimed (" + ", ".join(f"{n} {s.text(digits)}" for n, s in items) + ")"
    items.sort(key=lambda item: item[1].mean, reverse=higher_is_better)
    out = f"{items[0][0]} {items[0][1].text(digits)}"
    for (_, a), (name, b) in zip(items, items[1:]):
        separated = abs(a.mean - b.mean) > a.half_range + b.half_range
        out += f" {'>' if separated else '~'} {name} {b.text(digits)}"
    return out


def cli(doc: str, profiles: dict, default_profile: str, default_out: str, plan, table_text, argv=None,
        choices: dict | None = None, assets=None) -> None:
    """The table benchmarks' command line: ``run`` (queue the plan, run it, write the table) and
    ``table`` (write the table from the experiments already run).

    plan(profile, seeds, **choices) -> [(name, overrides)]; table_text(experiments, profile) -> markdown.
    choices: extra ``--<name>`` options of ``run`` as {name: (allowed values, help)}, all allowed by default.
    assets(folder): writes the files the table links to into `folder`, the table's own, before the table.
    """
    ap = argparse.ArgumentParser(description=doc.strip().splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=doc)
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="queue the profile's experiments, run them, write the table")
    t = sub.add_parser("table", help="write the table from the experiments already run")
    for p in (r, t):
        p.add_argument("--profile", choices=sorted(profiles), default=default_profile)
        p.add_argument("--out", default=default_out)
        p.add_argument("--folder", action="append", default=[], metavar="NAME=PATH",
                       help="also a pipeline run outside the queue, in the folder PATH (a clone where `dvc repro` "
                            "finished), as the experiment NAME")
    r.add_argument("--jobs", type=int, default=2, help="experiments at once (each stage runs one torch thread)")
    r.add_argument("--seeds", type=int, nargs="+", default=[0], help="run every cell at each of these seeds")
    for name, (allowed, help_text) in (choices or {}).items():
        r.add_argument(f"--{name}", nargs="+", choices=allowed, default=list(allowed), help=help_text)
    args = ap.parse_args(argv)
    if args.command == "run":
        picked = {name: getattr(args, name) for name in (choices or {})}
        run_plan(plan(args.profile, args.seeds, **picked), args.jobs)
    folders = []
    for item in args.folder:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            sys.exit(f"--folder {item!r}: expected NAME=PATH")
        folders.append(folder_experiment(name, path))
    text = table_text(show(all_commits=True) + folders, args.profile)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    if assets is not None:
        assets(Path(args.out).parent)
    Path(args.out).write_text(text)
    print(text)
