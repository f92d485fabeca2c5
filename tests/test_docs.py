"""The README and docs/: generated tables match the committed metrics, links resolve, the README
stays short, every `drwlc ...` and `python ...` line names a real command and its options, every
module a page names exists, the README's examples run as written (tests/test_cli_detect.py runs
its Python one), `dvc metrics show` fits a wide terminal."""

from __future__ import annotations

import argparse
import ast
import functools
import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from drwlc.cli import parser as cli
from drwlc.core.io import read_json
from drwlc.evaluation import docs_tables
from drwlc.evaluation.tables import HEADLINE_KEYS, headline

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MAX_COLUMNS = 250


# The committed documents against the committed reports (git HEAD's, else the files): a `make run`
# here rewrites the reports with this machine's numbers and leaves these tests passing.
COMMITTED = docs_tables.Source(ROOT, committed=True)


def test_committed_tables_match_the_committed_metrics():
    assert docs_tables.regenerate(ROOT, check=True, committed=True) == [], \
        "run `python -m drwlc.evaluation.docs_tables` after a pipeline run, and commit the reports with it"


def test_the_tables_are_read_from_the_commit_whatever_a_run_rewrote(tmp_path):
    repo = tmp_path / "repo"
    (repo / "reports/evaluate").mkdir(parents=True)
    reports = [docs_tables.METRICS, docs_tables.MACHINE, *(r for r, _, _ in docs_tables.STAGE_TIMES.values())]
    for name in (n for n in (*docs_tables.DOCUMENTS, "params.yaml", "dvc.yaml", *reports) if COMMITTED.text(n)):
        (repo / name).parent.mkdir(parents=True, exist_ok=True)
        (repo / name).write_text(COMMITTED.text(name))
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false"]
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    subprocess.run(git + ["add", "-A"], cwd=repo, check=True)
    subprocess.run(git + ["commit", "-qm", "docs"], cwd=repo, check=True)
    metrics = read_json(repo / docs_tables.METRICS)
    metrics["check"]["clean"]["ms_per_image"] = 12345.0  # another machine's run
    (repo / docs_tables.METRICS).write_text(json.dumps(metrics))
    assert docs_tables.regenerate(repo, check=True, committed=True) == []
    assert "docs/results.md" in docs_tables.regenerate(repo, check=True)  # the work tree's do differ


def test_every_marker_pair_is_filled():
    for name in docs_tables.DOCUMENTS:
        text = (ROOT / name).read_text()
        found = [m.group("name") for m in docs_tables.MARKER.finditer(text)]
        assert found, name
        assert text.count("<!-- table:") == len(found), f"{name}: a marker without its closing pair"


def _metrics(sets):
    row = {"map": 0.5, "ap50": 0.9, "theta_mean_deg": 3.0, "theta_median_deg": 2.0, "phi_mean_deg": 4.0,
           "phi_median_deg": 1.5, "gamma_abs_err": 0.02, "gamma_rel_err": 0.01, "found_share": 1.0}
    return {model: {s: dict(row) for s in sets} for model in ("learn", "check", "refined")}


def test_tables_show_whichever_sets_the_metrics_hold():
    metrics = _metrics(["clean", "photos", "paper", "rooms_heldout"])
    glance = docs_tables.tables(metrics, "loop")["at-a-glance"]
    rows = [line.split(" | ")[:2] for line in glance.splitlines()[2:]]
    assert rows == [["| check", s] for s in ("paper", "clean", "photos", "rooms_heldout")] + \
        [["| refined", s] for s in ("paper", "clean", "photos", "rooms_heldout")]
    assert "(0.798)" in glance.splitlines()[2] and "(" not in glance.splitlines()[3]  # the paper's beside `paper` only
    assert "no model and set" in docs_tables.tables(metrics, "loop")["six-dof"]


