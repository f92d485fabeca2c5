"""The training loop learn and check share: model, criterion, batches and optimiser in; no config.

As DETR's engine: the caller builds everything from its params and hands over objects and
numbers. `criterion(outputs, targets)` returns a dict of weighted terms with their sum under
``loss``; `batches` yields (images (B, 3, S, S), targets) for consecutive steps.
"""

from __future__ import annotations

from typing import Callable, Iterable

import torch

from drwlc.training.dist import Context, step_seed
from drwlc.training.log import Logger
from drwlc.training.schedule import Schedule
from drwlc.training.step import optimiser_step


def train_steps(net, criterion, optimizer, batches: Iterable, schedule: Schedule, base_rates, ctx: Context,
                start: int, stop: int, seed: int, grad_clip: float, logger: Logger, log_every: int, stage: str,
                after: str, on_step: Callable[[int], None], epoch_of: Callable[[int], int | None] | None = None,
                before_step: Callable[[int], None] | None = None) -> int:
    """Train from step `start` until `stop`; returns the step reached.

    Each step seeds torch from (seed, step, rank) (dropout), sets the scheduled rate, runs a
    guarded optimiser step (`drwlc.training.step`), logs the process means of the terms
    `logger.keys` (0 for a term the criterion did not compute) and calls `on_step(step)`
    (where the caller checkpoints). `after` ends the message of a non-finite loss;
    `before_step(step)`, when given, runs before each step's loss (e.g. a loss weight's ramp).
    """
    step = start
    zero = torch.zeros((), device=ctx.device)
    net.train()
    for images, targets in batches:
        torch.manual_seed(step_seed(seed, step, ctx.rank))
        lr = schedule.apply(optimizer, base_rates, step)
        if before_step is not None:
            before_step(step)
        losses = criterion(net(images.to(ctx.device)), targets)
        values = ctx.all_mean(torch.stack([losses.get(k, zero).detach().float() for k in logger.keys]))
        optimiser_step(losses["loss"], optimizer, net.parameters(), grad_clip, dict(zip(logger.keys, values.tolist())),
                       stage, step + 1, after)
        step += 1
        logger.step(step, values.cpu(), lr, log_every, epoch_of(step) if epoch_of else None)
        on_step(step)
        if step >= stop:
            break
    return step
