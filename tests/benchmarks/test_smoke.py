"""Smoke run of every benchmark in its tiny configuration: does it still execute, and are its
figures sane? Only what must hold on any machine is checked (no timing: wall-clock figures
only have to be positive). The full run is `python3 benchmarks/run_all.py`."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ARDUINO = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h")


def _missing() -> str | None:
    for tool in ("avr-gcc", "avr-size", "gcc"):
        if not shutil.which(tool):
            return f"{tool} not found"
    if not Path("/usr/include/simavr/sim_avr.h").is_file():
        return "simavr headers not found (libsimavr-dev)"
    if not ARDUINO.is_file():
        return "Arduino AVR core not found (arduino-core-avr)"
    return None


@pytest.fixture(scope="module")
def run_all():
    reason = _missing()
    if reason:
        pytest.skip(f"benchmarks need the AVR toolchain and simavr: {reason}")
    import run_all  # benchmarks/ is on pytest's pythonpath (pyproject.toml)

    return run_all


@pytest.fixture(scope="module")
def results(run_all, tmp_path_factory):
    return run_all.run(run_all.QUICK, log=lambda _s: None,
                       avr_dir=tmp_path_factory.mktemp("bench-avr"))


def test_avr_micro_counts_cycles_and_checks_answers(results):
    m = results["avr_micro"]
    cycles = {k: v["mean"] for k, v in m["cycles"].items()}
    assert set(cycles) == {"lut", "fis", "fis_tabled", "fis_per_term"}
    assert all(v > 0 for v in cycles.values())
    assert all(m["cycles"][k]["n"] == m["points"] for k in cycles)
    # the float rows compute the design (float32 rounding), and dearer than the table
    assert all(e < 1e-4 for e in m["float_vs_reference_max_abs"].values())
    assert all(r > 1 for r in m["ratio_vs_lut"].values())
    assert all(s["flash"] > 0 for s in m["size"].values())


def test_firmware_pil_figures(results):
    fw = results["firmware"]
    assert fw["image"]["flash"] > fw["image"]["lut_flash"] > 0
    sc = fw["scenario"]
    assert sc["steps"] > 0 and sc["compute_cycles"]["min"] > 0
    if sc["control_step_cycles"] is not None:  # images that keep the step symbols out of line
        assert sc["control_step_cycles"]["n"] == sc["steps"]
        assert sc["control_step_cycles"]["min"] > sc["lut_eval_cycles"]["min"] > 0
    assert sc["pose_end_to_reply_first_byte_cycles"]["min"] > 0
    assert sc["sim_s_per_wall_s"] > 0
    link = fw["link"]
    assert link["telemetry_frame_bytes"] > link["pose_frame_bytes"] > 5
    assert link["ladder"] and link["ladder"][0]["telemetry"] > 0


def test_lut_accuracy_rows(results):
    rows = results["lut_accuracy"]["rows"]
    assert rows and all(r["flash_bytes"] > 0 and 0 <= r["random"]["max_error"] < 2
                        for r in rows)


def test_host_speed_figures(results):
    host = results["host"]
    assert host["float_reference"]["points_per_s"]["median"] > 0
    assert host["sil"]["sim_s_per_wall_s"]["median"] > 0
    assert host["sil_float"]["sim_s_per_wall_s"]["median"] > 0
    assert host["sweep"]["runs"] == 2 and host["sweep"]["runs_per_minute"] > 0
    for s in host["stream"]:
        assert "error" not in s, s.get("error")
        assert s["poses_sent"] > 0 and s["seq_consecutive"]


def test_identify_roundtrip_figures(results):
    d = results["identify"]
    assert d["logs"] == 1 and d["runs"] and d["runs"][0]["evaluations"] >= 1
    assert d["runs"][0]["wall_s"] >= 0 and d["runs"][0]["estimates"]


def test_results_markdown_renders(run_all, results):
    text = run_all.markdown(results, "python3 benchmarks/run_all.py --quick")
    for heading in ("## Headline", "## On the ATmega328P", "## Link capacity",
                    "## LUT accuracy", "## Host tooling", "## Identification round trip",
                    "## Machine"):
        assert heading in text


def test_fis_header_is_emitted_from_the_spec():
    import fis_header
    from mamr_codegen.spec import load_spec

    spec = load_spec(fis_header.DEFAULT_SPEC)
    text = fis_header.emit(spec)
    assert f"#define MAMR_FIS_N_RULES {len(spec.rules)}" in text
    assert f"0x{spec.hash:08X}" in text
    assert text.count("FIS_SIGMF") + text.count("FIS_GAUSSMF") >= len(spec.output.terms)


def test_compiler_note_names_the_compiler_of_each_avr_figure():
    # RESULTS.md says which compiler measured every AVR figure, also when the micro-benchmark
    # and the firmware figures come from runs on different toolchains.
    import run_all
    old = {"avr_gcc": "avr-gcc (GCC) 5.4.0", "arduino_core": "1.8.7", "date_utc": "d1",
           "commit": "a"}
    new = {"avr_gcc": "avr-gcc (GCC) 7.3.0", "arduino_core": "1.8.19", "date_utc": "d2",
           "commit": "b"}
    same = {"machine": old}
    assert "Every AVR figure here was measured on the offline build: avr-gcc (GCC) 5.4.0" in \
        run_all._compiler_note(same)
    mixed = {"machine": old, "partial": {"measured": ["firmware"], "machine": new}}
    note = run_all._compiler_note(mixed)
    assert "micro-benchmark (a bare avr-libc program) with avr-gcc (GCC) 5.4.0" in note
    assert "in the loop with avr-gcc (GCC) 7.3.0" in note and "core 1.8.19" in note
    assert "(avr_micro)" in run_all._compilers_short(mixed)
    # the micro-benchmark links no Arduino core: a record without one does not split the note
    assert run_all._compiler_note({"machine": {**old, "arduino_core": None},
                                   "partial": {"measured": ["firmware"], "machine": old}}) \
        .startswith("Every AVR figure here")
