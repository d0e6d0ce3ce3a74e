"""Uncertainty sets: the format, its errors, sampling, and the mapping onto one experiment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mamr_host.dynamics.params import DCMotorDrive, get_preset
from mamr_host.robustness import sampling
from mamr_host.robustness.uncertainty import SETS_DIR, SetError, load_set, parse_set_text

SMALL = """
[meta]
name = "small"
preset = "paper_093_dc"
[run]
duration = 30.0
[robot]
I = { uniform = [0.1, 1.5] }
mu = 0.5
[drive]
force_max = { loguniform = [10.0, 30.0] }
[brake]
delay_on_ms = { choice = [0.0, 10.0, 30.0] }
[mocap]
sigma_theta_deg = { normal = [0.1, 0.05], clip = [0.0, 0.3] }
latency_ms = 20.0
[start]
y = { uniform = [-1.0, 1.0] }
"""


def test_lab_set_has_the_issue_ranges():
    lab = load_set("lab")
    expect = {"robot.I": (0.1, 1.5), "robot.mu": (0.3, 0.9), "robot.roller_resistance": (0, 0.04),
              "drive.force_max": (10, 30), "drive.damping": (10, 40), "drive.stiction": (0.5, 3),
              "brake.delay_on_ms": (0, 30), "brake.delay_off_ms": (0, 30),
              "mocap.sigma_theta_deg": (0, 0.3), "mocap.sigma_xy_mm": (0, 1),
              "mocap.latency_ms": (0, 40), "mocap.dropout_prob": (0, 0.05)}
    for name, bounds in expect.items():
        assert lab.uncertain[name].bounds == pytest.approx(bounds), name
    assert lab.preset == "prototype"


def test_every_shipped_set_loads():
    files = sorted(SETS_DIR.glob("*.toml"))
    assert len(files) >= 2
    for f in files:
        assert load_set(f).names


@pytest.mark.parametrize("text, key, found", [
    ("[robots]\nI = 1.0", "robots", "robots"),
    ("[robot]\ninertia = 1.0", "robot.inertia", "inertia"),
    ("[robot]\nI = { triangle = [0, 1] }", "robot.I", "triangle"),
    ("[robot]\nI = { uniform = [2.0, 1.0] }", "robot.I.uniform", "[2.0, 1.0]"),
    ("[robot]\nI = { uniform = [0.1, 500.0] }", "robot.I", "500.0"),
    ("[robot]\nI = 'heavy'", "robot.I", "heavy"),
    ("[robot]\nmu = 0.5\nmu1 = 0.4", "robot.mu", "both"),
    ("[mocap]\nlatency_ms = { normal = [10.0, 5.0] }", "mocap.latency_ms.clip", "none"),
    ("[drive]\nstiction = { loguniform = [0.0, 3.0] }", "drive.stiction.loguniform", "[0.0"),
    ("[goal]\nframe = 'robot'", "goal.frame", "robot"),
    ("[run]\nduration = -1", "run.duration", "-1"),
    ("[meta]\npreset = 'nope'", "meta.preset", "nope"),
    ("[robot\n", "(syntax)", ""),
])
def test_errors_name_file_key_expected_found(text, key, found):
    with pytest.raises(SetError) as err:
        parse_set_text(text, "my.toml")
    msg = str(err.value)
    assert msg.startswith(f"my.toml: {key}: expected "), msg
    assert found in msg and "found" in msg


def test_missing_file_lists_the_shipped_sets():
    with pytest.raises(SetError, match="lab"):
        load_set("no_such_set")


def test_sampling_is_seeded_stratified_and_in_bounds():
    s = parse_set_text(SMALL, "small.toml")
    a, b = sampling.draw(s, 40, seed=3), sampling.draw(s, 40, seed=3)
    c = sampling.draw(s, 40, seed=4)
    assert np.array_equal(a.values, b.values) and a.seeds == b.seeds
    assert not np.array_equal(a.values, c.values) and a.seeds != c.seeds
    assert a.names == ["robot.I", "drive.force_max", "brake.delay_on_ms",
                       "mocap.sigma_theta_deg", "start.y"]
    # Latin hypercube: one sample in each of the 40 strata of every uniform column.
    col = a.values[:, 0]
    strata = np.floor((col - 0.1) / 1.4 * 40).astype(int)
    assert sorted(strata) == list(range(40))
    assert set(a.values[:, 2]) <= {0.0, 10.0, 30.0}
    assert 10 <= a.values[:, 1].min() and a.values[:, 1].max() <= 30
    assert 0 <= a.values[:, 3].min() and a.values[:, 3].max() <= 0.3
    sob = sampling.draw(s, 16, seed=1, method="sobol")
    assert sob.values.shape == (16, 5)


def test_a_sample_becomes_robot_mocap_and_scenario():
    s = parse_set_text(SMALL, "small.toml")
    q = sampling.quantities(s, {"robot.I": 0.7, "drive.force_max": 12.0,
                                "brake.delay_on_ms": 30.0, "mocap.sigma_theta_deg": 0.2,
                                "start.y": -0.4})
    robot = sampling.robot_for(s, q)
    base = get_preset("paper_093_dc")
    assert robot.I == 0.7 and robot.mu1 == robot.mu2 == 0.5
    assert isinstance(robot.drive, DCMotorDrive) and robot.drive.force_max == 12.0
    assert robot.drive.damping == base.drive.damping  # not named: the preset's
    assert robot.brake.delay_on == pytest.approx(0.030)
    mocap = sampling.mocap_for(q)
    assert mocap.sigma_theta == pytest.approx(math.radians(0.2))
    assert mocap.latency == pytest.approx(0.020)
    c0, goal = sampling.start_goal(s, q)
    assert c0 == (0.0, -0.4, 0.0) and (goal.x, goal.y, goal.beta_deg) == (7.0, 0.0, 0.0)
    exps = sampling.experiments(s, sampling.draw(s, 3, seed=0), {"est_alpha_q8": 128})
    assert len({e.seed for e in exps}) == 3
    assert all(e.scenario.duration == 30.0 and e.scenario.params == {"est_alpha_q8": 128}
               for e in exps)


def test_goals_behind_and_beside_in_the_start_frame():
    s = parse_set_text("[goal]\nframe = 'start'\nx = -2.0\ny = 0.0\n", "g.toml")
    _c0, goal = sampling.start_goal(s, {"start.x": 1.0, "start.y": 1.0, "start.theta_deg": 90.0,
                                        "goal.x": -2.0, "goal.y": 0.0})
    # 2 m behind a robot facing +y from (1, 1): (1, -1), parked facing +y.
    assert (goal.x, goal.y) == pytest.approx((1.0, -1.0)) and goal.beta_deg == pytest.approx(90)
    _c0, goal = sampling.start_goal(s, {"start.theta_deg": 0.0, "goal.x": 0.0, "goal.y": 1.5})
    assert (goal.x, goal.y) == pytest.approx((0.0, 1.5))  # beside, to its left


def test_an_inconsistent_sampled_robot_is_a_set_error():
    s = parse_set_text("[drive]\nforce_max = 2.0\nstiction = 3.0\n", "bad.toml")
    with pytest.raises(SetError, match="stiction"):
        sampling.robot_for(s, sampling.quantities(s, {}))


def test_a_preset_file_is_a_base(tmp_path):
    (tmp_path / "mine.toml").write_text('base = "prototype"\nI = 0.3\n')
    (tmp_path / "set.toml").write_text('[meta]\npreset = "mine.toml"\n[robot]\n'
                                       'mu = { uniform = [0.4, 0.6] }\n')
    s = load_set(tmp_path / "set.toml")
    robot = sampling.robot_for(s, {"robot.mu": 0.5})
    assert robot.I == 0.3 and robot.mu1 == 0.5 and robot.alpha == get_preset("prototype").alpha
    (tmp_path / "bad.toml").write_text('[meta]\npreset = "missing.toml"\n')
    with pytest.raises(SetError, match="meta.preset: expected a valid preset file"):
        load_set(tmp_path / "bad.toml")


# The weak-corner regression sets (docs/robustness.md, "Weak corners"): each is lab_any_goal with
# only what it probes changed, so a number measured on one is about that corner alone.
CORNERS = {
    "lab_low_roller": {"robot.roller_resistance": ("uniform", (0.0, 0.005))},
    "lab_heavy": {"robot.m": ("uniform", (4.0, 25.0)), "robot.alpha": ("uniform", (0.05, 0.5)),
                  "robot.I": ("uniform", (0.1, 4.0))},
    "lab_bad_mocap": {"mocap.latency_ms": ("uniform", (20.0, 100.0)),
                      "mocap.sigma_theta_deg": ("uniform", (0.1, 0.6)),
                      "mocap.sigma_xy_mm": ("uniform", (0.5, 2.0)),
                      "mocap.dropout_burst": ("uniform", (1.5, 3.0))},
    "lab_low_rate_low_roller": {"robot.roller_resistance": ("uniform", (0.0, 0.005)),
                                "mocap.rate_hz": ("uniform", (30.0, 50.0))},
}


def _dists(uset) -> dict:
    return {k: (d.kind, tuple(d.args)) for k, d in uset.uncertain.items()}


@pytest.mark.parametrize("name", sorted(CORNERS))
def test_corner_sets_change_only_what_they_probe(name):
    base, corner = load_set("lab_any_goal"), load_set(name)
    expected = {**_dists(base), **CORNERS[name]}
    assert _dists(corner) == expected
    assert (corner.fixed, corner.preset, corner.duration, corner.goal_frame) == \
        (base.fixed, base.preset, base.duration, base.goal_frame)
    # every sample is a valid robot and capture (the ranges stay inside what the model accepts)
    assert len(sampling.experiments(corner, sampling.draw(corner, 16, seed=0))) == 16
