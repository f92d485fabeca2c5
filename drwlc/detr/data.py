"""Datasets for DETR-DR: labelled renders with alpha maps (training) and plain images (tests).

The input is the label_boxes output: a COCO file whose ``images[].file_name`` (e.g.
``images/000000.png``) and ``images[].alpha_file`` (``alpha/000000.png``, 8-bit
alpha) are relative to a root folder given separately; each annotation carries
``bbox`` [x, y, w, h] in pixels and ``theta``, ``phi``, ``gamma``.

An item is ``(image, target)``: image (3, S, S) float in [0, 1] at the model's input
size S, and a target dict with

* labels (n,) int64: category index 0..K-1 (categories in ascending id order);
* boxes (n, 4) float: normalised (cx, cy, w, h) of the S x S input;
* pose (n, 3) float: theta, phi (degrees), gamma (scene units);
* image_id (int); for `ImageDataset` also ``transform`` (scale, pad_x, pad_y) mapping
  original pixels to input pixels (u_in = scale * u + pad), to map predictions back.

Images of any shape are letterboxed: the longer side is resized to S and the
shorter padded (with the background), which keeps the object's proportions.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, DistributedSampler

from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb
from drwlc.detr.augment import AugmentConfig, augment_layers, layers_of, letterbox_transform, warp
from drwlc.formats.coco import read_labels


def category_index(labels: dict) -> list[int]:
    """The COCO category ids in the order of the model's class indices."""
    ids = sorted(int(c["id"]) for c in labels["categories"])
    if not ids:
        raise InputError("COCO labels have no categories")
    return ids


def letterbox(rgb: np.ndarray, size: int, fill: float = 1.0) -> tuple[np.ndarray, tuple[float, float, float]]:
    """uint8 or float RGB (H, W, 3) -> float (size, size, 3) in [0, 1] and (scale, pad_x, pad_y)."""
    img = rgb.astype(np.float32) / 255.0 if rgb.dtype == np.uint8 else rgb.astype(np.float32)
    h, w = img.shape[:2]
    r, pad = letterbox_transform(h, w, size)
    layers = np.concatenate([img, np.ones((h, w, 1), np.float32)], -1)
    out = warp(layers, (size, size), (r, r), pad)
    image = np.clip(out[..., :3] + (1.0 - np.clip(out[..., 3:], 0, 1)) * fill, 0.0, 1.0)
    return image, (r, pad[0], pad[1])


def xywh_to_normalised_cxcywh(boxes: np.ndarray, size: int) -> torch.Tensor:
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    cxcywh = np.stack([b[:, 0] + b[:, 2] / 2, b[:, 1] + b[:, 3] / 2, b[:, 2], b[:, 3]], -1) / size
    return torch.as_tensor(cxcywh, dtype=torch.float32)


def collate(batch: list) -> tuple[torch.Tensor, list[dict]]:
    """List of (image, target) -> images (B, 3, S, S) and a list of targets."""
    images, targets = zip(*batch)
    return torch.stack(images), list(targets)