def test_the_readme_summary_names_whatever_sets_the_metrics_hold(tmp_path):
    metrics = _metrics(["paper", "clean", "photos", "rooms_heldout"])
    metrics["check"]["photos"]["ap50"], metrics["refined"]["rooms_heldout"]["theta_median_deg"] = 0.7, 6.0
    text = docs_tables.how_good(metrics, "renders of X")
    lines = text.splitlines()
    assert lines[0].startswith("In one sentence: on renders of X, the check model's boxes score AP50 0.70-0.90")
    assert "median azimuth error is 2.0-6.0 degrees" in lines[0]  # the refined pose's, paper left out
    assert [line.split(":")[0] for line in lines[2:]] == ["- On the white backdrop (`clean`)",
                                                         "- On the held-out sets (`photos`, `rooms_heldout`"]
    assert "AP50 0.700-0.900" in lines[3] and "theta / phi median 2.00-6.00 / 1.50" in lines[3]
    del metrics["refined"]
    assert "the check pose's theta / phi median 2.00 / 1.50" in docs_tables.how_good(metrics)
    assert "no set" in docs_tables.how_good({"check": {"paper": metrics["check"]["paper"]}})
    (tmp_path / "params.yaml").write_text("capture: {source: folder}\n")
    assert docs_tables.subject(tmp_path / "params.yaml").startswith("the capture's own held-out frames")
    (tmp_path / "params.yaml").write_text("capture: {object: objects/mug.urdf}\n")
    assert docs_tables.subject(tmp_path / "params.yaml").startswith("renders of the simulated mug")


def test_fill_replaces_only_between_markers_and_refuses_unknown_ones():
    text = "intro\n<!-- table:a -->\nold\nrows\n<!-- /table:a -->\noutro\n"
    assert docs_tables.fill(text, {"a": "| new |"}) == "intro\n<!-- table:a -->\n| new |\n<!-- /table:a -->\noutro\n"
    with pytest.raises(Exception, match="unknown table marker 'a'"):
        docs_tables.fill(text, {"b": ""})


