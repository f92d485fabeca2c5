"""evaluate's tables: metrics.json, the headline DVC shows, reports/tables.md and the plot tables.

Metrics are named ``<model>.<set>.<metric>`` (e.g. ``check.clean.map``), a stable interface.
The headline (``headline/<set>.json``: each model's mAP and mean theta, phi and gamma errors) is
what dvc.yaml declares as metrics; metrics.json holds every number.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_dir, atomic_write_text, write_json
from drwlc.evaluation import paper
from drwlc.evaluation.config import SETS


def write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def pr_table(curves: dict) -> list[dict]:
    """Rows {recall, <model>_<set>: precision...} for one DVC plot with a line per curve."""
    names = list(curves)
    if not names:
        return []
    recall = curves[names[0]][0]
    return [{"recall": float(r), **{n.replace("/", "_"): float(curves[n][1][i]) for n in names}}
            for i, r in enumerate(recall)]


def histogram_table(rows: list[dict], key: str, limit: float, bins: int) -> list[dict]:
    """Rows {error_deg (bin centre), <model>_<set>: count...}, errors clipped at `limit`."""
    groups = sorted({(r["model"], r["set"]) for r in rows})
    edges = np.linspace(0.0, limit, bins + 1)
    counts = {f"{m}_{s}": np.histogram(np.clip([r[key] for r in rows if (r["model"], r["set"]) == (m, s)], 0, limit),
                                       bins=edges)[0] for m, s in groups}
    centres = 0.5 * (edges[:-1] + edges[1:])
    return [{"error_deg": float(c), **{k: int(v[i]) for k, v in counts.items()}} for i, c in enumerate(centres)]


# The paper's stage each of our models stands beside: `refined` is the check model with
# render-and-compare refinement, which the paper does not have, so it faces the paper's Checking.
PAPER_STAGE = {"learn": "learn", "check": "check", "crop": "check", "refined": "check"}
SET_NOTES = ("Sets: `paper` = NerfTree renders at random viewpoints boxed by label_boxes (the paper's "
             "protocol, labels from the NeRF); the others = exact ground truth (data/test): `clean`, "
             "`scenes` and `shadows` from the true object (the last two share their generator with "
             "Checking's backgrounds), `photos` and `rooms_heldout` from sources no training input "
             "shares, `capture_*` from a real capture's held-out frames. "
             "The paper evaluated on its protocol only (5400 renders for "
             "Table 2), so the like-for-like cells are the `paper` rows; `refined` (check + refinement, "
             "which the paper has no counterpart of) is shown beside the paper's after-Checking numbers.")


_fmt = paper.fmt


def shown(m: dict, key: str, digits: int) -> str:
    """m[key] to `digits` decimals; a metric the set gave no value for (no object found, so no
    pose error) reads n/a."""
    value = m.get(key)
    return "n/a" if value is None or value != value else f"{value:.{digits}f}"


def progress_line(name: str, m: dict) -> str:
    """The line evaluate prints for a model on a set."""
    return (f"evaluate: {name}: mAP {shown(m, 'map', 3)}, AP50 {shown(m, 'ap50', 3)}, "
            f"theta {shown(m, 'theta_mean_deg', 2)} deg, phi {shown(m, 'phi_mean_deg', 2)} deg")


def paper_setting(watch_meta: dict | None, models: dict | None = None) -> str:
    """One sentence on what the run trained (its watch setting, the learn and check models'
    steps and R, from their checkpoints) beside the paper's Table 2 setting."""
    w = watch_meta or {}
    ours = [f"the {w.get('strategy', '?')} strategy, {w.get('count', '?')} views (theta step "
            f"{w.get('theta_step', '?')}, phi step {w.get('phi_step', '?')} deg)"]
    for name, model in (models or {}).items():
        config = getattr(model, "training_config", None) or {}
        if name == "check" and "R" in config:
            ours.append(f"check {model.trained_steps} steps with R = {config['R']}")
        elif name == "learn":
            ours.append(f"learn {model.trained_steps} steps")
    return (f"ours: {', '.join(ours)}; the paper's: theta {paper.TABLE2_THETA_STEP} / phi "
            f"{paper.TABLE2_PHI_STEP} deg ({paper.TABLE2_VIEWS} views), Checking with R = {paper.TABLE2_R}, "
            f"{paper.TRAIN_EPOCHS} training epochs (benchmarks/table2.py runs that setting for all three "
            "strategies).")


