"""mamr-host tune: the search space, CMA-ES with common random numbers, checkpoint/resume."""

from __future__ import annotations

import pytest

from mamr_codegen.fis import spec_to_toml
from mamr_codegen.spec import DEFAULT_SPEC, load_spec, parse_spec_text
from mamr_host.cli import main
from mamr_host.executor import LocalExecutor
from mamr_host.errors import UserError
from mamr_host.robustness.uncertainty import parse_set_text
from mamr_host.wire import default_params
from mamr_host.tuning import space
from mamr_host.tuning.tuner import Tuner, best_of, score

# Short runs from a start the default design aligns from: candidates differ in what they do.
SET = """
[meta]
name = "tiny"
preset = "paper_093_dc"
[run]
duration = 6.0
[mocap]
sigma_theta_deg = 0.0
latency_ms = { uniform = [0.0, 20.0] }
[start]
y = { uniform = [0.3, 0.6] }
[goal]
x = 2.3
"""
# Firmware parameters only: every candidate runs the committed table, no compile per candidate.
PARAM_KNOBS = "align_drive_mN,est_alpha_q8"


def test_knobs_round_trip_the_start_design():
    spec = load_spec(DEFAULT_SPEC)
    params = default_params()
    knobs = space.select(None)
    values = [space.current(spec, params, k) for k in knobs]
    same, p2 = space.apply(spec, params, knobs, values)
    assert same.inputs == spec.inputs and same.brake == spec.brake and p2 == params
    # Written out and read back by the spec loader: still the same design.
    again = parse_spec_text(spec_to_toml(same, "t"), "t.toml")
    assert again.inputs == spec.inputs and again.rules == spec.rules


def test_membership_knobs_keep_the_rule_base_antisymmetric():
    spec = load_spec(DEFAULT_SPEC)
    knobs = space.select("e_y.slope,e_y.centre,brake.threshold,brake.hysteresis_fraction")
    new, _p = space.apply(spec, {}, knobs, [45.0, 0.2, 0.16, 0.5])
    terms = {t.name: t.params for t in new.inputs[1].terms}
    assert terms["P"] == (45.0, 0.2) and terms["N"] == (-45.0, -0.2)
    assert terms["Z"] == dict((t.name, t.params) for t in spec.inputs[1].terms)["Z"]
    assert (new.brake.threshold, new.brake.hysteresis) == (0.16, 0.08)
    assert all(k.encode(k.decode(0.3)) == pytest.approx(0.3, abs=1e-3) for k in knobs)


def test_unknown_knob_is_a_user_error():
    with pytest.raises(UserError, match="unknown knob 'e_z.slope'"):
        space.select("e_z.slope")


def test_score_puts_park_rate_first():
    parked = {"converged": True, "t_park": 100.0, "brake_switches": 5000, "duration": 100.0}
    failed = {"converged": False, "t_park": None, "brake_switches": 0, "duration": 100.0}
    # One more parked run beats any time or switch count, with 64 samples.
    s_more = score([parked] * 33 + [failed] * 31, 100.0)[0]
    s_less = score([{**parked, "t_park": 1.0, "brake_switches": 0}] * 32 + [failed] * 32,
                   100.0)[0]
    assert s_more < s_less


def _tuner(tmp_path, generations, ckpt="t.ckpt"):
    uset = parse_set_text(SET, "tiny.toml")
    spec = load_spec(DEFAULT_SPEC)
    knobs = space.select(PARAM_KNOBS)
    params = {k.name: default_params()[k.name] for k in knobs}
    return Tuner(uset, spec, params, knobs, LocalExecutor(1), samples=3, seed=7, popsize=3,
                 generations=generations, checkpoint=tmp_path / ckpt)


def test_seeded_search_resumes_from_its_checkpoint(tmp_path):
    one = _tuner(tmp_path, 1).run()
    assert one.generation == 1 and len(one.history) == 1 + 3
    assert (tmp_path / "t.ckpt").is_file()
    resumed = _tuner(tmp_path, 2).run()  # same checkpoint: generation 1 is not run again
    assert resumed.generation == 2 and len(resumed.history) == 1 + 3 + 3
    assert [c.values for c in resumed.history[:4]] == [c.values for c in one.history]
    fresh = _tuner(tmp_path, 2, ckpt="other.ckpt").run()  # same seed, from scratch
    assert [c.values for c in fresh.history] == [c.values for c in resumed.history]
    assert [c.score for c in fresh.history] == [c.score for c in resumed.history]
    assert best_of(fresh).score <= fresh.history[0].score
    # Common random numbers: the start design scored twice on the same samples scores the same.
    assert fresh.history[0].score == one.history[0].score


