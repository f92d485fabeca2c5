"""The convolution blocks DETR-DR's backbone and the crop pose model's CoordNet are built of.

GroupNorm rather than BatchNorm keeps a network independent of the batch size and of how a
batch is split across DistributedDataParallel processes.
"""

from __future__ import annotations

import torch
from torch import nn


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm over `channels` in the most groups of 8, 4, 2, 1 that divide them."""
    groups = next(g for g in (8, 4, 2, 1) if channels % g == 0)
    return nn.GroupNorm(groups, channels)


class ConvStage(nn.Module):
    """Conv(stride 2) - GN - ReLU - Conv - GN - ReLU."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, 3, stride=2, padding=1, bias=False),
            group_norm(out_channels), nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, 3, padding=1, bias=False),
            group_norm(out_channels), nn.ReLU(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C_out, ceil(H/2), ceil(W/2))."""
        return self.body(x)
