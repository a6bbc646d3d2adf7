"""README's generated sections match their sources (the topic table)."""

from coopnav import ROOT, topics
from coopnav.docs import render


def test_readme_generated_blocks_are_current():
    text = (ROOT / "README.md").read_text()
    assert "<!-- BEGIN topic-table -->" in text
    assert render(text) == text, "README is stale: run `python -m coopnav.docs`"


def test_the_topic_table_lists_every_topic_and_an_empty_block_is_filled():
    text = (ROOT / "README.md").read_text()
    block = text.split("<!-- BEGIN topic-table -->\n")[1].split("<!-- END topic-table -->")[0]
    for t in topics.table():
        assert f"| `{t.key}` | `{t.type}` |" in block, t.key
    empty = "a\n<!-- BEGIN topic-table -->\n<!-- END topic-table -->\nb"
    filled = render(empty)
    assert "| `sim/clock` |" in filled and filled.endswith("\n<!-- END topic-table -->\nb")
    assert render(filled) == filled  # idempotent


def test_the_readme_keeps_every_section_and_its_two_commands():
    """An edit once cut README.md after one paragraph and the suite passed: the sections users look for."""
    text = (ROOT / "README.md").read_text()
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    for needed in ("## Two commands", "## Architecture", "## Messages and topics", "## Scenarios and configuration",
                   "## Launch and supervision", "## Simulator", "## Acoustic link", "## Paper reproduction",
                   "## Command line", "## Benchmarks"):  # fmt: skip
        assert needed in headings, needed
    assert headings[-1] == "## Benchmarks" and "\n| method | high-cost mean PE % (paper)" in text
    two = text.split("## Two commands", 1)[1].split("\n## ", 1)[0]
    assert "coopnav up" in two and "pytest" in two
