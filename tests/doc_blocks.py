"""The code blocks of the README and docs/, as written, for the tests that run them."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(?P<lang>[\w-]*)\n(?P<body>.*?)^```$", re.S | re.M)


def code_blocks(doc: str | Path, language: str | None = None) -> list[str]:
    """The fenced blocks of a markdown file (relative to the repository), optionally of one language."""
    text = (ROOT / doc).read_text()
    return [m.group("body") for m in FENCE.finditer(text) if language is None or m.group("lang") == language]


def section_block(doc: str | Path, heading: str, language: str = "python") -> str:
    """The first `language` block under the heading `heading` (its text without the #s)."""
    text = (ROOT / doc).read_text()
    match = re.search(rf"^#+ {re.escape(heading)}\n(?P<section>.*?)(?=^#+ |\Z)", text, re.S | re.M)
    assert match, f"{doc}: no heading {heading!r}"
    blocks = [m.group("body") for m in FENCE.finditer(match.group("section")) if m.group("lang") == language]
    assert blocks, f"{doc}: no {language} block under {heading!r}"
    return blocks[0]
