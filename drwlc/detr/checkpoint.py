"""DETR-DR checkpoints, as learn and check write them and inference reads them.

A checkpoint (`drwlc.training.checkpoint`) of format ``drwlc-detr-dr/1`` holds the model's
weights and ``model_config``, the ``category_ids`` and ``categories`` of its classes, the
renders' ``meta`` (``fov_deg``, ``render_size``: what inference needs to read gamma for
another camera), and what resuming needs (optimizer, step, RNG state, ``config``,
``fingerprint``). Reading one loads nothing of the training code.
"""

from __future__ import annotations

import random

import torch

from drwlc.core.errors import InputError
from drwlc.training.checkpoint import read_checkpoint

CHECKPOINT_FORMAT = "drwlc-detr-dr/1"
# learn.model keys of the binned pose head, removed (docs/experiments.md, "The binned viewpoint
# head"): a regression's checkpoint written before the removal still carries them.
REMOVED_MODEL_KEYS = ("pose_head", "theta_bins", "phi_bins", "bin_sigma", "bin_logit_scale", "bin_feature_grad",
                      "hypotheses")


def read_model_checkpoint(path, map_location="cpu") -> dict:
    """A DETR-DR checkpoint (learn's or check's), its ``model_config`` as `current_model_config`
    reads it; InputError if missing, unreadable or not one."""
    state = read_checkpoint(path, CHECKPOINT_FORMAT, "DETR-DR checkpoint", map_location)
    return {**state, "model_config": current_model_config(state["model_config"], path)}


def current_model_config(config: dict, path) -> dict:
    """A saved model config (a checkpoint's or an ONNX export's) without the removed keys, which
    with ``pose_head: regress`` only restate the regression this code builds (so its weights load);
    InputError naming `path` for a model of the removed bins head, whose weights are of another shape."""
    if config.get("pose_head", "regress") != "regress":
        raise InputError(f"{path}: was trained with the removed {config['pose_head']} pose head "
                         "(learn.model.pose_head, removed in issue 51: docs/experiments.md measured it worse); "
                         "retrain it")
    return {k: v for k, v in config.items() if k not in REMOVED_MODEL_KEYS}


def checkpoint_state(model, optimizer, step: int, categories: list, category_ids, config: dict,
                     fingerprint: str, meta: dict | None, **extra) -> dict:
    """What a DETR-DR checkpoint holds (`extra` adds a stage's own keys)."""
    return {"format": CHECKPOINT_FORMAT, "model": model.state_dict(), "optimizer": optimizer.state_dict(),
            "step": step, "rng": {"torch": torch.get_rng_state(), "python": random.getstate()},
            "model_config": model.config, "category_ids": list(category_ids), "categories": categories,
            "config": config, "fingerprint": fingerprint, "meta": dict(meta or {}), **extra}


def restore_rng(state: dict) -> None:
    """Put torch's and Python's random state back as the checkpoint saved them."""
    torch.set_rng_state(state["rng"]["torch"].cpu())
    random.setstate(_as_python_state(state["rng"]["python"]))


def _as_python_state(state):
    """random.setstate wants tuples; a checkpoint may hold them as lists."""
    if isinstance(state, list):
        return tuple(_as_python_state(s) for s in state)
    return state


def load_weights(model, state: dict, path) -> None:
    """The checkpoint's weights into `model` (built from its ``model_config``); InputError naming the
    file when they do not fit."""
    try:
        model.load_state_dict(state["model"])
    except RuntimeError:
        raise InputError(f"{path}: its weights do not fit its model config") from None
