"""run_batch's contract: one dict per experiment, in order, the summary's keys plus features."""

from __future__ import annotations

import math

import pytest
from mamr_host.batch import Experiment, run_batch
from mamr_host.dynamics import MocapParams, get_preset
from mamr_host.errors import UserError
from mamr_host.scenarios import Goal, Scenario
from mamr_host.sil import closed_loop


def _scenario(y0: float, th0: float, duration: float = 6.0) -> Scenario:
    return Scenario(f"b_{y0}_{th0}", "batch test", (0.0, y0, th0), Goal(2.3, 0.0, 0.0),
                    duration=duration)


def test_reference_gives_summary_keys_and_features_in_order():
    exps = [Experiment(_scenario(0.4, 0.0)), Experiment(_scenario(-0.3, 20.0), seed=3)]
    seen = []
    out = run_batch(exps, engine="reference", progress=lambda d, n: seen.append((d, n)))
    assert seen == [(1, 2), (2, 2)]
    for e, got in zip(exps, out):
        want = closed_loop.run(e.scenario, seed=e.seed).summary()
        assert {k: v for k, v in got.items() if k != "features"} == want
        f = got["features"]
        assert set(f) == {"max_abs_e_y", "x_overshoot", "path_length", "time_in_mode", "modes"}
        assert f["max_abs_e_y"] >= abs(e.scenario.c0[1]) - 1e-9  # starts |y0| off the axis
        assert f["x_overshoot"] >= 0.0
        assert f["path_length"] > 0.0
        assert math.isclose(sum(f["time_in_mode"].values()), e.scenario.duration, abs_tol=0.02)
        assert f["modes"][0] == "ALIGN" and f["modes"][-1] == got["final_mode"]


def test_reference_honours_robot_mocap_and_seed():
    sc = _scenario(0.4, 10.0, duration=4.0)
    noisy = MocapParams(sigma_xy=0.002, sigma_theta=math.radians(0.5), dropout_prob=0.05)
    a, b, c, d = run_batch([Experiment(sc, mocap=noisy, seed=1), Experiment(sc, mocap=noisy, seed=2),
                            Experiment(sc, mocap=noisy, seed=1),
                            Experiment(sc, robot=get_preset("prototype"))], engine="reference")
    assert a == c  # the seed fixes the run
    assert a != b  # and another seed changes it
    assert d == {**closed_loop.run(sc, robot_params=get_preset("prototype")).summary(),
                 "features": d["features"]}


def test_refuses_bad_input():
    with pytest.raises(UserError, match="engine"):
        run_batch([Experiment(_scenario(0.4, 0.0))], engine="nope")
    with pytest.raises(UserError, match="Experiment"):
        run_batch([_scenario(0.4, 0.0)])
