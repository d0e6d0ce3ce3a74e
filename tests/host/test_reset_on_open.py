"""Workflows on a board that resets whenever the port opens, as a genuine UNO does (DTR): the
virtual board's --reset-on-open mode, and the host commands that must survive it."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from mamr_host import protocol as P
from mamr_host.board_client import BoardClient
from mamr_host.link import open_link
from mamr_host.runlog import read_run_log
from mamr_host.virtual_board import VirtualBoard

CLI = [sys.executable, "-m", "mamr_host.cli"]
NAME = "align_drive_mN"
DEFAULT = P.param_by_name(NAME).default


@pytest.fixture
def uno():
    vb = VirtualBoard(reset_on_open=True)
    vb.start_thread()
    yield vb
    vb.close()


def _session(vb, work):
    with open_link(f"pty:{vb.path}") as link:
        client = BoardClient(link)
        client.handshake(wait=2.0)
        result = work(client)
    # the board sees a close by polling (~2 ms); separate commands are separate processes,
    # far slower than that, but two sessions in one test could reopen within one poll
    time.sleep(0.05)
    return result


def test_every_open_resets_ram_but_not_the_eeprom(uno):
    _session(uno, lambda c: c.set_param(NAME, 3000))
    assert _session(uno, lambda c: c.get_param(NAME)["value"]) == DEFAULT  # lost with the reset
    assert uno.resets == 2

    def set_and_save(c):
        c.set_param(NAME, 3100)
        c.save_params()
    _session(uno, set_and_save)
    assert _session(uno, lambda c: (c.get_param(NAME)["value"], c.info.mode)) == (3100, "IDLE")
    assert uno.resets == 4


def test_a_board_without_the_mode_keeps_ram_between_opens():
    vb = VirtualBoard()
    vb.start_thread()
    try:
        _session(vb, lambda c: c.set_param(NAME, 3000))
        assert _session(vb, lambda c: c.get_param(NAME)["value"]) == 3000
        assert vb.resets == 0
    finally:
        vb.close()


@pytest.fixture
def uno_cli(tmp_path):
    proc = subprocess.Popen([*CLI, "virtual-board", "--link", str(tmp_path / "board"),
                             "--status-s", "0", "--reset-on-open"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    path = proc.stdout.readline().strip()
    assert path == str(tmp_path / "board"), proc.stderr.read()
    yield f"pty:{path}"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=10)


def _mamr(*args):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=60, check=False)


def test_params_set_says_the_value_lives_until_reset_and_stream_param_applies_it(uno_cli,
                                                                               tmp_path):
    out = _mamr("params", "set", NAME, "3000", "--port", uno_cli)
    assert out.returncode == 0, out.stderr
    assert "RAM only" in out.stdout and "--save" in out.stdout and "stream --param" in out.stdout
    got = _mamr("params", "get", NAME, "--port", uno_cli, "--json")
    assert f'"value": {DEFAULT}' in got.stdout                   # the open reset it
    log = tmp_path / "run.csv"
    out = _mamr("stream", "--port", uno_cli, "--source", "sim?c0=0,0.3,0&speed=4",
                "--param", f"{NAME}=3000", "--param", "drive_min_mN=2500", "--goal", "3,0,0",
                "--duration", "1", "--log", str(log), "--quiet")
    assert out.returncode == 0, out.stderr
    meta, _rows = read_run_log(log)
    assert meta["parameters"][NAME] == 3000 and meta["parameters"]["drive_min_mN"] == 2500
    bad = _mamr("stream", "--port", uno_cli, "--source", "sim", "--param", "nope=1")
    assert bad.returncode == 2 and "nope" in bad.stderr and "Traceback" not in bad.stderr


def test_a_serial_port_is_left_with_dtr_up_after_close():
    """HUPCL off after the first open: closing keeps DTR asserted, so the next open gives a
    UNO no reset edge (a pty stands in for /dev/ttyACM0; its termios flags are real)."""
    import os
    import termios

    from mamr_host.link import SerialLink

    master, slave = os.openpty()
    try:
        attrs = termios.tcgetattr(slave)
        attrs[2] |= termios.HUPCL
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        link = SerialLink(os.ttyname(slave), pty=False)
        assert link.resets_on_open
        link.close()
        assert not termios.tcgetattr(slave)[2] & termios.HUPCL
    finally:
        os.close(master)
        os.close(slave)
