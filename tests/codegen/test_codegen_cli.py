"""The mamr-codegen command line, run in-process (and once through the installed script)."""

from __future__ import annotations

import argparse
import csv
import io
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import INCLUDE, build_host_lookup, run_c_lookup
from mamr_codegen import algorithm1
from mamr_codegen.cli import main
from mamr_codegen.errors import run_cli
from mamr_codegen.spec import DEFAULT_SPEC, load_spec
from mamr_codegen.units import inputs_to_raw
from test_codegen_fis import LAB_FIS

# The default spec on a small grid with node entries: quick to compile, same design.
SMALL = re.sub(
    r"^points = .*$", "points = [6, 6, 5]", DEFAULT_SPEC.read_text(encoding="utf-8"), flags=re.MULTILINE
).replace('fit = "least_squares"', 'fit = "nodes"')


@pytest.fixture
def small_spec(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def _write_inputs(path, columns):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["e_theta", "e_y", "de_theta"])
        w.writerows(zip(*columns))


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _rows(text):
    return list(csv.DictReader(io.StringIO(text)))


def test_eval_lut_equals_the_c_lookup_bit_for_bit(tmp_path, capsys):
    rng = np.random.default_rng(9)
    n = 100_000
    columns = [rng.uniform(-120, 120, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-80, 80, n)]
    _write_inputs(tmp_path / "in.csv", columns)
    code, out, _ = _run(capsys, "eval", "--engine", "lut", "--csv", tmp_path / "in.csv")
    assert code == 0
    rows = _rows(out)
    assert len(rows) == n
    scale = 2 ** 14  # Q14 for the default spec's output universe [-1, 1]
    f_raw = np.array([float(r["F"]) * scale for r in rows])
    assert np.all(f_raw == np.round(f_raw))
    raw_inputs = np.stack(inputs_to_raw(*columns), axis=1)
    exe = build_host_lookup(INCLUDE, tmp_path)
    np.testing.assert_array_equal(f_raw.astype(np.int64), run_c_lookup(exe, raw_inputs))


def test_eval_float_prints_inputs_output_and_brakes(tmp_path, capsys, paper_spec):
    columns = [[0.0, 40.0, -40.0, 1e6], [0.0, 0.5, -0.5, 0.0], [0.0, 0.0, 0.0, 0.0]]
    _write_inputs(tmp_path / "in.csv", columns)
    code, out, _ = _run(capsys, "eval", "--engine", "float", "--csv", tmp_path / "in.csv")
    assert code == 0
    assert out.splitlines()[0] == "e_theta,e_y,de_theta,F,brake1,brake2"
    rows = _rows(out)
    f = np.array([float(r["F"]) for r in rows])
    assert abs(f[0]) < 1e-12 and f[1] > paper_spec.brake.threshold and f[2] == pytest.approx(-f[1])
    expected = algorithm1.brake_bits(algorithm1.decide(paper_spec.brake, f))
    assert [int(r["brake1"]) for r in rows] == list(expected[0])
    assert [int(r["brake2"]) for r in rows] == list(expected[1])
    assert (rows[0]["brake1"], rows[0]["brake2"]) == ("0", "0")
    assert (rows[1]["brake1"], rows[1]["brake2"]) == ("1", "0")


def test_eval_sequence_carries_hysteresis(tmp_path, capsys, small_spec):
    spec = load_spec(small_spec)
    from mamr_codegen.inference import FloatInference

    # Find an e_theta whose F lies inside the hysteresis band (release < F < threshold).
    grid = np.linspace(0, 90, 3601)
    f = FloatInference(spec)(grid, 0.0, 0.0)
    band = grid[(f > spec.brake.release + 0.005) & (f < spec.brake.threshold - 0.005)][0]
    _write_inputs(tmp_path / "in.csv", [[60.0, band, band, 0.0], [0.0] * 4, [0.0] * 4])
    _, stateless, _ = _run(capsys, "eval", "--engine", "float", "--spec", small_spec, "--csv", tmp_path / "in.csv")
    _, sequence, _ = _run(capsys, "eval", "--engine", "float", "--spec", small_spec, "--csv", tmp_path / "in.csv", "--sequence")
    assert [r["brake1"] for r in _rows(stateless)] == ["1", "0", "0", "0"]
    assert [r["brake1"] for r in _rows(sequence)] == ["1", "1", "1", "0"]


@pytest.mark.parametrize(
    "content, words",
    [
        ("a,b,c\n1,2,3\n", "header: expected columns e_theta,e_y,de_theta"),
        ("e_theta,e_y,de_theta\n1,2,3\n1,x,3\n", "line 3, column e_y: expected a number, found 'x'"),
    ],
)
def test_eval_bad_csv_is_one_clear_line(tmp_path, capsys, content, words):
    (tmp_path / "bad.csv").write_text(content)
    code, out, err = _run(capsys, "eval", "--engine", "float", "--csv", tmp_path / "bad.csv")
    assert code == 2 and out == ""
    assert err.startswith("mamr-codegen: error: ") and words in err and "bad.csv" in err


