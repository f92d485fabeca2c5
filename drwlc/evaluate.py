"""The evaluate stage: each model on each evaluation set, reports, figures and tables.

Sets:

* ``paper``: the paper's protocol. Random viewpoints rendered by the NerfTree and boxed
  by the label_boxes algorithm with the same thresholds (the set is a random watch set
  labelled by Eqs. 3 and 4, built with `drwlc.watch` and `drwlc.labels`);
* the sets of `data/test/` with exact ground truth (`drwlc.testsets`): ``clean``, the in-house
  clutter sets ``scenes`` and ``shadows``, the held-out ``photos`` and ``rooms_heldout`` (no training
  input shares their sources), and from a real capture ``capture_heldout`` and ``capture_composite``.
  A set the testsets stage did not make (its ``sets.json`` says why) is skipped with one line.

Metrics are named ``<model>.<set>.<metric>`` (e.g. ``check.clean.map``), a stable
interface: the metric names of `drwlc.metrics.score` plus ``images_per_s``. With a declared
symmetry of the object (``capture.symmetry``) every set also gets the theta and rotation errors
modulo it (``theta_sym_*``, ``rot_sym_err_*``) beside the plain ones, and ADD-S for ADD.
The headline (``headline/<set>.json``: each model's mAP and mean theta, phi and gamma errors) is
what dvc.yaml declares as metrics; metrics.json holds every number.
"""

from __future__ import annotations

import csv
import io
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drwlc import paper
from drwlc.coco import read_labels
from drwlc.config import knob
from drwlc.detr.inference import DEFAULT_TOP_K
from drwlc.errors import InputError
from drwlc.io import atomic_dir, atomic_write_text, read_rgb, save_figure, write_json
from drwlc.metrics import accumulated_cocoeval, match_poses, score, topk_recall
from drwlc.poses import angle_error, symmetric_theta_error, symmetry_period

SETS = ("paper", "clean", "scenes", "shadows", "photos", "rooms_heldout", "capture_heldout", "capture_composite")


@dataclass(frozen=True)
class EvaluateConfig:
    """The `evaluate` section of params.yaml (defaults: params.yaml's)."""

    paper_count: int = knob(300, 0, 10**6)   # NerfTree views of the paper protocol (the paper: 1800 and 5400)
    paper_seed: int = knob(5000, 0, 2**31 - 1)
    sets: list = knob(list(SETS))            # which of SETS, those the testsets stage made
    batch_size: int = knob(32, 1, 4096)
    score_threshold: float = knob(0.05, 0.0, 1.0)
    top_k: int = knob(DEFAULT_TOP_K, 1, 1000)  # one object to find: the best query an image (as `drwlc detect`)
    figure_count: int = knob(12, 1, 200)
    threads: int = knob(1, 1, 256)           # torch threads: a second one spins when the cores are shared
    refine_model: str | None = knob("check")  # the model refined by render-and-compare (`refined`); null: none
    # your own test images: all, or a list of the folders under data/extra_sets (COCO or BOP, drwlc.extra_sets)
    extra_sets: Any = knob("all")

    def validate(self, where) -> None:
        if not self.sets or any(s not in SETS for s in self.sets):
            raise where.error(f".sets={self.sets!r} must be a non-empty list of {', '.join(SETS)}")
        names = self.extra_sets
        if names != "all" and (not isinstance(names, list) or not all(isinstance(n, str) and n for n in names)
                               or set(names) & set(SETS)):
            raise where.error(f".extra_sets={names!r} must be all or a list of folder names under data/extra_sets "
                              f"other than the built-in sets' names")


@dataclass
class EvalSet:
    """Images (uint8 RGB, in label order) and their COCO labels."""

    name: str
    images: list[np.ndarray]
    labels: dict


