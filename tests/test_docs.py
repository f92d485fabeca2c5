"""The README and docs/: generated tables match the committed metrics, links resolve, the README
stays short and its commands are ones the help shows, `dvc metrics show` fits a wide terminal."""

from __future__ import annotations

import argparse
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from drwlc.cli import parser as cli
from drwlc.core.io import read_json
from drwlc.evaluation import docs_tables
from drwlc.evaluation.tables import HEADLINE_KEYS, headline

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MAX_COLUMNS = 250


def test_committed_tables_match_the_committed_metrics():
    assert docs_tables.regenerate(ROOT, ROOT / docs_tables.METRICS, check=True) == [], \
        "run `python -m drwlc.evaluation.docs_tables` after a pipeline run"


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


def test_summary_markdown_prints_the_readme_table(capsys):
    assert cli.main(["summary", "--markdown", "--metrics", str(ROOT / docs_tables.METRICS),
                     "--params", str(ROOT / "params.yaml")]) == 0
    printed = capsys.readouterr().out.strip()
    assert printed and printed in (ROOT / "README.md").read_text()


def test_readme_is_at_most_200_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of a markdown file's headings."""
    heads = re.findall(r"^#+ (.+)$", path.read_text(), re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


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


def test_readme_drwlc_commands_are_ones_the_help_shows():
    commands = [c for c in _readme_commands() if c[0] == "drwlc"]
    assert len(commands) >= 3
    parser = cli.build_parser()
    for command in commands:
        args = parser.parse_args(command[1:])  # exits (SystemExit) on an option the parser lacks
        help_text = _subparsers(parser)[args.command].format_help()
        for word in command[2:]:
            if word.startswith("--"):
                assert word in help_text, f"{' '.join(command)}: {word} not in the help"


def test_readme_make_and_python_commands_exist():
    makefile = (ROOT / "Makefile").read_text()
    for command in _readme_commands():
        if command[0] == "make":
            assert re.search(rf"^{command[1]}:", makefile, re.M), command
        if command[:2] == ["python", "-m"]:
            assert (ROOT / (command[2].replace(".", "/") + ".py")).is_file(), command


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
    expected = headline(read_json(ROOT / docs_tables.METRICS))
    folder = ROOT / "reports/evaluate/headline"
    assert sorted(p.stem for p in folder.glob("*.json")) == sorted(expected)
    for set_name, models in expected.items():
        assert read_json(folder / f"{set_name}.json") == models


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
