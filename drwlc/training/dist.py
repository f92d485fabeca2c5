"""Where a training process runs: rank, world size, device and CPU threads (torchrun-aware)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
from torch import distributed as dist

from drwlc.core.errors import InputError
from drwlc.core.machine import STAGE_THREADS, machine

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(pref: str, local_rank: int = 0, where: str = "device") -> torch.device:
    """`auto` takes CUDA where present, else the CPU; `cuda` without CUDA is an InputError."""
    if pref == "cpu" or (pref == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise InputError(f"params.yaml: {where}=cuda but no CUDA device is available")
    return torch.device("cuda", local_rank % torch.cuda.device_count())


@dataclass(frozen=True)
class Execution:
    """How a run executes, not what it learns: `Execution.of` is the one place a trainer reads it.

    device and nproc are the stage's params (another process count is another float order);
    one torch thread a process and the prefetch are the machine's (`drwlc.core.machine`)."""

    device: str = "cpu"
    nproc: int = 1           # processes under torchrun
    threads: int = STAGE_THREADS  # torch CPU threads a process
    prefetch: bool = False   # the next step's batch drawn on a second thread (`drwlc.training.prefetch`)

    @classmethod
    def of(cls, cfg) -> "Execution":
        """A stage config's device and processes, with this machine's prefetch for them."""
        nproc = getattr(cfg, "nproc", 1)
        return cls(device=getattr(cfg, "device", "cpu"), nproc=nproc, prefetch=machine().prefetch_for(nproc))


class Context:
    """This process under torchrun (or alone), run as `execution` says: use as a context manager
    around training.

    Entering sets torch's CPU threads (``execution.threads``) and joins the process group (gloo
    on CPU, nccl on GPU); leaving restores the threads and leaves the group. `where` names the
    device knob in an error.
    """

    def __init__(self, execution: Execution, where: str = "device"):
        self.execution = execution
        self.threads = execution.threads
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.device = resolve_device(execution.device, self.local_rank, where)
        self.distributed = self.world > 1

    def __enter__(self) -> "Context":
        self._threads_before = torch.get_num_threads()
        torch.set_num_threads(self.threads)
        if self.distributed and not dist.is_initialized():
            if self.device.type == "cuda":
                torch.cuda.set_device(self.device)
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        return self

    def __exit__(self, *exc) -> None:
        torch.set_num_threads(self._threads_before)
        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()

    @property
    def main(self) -> bool:
        return self.rank == 0

    def parallel(self, model: torch.nn.Module, find_unused: bool) -> torch.nn.Module:
        """`model` wrapped in DistributedDataParallel under torchrun (itself alone)."""
        if not self.distributed:
            return model
        from torch.nn.parallel import DistributedDataParallel

        return DistributedDataParallel(model, device_ids=[self.device.index] if self.device.type == "cuda" else None,
                                       find_unused_parameters=find_unused)

    def all_mean(self, x: torch.Tensor) -> torch.Tensor:
        """The mean of `x` over the processes (x itself when alone)."""
        if self.distributed:
            x = x.clone()
            dist.all_reduce(x)
            x /= self.world
        return x

    def all_gather_object(self, obj) -> list:
        """[obj of process 0, obj of process 1, ...] (picklable objects; [obj] when alone)."""
        if not self.distributed:
            return [obj]
        out = [None] * self.world
        dist.all_gather_object(out, obj)
        return out

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()


def step_seed(seed: int, step: int, rank: int) -> int:
    """The torch seed of one training step in one process (dropout draws)."""
    return int(np.random.SeedSequence([seed, step, rank]).generate_state(1)[0])


def to_device(target: dict, device) -> dict:
    """A target dict with its tensors on `device` (other values as they are)."""
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in target.items()}
