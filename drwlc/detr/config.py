"""The `learn` section of params.yaml: DETR-DR's model, loss, matcher, augmentation and training.

The defaults are params.yaml's (tests/test_config.py holds them to it), sized for the 2-core
CPU (DESIGN.md): a 64 px input (the 128 px renders are resampled once, with the
augmentation) to an 8 x 8 feature map (3 stages, stride 8), no dropout, a camera's look
(`drwlc.sim.effects`) on the clean renders, 4 queries (one object an image: fewer queries,
fewer duplicates), pose weighted 5 so the shared features learn the viewpoint alongside the
box instead of after it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

from drwlc.core.config import knob
from drwlc.detr.augment import AugmentConfig
from drwlc.detr.criterion import LOSS_TERMS
from drwlc.training.dist import DEVICES
from drwlc.training.schedule import steps_for_epochs

INF = math.inf


@dataclass(frozen=True)
class ModelConfig:
    """DETR-DR's architecture (about 1.3 M parameters at the defaults)."""

    input_size: int = knob(64, 16, 4096,
                           help="network input, px (a multiple of the stride); images are letterboxed to it")
    channels: list[int] = knob([32, 64, 128], items=(1, None), help="backbone stage widths (3 stages: stride 8)")
    d_model: int = knob(128, 4, None, help="transformer width")
    nhead: int = knob(8, 1, None, help="attention heads")
    enc_layers: int = knob(2, 0, None, help="encoder layers")
    dec_layers: int = knob(2, 1, None, help="decoder layers")
    ffn_dim: int = knob(512, 1, None, help="feed-forward width")
    dropout: float = knob(0.0, 0.0, 0.9, help="dropout in the transformer, [0, 1)")
    num_queries: int = knob(4, 1, None, help="object queries (one object an image: few)")
    num_classes: int = knob(1, 1, None, help="object classes (one object)", fixed=True)
    gamma_ref: float | None = knob(None, 1e-6, None,
                                   help="the pose code's reference distance; null: the labels' median gamma")

    @property
    def stride(self) -> int:
        return 2 ** len(self.channels)

    def validate(self, where) -> None:
        if not self.channels:
            raise where.error(f".channels={self.channels!r} must be a non-empty list of positive integers")
        if self.input_size % self.stride:
            raise where.error(f".input_size={self.input_size} must be a multiple of the backbone's stride "
                              f"{self.stride} (2 ^ len(channels))")
        if self.d_model % self.nhead or self.d_model % 4:
            raise where.error(f".d_model={self.d_model} must be a multiple of 4 and of nhead={self.nhead}")


@dataclass(frozen=True)
class LossConfig:
    """Weights of DETR-DR's set loss (`drwlc.detr.criterion`); a weight of 0 drops its term."""

    ce: float = knob(1.0, 0.0, None, help="class cross-entropy")
    bbox: float = knob(5.0, 0.0, None, help="box L1")
    giou: float = knob(2.0, 0.0, None, help="box generalised IoU")
    theta: float = knob(5.0, 0.0, None, help="azimuth (sin, cos) L1")
    phi: float = knob(5.0, 0.0, None, help="elevation L1")
    gamma: float = knob(2.0, 0.0, None, help="log distance L1")
    eos_coef: float = knob(0.1, 0.0, 1.0, help="weight of the \"no object\" class")
    aux: bool = knob(True, help="the loss on every decoder layer")
    # Scale of the pose gradient that reaches the shared layers (the pose head's own weights
    # train at full rate): the Kuka's unlearnable-at-first pose drowned its detection gradient.
    pose_feature_grad: float = knob(0.1, 0.0, 1.0, fixed=True,
                                    help="scale of the pose gradient into the shared layers until the gate opens")
    # Share of the steps over which that scale rises linearly to 1 (0: held all run, or with a
    # gate a jump to 1 when it opens): the detector takes off at a small scale, the pose then
    # gets the shared features it needs.
    pose_feature_grad_ramp: float = knob(0.2, 0.0, 1.0, fixed=True,
                                         help="share of the steps over which that scale then rises to 1")
    # Class loss (learn's logged window mean of the `ce` term) under which that ramp starts (0: no
    # gate, the ramp starts at step 0). The ramp then begins when the detector has taken off: early
    # on an object whose detector learns at once, late on one whose pose gradient would hold it.
    # It reads logged windows: a resumed run opens it where an uninterrupted one would when
    # checkpoint_every is a multiple of log_every (as by default), its windows then the same.
    pose_feature_grad_gate: float = knob(0.3, 0.0, None, fixed=True,
                                         help="class loss (window mean) under which the ramp starts (0: at step 0)")

    def weights(self) -> dict:
        return {k: getattr(self, k) for k in LOSS_TERMS}

    def validate(self, where) -> None:
        if not any(self.weights().values()):
            raise where.error(": every loss weight is 0")


