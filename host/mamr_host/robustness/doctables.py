"""The tables of docs/robustness.md, generated from the code that defines them.

``python3 -m mamr_host.robustness.doctables`` rewrites the marked blocks of the doc;
tests/host/test_robustness_docs.py fails when the doc is stale.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mamr_codegen.docblocks import splice_generated

from .. import firmware_build
from . import classify
from .uncertainty import KNOWN

DOC = firmware_build.ROOT / "docs" / "robustness.md"
END = "<!-- end generated -->"


def keys_table() -> str:
    rows = ["| key | unit | allowed |", "|---|---|---|"]
    for section, keys in KNOWN.items():
        for key, (unit, lo, hi) in keys.items():
            rows.append(f"| `{section}.{key}` | {unit} | {lo:g} to {hi:g} |")
    return "\n".join(rows) + "\n"


def classes_table() -> str:
    rows = ["| class | meaning |", "|---|---|"]
    rows += [f"| `{c}` | {classify.DESCRIPTIONS[c].replace('|', '&#124;')} |"
             for c in classify.CLASSES]
    return "\n".join(rows) + "\n"


def knobs_table() -> str:
    from ..tuning.space import KNOBS

    rows = ["| knob | kind | range | unit |", "|---|---|---|---|"]
    rows += [f"| `{k.name}` | {k.kind} | {k.lo:g} to {k.hi:g} | {k.unit} |" for k in KNOBS]
    return "\n".join(rows) + "\n"


TABLES = {"keys": keys_table, "classes": classes_table, "knobs": knobs_table}


def render(text: str) -> str:
    """``text`` with every generated block replaced by the current table."""
    for name, table in TABLES.items():
        text = splice_generated(text, f"<!-- generated: {name} ", END, table(), DOC.name)
    return text


def main(argv: list[str] | None = None) -> int:
    path = Path((argv or sys.argv[1:] or [str(DOC)])[0])
    text = path.read_text(encoding="utf-8")
    new = render(text)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
