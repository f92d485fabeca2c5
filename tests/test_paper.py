"""drwlc.evaluation.paper holds the paper's Tables 1 and 2 exactly as the LaTeX source prints them.

The tables are parsed from the paper's .tex (``../shared/paper/dr-wlc.tex`` beside the
repository, as DESIGN.md places it; ``DRWLC_PAPER_TEX`` points elsewhere), so a typo in the
module fails here. Without the paper on disk the comparison with it is skipped; the
internal checks (global averages, view counts) run anyway.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from drwlc.evaluation import paper

ROOT = Path(__file__).resolve().parents[1]
TEX = Path(os.environ.get("DRWLC_PAPER_TEX", ROOT.parent / "shared" / "paper" / "dr-wlc.tex"))
NUMBER = r"(\d+\.\d+)"
ROW_END = r"\s*\\\\"


def table_body(tex: str, label: str) -> str:
    """The text of the table environment labelled `label`, colour and bold wrappers removed."""
    for block in re.findall(r"\\begin\{table\}(.*?)\\end\{table\}", tex, flags=re.S):
        if f"\\label{{{label}}}" in block:
            return re.sub(r"\\textcolor\[rgb\]\{[^}]*\}\{\\textbf\{([^}]*)\}\}", r"\1", block)
    raise AssertionError(f"{TEX}: no table labelled {label}")


def parse_table1(tex: str) -> tuple[dict, dict]:
    body = table_body(tex, "tab:1")
    grid_part, global_part = body.split("\\end{tabular}")[:2]
    cells = {}
    for group in grid_part.split("\\midrule")[1:]:
        steps = re.search(r"theta\$ step: (\d+).*?phi\$ step: (\d+)", group, flags=re.S)
        assert steps, f"a Table 1 block without its steps: {group[:80]!r}"
        theta_step, phi_step = int(steps.group(1)), int(steps.group(2))
        rows = re.findall(r"^\s*(Loop|Helix|Random)\s*&\s*(\d+)\s*&[^&]*&\s*" + r"\s*&\s*".join([NUMBER] * 4) + ROW_END,
                          group, flags=re.M)
        assert len(rows) == 3, f"Table 1 block ({theta_step}, {phi_step}): {len(rows)} rows"
        for name, views, *values in rows:
            cells[(name.lower(), theta_step, phi_step)] = (int(views), *map(float, values))
    averages = {name.lower(): tuple(map(float, values)) for name, *values in re.findall(
        r"(Loop|Helix|Random)\s*&\s*" + r"\s*&\s*".join([NUMBER] * 4) + ROW_END, global_part, flags=re.S)}
    return cells, averages


def parse_table2(tex: str) -> dict:
    body = table_body(tex, "tab:2")
    rows = {}
    for group in body.split("\\midrule")[1:]:
        stage = "learn" if "{Learning}" in group else "check" if "{Checking}" in group else None
        assert stage, f"a Table 2 block of no stage: {group[:80]!r}"
        found = re.findall(r"(Loop|Helix|Random)\]?\[[^&]*&\s*" + r"\s*&\s*".join([NUMBER] * 4) + ROW_END, group)
        assert len(found) == 3, f"Table 2 {stage}: {len(found)} rows"
        for name, *values in found:
            rows[(stage, name.lower())] = tuple(map(float, values))
    return rows


def as_tuple(row: paper.Published) -> tuple:
    return (row.map, row.theta_deg, row.phi_deg, row.gamma)


@pytest.fixture(scope="module")
def tex() -> str:
    if not TEX.is_file():
        pytest.skip(f"{TEX}: the paper's source is not on this machine")
    return TEX.read_text(encoding="utf-8")


def test_table1_matches_the_tex(tex):
    cells, averages = parse_table1(tex)
    assert len(cells) == 12 and set(cells) == set(paper.TABLE1)
    for key, (views, *values) in cells.items():
        assert views == paper.TABLE1_VIEWS[key[1:]], key
        assert as_tuple(paper.TABLE1[key]) == tuple(values), key
    assert {k: as_tuple(v) for k, v in paper.TABLE1_GLOBAL.items()} == averages
    assert [k[1:] for k in cells][::3] == list(paper.TABLE1_STEPS)  # the paper's row order


def test_table2_matches_the_tex(tex):
    rows = parse_table2(tex)
    assert {k: as_tuple(v) for k, v in paper.TABLE2.items()} == rows
    assert "3420" in table_body(tex, "tab:2") and "R[5000]" in table_body(tex, "tab:2")
    assert re.search(r"training epochs of all strategies are 1000 with the same learning rate of 0\.001", tex)
    assert "1800 images" in tex and "5400 new images" in tex


def test_global_averages_are_the_means_of_the_four_settings():
    """The paper's global averages agree with its cells (to its rounding): a check on both."""
    for strategy, avg in paper.TABLE1_GLOBAL.items():
        for column in ("map", "theta_deg", "phi_deg", "gamma"):
            mean = sum(getattr(paper.TABLE1[(strategy, *s)], column) for s in paper.TABLE1_STEPS) / 4
            assert abs(mean - getattr(avg, column)) <= 0.0005 + 1e-9, (strategy, column)


def test_paper_value_and_cells():
    row = paper.TABLE2[("check", "random")]
    assert paper.paper_value(row, "map") == 0.850 and paper.paper_value(row, "gamma_abs_err") == 0.507
    assert paper.paper_value(row, "ap50") is None and paper.paper_value(None, "map") is None
    assert paper.beside(0.8834, 0.772) == "0.883 (0.772)" and paper.beside(2.137, 37.445, 2) == "2.14 (37.445)"
    assert paper.beside(None, 0.5) == "- (0.500)" and paper.beside(0.5, None) == "0.500"
