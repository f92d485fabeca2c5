"""dvc.yaml written from the stage registry (`drwlc dvc-yaml`; `--check` in the suite).

For each registered stage (`drwlc.pipeline.stages`): its cmd, its code deps (the modules its
script can import, `drwlc.pipeline.code_deps`) and data deps, its params leaf by leaf (every
setting of the sections it names that params.yaml holds), its outs, metrics and plots; then the
plots of evaluate's tables, a column a model and set of the configured sets.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from drwlc.core.errors import InputError
from drwlc.pipeline.code_deps import code_deps
from drwlc.pipeline.stages import STAGES, Stage

HEADER = """\
# Written by `drwlc dvc-yaml` from the stage registry (drwlc/pipeline/stages.py): edit the registry,
# then run it; `drwlc dvc-yaml --check` (in the suite) fails when this file is not what it writes.
# Code deps are the modules each stage script can import; params are listed leaf by leaf, never as
# whole sections: DVC 3.67 restores stale outputs from its run cache when a dict-valued param
# changes (treeverse/dvc#10296). Only evaluate's headline is declared as `metrics`, so `dvc metrics
# show` stays a table a terminal can hold; every stage's full metrics.json is a `cache: false` out.
"""
# Models scored on every set, and those scored on the refined subsets (no `paper` set: the paper's
# protocol is its NeRF renders, which refinement would only render back).
SCORED_MODELS, POSE_MODELS = ("learn", "check"), ("crop", "refined")
NOT_PLOTTED = ("capture_heldout", "capture_composite")  # present only for a real capture


def param_leaves(params: dict, names: tuple[str, ...]) -> list[str]:
    """Every dotted setting params.yaml holds under each of `names` (a section, a subsection or a leaf)."""
    out = []
    for name in names:
        node = params
        for part in name.split("."):
            if not isinstance(node, dict) or part not in node:
                raise InputError(f"params.yaml: {name} is missing (a stage of drwlc/pipeline/stages.py reads it)")
            node = node[part]
        out += _leaves(node, name) if isinstance(node, dict) else [name]
    return out


def _leaves(d: dict, prefix: str) -> list[str]:
    out = []
    for k, v in d.items():
        out += _leaves(v, f"{prefix}.{k}") if isinstance(v, dict) else [f"{prefix}.{k}"]
    return out


def _entries(indent: str, name: str, items: list[str]) -> list[str]:
    return [f"{indent}{name}:"] + [f"{indent}  - {i}" for i in items] if items else []


def _declared(indent: str, name: str, files: dict[str, dict] | tuple) -> list[str]:
    if not files:
        return []
    lines = [f"{indent}{name}:"]
    for path in files:
        options = {"cache": False, **(files[path] if isinstance(files, dict) else {})}
        lines.append(f"{indent}  - {path}:")
        lines += [f"{indent}      {k}: {'false' if v is False else v}" for k, v in options.items()]
    return lines


def stage_lines(root: Path, s: Stage, params: dict) -> list[str]:
    """One stage's entry of dvc.yaml."""
    if not (root / s.script).is_file():
        raise InputError(f"{root / s.script}: the script of the registered stage {s.name} is missing "
                         "(drwlc/pipeline/stages.py)")
    lines = [f"  {s.name}:  # {s.summary}", "    cmd: >-", f"      {s.cmd}"]
    lines += _entries("    ", "deps", code_deps(root, root / s.script) + list(s.deps))
    lines += _entries("    ", "params", param_leaves(params, s.params))
    outs = [f"    - {o}" for o in s.outs]
    outs += [line for r in s.reports for line in (f"    - {r}:", "        cache: false")]
    lines += ["    outs:"] + outs if outs else []
    lines += _declared("    ", "metrics", s.metrics)
    lines += _declared("    ", "plots", s.plots)
    return lines


def plot_lines(params: dict) -> list[str]:
    """The plots of evaluate's tables (`dvc plots show`): a column `<model>_<set>`."""
    sets = [s for s in params.get("evaluate", {}).get("sets", []) if s not in NOT_PLOTTED]
    scored = [f"{m}_{s}" for m in SCORED_MODELS for s in sets]
    posed = [f"{m}_{s}" for m in POSE_MODELS for s in sets if s != "paper"]
    table = "reports/evaluate/"
    plots = [("precision_recall", "linear", "recall", f"{table}pr_curve.csv", scored, "precision-recall at IoU 0.5"),
             ("theta_error_histogram", "linear", "error_deg", f"{table}theta_error_hist.csv", scored + posed,
              "theta error histogram (deg, clipped at 20)"),
             ("phi_error_histogram", "linear", "error_deg", f"{table}phi_error_hist.csv", scored + posed,
              "phi error histogram (deg, clipped at 10)"),
             ("theta_error_vs_theta", "scatter", "theta", f"{table}pose_errors.csv", "theta_err",
              "theta error against theta"),
             ("phi_error_vs_phi", "scatter", "phi", f"{table}pose_errors.csv", "phi_err", "phi error against phi")]
    lines = ["# Plots of the evaluate tables (`dvc plots show`); columns are <model>_<set>.", "plots:"]
    for name, template, x, path, y, title in plots:
        y_text = f"[{', '.join(y)}]" if isinstance(y, list) else y
        lines += [f"  - {name}:", f"      template: {template}", f"      x: {x}", "      y:",
                  f"        {path}: {y_text}", f"      title: {title}"]
    return lines


def render(root: str | Path = ".", params: dict | None = None) -> str:
    """dvc.yaml's text for the repository at `root` (its params.yaml unless `params` is given)."""
    root = Path(root).resolve()
    if params is None:
        params = yaml.safe_load((root / "params.yaml").read_text()) or {}
    lines = [HEADER.rstrip("\n"), "stages:"]
    for s in STAGES:
        lines += stage_lines(root, s, params) + [""]
    return "\n".join(lines + plot_lines(params)) + "\n"


def check(root: str | Path = ".", text: str | None = None) -> list[str]:
    """The lines where dvc.yaml (or `text`) differs from what `render` writes (empty when it is as written)."""
    path = Path(root) / "dvc.yaml"
    have = (path.read_text() if text is None else text).splitlines()
    want = render(root).splitlines()
    diffs = [f"{path}:{i + 1}: is {a!r}, should be {b!r}" for i, (a, b) in enumerate(zip(have, want)) if a != b]
    if len(have) != len(want):
        diffs.append(f"{path}: {len(have)} lines, should be {len(want)}")
    return diffs
