"""dvc.yaml's code deps match the code: every module a stage's script can import is a dependency,
and no dependency is code the stage never imports (`python tests/test_dvc_deps.py` prints them).

The import closure is read from the source (AST, every import statement, also the ones inside
functions), within the drwlc package; a module is covered when its file, or a folder above it,
is listed under the stage's deps. Bytecode never enters a hash: .dvcignore leaves out
__pycache__ (tests/test_pipeline.py checks that `dvc status` stays clean).
"""

from __future__ import annotations

import ast
import shlex
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
STAGES = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def module_file(name: str) -> Path | None:
    """The file of a drwlc module (package: its __init__.py), or None if it is not one."""
    base = ROOT / Path(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def imported_modules(path: Path) -> set[str]:
    """Every drwlc module an import statement of `path` names (and the packages above it)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(p for p in parts + ([base] if base else []) if p)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)  # `from pkg import module`
    out = set()
    for name in names:
        if name == "drwlc" or name.startswith("drwlc."):
            parts = name.split(".")
            out.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
    return {n for n in out if module_file(n) is not None}


def import_closure(script: Path) -> set[Path]:
    """The script and every drwlc file it can import, transitively."""
    files, todo = {script}, [script]
    while todo:
        for name in imported_modules(todo.pop()):
            f = module_file(name)
            if f not in files:
                files.add(f)
                todo.append(f)
    return files


def stage_script(stage: dict) -> Path:
    words = shlex.split(stage["cmd"])
    return ROOT / next(w for w in words if w.endswith(".py"))


def code_deps(stage: dict) -> list[Path]:
    """The stage's deps that are code (under drwlc/ or stages/)."""
    return [ROOT / d for d in stage.get("deps", []) if isinstance(d, str) and d.split("/")[0] in ("drwlc", "stages")]


def covered_files(dep: Path) -> set[Path]:
    """The Python files a dep makes the stage depend on: the file, or every file under the folder."""
    return {dep} if dep.is_file() else set(dep.rglob("*.py"))


def uncovered(name: str) -> list[str]:
    """Modules the stage's script can import that no dep of the stage covers."""
    stage = STAGES[name]
    deps = code_deps(stage)
    return [str(f.relative_to(ROOT)) for f in sorted(import_closure(stage_script(stage)))
            if not any(f == d or d in f.parents for d in deps)]


def superfluous(name: str) -> list[str]:
    """Code deps of the stage that cover a file its script never imports (editing that file would
    re-run the stage for nothing), each with the first such file."""
    stage = STAGES[name]
    closure = import_closure(stage_script(stage))
    out = []
    for dep in code_deps(stage):
        extra = sorted(covered_files(dep) - closure)
        if not dep.exists():
            out.append(f"{dep.relative_to(ROOT)} (no such file)")
        elif extra:
            out.append(f"{dep.relative_to(ROOT)} (covers {extra[0].relative_to(ROOT)})")
    return out


def minimal_deps(name: str) -> list[str]:
    """The code deps dvc.yaml should list for a stage: a package folder where the stage imports
    every file of it, else each file it imports."""
    closure = import_closure(stage_script(STAGES[name]))
    folders = sorted({f.parent for f in closure if f.parent != ROOT / "stages"}, key=lambda p: len(p.parts))
    whole = [d for d in folders if set(d.rglob("*.py")) <= closure]
    deps = []
    for f in sorted(closure):
        top = next((d for d in whole if d == f.parent or d in f.parents), None)
        entry = top if top is not None else f
        if entry not in deps:
            deps.append(entry)
    return [str(d.relative_to(ROOT)) for d in deps]


def test_every_stage_depends_on_every_module_it_imports():
    problems = {name: missing for name in STAGES if (missing := uncovered(name))}
    assert not problems, f"dvc.yaml deps miss modules their stage imports: {problems}"


def test_no_stage_depends_on_code_it_never_imports():
    problems = {name: extra for name in STAGES if (extra := superfluous(name))}
    assert not problems, (f"dvc.yaml deps cover code their stage never imports: {problems}; "
                          "`python tests/test_dvc_deps.py` prints each stage's deps")


def test_the_closure_follows_imports_inside_functions(tmp_path):
    # paper_set imports the NeRF and labels packages lazily, inside run_paper_set: they must still count.
    closure = {str(f.relative_to(ROOT)) for f in import_closure(stage_script(STAGES["paper_set"]))}
    assert "drwlc/nerf/artifact.py" in closure and "drwlc/labels/morphology.py" in closure
    # ... and only what it imports: the label figure is label_boxes' alone.
    assert "drwlc/labels/figure.py" not in closure


def test_bytecode_is_ignored_by_dvc():
    patterns = (ROOT / ".dvcignore").read_text().split()
    assert "__pycache__/" in patterns or "**/__pycache__" in patterns


if __name__ == "__main__":
    for stage in STAGES:
        print(f"{stage}:")
        for dep in minimal_deps(stage):
            print(f"  - {dep}")
