"""``mamr-host experiment --port``: the excitation experiments through the firmware's EXCITE mode.

End to end over real ptys: `mamr-host virtual-board` (the firmware core, in its own process, at
the UNO's baud rate) and `mamr-host experiment ... --source sim:PRESET` (the dynamics model as
the robot, driven by the board's TELEMETRY, seen through a noisy, late mocap) write normal run
logs, and `identify` recovers the robot from them. In process, on the `sil:` link: arming, and
the board ending an experiment by its own safety rules.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
from mamr_host.dynamics import PRESETS, get_preset
from mamr_host.identify import experiments as ex
from mamr_host.identify.board_run import arm_value, make_streamer
from mamr_host.identify.fit import FitOptions, fit
from mamr_host.identify.freeparams import get_value, with_values
from mamr_host.identify.logdata import load_log
from mamr_host.identify.synthetic import TRUTH_TOML
from mamr_host.reliability.host_faults import virtual_board
from mamr_host.runlog import data_rows, events, read_run_log
from mamr_host.sources.sim import SimSource

CLI = [sys.executable, "-m", "mamr_host.cli"]
PROTO = PRESETS["prototype"]
LATENCY = 0.02  # s, the sim mocap's; the pty and the host loop add about 1-3 ms to it


@pytest.mark.slow
def test_experiments_over_a_virtual_board_are_identified(tmp_path):
    """drive_step and pivot, each on its own virtual board (in parallel), then the fit."""
    truth_file = tmp_path / "truth.toml"
    truth_file.write_text(TRUTH_TOML)
    truth = get_preset(str(truth_file))
    kinds = ("drive_step", "pivot")
    with contextlib.ExitStack() as stack:
        for k in kinds:
            (tmp_path / f"board_{k}").mkdir()
        ports = [stack.enter_context(virtual_board(tmp_path / f"board_{k}")) for k in kinds]
        procs = []
        for i, (kind, port) in enumerate(zip(kinds, ports)):
            src = f"sim:{truth_file}?noise=0.0005&noise_deg=0.2&latency={LATENCY}&seed={i + 3}"
            procs.append(subprocess.Popen(
                # timeout_ms 1 s: four processes share a loaded machine here, and the board's
                # pose watchdog (250 ms) would end the run when one of them is descheduled
                [*CLI, "experiment", kind, "--port", port, "--arm", "--param",
                 "timeout_ms=1000", "--source", src, "--log", str(tmp_path / f"{kind}.csv")],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        outs = [p.communicate(timeout=120) for p in procs]
    for kind, p, (out, err) in zip(kinds, procs, outs):
        assert p.returncode == 0, (kind, out, err)
        assert f"experiment {kind} on pty:" in out
    for kind in kinds:
        meta, rows = read_run_log(tmp_path / f"{kind}.csv")
        assert meta["kind"] == "experiment" and meta["experiment"] == kind
        sched = ex.schedule(kind, truth)
        assert len(meta["schedule"]) == len(sched.phases)
        ev = [e for _t, e in events(rows)]
        rows = {k: np.asarray(v)[data_rows(rows)] for k, v in rows.items()}
        assert sum(e.startswith("EXCITE ") for e in ev) == len(sched.phases)
        assert "STOP (ACK)" in ev and "end: schedule done" in ev
        modes = rows["mode"][rows["valid"] == 1].tolist()
        # never SAFE or STOPPED; "": a telemetry the host gave up on (a loaded machine)
        assert set(modes) <= {"EXCITE", "IDLE", ""} and modes.count("EXCITE") > 1000
        assert modes.count("") < 0.01 * len(modes)
        # the commands in the log are the schedule's, as the board reported them
        assert np.nanmax(np.abs(rows["drive"])) == pytest.approx(sched.max_drive(), abs=1e-3)
    free = ["I", "mu1", "mu2", "force_max", "damping", "stiction", "latency"]
    start = {n: get_value(PROTO, 0.01, n) for n in free if n != "latency"}
    base = with_values(truth, 0.0, start)[0]
    logs = [load_log(tmp_path / f"{k}.csv") for k in kinds]
    res = fit(logs, base, free, latency0=0.01, opts=FitOptions())
    for name in free:
        got = res.values[name]
        if name == "latency":  # the mocap's, plus the link's few ms
            assert LATENCY - 0.001 <= got <= LATENCY + 0.005, got
        else:
            true = get_value(truth, LATENCY, name)
            assert got == pytest.approx(true, rel=0.10), (name, got, true)
    assert res.reduced_chi2 < 4.0
    assert max(res.rms_xy) < 0.002


def test_a_disarmed_board_refuses_before_anything_moves(tmp_path):
    log = tmp_path / "step.csv"
    p = subprocess.run([*CLI, "experiment", "drive_step", "--port", "sil:", "--source", "sim",
                        "--log", str(log)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "disarmed (excite_max_mN 0): pass --arm" in p.stderr
    assert not log.exists()


class LosesTrackingAt(SimSource):
    """The sim robot, through a mocap that loses the body for ``gap`` s from ``at`` s on."""

    def __init__(self, at: float, gap: float, **kw) -> None:
        super().__init__(**kw)
        self.at, self.gap = at, gap

    def read(self, timeout: float):
        pose = super().read(timeout)
        if pose is not None and self.at <= pose.t < self.at + self.gap:
            self._awaiting = None  # an invalid frame gets no answer to wait for
            return dataclasses.replace(pose, x=math.nan, y=math.nan, theta=math.nan, valid=False,
                                       reason="lost tracking")
        return pose


def test_the_board_ends_an_experiment_when_the_mocap_is_lost(tmp_path):
    """0.5 s without a valid pose mid-experiment: the board goes SAFE by itself (brakes on,
    drive off); the host sees it, reports it, sends STOP and keeps the log."""
    sched = ex.schedule("drive_step", PROTO)
    src = LosesTrackingAt(2.0, 0.5, preset="prototype", c0=(0.0, 0.0, 0.0))
    log = tmp_path / "lost.csv"
    streamer = make_streamer(sched, "sil:", src, str(log), arm=True)
    assert arm_value(sched) == 30000  # 1.5x the prototype's 20 N stall force
    streamer.run()
    assert "left EXCITE for SAFE" in streamer.failure
    assert streamer.result.stop_acked and streamer.result.ended_by != "schedule done"
    _meta, rows = read_run_log(log)
    t_end = rows["t"][data_rows(rows)][-1]
    assert 2.2 < t_end < 6.0  # ended once tracking came back, long before the schedule's end
    ev = [e for _t, e in events(rows)]
    assert any(e.startswith("error: the board left EXCITE for SAFE") for e in ev)
    assert "STOP (ACK)" in ev
