"""Machine settings: how a stage uses this machine's cores, never what it computes.

They are not params (params.yaml is what a run computes, and DVC re-runs a stage when one
changes); they come from the environment or an untracked `machine.yaml` beside params.yaml:

    DRWLC_WORKERS=4 drwlc repro        # or machine.yaml:  workers: 4
    DRWLC_PREFETCH=off dvc repro       #                   prefetch: off

* ``workers`` (default: this process's cores): processes a stage forks for independent items,
  whole items each (the test sets, watch's render batches, label_boxes' audit, detection and
  refinement of the evaluation sets). Any count gives the same bytes.
* ``prefetch`` (auto | on | off, default auto): learn and check draw the next batch on a second
  thread, the same batches in the same order; auto: on where the stage's processes leave a core.

tests/test_pipeline.py re-runs stages at other machine settings and finds the same outputs.
torch runs one thread a process in every stage (`STAGE_THREADS`): another count changes the
order of floating-point sums, so every model after it (docs/experiments.md, "Threads"); the
processes are the parallelism.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from drwlc.core.errors import InputError

MACHINE_FILE = "machine.yaml"
PREFETCH = ("auto", "on", "off")
STAGE_THREADS = 1


@dataclass(frozen=True)
class Machine:
    """This machine's settings (see the module docstring)."""

    workers: int
    prefetch: str = "auto"

    def prefetch_for(self, processes: int = 1) -> bool:
        """Whether a stage running `processes` training processes draws its next batch on a thread."""
        if self.prefetch != "auto":
            return self.prefetch == "on"
        return processes < cores()


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def machine(root: str | Path = ".") -> Machine:
    """The machine settings: `DRWLC_WORKERS` / `DRWLC_PREFETCH`, else `root`/machine.yaml, else the defaults."""
    values = _file(Path(root) / MACHINE_FILE)
    for key in ("workers", "prefetch"):
        env = os.environ.get(f"DRWLC_{key.upper()}")
        if env is not None and env.strip():
            values[key] = (env.strip(), f"DRWLC_{key.upper()}")
    workers, where = values.get("workers", (cores(), None))
    prefetch, pwhere = values.get("prefetch", ("auto", None))
    return Machine(_workers(workers, where), _prefetch(prefetch, pwhere))


def _file(path: Path) -> dict:
    if not path.is_file():
        return {}
    import yaml

    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise InputError(f"{path}: not valid YAML ({' '.join(str(e).split())})") from None
    if not isinstance(data, dict) or set(data) - {"workers", "prefetch"}:
        raise InputError(f"{path}: must be a mapping of workers and prefetch (got {data!r})")
    return {k: (v, f"{path}: {k}") for k, v in data.items()}


def _workers(value, where) -> int:
    try:
        n = int(value)
    except (TypeError, ValueError):
        n = 0
    if isinstance(value, bool) or str(n) != str(value).strip() or not 1 <= n <= 1024:
        raise InputError(f"{where}={value!r} must be an integer in [1, 1024]")
    return n


def _prefetch(value, where) -> str:
    text = {True: "on", False: "off"}.get(value, str(value).strip().lower())
    if text not in PREFETCH:
        raise InputError(f"{where}={value!r} must be one of {', '.join(PREFETCH)}")
    return text
