"""params.yaml written from the config dataclasses: a setting is declared once, in its dataclass.

Each line of params.yaml is one setting: ``key: value  # meaning, unit [range]``, the comment
from the field's `knob(..., help=...)` and range; a section opens with its dataclass's docstring.
A nested section of plain values that fits a line is one line in YAML's flow style
(``effects: {exposure_jitter: 0.05, ...}``; each value's meaning: its dataclass,
docs/params.md). Fields declared `fixed` (values the method settled on,
docs/experiments.md) are not written. `render(values)` keeps the given values (a user's own
params.yaml), so `drwlc params --write` refreshes the comments and order without changing a
value; `drwlc params --check` (tests/test_params_yaml.py) holds the committed file to the defaults.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
import typing
from pathlib import Path

import yaml

from drwlc.core.config import is_fixed
from drwlc.core.errors import InputError
from drwlc.pipeline.sections import SECTIONS, section_class

HEADER = """\
# What each stage computes, a section a stage: change a value and `dvc repro` re-runs exactly the
# stages that declare it (`dvc exp run -S section.key=value`, `dvc params diff`). Written from the
# config dataclasses, each setting's one declaration (`drwlc params --write` keeps your values);
# ranges are checked. Machine settings (workers, prefetch) are not here: drwlc/core/machine.py.
"""
WIDTH = 110
FLOW_WIDTH = 100  # a nested section of plain values that fits this many characters is written on one line


def user_fields(cls) -> list[dataclasses.Field]:
    """The fields of a config dataclass that params.yaml holds (not the fixed ones)."""
    return [f for f in dataclasses.fields(cls) if not is_fixed(f)]


def _fields(cls) -> list[tuple[dataclasses.Field, type | None]]:
    """(field, its nested dataclass or None) of each setting of `cls` that params.yaml holds."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in user_fields(cls):
        kind = hints[f.name]
        out.append((f, kind if dataclasses.is_dataclass(kind) and isinstance(kind, type) else None))
    return out


def user_values(cfg) -> dict:
    """A config's settings that params.yaml holds, as plain values (nested sections as dicts)."""
    return {f.name: user_values(getattr(cfg, f.name)) if sub is not None else getattr(cfg, f.name)
            for f, sub in _fields(type(cfg))}


def leaves(cls, prefix: str = "") -> list[str]:
    """The dotted keys of every setting params.yaml holds for `cls`."""
    out = []
    for f, sub in _fields(cls):
        key = f"{prefix}{f.name}"
        out += leaves(sub, key + ".") if sub is not None else [key]
    return out


def all_leaves() -> list[str]:
    """`section.key...` of every setting of every section."""
    return [f"{name}.{leaf}" for name in SECTIONS for leaf in leaves(section_class(name))]


def scalar(value) -> str:
    """A value as YAML on one line."""
    if isinstance(value, float) and math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return repr(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=10**9, sort_keys=False).strip()
    return text[:-4].strip() if text.endswith("\n...") else text


def comment(f: dataclasses.Field) -> str:
    """A setting's meaning and range, as its params.yaml comment."""
    meta = f.metadata
    help_, extra = meta.get("help", ""), ""
    if meta.get("lo") is not None or meta.get("hi") is not None or meta.get("items") is not None:
        extra = _range(meta)
    elif meta.get("choices") and not all(str(c) in help_ for c in meta["choices"]):
        extra = " | ".join(str(c) for c in meta["choices"])
    if extra.startswith((">", "<")):
        return f"{help_} ({extra})".strip()
    return f"{help_} [{extra}]".strip() if extra else help_


def _range(meta) -> str:
    """`[lo, hi]`, `>= lo` or `<= hi`; a bound at or past a million is no bound (a seed's, a count's)."""
    lo, hi = meta.get("lo"), meta.get("hi")
    if meta.get("items") is not None:
        lo, hi = meta["items"]
    lo = None if lo is not None and lo <= -1e6 else lo
    hi = None if hi is not None and hi >= 1e6 else hi
    if lo is not None and hi is not None:
        return f"{_num(lo)}, {_num(hi)}"
    return f">= {_num(lo)}" if lo is not None else f"<= {_num(hi)}" if hi is not None else ""


