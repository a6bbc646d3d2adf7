"""README's generated sections match their sources (the topic table)."""

from coopnav import ROOT
from coopnav.docs import render


def test_readme_generated_blocks_are_current():
    text = (ROOT / "README.md").read_text()
    assert "<!-- BEGIN topic-table -->" in text
    assert render(text) == text, "README is stale: run `python -m coopnav.docs`"
