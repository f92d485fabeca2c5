"""evaluate's figures: precision-recall, pose errors, detections in clutter, refinement."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drwlc.core.io import save_figure
from drwlc.evaluation.sets import EvalSet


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

    from drwlc.evaluation.overlay import draw_detections, pose_inset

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
            rot, tr = ((np.asarray(det["R"]).reshape(3, 3), np.asarray(det["t"])) if "R" in det
                       else detection_pose(det, intr))
            pm, alpha = render_pose(renderer, rot, tr, intr)
            over = pm + (1.0 - alpha[..., None]) * (rgb.astype(np.float64) / 255.0) * 0.5
            ax.imshow(np.clip(over, 0, 1))
            ax.set_title(f"{name}: {det['theta']:.1f}, {det['phi']:.1f}", fontsize=7)
    title = ("the NerfTree at the unrefined and the refined pose" if refined is not None else
             f"the NerfTree at the {model_name} model's pose (refinement off: evaluate.refine_model null)")
    fig.suptitle(f"{eval_set.name}: {title}, over the image (dimmed)", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
