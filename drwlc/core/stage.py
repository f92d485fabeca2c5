"""What every stage script shares: its arguments, its params section, one-line errors with exit 2.

A stage script (`stages/<stage>.py`) is three lines of work: `stage_arguments` parses the
paths dvc.yaml's `cmd:` gives it (each one a required option, so the paths live in dvc.yaml
alone), `load_config` reads and checks its params.yaml section (`drwlc.core.config`), and one
``run_<stage>`` call in the library does the rest. `run_stage(main)` turns an `InputError`
anywhere below into its one-line message on stderr and exit status 2, with no traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Callable, NoReturn, Sequence

# OpenMP reads this when torch loads, so it is set before anything here imports torch: idle
# threads sleep rather than spin. With a neighbour busy on one of the two cores, 2 spinning
# torch threads made a learn step 6.4x slower than 1 thread, sleeping ones 3.5x (docs/experiments.md).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from drwlc.core.config import from_params  # noqa: E402
from drwlc.core.errors import InputError  # noqa: E402
from drwlc.core.io import load_params  # noqa: E402

PARAMS = "params.yaml"  # DVC's parameters file


def run_stage(main: Callable[[Sequence[str] | None], int | None],
              argv: Sequence[str] | None = None) -> NoReturn:
    """Run `main(argv)`; exit 2 with the one-line message on InputError, else its status."""
    try:
        status = main(argv)
    except InputError as e:
        print(" ".join(str(e).split()) or type(e).__name__, file=sys.stderr)
        raise SystemExit(2) from None
    raise SystemExit(int(status or 0))


def stage_arguments(doc: str, *paths: str, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """`--params` (default params.yaml), one required `--<path>` option a name of `paths`
    (underscores become dashes), and `--no-progress`; the parsed namespace."""
    ap = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    ap.add_argument("--params", default=PARAMS, help="the parameters file")
    for name in paths:
        ap.add_argument(f"--{name.replace('_', '-')}", dest=name, required=True, metavar="PATH")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    return ap.parse_args(argv)


def load_config(params_path: str, name: str, cls):
    """The `name` section of the parameters file as a checked `cls` (`drwlc.core.config.from_params`)."""
    return from_params(cls, load_params(params_path).get(name), name, file=str(params_path), strict=True)
