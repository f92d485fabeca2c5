"""Small DETR-DR pieces for tests: a checkpoint of an untrained model, as learn writes them."""

from __future__ import annotations

import dataclasses

import torch

from drwlc.core.config import to_dict
from drwlc.detr.augment import AugmentConfig
from drwlc.detr.checkpoint import checkpoint_state
from drwlc.detr.config import LearnConfig
from drwlc.detr.model import DETRDR
from drwlc.sim.effects import CameraEffects
from drwlc.training.checkpoint import save_checkpoint


def write_learn_checkpoint(path, model_config: dict, step: int = 10, seed: int = 0, meta: dict | None = None,
                           categories=({"id": 1, "name": "object"},), confident: bool = False):
    """An untrained DETR-DR of `model_config` saved as a learn checkpoint; returns the model.

    `confident`: its heads biased so every query scores about 0.98 (still a little apart) and its
    boxes sit near the input's centre, a quarter of its side wide: detections that pass the default
    score threshold and lie inside a letterboxed image, for examples that read the first one."""
    torch.manual_seed(seed)
    model = DETRDR.from_config(model_config)
    if confident:
        with torch.no_grad():
            model.class_head.bias.copy_(torch.tensor([4.0] * (model.num_classes) + [0.0]))
            last = model.box_head.layers[-1]
            last.weight.mul_(0.1)
            last.bias.copy_(torch.tensor([0.0, 0.0, -1.0, -1.0]))
    cfg = dataclasses.replace(LearnConfig(), model=dataclasses.replace(LearnConfig().model, **model_config))
    save_checkpoint(path, checkpoint_state(model, torch.optim.AdamW(model.parameters()), step,
                                           list(categories), [c["id"] for c in categories], to_dict(cfg), "toy",
                                           meta))
    return model


NO_EFFECTS = CameraEffects(exposure_jitter=0.0, white_balance_jitter=0.0, noise_std=0.0, blur_sigma=0.0)


def plain_augment(**changes) -> AugmentConfig:
    """The paper's augmentation alone (no camera effects; white kept 10% of the time), changed by `changes`."""
    return AugmentConfig(**{"white_prob": 0.1, "effects": NO_EFFECTS, **changes})
