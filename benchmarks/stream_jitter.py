"""Send jitter and round-trip latency of `mamr-host stream` against the virtual board.

Runs the real CLI twice over: `mamr-host virtual-board` (the SIL firmware on a pty, bytes paced
at 250000 baud) and `mamr-host stream --source sim` at 100 Hz for 60 s, then reads the run log:

* completeness: every pose sent is one row, seq consecutive (none lost or reordered), and
  every valid pose has the TELEMETRY that echoes it;
* send jitter: |interval - median interval| between consecutive POSE sends (host clock);
* round-trip latency: POSE written -> its TELEMETRY read (includes the UART time of both frames).

Measured, never asserted: the figures depend on the machine's load. Measured 2026-12-12 on the
2-core CI machine while other jobs ran (load average 3.8-4.7), two 60 s runs: 6007 / 6013 poses,
seq consecutive (none lost or reordered), every valid pose with its telemetry, 3 / 10 invalid
"stale" poses sent during host stalls > 50 ms; send jitter p50 0.02 / 0.04 ms, p99 9.8 / 16.4 ms,
max 185 / 133 ms; round-trip latency p50 2.5 / 2.6 ms (the 250 kbaud UART time of POSE +
TELEMETRY alone is ~1.9 ms), p99 39 / 72 ms. The tail is CPU starvation of the 2 shared cores
(the loop, the sim model and the virtual board compete with other jobs), not the link.

Usage::

    python benchmarks/stream_jitter.py [--duration 60] [--rate 100] [--json out.json]
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from figures_out import add_json_option, emit  # a sibling script (benchmarks/)
from mamr_host.runlog import data_rows, read_run_log

CLI = [sys.executable, "-m", "mamr_host.cli"]


def pct(a: np.ndarray) -> dict:
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "max": round(float(a.max()), 3), "n": int(a.size)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=100.0)
    add_json_option(ap)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "board"
        board = subprocess.Popen([*CLI, "virtual-board", "--link", str(link), "--status-s", "0"],
                                 stdout=subprocess.PIPE, text=True)
        board.stdout.readline()
        log = Path(tmp) / "bench.csv"
        try:
            run = subprocess.run(
                [*CLI, "stream", "--port", f"pty:{link}", "--source",
                 f"sim?c0=-0.2,0.6,0&rate={args.rate:g}", "--goal", "2.3,0,0",
                 "--duration", str(args.duration), "--log", str(log), "--quiet"],
                capture_output=True, text=True, check=False)
        finally:
            board.send_signal(signal.SIGTERM)
            board.wait(timeout=10)
        if run.returncode:
            print(run.stderr, file=sys.stderr)
            return 1
        _meta, rows = read_run_log(log)
    d = {k: v[data_rows(rows)] for k, v in rows.items()}
    seq = d["seq"].astype(int)
    valid = d["valid"] == 1
    sends = d["t_host_send"]
    intervals = np.diff(sends) * 1000.0
    jitter = np.abs(intervals - np.median(intervals))
    result = {
        "machine": f"{platform.machine()} {platform.python_implementation()} "
                   f"{platform.python_version()}",
        "load_average_1_5_15": [round(v, 2) for v in os.getloadavg()],  # others share the cores
        "duration_s": args.duration, "rate_hz": args.rate,
        "poses_sent": int(seq.size), "invalid_sent": int((~valid).sum()),
        "seq_consecutive": bool(np.all(np.diff(seq) == 1)),
        "valid_without_telemetry": int(np.sum(valid & (d["mode"] == ""))),
        "modes": sorted(set(d["mode"][valid])),
        "send_interval_ms_median": round(float(np.median(intervals)), 3),
        "send_jitter_ms": pct(jitter),
        "latency_ms": pct(d["latency_ms"][np.isfinite(d["latency_ms"])]),
    }
    return emit(result, args.json)


if __name__ == "__main__":
    sys.exit(main())
