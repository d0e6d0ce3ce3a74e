"""End to end, as a lab runs it: `mamr-host virtual-board` in one process, `mamr-host stream`
in another, talking over a real pty with the real protocol."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mamr_host.runlog import events, read_run_log, sample_rows

CLI = [sys.executable, "-m", "mamr_host.cli"]


def mamr(*args, timeout=60.0, cwd=None):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, check=False)


@pytest.fixture
def board(tmp_path):
    proc = subprocess.Popen([*CLI, "virtual-board", "--link", str(tmp_path / "board"),
                             "--status-s", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    path = proc.stdout.readline().strip()  # the contract: the pty path on the first line
    assert path == str(tmp_path / "board"), proc.stderr.read()
    yield proc, f"pty:{path}"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=10)


def _data(log):
    meta, rows = read_run_log(log)
    return meta, rows, sample_rows(rows)


def _board_mode(port) -> str:
    out = mamr("info", "--port", port, "--json")
    assert out.returncode == 0, out.stderr
    import json
    return json.loads(out.stdout)["mode"]


def test_sim_parks_then_its_replay_parks_the_board_again(board, tmp_path):
    _proc, port = board
    sim_log = tmp_path / "hil.csv"
    out = mamr("stream", "--port", port, "--source", "sim?c0=0,0.3,0&speed=4",
               "--goal", "3,0,0", "--free-x", "--stop-when-parked", "0.6", "--duration", "30",
               "--log", str(sim_log), "--quiet")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == str(sim_log)
    meta, rows, d = _data(sim_log)
    assert meta["firmware"]["protocol_hash"] and "--free-x" in meta["command"]
    assert d["mode"][-1] == "PARKED" and abs(d["y"][-1]) < 0.03 and abs(d["theta"][-1]) < 3
    assert np.all(np.diff(d["seq"]) == 1)  # no pose lost or reordered in the log
    # Every valid pose got its telemetry, or the board counted it lost: 400 poses/s (speed=4)
    # fill 80 % of the wire with TELEMETRY, and a host stalled by a busy machine catches up in
    # a burst the UNO's reply path cannot hold (the virtual board models it). A host stalled
    # > 50 ms sends an invalid "stale" pose instead, by design, so invalid rows may appear.
    lost = int(np.sum(d["mode"][d["valid"] == 1] == ""))
    counted = int(np.nanmax(d["tx_overruns"]))
    assert counted <= lost <= counted + 2 and np.mean(d["valid"]) > 0.98
    assert "STOP (ACK)" in [e for _t, e in events(rows)]

    replay_log = tmp_path / "replay.csv"
    out = mamr("stream", "--port", port, "--source", f"replay:{sim_log}", "--goal", "3,0,0",
               "--free-x", "--log", str(replay_log), "--quiet")
    assert out.returncode == 0, out.stderr
    _meta, _rows, r = _data(replay_log)
    replayed = np.array([not str(x).startswith("stale") for x in r["reason"]])
    assert replayed.sum() == len(d["seq"])  # every recorded pose replayed once, in order
    assert np.array_equal(r["t_capture"][replayed], d["t"])
    assert "PARKED" in set(r["mode"])

    png = tmp_path / "fig.png"
    out = mamr("plot", str(sim_log), "--overlay", str(replay_log), "-o", str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_sigint_leaves_a_valid_log_and_a_stop_on_the_wire(board, tmp_path):
    _proc, port = board
    log = tmp_path / "ctrlc.csv"
    proc = subprocess.Popen([*CLI, "stream", "--port", port, "--source", "sim",
                             "--goal", "2.3,0,0", "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:  # wait until the run is armed and streaming
        if log.exists() and log.read_text().count("\n") > 60:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "STOP acknowledged" in err
    _meta, rows, d = _data(log)
    texts = [e for _t, e in events(rows)]
    assert texts[-2:] == ["STOP (ACK)", "end: SIGINT"]
    assert len(d["seq"]) > 40 and np.all(np.diff(d["seq"]) == 1)
    assert _board_mode(port) == "STOPPED"


def test_pulled_cable_is_survived(board, tmp_path):
    proc, port = board
    log = tmp_path / "cable.csv"
    stream = subprocess.Popen([*CLI, "stream", "--port", port, "--source", "sim?c0=0,0.3,0",
                               "--goal", "3,0,0", "--free-x", "--duration", "4",
                               "--log", str(log)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    proc.send_signal(signal.SIGUSR1)  # unplug for 0.5 s, then plug back in
    _out, err = stream.communicate(timeout=30)
    assert stream.returncode == 0, err
    assert "link lost" in err and "1 reconnects" in err
    _meta, rows, d = _data(log)
    t_back = next(t for t, e in events(rows) if e.startswith("link back"))
    assert np.sum((d["t"] > t_back) & (d["mode"] == "ALIGN")) > 20


def test_errors_are_one_line_and_help_teaches(tmp_path):
    out = mamr("stream", "--port", "/dev/ttyNOPE", "--source", "sim", cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "no such port /dev/ttyNOPE" in out.stderr
    helptext = mamr("stream", "--help").stdout
    assert "examples:" in helptext and "udp://" in helptext and "replay:" in helptext
    for cmd in (["virtual-board"], ["calibrate"], ["plot"], ["params"], ["goal"], ["info"]):
        assert "example" in mamr(*cmd, "--help").stdout, cmd
    out = mamr("params", "set", "kp_x_mN_per_m", "fast", "--port", "sil:")
    assert out.returncode == 2 and "argument VALUE: expected an integer" in out.stderr
