"""One way to read a section of params.yaml: a frozen dataclass, checked by `from_params`.

A stage's knobs are the fields of a frozen dataclass, declared with `knob`, which carries the
range or the choices beside the default::

    @dataclass(frozen=True)
    class WatchConfig:
        strategy: str = knob("loop", choices=("loop", "helix", "random"))
        theta_step: float = knob(10.0, 1e-3, 360.0)
        size: int = knob(128, 8, 4096)
        gamma: float | None = knob(None, 1e-6, 1e6)      # None allowed: filled in later
        effects: CameraEffects = knob(CameraEffects(0.0, 0.0, 0.0, 0.0))  # a nested section

`from_params(WatchConfig, params["watch"], "watch")` then

* rejects a key the dataclass does not have, naming it, the section and the known keys;
* checks each value against its annotation (int, float, bool, str, list, None where the
  annotation allows it, a nested dataclass) and its range, choices or list length;
* fills what the section leaves out from the defaults (a nested section from the parent's
  default instance, so two sections can share a dataclass with different defaults);
* finally calls the class's own ``validate(where)`` for checks across fields.

Every message reads ``params.yaml: <section>.<key>=<value> must be ...``: one line a user can
act on. `to_dict` turns a config back into plain JSON values (for checkpoints and metadata).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from typing import Any

from drwlc.core.errors import InputError

PARAMS_FILE = "params.yaml"


def knob(default, lo=None, hi=None, *, choices: tuple | None = None, length: int | None = None,
         items: tuple | None = None, help: str = "", fixed: bool = False):
    """A dataclass field: its default, what a value may be and what it means: the one declaration
    of a setting (params.yaml is written from it: `drwlc.pipeline.params_yaml`).

    lo, hi: inclusive range of a number (either may be None); choices: the allowed values;
    length: the length of a list; items: (lo, hi) of a list's numbers; help: its meaning and
    unit, as params.yaml's comment shows it. fixed: a value the method settled on measurements
    (docs/experiments.md): it stays out of params.yaml, and a params file that sets it is an
    error; code (a test, a benchmark) may still construct the dataclass with another value.
    Mutable defaults (lists, dataclass instances) are copied for every instance.
    """
    meta = {"lo": lo, "hi": hi, "choices": choices, "length": length, "items": items, "help": help,
            "fixed": fixed}
    if isinstance(default, list) or dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: _copy(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _copy(value):
    return copy.deepcopy(value)


class Where:
    """Where a value sits: the file and the dotted key (for the one-line messages)."""

    def __init__(self, section: str, file: str = PARAMS_FILE):
        self.section, self.file = section, file

    def key(self, name: str) -> "Where":
        return Where(f"{self.section}.{name}", self.file)

    def error(self, message: str) -> InputError:
        return InputError(f"{self.file}: {self.section}{message}")

    def __str__(self) -> str:
        return f"{self.file}: {self.section}"


def from_params(cls, section: dict | None, name: str, file: str = PARAMS_FILE, base=None, strict: bool = False):
    """An instance of the dataclass `cls` from a params section (see the module docstring).

    `base` (an instance) supplies the values the section leaves out; by default the
    dataclass's own defaults. `strict`: the section is a parameters file's, which may not set a
    fixed field (`knob(..., fixed=True)`); a config read back from a checkpoint may.
    """
    return _build(cls, section, Where(name, file), base, strict)


def _build(cls, section, where: Where, base, strict: bool = False):
    if section is None:
        section = {}
    if not isinstance(section, dict):
        raise where.error(f" must be a mapping of parameters (got {section!r})")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in section:
        if key not in fields:
            known = ", ".join(k for k, f in fields.items() if not f.metadata.get("fixed"))
            raise where.error(f".{key} is not a known parameter (known: {known})")
        if strict and fields[key].metadata.get("fixed"):
            raise where.error(f".{key} is fixed in {_source(cls)}, not a parameter (docs/experiments.md has "
                              "what it measured)")
    hints = typing.get_type_hints(cls)
    base = base if base is not None else cls()
    values = {}
    for key, f in fields.items():
        default = getattr(base, key)
        if key not in section:
            values[key] = default
            continue
        kind = hints[key]
        if dataclasses.is_dataclass(kind) and isinstance(kind, type):
            values[key] = _build(kind, section[key], where.key(key), default, strict)
        else:
            values[key] = _check(section[key], kind, f.metadata, where.key(key))
    cfg = cls(**values)
    validate = getattr(cfg, "validate", None)
    if callable(validate):
        validate(where)
    return cfg


def _source(cls) -> str:
    module = cls.__module__.replace(".", "/")
    return f"{module}.py"


def is_fixed(f: dataclasses.Field) -> bool:
    """Whether a config field is a fixed value of the method (`knob(..., fixed=True)`), not a parameter."""
    return bool(f.metadata.get("fixed"))


def _check(value, kind, meta, where: Where):
    """`value` if it is a `kind` within the field's limits; InputError naming it otherwise."""
    options = _union(kind)
    if value is None:
        if type(None) in options or Any in options or object in options:  # Any: checked by validate()
            return None
        raise _bad(value, kind, meta, where)
    for option in options:
        if option is type(None):
            continue
        ok, converted = _matches(value, option, meta)
        if ok:
            return converted
    raise _bad(value, kind, meta, where)


