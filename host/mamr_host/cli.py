"""``mamr-host``: the lab's command line (sim, stream, firmware, board commands, plots).

Sub-commands live one per module in :mod:`mamr_host.commands`; this module only discovers them,
parses, and turns expected failures (:class:`mamr_host.errors.UserError`) into one clear line.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from mamr_codegen.errors import run_cli

from . import __version__, commands
from .validate import OneLineParser


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="mamr-host",
        description="Host tools for the MAMR brake-steered robot: simulate the parking controller "
        "(SIL/PIL), build and talk to the UNO firmware, stream mocap poses, and plot logs.",
    )
    parser.add_argument("--version", action="version", version=f"mamr-host {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_cli(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