class _CocoImages(Dataset):
    """Shared reading and validation of a COCO labels file and its image root."""

    def __init__(self, labels: str | Path | dict, root: str | Path, input_size: int, cache: bool = True):
        self.labels_path = None if isinstance(labels, dict) else Path(labels)
        self.labels = labels if isinstance(labels, dict) else read_labels(labels)
        self.where = str(self.labels_path) if self.labels_path else "COCO labels"
        self.root = Path(root)
        self.input_size = int(input_size)
        self.category_ids = category_index(self.labels)
        self.images = list(self.labels["images"])
        self._cache: dict | None = {} if cache else None
        by_image: dict[int, list[dict]] = {int(im["id"]): [] for im in self.images}
        cat_to_index = {c: i for i, c in enumerate(self.category_ids)}
        for ann in self.labels["annotations"]:
            self._check_annotation(ann, by_image, cat_to_index)
            by_image[int(ann["image_id"])].append(ann)
        self.annotations = [by_image[int(im["id"])] for im in self.images]
        self.cat_to_index = cat_to_index

    def _check_annotation(self, ann: dict, by_image: dict, cat_to_index: dict) -> None:
        where = f"{self.where}: annotation {ann.get('id')}"
        if int(ann["image_id"]) not in by_image:
            raise InputError(f"{where}: image_id {ann['image_id']} is not in images")
        if int(ann.get("category_id", 1)) not in cat_to_index:
            raise InputError(f"{where}: category_id {ann.get('category_id')} is not in categories")
        bbox = ann["bbox"]
        if len(bbox) != 4 or not all(math.isfinite(float(v)) for v in bbox) or bbox[2] <= 0 or bbox[3] <= 0:
            raise InputError(f"{where}: bbox {bbox} must be 4 finite numbers with positive width and height")
        theta, phi, gamma = (float(ann[k]) for k in ("theta", "phi", "gamma"))
        if not math.isfinite(theta) or not (0.0 <= phi <= 90.0) or not (gamma > 0 and math.isfinite(gamma)):
            raise InputError(f"{where}: pose theta={theta}, phi={phi}, gamma={gamma} needs finite theta, "
                             "phi in [0, 90] and gamma > 0")

    def __len__(self) -> int:
        return len(self.images)

    def _read(self, index: int, key: str, reader) -> np.ndarray:
        cache_key = (index, key)
        if self._cache is not None and cache_key in self._cache:
            return self._cache[cache_key]
        name = self.images[index].get(key)
        if not name:
            raise InputError(f"{self.where}: image {self.images[index].get('id')} has no {key}")
        arr = reader(self.root / name)
        if self._cache is not None:
            self._cache[cache_key] = arr
        return arr

    def _labels_arrays(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        anns = self.annotations[index]
        boxes = np.array([a["bbox"] for a in anns], dtype=np.float64).reshape(-1, 4)
        poses = np.array([[a["theta"], a["phi"], a["gamma"]] for a in anns], dtype=np.float64).reshape(-1, 3)
        labels = np.array([self.cat_to_index[int(a.get("category_id", 1))] for a in anns], dtype=np.int64)
        return boxes, poses, labels

    def _item(self, image: np.ndarray, index: int, boxes, poses, labels, transform) -> tuple:
        target = {
            "labels": torch.as_tensor(labels, dtype=torch.int64),
            "boxes": xywh_to_normalised_cxcywh(boxes, self.input_size),
            "pose": torch.as_tensor(np.asarray(poses).reshape(-1, 3), dtype=torch.float32),
            "image_id": int(self.images[index]["id"]),
        }
        if transform is not None:
            target["transform"] = tuple(float(v) for v in transform)
        return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1))).float(), target


def read_alpha(path: Path) -> np.ndarray:
    """An 8-bit alpha PNG as float (H, W) in [0, 1]."""
    if not path.is_file():
        raise InputError(f"{path}: alpha map not found")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{path}: not a readable alpha image")
    if img.ndim == 3:
        img = img[..., 3] if img.shape[2] == 4 else img[..., 0]
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    return img.astype(np.float32) / scale


class RenderDataset(_CocoImages):
    """Training renders with alpha maps, augmented (`drwlc.detr.augment`).

    An index may be an int or an (index, epoch) pair: the augmentation of item i in
    epoch e draws from ``numpy.random.default_rng([seed, e, i])``, so an epoch's data is
    a pure function of the seed, whichever process or worker loads it, and training
    resumes exactly.
    """

    def __init__(self, labels, root, input_size: int, augment_cfg: AugmentConfig | dict | None = None,
                 seed: int = 0, cache: bool = True):
        super().__init__(labels, root, input_size, cache)
        if augment_cfg is None:
            augment_cfg = AugmentConfig(enabled=False)
        elif isinstance(augment_cfg, dict):
            augment_cfg = from_params(AugmentConfig, augment_cfg, "learn.augment")
        self.augment_cfg = augment_cfg
        self.seed = int(seed)
        for im in self.images:
            if not im.get("alpha_file"):
                raise InputError(f"{self.where}: image {im.get('id')} ({im.get('file_name')}) has no "
                                 "alpha_file; training needs the renders' alpha maps")

    def __getitem__(self, key) -> tuple[torch.Tensor, dict]:
        index, epoch = key if isinstance(key, tuple) else (key, 0)
        boxes, poses, labels = self._labels_arrays(index)
        rng = np.random.default_rng([self.seed, int(epoch), int(index)])
        image, _, boxes, poses, keep = augment_layers(self._layers(index), boxes, poses, rng,
                                                      self.augment_cfg, out_size=self.input_size)
        return self._item(image, index, boxes, poses, labels[keep], None)

    def _layers(self, index: int) -> np.ndarray:
        """The render's premultiplied foreground and alpha (H, W, 4), cached: they do not
        depend on the random draws, and recomputing them cost a third of an item's time."""
        if self._cache is not None and (index, "layers") in self._cache:
            return self._cache[(index, "layers")]
        rgb = read_rgb(self.root / self.images[index]["file_name"])
        alpha_path = self.root / self.images[index]["alpha_file"]
        alpha = read_alpha(alpha_path)
        if alpha.shape != rgb.shape[:2]:
            raise InputError(f"{alpha_path}: alpha map is {alpha.shape[1]}x{alpha.shape[0]}, "
                             f"image is {rgb.shape[1]}x{rgb.shape[0]}")
        # Quantise alpha to 8 bits as stored, so a cached and an uncached item are equal.
        layers = layers_of(rgb.astype(np.float32) / 255.0, np.round(alpha * 255.0) / 255.0,
                           self.augment_cfg.render_background)
        if self._cache is not None:
            self._cache[(index, "layers")] = layers
        return layers


