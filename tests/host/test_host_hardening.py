"""Regression tests for issue 16: each failure the adversarial pass found on the host side,
driven through the real parsers, the real SIL firmware (sil: link, virtual board on a pty) and
the real motioncapture library. Each of these failed (traceback, hang, wrong status) before."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest
from mamr_host.errors import UserError
from mamr_host.sources.calibration import Calibration
from mamr_host.runlog import RunLogWriter, read_run_log
from mamr_host.sources import Pose, PoseGuard
from mamr_host.sources.udp import DatagramError, encode_binary, parse_binary, parse_json
from mamr_host.virtual_board import BoardEngine, VirtualBoard

CLI = [sys.executable, "-m", "mamr_host.cli"]
CAL = Calibration()


def run_cli(*args, timeout=60.0):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout,
                          check=False)


# --- one malformed datagram ---------------------------------------------------------------------

@pytest.mark.parametrize("text", [
    b'{"t": NaN, "x": 0, "y": 0, "theta": 0}', b'{"t": Infinity, "x": 0, "y": 0, "theta": 0}',
    b'{"t": 1e308, "x": 0, "y": 0, "theta": 0, "frame": Infinity}',
    b'{"t": 1, "x": 0, "y": 0, "theta": 0, "frame": 1e400}',
    b'{"t": 1, "x": 0, "y": 0, "theta": 0, "valid": "false"}',
    b'{"t": 1, "x": 1' + b'0' * 400 + b', "y": 0, "theta": 0}',
    b'{"t": 1, "p": [0, 0, NaN], "q": [1, 0, 0, 0]}', b"[" * 5000,
])
def test_a_malformed_json_datagram_is_refused_not_a_traceback(text):
    try:
        pose, _body = parse_json(text, CAL, 0.0)
    except DatagramError:
        return
    assert not PoseGuard().check(pose).valid, pose  # parsed: then the guard must refuse it


def test_a_binary_datagram_with_nan_time_is_refused():
    with pytest.raises(DatagramError, match="finite"):
        parse_binary(encode_binary(math.nan, 0.1, 0.2, 0.0, 1), CAL)


def test_the_guard_refuses_unusable_capture_times():
    g = PoseGuard()
    for t in (math.nan, math.inf, 1e308):
        assert not g.check(Pose(t, 0.1, 0.2, 0.0)).valid


# --- a stale pose --------------------------------------------------------------------------------

def test_one_old_datagram_after_good_ones_is_never_sent_valid():
    g = PoseGuard()
    for k in range(20):
        assert g.check(Pose(100.0 + 0.01 * k, 0.1, 0.3, 0.01 * k)).valid
    assert not g.check(Pose(95.0, 2.0, 2.0, 0.0)).valid  # far off, from the past
    assert g.check(Pose(100.2, 0.1, 0.3, 0.3)).valid  # the live clock goes on
    # a real restart: advancing frames on the new clock are trusted from the 3rd
    verdicts = [g.check(Pose(0.01 * k, 0.1, 0.3, 0.5 + 0.01 * k)).valid for k in range(5)]
    assert verdicts == [False, False, True, True, True] and g.restarts == 1


def test_a_stale_datagram_mid_stream_goes_out_invalid(tmp_path, udp_bridge):
    """Through the stream and the SIL firmware: the board never steps on the old pose."""
    from mamr_host.stream import StreamConfig
    cfg = StreamConfig(port="sil:", source=udp_bridge.url, log_path=str(tmp_path / "stale.csv"),
                       duration=0.8, stale_timeout=0.5, goal=(2.3, 0.0, 0.0))
    ts = [100 + 0.01 * k for k in range(20)] + [95.0] + [100.2 + 0.01 * k for k in range(5)]
    frames = [{"t": t, "x": 0.0, "y": 2.0 if t == 95.0 else 0.3, "theta": 0.0} for t in ts]
    r, rows = udp_bridge.stream(cfg, frames, delay=0.2)
    far = [i for i, y in enumerate(rows["y"]) if y == 2.0]
    assert len(far) == 1 and rows["valid"][far[0]] == 0 and r.stop_acked
    assert all(abs(e) < 1.0 for e in rows["e_y"] if not math.isnan(e))  # never e_y = 2 m


# --- an unreachable mocap host -------------------------------------------------------------------

@pytest.mark.parametrize("system", ["vicon", "optitrack"])
def test_an_unreachable_mocap_host_ends_with_exit_2_within_the_timeout(system, tmp_path):
    pytest.importorskip("motioncapture")
    t0 = time.monotonic()
    proc = run_cli("stream", "--port", "sil:", "--source", f"{system}://127.0.0.1?body=x&timeout=1.5",
                   "--log", str(tmp_path / "r.csv"), "--quiet", timeout=30)
    assert proc.returncode == 2 and "no answer within 1.5 s" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and time.monotonic() - t0 < 20


def test_ctrl_c_while_the_mocap_connects_ends_the_run_at_once(tmp_path):
    pytest.importorskip("motioncapture")
    p = subprocess.Popen([*CLI, "stream", "--port", "sil:", "--source",
                          "vicon://127.0.0.1?body=x&timeout=60", "--log", str(tmp_path / "r.csv"),
                          "--quiet"], stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    _out, err = p.communicate(timeout=15)  # SIGINT was ignored for > 10 min before
    assert p.returncode == 2 and "abandoned" in err, err


# --- signals and statuses ------------------------------------------------------------------------

def test_two_sigints_10_ms_apart_still_send_stop(tmp_path):
    log = tmp_path / "two.csv"
    p = subprocess.Popen([*CLI, "stream", "--port", "sil:", "--source", "sim?c0=0,0.5,0",
                          "--goal", "2.3,0,0", "--log", str(log), "--quiet"],
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 2000):
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    _out, err = p.communicate(timeout=20)
    assert p.returncode == 0 and "STOP acknowledged" in err, err
    _meta, rows = read_run_log(log)
    assert "STOP (ACK)" in list(rows["event"])


def test_stop_not_acknowledged_is_not_exit_0(tmp_path):
    """The board dies mid-run and never comes back: the run must not report success."""
    vb = VirtualBoard(link=tmp_path / "board")
    vb.start_thread()
    p = subprocess.Popen([*CLI, "stream", "--port", f"pty:{vb.path}", "--source",
                          "sim?c0=0,0.5,0", "--duration", "3", "--log", str(tmp_path / "r.csv"),
                          "--quiet"], stderr=subprocess.PIPE, text=True)
    # Mid-run means after the startup reads (INFO, every parameter) and START: wait for the
    # log's first data rows rather than a fixed time, which a loaded machine may not reach.
    log = tmp_path / "r.csv"
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and p.poll() is None:
        if log.exists() and sum(1 for ln in log.read_text().splitlines()
                                if ln and ln[0].isdigit()) >= 20:
            break
        time.sleep(0.05)
    vb.close()  # board gone for good
    _out, err = p.communicate(timeout=30)
    assert p.returncode == 1 and "NOT acknowledged" in err, err


def test_an_existing_log_is_not_overwritten_without_force(tmp_path):
    log = tmp_path / "old.csv"
    log.write_text("precious")
    proc = run_cli("stream", "--port", "sil:", "--source", "sim", "--duration", "0.2",
                   "--log", str(log), "--quiet")
    assert proc.returncode == 2 and "--force" in proc.stderr and log.read_text() == "precious"


# --- the virtual board -----------------------------------------------------------------------------

def test_virtual_board_never_replaces_a_users_file(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("precious")
    with pytest.raises(UserError, match="not a symlink"):
        VirtualBoard(link=f)
    proc = run_cli("virtual-board", "--link", str(f))
    assert proc.returncode == 2 and f.read_text() == "precious"


def test_an_oversized_eeprom_image_is_refused_not_wrapped(tmp_path):
    img = tmp_path / "big.bin"
    img.write_bytes(bytes(65536 + 10))
    with pytest.raises(UserError, match="at most 1024"):
        BoardEngine(eeprom_path=img)


def test_an_unwritable_eeprom_is_reported_not_silent(tmp_path):
    from mamr_host.board_client import BoardClient
    from mamr_host.link import SilLink
    link = SilLink()
    link.engine.eeprom_path = tmp_path / "gone" / "e.bin"  # its directory does not exist
    client = BoardClient(link)
    client.handshake()
    client.save_params()  # the board ACKs: its EEPROM took it
    assert "cannot write" in link.engine.eeprom_error


# --- logs ------------------------------------------------------------------------------------------

def test_a_killed_mcap_run_is_recovered_and_plot_says_so(tmp_path, capsys):
    pytest.importorskip("mcap")
    path = tmp_path / "killed.mcap"
    code = ("import time\nfrom mamr_host.runlog import RunLogWriter\n"
            f"w = RunLogWriter({str(path)!r}, {{'kind': 'test'}}, ['seq'])\n"
            "i = 0\nwhile True:\n"
            "    w.write_row({'t': i * 0.01, 'x': 0.0, 'y': 0.5, 'theta': 0.0, 'drive': 1.0,"
            " 'brake1': 0, 'brake2': 0, 'seq': i})\n    i += 1\n    time.sleep(0.002)\n")
    p = subprocess.Popen([sys.executable, "-c", code], env={**os.environ})
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not (path.exists() and path.stat().st_size > 8000):
        time.sleep(0.05)
    time.sleep(0.5)
    p.kill()
    p.wait()
    meta, rows = read_run_log(path)
    assert "was not closed" in meta["recovered"] and len(rows["t"]) > 50
    assert list(rows["seq"]) == list(range(len(rows["seq"])))  # a prefix, in order, no holes
    from mamr_host.cli import main
    assert main(["plot", str(path), "-o", str(tmp_path / "k.png")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not closed" in err[0]


def test_a_garbage_row_names_its_line_and_column(tmp_path):
    log = tmp_path / "g.csv"
    with RunLogWriter(log, {}, []) as w:
        for k in range(3):
            w.write_row({"t": 0.1 * k, "x": -0.2, "y": 0.6, "theta": 0.0})
    text = log.read_text().splitlines()
    text[-2] = text[-2].replace("-0.2", "garbage", 1)
    log.write_text("\n".join(text) + "\n")
    with pytest.raises(UserError, match=r"line \d+, column x: expected a number, found 'garbage'"):
        read_run_log(log)


def test_replay_rows_without_a_finite_time_are_refused(tmp_path):
    from mamr_host.sources.replay import load_track
    for bad in ("nan", ""):
        f = tmp_path / f"r{bad}.csv"
        f.write_text(f"t,x,y,theta\n0,0,0,0\n{bad},0,0,0\n")
        with pytest.raises(UserError, match="data line 3: t must be a finite"):
            load_track(f)


def test_sim_plot_writes_the_file_it_prints(tmp_path, capsys):
    from mamr_host.cli import main
    assert main(["sim", "--duration", "0.2", "--plot", "/dev/full"]) == 2
    png = tmp_path / "fig.png"
    main(["sim", "--duration", "0.2", "--plot", str(png)])
    assert png.exists() and str(png) in capsys.readouterr().out
