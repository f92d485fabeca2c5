"""The models an evaluation names: ``name=checkpoint[,name=checkpoint...]``, loaded."""

from __future__ import annotations

from pathlib import Path

from drwlc.core.errors import InputError


def model_paths(spec: str) -> dict[str, str]:
    """{name: checkpoint} of ``learn=data/learn/model.pt,check=data/check/model.pt``."""
    try:
        return dict(item.split("=", 1) for item in spec.split(","))
    except ValueError:
        raise InputError(f"--models={spec!r} must be name=checkpoint[,name=checkpoint...]") from None


def load_models(models: dict) -> dict:
    """{name: the loaded DETR-DR} of `models` ({name: checkpoint}); InputError naming a missing one."""
    from drwlc.detr.inference import load_model

    for name, path in models.items():
        if not Path(path).is_file():
            raise InputError(f"{path}: the {name} model is missing (run the {name} stage)")
    return {name: load_model(path) for name, path in models.items()}
