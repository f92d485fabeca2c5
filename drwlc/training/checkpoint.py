"""Checkpoints: one atomic writer, one format-checked reader, one resume policy.

Every training stage (learn, check, nerf_fit) writes a dict with at least

* ``format``: what wrote it (e.g. ``drwlc-detr-dr/1``), checked on reading;
* ``step``: the steps done;
* ``config``: the stage's parameters as plain values;
* ``fingerprint``: a hash of what the run learns from (labels, starting weights, capture).

The resume policy (`resume_reason`) is the same for every stage: a checkpoint is continued
when it was written with the same parameters, up to the ones that only change how a run
executes (device, threads, intervals; not `steps`, which the schedules depend on), from the
same data (the fingerprint), and it has not gone past this run's `steps`. Otherwise the run
starts from scratch and says why, in one line.

The resume cache serves an interrupted stage run only: a stage removes it once its outputs are
written (`clear_resume`), and discards a cache that holds a finished run (`discard_finished`),
so `dvc repro -f` trains again and writes every output.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import shutil
import sys
from pathlib import Path

import torch

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_write_bytes


class _UnsharedPickler(pickle.Pickler):
    """A pickler without memo: equal states give equal bytes whatever objects they share
    (a resumed run's optimizer holds other float objects than an uninterrupted one's)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.fast = True  # no memo; checkpoints hold no cycles


class _canonical_pickle:  # what torch.save uses of a pickle module
    __name__ = "drwlc_canonical_pickle"
    Pickler = _UnsharedPickler
    dump = staticmethod(pickle.dump)


def save_checkpoint(path: str | os.PathLike, state: dict) -> None:
    """torch.save `state` to `path` atomically (a temporary file, then a rename); the same
    state gives the same bytes in every run."""
    buf = io.BytesIO()
    torch.save(state, buf, pickle_module=_canonical_pickle)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | os.PathLike, formats, what: str = "checkpoint", map_location="cpu") -> dict:
    """A checkpoint dict whose ``format`` is one of `formats` (a string or a tuple of them);
    InputError if the file is missing, unreadable or of another format."""
    path = Path(path)
    formats = (formats,) if isinstance(formats, str) else tuple(formats)
    if not path.is_file():
        raise InputError(f"{path}: {what} not found")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises many types for a damaged file
        raise InputError(f"{path}: not a readable {what} ({type(e).__name__}: {str(e).splitlines()[0]})") from None
    if not isinstance(state, dict) or state.get("format") not in formats:
        raise InputError(f"{path}: not a {what} (format {' or '.join(formats)})")
    return state


def first_difference(old, new, prefix: str) -> str | None:
    """`prefix.key=old (now new)` for the first parameter that differs, or None."""
    if isinstance(new, dict) and isinstance(old, dict):
        for key, value in new.items():
            found = first_difference(old.get(key), value, f"{prefix}.{key}")
            if found:
                return found
        return None
    return None if old == new else f"{prefix}={old!r} (now {new!r})"


def resume_reason(state: dict, config: dict, fingerprint: str, steps: int, section: str,
                  execution_keys, data: str = "other training data") -> str | None:
    """Why `state` cannot be continued by a run of `config` on data `fingerprint` for `steps`
    steps, or None when it can (see the module docstring). `section` names the parameters in
    the reason (e.g. "learn"); `data` says what differs when the fingerprint does."""
    old = dict(state.get("config") or {})
    new = {k: v for k, v in config.items() if k not in execution_keys}
    found = first_difference({k: old.get(k) for k in new}, new, section)
    if found:
        return found
    if state.get("fingerprint") != fingerprint:
        return data
    if int(state.get("step", 0)) > steps:
        return f"{int(state['step'])} steps (now {section}.steps={steps})"
    return None


def resume_state(path, formats, config: dict, fingerprint: str, steps: int, section: str, execution_keys,
                 data: str = "other training data", announce: bool = True, map_location="cpu",
                 finished: bool = True) -> dict | None:
    """The checkpoint at `path` when this run continues it under the resume policy, else None.

    When there is a checkpoint that is not continued (other parameters or data, a longer run,
    a finished run when not `finished`, or a file that does not read), the reason is printed
    (if `announce`) and the run starts from scratch; the file is left for the new run to overwrite.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        state = read_checkpoint(path, formats, map_location=map_location)
        reason = resume_reason(state, config, fingerprint, steps, section, execution_keys, data)
        if reason is None and not finished and int(state.get("step", 0)) >= steps:
            reason = f"all {steps} steps (a finished run: this one trains again)"
    except InputError as e:
        state, reason = None, f"a file that does not read back ({e})"
    if reason is None:
        return state
    if announce:
        print(f"{section}: {path} was trained with {reason}; training from scratch", file=sys.stderr)
    return None


def discard_finished(path, formats, steps: int, section: str, announce: bool = True) -> None:
    """Remove the checkpoint at `path` when it holds a finished run (`steps` or more steps):
    a stage run always trains, so a forced re-run writes its curves and metrics again."""
    path = Path(path)
    if not path.is_file():
        return
    try:
        done = int(read_checkpoint(path, formats).get("step", 0))
    except InputError:
        return  # `resume_state` says why it does not read, and trains from scratch
    if done >= steps:
        if announce:
            print(f"{section}: {path} holds a finished run ({done} steps); training again", file=sys.stderr)
        path.unlink(missing_ok=True)


def clear_resume(resume_dir) -> None:
    """Remove a stage's resume folder once its outputs are written: no finished run is resumed."""
    if resume_dir is not None:
        shutil.rmtree(resume_dir, ignore_errors=True)


def weights_fingerprint(model: torch.nn.Module) -> str:
    """SHA-256 of a model's parameters and buffers, to compare runs and processes."""
    h = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def json_fingerprint(obj) -> str:
    """SHA-256 of a JSON-able object (keys sorted)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()
