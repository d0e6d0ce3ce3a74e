"""A sample of docs/envelope.md as tests: goals behind, short, facing the other way; reversing
mirrors driving forward; SIL and float design run the same mode sequence; honest end states.

The whole envelope (scripts/envelope.py) takes minutes; these few cases are the ones where
the old controller failed (issue 12's table), so they are the ones that must keep working.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from mamr_host.scenarios import Goal, Scenario
from mamr_host.sil.closed_loop import TOL_THETA_DEG, TOL_X, TOL_Y, goal_errors, run

#: Issue 12's failure table, plus the short goal the old ALIGN overshot by 0.95 m.
CASES = {
    "goal_behind": ((1.0, 0.2, 0.0), Goal(0.0, 0.0, 0.0), 40.0),
    "facing_back_along_the_axis": ((0.0, 0.5, 0.0), Goal(7.0, 0.0, 180.0), 110.0),
    "goal_short_of_the_alignment": ((0.0, 0.6, 0.0), Goal(3.0, 0.3, 22.0), 70.0),
}


def _scenario(name: str, c0, goal: Goal, duration: float) -> Scenario:
    return Scenario(name, name, c0, goal, duration=duration)


@functools.cache
def result(name: str, engine: str = "sil"):
    return run(_scenario(name, *CASES[name]), engine)


def _modes(rows) -> list[str]:
    m = rows["mode"]
    return [m[i] for i in range(len(m)) if i == 0 or m[i] != m[i - 1]]


@pytest.mark.parametrize("name", list(CASES))
def test_parks_in_band_where_the_old_controller_failed(name):
    s = result(name).summary()
    assert s["converged"] and s["final_mode"] == "PARKED", s
    assert abs(s["e_x"]) <= TOL_X and abs(s["e_y"]) <= TOL_Y
    assert abs(s["e_theta"]) <= TOL_THETA_DEG


@pytest.mark.parametrize("name", ["goal_behind", "goal_short_of_the_alignment"])
def test_sil_and_float_design_run_the_same_mode_sequence(name):
    sil, flt = result(name), result(name, "float")
    assert _modes(sil.rows) == _modes(flt.rows)
    assert sil.summary()["converged"] and flt.summary()["converged"]


def test_facing_back_reverses_the_whole_way():
    """beta = 180 deg from a start at 0 deg, goal 7 m on: ALIGN reverses (the goal lies
    behind in the goal frame) and the robot backs into the goal while it turns round."""
    r = result("facing_back_along_the_axis").rows
    driving = np.isin(r["mode"], ("ALIGN", "APPROACH_X"))
    assert (r["drive"][driving] < 0).mean() > 0.95


@functools.cache
def mirror_pair(x_goal_frame: float, y0: float):
    """A start x_goal_frame in front of the goal (must reverse) and its forward mirror."""
    dur = 50.0
    rev = run(Scenario("rev", "rev", (x_goal_frame, y0, 0.0), Goal(0.0, 0.0, 0.0),
                       duration=dur), "sil")
    fwd = run(Scenario("fwd", "fwd", (-x_goal_frame, y0, 0.0), Goal(0.0, 0.0, 0.0),
                       duration=dur), "sil")
    return rev, fwd


@pytest.mark.parametrize("x0,y0", [(2.0, 0.4), (3.0, -0.6)])
def test_a_reversed_run_converges_like_its_forward_mirror(x0, y0):
    """Mirror x -> -x, theta -> -theta maps a reversing run onto a forward one (docs/
    controller.md). The model is not exactly front-back symmetric (the brakes' axle is off
    the centre), so the runs are not identical, but they must park alike, and y must
    converge along the way like its mirror (not grow: the old firmware's positive feedback)."""
    rev, fwd = mirror_pair(x0, y0)
    sr, sf = rev.summary(), fwd.summary()
    assert sr["converged"] and sf["converged"], (sr, sf)
    assert (rev.rows["drive"][rev.rows["mode"] == "ALIGN"] < 0).all()
    assert (fwd.rows["drive"][fwd.rows["mode"] == "ALIGN"] > 0).all()
    assert abs(sr["t_align"] - sf["t_align"]) <= 0.25 * sf["t_align"]
    assert abs(sr["t_park"] - sf["t_park"]) <= 0.25 * sf["t_park"]
    # |y| of the reversed run follows its mirror's to ALIGN's end: the first turn-in differs
    # (pivoting about the brake axle behind or ahead of the centre; 9.9 cm measured at most),
    # then both converge. The old firmware's reverse grew |y| instead (16 cm after 1.9 m).
    n = int(np.argmax(fwd.rows["mode"] != "ALIGN"))
    ey_r = np.abs(rev.rows["y"][:n])
    ey_f = np.abs(fwd.rows["y"][:n])
    assert np.abs(ey_r - ey_f).max() <= 0.12
    assert ey_r.max() <= abs(y0) + 0.01  # never grows
    n_rev = int(np.argmax(rev.rows["mode"] != "ALIGN"))
    assert abs(rev.rows["y"][n_rev]) <= 0.03 + 0.005  # ALIGN's gate (tol_y) when it leaves


def test_gives_up_honestly_when_the_goal_cannot_hold():
    """With a parking tolerance the law cannot reach (0.5 mm) every x approach ends off the
    line: the controller re-aligns realign_max times, then halts with GAVE_UP; the summary
    says so and the run does not count as parked."""
    sc = Scenario("strict", "strict", (0.0, 0.3, 0.0), Goal(2.0, 0.0, 0.0), duration=120.0,
                  params={"park_tol_y_um": 500, "realign_max": 1})
    res = run(sc, "sil")
    s = res.summary()
    assert s["final_mode"] == "HALTED" and s["halt_reason"] == "GAVE_UP", s
    assert s["attempts"] == 1 and not s["converged"]
    halted = res.rows["mode"] == "HALTED"
    assert (res.rows["brake1"][halted] == 1).all() and (res.rows["drive"][halted] == 0).all()


def test_dead_drive_halts_with_no_progress():
    """A drive that never moves the robot (align_drive 0.5 N, under the gearbox's stiction)
    halts in HALTED with NO_PROGRESS after stall_ms, instead of ALIGN forever. The pivot trim
    is off: it would push this (live) drive free after half of stall_ms, which is its job."""
    sc = Scenario("dead", "dead", (0.0, 0.3, 0.0), Goal(2.0, 0.0, 0.0), duration=10.0,
                  params={"align_drive_mN": 500, "pivot_trim_mN_per_s": 0})
    res = run(sc, "sil")
    s = res.summary()
    assert (s["final_mode"], s["halt_reason"]) == ("HALTED", "NO_PROGRESS"), s
    t_halt = float(res.rows["t"][np.argmax(res.rows["mode"] == "HALTED")])
    assert 4.0 <= t_halt <= 4.1  # stall_ms = 4000 from the first driven pose


def test_a_motor_too_weak_to_move_the_robot_halts_with_the_pivot_trim_on():
    """The default pivot trim raises the command of a stuck robot, not the motor's force: a
    motor whose stall force only just beats its gearbox (1 N against 0.95 N) still never moves
    the robot, and the watchdog halts it after stall_ms as with the trim off."""
    from mamr_host.dynamics import get_preset
    from mamr_host.dynamics.params import DCMotorDrive

    robot = get_preset("prototype").replace(drive=DCMotorDrive(force_max=1.0, stiction=0.95))
    sc = Scenario("weak", "weak", (0.0, 0.3, 0.0), Goal(2.0, 0.0, 0.0), duration=10.0,
                  preset="prototype")
    res = run(sc, "sil", robot_params=robot)
    s = res.summary()
    assert (s["final_mode"], s["halt_reason"]) == ("HALTED", "NO_PROGRESS"), s
    t_halt = float(res.rows["t"][np.argmax(res.rows["mode"] == "HALTED")])
    assert 4.0 <= t_halt <= 4.1
    moved = np.hypot(res.rows["x"] - res.rows["x"][0], res.rows["y"] - res.rows["y"][0])
    assert float(moved.max()) < 0.005


def test_envelope_case_world_start_is_the_goal_frame_start():
    """scripts/envelope.py places starts in the goal frame; its conversion must invert the
    controller's frame change (a wrong rotation would test other cases than it says)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "scripts" / "envelope.py"
    spec = importlib.util.spec_from_file_location("envelope_script", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for beta in mod.BETAS:
        for _name, x, y, th, _duration in mod.GEOMETRIES:
            wx, wy, wth = mod.world_start(beta, x, y, th)
            sc = Scenario("c", "c", (wx, wy, wth), Goal(*mod.GOAL, beta))
            e_x, e_y, e_th = goal_errors(sc, wx, wy, wth)
            assert math.isclose(-e_x, x, abs_tol=1e-3) and math.isclose(-e_y, y, abs_tol=1e-3)
            assert math.isclose(math.remainder(-e_th - th, 360.0), 0.0, abs_tol=1e-2)


def _parks_sooner_than_with(sc: Scenario, t_max: float, params: dict, by: float) -> None:
    """``sc`` parks on the SIL within ``t_max`` s, and more than ``by`` s sooner than with
    ``params`` (which may not park at all)."""
    s = run(sc, "sil").summary()
    assert s["converged"] and s["t_park"] < t_max, s
    other = run(sc.with_overrides(params=params), "sil").summary()
    assert other["t_park"] is None or other["t_park"] > s["t_park"] + by, other


def test_goal_far_beside_the_start_parks_sooner_with_the_steeper_approach():
    """A goal 3 m beside the start and 2 m ahead (prototype): at the table's 22 deg approach
    alignment needs ~7.5 m along the axis and overshoots the goal's x by ~5 m; the steeper
    approach beyond steer_from_um aligns sooner and parks well inside 120 s. Measured 67.5 s
    against 109.2 s with steer_bam_per_m = 0 before ALIGN's turn back; with it (which keeps the
    steer-less run within 1 m of the goal's x) 53.1 s against 69.5 s."""
    sc = Scenario("beside_3m", "beside_3m", (0.0, 0.0, 0.0), Goal(2.0, 3.0, 0.0),
                  preset="prototype", duration=120.0)
    _parks_sooner_than_with(sc, t_max=90.0, params={"steer_bam_per_m": 0}, by=10.0)


def test_goal_4m_beside_parks_sooner_with_the_60_deg_cap():
    """Beyond 1.575 m of |e_y| the 35 deg cap held the approach at 57 deg: a goal 4 m beside,
    1 m behind and at 30 deg (prototype) parked at 102.8 s. The 60 deg default parks it at
    83.8 s (and without the steer it did not park in 150 s). Both with ALIGN's turn back off: it
    keeps either cap's run within 1 m of the goal's x (68.5 s with 60 deg, 66.7 s with 35 deg,
    98.6 s without the steer), so the cap shows only on the long trip it was made for."""
    off = {"align_turn_back_um": 0}
    sc = Scenario("beside_4m", "beside_4m", (0.0, 0.0, 0.0), Goal(-1.0, 4.0, 30.0),
                  preset="prototype", duration=150.0, params=off)
    _parks_sooner_than_with(sc, t_max=95.0, params={**off, "steer_max_bam": 6372}, by=10.0)


def test_speed_loop_parks_a_robot_whose_motor_the_forces_do_not_move():
    """A lab.toml robot (stiction 2.97 N, damping 20 N s/m) that the open-loop forces
    strand: APPROACH_X's 3 N minimum cannot beat the stiction 0.3 m short of the goal
    (NO_PROGRESS). The speed loop pushes it to the nominal robot's speed and it parks."""
    from mamr_host.dynamics import get_preset
    from mamr_host.dynamics.params import DCMotorDrive

    robot = get_preset("prototype").replace(
        I=0.28, mu1=0.37, mu2=0.37, roller_resistance=0.022,
        drive=DCMotorDrive(force_max=24.0, damping=20.3, stiction=2.97))
    sc = Scenario("weak_motor", "weak_motor", (0.0, -1.08, -17.0), Goal(7.0, 0.0, 0.0),
                  preset="prototype", duration=120.0)
    s = run(sc, "sil", robot_params=robot).summary()
    assert s["converged"], s
    open_loop = run(sc.with_overrides(params={"speed_gain_mN_per_mm": 0}), "sil",
                    robot_params=robot).summary()
    assert not open_loop["converged"] and open_loop["halt_reason"] == "NO_PROGRESS", open_loop
