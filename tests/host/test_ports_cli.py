"""``mamr-host ports`` by the real command: what pyserial sees on this machine, nothing else."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from serial.tools import list_ports


def mamr(*args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.run([sys.executable, "-m", "mamr_host.cli", *args], capture_output=True,
                          text=True, env=env, timeout=60)


def test_ports_lists_every_serial_port_pyserial_finds():
    expected = {p.device for p in list_ports.comports()}
    out = mamr("ports", "--json")
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert {r["device"] for r in rows} == expected
    assert [r["board"] for r in rows] == sorted((r["board"] for r in rows), reverse=True)
    text = mamr("ports")
    assert text.returncode == 0
    for device in expected:
        assert device in text.stdout
    if not expected:
        assert "no serial ports found" in text.stdout
    boards = mamr("ports", "--board-only").stdout.split()
    assert set(boards) == {r["device"] for r in rows if r["board"]}
    assert "exit status" in mamr("ports", "--help").stdout
