"""ALIGN's turn back (align_turn_back_um, docs/robustness.md "Weak corners"): a robot whose
alignment is slow (low roller resistance, a 30-50 Hz pose stream) used to drive on along the goal
axis while it aligned, end ALIGN 3-4 m past the goal's x and run out of time crawling back in
APPROACH_X. Samples 3 and 40 of `mamr-host robustness lab_low_rate_low_roller --samples 300
--seed 3`: with the turn back they park; with it off (the controller before it) they are still in
APPROACH_X at 120 s. Batch engine (equal to SIL: tests/host/test_batch_equality.py) and the float
twin (FloatEngine._turned_back)."""

from __future__ import annotations

import math

import pytest

from mamr_host.batch import run_batch
from mamr_host.robustness import sampling
from mamr_host.sil.closed_loop import TOL_X

OFF = {"align_turn_back_um": 0}


def _samples(params: dict[str, int]) -> list:
    return sampling.picked("lab_low_rate_low_roller", 300, 3, [3, 40], params)


def test_slow_alignments_that_ran_out_of_time_now_park():
    on = run_batch(_samples({}))
    assert [r["final_mode"] for r in on] == ["PARKED", "PARKED"], on


def test_without_the_turn_back_they_are_still_crawling_back_at_the_end():
    # Still outside the goal's x band at 120 s: 0.06 and 0.20 m short since the speed loop's
    # integration follows the reply (issue 19), 0.3-0.4 m before.
    off = run_batch(_samples(OFF))
    assert [r["final_mode"] for r in off] == ["APPROACH_X", "APPROACH_X"], off
    assert all(abs(r["e_x"]) > TOL_X for r in off), off


@pytest.mark.parametrize("params, mode, farthest", [({}, "PARKED", (0.95, 1.1)),
                                                    (OFF, "APPROACH_X", (3.5, 4.5))])
def test_the_float_twin_turns_back_at_the_same_distance(params, mode, farthest):
    """Sample 3 on the float twin: the same outcome, and ALIGN never farther past the goal's x
    than align_turn_back_um (1 m) plus what one pose period carries (3.9 m without it)."""
    from mamr_host.sil import closed_loop

    e = _samples(params)[0]
    r = closed_loop.run(e.scenario, "float", seed=e.seed, mocap=e.mocap, robot_params=e.robot)
    assert r.summary()["final_mode"] == mode
    rows, g = r.rows, e.scenario.goal
    e_x = -((rows["x"] - g.x) * math.cos(g.beta) + (rows["y"] - g.y) * math.sin(g.beta))
    past = abs(e_x[rows["mode"] == "ALIGN"]).max()  # ALIGN starts 0.13 m from the goal x
    assert farthest[0] < past < farthest[1], past
