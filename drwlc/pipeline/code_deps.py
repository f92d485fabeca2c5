"""A stage's code deps: every drwlc module its script can import, read from the source.

The import closure follows every import statement (also the ones inside functions) within the
drwlc package, as written, without running anything; dvc.yaml lists it for each stage, a package
folder where the stage imports every file of it, else each file, so editing code re-runs exactly
the stages that can run it. Bytecode never enters a hash: .dvcignore leaves out __pycache__.
"""

from __future__ import annotations

import ast
from pathlib import Path


def module_file(root: Path, name: str) -> Path | None:
    """The file of a drwlc module (package: its __init__.py), or None if it is not one."""
    base = root / Path(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def imported_modules(root: Path, path: Path) -> set[str]:
    """Every drwlc module an import statement of `path` names (and the packages above it)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(root).with_suffix("").parts[:-1])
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
    return {n for n in out if module_file(root, n) is not None}


def import_closure(root: Path, script: Path) -> set[Path]:
    """The script and every drwlc file it can import, transitively."""
    files, todo = {script}, [script]
    while todo:
        for name in imported_modules(root, todo.pop()):
            f = module_file(root, name)
            if f not in files:
                files.add(f)
                todo.append(f)
    return files


def code_deps(root: Path, script: Path) -> list[str]:
    """The code deps dvc.yaml lists for a stage script: the script, then a package folder where the
    script imports every file of it, else each file it imports (paths relative to `root`)."""
    closure = import_closure(root, script)
    folders = sorted({f.parent for f in closure if f.parent != script.parent}, key=lambda p: len(p.parts))
    whole = [d for d in folders if set(d.rglob("*.py")) <= closure]
    deps = [script]
    for f in sorted(closure - {script}):
        top = next((d for d in whole if d == f.parent or d in f.parents), None)
        entry = top if top is not None else f
        if entry not in deps:
            deps.append(entry)
    return [str(d.relative_to(root)) for d in deps]