def test_a_checkpoint_of_another_run_is_refused(tmp_path):
    _tuner(tmp_path, 1).run()
    uset = parse_set_text(SET.replace("0.6", "0.7"), "tiny.toml")
    t = _tuner(tmp_path, 2)
    t.uset = uset
    with pytest.raises(UserError, match="checkpoint of another tuning run"):
        t.run()


def test_cli_writes_a_spec_that_codegen_compiles(tmp_path, capsys):
    (tmp_path / "tiny.toml").write_text(SET)
    out = tmp_path / "tuned.toml"
    assert main(["tune", str(tmp_path / "tiny.toml"), "-o", str(out), "--samples", "2",
                 "--generations", "1", "--popsize", "2", "--knobs", PARAM_KNOBS,
                 "--executor", "local:1", "--skip-paper", "--no-roa",
                 "--cert-points", "2000", "--cert-grid", "11"]) == 0
    text = capsys.readouterr().out
    assert "verdict: not a default" in text and "paper scenarios not run" in text
    tuned = load_spec(out)
    assert tuned.inputs == load_spec(DEFAULT_SPEC).inputs  # no membership knob searched
    assert tuned.name == "tuned"  # its own name in INFO, beside its hash
    for suffix in (".report.md", ".png", ".json", ".ckpt"):
        assert out.with_suffix(suffix).is_file(), suffix
    # The tuned firmware parameters are the spec's compiled defaults, by protocol name.
    assert [name for name, _v in tuned.params] == PARAM_KNOBS.split(",")
    assert main(["robustness", str(tmp_path / "tiny.toml"), "--samples", "1", "--spec",
                 str(out), "--executor", "local:1", "--out", str(tmp_path / "m")]) == 0
    from mamr_codegen.cli import main as codegen

    assert codegen(["build", str(out), "-o", str(tmp_path / "t.h")]) == 0
    header = (tmp_path / "t.h").read_text()
    for name, value in tuned.params:
        assert f"(id) == MAMR_PARAM_{name.upper()} ? {value}L" in header


def test_one_lost_sweep_start_outweighs_the_whole_set():
    parked = {"converged": True, "t_park": 100.0, "brake_switches": 5000, "duration": 100.0}
    failed = {"converged": False, "t_park": None, "brake_switches": 0, "duration": 100.0}
    # Parks nothing of the set but every sweep start, against everything but one sweep start.
    keeps = score([failed] * 64, 100.0, [parked] * 6)[0]
    loses = score([{**parked, "t_park": 1.0, "brake_switches": 0}] * 64, 100.0,
                  [parked] * 5 + [failed])[0]
    assert keeps < loses
    assert score([parked] * 4, 100.0, [parked, failed, failed])[0] > \
        score([parked] * 4, 100.0, [parked, parked, failed])[0]


# Six starts to 2.3,0,0 on paper_093_dc: the default design parks all six within 40 s, and
# the two from 1 m off the line need more than 25 s.
ROA = dict(preset="paper_093_dc", y0="0.2,0.6,1.0", theta0="-30,30", goal=(2.3, 0.0, 0.0))


def _roa_tuner(tmp_path, duration, generations=1):
    from mamr_host.tuning.roa import RoaConstraint

    t = _tuner(tmp_path, generations, ckpt=f"roa{duration:g}.ckpt")
    t.roa = RoaConstraint(**ROA, duration=duration)
    t.__post_init__()
    return t


def test_the_sweep_constraint_counts_what_the_sweep_command_counts(tmp_path):
    from mamr_host import sweep
    from mamr_host.scenarios import Goal

    state = _roa_tuner(tmp_path, 25.0).run()
    start = state.history[0]
    c = _roa_tuner(tmp_path, 25.0).roa
    rows = sweep.run_sweep(sweep.SweepSpec(Goal(*c.goal), preset=c.preset, duration=25.0),
                           c.starts(), jobs=1)  # the single-run engine, start by start
    assert start.roa_lost == sum(not r["converged"] for r in rows)
    assert 0 < start.roa_lost < len(rows)  # a constraint that binds: some lost, not all
    assert all(cand.roa_lost is not None for cand in state.history)
    # Scores carry the lost starts: no candidate losing more is ranked above one losing fewer.
    ranked = sorted(state.history, key=lambda cand: cand.score)
    assert [cand.roa_lost for cand in ranked] == sorted(cand.roa_lost for cand in ranked)


def test_a_start_design_that_keeps_the_sweep_is_never_traded_for_park_rate(tmp_path):
    state = _roa_tuner(tmp_path, 40.0, generations=2).run()
    assert state.history[0].roa_lost == 0
    assert best_of(state).roa_lost == 0 and best_of(state).score <= state.history[0].score
    # Resuming with another constraint is another run.
    other = _roa_tuner(tmp_path, 25.0)
    other.checkpoint = tmp_path / "roa40.ckpt"
    with pytest.raises(UserError, match="sweep constraint"):
        other.run()