def test_a_missing_document_or_metrics_file_is_one_line_exit_2(tmp_path, capsys):
    assert docs_tables.main(["--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "metrics.json: metrics file not found" in err and "\n" not in err
    (tmp_path / "reports/evaluate").mkdir(parents=True)
    (tmp_path / docs_tables.METRICS).write_text("{}")
    (tmp_path / "params.yaml").write_text("watch: {strategy: loop}\n")
    assert docs_tables.main(["--root", str(tmp_path)]) == 2
    assert "README.md: document with generated tables not found" in capsys.readouterr().err


def test_summary_markdown_prints_the_readme_table(capsys, tmp_path):
    for name in (docs_tables.METRICS, "params.yaml"):
        (tmp_path / Path(name).name).write_text(COMMITTED.text(name))
    assert cli.main(["summary", "--markdown", "--metrics", str(tmp_path / "metrics.json"),
                     "--params", str(tmp_path / "params.yaml")]) == 0
    printed = capsys.readouterr().out.strip()
    assert printed and printed in COMMITTED.text("README.md")


def test_readme_is_at_most_200_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of a markdown file's headings, and its explicit ones (`<a id="name"></a>`)."""
    text = path.read_text()
    heads = re.findall(r"^#+ (.+)$", text, re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads} | \
        set(re.findall(r'<a id="([\w-]+)"></a>', text))


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(doc):
    links = LINK.findall(doc.read_text())
    assert links or doc.name != "README.md"
    for link in links:
        if re.match(r"[a-z]+://|mailto:", link):
            continue
        target, _, anchor = link.partition("#")
        path = (doc.parent / target).resolve() if target else doc
        assert path.exists(), f"{doc.name}: {link} does not resolve"
        if anchor:
            assert anchor in _anchors(path), f"{doc.name}: {link}: no heading #{anchor}"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_every_option_has_a_one_line_help(monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    parser = cli.build_parser()
    for name, sub in {"drwlc": parser, **_subparsers(parser)}.items():
        text = sub.format_help()
        assert max(len(line) for line in text.splitlines()) <= 80, name
        for action in sub._actions:
            if isinstance(action, argparse._SubParsersAction):
                for command in action._choices_actions:  # the commands' list in `drwlc --help`
                    assert any(re.match(rf"\s+{command.dest}\s+{re.escape(command.help)}$", line)
                               for line in text.splitlines()), command.dest
                continue
            assert action.help, f"drwlc {name}: {action.dest} has no help"
            flag = (action.option_strings or [action.metavar or action.dest])[0]
            line = next(line for line in text.splitlines()
                        if re.match(rf"  {re.escape(flag)}[ ,]", line))  # its help entry
            assert action.help in line, f"drwlc {name} {flag}: help not on the option's line: {line!r}"


def _readme_commands() -> list[list[str]]:
    blocks = re.findall(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    lines = [line.split("#")[0].strip() for block in blocks for line in block.splitlines()]
    return [shlex.split(line) for line in lines if line]


def test_readme_make_commands_are_makefile_targets():
    makefile = (ROOT / "Makefile").read_text()
    commands = [c for c in _readme_commands() if c[0] == "make"]
    assert [c[1] for c in commands] == ["run", "test"]
    for command in commands:
        assert re.search(rf"^{command[1]}:", makefile, re.M), command


def test_only_the_headline_is_declared_as_metrics():
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    declared = [next(iter(m)) if isinstance(m, dict) else m for s in stages.values() for m in s.get("metrics", [])]
    assert declared == ["reports/evaluate/headline"]


def test_headline_has_the_same_few_keys_whatever_the_sets():
    sets = ["paper", "clean", "scenes", "shadows", "photos", "rooms_heldout"]
    h = headline(_metrics(sets))
    assert list(h) == sets
    assert {tuple(models[m]) for models in h.values() for m in models} == {tuple(k for k, _ in HEADLINE_KEYS)}


def test_committed_headline_is_the_committed_metrics_headline():
    expected = headline(COMMITTED.json(docs_tables.METRICS))
    folder = "reports/evaluate/headline"
    if COMMITTED.committed:
        names = subprocess.run(["git", "ls-tree", "--name-only", f"HEAD:./{folder}"], cwd=ROOT, check=True,
                               capture_output=True, text=True).stdout.split()
    else:
        names = [p.name for p in (ROOT / folder).iterdir()]
    assert sorted(Path(n).stem for n in names if n.endswith(".json")) == sorted(expected)
    for set_name, models in expected.items():
        assert COMMITTED.json(f"{folder}/{set_name}.json") == models


@pytest.mark.skipif(shutil.which("git") is None, reason="dvc needs git")
def test_dvc_metrics_show_fits_a_wide_terminal():
    out = subprocess.run([sys.executable, "-m", "dvc", "metrics", "show"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    lines = out.splitlines()
    assert len(lines) > 1 and "refined.mAP" in lines[0]
    # the longest set name a test set may get still fits: the path column grows by its length
    longest = max(len(p.stem) for p in (ROOT / "reports/evaluate/headline").glob("*.json"))
    assert max(len(line) for line in lines) + max(0, len("rooms_heldout") - longest) < MAX_COLUMNS


def test_write_headline_replaces_the_folder_whole(tmp_path):
    from drwlc.evaluation.tables import write_headline

    folder = tmp_path / "headline"
    write_headline(folder, _metrics(["paper", "clean", "photos"]))
    assert sorted(p.name for p in folder.iterdir()) == ["clean.json", "paper.json", "photos.json"]
    write_headline(folder, _metrics(["clean"]))  # a set no longer evaluated leaves no stale file
    assert [p.name for p in folder.iterdir()] == ["clean.json"]
    assert read_json(folder / "clean.json")["refined"] == {"mAP": 0.5, "theta": 3.0, "phi": 4.0, "gamma": 0.02}


# ---- every command and module path a document names -------------------------------------------

from doc_blocks import FENCE  # noqa: E402

# docs/experiments.md is the record of what was measured, with the commands of its day (some since
# removed, as it says): it is left out of the command checks; its paths are checked (below).
CURRENT_DOCS = [d for d in DOCUMENTS if d.name != "experiments.md"]
SHELL_BLOCKS = ("", "bash", "sh", "console")
PLACEHOLDERS = ("...", "[", "|", "<")
INLINE = re.compile(r"`([^`]+)`")


def _commands(doc: Path) -> list[tuple[str, bool]]:
    """(command line, concrete) of every `drwlc ...` and `python ...` line of `doc`: each line of a
    shell block (continuations joined, comments dropped; concrete unless it holds a placeholder),
    and each inline code span that starts with one (never concrete: prose names parts of commands)."""
    text = doc.read_text()
    found = []
    for block in FENCE.finditer(text):
        if block.group("lang") not in SHELL_BLOCKS:
            continue
        for line in block.group("body").replace("\\\n", " ").splitlines():
            line = " ".join(re.sub(r"(^|\s)#.*$", "", line).split())  # a comment: # after a space
            if line == "drwlc" or line.startswith(("drwlc ", "python ")):
                found.append((line, not any(p in line for p in PLACEHOLDERS)))
    for span in INLINE.findall(FENCE.sub("", text)):
        span = " ".join(span.split())
        if "\n\n" not in span and (span == "drwlc" or span.startswith(("drwlc ", "python "))):
            found.append((span, False))
    return found


def _words(line: str) -> list[list[str]]:
    """The commands of a line (split at && and ;), placeholders' brackets and bars dropped."""
    try:
        tokens = shlex.split(line)
    except ValueError:
        tokens = line.split()
    commands, current = [], []
    for token in tokens:
        if token in ("&&", ";"):
            commands.append(current)
            current = []
            continue
        token = token.strip("[]")
        if token and token not in ("|", "..."):
            current.append(token)
    return [c for c in commands + [current] if c]


def _check_drwlc(args: list[str], concrete: bool, where: str) -> None:
    parser = cli.build_parser()
    commands = _subparsers(parser)
    if not args or args[0] in ("-h", "--help"):
        return
    assert args[0] in commands, f"{where}: `drwlc {args[0]}` is not a command ({', '.join(commands)})"
    options = {o for action in commands[args[0]]._actions for o in action.option_strings}
    for word in args[1:]:
        if word.startswith("-"):
            assert word.split("=")[0] in options, f"{where}: drwlc {args[0]} has no option {word}"
    if concrete and "--help" not in args:
        try:
            parser.parse_args(args)
        except SystemExit:
            pytest.fail(f"{where}: `drwlc {' '.join(args)}` does not parse")


def _module_file(name: str) -> Path | None:
    base = ROOT / Path(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py", base / "__main__.py"):
        if candidate.is_file():
            return candidate
    return None


@functools.lru_cache(maxsize=None)
def _help(runner: tuple[str, ...]) -> subprocess.CompletedProcess:
    """A script's (or `python -m` module's) answer to `runner` + --help, run from the repository."""
    return subprocess.run([sys.executable, *runner, "--help"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def _check_python(args: list[str], concrete: bool, where: str) -> None:
    if args[0] == "-m":
        assert _module_file(args[1]), f"{where}: python -m {args[1]}: no such module"
        runner, rest = ("-m", args[1]), args[2:]
    else:
        assert (ROOT / args[0]).is_file(), f"{where}: python {args[0]}: no such file"
        runner, rest = (args[0],), args[1:]
    if not rest:
        return
    if concrete:  # the script's own parser takes every option and value before --help
        done = _help((*runner, *rest))
        assert done.returncode == 0, f"{where}: `python {' '.join(args)}`: {done.stderr.strip()[-300:]}"
        return
    top = _help(runner)
    assert top.returncode == 0, f"{where}: python {' '.join(runner)} --help fails"
    text = top.stdout
    subcommands = re.search(r"\{([\w,-]+)\}", text)
    if subcommands and not rest[0].startswith("-"):
        assert rest[0] in subcommands.group(1).split(","), f"{where}: {' '.join(runner)} has no command {rest[0]}"
        text = _help((*runner, rest[0])).stdout
    for word in rest:
        if word.startswith("-") and not re.fullmatch(r"-\d[\d.]*", word):
            option = word.split("=")[0]
            assert re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", text), \
                f"{where}: python {' '.join(runner)} has no option {option}"


@pytest.mark.parametrize("doc", CURRENT_DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_drwlc_and_python_line_names_a_real_command_and_options(doc):
    lines = _commands(doc)
    assert lines or doc.name not in ("README.md", "detect.md")
    for line, concrete in lines:
        for words in _words(line):
            where = f"{doc.name}: `{line}`"
            if words[0] == "drwlc":
                _check_drwlc(words[1:], concrete, where)
            elif words[:3] == ["python", "-m", "drwlc"]:
                _check_drwlc(words[3:], concrete, where)
            elif words[0] == "python":
                _check_python(words[1:], concrete, where)


MODULE_PATH = re.compile(r"(?<![\w/.-])((?:drwlc|stages|benchmarks|tests)/[\w/.-]*)")
DOTTED = re.compile(r"(?<![\w.])(drwlc(?:\.[A-Za-z_]\w*)+)")


def _top_level_names(path: Path) -> dict[str, ast.AST]:
    """The names a module defines at its top level (functions, classes, assignments, imports, __all__)."""
    tree = ast.parse(path.read_text())
    names: dict[str, ast.AST] = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names[node.name] = node
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                for name in ast.walk(target):
                    if isinstance(name, ast.Name):
                        names[name.id] = node
                        if name.id == "__all__":
                            names.update({c.value: node for c in ast.walk(node.value) if isinstance(c, ast.Constant)})
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update({(a.asname or a.name).split(".")[0]: node for a in node.names})
    return names


def dotted_name_exists(name: str) -> bool:
    """Whether `drwlc.a.b[.attr[.member]]` is a module of the package, or a name defined in one
    (a class's member one level down)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        path = _module_file(".".join(parts[:i]))
        if path is None:
            continue
        rest = parts[i:]
        if not rest:
            return True
        names = _top_level_names(path)
        if rest[0] not in names:
            return False
        node = names[rest[0]]
        if len(rest) > 1 and isinstance(node, ast.ClassDef):
            return rest[1] in {getattr(n, "name", None) for n in node.body} | {
                t.id for n in node.body if isinstance(n, (ast.Assign, ast.AnnAssign))
                for t in ast.walk(n.targets[0] if isinstance(n, ast.Assign) else n.target) if isinstance(t, ast.Name)}
        return True
    return False


# experiments.md is a dated log: a path it names exists, or its sentence says where it went
# ("`drwlc/x.py` (moved to drwlc/y/x.py in abc1234)", "(removed in abc1234)", "renamed").
LOG = "experiments.md"
GONE = re.compile(r"removed in|moved to|renamed", re.I)
SENTENCE_END = re.compile(r"(?<!\.)\.\s|\n\s*\n")  # an ellipsis ends none


def said_gone(text: str, end: int) -> bool:
    """Whether the rest of the sentence from `end` says the path before it was removed or moved."""
    stop = SENTENCE_END.search(text, end)
    return bool(GONE.search(text[end:stop.start() if stop else len(text)]))


def missing_names(doc: Path) -> list[str]:
    """The file paths and dotted names `doc` names that do not exist (in the log: unless said gone)."""
    text, missing = doc.read_text(), []
    for pattern, exists in ((MODULE_PATH, lambda n: (ROOT / n).exists()), (DOTTED, dotted_name_exists)):
        for m in pattern.finditer(text):
            name = m.group(1).rstrip(".,:;")
            if not exists(name) and not (doc.name == LOG and said_gone(text, m.end())):
                missing.append(name)
    return missing


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_module_path_a_document_names_exists(doc):
    assert not missing_names(doc), f"{doc.name} names what does not exist: {missing_names(doc)}"


def test_the_log_may_name_a_path_only_with_where_it_went():
    text = "ran `python benchmarks/gone.py` (removed in 24da6f7), then `drwlc/old.py`. Later `drwlc/x.py`"
    ends = [m.end() for m in MODULE_PATH.finditer(text)]
    assert [said_gone(text, e) for e in ends] == [True, False, False]


# ---- experiments.md: a dated log ------------------------------------------------------------------

def test_every_section_of_the_log_names_its_date_or_commit():
    text = (ROOT / "docs" / LOG).read_text()
    for m in re.finditer(r"^## (.+)\n((?:.*\n){0,4})", text, re.M):
        assert re.search(r"20\d\d-\d\d-\d\d|commit [0-9a-f]{7}", m.group(1) + m.group(2)), \
            f"{LOG}: '## {m.group(1)}' names no date or commit in its heading or first lines"


def test_the_checks_catch_what_they_are_for():
    assert dotted_name_exists("drwlc.Detector") and dotted_name_exists("drwlc.detr.onnx.OnnxDETR.run")
    assert dotted_name_exists("drwlc.geometry.detection_pose.gamma_scale") and dotted_name_exists("drwlc.refine")
    assert not dotted_name_exists("drwlc.demo_capture") and not dotted_name_exists("drwlc.detr.onnx.load_onxx")
    with pytest.raises(AssertionError, match="no option --fov"):
        _check_drwlc(["detect", "x", "--fov", "40"], False, "doc")
    with pytest.raises(AssertionError, match="not a command"):
        _check_drwlc(["detekt", "x"], False, "doc")
    with pytest.raises(BaseException, match="does not parse"):
        _check_drwlc(["export"], True, "doc")  # --onnx is required
    assert _words("drwlc detect photos/ [--camera c.json | --fov-deg 60] && dvc status") == \
        [["drwlc", "detect", "photos/", "--camera", "c.json", "--fov-deg", "60"], ["dvc", "status"]]


# ---- the README's "ONNX outside drwlc" and detect.md's binned decoding, run as written ---------

from doc_blocks import section_block  # noqa: E402

TINY_ONNX = {"input_size": 64, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "ffn_dim": 32,
             "num_queries": 3, "enc_layers": 1, "dec_layers": 1, "gamma_ref": 1.3}


@pytest.fixture(scope="module")
def onnx_file(tmp_path_factory):
    from detr_toys import write_learn_checkpoint

    from drwlc.detr.onnx import export_checkpoint

    root = tmp_path_factory.mktemp("onnx_example")
    write_learn_checkpoint(root / "model.pt", TINY_ONNX, step=1, confident=True,
                           meta={"fov_deg": 40.0, "render_size": 64})
    return export_checkpoint(root / "model.pt", root / "model.onnx")


# A 64 x 48 photo letterboxes into the 64 px input without resampling, so the example's Pillow
# letterbox and drwlc's are the same pixels; at 128 x 96 they differ in the photo's edge pixels
# (drwlc's area filter blends them with the white border), which moves the answer a little.
@pytest.mark.parametrize("size, box_px, deg", [((64, 48), 1e-3, 1e-3), ((128, 96), 0.05, 0.2)])
def test_the_readme_onnx_example_decodes_what_detect_does(onnx_file, tmp_path, monkeypatch, size, box_px, deg):
    import shutil

    from drwlc import Detector
    from drwlc.core.io import write_png
    from drwlc.geometry.viewpoint import angle_error

    width, height = size
    y, x = np.mgrid[0:height, 0:width] / max(size)
    photo = (255 * np.stack([x, y, 0.5 + 0.5 * np.sin(9 * x * y)], -1)).astype(np.uint8)  # smooth, no two alike
    write_png(tmp_path / "photo.png", photo)
    shutil.copyfile(onnx_file, tmp_path / "model.onnx")
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(section_block("README.md", "ONNX outside drwlc"), "README.md", "exec"), ns)
    want = Detector(onnx="model.onnx", score_threshold=0.0).detect(photo)[0]
    assert ns["images"].shape == (1, 3, 64, 64) and ns["images"].dtype == np.float32
    assert ns["p"][ns["q"], 0] == pytest.approx(want.score, abs=1e-3)
    assert np.allclose(ns["box"], want.box, atol=box_px), (ns["box"], want.box)
    assert angle_error(ns["theta"], want.theta) < deg and abs(ns["phi"] - want.phi) < deg
    assert ns["gamma"] == pytest.approx(want.gamma, rel=max(1e-4, 0.05 * deg))


# ---- times in one place, settings as declared ----------------------------------------------------

# A duration: a number (or a range) and a unit of time, a fraction of a second, or a rate a second.
# Only docs/results.md's Time section (generated) states one; experiments.md is the dated log.
DURATION = re.compile(
    r"\b\d+(?:\.\d+)?(?:\s*(?:-|to)\s*\d+(?:\.\d+)?)?\s*(?:ms|s|sec|seconds?|min|minutes?|h|hours?)\b"
    r"|\b(?:a|one|two|three)\s+(?:quarter|third|half|fifth|tenth)s?\s+(?:of\s+)?(?:a\s+)?(?:second|minute|hour)"
    r"|\b\d+(?:\.\d+)?(?:\s*(?:-|to)\s*\d+(?:\.\d+)?)?\s+(?:images?|img|photos?|views?|frames?|steps?)"
    r"\s*(?:a|per|/)\s*(?:second|s)\b", re.I)
TIME_PAGES = ("results.md", "experiments.md")


def durations(text: str) -> list[str]:
    """The durations `text` states (fenced console output included)."""
    return [m.group(0) for m in DURATION.finditer(text)]


@pytest.mark.parametrize("doc", [d for d in DOCUMENTS if d.name not in TIME_PAGES],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_document_but_the_results_states_a_time(doc):
    found = durations(doc.read_text())
    assert not found, f"{doc.name} states {found}: link to docs/results.md#time instead"


def test_the_duration_check_catches_what_it_is_for():
    said = ("It takes about 36 minutes from a fresh clone", "the simulated default takes 20 to 31 minutes",
            "(a third of a second a detection)", "refinement takes 250-340 ms a detection", "363-473 ms",
            "a quarter to a third of a second", "capture 109 s", "about 200-290 images a second", "5 ms")
    assert all(durations(s) for s in said), [s for s in said if not durations(s)]
    assert not durations("30 degrees, 24 px, 1500 steps, 5 deg 5 cm, 3 loops of 16 cameras, 2 cores, 64 px input")


SETTING_SECTIONS = ("capture", "backgrounds", "testsets", "nerf_fit", "watch", "label_boxes", "learn", "check",
                    "crop_pose", "evaluate", "refine")
KEY = rf"(?:`|\*\*)(?P<key>(?:{'|'.join(SETTING_SECTIONS)})(?:\.\w+)+)(?:`|\*\*)"
NUMBER = r"-?\d+(?:\.\d+)?"
# What a page says a setting's default is: `key` (100), `key` (default 0.15), `key`, `X` by default,
# **key** (default 128, ...), 24 px (`key`)
DEFAULT_CLAIMS = (re.compile(rf"{KEY}\s*\((?P<value>{NUMBER})[,)\s]"),
                  re.compile(rf"{KEY}\s*\(default:?\s+`?(?P<value>[\w.-]+)`?[,)\s]"),
                  re.compile(rf"{KEY},\s*`?(?P<value>[\w.-]+)`? by default"),
                  re.compile(rf"(?P<value>{NUMBER})(?:\s+[a-z]+){{0,2}}\s+\({KEY}[),]"))
SETTING = re.compile(rf"`(?P<key>(?:{'|'.join(SETTING_SECTIONS)})\.[\w.*]+)")
FILE_SUFFIXES = (".json", ".py", ".md", ".yaml", ".csv", ".png", ".pt", ".txt")


def _settings() -> dict:
    """{section.key...: default} of every setting of every section, the fixed ones too."""
    import dataclasses
    import typing

    from drwlc.pipeline.sections import section_class

    def walk(cls, prefix):
        hints = typing.get_type_hints(cls)
        out = {}
        for f in dataclasses.fields(cls):
            kind, key = hints[f.name], f"{prefix}.{f.name}"
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            out[key] = default
            if dataclasses.is_dataclass(kind) and isinstance(kind, type):
                out.update(walk(kind, key))
        return out

    return {k: v for name in SETTING_SECTIONS for k, v in walk(section_class(name), name).items()}


def _same(said: str, default) -> bool:
    value = yaml.safe_load(said)
    if isinstance(default, bool) or isinstance(value, bool) or not isinstance(default, (int, float)):
        return value == default or str(value) == str(default)
    return isinstance(value, (int, float)) and abs(value - default) <= 1e-9 * max(1.0, abs(default))


@pytest.mark.parametrize("doc", CURRENT_DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_default_a_document_states_is_the_declared_one(doc):
    settings, text = _settings(), doc.read_text()
    for pattern in DEFAULT_CLAIMS:
        for m in pattern.finditer(text):
            key, said = m.group("key"), m.group("value")
            assert key in settings, f"{doc.name}: {key} is no setting"
            assert _same(said, settings[key]), f"{doc.name}: says {key} is {said}, its default is {settings[key]!r}"


@pytest.mark.parametrize("doc", CURRENT_DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_setting_a_document_names_exists(doc):
    settings = _settings()
    for m in SETTING.finditer(doc.read_text()):
        key = m.group("key").rstrip(".")
        if key.endswith(FILE_SUFFIXES):
            continue
        if "*" in key:
            prefix = key.split("*")[0]
            assert any(k.startswith(prefix) for k in settings), f"{doc.name}: no setting matches {key}"
        else:
            assert key in settings, f"{doc.name}: {key} is no setting (removed? docs/experiments.md)"


def test_the_setting_checks_catch_what_they_are_for():
    settings = _settings()
    assert "refine.subset" in settings and "learn.model.pose_head" not in settings
    assert "refine.flip_start" not in settings and "check.composite.light" not in settings
    claims = [(m.group("key"), m.group("value")) for p in DEFAULT_CLAIMS
              for m in p.finditer("over `evaluate.bootstrap` (1000) resamples; a 24 px object "
                                  "(`evaluate.detection.min_object_px`); **capture.size** (default 128, ...)")]
    assert sorted(claims) == [("capture.size", "128"), ("evaluate.bootstrap", "1000"),
                              ("evaluate.detection.min_object_px", "24")]
    assert _same("1000", settings["evaluate.bootstrap"]) and not _same("100", settings["evaluate.bootstrap"])
