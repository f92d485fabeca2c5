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


def read_model_checkpoint(path, map_location="cpu") -> dict:
    """A DETR-DR checkpoint (learn's or check's); InputError if missing, unreadable or not one."""
    return read_checkpoint(path, CHECKPOINT_FORMAT, "DETR-DR checkpoint", map_location)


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
    file and the pose head when they do not fit, as when a checkpoint of one head type carries the
    params of the other (``learn.model.pose_head``, ``theta_bins``, ``phi_bins``)."""
    try:
        model.load_state_dict(state["model"])
    except RuntimeError:
        cfg = model.config
        head = cfg.get("pose_head", "regress")
        bins = f", theta_bins={cfg.get('theta_bins')}, phi_bins={cfg.get('phi_bins')}" if head == "bins" else ""
        raise InputError(f"{path}: its weights do not fit its model config learn.model.pose_head={head}{bins} "
                         "(a checkpoint of the other head type, or of other bin counts)") from None
