"""Training curves and progress: window means of the loss terms and a tqdm bar.

`Logger` writes them to dvclive as the run goes (learn, check; only the main process logs):
the curves that dvc.yaml declares as plots. `Curve` keeps them in memory for `write_curve`
after the run (crop_pose). The bar shows the latest window's terms as it goes.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch


class Logger:
    """Window means of the loss terms `keys` every `log_every` steps (and at the last step,
    so a short run still has a curve), and per-epoch means at the steps where `epoch_of(step)`
    gives the epoch that ended (None elsewhere)."""

    def __init__(self, keys, live_dir, start: int, total: int, progress: bool, desc: str, log_every: int,
                 main: bool = True, resumed: bool = False, epoch_of: Callable[[int], int | None] | None = None):
        self.main = main
        self.keys = tuple(keys)
        self.total = total
        self.log_every = log_every
        self.epoch_of = epoch_of
        self.live = None
        self.window: list[torch.Tensor] = []
        self.epoch_sum, self.epoch_n = None, 0
        self.last: dict = {}
        if self.main and live_dir is not None:
            from dvclive import Live
            # No log_params: the parameters are params.yaml's (and the checkpoint's), and a
            # second copy in the live folder would be an undeclared stage output.
            self.live = Live(dir=str(live_dir), resume=resumed, save_dvc_exp=False, dvcyaml=None)
        self.bar = None
        if self.main and progress:
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=start, desc=desc, unit="step", dynamic_ncols=True,
                            mininterval=1.0)

    def step(self, step: int, values: torch.Tensor, lr: float) -> None:
        """values: (len(keys),) process means of this step's terms (0 for unused terms)."""
        end_of_epoch = self.epoch_of(step) if self.epoch_of is not None else None
        self.window.append(values)
        self.epoch_sum = values if self.epoch_sum is None else self.epoch_sum + values
        self.epoch_n += 1
        if self.bar is not None:
            self.bar.update(1)
        if step % self.log_every == 0 or end_of_epoch is not None or step == self.total:
            mean = torch.stack(self.window).mean(0).tolist()
            self.window = []
            self.last = {k: v for k, v in zip(self.keys, mean)}
            if self.bar is not None:
                self.bar.set_postfix({k: f"{v:.3f}" for k, v in self.last.items() if v}, refresh=False)
            if self.live is not None:
                self.live.step = step
                for k, v in self.last.items():
                    self.live.log_metric(f"train/{k}", v)
                self.live.log_metric("train/lr", lr)
                if end_of_epoch is not None:
                    epoch_mean = (self.epoch_sum / self.epoch_n).tolist()
                    for k, v in zip(self.keys, epoch_mean):
                        self.live.log_metric(f"epoch/{k}", v)
                    self.live.log_metric("epoch/epoch", end_of_epoch)
                self.live.next_step()
        if end_of_epoch is not None:
            self.epoch_sum, self.epoch_n = None, 0

    def close(self, step: int) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.live is not None:
            self.live.summary["step"] = step
            self.live.end()


class Curve:
    """Rows {step, lr, <key>: window mean} of the loss terms `keys` every `log_every` steps and
    at the last, kept in `rows` for `write_curve` (means in float64 of the steps' values)."""

    def __init__(self, keys, total: int, log_every: int, progress: bool, desc: str):
        from tqdm import tqdm

        self.keys, self.total, self.log_every = tuple(keys), total, log_every
        self.rows: list[dict] = []
        self.window: list[list[float]] = []
        self.bar = tqdm(total=total, desc=desc, unit="step", disable=not progress, mininterval=1.0)

    def step(self, step: int, values: torch.Tensor, lr: float) -> None:
        self.window.append(values.tolist())
        self.bar.update(1)
        if step % self.log_every == 0 or step == self.total:
            mean = np.mean(self.window, 0)
            self.window = []
            self.rows.append({"step": step, "lr": lr, **dict(zip(self.keys, mean.tolist()))})
            self.bar.set_postfix({k: f"{v:.3f}" for k, v in zip(self.keys, mean)}, refresh=False)

    def close(self, step: int) -> None:
        self.bar.close()


def write_curve(history: list[dict], live_dir) -> None:
    """Log a finished run's curve, rows {step, <metric>: value...}, with dvclive into `live_dir`
    (under train/<metric>). For loops that must not import dvclive while they run (it imports
    dvc, which slowed nerf_fit's steps several-fold on 2 cores)."""
    from dvclive import Live

    live = Live(dir=str(live_dir), resume=False, dvcyaml=None, save_dvc_exp=False, report=None)
    for row in history:
        live.step = int(row["step"])
        for key, value in row.items():
            if key != "step":
                live.log_metric(f"train/{key}", float(value))
        live.next_step()
    live.end()
