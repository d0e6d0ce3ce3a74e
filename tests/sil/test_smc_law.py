"""The sliding-mode law (issue 18): its C (mamr_law_smc.c, in the SIL core built with
-DMAMR_LAW=MAMR_LAW_SMC) against its float twin (mamr_host.sil.laws), decision by decision on
the same pose stream; it parks the paper's free-x and full parking runs; INFO reports the law.

The twin comparison feeds the SIL-driven run's poses to both controllers (the float twin sees
exactly what the C sees), so every difference is the C's arithmetic: the surface quantised to
BAM, the tracker in fixed point. Such a difference can move a switch by one 10 ms period where
s crosses a band edge; it cannot change the sequence of modes or persist.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from mamr_host.dynamics import MocapSensor, Robot, get_preset
from mamr_host.scenarios import SCENARIOS
from mamr_host.sil.closed_loop import TOL_THETA_DEG, TOL_X, TOL_Y, goal_errors, mocap_for, run
from mamr_host.sil.engine import make_engine

#: Share of control steps where the C and the float twin may command different brakes, and the
#: longest stretch of them: a band-edge engagement one engine makes and the other does not is
#: held by the hysteresis until |s| < off (measured: at most 33 steps, 2 % of beta22's steps).
MAX_BRAKE_MISMATCH = 0.03
MAX_MISMATCH_STRETCH = 60  # control steps (0.6 s)
TWIN_RUNS = ("free_x", "full_parking", "beta22")


@functools.cache
def twin_run(name: str):
    """(C decisions, float decisions): per accepted pose (brake1, brake2, drive mN, mode)."""
    sc = SCENARIOS[name]
    robot = Robot(get_preset(sc.preset))
    state = robot.at_rest(*sc.c0_rad)
    sensor = MocapSensor(mocap_for(sc), rng=np.random.default_rng(0))
    c, f = make_engine("sil", law="smc"), make_engine("float", law="smc")
    dec_c, dec_f = [], []
    period = 1.0 / sensor.params.rate_hz
    # Without the drive's speed loop: its lag integrates each engine's own brake history, so
    # one band-edge pulse apart moves the force by up to a few N; the cap is what is compared.
    for eng in (c, f):
        eng.configure(sc.goal, {**sc.params, "speed_gain_mN_per_mm": 0}, t=0.0)
    for k in range(int(round(sc.duration / period)) + 1):
        t = k * period
        for s in sensor.update(t, state.pose):
            for eng, out in ((c, dec_c), (f, dec_f)):
                if eng.pose(t, s) is not None:
                    b1, b2, drive = eng.outputs()
                    out.append((b1, b2, round(drive * 1000), eng.current_mode()))
        b1, b2, drive = c.outputs()
        state = robot.step(state, b1, b2, drive, period)
    c.close()
    return dec_c, dec_f


def _changes(seq):
    return [m for i, m in enumerate(seq) if i == 0 or m != seq[i - 1]]


@pytest.mark.parametrize("name", TWIN_RUNS)
def test_c_and_float_twin_decide_alike(name):
    dec_c, dec_f = twin_run(name)
    assert len(dec_c) == len(dec_f) > 1000
    brakes_c = np.array([d[:2] for d in dec_c])
    brakes_f = np.array([d[:2] for d in dec_f])
    mismatch = float(np.any(brakes_c != brakes_f, axis=1).mean())
    assert mismatch <= MAX_BRAKE_MISMATCH, f"{mismatch:.2%} of the steps brake differently"
    differs = np.any(brakes_c != brakes_f, axis=1).astype(int)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], differs, [0]))))
    stretches = edges[1::2] - edges[::2]
    assert stretches.max() <= MAX_MISMATCH_STRETCH, stretches.max()
    assert _changes([d[3] for d in dec_c]) == _changes([d[3] for d in dec_f])
    # The drive (the law's x cap) agrees wherever both are in one mode, to the C's e_x in whole
    # mm (kp_x = 10 N/m: 10 mN) plus the mN rounding.
    drive_c = np.array([d[2] for d in dec_c])
    drive_f = np.array([d[2] for d in dec_f])
    same_mode = np.array([a[3] == b[3] for a, b in zip(dec_c, dec_f)])
    assert np.abs(drive_c - drive_f)[same_mode].max() <= 11


@functools.cache
def smc_result(name: str):
    return run(SCENARIOS[name], "sil", engine_kwargs={"law": "smc"})


@pytest.mark.parametrize("name", ("free_x", "full_parking"))
def test_smc_parks_the_paper_runs(name):
    res = smc_result(name)
    s = res.summary()
    assert s["converged"] and s["final_mode"] == "PARKED", s
    r, sc = res.rows, res.scenario
    first = int(np.argmax(r["mode"] == "PARKED"))
    assert (r["mode"][first:] == "PARKED").all()
    e = np.array([goal_errors(sc, x, y, th) for x, y, th in
                  zip(r["x"][first:], r["y"][first:], r["theta"][first:])])
    assert np.abs(e[:, 1]).max() <= TOL_Y and np.abs(e[:, 2]).max() <= TOL_THETA_DEG
    if not sc.goal.free_x:
        assert np.abs(e[:, 0]).max() <= TOL_X
    # Against chatter: the boundary layer keeps the switches to a few per metre travelled.
    assert s["brake_switches"] < 100, s["brake_switches"]


def test_the_law_is_a_build_choice_reported_in_info():
    from mamr_codegen import protocol as definition

    law = next(e for e in definition.ENUMS if e.name == "LAW")
    for name, want in (("fuzzy", "FUZZY"), ("smc", "SMC")):
        eng = make_engine("sil", law=name)
        try:
            info = eng._send("INFO_REQ", 0.0)
            (frame,) = [fr for fr in info if fr.name == "INFO"]
            assert law.by_value(frame.fields["law_id"]) == want
        finally:
            eng.close()


def test_smc_output_is_the_surface_in_degrees():
    """TELEMETRY's law output on the SMC core is s: inside the bands when the brakes are off."""
    res = smc_result("free_x")
    F = np.array([tel.F for tel in res.telemetry])
    b = np.array([tel.brake1 or tel.brake2 for tel in res.telemetry])
    from mamr_codegen import protocol as definition

    (band,) = [q.default for q in definition.PARAMS if q.name == "smc_band_on_bam"]
    on_deg = band * 360 / 65536
    assert np.all(np.abs(F[~b.astype(bool)]) < on_deg + 1e-6)
    assert np.abs(F).max() > on_deg  # it did have to steer


