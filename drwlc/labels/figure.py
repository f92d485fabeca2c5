"""reports/label_boxes/labelled.png: the mean image with Occ_region, and renders with their boxes."""

from __future__ import annotations

import io
import os
from typing import Sequence

import numpy as np

from drwlc.core.io import atomic_write_bytes, read_rgb
from drwlc.geometry.boxes import box_iou
from drwlc.labels.label_set import LabelSet


def figure_indices(n: int, count: int) -> list[int]:
    """Up to `count` indices spread evenly over n renders."""
    return sorted(set(np.linspace(0, n - 1, min(count, n)).round().astype(int).tolist()))


def labelled_figure(result: LabelSet, path: str | os.PathLike, count: int = 15, columns: int = 4,
                    truth: Sequence | None = None) -> None:
    """A PNG grid: the blurred mean image with Occ_region, then renders spread over the set
    with their box (green; a red title when rejected), the true box (dashed blue) when
    given, and Occ_region (dotted orange)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    picks = figure_indices(len(result.labels), count)
    panels = len(picks) + 1
    rows = -(-panels // columns)
    fig = Figure(figsize=(columns * 2.2, rows * 2.4), dpi=100)
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for j, ax in enumerate(axes):
        if j < panels:  # a thin frame shows the image's extent on the white backdrop
            ax.set_xticks([])
            ax.set_yticks([])
            for spine in ax.spines.values():
                spine.set_edgecolor("0.8")
        else:
            ax.axis("off")

    def rect(ax, box, color, style, width=1.2):
        if box is not None:
            x, y, w, h = box
            ax.add_patch(Rectangle((x - 0.5, y - 0.5), w, h, fill=False, edgecolor=color,
                                   linestyle=style, linewidth=width))

    axes[0].imshow(result.occ.gauss, cmap="gray", vmin=0, vmax=255)
    rect(axes[0], result.occ.box, "orange", ":", 1.5)
    axes[0].set_title(f"mean of {len(result.labels)} (Occ)", fontsize=7)
    for ax, i in zip(axes[1:], picks):
        lab, (theta, phi, _) = result.labels[i], result.watch.viewpoints[i]
        ax.imshow(read_rgb(result.watch.root / result.watch.file_names[i]))
        rect(ax, result.occ.box, "orange", ":")
        if truth is not None:
            rect(ax, truth[i], "tab:blue", "--")
        title = f"#{result.watch.indices[i]} θ={theta:.0f} φ={phi:.0f}"
        if lab.accepted:
            rect(ax, lab.box, "lime", "-", 1.5)
            extra = f" k={lab.kernel}"
            if truth is not None and truth[i] is not None:
                extra += f" IoU={float(box_iou(lab.box, truth[i])):.2f}"
            ax.set_title(title + "\n" + extra, fontsize=6)
        else:
            ax.set_title(title + "\nrejected: " + lab.reason.split(":")[0][:28], fontsize=6, color="red")
    fig.suptitle(f"label_boxes: {result.accepted}/{len(result.labels)} accepted", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(path, buf.getvalue())