def _num(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _line(indent: str, key: str, value: str, note: str) -> str:
    return f"{indent}{key}: {value}  # {note}" if note else f"{indent}{key}: {value}"


def _section_lines(cls, values: dict, indent: str, where: str) -> list[str]:
    unknown = set(values) - {f.name for f, _ in _fields(cls)}
    if unknown:
        key = sorted(unknown)[0]
        fixed = any(f.name == key for f in dataclasses.fields(cls))
        raise InputError(f"params.yaml: {where}.{key} is " + (f"fixed in {cls.__module__.replace('.', '/')}.py, "
                                                              "not a parameter" if fixed else "not a known parameter"))
    lines = []
    for f, sub in _fields(cls):
        default = getattr(cls(), f.name)
        value = values.get(f.name, {} if sub is not None else default)
        if sub is None:
            lines.append(_line(indent, f.name, scalar(value), comment(f)))
            continue
        if not isinstance(value, dict):
            raise InputError(f"params.yaml: {where}.{f.name} must be a mapping of parameters (got {value!r})")
        subfields = _fields(sub)
        merged = {**user_values(default), **value}
        flow = "{" + ", ".join(f"{g.name}: {scalar(merged[g.name])}" for g, _ in subfields) + "}"
        if all(s is None for _, s in subfields) and len(f"{indent}{f.name}: {flow}") <= FLOW_WIDTH:
            lines.append(_line(indent, f.name, flow, comment(f)))
        else:
            lines.append(f"{indent}{f.name}:  # {comment(f)}" if comment(f) else f"{indent}{f.name}:")
            lines += _section_lines(sub, merged, indent + "  ", f"{where}.{f.name}")
    return lines


def doc_of(cls) -> str:
    """The first paragraph of a dataclass's own docstring ('' for dataclass's generated one)."""
    doc = cls.__dict__.get("__doc__") or ""
    if doc.startswith(cls.__name__ + "("):
        return ""
    return " ".join(doc.strip().split("\n\n")[0].split())


def render(values: dict | None = None) -> str:
    """params.yaml's text: every section from its dataclass, with `values` where given."""
    values = values or {}
    unknown = set(values) - set(SECTIONS)
    if unknown:
        raise InputError(f"params.yaml: section {sorted(unknown)[0]!r} belongs to no stage "
                         f"(known: {', '.join(SECTIONS)})")
    out = [HEADER]
    for name in SECTIONS:
        cls = section_class(name)
        out.append(f"{name}:")
        doc = doc_of(cls)
        if doc:
            out += textwrap.wrap(doc, WIDTH, initial_indent="  # ", subsequent_indent="  # ")
        out += _section_lines(cls, values.get(name) or {}, "  ", name)
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def check(path: str | Path = "params.yaml", defaults: bool = False) -> list[str]:
    """What differs between the file and what `render` writes for its values (`defaults`: for the
    dataclasses' defaults); each a line, empty when the file is as written."""
    path = Path(path)
    text = path.read_text()
    try:
        values = yaml.safe_load(text) or {}
    except yaml.YAMLError as e:
        raise InputError(f"{path}: not valid YAML ({' '.join(str(e).split())})") from None
    want = render(None if defaults else values).splitlines()
    have = text.splitlines()
    diffs = [f"{path}:{i + 1}: is {a!r}, should be {b!r}" for i, (a, b) in enumerate(zip(have, want)) if a != b]
    if len(have) != len(want):
        diffs.append(f"{path}: {len(have)} lines, should be {len(want)}")
    return diffs


def reference(title: str = "# Every setting") -> str:
    """docs/params.md: every setting of every section (the fixed ones too), its default, range and
    meaning, from the dataclasses (`drwlc params --markdown`; tests/test_pipeline_files.py)."""
    out = [title, "",
           "Written by `drwlc params --markdown` from the config dataclasses, each setting's one declaration. "
           "params.yaml holds the settings a run is changed by; a *fixed* one is a value the method settled on "
           "(docs/experiments.md has what it measured): it is changed in its dataclass, in code, not in "
           "params.yaml. Machine settings (workers, prefetch) are not here: `drwlc/core/machine.py`.", ""]
    for name in SECTIONS:
        cls = section_class(name)
        out += [f"## {name}", "", doc_of(cls) or "", "", "| setting | default | range | meaning |",
                "|---|---|---|---|"]
        out += _reference_rows(cls(), name, False)
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _reference_rows(cfg, prefix: str, fixed_above: bool) -> list[str]:
    rows = []
    hints = typing.get_type_hints(type(cfg))
    for f in dataclasses.fields(cfg):
        value, kind = getattr(cfg, f.name), hints[f.name]
        fixed = fixed_above or is_fixed(f)
        if dataclasses.is_dataclass(kind) and isinstance(kind, type):
            rows += _reference_rows(value, f"{prefix}.{f.name}", fixed)
            continue
        meta = f.metadata
        span = _range(meta) if any(meta.get(k) is not None for k in ("lo", "hi", "items")) else \
            " \\| ".join(str(c) for c in meta["choices"]) if meta.get("choices") else ""
        span = f"[{span}]" if "," in span and not span.startswith("[") and "\\|" not in span else span
        what = meta.get("help", "").replace("|", "\\|")
        rows.append(f"| `{prefix}.{f.name}` | `{scalar(value)}` | {span} | {what}{' *(fixed)*' if fixed else ''} |")
    return rows
