"""User presets as TOML files: loading, validation messages, round trip, and the commands that
accept them in place of a preset name."""

import json

import pytest

from mamr_host.cli import main
from mamr_host.dynamics import PRESETS, DCMotorDrive, IdealDrive, ParameterError, get_preset
from mamr_host.dynamics.preset_file import (
    MocapOverrides,
    load_preset_file,
    preset_to_toml,
    resolve_preset,
)


def write(tmp_path, text, name="lab.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_overrides_apply_on_top_of_the_base(tmp_path):
    p = write(tmp_path, 'base = "prototype"\nI = 0.21\nmu2 = 0.5\n[drive]\ndamping = 31.0\n'
                        '[brake]\ndelay_on = 0.02\n[mocap]\nlatency = 0.014\nnoise_deg = 0.3\n')
    pf = load_preset_file(p)
    base = PRESETS["prototype"]
    assert pf.base == "prototype"
    assert (pf.params.I, pf.params.mu1, pf.params.mu2) == (0.21, base.mu1, 0.5)
    assert pf.params.drive == DCMotorDrive(force_max=base.drive.force_max, damping=31.0,
                                           stiction=base.drive.stiction)
    assert pf.params.brake.delay_on == 0.02 and pf.params.brake.delay_off == base.brake.delay_off
    assert pf.mocap == MocapOverrides(latency=0.014, noise_deg=0.3)
    # every entry point agrees: the loader, resolve_preset and get_preset's hook
    assert resolve_preset(p) == get_preset(str(p)) == pf.params


def test_drive_kind_switches_models_and_defaults_to_the_bases(tmp_path):
    dc = load_preset_file(write(tmp_path, 'base = "paper"\n[drive]\nkind = "dc_motor"\n'
                                          'force_max = 12\n')).params
    assert dc.drive == DCMotorDrive(force_max=12.0)
    ideal = load_preset_file(write(tmp_path, 'base = "prototype"\n[drive]\nkind = "ideal"\n',
                                   "i.toml")).params
    assert isinstance(ideal.drive, IdealDrive)
    assert load_preset_file(write(tmp_path, "m = 7.0\n", "d.toml")).params == \
        PRESETS["paper"].replace(m=7.0)  # no base: the paper's table


@pytest.mark.parametrize("text, culprit", [
    ("Inertia = 1\n", "Inertia: unknown key"),
    ('base = "nope"\n', "base: expected a built-in preset"),
    ('I = "heavy"\n', "I: expected a finite number, found 'heavy'"),
    ("I = -1.0\n", "RobotParams.I = -1.0 is outside"),
    ("[drive]\nforce_max = 10\n", "need kind = \"dc_motor\""),
    ('[drive]\nkind = "turbo"\n', "drive.kind: expected one of"),
    ('base = "prototype"\n[drive]\nstiction = 30\n', "stiction = 30.0 N must be below"),
    ("[brake]\ndelay = 0.1\n", "brake.delay: unknown key"),
    ("[mocap]\nlatency = -0.01\n", "mocap.latency: expected a value in"),
    ("I = [1\n", "not valid TOML"),
])
def test_errors_name_the_file_the_key_and_what_was_found(tmp_path, text, culprit):
    p = write(tmp_path, text)
    with pytest.raises(ParameterError) as err:
        load_preset_file(p)
    assert str(p) in str(err.value) and culprit in str(err.value)


def test_a_missing_file_is_one_clear_error():
    with pytest.raises(ParameterError, match="preset file nowhere/lab.toml not found"):
        get_preset("nowhere/lab.toml")


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_builtin_round_trips_through_toml(tmp_path, name):
    p = write(tmp_path, preset_to_toml(PRESETS[name], name))
    assert load_preset_file(p).params == PRESETS[name]


def test_only_changed_writes_the_difference_and_reads_back_the_same(tmp_path):
    params = PRESETS["prototype"].replace(I=0.3, drive=DCMotorDrive(damping=40.0))
    text = preset_to_toml(params, "prototype", only_changed=True,
                          mocap=MocapOverrides(latency=0.02), comments={"I": "+- 0.01"})
    assert "I = 0.3  # +- 0.01" in text and "mu1" not in text and "delay_on" not in text
    pf = load_preset_file(write(tmp_path, text))
    assert pf.params == params and pf.mocap.latency == 0.02


def test_presets_command_lists_and_prints_loadable_toml(tmp_path, capsys):
    assert main(["presets"]) == 0
    listing = capsys.readouterr().out
    assert all(name in listing for name in PRESETS)
    assert main(["presets", "prototype"]) == 0
    p = write(tmp_path, capsys.readouterr().out)
    assert load_preset_file(p).params == PRESETS["prototype"]


def test_sim_runs_a_preset_file_and_takes_its_mocap_table(tmp_path, capsys):
    """A heavier robot from a file changes the run; the file's [mocap] latency reaches it."""
    heavy = write(tmp_path, 'base = "paper_093_dc"\nm = 20.0\n[mocap]\nlatency = 0.02\n')
    outs = []
    for preset in ("paper_093_dc", str(heavy)):
        main(["sim", "--json", "--duration", "3", "--preset", preset])
        outs.append(json.loads(capsys.readouterr().out))
    assert outs[1]["preset"] == str(heavy)
    assert outs[1]["x"] < outs[0]["x"] - 0.01  # 3x the mass: it got less far in 3 s
    from mamr_host.commands.sim import build_scenario, register  # noqa: F401
    import argparse

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    sc = build_scenario(parser.parse_args(["sim", "--preset", str(heavy)]))
    assert sc.mocap_latency == 0.02 and sc.preset == str(heavy)


def test_sim_refuses_a_bad_preset_file_in_one_line(tmp_path, capsys):
    bad = write(tmp_path, "mu1 = 9\n")
    assert main(["sim", "--preset", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "mu1" in err and "Traceback" not in err


def test_robustness_and_tune_take_a_preset_file_for_the_sets_base(tmp_path):
    """identify -> robustness/tune: --preset FILE.toml replaces the set's meta.preset."""
    from mamr_host.cli import build_parser
    from mamr_host.commands.robustness import load

    lab = write(tmp_path, 'base = "prototype"\nI = 0.25\n')
    parser = build_parser()
    for argv in (["robustness", "lab", "--preset", str(lab)],
                 ["tune", "lab", "-o", str(tmp_path / "t.toml"), "--preset", str(lab)]):
        args = parser.parse_args(argv)
        if not hasattr(args, "samples"):
            args.samples = 1
        uset = load(args)
        assert uset.preset == str(lab.resolve()) and get_preset(uset.preset).I == 0.25
    # A missing preset file is refused while the arguments are parsed (exit 2, one line).
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["robustness", "lab", "--preset", str(tmp_path / "none.toml")])
    assert exc.value.code == 2
