"""A small CNN backbone trained from scratch (no pretrained weights).

Each stage (`drwlc.training.blocks.ConvStage`) halves the resolution: a strided 3x3
convolution then a 3x3 convolution, each followed by GroupNorm and ReLU; n stages reach
stride 2^n. The learn default has three (stride 8): at its 64 px input that is an 8 x 8
feature map, where four stages' 4 x 4 map left the predicted boxes several pixels off (mean
IoU 0.71 against 0.89 on the clean test set, both after 2000 training steps).
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from drwlc.training.blocks import ConvStage


class Backbone(nn.Module):
    """Stacked `ConvStage`s; `channels` gives each stage's width (n stages: stride 2^n)."""

    def __init__(self, channels: Sequence[int], in_channels: int = 3):
        super().__init__()
        widths = [in_channels, *channels]
        self.stages = nn.Sequential(*(ConvStage(a, b) for a, b in zip(widths[:-1], widths[1:])))
        self.num_channels = widths[-1]
        self.stride = 2 ** len(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) images -> (B, channels[-1], H/stride, W/stride) features."""
        return self.stages(x)
