"""dvc.yaml's code deps match the code (`drwlc.pipeline.code_deps`): every module a stage's script can
import is a dependency, and no dependency is code the stage never imports.

dvc.yaml is written from the stage registry (`drwlc dvc-yaml`), so these hold the generator to
the code: a module imported inside a function counts, a file nobody imports does not.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import yaml

from drwlc.pipeline.code_deps import import_closure

ROOT = Path(__file__).resolve().parents[1]
STAGES = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def stage_script(stage: dict) -> Path:
    words = shlex.split(stage["cmd"])
    return ROOT / next(w for w in words if w.endswith(".py"))


def code_deps(stage: dict) -> list[Path]:
    """The stage's deps that are code (under drwlc/ or stages/)."""
    return [ROOT / d for d in stage.get("deps", []) if isinstance(d, str) and d.split("/")[0] in ("drwlc", "stages")]


def covered_files(dep: Path) -> set[Path]:
    """The Python files a dep makes the stage depend on: the file, or every file under the folder."""
    return {dep} if dep.is_file() else set(dep.rglob("*.py"))


def test_every_stage_depends_on_every_module_it_imports():
    problems = {}
    for name, stage in STAGES.items():
        deps = code_deps(stage)
        missing = [str(f.relative_to(ROOT)) for f in sorted(import_closure(ROOT, stage_script(stage)))
                   if not any(f == d or d in f.parents for d in deps)]
        if missing:
            problems[name] = missing
    assert not problems, f"dvc.yaml deps miss modules their stage imports: {problems}"


def test_no_stage_depends_on_code_it_never_imports():
    problems = {}
    for name, stage in STAGES.items():
        closure = import_closure(ROOT, stage_script(stage))
        extra = [str(d.relative_to(ROOT)) for d in code_deps(stage) if not d.exists() or covered_files(d) - closure]
        if extra:
            problems[name] = extra
    assert not problems, f"dvc.yaml deps cover code their stage never imports: {problems} (`drwlc dvc-yaml --write`)"


def test_the_closure_follows_imports_inside_functions():
    # paper_set imports the NeRF and labels packages lazily, inside run_paper_set: they must still count.
    closure = {str(f.relative_to(ROOT)) for f in import_closure(ROOT, stage_script(STAGES["paper_set"]))}
    assert "drwlc/nerf/artifact.py" in closure and "drwlc/labels/morphology.py" in closure
    # ... and only what it imports: the label figure is label_boxes' alone.
    assert "drwlc/labels/figure.py" not in closure


def test_bytecode_is_ignored_by_dvc():
    patterns = (ROOT / ".dvcignore").read_text().split()
    assert "__pycache__/" in patterns or "**/__pycache__" in patterns