def test_build_writes_header_and_check_detects_staleness(tmp_path, capsys, small_spec):
    header = tmp_path / "out" / "mamr_lut_table.h"
    assert _run(capsys, "build", small_spec, "-o", header)[0] == 0
    text = header.read_text()
    assert f"0x{load_spec(small_spec).hash:08X}UL" in text and "#define MAMR_LUT_N_E_THETA 6" in text
    assert f"mamr-codegen build {small_spec.resolve().as_posix()} -o {header.resolve().as_posix()}" in text
    assert _run(capsys, "build", small_spec, "-o", header, "--check")[0] == 0
    header.write_text(text.replace("#define MAMR_LUT_N_E_Y 6", "#define MAMR_LUT_N_E_Y 7"))
    code, out, _ = _run(capsys, "build", small_spec, "-o", header, "--check")
    assert code == 1 and "stale" in out


def test_report_json(small_spec, capsys):
    code, out, _ = _run(capsys, "report", small_spec, "--json", "--points", 20000, "--grid", 11)
    assert code == 0
    data = json.loads(out)
    assert data["spec_hash"] == f"0x{load_spec(small_spec).hash:08X}"
    sizes = data["sizes"]
    assert len(sizes) >= 3 and sum(s["is_spec_size"] for s in sizes) == 1
    for s in sizes:
        assert s["random"]["points"] == 20000 and s["grid"]["points"] == 11**3
        assert 0 <= s["random"]["agreement_percent"] <= 100
        n0, n1, n2 = s["points"]
        planes = n1 // 2 + 1 if s["half_table"] else n1  # the half: e_y >= 0 only
        assert s["half_table"] == (n1 % 2 == 1)  # the small spec is antisymmetric
        assert s["flash_bytes"] > s["table_bytes"] == n0 * planes * n2 * s["entry_bits"] // 8
    bigger = sorted(sizes, key=lambda s: s["flash_bytes"])
    assert bigger[-1]["random"]["rms_error"] < bigger[0]["random"]["rms_error"]


def test_report_text_is_a_markdown_table(small_spec, capsys):
    code, out, _ = _run(capsys, "report", small_spec, "--points", 5000, "--grid", 5, "--only-spec-size")
    assert code == 0 and "| 6x6x5 (spec) |" in out and "agree %" in out


def test_check_and_missing_spec(capsys, tmp_path):
    code, out, _ = _run(capsys, "check")
    assert code == 0 and "is valid, hash 0x" in out and "26 rules" in out
    code, _, err = _run(capsys, "check", tmp_path / "none.toml")
    assert code == 2 and "none.toml" in err and "expected a readable" in err and len(err.splitlines()) == 1


def test_import_fis_writes_a_loadable_spec(tmp_path, capsys):
    (tmp_path / "lab.fis").write_text(LAB_FIS)
    code, _, _ = _run(capsys, "import-fis", tmp_path / "lab.fis", "-o", tmp_path / "lab.toml", "--threshold", 0.3)
    assert code == 0
    spec = load_spec(tmp_path / "lab.toml")
    assert spec.name == "lab_parking" and spec.brake.threshold == 0.3 and len(spec.rules) == 4


def test_export_fis_to_stdout(capsys):
    code, out, _ = _run(capsys, "export-fis")
    assert code == 0 and out.startswith("[System]\nName='paper'") and "NumRules=26" in out


def test_help_teaches(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for word in ("build", "report", "eval", "import-fis", "typical use"):
        assert word in out


@pytest.mark.skipif(shutil.which("mamr-codegen") is None, reason="package not installed")
def test_installed_entry_point():
    result = subprocess.run(["mamr-codegen", "--version"], capture_output=True, text=True, check=True)
    assert result.stdout.startswith("mamr-codegen ")


def test_a_reader_closing_the_pipe_early_ends_quietly(tmp_path):
    """`mamr-codegen eval ... | head -1`: the closed pipe ends the run with status 0 and no
    traceback (run_cli, shared by both CLIs)."""
    rows = "\n".join(f"{t % 90},{(t % 200) / 200 - 0.5},{t % 60}" for t in range(20000))
    csv_in = tmp_path / "in.csv"
    csv_in.write_text("e_theta,e_y,de_theta\n" + rows + "\n")
    proc = subprocess.Popen([sys.executable, "-m", "mamr_codegen.cli", "eval", "--engine", "float",
                             "--csv", str(csv_in)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout.readline()
    proc.stdout.close()  # what `head -1` does after its line
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err


def test_ctrl_c_is_one_line_with_status_130(capsys):
    def interrupted(_args):
        raise KeyboardInterrupt

    parser = argparse.ArgumentParser(prog="mamr-x")
    parser.add_subparsers().add_parser("go").set_defaults(func=interrupted)
    assert run_cli(parser, ["go"]) == 130
    assert capsys.readouterr().err == "mamr-x: interrupted\n"


@pytest.mark.parametrize("engine, bad", [("lut", "nan"), ("float", " NaN"), ("lut", "-Infinity")])
def test_eval_refuses_non_finite_inputs_naming_the_row(tmp_path, capsys, engine, bad):
    # Before: the LUT said brake 2 and the float design 0 for a NaN row, exit 0.
    (tmp_path / "in.csv").write_text(f"e_theta,e_y,de_theta\n10,0.2,0\n5,{bad},0\n")
    code, out, err = _run(capsys, "eval", "--engine", engine, "--csv", tmp_path / "in.csv")
    assert code == 2 and out == ""
    (line,) = err.strip().splitlines()
    assert "line 3, column e_y" in line and "finite" in line and "(m)" in line
    assert bad.strip() in line
