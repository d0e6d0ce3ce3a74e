"""The fuzzy law's yaw damper (yaw_damp_bam_s, docs/controller.md "Yaw damper"; docs/robustness.md
"Weak corners"): a robot whose rollers barely damp its turns, seen at 30-50 poses/s, keeps the
rate each brake pulse gives it across the brake-free band, so the heading limit-cycles with a
brake on most of the time and ALIGN takes most of the 120 s. Samples 25 and 35 of `mamr-host
robustness lab_low_rate_low_roller --samples 300 --seed 3`: with the damper on (10 deg/s) they
park; with it off (the default, and the controller before it) they are still in ALIGN at 120 s. Batch engine (equal to SIL:
tests/host/test_batch_equality.py) and the float twin (FloatEngine._yaw_damp)."""

from __future__ import annotations

import pytest

from mamr_host.batch import run_batch
from mamr_host.robustness import sampling

ON = {"yaw_damp_bam_s": 1820}  # 10 deg/s, the tuned value (the default is 0 = off)
OFF = {"yaw_damp_bam_s": 0}


def _samples(params: dict[str, int]) -> list:
    return sampling.picked("lab_low_rate_low_roller", 300, 3, [25, 35], params)


def test_slow_alignments_park_with_the_damper():
    on = run_batch(_samples(ON))
    assert [r["final_mode"] for r in on] == ["PARKED", "PARKED"], on
    assert all(r["t_park"] < 60.0 for r in on), on


def test_without_it_they_are_still_aligning_at_the_end():
    off = run_batch(_samples(OFF))
    assert [r["final_mode"] for r in off] == ["ALIGN", "ALIGN"], off


@pytest.mark.parametrize("params, mode", [(ON, "PARKED"), (OFF, "ALIGN")])
def test_the_float_twin_parks_with_it_too(params, mode):
    """Sample 35 on the float twin: the same outcome both ways (SIL parks at ~44 s)."""
    from mamr_host.sil import closed_loop

    e = _samples(params)[1]
    r = closed_loop.run(e.scenario, "float", seed=e.seed, mocap=e.mocap, robot_params=e.robot)
    assert r.summary()["final_mode"] == mode
