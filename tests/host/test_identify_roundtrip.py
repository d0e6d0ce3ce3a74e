"""Round trip: logs made on the model with a robot that is no built-in preset, seen through a
mocap with 0.5 mm / 0.2 deg noise and 10-30 ms latency, are identified back.

Each test frees the parameters its experiment excites (few, so the suite stays fast); together
they cover I, mu1, mu2, force_max, damping, stiction, both brake delays and the latency. The
base the fit starts from is the truth with those parameters moved to the prototype's values.
All twelve parameters at once from the four full experiments: benchmarks/identify_roundtrip.py.
"""

import math

import numpy as np
import pytest

from mamr_host.dynamics import PRESETS, MocapParams
from mamr_host.identify import experiments as ex
from mamr_host.identify.fit import FitOptions, fit
from mamr_host.identify.freeparams import get_value, with_values
from mamr_host.identify.logdata import log_from_rows
from mamr_host.identify.report import assess
from mamr_host.identify.synthetic import as_captured, truth_robot

PROTO = PRESETS["prototype"]
TRUTH = truth_robot()


def mocap(latency):
    return MocapParams(latency=latency, sigma_xy=0.0005, sigma_theta=math.radians(0.2))


def experiment_log(kind, latency, seed, first=7.0):
    """The first ``first`` s of an experiment (each kind does its forward half first)."""
    rows = ex.run_on_model(ex.schedule(kind, PROTO), TRUTH, mocap(latency), seed=seed)
    return log_from_rows(kind, {}, ex.rows_to_columns([r for r in rows if r["t"] <= first]))


def base_with_prototype_values(free):
    """The truth, except that the free parameters start from the prototype's values."""
    start = {n: get_value(PROTO, 0.01, n) for n in free if n != "latency"}
    return with_values(TRUTH, 0.0, start)[0]


def assert_recovered(result, latency, rel=0.10, abs_s=0.005):
    for name in result.names:
        true = latency if name == "latency" else get_value(TRUTH, latency, name)
        got = result.values[name]
        if name in ("delay_on", "delay_off", "latency"):
            assert abs(got - true) <= abs_s, (name, got, true)
        else:
            assert abs(got - true) <= rel * abs(true), (name, got, true)


@pytest.mark.parametrize("kind, free, latency, seed", [
    ("drive_step", ["force_max", "damping", "stiction", "latency"], 0.012, 1),
    ("pivot", ["I", "mu1", "mu2"], 0.027, 2),
    # the latency is the drive step's to find (the drive has no dead time); here it is known
    ("brake_pulses", ["delay_on", "delay_off"], 0.018, 3),
])
def test_experiment_logs_give_the_parameters_back(kind, free, latency, seed):
    log = experiment_log(kind, latency, seed)
    base = base_with_prototype_values(free)
    lat0 = latency if "latency" not in free else 0.01
    result = fit([log], base, free, latency0=lat0, opts=FitOptions(max_nfev=15))
    assert result.names == free and not result.fixed
    assert_recovered(result, latency)
    # the model explains the log down to the mocap noise, and the figures say so
    assert 0.7 < result.reduced_chi2 < 1.5
    assert 0.4e-3 < result.rms_xy[0] < 1.0e-3
    # every estimate comes with a finite, positive uncertainty
    assert all(0 < result.sigma[n] < math.inf for n in free)

def test_a_closed_loop_parking_log_alone_reports_what_it_can_and_cannot_determine():
    """A parking run never saturates the drive and drives at one speed: the fit keeps
    force_max at the base value with the reason, reports damping and stiction as confounded
    (one speed cannot tell them apart), and still dates the poses (the latency)."""
    from mamr_host.scenarios import get_scenario
    from mamr_host.sil.closed_loop import run

    latency = 0.02  # two frame periods: the controller saw the same delay
    sc = get_scenario("full_parking").with_overrides(mocap_latency=latency)
    res = run(sc, "float", duration=6.0, robot_params=TRUTH)
    rows = as_captured(res.rows, mocap(latency), np.random.default_rng(4))
    log = log_from_rows("park", {}, rows)
    free = ["damping", "force_max", "stiction", "latency"]
    base = base_with_prototype_values(free)
    result = fit([log], base, free, latency0=0.01, opts=FitOptions(max_nfev=8))
    assert "force_max" in result.fixed and "stall force" in result.fixed["force_max"]
    assert result.params.drive.force_max == base.drive.force_max  # kept, not guessed
    warns, undetermined = assess(result)
    assert any(w.startswith("force_max:") for w in warns)
    assert any("damping and stiction are confounded" in w for w in warns)
    assert {"force_max", "damping", "stiction"} <= set(undetermined)
    assert "latency" not in undetermined
    assert abs(result.values["latency"] - latency) <= 0.005
