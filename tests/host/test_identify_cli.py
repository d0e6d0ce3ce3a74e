"""`mamr-host experiment` and `mamr-host identify` as a lab calls them: log, fit, preset file,
figure, --check, and one-line errors."""

import json

import pytest

from mamr_host.cli import main
from mamr_host.dynamics import PRESETS
from mamr_host.dynamics.preset_file import load_preset_file, preset_to_toml
from mamr_host.runlog import BASE_COLUMNS, read_run_log


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A robot with 31 N*s/m of damping (the prototype has 25), and one drive-step log of it
    through a mocap with noise and 15 ms of latency."""
    d = tmp_path_factory.mktemp("lab")
    truth = d / "truth.toml"
    truth.write_text(preset_to_toml(PRESETS["prototype"].replace(
        drive=PRESETS["prototype"].drive.__class__(damping=31.0)), "prototype"))
    log = d / "step.csv"
    url = f"sim:{truth}?noise=0.0005&noise_deg=0.2&latency=0.015&seed=5"
    assert main(["experiment", "drive_step", "--source", url, "--log", str(log)]) == 0
    return d, truth, log


def test_experiment_writes_a_normal_run_log_with_the_commands(lab, capsys):
    _d, _truth, log = lab
    meta, rows = read_run_log(log)
    assert list(rows)[:len(BASE_COLUMNS)] == list(BASE_COLUMNS)
    assert meta["experiment"] == "drive_step" and meta["source"]["latency_s"] == 0.015
    assert set(rows["mode"]) == {"EXCITE"}
    # the schedule is in the log: a step above the stall force, and rests with brakes on
    assert rows["drive"].max() == pytest.approx(1.5 * 20.0) and rows["drive"].min() < 0
    assert (rows["brake1"][rows["drive"] == 0] == 1).any()
    # poses arrive one latency after capture
    assert abs((rows["t"] - rows["t_capture"]).mean() - 0.015) < 1e-6


def test_identify_writes_a_loadable_preset_and_a_figure_then_check_prefers_it(lab, capsys):
    d, truth, log = lab
    out = d / "fit.toml"
    code = main(["identify", str(log), "--base", str(truth), "--free", "latency",
                 "--max-evals", "6", "-o", str(out), "--json", "--quiet"])
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    assert abs(res["values"]["latency"] - 0.015) < 0.003
    assert res["sigma"]["latency"] > 0 and 0.3 < res["rms_mm"][0] < 1.0
    pf = load_preset_file(out)
    assert pf.mocap.latency == pytest.approx(res["values"]["latency"])
    assert pf.params.drive.damping == 31.0  # the base file's value, carried over
    assert (d / "fit.png").stat().st_size > 10_000
    # held-out check: the fitted file against the prototype (damping 25, no latency)
    code = main(["identify", "--check", str(out), str(log), "--base", "prototype",
                 "--latency", "0", "--max-evals", "3", "--json", "--quiet"])
    chk = json.loads(capsys.readouterr().out)
    assert code == 0 and chk["rms_mm"][0] < chk["base_rms_mm"][0]


@pytest.mark.parametrize("argv, culprit", [
    (["--free", "I,wheelbase", "-o", "x.toml"], "unknown parameter(s) wheelbase"),
    ([], "-o FITTED.toml is required"),
    (["--base", "nope", "-o", "x.toml"], "unknown dynamics preset 'nope'"),
    (["--segment", "0", "-o", "x.toml"], "argument --segment: expected a number in (0, 600] s"),
])
def test_identify_refuses_bad_input_in_one_line(lab, capsys, argv, culprit):
    _d, _truth, log = lab
    assert main(["identify", str(log), *argv]) == 2
    err = capsys.readouterr().err
    assert culprit in err and "Traceback" not in err


def test_identify_names_a_missing_log_and_experiment_a_bad_kind(capsys):
    assert main(["identify", "nowhere.csv", "-o", "x.toml"]) == 2
    assert "argument LOG: expected a readable text file (no such file or directory), found " \
        "'nowhere.csv'" in capsys.readouterr().err
    assert main(["experiment", "spin", "--log", "x.csv"]) == 2
    assert "invalid choice: 'spin' (choose from 'coast_down', 'pivot', 'brake_pulses', " \
        "'drive_step')" in capsys.readouterr().err
