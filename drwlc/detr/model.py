"""DETR-DR: DETR with a viewpoint head.

Per object query the network predicts class logits over K classes plus "no object",
a box as normalised (cx, cy, w, h) through a sigmoid, and a raw pose vector that
`drwlc.detr.pose` turns into (theta, phi, gamma). Images enter as floats in [0, 1];
the network standardises them itself, so callers never need to know its statistics.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from drwlc.detr import pose as pose_code
from drwlc.detr.backbone import Backbone
from drwlc.detr.position_encoding import PositionEmbeddingSine
from drwlc.detr.transformer import Transformer

# Model defaults (about 1.9 M parameters); the learn stage's sizes are DEFAULT_CONFIG in drwlc.detr.train.
MODEL_DEFAULTS = {
    "input_size": 96,            # square network input in pixels (a multiple of the stride)
    "channels": [32, 64, 128, 256],
    "d_model": 128,
    "nhead": 8,
    "enc_layers": 2,
    "dec_layers": 2,
    "ffn_dim": 512,
    "dropout": 0.1,
    "num_queries": 8,
    "num_classes": 1,
    "gamma_ref": 1.3,            # reference distance of the pose code (the rig radius)
}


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
    """Backbone + transformer + class, box and pose heads; `config` rebuilds it."""

    def __init__(self, input_size: int = 96, channels: Sequence[int] = (32, 64, 128, 256),
                 d_model: int = 128, nhead: int = 8, enc_layers: int = 2, dec_layers: int = 2,
                 ffn_dim: int = 512, dropout: float = 0.1, num_queries: int = 8,
                 num_classes: int = 1, gamma_ref: float = 1.3):
        super().__init__()
        self.config = {"input_size": int(input_size), "channels": [int(c) for c in channels],
                       "d_model": int(d_model), "nhead": int(nhead), "enc_layers": int(enc_layers),
                       "dec_layers": int(dec_layers), "ffn_dim": int(ffn_dim), "dropout": float(dropout),
                       "num_queries": int(num_queries), "num_classes": int(num_classes),
                       "gamma_ref": float(gamma_ref)}
        self.num_classes = num_classes
        self.gamma_ref = float(gamma_ref)
        self.backbone = Backbone(channels)
        self.input_proj = nn.Conv2d(self.backbone.num_channels, d_model, 1)
        self.position = PositionEmbeddingSine(d_model)
        self.transformer = Transformer(d_model, nhead, enc_layers, dec_layers, ffn_dim, dropout)
        self.query_embed = nn.Embedding(num_queries, d_model)
        self.class_head = nn.Linear(d_model, num_classes + 1)
        self.box_head = MLP(d_model, d_model, 4, 3)
        self.pose_head = MLP(d_model, d_model, 4, 3)
        self.register_buffer("pixel_mean", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1), persistent=False)

    @classmethod
    def from_config(cls, config: dict) -> "DETRDR":
        return cls(**{**MODEL_DEFAULTS, **config})

    def forward(self, images: torch.Tensor) -> dict:
        """images (B, 3, H, W) in [0, 1] -> dict of per-query predictions:

        * pred_logits (B, Q, K + 1): class logits, the last one "no object";
        * pred_boxes (B, Q, 4): normalised (cx, cy, w, h) in (0, 1);
        * pred_pose (B, Q, 4): raw pose outputs (see `drwlc.detr.pose.raw_to_pose`);
        * aux_outputs: the same three for each earlier decoder layer (a list of dicts).
        """
        x = (images - self.pixel_mean) / self.pixel_std
        features = self.input_proj(self.backbone(x))
        pos = self.position(features)
        hs = self.transformer(features, pos, self.query_embed.weight)  # (L, B, Q, d)
        logits, boxes, poses = self.class_head(hs), self.box_head(hs).sigmoid(), self.pose_head(hs)
        layers = [{"pred_logits": a, "pred_boxes": b, "pred_pose": c}
                  for a, b, c in zip(logits, boxes, poses)]
        return {**layers[-1], "aux_outputs": layers[:-1]}

    def decode_pose(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw pose outputs (..., 4) -> (theta deg, phi deg, gamma) (..., 3)."""
        return pose_code.raw_to_pose(raw, self.gamma_ref)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