def tables_markdown(metrics: dict, strategy: str | None = None, setting: str = "", notes: str = "") -> str:
    """reports/tables.md: this project's numbers on every set with the paper's Table 2 row of the
    same watch `strategy` beside each of its four columns (`drwlc.evaluation.paper`); `setting` says
    what the run and the paper ran, `notes` follow the table."""
    lines = ["# Results", "", "## Table 2: after Learning and after Checking, beside the paper's", "",
             "A cell with a published counterpart reads `ours (paper's)`: the paper's Table 2 row of the "
             f"same stage and strategy ({strategy or 'unknown: no paper numbers'}).",
             *([f"Setting: {setting}"] if setting else []), paper.UNITS_NOTE, "",
             "| model | set | mAP (paper) | AP50 | theta mean (paper) | theta median | phi mean (paper) | "
             "phi median | gamma abs (paper) | gamma rel | found | img/s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for model in metrics:
        ref = paper.TABLE2.get((PAPER_STAGE.get(model), strategy))
        for set_name in SETS:
            m = metrics.get(model, {}).get(set_name)
            if not m:
                continue
            cell = {k: paper.beside(m.get(k), paper.paper_value(ref, k)) for k in paper.OUR_METRIC.values()}
            lines.append(f"| {model} | {set_name} | {cell['map']} | {_fmt(m['ap50'])} | "
                         f"{cell['theta_mean_deg']} | {_fmt(m['theta_median_deg'])} | "
                         f"{cell['phi_mean_deg']} | {_fmt(m['phi_median_deg'])} | {cell['gamma_abs_err']} | "
                         f"{_fmt(m['gamma_rel_err'])} | {_fmt(m['found_share'])} | {_fmt(m.get('images_per_s'), 0)} |")
    pose_rows = [(model, set_name, m) for model, sets in metrics.items() for set_name, m in sets.items()
                 if m.get("rot_err_mean_deg") is not None]
    if pose_rows:
        lines += ["", "## 6-DoF pose (exact ground truth)", "",
                  "Rotation error is geodesic; translation error is |t - t_true| in scene units (metres) and as a",
                  "share of the object's diameter; ADD recall counts a pose whose mean model-point distance is",
                  "below 0.1 x the diameter; 5 deg / 5 cm is the share within both.", "",
                  "| model | set | rotation mean | rotation median | translation mean | translation / diameter | "
                  "ADD-0.1d | 5 deg 5 cm |", "|---|---|---|---|---|---|---|---|"]
        for model, set_name, m in pose_rows:
            lines.append(f"| {model} | {set_name} | {_fmt(m['rot_err_mean_deg'])} | {_fmt(m['rot_err_median_deg'])} | "
                         f"{_fmt(m['trans_err_mean'])} | {_fmt(m['trans_err_rel_diameter'])} | "
                         f"{_fmt(m['add_recall'])} | {_fmt(m['acc_5deg_5cm'])} |")
    sym_rows = [(model, set_name, m) for model, sets in metrics.items() for set_name, m in sets.items()
                if m.get("theta_sym_median_deg") is not None]
    if sym_rows:
        lines += ["", "## Modulo the object's symmetry (capture.symmetry)", "",
                  "The same errors with the poses the object's declared symmetry makes alike counted as one.", "",
                  "| model | set | theta mean | theta median | theta sym mean | theta sym median "
                  "| rotation sym median |",
                  "|---|---|---|---|---|---|---|"]
        for model, set_name, m in sym_rows:
            lines.append(f"| {model} | {set_name} | {_fmt(m['theta_mean_deg'])} | {_fmt(m['theta_median_deg'])} | "
                         f"{_fmt(m['theta_sym_mean_deg'])} | {_fmt(m['theta_sym_median_deg'])} | "
                         f"{_fmt(m.get('rot_sym_err_median_deg'))} |")
    topk_rows = [(model, set_name, m) for model, sets in metrics.items() for set_name, m in sets.items()
                 if m.get("top1_recall_15deg") is not None]
    if topk_rows:
        lines += ["", "## Viewpoint recall", "",
                  "The share of found objects whose viewpoint is within 15 degrees of rotation of the truth",
                  "(modulo a declared symmetry).", "",
                  "| model | set | top-1 |", "|---|---|---|"]
        for model, set_name, m in topk_rows:
            lines.append(f"| {model} | {set_name} | {_fmt(m['top1_recall_15deg'])} |")
    if notes:
        lines += ["", notes]
    return "\n".join(lines) + "\n"


SUMMARY_COLUMNS = (("mAP", "map"), ("AP50", "ap50"), ("theta mean", "theta_mean_deg"),
                   ("theta med", "theta_median_deg"), ("phi mean", "phi_mean_deg"), ("phi med", "phi_median_deg"),
                   ("found", "found_share"))


def summary_table(metrics: dict) -> str:
    """The headline numbers of metrics.json, one row a model and set, for a terminal."""
    head = ["model", "set"] + [name for name, _ in SUMMARY_COLUMNS]
    rows = [[model, set_name] + [_fmt(values.get(key), 3 if key in ("map", "ap50", "found_share") else 2)
                                  for _, key in SUMMARY_COLUMNS]
            for model, sets in metrics.items() for set_name, values in sets.items()]
    widths = [max(len(str(r[i])) for r in [head] + rows) for i in range(len(head))]
    line = lambda r: "  ".join(str(v).rjust(w) if i > 1 else str(v).ljust(w) for i, (v, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([line(head), line(["-" * w for w in widths])] + [line(r) for r in rows])


# The headline: the paper's four columns (mAP; mean theta, phi and gamma errors) of each model,
# one small file a set, so `dvc metrics show` prints a row a set and a column a model's metric
# (its width does not grow with the sets) and `dvc metrics diff` compares strategies at a glance.
HEADLINE_KEYS = (("mAP", "map"), ("theta", "theta_mean_deg"), ("phi", "phi_mean_deg"), ("gamma", "gamma_abs_err"))


def headline(metrics: dict) -> dict:
    """{set: {model: {mAP, theta, phi, gamma}}} from metrics.json's {model: {set: {metric}}}; the
    `crop` row is left out (its boxes are the refined detections', its pose is in metrics.json)."""
    out: dict = {}
    for model, sets in metrics.items():
        if model == "crop":
            continue
        for set_name, values in sets.items():
            out.setdefault(set_name, {})[model] = {short: values.get(key) for short, key in HEADLINE_KEYS}
    return out


def write_headline(folder: Path, metrics: dict) -> None:
    """reports/evaluate/headline/<set>.json, replaced as a whole (a set no longer evaluated goes)."""
    with atomic_dir(folder) as tmp:
        for set_name, models in headline(metrics).items():
            write_json(tmp / f"{set_name}.json", models)


def write_metrics(path: Path, metrics: dict) -> None:
    """Nested {model: {set: {metric: value}}}: `dvc metrics show` prints model.set.metric."""
    for model, sets in metrics.items():
        for set_name, values in sets.items():
            bad = [k for k, v in values.items() if isinstance(v, float) and not np.isfinite(v)]
            if bad:
                raise InputError(f"{path}: {model}.{set_name} has non-finite metrics {bad}")
    write_json(path, metrics)
