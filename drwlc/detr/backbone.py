"""A small CNN backbone trained from scratch (no pretrained weights).

Each stage halves the resolution: a strided 3x3 convolution then a 3x3 convolution,
each followed by GroupNorm and ReLU; n stages reach stride 2^n. The learn default has
three (stride 8): at its 64 px input that is an 8 x 8 feature map, where four stages'
4 x 4 map left the predicted boxes several pixels off (mean IoU 0.71 against 0.89
on the clean test set, both after 2000 training steps). GroupNorm rather
than BatchNorm keeps the network independent of the batch size and of how a batch
is split across DistributedDataParallel processes.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn


def _norm(channels: int) -> nn.GroupNorm:
    groups = next(g for g in (8, 4, 2, 1) if channels % g == 0)
    return nn.GroupNorm(groups, channels)


class ConvStage(nn.Module):
    """Conv(stride 2) - GN - ReLU - Conv - GN - ReLU."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, 3, stride=2, padding=1, bias=False),
            _norm(out_channels), nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, 3, padding=1, bias=False),
            _norm(out_channels), nn.ReLU(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C_out, ceil(H/2), ceil(W/2))."""
        return self.body(x)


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
