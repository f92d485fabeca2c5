"""What learn and check share of their training task (`drwlc.training.trainer.Task`): DETR-DR
and its optimizer, a step's loss as the criterion's weighted terms on the model's outputs.

`criterion(outputs, targets)` returns a dict of weighted terms with their sum under ``loss``;
the batches are (images (B, 3, S, S), targets) for consecutive steps.
"""

from __future__ import annotations

import torch

from drwlc.detr.model import DETRDR


class DetrTask:
    """`model` (its DDP wrapper `net` under torchrun) trained by `optimizer` on `criterion`'s
    terms `keys`; a stage adds its batches and checkpoint."""

    def __init__(self, model: DETRDR, net: torch.nn.Module, criterion, optimizer, keys, device):
        self.detr, self.model, self.criterion, self.optimizer = model, net, criterion, optimizer
        self.keys, self.device = tuple(keys), device
        self.params = list(net.parameters())

    def losses(self, step: int, batch) -> dict[str, torch.Tensor]:
        images, targets = batch
        return self.criterion(self.model(images.to(self.device)), targets)
