"""The pivot trim (pivot_trim_mN_per_s, docs/robustness.md "Weak corners"): heavy, long robots of
lab_heavy that halted NO_PROGRESS in ALIGN's braked pivot now park; with the trim off (as before
it) the same samples still halt. Samples 2 and 16 of `mamr-host robustness lab_heavy --samples
300 --seed 3`, run on the batch engine (equal to SIL: tests/host/test_batch_equality.py)."""

from __future__ import annotations

import pytest

from mamr_host.batch import run_batch
from mamr_host.robustness import sampling


def _heavy_samples(params: dict[str, int]) -> list:
    return sampling.picked("lab_heavy", 300, 3, [2, 16], params)


@pytest.fixture(scope="module")
def with_and_without():
    on = run_batch(_heavy_samples({}))
    off = run_batch(_heavy_samples({"pivot_trim_mN_per_s": 0}))
    return on, off


def test_heavy_pivots_that_halted_now_park(with_and_without):
    on, _off = with_and_without
    assert [r["final_mode"] for r in on] == ["PARKED", "PARKED"], on


def test_without_the_trim_they_halt_in_the_braked_pivot(with_and_without):
    _on, off = with_and_without
    assert [(r["final_mode"], r["halt_reason"]) for r in off] == [("HALTED", "NO_PROGRESS")] * 2


@pytest.mark.parametrize("params, expected", [({}, ("PARKED", "NONE")),
                                              ({"pivot_trim_mN_per_s": 0},
                                               ("HALTED", "NO_PROGRESS"))])
def test_the_float_twin_does_the_same(params, expected):
    """The float twin's _pivot_trim (mamr_host/sil/engines.py) on sample 2: the same outcome."""
    from mamr_host.sil import closed_loop

    e = _heavy_samples(params)[0]
    s = closed_loop.run(e.scenario, "float", seed=e.seed, mocap=e.mocap,
                        robot_params=e.robot).summary()
    assert (s["final_mode"], s["halt_reason"]) == expected, s
