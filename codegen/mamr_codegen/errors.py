"""Errors a user can act on: the CLI prints them as one line, never as a traceback."""

from __future__ import annotations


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
