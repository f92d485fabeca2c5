"""The crop_pose stage's figure: held-out crops, the visible mask and coordinates CoordNet
predicts, and the true ones (coordinates as colours: x, y, z of the object's box -> r, g, b)."""

from __future__ import annotations

import numpy as np

from drwlc.core.io import save_figure
from drwlc.core.seeds import rng_for
from drwlc.croppose.augment import composite
from drwlc.croppose.loss import grid_targets


def predictions_figure(estimator, crops: dict, photos, cfg, path, count: int = 6) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = rng_for(cfg.seed, 4)
    n = min(count, len(crops["r"]))
    fig, axes = plt.subplots(4, n, figsize=(1.6 * n, 6.6), squeeze=False)
    for i in range(n):
        image, visible = composite(crops["rgb"][i], crops["alpha"][i], photos, rng, cfg)
        prob, points = estimator.predict(image[None])
        share, truth = grid_targets(visible[None], crops["points"][i:i + 1])
        colours = [np.clip((p - estimator.centre) / estimator.scale * 0.5 + 0.5, 0, 1) * m[..., None]
                   for p, m in ((points[0], prob[0] > cfg.min_confidence), (truth[0], share[0] >= 0.5))]
        for row, (picture, title) in enumerate([(image, "crop"), (prob[0], "visible"), (colours[0], "predicted"),
                                                (colours[1], "true")]):
            ax = axes[row, i]
            ax.imshow(picture, cmap="gray" if picture.ndim == 2 else None, vmin=0, vmax=1)
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_ylabel(title)
    fig.suptitle("crop pose: held-out crops and their object coordinates")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
