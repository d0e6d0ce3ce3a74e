"""The bad-input matrix of both CLIs: every value-taking option of every sub-command, and the bad
values its declared check (``mamr_codegen.validate`` / ``mamr_host.validate``, or ``choices=``)
knows it must refuse.

Built from the argparse definitions, so an option added tomorrow is in the matrix the moment it
exists. tests/host/test_cli_matrix.py feeds every bad value and wants exit 2 with one line that
names the option; scripts/safety_figures.py counts the same matrix for docs/safety.md.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

from mamr_codegen import cli as codegen_cli
from mamr_codegen.validate import Check, is_checked

from . import cli as host_cli

CLIS: dict[str, ModuleType] = {"mamr-codegen": codegen_cli, "mamr-host": host_cli}
# Actions that take no value, or are argparse's own.
VALUELESS = (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction,
             argparse._StoreConstAction, argparse._CountAction)

#: (id, cli name, command path, action): one matrix row.
Row = tuple[str, str, tuple[str, ...], argparse.Action]


def walk(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
         ) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(command path, parser) for every parser that runs a command, depth first."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for sub in subs:
        for name, child in sub.choices.items():
            yield from walk(child, (*path, name))


def options() -> list[Row]:
    """Every value-taking option and positional of both CLIs."""
    out = []
    for prog, module in CLIS.items():
        for path, parser in walk(module.build_parser()):
            for action in parser._actions:
                if isinstance(action, VALUELESS) or action.nargs == 0:
                    continue
                label = action.option_strings[-1] if action.option_strings else action.dest
                out.append((f"{prog} {' '.join(path)} {label}", prog, path, action))
    return out


def option_name(action: argparse.Action) -> str:
    """How the option is spelled (``-o/--out``), or the positional's name."""
    return "/".join(action.option_strings) if action.option_strings else action.dest


def bad_values(action: argparse.Action, scratch: Path) -> list[str]:
    """Values the option's check must refuse (files and folders made in ``scratch``)."""
    if isinstance(action.type, Check):
        return action.type.bad_values(scratch)
    if action.choices is not None:
        return ["not-one-of-the-choices", ""]
    return []


def argv_with(parser_path: tuple[str, ...], parser: argparse.ArgumentParser,
              action: argparse.Action, value: str) -> list[str]:
    """A command line that gives ``action`` the ``value`` (earlier positionals: examples)."""
    if action.option_strings:
        # --opt=VALUE: a value starting with '-' is then never mistaken for an option.
        return [*parser_path, f"{action.option_strings[-1]}={value}"]
    before = []
    for other in parser._actions:
        if other.dest == action.dest:
            break
        if not other.option_strings and not isinstance(other, VALUELESS):
            example = other.type.example() if isinstance(other.type, Check) else None
            if example is None:
                raise ValueError(f"{option_name(other)}: its check gives no example value")
            before.append(example)
    return [*parser_path, "--", *before, value]


def parser_at(prog: str, path: tuple[str, ...]) -> argparse.ArgumentParser:
    """The parser of command ``path`` of CLI ``prog``."""
    for p, parser in walk(CLIS[prog].build_parser()):
        if p == path:
            return parser
    raise KeyError(f"{prog}: no command {' '.join(path)!r}")


__all__ = ["CLIS", "VALUELESS", "argv_with", "bad_values", "is_checked", "option_name",
           "options", "parser_at", "walk"]