class ImageDataset(_CocoImages):
    """Images without alpha (the test sets): white letterbox padding, no augmentation."""

    def __getitem__(self, index: int) -> tuple[torch.Tensor, dict]:
        rgb = self._read(index, "file_name", read_rgb)
        image, (r, px, py) = letterbox(rgb, self.input_size, fill=1.0)
        boxes, poses, labels = self._labels_arrays(index)
        boxes = boxes.copy()
        boxes[:, :2] = boxes[:, :2] * r + np.array([px, py])
        boxes[:, 2:] *= r
        return self._item(image, index, boxes, poses, labels, (r, px, py))


class Batches:
    """Batches of (index, epoch) keys for each step, from a DistributedSampler per epoch."""

    def __init__(self, dataset: RenderDataset, batch_size: int, ctx, seed: int):
        if batch_size % ctx.world:
            raise InputError(f"params.yaml: learn.batch_size={batch_size} is not divisible by the "
                             f"{ctx.world} processes")
        self.dataset, self.per_rank = dataset, batch_size // ctx.world
        self.sampler = DistributedSampler(dataset, num_replicas=ctx.world, rank=ctx.rank, shuffle=True,
                                          seed=seed, drop_last=True)
        self.steps_per_epoch = len(self.sampler) // self.per_rank
        if self.steps_per_epoch == 0:
            raise InputError(f"params.yaml: learn.batch_size={batch_size} is larger than the "
                             f"{len(dataset)} training images")

    def from_step(self, step: int):
        """Yield (images, targets) for steps step, step + 1, ... without end."""
        epoch, offset = divmod(step, self.steps_per_epoch)
        while True:
            self.sampler.set_epoch(epoch)
            idx = list(self.sampler)
            keys = [[(i, epoch) for i in idx[b * self.per_rank:(b + 1) * self.per_rank]]
                    for b in range(offset, self.steps_per_epoch)]
            for batch in keys:
                yield collate([self.dataset[k] for k in batch])
            epoch, offset = epoch + 1, 0

    def epoch_end(self, step: int) -> int | None:
        """The epoch that `step` steps complete, or None mid-epoch."""
        return step // self.steps_per_epoch if step % self.steps_per_epoch == 0 else None


def render_meta(labels: dict, root: str | Path) -> dict:
    """What the checkpoint records about the training renders: ``fov_deg`` and ``render_size``.

    The field of view comes from the watch folder's ``watch.json`` (`drwlc.watch`) under
    root, else from the labels' ``info.fov_deg``; inference needs it to read gamma for
    another camera, so its absence is an error. The render size is the images' longer side.
    """
    from drwlc.watch.folder import META_FILE, read_watch_meta

    where = Path(root) / META_FILE
    watch = read_watch_meta(root) if where.is_file() else {}
    fov = watch.get("fov_deg")
    if fov is None:
        fov = (labels.get("info") or {}).get("fov_deg")
    if isinstance(fov, bool) or not isinstance(fov, (int, float)) or not 0 < fov < 180:
        raise InputError(f"{where}: no valid fov_deg (got {fov!r}) in the watch folder or the labels' info; "
                         "the checkpoint needs the renders' field of view")
    sizes = {max(int(im["width"]), int(im["height"])) for im in labels["images"]}
    if len(sizes) != 1:
        raise InputError(f"COCO labels: the renders mix sizes {sorted(sizes)}; expected one render size")
    meta = {"fov_deg": float(fov), "render_size": sizes.pop()}
    if watch.get("nerf_id"):  # the NeRF the renders came from (`drwlc.refine.check_nerf`)
        meta["nerf_id"] = watch["nerf_id"]
    return meta
