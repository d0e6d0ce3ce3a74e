"""The bad-input matrix: every option of every sub-command of both CLIs, fed the bad values its
own declared check knows it must refuse, exits 2 with one line that names the option.

Generated from the argparse definitions at collection time, so an option added tomorrow is in
the matrix the moment it exists; one declared without a check from the validation layer
(``mamr_codegen.validate`` / ``mamr_host.validate``) or ``choices=`` fails
``test_every_option_declares_a_check`` by name.
"""

from __future__ import annotations

import pytest

from mamr_host.climatrix import CLIS, argv_with, bad_values, is_checked, options, parser_at

OPTIONS = options()


@pytest.mark.parametrize("what,prog,path,action", OPTIONS, ids=[o[0] for o in OPTIONS])
def test_every_option_declares_a_check(what, prog, path, action):
    assert is_checked(action), (
        f"{what}: no validation: declare type= from mamr_host.validate / mamr_codegen.validate "
        f"(number, integer, output_file, input_file, source_url, ...) or choices=, found "
        f"type={getattr(action.type, '__name__', action.type)!r}")


@pytest.mark.parametrize("what,prog,path,action", OPTIONS, ids=[o[0] for o in OPTIONS])
def test_bad_values_exit_2_with_one_line_naming_the_option(what, prog, path, action, tmp_path,
                                                           monkeypatch, capsys):
    if not is_checked(action):
        pytest.skip("no check declared (test_every_option_declares_a_check fails for it)")
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.chdir(tmp_path)  # relative defaults (sweep.csv) are checked here, not in the repo
    root = CLIS[prog].build_parser()
    sub = parser_at(prog, path)
    for value in bad_values(action, scratch):
        argv = argv_with(path, sub, action, value)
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
    for module, argv in ((CLIS['mamr-host'], ["sim", "--seed", "-1"]),
                         (CLIS['mamr-host'], ["stream", "--port", "sil:", "--source", "sim", "--rate=inf"]),
                         (CLIS['mamr-codegen'], ["report", "--points", "0"])):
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