def _union(kind) -> tuple:
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        return typing.get_args(kind)
    return (kind,)


def _matches(value, kind, meta) -> tuple[bool, Any]:
    choices, lo, hi = meta.get("choices"), meta.get("lo"), meta.get("hi")
    if kind is Any or kind is object:
        return True, value
    if kind is bool:
        return isinstance(value, bool), value
    if kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False, None
        if kind is int and not isinstance(value, int):
            return False, None
        if not math.isfinite(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
            return False, None
        return (choices is None or value in choices), value
    if kind is str:
        return isinstance(value, str) and (choices is None or value in choices) and bool(value), value
    if typing.get_origin(kind) is list or kind is list:
        if not isinstance(value, list):
            return False, None
        length, items = meta.get("length"), meta.get("items")
        if length is not None and len(value) != length:
            return False, None
        if items is not None:
            ilo, ihi = items
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                       and (ilo is None or v >= ilo) and (ihi is None or v <= ihi) for v in value):
                return False, None
        args = typing.get_args(kind)
        if args and args[0] is int and not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return False, None
        return True, list(value)
    return False, None


def _bad(value, kind, meta, where: Where) -> InputError:
    return InputError(f"{where.file}: {where.section}={value!r} must be {describe(kind, meta)}")


def describe(kind, meta) -> str:
    """What a field accepts, in words ("an integer in [1, 4096]", "one of loop, helix")."""
    parts = []
    for option in _union(kind):
        if option is type(None):
            parts.append("null")
        elif meta.get("choices") is not None:
            parts.append("one of " + ", ".join(str(c) for c in meta["choices"]))
        elif option is bool:
            parts.append("true or false")
        elif option in (int, float):
            what = "an integer" if option is int else "a number"
            lo, hi = meta.get("lo"), meta.get("hi")
            if lo is not None or hi is not None:
                what += f" in [{_num(lo, '-inf')}, {_num(hi, 'inf')}]"
            parts.append(what)
        elif option is str:
            parts.append("a non-empty string")
        elif typing.get_origin(option) is list or option is list:
            what = "a list"
            if meta.get("length") is not None:
                what += f" of {meta['length']}"
            if meta.get("items") is not None:
                ilo, ihi = meta["items"]
                what += f" numbers in [{_num(ilo, '-inf')}, {_num(ihi, 'inf')}]"
            elif typing.get_args(option) and typing.get_args(option)[0] is int:
                what += " of integers"
            parts.append(what)
        else:
            parts.append(getattr(option, "__name__", str(option)))
    return " or ".join(parts)


def _num(v, none: str) -> str:
    return none if v is None else f"{v:g}" if isinstance(v, float) else str(v)


def to_dict(cfg) -> dict:
    """A config as plain values (nested sections as dicts), e.g. for a checkpoint."""
    return dataclasses.asdict(cfg)


def defaults_of(cls) -> dict:
    """The defaults of a config class as plain values (what params.yaml should hold)."""
    return to_dict(cls())
