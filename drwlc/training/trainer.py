"""The one training loop: learn, check, nerf_fit and crop_pose each fill in a `Task`.

As DETR's engine.py and main.py: a stage builds its model, optimizer, data and loss from its
params into a `Task`, says how to run it in a `Loop`, resumes it with `resume` (the one policy
of `drwlc.training.checkpoint`) and `fit` runs the steps. Each step seeds torch from
(seed, step, rank) when the loop has a seed (dropout), sets the scheduled rates, asks the task
for the step's loss terms, takes a guarded optimiser step (`drwlc.training.step`), logs the
process means of the terms and, when one is due, writes the task's checkpoint (main process).
How it executes (device, threads, prefetch) comes from `Context.execution` alone.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Protocol

import torch

from drwlc.core.config import to_dict
from drwlc.training.checkpoint import resume_state, save_checkpoint
from drwlc.training.dist import Context, step_seed
from drwlc.training.prefetch import prefetch
from drwlc.training.schedule import Schedule
from drwlc.training.step import optimiser_step


class Task(Protocol):
    """What a stage fills in: its model, optimizer, batches, loss and checkpoint."""

    keys: tuple[str, ...]                # the loss terms logged, "loss" (what is minimised) first
    model: torch.nn.Module               # what trains (DDP's wrapper under torchrun)
    optimizer: torch.optim.Optimizer
    params: list                         # what is clipped and checked, in the order the norm adds them

    def batches(self, start: int) -> Iterable:
        """The batches of steps `start`, `start` + 1, ..., each a function of its step alone."""

    def losses(self, step: int, batch) -> dict[str, torch.Tensor]:
        """The terms of step `step` (0-based) on `batch`, the minimised sum under "loss"."""

    def state(self, done: int) -> dict:
        """The checkpoint after `done` steps, when the loop writes one (asked of every process:
        it may gather from them)."""


@dataclass(frozen=True)
class Loop:
    """How a task's steps run: the schedule, when to stop and checkpoint, the step's guard."""

    stage: str                          # names the run in messages
    schedule: Schedule
    base_rates: tuple                   # each parameter group's base learning rate
    stop: int                           # the step to stop after (the schedule may run longer)
    checkpoint: Path | None = None      # where the task's state is written (None: nowhere)
    checkpoint_every: int = 1
    save_last: bool = True              # a checkpoint after step `stop` too
    grad_clip: float = 0.0              # max gradient norm (0: no clipping)
    seed: int | None = None             # torch's seed each step, with the step and rank (None: not reseeded)
    after: str = "nothing was written"  # ends the message of a non-finite loss
    ahead: Callable[[int], bool] = lambda step: True  # may step `step`'s batch be drawn during the step before

    def checkpoint_due(self, done: int) -> bool:
        if self.checkpoint is None:
            return False
        return self.save_last if done == self.stop else done % self.checkpoint_every == 0


def seed_all(seed: int) -> None:
    """Seed torch's and Python's global generators (model initialisation; a checkpoint keeps Python's)."""
    torch.manual_seed(seed)
    random.seed(seed)


def resume(path, formats, cfg, fingerprint: str, section: str, ctx: Context, data: str,
           finished: bool = True) -> dict | None:
    """The checkpoint at `path` when a run of the stage config `cfg` (with ``steps`` and
    ``EXECUTION``) continues it, else None (`drwlc.training.checkpoint.resume_state`)."""
    if path is None:
        return None
    return resume_state(path, formats, to_dict(cfg), fingerprint, cfg.steps, section, cfg.EXECUTION, data=data,
                        announce=ctx.main, map_location=ctx.device, finished=finished)


def fit(task: Task, loop: Loop, ctx: Context, start: int, logger) -> int:
    """Train `task` from step `start` until `loop.stop`; returns the step reached.

    `logger.step(done, values, lr)` gets each step's process means of `task.keys` (0 for a term
    the task did not compute); `logger.close(step)` is called at the end, also on an error.
    """
    step = start
    if step >= loop.stop:
        logger.close(step)
        return step
    zero = torch.zeros((), device=ctx.device)
    task.model.train()
    batches = prefetch(task.batches(start), start, ahead=loop.ahead, enabled=ctx.execution.prefetch)
    try:
        for batch in batches:
            if loop.seed is not None:
                torch.manual_seed(step_seed(loop.seed, step, ctx.rank))
            lr = loop.schedule.apply(task.optimizer, loop.base_rates, step)
            losses = task.losses(step, batch)
            values = ctx.all_mean(torch.stack([losses.get(k, zero).detach().float() for k in task.keys]))
            optimiser_step(losses["loss"], task.optimizer, task.params, loop.grad_clip,
                           dict(zip(task.keys, values.tolist())), loop.stage, step + 1, loop.after)
            step += 1
            logger.step(step, values.cpu(), lr)
            if loop.checkpoint_due(step):
                state = task.state(step)
                if ctx.main:
                    save_checkpoint(loop.checkpoint, state)
            if step >= loop.stop:
                break
    finally:
        batches.close()
        logger.close(step)
    return step
