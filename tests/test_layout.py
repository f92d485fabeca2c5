"""The package's layout holds: packages by concern in the order drwlc/__init__.py's map gives, each
importing only those above it, no import circle, short modules, nothing loose at the top, no stage's
package importing another stage's, no private name imported from another module."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import drwlc

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "drwlc"
LONGEST = 450
LONG_ON_PURPOSE = {"drwlc/nerf/march_kernels.py"}  # the numba kernels: one compiled unit


def map_order() -> list[str]:
    """The packages in the order drwlc/__init__.py's docstring lists them."""
    return re.findall(r"^    ([a-z_]+)/ ", drwlc.__doc__, flags=re.M)


def drwlc_imports(path: Path) -> set[str]:
    """Every drwlc module an import statement of `path` names (also inside functions); `from
    drwlc.pkg import module` names the submodule."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("drwlc."):
            base = ROOT / Path(*node.module.split("."))
            subs = [a.name for a in node.names if (base / f"{a.name}.py").is_file() or (base / a.name).is_dir()]
            out.update(f"{node.module}.{name}" for name in subs)
            if len(subs) < len(node.names):
                out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("drwlc."))
    return out


def test_the_map_names_every_package_once_and_every_package_has_a_docstring():
    order = map_order()
    packages = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    assert sorted(order) == packages and len(order) == len(set(order))
    for name in packages:
        assert ast.get_docstring(ast.parse((PACKAGE / name / "__init__.py").read_text())), name


def test_a_package_imports_only_the_packages_above_it():
    order = map_order()
    wrong = []
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).parts
        if len(parts) < 2:
            continue
        for module in drwlc_imports(path):
            other = module.split(".")[1]
            if other != parts[0] and order.index(other) > order.index(parts[0]):
                wrong.append(f"{path.relative_to(ROOT)} imports {module}")
    assert not wrong, wrong


def test_the_crop_pose_model_imports_nothing_of_checking():
    # Both stages' augmentation is drwlc.composite's: neither trains on the other's code.
    wrong = [f"{path.relative_to(ROOT)} imports {module}" for path in (PACKAGE / "croppose").rglob("*.py")
             for module in drwlc_imports(path) if module.split(".")[1] == "check"]
    assert not wrong, wrong


def private_imports(path: Path) -> list[str]:
    """The private names (`_x`, not dunders) an import statement of `path` takes from another
    module, or the private modules it names."""
    def private(name: str) -> bool:
        return any(part.startswith("_") and not part.startswith("__") for part in name.split("."))

    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            out += [f"{node.module}.{a.name}" for a in node.names if private(a.name) or private(node.module or "")]
        elif isinstance(node, ast.Import):
            out += [a.name for a in node.names if private(a.name)]
    return out


def test_no_private_name_is_imported_from_another_module():
    wrong = [f"{path.relative_to(ROOT)}: {name}" for folder in ("drwlc", "stages", "benchmarks", "tests")
             for path in sorted((ROOT / folder).rglob("*.py")) for name in private_imports(path)]
    assert not wrong, wrong


def test_no_import_circle_between_modules():
    def module_file(name: str) -> Path | None:
        base = ROOT / Path(*name.split("."))
        return next((c for c in (base.with_suffix(".py"), base / "__init__.py") if c.is_file()), None)

    graph = {p: {f for m in drwlc_imports(p) if (f := module_file(m)) and f != p} for p in PACKAGE.rglob("*.py")}
    state: dict[Path, int] = {}

    def visit(node: Path, path: list[Path]) -> None:
        state[node] = 1
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                raise AssertionError("import circle: " + " -> ".join(str(p.relative_to(ROOT)) for p in path + [nxt]))
            if nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in graph:
        if node not in state:
            visit(node, [node])


def test_modules_stay_short_and_the_top_holds_packages():
    long = [f"{p.relative_to(ROOT)}: {n}" for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > LONGEST and str(p.relative_to(ROOT)) not in LONG_ON_PURPOSE]
    assert not long, long
    loose = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert loose == ["__init__.py", "__main__.py"], loose


def test_import_drwlc_loads_no_heavy_dependency_and_detector_is_lazy():
    import subprocess
    import sys

    code = "import sys, drwlc; print(sorted(m for m in ('torch', 'cv2', 'pybullet') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    from drwlc import Detector
    from drwlc.cli.detector import Detector as Same

    assert Detector is Same