def load_coco_set(name: str, folder: Path, annotations: str = "annotations.json") -> EvalSet:
    """A COCO labels file and its images; file names are relative to `folder`."""
    labels = read_labels(folder / annotations)
    images = [read_rgb(folder / im["file_name"]) for im in labels["images"]]
    return EvalSet(name, images, labels)


def paper_set(renderer, out_dir: Path, count: int, seed: int, size: int, fov_deg: float, gamma: float,
              label_cfg, batch_size: int = 16) -> EvalSet:
    """The paper's protocol: random NerfTree views boxed by Eqs. 3 and 4 (`label_cfg`, a
    `drwlc.labels.LabelConfig`; rejected views left out)."""
    from drwlc.labels import build_coco, label_watch
    from drwlc.watch import render_views

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 77]))
    viewpoints = np.stack([rng.uniform(0, 360, count), rng.uniform(0, 90, count), np.full(count, gamma)], 1)
    render_views(renderer, viewpoints, size, fov_deg, batch_size, out_dir)
    result = label_watch(out_dir, label_cfg, progress=False)
    labels = build_coco(result).to_dict()
    images = [read_rgb(out_dir / im["file_name"]) for im in labels["images"]]
    return EvalSet("paper", images, labels)


def evaluate_model(model, eval_set: EvalSet, batch_size: int, score_threshold: float, top_k: int,
                   obj: "ObjectModel | None" = None, fov_deg: float = 40.0, symmetry=None) -> tuple[dict, list[dict]]:
    """(metrics, results) of one model on one set (6-DoF metrics too with the object's model
    `obj`; errors modulo a declared `symmetry` too); throughput is measured on the set."""
    from drwlc.detr.inference import predict

    ids = [int(im["id"]) for im in eval_set.labels["images"]]
    start = time.perf_counter()
    results = predict(model, eval_set.images, score_threshold=score_threshold, top_k=top_k,
                      batch_size=batch_size, image_ids=ids)
    elapsed = time.perf_counter() - start
    metrics = {**scored(eval_set, results, model, obj, fov_deg, symmetry),
               **topk_recall(eval_set.labels, results, symmetry)}
    metrics["images_per_s"] = len(eval_set.images) / elapsed if elapsed > 0 else None
    return metrics, results


