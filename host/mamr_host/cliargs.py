"""Argument helpers shared by the ``mamr-host`` sub-commands."""

from __future__ import annotations

import argparse
import re


def allow_negative_triples(parser: argparse.ArgumentParser) -> None:
    """Let "-0.2,0.6,0" be an option's value, not an option (argparse only knows plain numbers).

    The paper's own start, C0 = [-0.20, 0.60, 0], begins with a minus sign.
    """
    parser._negative_number_matcher = re.compile(r"^-\d|^-\.\d")
