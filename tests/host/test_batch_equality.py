"""The batch engine equals the single-run SIL: same rows, period by period, same summaries.

The oracle is mamr_host.sil.closed_loop.run (through run_batch(engine="reference")). Every
scenario of the paper is compared row for row over its first seconds (states bit for bit,
modes, brake and drive commands), and a sample of starts, presets and mocap models (noise,
latency, dropout bursts, another frame rate, each with its own seed) in full summaries and
features, so what the firmware decides from the frames is proven identical too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from mamr_host.batch import Experiment, run_batch
from mamr_host.batch.engine import run_experiments
from mamr_host.dynamics import DEFAULT_SUBSTEP, MocapParams, get_preset
from mamr_host.errors import UserError
from mamr_host.scenarios import SCENARIOS, Goal, Scenario
from mamr_host.sil import closed_loop

ROWS = ("t", "x", "y", "theta", "mode", "brake1", "brake2", "drive")
NOISY = MocapParams(sigma_xy=0.002, sigma_theta=math.radians(0.4), latency=0.03,
                    dropout_prob=0.05)
BURSTY = MocapParams(rate_hz=50.0, latency=0.0, dropout_prob=0.1, dropout_burst=4.0)


def _assert_rows_equal(e: Experiment, rows: dict) -> None:
    res = closed_loop.run(e.scenario, seed=e.seed, mocap=e.mocap, robot_params=e.robot)
    for name in ROWS:
        assert np.array_equal(rows[name], res.rows[name]), f"{e.scenario.name}: column {name}"
    assert rows["last_telemetry"] == res.telemetry[-1:]  # what the summary reads of it


ROW_CASES = [Experiment(s.with_overrides(duration=5.0)) for s in SCENARIOS.values()] + [
    Experiment(SCENARIOS["full_parking"].with_overrides(duration=6.0), mocap=NOISY, seed=11),
    Experiment(SCENARIOS["hf_y0.5_th30"].with_overrides(duration=6.0, preset="prototype"),
               mocap=BURSTY, seed=4),
    # long dropout bursts: the pose timeout sends the firmware SAFE from poll()
    Experiment(SCENARIOS["full_parking"].with_overrides(duration=3.0),
               mocap=MocapParams(dropout_prob=0.5, dropout_burst=30.0), seed=2),
]


def test_rows_equal_single_run_on_every_scenario():
    results, rows = run_experiments(ROW_CASES, DEFAULT_SUBSTEP, chunk=7, record=True)
    assert len(results) == len(rows) == len(ROW_CASES)
    for e, r in zip(ROW_CASES, rows):
        _assert_rows_equal(e, r)
    assert "SAFE" in rows[-1]["mode"]


def _start(y0: float, th0: float, goal: Goal, **kw) -> Scenario:
    return Scenario(f"eq_y{y0}_th{th0}", "batch equality", (0.0, y0, th0), goal, **kw)


SAMPLE = [
    Experiment(_start(0.9, -60.0, Goal(7.0, 0.0, 0.0), duration=20.0)),
    Experiment(_start(-1.2, 45.0, Goal(2.3, 0.0, 0.0), duration=15.0, preset="prototype")),
    Experiment(_start(0.5, 10.0, Goal(0.0, 0.0, 0.0, free_x=True), duration=30.0,
                      params={"tol_y_um": 30000})),
    Experiment(_start(0.4, 80.0, Goal(3.0, 1.0, 22.0), duration=12.0),
               robot=get_preset("high_friction_093_dc").replace(I=0.4, mu1=0.5), mocap=NOISY,
               seed=3),
    Experiment(_start(0.4, 80.0, Goal(3.0, 1.0, 22.0), duration=12.0),
               robot=get_preset("high_friction_093_dc").replace(I=0.4, mu1=0.5), mocap=NOISY,
               seed=4),
    Experiment(_start(-0.3, -20.0, Goal(-2.0, 0.0, 180.0), duration=12.0, preset="paper_093",
                      mocap_rate=200.0), mocap=BURSTY.__class__(rate_hz=200.0,
                                                               dropout_prob=0.03), seed=9),
]


def test_summaries_and_features_equal_reference_on_a_sample():
    progress = []
    got = run_batch(SAMPLE, chunk=4, progress=lambda d, n: progress.append((d, n)))
    want = run_batch(SAMPLE, engine="reference")
    assert got == want
    assert progress == [(4, 6), (6, 6)]
    assert got[3] != got[4]  # the seeds matter: another seed, another run
    assert any(r["converged"] for r in got) and got[0]["features"]["modes"][0] == "ALIGN"


def test_worker_processes_give_the_same_rows_in_order():
    exps = [Experiment(_start(y, th, Goal(2.3, 0.0, 0.0), duration=6.0))
            for y in (-0.6, 0.3, 0.8) for th in (-30.0, 30.0)]
    seen = []
    parallel = run_batch(exps, jobs=2, chunk=2, progress=lambda d, n: seen.append((d, n)))
    assert parallel == run_batch(exps)
    assert [r["scenario"] for r in parallel] == [e.scenario.name for e in exps]
    assert [n for _d, n in seen] == [6, 6, 6] and seen[-1] == (6, 6)


def test_bad_experiments_are_one_line_errors():
    bad_param = Experiment(_start(0.3, 0.0, Goal(2.3, 0.0, 0.0), duration=2.0,
                                  params={"tol_y_um": -5}))
    with pytest.raises(UserError, match="NAK"):
        run_batch([bad_param])
    with pytest.raises(UserError, match="duration"):
        run_batch([Experiment(_start(0.3, 0.0, Goal(2.3, 0.0, 0.0), duration=0.0))])
    with pytest.raises(UserError, match="jobs"):
        run_batch([], jobs=0)
    assert run_batch([]) == []


def test_library_option_runs_the_given_core(tmp_path):
    """library= is the core the batch drives (the tuner passes candidate specs' libraries)."""
    import shutil

    from mamr_host.sil.core import library_path

    copy = tmp_path / "libcandidate.so"
    shutil.copy(library_path(), copy)
    exps = SAMPLE[:1]
    assert run_batch(exps, library=copy) == run_batch(exps, engine="reference", library=copy)
    (tmp_path / "empty.so").write_bytes(b"")
    with pytest.raises(UserError, match="core library"):
        run_batch(exps, library=tmp_path / "empty.so")


def test_sweep_rows_are_the_single_runs_rows():
    """`mamr-host sweep` now runs on the batch engine: its rows are what one closed_loop.run
    per start gave before."""
    from mamr_host import sweep

    spec = sweep.SweepSpec(Goal(2.3, 0.0, 0.0), preset="prototype", duration=4.0,
                           params={"dwell_ms": 300})
    points = sweep.grid([0.0], [-0.4, 0.5], [35.0])
    got = sweep.run_sweep(spec, points, jobs=1)
    want = [sweep._row(c0, closed_loop.run(spec.scenario(c0)).summary()) for c0 in points]
    assert got == want


def test_substep_option_equals_single_run():
    e = [Experiment(_start(0.6, 30.0, Goal(2.3, 0.0, 0.0), duration=3.0, preset="prototype"))]
    fine = run_batch(e, substep=0.0004)
    assert fine == run_batch(e, engine="reference", substep=0.0004)
    assert run_batch(e, substep=None) == run_batch(e)  # None: the scenario's, else the default
    # and the sub-step is really used: the trajectory's doubles change with it
    rows_fine = run_experiments(e, 0.0004, record=True)[1][0]
    rows_default = run_experiments(e, None, record=True)[1][0]
    assert not np.array_equal(rows_fine["x"], rows_default["x"])
