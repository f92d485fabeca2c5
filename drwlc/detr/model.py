"""DETR-DR: DETR with a viewpoint head.

Per object query the network predicts class logits over K classes plus "no object",
a box as normalised (cx, cy, w, h) through a sigmoid, and a raw pose vector that the
model's pose code (``model.pose_code``, `drwlc.detr.pose.RegressPose`) turns into
(theta, phi, gamma). Images enter as floats in [0, 1];
the network standardises them itself, so callers never need to know its statistics.
"""

from __future__ import annotations

import torch
from torch import nn

from drwlc.core.config import from_params, to_dict
from drwlc.core.errors import InputError
from drwlc.detr.backbone import Backbone
from drwlc.detr.config import ModelConfig
from drwlc.detr.pose import RegressPose
from drwlc.detr.position_encoding import PositionEmbeddingSine
from drwlc.detr.transformer import Transformer


class MLP(nn.Module):
    """`num_layers` linear layers with ReLU between them."""

    def __init__(self, in_dim: int, hidden_dim: int, out_dim: int, num_layers: int):
        super().__init__()
        dims = [in_dim] + [hidden_dim] * (num_layers - 1) + [out_dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(..., in_dim) -> (..., out_dim)."""
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = torch.relu(x)
        return x


class DETRDR(nn.Module):
    """Backbone + transformer + class, box and pose heads, built from a `ModelConfig`;
    ``model.config`` (plain values) rebuilds it with `from_config`."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.config = to_dict(cfg)
        self.num_classes = cfg.num_classes
        if cfg.gamma_ref is None:
            raise InputError("learn.model.gamma_ref is null: learn resolves it from its training labels "
                             "(drwlc.detr.train.with_gamma_ref); a model built without them needs a number")
        self.gamma_ref = float(cfg.gamma_ref)
        self.pose_code = RegressPose(self.gamma_ref)
        self.backbone = Backbone(cfg.channels)
        self.input_proj = nn.Conv2d(self.backbone.num_channels, cfg.d_model, 1)
        self.position = PositionEmbeddingSine(cfg.d_model)
        self.transformer = Transformer(cfg.d_model, cfg.nhead, cfg.enc_layers, cfg.dec_layers, cfg.ffn_dim,
                                       cfg.dropout)
        self.query_embed = nn.Embedding(cfg.num_queries, cfg.d_model)
        self.class_head = nn.Linear(cfg.d_model, cfg.num_classes + 1)
        self.box_head = MLP(cfg.d_model, cfg.d_model, 4, 3)
        self.pose_head = MLP(cfg.d_model, cfg.d_model, self.pose_code.dim, 3)
        # Training scales the pose gradient into the shared features (learn.loss.pose_feature_grad).
        self.pose_feature_grad = 1.0
        self.register_buffer("pixel_mean", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1), persistent=False)

    @classmethod
    def from_config(cls, config: dict | ModelConfig, where: str = "model") -> "DETRDR":
        """A model from a `ModelConfig` or its plain values (a checkpoint's ``model_config``, read by
        `drwlc.detr.checkpoint.current_model_config`; keys left out take the defaults)."""
        if not isinstance(config, ModelConfig):
            config = from_params(ModelConfig, config, where)
        return cls(config)

    def forward(self, images: torch.Tensor) -> dict:
        """images (B, 3, H, W) in [0, 1] -> dict of per-query predictions:

        * pred_logits (B, Q, K + 1): class logits, the last one "no object";
        * pred_boxes (B, Q, 4): normalised (cx, cy, w, h) in (0, 1);
        * pred_pose (B, Q, 4): raw pose outputs (``pose_code.dim``);
        * aux_outputs: the same three for each earlier decoder layer (a list of dicts).
        """
        x = (images - self.pixel_mean) / self.pixel_std
        features = self.input_proj(self.backbone(x))
        pos = self.position(features)
        hs = self.transformer(features, pos, self.query_embed.weight)  # (L, B, Q, d)
        pose_in = self._pose_features(hs)
        logits, boxes, poses = self.class_head(hs), self.box_head(hs).sigmoid(), self.pose_head(pose_in)
        layers = [{"pred_logits": a, "pred_boxes": b, "pred_pose": c}
                  for a, b, c in zip(logits, boxes, poses)]
        return {**layers[-1], "aux_outputs": layers[:-1]}

    def _pose_features(self, hs: torch.Tensor) -> torch.Tensor:
        """The decoder output the pose head reads: the same values, its gradient into the shared
        layers scaled by `pose_feature_grad` (0: detached)."""
        scale = self.pose_feature_grad
        if scale == 0:
            return hs.detach()
        if scale == 1:
            return hs
        frozen = hs.detach()
        return frozen + scale * (hs - frozen)

    def decode_pose(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw pose outputs (..., 4) -> (theta deg, phi deg, gamma) (..., 3)."""
        return self.pose_code.decode(raw)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
