"""How every benchmark script hands over its figures: as indented JSON on stdout and, with
``--json FILE``, the same text in FILE (``run_all.py`` reads the files). One place, so the
scripts cannot drift apart in format."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_json_option(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the figures to FILE")


def emit(figures: dict, path: Path | None) -> int:
    """Print ``figures`` and write them to ``path`` when given; the script's exit status (0)."""
    text = json.dumps(figures, indent=2)
    print(text)
    if path:
        path.write_text(text + "\n")
    return 0
