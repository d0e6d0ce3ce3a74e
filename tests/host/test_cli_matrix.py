"""The bad-input matrix: every option of every sub-command of both CLIs, fed the bad values its
own declared check knows it must refuse, exits 2 with one line that names the option.

Generated from the argparse definitions at collection time, so an option added tomorrow is in
the matrix the moment it exists; one declared without a check from the validation layer
(``mamr_codegen.validate`` / ``mamr_host.validate``) or ``choices=`` fails
``test_every_option_declares_a_check`` by name.
"""

from __future__ import annotations

import argparse

import pytest

from mamr_codegen import cli as codegen_cli
from mamr_codegen.validate import Check, is_checked
from mamr_host import cli as host_cli

CLIS = {"mamr-codegen": codegen_cli, "mamr-host": host_cli}
# Actions that take no value, or are argparse's own.
_VALUELESS = (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction,
              argparse._StoreConstAction, argparse._CountAction)


def _walk(parser: argparse.ArgumentParser, path: tuple[str, ...]):
    """(command path, parser) for every parser that runs a command, depth first."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for sub in subs:
        for name, child in sub.choices.items():
            yield from _walk(child, (*path, name))


def _options():
    """(id, cli name, command path, action) for every value-taking option and positional."""
    out = []
    for prog, module in CLIS.items():
        for path, parser in _walk(module.build_parser(), ()):
            for action in parser._actions:
                if isinstance(action, _VALUELESS) or action.nargs == 0:
                    continue
                label = action.option_strings[-1] if action.option_strings else action.dest
                out.append((f"{prog} {' '.join(path)} {label}", prog, path, action))
    return out


OPTIONS = _options()


def _name(action: argparse.Action) -> str:
    return "/".join(action.option_strings) if action.option_strings else action.dest


@pytest.mark.parametrize("what,prog,path,action", OPTIONS, ids=[o[0] for o in OPTIONS])
def test_every_option_declares_a_check(what, prog, path, action):
    assert is_checked(action), (
        f"{what}: no validation: declare type= from mamr_host.validate / mamr_codegen.validate "
        f"(number, integer, output_file, input_file, source_url, ...) or choices=, found "
        f"type={getattr(action.type, '__name__', action.type)!r}")


def _bad_values(action: argparse.Action, scratch) -> list[str]:
    if isinstance(action.type, Check):
        return action.type.bad_values(scratch)
    if action.choices is not None:
        return ["not-one-of-the-choices", ""]
    return []


def _argv(parser_path, parser: argparse.ArgumentParser, action, value: str) -> list[str]:
    if action.option_strings:
        # --opt=VALUE: a value starting with '-' is then never mistaken for an option.
        return [*parser_path, f"{action.option_strings[-1]}={value}"]
    before = []
    for other in parser._actions:
        if other.dest == action.dest:
            break
        if not other.option_strings and not isinstance(other, _VALUELESS):
            example = other.type.example() if isinstance(other.type, Check) else None
            assert example is not None, f"{_name(other)}: its check gives no example value"
            before.append(example)
    return [*parser_path, "--", *before, value]


def _parser_at(prog: str, path: tuple[str, ...]) -> argparse.ArgumentParser:
    for p, parser in _walk(CLIS[prog].build_parser(), ()):
        if p == path:
            return parser
    raise AssertionError(path)


@pytest.mark.parametrize("what,prog,path,action", OPTIONS, ids=[o[0] for o in OPTIONS])
def test_bad_values_exit_2_with_one_line_naming_the_option(what, prog, path, action, tmp_path,
                                                           monkeypatch, capsys):
    if not is_checked(action):
        pytest.skip("no check declared (test_every_option_declares_a_check fails for it)")
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.chdir(tmp_path)  # relative defaults (sweep.csv) are checked here, not in the repo
    root = CLIS[prog].build_parser()
    sub = _parser_at(prog, path)
    for value in _bad_values(action, scratch):
        argv = _argv(path, sub, action, value)
        with pytest.raises(SystemExit) as exc:
            root.parse_args(argv)
            pytest.fail(f"{what}: accepted the bad value {value!r} ({prog} {' '.join(argv)})")
        err = capsys.readouterr().err.strip().splitlines()
        assert exc.value.code == 2, f"{what} {value!r}: exit {exc.value.code}"
        assert len(err) == 1, f"{what} {value!r}: expected one line, found {err}"
        named = [s for s in (*action.option_strings, action.dest, action.metavar) if s]
        assert any(n in err[0] for n in named), f"{what} {value!r}: {err[0]!r} does not name it"


def test_the_front_door_returns_2_and_one_line(capsys):
    """Through main() (run_cli): the status is returned, not raised."""
    for module, argv in ((host_cli, ["sim", "--seed", "-1"]),
                         (host_cli, ["stream", "--port", "sil:", "--source", "sim", "--rate=inf"]),
                         (codegen_cli, ["report", "--points", "0"])):
        assert module.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "error: argument" in err[0], err


def test_the_matrix_reaches_every_command():
    """A guard on the walk itself: nested commands (params set, firmware build) are in."""
    commands = {(prog, " ".join(path)) for _, prog, path, _ in OPTIONS}
    for expected in [("mamr-host", "params set"), ("mamr-host", "firmware build"),
                     ("mamr-host", "stream"), ("mamr-host", "virtual-board"),
                     ("mamr-codegen", "eval"), ("mamr-codegen", "import-fis")]:
        assert expected in commands
