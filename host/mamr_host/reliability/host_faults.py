"""Host-side fault runs as measurements (the CLI in subprocesses, against a virtual board).

Shared by test_host_faults.py (which asserts on the facts) and scripts/safety_figures.py (which
tabulates them): poses sent vs logged lines, STOP acknowledged, the board's mode afterwards.
"""

from __future__ import annotations

import contextlib
import json
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
from mamr_host.runlog import data_rows, events, read_run_log, sample_rows

CLI = [sys.executable, "-m", "mamr_host.cli"]


def run_cli(*args, timeout=60.0):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout,
                          check=False)


@contextlib.contextmanager
def virtual_board(directory: Path):
    """`mamr-host virtual-board` on a pty in its own process; yields its port URL."""
    link = Path(directory) / "board"
    proc = subprocess.Popen([*CLI, "virtual-board", "--link", str(link), "--status-s", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline().strip()  # the pty path is its first line
        if first != str(link):
            raise RuntimeError(f"virtual-board did not start: {first!r} {proc.stderr.read()}")
        yield f"pty:{link}"
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def board_mode(port: str) -> str:
    out = run_cli("info", "--port", port, "--json")
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout)["mode"]


def wait_for(cond, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise TimeoutError(f"timed out waiting for {what}")


def data_row_count(log: Path) -> int:
    try:
        _meta, rows = read_run_log(log)
    except Exception:  # noqa: BLE001 - the header may not be written yet
        return 0
    return int(np.count_nonzero(data_rows(rows)))


def invalid_after_last_valid(log: Path) -> int:
    """Data rows logged after the last valid pose (0 while the log cannot be read yet)."""
    try:
        _meta, rows = read_run_log(log)
    except Exception:  # noqa: BLE001 - the header may not be written yet
        return 0
    valid = rows["valid"][data_rows(rows)] == 1
    if not valid.any():
        return 0
    return int(len(valid) - 1 - np.flatnonzero(valid)[-1])


def logged(log: Path):
    """(metadata, data rows by column, event texts) of a run log."""
    meta, rows = read_run_log(log)
    return meta, sample_rows(rows), [e for _t, e in events(rows)]


def summary_poses_sent(stderr: str) -> int | None:
    m = re.search(r"run ended \([^)]*\): (\d+) poses sent", stderr)
    return int(m.group(1)) if m else None


def measure_sigterm(directory: Path, rows_before: int = 80) -> dict:
    """Stream to a virtual board, SIGTERM it mid-run; compare what was sent with what was logged."""
    directory = Path(directory)
    log = directory / "sigterm.csv"
    with virtual_board(directory) as port:
        proc = subprocess.Popen([*CLI, "stream", "--port", port, "--source", "sim?c0=0,0.5,0",
                                 "--goal", "2.3,0,0", "--log", str(log)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: data_row_count(log) > rows_before, 30, f"{rows_before} logged poses")
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=30)
        mode = board_mode(port)
    _meta, rows, evs = logged(log)
    sent = summary_poses_sent(err)
    return {"returncode": proc.returncode, "traceback": "Traceback" in err, "stderr": err[-2000:],
            "poses_sent": sent, "lines_logged": len(rows["seq"]),
            "lines_lost": None if sent is None else sent - len(rows["seq"]),
            "seq_contiguous": bool(np.all(np.diff(rows["seq"]) == 1)), "events": evs,
            "board_mode_after": mode}


_BRIDGE = textwrap.dedent("""
    import json, socket, sys, time
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port, k = int(sys.argv[1]), 0
    while True:
        t = k * 0.01
        s.sendto(json.dumps({"t": t, "x": 0.01 * t, "y": 0.5, "theta": 0.0, "frame": k}).encode(),
                 ("127.0.0.1", port))
        print(k, flush=True)
        k += 1
        time.sleep(0.01)
""")


def _free_udp_port() -> int:
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_DGRAM)) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure_bridge_crash(directory: Path) -> dict:
    """A UDP mocap bridge SIGKILLed mid-run: what the stream sent after it, what it logged."""
    directory = Path(directory)
    log = directory / "bridge.csv"
    port = _free_udp_port()
    with virtual_board(directory) as board:
        stream = subprocess.Popen([*CLI, "stream", "--port", board, "--source",
                                   f"udp://127.0.0.1:{port}", "--goal", "2.3,0,0", "--log",
                                   str(log), "--quiet"], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        wait_for(lambda: log.exists() and log.stat().st_size > 0, 30, "the stream to bind")
        bridge = subprocess.Popen([sys.executable, "-c", _BRIDGE, str(port)],
                                  stdout=subprocess.PIPE, text=True)
        wait_for(lambda: data_row_count(log) > 100, 30, "100 poses from the bridge")
        bridge.kill()  # SIGKILL: no goodbye, exactly like a crash
        frames_sent = len(bridge.communicate(timeout=10)[0].split())
        # Count the stale rows after the last valid one, not rows beyond the bridge's count:
        # on a loaded machine the stream logs stale rows during host stalls before the crash too.
        wait_for(lambda: invalid_after_last_valid(log) >= 12, 30, "stale poses after it")
        stream.send_signal(signal.SIGTERM)
        _out, err = stream.communicate(timeout=30)
        mode = board_mode(board)
    _meta, rows, evs = logged(log)
    valid = rows["valid"] == 1
    after = rows["t"] > rows["t"][valid][-1]
    return {"returncode": stream.returncode, "traceback": "Traceback" in err,
            "stderr": err[-2000:], "bridge_frames": frames_sent,
            "valid_logged": int(valid.sum()), "poses_lost": frames_sent - int(valid.sum()),
            "invalid_after_crash": int(after.sum()),
            "valid_after_crash": int(np.count_nonzero(valid[after])),
            "reasons_after_crash": sorted({str(r).split(":")[0] for r in rows["reason"][after]}),
            "events": evs, "board_mode_after": mode}
