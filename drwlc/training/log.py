"""Training curves and progress: window means of the loss terms to dvclive and a tqdm bar.

Only the main process logs. dvclive writes the curves that dvc.yaml declares as plots; the
bar shows the latest window's terms as it goes.
"""

from __future__ import annotations

import torch


class Logger:
    """Window means of the loss terms `keys` every `log_every` steps (and at the last step,
    so a short run still has a curve), optionally per-epoch means too."""

    def __init__(self, keys, live_dir, start: int, total: int, progress: bool, desc: str,
                 main: bool = True, resumed: bool = False):
        self.main = main
        self.keys = tuple(keys)
        self.total = total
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

    def step(self, step: int, values: torch.Tensor, lr: float, log_every: int,
             end_of_epoch: int | None = None) -> None:
        """values: (len(keys),) process means of this step's terms (0 for unused terms)."""
        self.window.append(values)
        self.epoch_sum = values if self.epoch_sum is None else self.epoch_sum + values
        self.epoch_n += 1
        if self.bar is not None:
            self.bar.update(1)
        if step % log_every == 0 or end_of_epoch is not None or step == self.total:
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