def precision_recall(labels: dict, results: list[dict], iou: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """COCO's interpolated precision at 101 recall points for one IoU threshold."""
    recall = np.linspace(0, 1, 101)
    if not results or not labels["annotations"]:
        return recall, np.zeros_like(recall)
    ev = accumulated_cocoeval(labels, results)
    t = int(np.argmin(np.abs(ev.params.iouThrs - iou)))
    precision = ev.eval["precision"][t, :, :, 0, -1]  # (recall, category), all areas, 100 dets
    precision = np.where(precision < 0, np.nan, precision)
    with np.errstate(invalid="ignore"):
        precision = np.nan_to_num(np.nanmean(precision, axis=1), nan=0.0)
    return recall, precision


def pose_error_rows(model_name: str, eval_set: EvalSet, results: list[dict], symmetry=None) -> list[dict]:
    """One row a found object: its true pose and the pose errors (for plots); with a declared
    `symmetry` also the theta error modulo it (``theta_sym_err``)."""
    rows = []
    for ann, det in match_poses(eval_set.labels, results):
        if det is None:
            continue
        row = {"model": model_name, "set": eval_set.name, "theta": ann["theta"], "phi": ann["phi"],
               "gamma": ann["gamma"],
               "theta_err": float(angle_error(det["theta"], ann["theta"])),
               "phi_err": abs(det["phi"] - ann["phi"]),
               "gamma_rel_err": abs(det["gamma"] - ann["gamma"]) / ann["gamma"]}
        if symmetry_period(symmetry) is not None:
            row["theta_sym_err"] = float(symmetric_theta_error(det["theta"], ann["theta"], symmetry))
        rows.append(row)
    return rows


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


def error_histograms(rows: list[dict], path: Path) -> None:
    """Theta and phi error histograms and errors against theta and phi, per model and set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    groups = sorted({(r["model"], r["set"]) for r in rows})
    for model, set_name in groups:
        sel = [r for r in rows if r["model"] == model and r["set"] == set_name]
        label = f"{model}/{set_name}"
        th = np.array([r["theta_err"] for r in sel])
        ph = np.array([r["phi_err"] for r in sel])
        axes[0, 0].hist(np.clip(th, 0, 30), bins=60, range=(0, 30), histtype="step", label=label)
        axes[0, 1].hist(np.clip(ph, 0, 15), bins=60, range=(0, 15), histtype="step", label=label)
        axes[1, 0].scatter([r["theta"] for r in sel], th, s=3, label=label)
        axes[1, 1].scatter([r["phi"] for r in sel], ph, s=3, label=label)
    axes[0, 0].set(xlabel="theta error (deg, clipped at 30)", ylabel="objects", title="theta error")
    axes[0, 1].set(xlabel="phi error (deg, clipped at 15)", ylabel="objects", title="phi error")
    axes[1, 0].set(xlabel="true theta (deg)", ylabel="theta error (deg)", yscale="symlog", title="error vs theta")
    axes[1, 1].set(xlabel="true phi (deg)", ylabel="phi error (deg)", yscale="symlog", title="error vs phi")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def pr_figure(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for label, (recall, precision) in curves.items():
        ax.plot(recall, precision, label=label)
    ax.set(xlabel="recall", ylabel="precision", title="precision-recall at IoU 0.5", xlim=(0, 1), ylim=(0, 1.02))
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def scenes_figure(model, renderer, eval_set: EvalSet, results: list[dict], path: Path, fov_deg: float,
                  count: int = 12, columns: int = 4) -> None:
    """Scenes with predicted boxes and poses, and the NerfTree render at the predicted pose inset."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drwlc.overlay import draw_detections, pose_inset

    best = {}
    for r in results:
        if r["image_id"] not in best or r["score"] > best[r["image_id"]]["score"]:
            best[r["image_id"]] = r
    images = eval_set.labels["images"][:count]
    rows = -(-len(images) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 2.6, rows * 2.8))
    for ax in np.atleast_1d(axes).flat:
        ax.axis("off")
    truth = {a["image_id"]: a for a in eval_set.labels["annotations"]}
    for ax, im, rgb in zip(np.atleast_1d(axes).flat, images, eval_set.images):
        det = best.get(im["id"])
        inset = None
        if det is not None and renderer is not None:
            inset = pose_inset(renderer, det, fov_deg)
        ax.imshow(draw_detections(rgb, [det] if det else [], inset=inset))
        t = truth.get(im["id"])
        title = f"true {t['theta']:.0f},{t['phi']:.0f}" if t else "no object"
        if det:
            title += f"\npred {det['theta']:.0f},{det['phi']:.0f} ({det['score']:.2f})"
        ax.set_title(title, fontsize=7)
    fig.suptitle(f"{eval_set.name}: predicted box and (theta, phi, gamma); inset: NerfTree at the predicted pose",
                 fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def refine_figure(renderer, eval_set: EvalSet, unrefined: list[dict], refined: list[dict] | None, intrinsics: list,
                  path: Path, count: int = 6, model_name: str = "check") -> None:
    """Rows of images: the image, the NerfTree's render at the unrefined pose over it, and at
    the refined pose, each with its (theta, phi) and the truth's. With `refined` None
    (``evaluate.refine_model: null``) the model's poses alone, so the declared figure exists."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drwlc.refine.refiner import detection_pose, render_pose

    first = {}
    for r in unrefined:
        first.setdefault(int(r["image_id"]), r)
    done = {int(r["image_id"]): r for r in refined or []}
    truth = {int(a["image_id"]): a for a in eval_set.labels["annotations"]}
    shown_ids = done if refined is not None else first
    picks = [i for i, im in enumerate(eval_set.labels["images"]) if int(im["id"]) in shown_ids][:count]
    columns = 3 if refined is not None else 2
    fig, axes = plt.subplots(max(1, len(picks)), columns, figsize=(2.5 * columns, 2.6 * max(1, len(picks))),
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for row, i in zip(axes, picks):
        image_id = int(eval_set.labels["images"][i]["id"])
        rgb, intr, t = eval_set.images[i], intrinsics[i], truth.get(image_id)
        row[0].imshow(rgb)
        row[0].set_title(f"image; true {t['theta']:.1f}, {t['phi']:.1f}" if t else "image", fontsize=7)
        for ax, det, name in zip(row[1:], (first.get(image_id), done.get(image_id)), (model_name, "refined")):
            if det is None:
                continue
            rot, tr = (np.asarray(det["R"]).reshape(3, 3), np.asarray(det["t"])) if "R" in det else detection_pose(det, intr)
            pm, alpha = render_pose(renderer, rot, tr, intr)
            over = pm + (1.0 - alpha[..., None]) * (rgb.astype(np.float64) / 255.0) * 0.5
            ax.imshow(np.clip(over, 0, 1))
            ax.set_title(f"{name}: {det['theta']:.1f}, {det['phi']:.1f}", fontsize=7)
    title = ("the NerfTree at the unrefined and the refined pose" if refined is not None else
             f"the NerfTree at the {model_name} model's pose (refinement off: evaluate.refine_model null)")
    fig.suptitle(f"{eval_set.name}: {title}, over the image (dimmed)", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


# The paper's stage each of our models stands beside: `refined` is the check model with
# render-and-compare refinement, which the paper does not have, so it faces the paper's Checking.
PAPER_STAGE = {"learn": "learn", "check": "check", "refined": "check"}
SET_NOTES = ("Sets: `paper` = NerfTree renders at random viewpoints boxed by label_boxes (the paper's "
             "protocol, labels from the NeRF); the others = exact ground truth (data/test): `clean`, "
             "`scenes` and `shadows` from the true object (the last two share their generator with "
             "Checking's backgrounds), `photos` and `rooms_heldout` from sources no training input "
             "shares, `capture_*` from a real capture's held-out frames. The paper evaluated on its protocol only (5400 renders for "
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
    same watch `strategy` beside each of its four columns (`drwlc.paper`); `setting` says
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
                  "| model | set | theta mean | theta median | theta sym mean | theta sym median | rotation sym median |",
                  "|---|---|---|---|---|---|---|"]
        for model, set_name, m in sym_rows:
            lines.append(f"| {model} | {set_name} | {_fmt(m['theta_mean_deg'])} | {_fmt(m['theta_median_deg'])} | "
                         f"{_fmt(m['theta_sym_mean_deg'])} | {_fmt(m['theta_sym_median_deg'])} | "
                         f"{_fmt(m.get('rot_sym_err_median_deg'))} |")
    topk_rows = [(model, set_name, m) for model, sets in metrics.items() for set_name, m in sets.items()
                 if m.get("top1_recall_15deg") is not None]
    if topk_rows:
        lines += ["", "## Top-K viewpoint recall", "",
                  "The share of found objects with one of the detection's first K hypotheses within 15 degrees of",
                  "rotation of the truth (modulo a declared symmetry; a regression's one pose counts for every K).", "",
                  "| model | set | top-1 | top-3 | top-5 |", "|---|---|---|---|---|"]
        for model, set_name, m in topk_rows:
            lines.append(f"| {model} | {set_name} | {_fmt(m['top1_recall_15deg'])} | {_fmt(m['top3_recall_15deg'])} | "
                         f"{_fmt(m['top5_recall_15deg'])} |")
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
    """{set: {model: {mAP, theta, phi, gamma}}} from metrics.json's {model: {set: {metric}}}."""
    out: dict = {}
    for model, sets in metrics.items():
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



def set_intrinsics(eval_set: EvalSet, fov_deg: float) -> list:
    """The camera of each image of a set: its own intrinsics when the labels carry them (`K`,
    as the testsets stage writes), else square pixels, the principal point at the centre and
    `fov_deg` across (the paper protocol's renders)."""
    from drwlc.camera import labels_intrinsics
    from drwlc.poses import Intrinsics

    own = labels_intrinsics(eval_set.labels)
    return [own.get(int(im["id"])) or Intrinsics.from_fov((int(im["width"]), int(im["height"])), fov_deg)
            for im in eval_set.labels["images"]]


@dataclass
class ObjectModel:
    """The object's model points (P, 3) and diameter, scene units, for the 6-DoF metrics."""

    points: np.ndarray
    diameter: float
    symmetric: bool = False


def load_object_model(test: Path, symmetric: bool = False) -> ObjectModel | None:
    """The mesh the testsets stage wrote in BOP layout (`models/`, millimetres), or None when
    there is none (a real capture: no exact model, no 6-DoF metrics); `symmetric`: score
    ADD-S (a declared symmetry)."""
    from drwlc.bop import DEFAULT_OBJ_ID, MM_PER_UNIT, obj_name, read_models_info
    from drwlc.mesh import read_ply

    models = Path(test) / "models"
    if not (models / "models_info.json").is_file():
        return None
    info = read_models_info(models / "models_info.json")[DEFAULT_OBJ_ID]
    mesh = read_ply(models / f"{obj_name(DEFAULT_OBJ_ID)}.ply").scaled(1.0 / MM_PER_UNIT)
    return ObjectModel(np.unique(mesh.vertices, axis=0), float(info["diameter"]) / MM_PER_UNIT, symmetric)


def scored(eval_set: EvalSet, results: list[dict], model, obj: ObjectModel | None, fov_deg: float,
           symmetry=None) -> dict:
    """`drwlc.metrics.score` of results, with the 6-DoF metrics where the set has exact R, t
    (results without their own R, t get the detection's: `drwlc.camera.with_Rt`), and the
    errors modulo a declared `symmetry`."""
    from drwlc.camera import with_Rt
    from drwlc.metrics import has_Rt

    if obj is None or not has_Rt(eval_set.labels["annotations"]):
        return score(eval_set.labels, results, symmetry=symmetry)
    cams = dict(zip((int(im["id"]) for im in eval_set.labels["images"]), set_intrinsics(eval_set, fov_deg)))
    if not has_Rt(results):
        results = with_Rt(results, cams, model)
    return score(eval_set.labels, results, obj.points, obj.diameter, obj.symmetric, symmetry)


def refined_results(refiner, model, eval_set: EvalSet, cfg: EvaluateConfig, fov_deg: float) -> tuple[EvalSet, list, dict]:
    """The model's best detection of each image refined (`drwlc.refine`); its next queries
    serve as extra starts. Returns the set refined (the first `refine.subset` images when
    set), the refined results and the refinement's stats (time a detection, share kept)."""
    from drwlc.detr.inference import predict
    from drwlc.refine.parallel import refine_images

    n = refiner.cfg.subset or len(eval_set.images)
    labels = eval_set.labels
    if n < len(eval_set.images):
        keep = {int(im["id"]) for im in labels["images"][:n]}
        labels = {**labels, "images": labels["images"][:n],
                  "annotations": [a for a in labels["annotations"] if int(a["image_id"]) in keep]}
    subset = EvalSet(eval_set.name, eval_set.images[:n], labels)
    ids = [int(im["id"]) for im in labels["images"]]
    raw = predict(model, subset.images, score_threshold=cfg.score_threshold, top_k=1 + refiner.cfg.query_starts,
                  batch_size=cfg.batch_size, image_ids=ids)
    by_image: dict[int, list] = {}
    for r in raw:
        by_image.setdefault(int(r["image_id"]), []).append(r)
    items = [(image, by_image.get(image_id, []), intr)
             for image, image_id, intr in zip(subset.images, ids, set_intrinsics(subset, fov_deg))]
    results, seconds = [], []
    for (_, dets, _), (refined, took) in zip(items, refine_images(refiner, items, refiner.cfg.workers)):
        results += refined
        if dets:
            seconds.append(took)
    kept = [r.get("refined", False) for r in results]
    stats = {"refine_ms_per_detection": 1000.0 * float(np.mean(seconds)) if seconds else None,
             "refined_share": float(np.mean(kept)) if kept else None, "n_refined_images": len(subset.images)}
    return subset, results, stats


def load_eval_sets(cfg: EvaluateConfig, label_cfg, renderer, watch_meta: dict, test: Path, tmp: Path) -> list[EvalSet]:
    """The sets `cfg.sets` names, in order: the paper protocol rendered under `tmp`, the others from `test`."""
    import json

    made = test / "sets.json"
    skipped = json.loads(made.read_text()).get("skipped", {}) if made.is_file() else {}
    sets = []
    for name in cfg.sets:
        if name in skipped:
            print(f"evaluate: {name}: skipped, the testsets stage made none ({skipped[name]})")
        elif name == "paper":
            if cfg.paper_count:
                sets.append(paper_set(renderer, tmp / "paper", cfg.paper_count, cfg.paper_seed, watch_meta["size"],
                                      watch_meta["fov_deg"], watch_meta["gamma"], label_cfg))
        elif (test / name / "annotations.json").is_file():
            sets.append(load_coco_set(name, test / name))
        else:
            raise InputError(f"{test / name / 'annotations.json'}: test set not found (run the testsets stage)")
    return sets


def load_user_sets(cfg: EvaluateConfig, folder: Path | None) -> list[EvalSet]:
    """Your own test images: the folders `cfg.extra_sets` names under `folder` (`drwlc.extra_sets`)."""
    from drwlc.extra_sets import extra_set_names, load_extra_set

    if folder is None:
        return []
    sets = []
    for name in extra_set_names(Path(folder), cfg.extra_sets):
        labels = load_extra_set(Path(folder) / name)
        images = [read_rgb(Path(folder) / name / im["file_name"]) for im in labels["images"]]
        sets.append(EvalSet(name, images, labels))
    return sets


def run_evaluate(cfg: EvaluateConfig, label_cfg, refine_cfg, models: dict, nerf, watch, test, reports,
                 symmetry=None, extra=None) -> dict:
    """The evaluate stage: each model of `models` ({name: checkpoint}) on each set, and
    `refined`, the model `cfg.refine_model` with render-and-compare refinement (`refine_cfg`,
    a `drwlc.refine.RefineConfig`); writes `reports`/evaluate/ (metrics.json, plot tables,
    figures) and `reports`/tables.md; returns the metrics {model: {set: {metric}}}. A declared
    `symmetry` (``capture.symmetry``) adds the errors modulo it."""
    import torch

    from drwlc.detr.inference import load_model
    from drwlc.nerf import load_renderer
    from drwlc.watch import read_watch_meta

    for name, path in models.items():
        if not Path(path).is_file():
            raise InputError(f"{path}: the {name} model is missing (run the {name} stage)")
    if cfg.refine_model is not None and cfg.refine_model not in models:
        raise InputError(f"params.yaml: evaluate.refine_model={cfg.refine_model!r} is not one of the models "
                         f"{', '.join(models)}")
    torch.set_num_threads(cfg.threads)
    meta = read_watch_meta(watch, require=("size", "fov_deg", "gamma"), stage="evaluate")
    renderer = load_renderer(nerf)
    with tempfile.TemporaryDirectory(prefix="drwlc-paper-") as tmp:
        eval_sets = load_eval_sets(cfg, label_cfg, renderer, meta, Path(test), Path(tmp)) + \
            load_user_sets(cfg, extra)
    obj = load_object_model(Path(test), symmetric=symmetry_period(symmetry) is not None)

    out = Path(reports) / "evaluate"
    metrics, rows, curves, scene_results, loaded = {}, [], {}, {}, {}
    for model_name, path in models.items():
        model = loaded[model_name] = load_model(path)
        for es in eval_sets:
            m, results = evaluate_model(model, es, cfg.batch_size, cfg.score_threshold, cfg.top_k, obj,
                                        meta["fov_deg"], symmetry)
            metrics.setdefault(model_name, {})[es.name] = m
            rows += pose_error_rows(model_name, es, results, symmetry)
            curves[f"{model_name}/{es.name}"] = precision_recall(es.labels, results)
            scene_results.setdefault(model_name, {})[es.name] = (es, results)
            print(progress_line(f"{model_name}/{es.name}", m))
    refined_sets = {}
    if cfg.refine_model is not None:
        from drwlc.refine import Refiner

        refiner = Refiner(renderer, refine_cfg)
        for es in eval_sets:
            subset, results, stats = refined_results(refiner, loaded[cfg.refine_model], es, cfg, meta["fov_deg"])
            m = {**scored(subset, results, loaded[cfg.refine_model], obj, meta["fov_deg"], symmetry), **stats}
            if refine_cfg.template_starts:
                m.update(topk_recall(subset.labels, results, symmetry, key="template_hypotheses", prefix="template_"))
            metrics.setdefault("refined", {})[es.name] = m
            rows += pose_error_rows("refined", subset, results, symmetry)
            refined_sets[es.name] = (subset, results)
            print(f"evaluate: refined/{es.name}: theta {shown(m, 'theta_mean_deg', 2)} (median "
                  f"{shown(m, 'theta_median_deg', 2)}) deg, phi {shown(m, 'phi_mean_deg', 2)} "
                  f"({shown(m, 'phi_median_deg', 2)}) deg, {shown(m, 'refine_ms_per_detection', 0)} ms a detection")

    write_csv(out / "pose_errors.csv", rows)
    write_csv(out / "pr_curve.csv", pr_table(curves))
    write_csv(out / "theta_error_hist.csv", histogram_table(rows, "theta_err", 20.0, 40))
    write_csv(out / "phi_error_hist.csv", histogram_table(rows, "phi_err", 10.0, 40))
    pr_figure(curves, out / "pr.png")
    error_histograms(rows, out / "errors.png")
    last = list(models)[-1]
    # The figure shows `scenes` (clutter); without that set, the last set evaluated.
    by_set = scene_results.get(last, {})
    if by_set:
        es, results = by_set.get("scenes") or list(by_set.values())[-1]
        scenes_figure(loaded[last], renderer, es, results, out / "scenes.png", meta["fov_deg"],
                      count=cfg.figure_count)
    # refine.png is a declared output: without refinement it shows the last model's poses alone.
    if refined_sets:
        es, results = refined_sets.get("scenes") or list(refined_sets.values())[-1]
        unrefined = scene_results[cfg.refine_model][es.name][1]
        refine_figure(renderer, es, unrefined, results, set_intrinsics(es, meta["fov_deg"]), out / "refine.png",
                      count=min(cfg.figure_count, 6), model_name=cfg.refine_model)
    elif by_set:
        es, results = by_set.get("scenes") or list(by_set.values())[-1]
        refine_figure(renderer, es, results, None, set_intrinsics(es, meta["fov_deg"]), out / "refine.png",
                      count=min(cfg.figure_count, 6), model_name=last)
    atomic_write_text(Path(reports) / "tables.md", tables_markdown(metrics, meta.get("strategy"),
                                                                   paper_setting(meta, loaded), notes=SET_NOTES))
    write_metrics(out / "metrics.json", metrics)
    write_headline(out / "headline", metrics)
    return metrics
