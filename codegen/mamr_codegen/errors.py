"""Errors a user can act on: the CLI prints them as one line, never as a traceback."""

from __future__ import annotations

import argparse
import os
import sys


class UserError(Exception):
    """Bad input (file, key, value): the message names the culprit."""


class SpecError(UserError):
    """A controller spec that cannot be used, located by file and key path.

    The message always reads ``FILE: KEY: expected ..., found ...`` so a user can go straight to the
    offending line of the TOML (or .fis) file.
    """

    def __init__(self, source: str, key: str, expected: str, found: object) -> None:
        self.source = source
        self.key = key
        self.expected = expected
        self.found = found
        super().__init__(f"{source}: {key}: expected {expected}, found {found!r}")


def run_cli(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen sub-command; the exit status.

    The one front door of both CLIs (``mamr-codegen`` and ``mamr-host``): a :class:`UserError`
    is one line naming the program (status 2), Ctrl-C is one line (130), and a reader that
    closes the pipe early (``| head``) ends the output quietly (0). No sub-command prints help.
    """
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        if exc.code in (0, None):  # --help, --version: argparse's own way out
            raise
        return exc.code if isinstance(exc.code, int) else 2  # a usage error: a status, not a raise
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Python flushes stdout again at exit and would report the same broken pipe there.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
