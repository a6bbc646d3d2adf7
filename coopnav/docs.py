"""Generated README sections (kept in sync by tests/test_platform_docs.py).

    python -m coopnav.docs   # rewrites the generated blocks of README.md in place
"""

from __future__ import annotations

import re
import sys

from coopnav import ROOT, topics


def topic_table_md() -> str:
    rows = ["| key | type | publisher | nominal rate (Hz, sim time) |", "|---|---|---|---|"]
    for t in topics.table():
        rate = "event" if t.rate_hz == 0 else f"{t.rate_hz:g}"
        rows.append(f"| `{t.key}` | `{t.type}` | {t.publisher} | {rate} |")
    return "\n".join(rows)


BLOCKS = {"topic-table": topic_table_md}


def render(text: str) -> str:
    for name, fn in BLOCKS.items():
        # an empty block (BEGIN and END on adjacent lines) is filled too
        pattern = re.compile(rf"(<!-- BEGIN {name} -->\n)(?:.*?\n)?(<!-- END {name} -->)", re.S)
        text = pattern.sub(lambda m, fn=fn: m.group(1) + fn() + "\n" + m.group(2), text)
    return text


def main() -> int:
    readme = ROOT / "README.md"
    readme.write_text(render(readme.read_text()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
