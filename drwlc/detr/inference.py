"""Prediction with a trained DETR-DR: images of any size in, COCO results out.

Each image is letterboxed to the model's square input size (longer side resized,
shorter padded with white, the test sets' background), the network runs in
batches, and each kept query becomes a COCO result
``{image_id, category_id, bbox [x, y, w, h], score, theta, phi, gamma}`` with the
box mapped back to the original image's pixels.

On gamma: resizing an image does not move the camera, so the predicted gamma is not
rescaled. It is the distance at which the training camera (its field of view,
e.g. the rig's 40 degrees across the square render) would see the object this large
relative to the image's longer side; for a camera with another field of view the
prediction is off by the ratio of the focal lengths (in units of the image size).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from drwlc.core.errors import InputError
from drwlc.detr.box_ops import box_cxcywh_to_xyxy
from drwlc.detr.checkpoint import load_weights, read_model_checkpoint
from drwlc.detr.data import letterbox
from drwlc.detr.model import DETRDR

# One object to find: the best query of each image (evaluate, detect and check all keep this).
DEFAULT_TOP_K = 1


def load_model(checkpoint_path: str | Path, device: str | torch.device = "cpu") -> DETRDR:
    """The trained model of a checkpoint, in eval mode, with its training facts attached:
    ``category_ids``, ``categories``, ``trained_steps``, ``training_config``, ``meta`` (the checkpoint's
    render description) and from it ``fov_deg`` and ``render_size`` (None when unknown)."""
    state = read_model_checkpoint(checkpoint_path)
    model = DETRDR.from_config(state["model_config"])
    load_weights(model, state, checkpoint_path)
    model.category_ids = list(state["category_ids"])
    model.categories = state.get("categories", [])
    model.trained_steps = int(state["step"])
    model.training_config = dict(state.get("config") or {})  # the params of the stage that trained it
    model.meta = dict(state.get("meta") or {})
    model.fov_deg = model.meta.get("fov_deg")
    model.render_size = model.meta.get("render_size")
    return model.to(device).eval()


def _check_image(img, i: int) -> np.ndarray:
    arr = np.asarray(img)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"predict: image {i} has shape {arr.shape} and dtype {arr.dtype}; "
                         "expected H x W x 3 uint8 RGB")
    return arr


@torch.no_grad()
def predict(model: DETRDR, images: Sequence[np.ndarray], score_threshold: float = 0.05,
            top_k: int | None = DEFAULT_TOP_K,
            batch_size: int = 32, image_ids: Sequence[int] | None = None) -> list[dict]:
    """COCO results for a list of H x W x 3 uint8 RGB images (any sizes).

    Per image the queries whose best object-class probability is at least
    ``score_threshold`` are kept, the ``top_k`` highest first (None: all).
    ``image_ids`` default to 1..N, the ids `drwlc.formats.coco.CocoBuilder` gives images in
    order. Boxes are clipped to the image.
    """
    if image_ids is None:
        image_ids = list(range(1, len(images) + 1))
    if len(image_ids) != len(images):
        raise InputError(f"predict: {len(image_ids)} image ids for {len(images)} images")
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    size = model.config["input_size"]
    category_ids = getattr(model, "category_ids", list(range(1, model.num_classes + 1)))
    results: list[dict] = []
    try:
        for start in range(0, len(images), batch_size):
            chunk = [_check_image(images[i], i) for i in range(start, min(len(images), start + batch_size))]
            boxed = [letterbox(img, size, fill=1.0) for img in chunk]
            x = torch.from_numpy(np.stack([b[0] for b in boxed]).transpose(0, 3, 1, 2).copy()).to(device)
            out = model(x)
            probs = out["pred_logits"].softmax(-1)[..., :-1]
            scores, labels = probs.max(-1)
            boxes = box_cxcywh_to_xyxy(out["pred_boxes"]) * size
            poses = model.decode_pose(out["pred_pose"])
            for j, img in enumerate(chunk):
                results += image_results(image_ids[start + j], img.shape[:2], boxed[j][1], scores[j].cpu(),
                                         labels[j].cpu(), boxes[j].cpu(), poses[j].cpu(), category_ids,
                                         score_threshold, top_k)
    finally:
        model.train(was_training)
    return results


def image_results(image_id, hw, transform, scores, labels, boxes, poses, category_ids, threshold,
                  top_k) -> list[dict]:
    """The kept queries of one image as COCO results in original pixels."""
    h, w = hw
    r, px, py = transform
    order = torch.argsort(scores, descending=True)
    order = order[scores[order] >= threshold]
    if top_k is not None:
        order = order[:top_k]
    out = []
    for q in order.tolist():
        x0, y0, x1, y1 = boxes[q].tolist()
        x0, x1 = np.clip([(x0 - px) / r, (x1 - px) / r], 0, w)
        y0, y1 = np.clip([(y0 - py) / r, (y1 - py) / r], 0, h)
        if x1 <= x0 or y1 <= y0:
            continue
        theta, phi, gamma = poses[q].tolist()
        out.append({"image_id": int(image_id), "category_id": int(category_ids[int(labels[q])]),
                    "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)],
                    "score": float(scores[q]), "theta": theta, "phi": phi, "gamma": gamma})
    return out


def predict_coco_set(model: DETRDR, labels: dict, root: str | Path, score_threshold: float = 0.05,
                     top_k: int | None = DEFAULT_TOP_K, batch_size: int = 32) -> list[dict]:
    """COCO results for every image of a COCO labels dict, its file names relative to root.

    The results carry the labels' image ids, so `drwlc.evaluation.metrics.score(labels, results)`
    scores them directly. Images are read batch by batch, so a large set never sits in
    memory at once.
    """
    from drwlc.core.io import read_rgb

    root = Path(root)
    results: list[dict] = []
    images = labels["images"]
    for start in range(0, len(images), batch_size):
        chunk = images[start:start + batch_size]
        rgbs = [read_rgb(root / im["file_name"]) for im in chunk]
        results += predict(model, rgbs, score_threshold, top_k, batch_size, [int(im["id"]) for im in chunk])
    return results
