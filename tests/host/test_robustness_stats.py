"""Statistics and failure classes of the robustness map (no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from mamr_host.robustness import analysis, classify, stats


def test_wilson_matches_the_textbook_values():
    # 8 of 10: Wilson 95 % interval 0.490-0.943 (Newcombe 1998, and any statistics text).
    lo, hi = stats.wilson(8, 10)
    assert (lo, hi) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    lo, hi = stats.wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    lo, hi = stats.wilson(20, 20)
    assert hi == 1.0 and lo == pytest.approx(1 - 0.1611, abs=1e-4)
    # More samples, narrower interval around the same rate.
    assert np.diff(stats.wilson(950, 1000)) < np.diff(stats.wilson(95, 100))


def _result(**kw):
    base = {"converged": False, "final_mode": "ALIGN", "duration": 100.0, "brake_switches": 50,
            "features": {"max_abs_e_y": 0.5, "x_overshoot": 0.0, "path_length": 5.0}}
    feats = kw.pop("features", {})
    base.update(kw)
    base["features"] = {**base["features"], **feats}
    return base


@pytest.mark.parametrize("kw, e_y0, expected", [
    ({"converged": True, "final_mode": "PARKED"}, 0.0, "parked"),
    ({"final_mode": "HALT_NO_PROGRESS"}, 0.0, "terminal_fault"),
    ({"final_mode": "SAFE", "brake_switches": 5000}, 0.0, "safe"),
    ({"features": {"max_abs_e_y": 1.6}}, 1.0, "lateral_runaway"),
    ({"features": {"max_abs_e_y": 1.4}, "brake_switches": 5000}, 1.0, "chatter"),
    ({"features": {"x_overshoot": 0.3}, "brake_switches": 5000}, 0.0, "overshoot"),
    ({"final_mode": "APPROACH_X", "brake_switches": 1200}, 0.0, "chatter"),
    ({"final_mode": "APPROACH_X"}, 0.0, "stall_crawl"),
    ({"features": {"path_length": 0.1}}, 0.0, "stall_crawl"),
    ({"final_mode": "PARKED"}, 0.0, "parked_off_target"),
    ({}, 0.0, "timeout"),
])
def test_classes_in_their_order(kw, e_y0, expected):
    assert classify.classify(_result(**kw), e_y0) == expected


def test_every_class_is_described():
    assert set(classify.DESCRIPTIONS) == set(classify.CLASSES)


def test_influence_finds_the_parameter_that_decides():
    rng = np.random.default_rng(0)
    v = rng.random((400, 3))
    failed = v[:, 1] > 0.7  # only the middle column matters
    ranked = stats.influence(["a", "b", "c"], v, failed)
    assert ranked[0]["name"] == "b" and ranked[0]["rho"] > 0.5
    assert ranked[0]["fail_rate_high_quarter"] == 1.0
    assert ranked[0]["fail_rate_low_quarter"] == 0.0
    assert all(abs(d["rho"]) < 0.2 for d in ranked[1:])


def test_summary_and_binned_map():
    rows = [{"x": float(i % 10), "y": float(i // 10), "converged": i % 10 < 5,
             "class": "parked" if i % 10 < 5 else "timeout", "t_park": 30.0 + i % 10,
             "brake_switches": i} for i in range(100)]
    s = analysis.summarise(["x", "y"], rows, {"set": "t"})
    assert s["parked"] == 50 and s["park_rate"] == 0.5
    assert s["park_rate_ci95"][0] < 0.5 < s["park_rate_ci95"][1]
    assert s["classes"]["timeout"] == 50 and s["t_park"]["max"] == 34.0
    assert analysis.top_two(s)[0] == "x"
    x = np.array([r["x"] for r in rows])
    y = np.array([r["y"] for r in rows])
    ok = np.array([r["converged"] for r in rows])
    xe, ye, rate = analysis.binned_rate(x, y, ok, 2)
    assert rate[:, 0] == pytest.approx([1.0, 1.0]) and rate[:, 1] == pytest.approx([0.0, 0.0])