@dataclass(frozen=True)
class MatcherConfig:
    """Costs of the Hungarian matching of queries to objects."""

    cost_class: float = knob(1.0, 0.0, None, help="class probability")
    cost_bbox: float = knob(5.0, 0.0, None, help="box L1")
    cost_giou: float = knob(2.0, 0.0, None, help="box generalised IoU")

    def validate(self, where) -> None:
        if not (self.cost_class or self.cost_bbox or self.cost_giou):
            raise where.error(": every matching cost is 0")


@dataclass(frozen=True)
class LearnConfig:
    """Learning: DETR-DR trained on the labelled watch renders."""

    seed: int = knob(0, 0, 2**31 - 1, help="seed of the initialisation, batches and augmentation")
    device: str = knob("auto", choices=DEVICES, help="auto | cpu | cuda")
    nproc: int = knob(2, 1, 256, help="processes (torchrun): both cores, 1.27x a step (docs/experiments.md)")
    model: ModelConfig = knob(ModelConfig(), help="DETR-DR's architecture")
    steps: int = knob(1500, 1, None, help="optimizer steps, when epochs is null")
    # Passes over the training images instead: steps = ceil(epochs x images / batch_size), so runs
    # on watch sets of different sizes train alike (Table 1); null: `steps` as given.
    epochs: float | None = knob(None, 1e-6, None,
                                help="passes over the renders instead: steps = ceil(epochs x views / batch_size)")
    batch_size: int = knob(32, 1, None, help="global batch, split across processes")
    lr: float = knob(5e-4, 0.0, None, help="AdamW's peak learning rate")
    lr_min_ratio: float = knob(0.05, 0.0, 1.0, help="final learning rate as a share of lr (cosine)")
    warmup_steps: int = knob(50, 0, None, help="linear warm-up steps")
    weight_decay: float = knob(1e-4, 0.0, None, help="AdamW's weight decay")
    grad_clip: float = knob(0.1, 0.0, None, help="gradient norm (0: none)")
    loss: LossConfig = knob(LossConfig(), help="weights of the loss terms")
    matcher: MatcherConfig = knob(MatcherConfig(), help="costs of matching queries to objects")
    augment: AugmentConfig = knob(AugmentConfig(),
                                  help="the paper's augmentation of the renders and a camera's look")
    checkpoint_every: int = knob(250, 1, None,
                                 help="steps between resumable checkpoints (.cache/learn, removed on success)")
    log_every: int = knob(10, 1, None, help="steps between curve points")

    # What changes how a run executes, not what it computes (`drwlc.training.checkpoint`).
    # Not `steps` or `epochs`: the schedule follows them, so a run of other steps is another run.
    EXECUTION: ClassVar[tuple] = ("device", "nproc", "checkpoint_every", "log_every")

    def steps_for(self, n_images: int) -> int:
        """The run's optimizer steps on `n_images` training images: `steps`, or with `epochs`
        set, `drwlc.training.schedule.steps_for_epochs` of them."""
        if self.epochs is None:
            return self.steps
        return steps_for_epochs(self.epochs, n_images, self.batch_size)

    def for_images(self, n_images: int) -> "LearnConfig":
        """This config with `steps` resolved for `n_images` training images (itself when
        `epochs` is null), so the schedule, the resume check and the checkpoint see the steps
        the run takes."""
        steps = self.steps_for(n_images)
        return self if steps == self.steps else replace(self, steps=steps)
