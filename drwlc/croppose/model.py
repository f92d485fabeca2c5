"""CoordNet: a small encoder-decoder from a detection's crop to the object's visible mask and
its dense object coordinates (a U-Net without pretrained weights, built of DETR-DR's backbone
stages, `drwlc.training.blocks`).

The output is at half the input's resolution: a 64 px crop gives a 32 x 32 grid of
correspondences, hundreds of points for PnP, at a quarter of a full-resolution decoder's cost.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from drwlc.training.blocks import ConvStage, group_norm


def _conv(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, 3, padding=1, bias=False), group_norm(out_channels),
                         nn.ReLU(inplace=True))


class CoordNet(nn.Module):
    """Crop (B, 3, S, S) in [0, 1] -> mask logits (B, S/2, S/2) and coordinates (B, 3, S/2, S/2) in
    [-1, 1] (the object's frame, normalised by the model's `coord_centre` / `coord_scale`)."""

    def __init__(self, channels: Sequence[int] = (24, 48, 96, 128)):
        super().__init__()
        widths = [3, *channels]
        # Stage k halves the resolution: stage 0 reaches the output's grid (S/2).
        self.down = nn.ModuleList(ConvStage(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.up = nn.ModuleList(_conv(channels[k + 1] + channels[k], channels[k]) for k in range(len(channels) - 1))
        self.head = nn.Conv2d(channels[0], 4, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 3, S, S) -> (mask logits (B, S/2, S/2), coordinates (B, 3, S/2, S/2))."""
        x = (x - 0.5) / 0.25
        skips = []
        for stage in self.down:
            x = stage(x)
            skips.append(x)
        x = skips.pop()
        for k in reversed(range(len(self.up))):
            skip = skips[k]
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = self.up[k](torch.cat([x, skip], 1))
        out = self.head(x)
        return out[:, 0], torch.tanh(out[:, 1:])
