"""Documentation that restates a default is checked against the code."""

import re
from pathlib import Path

import pytest

from ftf_mj.scenarios import SCENARIOS, get_scenario

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _rows():
    section = None
    for line in (DOCS / "scenarios.md").read_text().splitlines():
        head = re.match(r"^## (\S+)", line)
        if head:
            section = head.group(1) if head.group(1) in SCENARIOS else None
            continue
        row = re.match(r"^\| `([\w.]+)` \| ([^|]+) \|", line)
        if row and section:
            yield section, row.group(1), row.group(2).strip()


ROWS = list(_rows())


def test_docs_have_rows_for_each_preset_section():
    assert {s for s, _, _ in ROWS} >= {"agents", "agents-paper"}
    assert len(ROWS) > 20


@pytest.mark.parametrize("scenario, key, documented", ROWS)
def test_documented_default_matches_code(scenario, key, documented):
    value = get_scenario(scenario)
    for part in key.split("."):
        value = getattr(value, part)
    assert str(value) == documented, f"{scenario}: {key} is {value!r} in code"
