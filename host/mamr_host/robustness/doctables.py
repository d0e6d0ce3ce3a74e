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
    import argparse

    ap = argparse.ArgumentParser(
        prog="python3 -m mamr_host.robustness.doctables",
        description="Rewrite the generated tables (uncertainty keys, failure classes, tuning "
                    "knobs) of docs/robustness.md from the code that defines them.")
    ap.add_argument("doc", nargs="?", type=Path, default=DOC,
                    help="the page to rewrite (default: docs/robustness.md)")
    args = ap.parse_args(argv)
    try:
        text = args.doc.read_text(encoding="utf-8")
    except OSError as exc:
        ap.error(f"{args.doc}: cannot read it ({exc.strerror})")
    new = render(text)
    if new != text:
        args.doc.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