def test_sweep_and_sim_run_the_law_they_are_given(tmp_path, capsys):
    """`mamr-host sweep --law smc` (the batch engine on the SMC library) and `sim --law smc`
    reproduce the single SMC run of free_x, not the fuzzy one (they differ)."""
    import json

    from mamr_host.cli import main

    want = smc_result("free_x").summary()
    assert main(["sweep", "--law", "smc", "--goal", "0,0,0", "--free-x", "--x0", "0", "--y0",
                 "0.63", "--theta0", "0", "--duration", "40", "--jobs", "1", "--csv",
                 str(tmp_path / "s.csv"), "--png", "", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["t_park_median"] == \
        pytest.approx(want["t_park"])
    assert main(["sim", "--law", "smc", "--scenario", "free_x", "--engine", "float",
                 "--json"]) == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert got["law"] == "smc" and got["converged"]
    assert main(["sim", "--law", "pid"]) == 2
    assert "invalid choice: 'pid'" in capsys.readouterr().err


def test_controller_doc_states_the_smc_defaults():
    """docs/controller.md's parameter list of the SMC is the protocol definition's defaults."""
    import re

    from mamr_codegen import protocol as definition
    from mamr_host.firmware_build import ROOT

    text = (ROOT / "docs/controller.md").read_text()
    section = text[text.index("## The sliding-mode law"):]
    stated = {name: int(v.replace(",", "")) for name, v in
              re.findall(r"`(smc_\w+)` \(([\d,]+)", section)}
    defaults = {p.name: p.default for p in definition.PARAMS if p.name.startswith("smc_")}
    assert stated == defaults
