"""evaluate's figures: precision-recall, pose accuracy curves, detections in clutter, refinement.

The two plots of many models on many sets draw a panel a set and a colour a model, the same
colour for a model in every panel (`model_colours`), so a set is read in one place and a model
by one colour."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drwlc.core.io import save_figure
from drwlc.evaluation.sets import EvalSet

# The pose errors' axes: accuracy curves run from 0 to this many degrees; their AUC is over it.
ERROR_RANGE_DEG = {"theta_err": 30.0, "phi_err": 15.0}
ANGLE_NAMES = {"theta_err": "theta", "phi_err": "phi"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _in_order(values) -> list:
    """The distinct values in order of first appearance (evaluate's order of models and sets)."""
    return list(dict.fromkeys(values))


def model_colours(models) -> dict:
    """One colour a model, by its order (matplotlib's default cycle)."""
    return {m: f"C{i % 10}" for i, m in enumerate(models)}


def accuracy_curve(errors, total: int, max_deg: float, points: int = 301) -> tuple[np.ndarray, np.ndarray, float]:
    """Thresholds (points,) over [0, max_deg], the share of `total` objects whose error is at
    most each (an object without an error, not found, never is), and the area under that curve
    over the range, normalised to [0, 1] (1: every object exact)."""
    thresholds = np.linspace(0.0, max_deg, points)
    err = np.sort(np.asarray(errors, dtype=np.float64))
    share = np.searchsorted(err, thresholds, side="right") / max(int(total), 1)
    area = float(np.sum((share[1:] + share[:-1]) / 2.0 * np.diff(thresholds)) / max_deg)
    return thresholds, share, area


def error_curves(rows: list[dict], path: Path, totals: dict | None = None) -> dict:
    """Cumulative accuracy of theta (top row) and phi (bottom row) a set a column, a model a
    colour: the share of the set's objects whose error is at most the threshold, with the area
    under each curve in its legend. `rows` are evaluate's pose_errors rows (one a found object);
    `totals` {(model, set): objects in the set} makes the share one of all objects, missed ones
    included (without it: of the found ones). Returns {(model, set, "theta" | "phi"): area}."""
    plt = _pyplot()
    sets = _in_order(r["set"] for r in rows)
    models = _in_order(r["model"] for r in rows)
    colours = model_colours(models)
    fig, axes = plt.subplots(2, max(1, len(sets)), figsize=(2.6 * max(1, len(sets)) + 0.6, 5.6), squeeze=False,
                             sharey=True)
    areas = {}
    for col, set_name in enumerate(sets):
        for row, key in enumerate(ERROR_RANGE_DEG):
            ax = axes[row, col]
            for model in models:
                errors = [r[key] for r in rows if r["model"] == model and r["set"] == set_name]
                if not errors:
                    continue
                total = (totals or {}).get((model, set_name), len(errors))
                x, share, area = accuracy_curve(errors, max(total, len(errors)), ERROR_RANGE_DEG[key])
                areas[(model, set_name, ANGLE_NAMES[key])] = area
                ax.plot(x, share, color=colours[model], label=f"{model} {area:.2f}")
            ax.set(xlim=(0, ERROR_RANGE_DEG[key]), ylim=(0, 1.02))
            ax.grid(alpha=0.3)
            ax.legend(title="AUC", fontsize=7, title_fontsize=7, loc="best")
            ax.set_xlabel(f"{ANGLE_NAMES[key]} error at most (deg)", fontsize=8)
            if col == 0:
                ax.set_ylabel(f"share of objects ({ANGLE_NAMES[key]})", fontsize=8)
        axes[0, col].set_title(set_name, fontsize=9)
    of = "each set's objects (one not found counts as wrong)" if totals else "the objects found in each set"
    fig.suptitle(f"Pose accuracy: the share of {of} whose error is at most the threshold; "
                 "AUC: the area under the curve over the axis (1: every object exact)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, _below_title(fig)))
    save_figure(fig, path)
    return areas


def pr_figure(curves: dict, path: Path) -> None:
    """Precision-recall at IoU 0.5 of `curves` {"model/set": (recall, precision)}: a panel a set,
    a colour a model."""
    plt = _pyplot()
    keys = [tuple(k.split("/", 1)) for k in curves]
    sets, models = _in_order(s for _, s in keys), _in_order(m for m, _ in keys)
    colours = model_colours(models)
    fig, axes = plt.subplots(1, max(1, len(sets)), figsize=(2.6 * max(1, len(sets)) + 0.6, 3.0), squeeze=False,
                             sharey=True)
    for col, set_name in enumerate(sets):
        ax = axes[0, col]
        for model in models:
            if f"{model}/{set_name}" in curves:
                recall, precision = curves[f"{model}/{set_name}"]
                ax.plot(recall, precision, color=colours[model], label=model)
        ax.set(xlim=(0, 1), ylim=(0, 1.02))
        ax.set_title(set_name, fontsize=9)
        ax.set_xlabel("recall", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("precision", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle("Precision-recall at IoU 0.5, a panel a set", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, _below_title(fig)))
    save_figure(fig, path)


def scenes_figure(model, renderer, eval_set: EvalSet, results: list[dict], path: Path, fov_deg: float,
                  count: int = 12, columns: int = 4) -> None:
    """Scenes with predicted boxes and poses, and the NerfTree render at the predicted pose inset;
    each title gives the true and the predicted (theta, phi) and how far apart they are."""
    plt = _pyplot()
    from drwlc.evaluation.overlay import draw_detections, pose_inset

    best = {}
    for r in results:
        if r["image_id"] not in best or r["score"] > best[r["image_id"]]["score"]:
            best[r["image_id"]] = r
    images = eval_set.labels["images"][:count]
    rows = -(-len(images) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 2.6, rows * 2.9), layout="constrained")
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
        title = f"true {t['theta']:.0f}, {t['phi']:.0f}" if t else "no object"
        if det:
            title += f"\npred {det['theta']:.0f}, {det['phi']:.0f}" + (_off(det, t) if t else "") + \
                f"; score {det['score']:.2f}"
        ax.set_title(title, fontsize=7)
    fig.suptitle(f"{eval_set.name}: the predicted box and (theta, phi, gamma); inset: the NerfTree at the predicted "
                 "pose; titles: true and predicted (theta, phi) in degrees", fontsize=8)
    save_figure(fig, path)


def _off(det: dict, truth: dict) -> str:
    """How far a detection's (theta, phi) is from the truth, for a title."""
    from drwlc.geometry.viewpoint import angle_error

    return f", off {float(angle_error(det['theta'], truth['theta'])):.0f}, {abs(det['phi'] - truth['phi']):.0f}"


def _below_title(fig, inches: float = 0.4) -> float:
    """The top of the panels' area, leaving `inches` for the suptitle whatever the figure's height."""
    return 1.0 - inches / fig.get_figheight()


def refine_figure(renderer, eval_set: EvalSet, unrefined: list[dict], refined: list[dict] | None, intrinsics: list,
                  path: Path, count: int = 6, model_name: str = "check") -> None:
    """Rows of images: the image, the NerfTree's render at the unrefined pose over it, and at
    the refined pose, each with its (theta, phi) and the truth's. With `refined` None
    (``evaluate.refine_model: null``) the model's poses alone, so the declared figure exists."""
    plt = _pyplot()
    from drwlc.refine.refiner import detection_pose
    from drwlc.refine.render import render_pose

    first = {}
    for r in unrefined:
        first.setdefault(int(r["image_id"]), r)
    done = {int(r["image_id"]): r for r in refined or []}
    truth = {int(a["image_id"]): a for a in eval_set.labels["annotations"]}
    shown_ids = done if refined is not None else first
    picks = [i for i, im in enumerate(eval_set.labels["images"]) if int(im["id"]) in shown_ids][:count]
    columns = 3 if refined is not None else 2
    fig, axes = plt.subplots(max(1, len(picks)), columns, figsize=(2.5 * columns, 2.7 * max(1, len(picks))),
                             squeeze=False, layout="constrained")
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
            rot, tr = ((np.asarray(det["R"]).reshape(3, 3), np.asarray(det["t"])) if "R" in det
                       else detection_pose(det, intr))
            pm, alpha = render_pose(renderer, rot, tr, intr)
            over = pm + (1.0 - alpha[..., None]) * (rgb.astype(np.float64) / 255.0) * 0.5
            ax.imshow(np.clip(over, 0, 1))
            ax.set_title(f"{name}: {det['theta']:.1f}, {det['phi']:.1f}" + (_off(det, t) if t else ""), fontsize=7)
    title = ("the NerfTree at the unrefined and the refined pose" if refined is not None else
             f"the NerfTree at the {model_name} model's pose (refinement off: evaluate.refine_model null)")
    fig.suptitle(f"{eval_set.name}: {title}, over the image (dimmed)\n(theta, phi) in degrees, and how far off "
                 "the truth", fontsize=8)
    save_figure(fig, path)
