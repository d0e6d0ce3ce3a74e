"""Coverage-guided fuzzing of the firmware core's byte input (libFuzzer + ASan + UBSan).

The harness (firmware/fuzz/fuzz_core.c) checks the safety rules itself and aborts on a
violation; these tests make sure (1) the committed seed corpus is current and reaches every mode
and NAK reason, (2) the harness really catches broken cores (mutants), and (3) a bounded
libFuzzer run over the real core finds nothing. ``MAMR_FUZZ_SECONDS`` sets the bounded run's
length (default 30 s; docs/safety.md gives the long run).
"""

from __future__ import annotations

import json
import os
import subprocess

import pytest
from mamr_host import fuzzing
from mamr_host.errors import UserError
from mamr_host.firmware_build import ROOT, build_fuzzer
from mamr_host.reliability.harness import EEPROM, MODE, NAK, mutant_project, replay_harness_input

CORPUS = ROOT / fuzzing.CORPUS_REL
FUZZ_SECONDS = int(os.environ.get("MAMR_FUZZ_SECONDS", "30"))


def test_committed_corpus_is_what_the_generator_makes():
    want = fuzzing.seed_corpus()
    have = {p.name: p.read_bytes() for p in CORPUS.iterdir()}
    assert sorted(have) == sorted(want), "run: python -m mamr_host.fuzzing corpus"
    stale = [name for name in want if have[name] != want[name]]
    assert not stale, f"stale seeds {stale}; run: python -m mamr_host.fuzzing corpus"
    assert 24 <= len(want) <= 60 and all(len(b) <= fuzzing.MAX_LEN for b in want.values())


def test_seed_corpus_reaches_every_mode_nak_reason_and_eeprom_status():
    modes, naks, statuses, steps = set(), set(), set(), 0
    for data in fuzzing.seed_corpus().values():
        seen = replay_harness_input(data)
        modes |= seen["modes"]
        naks |= seen["naks"]
        steps += seen["steps"]
        if seen["eeprom"] is not None:
            statuses.add(seen["eeprom"])
    assert modes == set(MODE.values())
    # FAULT and EEPROM come only from the board's HAL (mamr_core_faults, mamr_core_eeprom_saved),
    # which the fuzzer has not: test_faults.py reaches them on the AVR image in PIL
    assert naks == set(NAK.values()) - {NAK["FAULT"], NAK["EEPROM"]}
    assert {EEPROM[s] for s in ("OK", "BLANK", "BAD_MAGIC", "BAD_LAYOUT", "BAD_RANGE")} <= statuses
    assert steps > 100


@pytest.fixture(scope="module")
def gcc_harness(tmp_path_factory):
    try:
        return build_fuzzer(tmp_path_factory.mktemp("fuzz_gcc"))
    except UserError as exc:
        pytest.skip(f"gcc sanitizers unavailable: {exc}")


def test_corpus_and_generated_inputs_pass_the_model_under_gcc_sanitizers(gcc_harness):
    files = sorted(str(p) for p in CORPUS.iterdir())
    replay = subprocess.run([str(gcc_harness), *files], capture_output=True, text=True, check=False,
                            timeout=120)
    assert replay.returncode == 0, replay.stderr[-3000:]
    generated = subprocess.run([str(gcc_harness), "20000"], capture_output=True, text=True, check=False,
                               timeout=120)
    assert generated.returncode == 0, generated.stderr[-3000:]
    totals = fuzzing.parse_output(generated.stderr)["totals"]
    # The generator must reach the control path, the timeout rule and the one-frame model.
    assert totals["control_steps"] > 10_000 and totals["timeouts"] > 100
    assert totals["frames_model_checked"] > 100_000


# Each mutant breaks one safety rule in a copy of the core; the harness must abort on the seed
# corpus, naming the rule. (old, new) are exact source substitutions.
MUTANTS = {
    "timeout_never_goes_safe": (
        "mamr_ctrl.c", "        c->mode = MAMR_MODE_SAFE;\n        outputs_halt(c);",
        "        (void)outputs_halt;"),
    "crc_not_checked": (
        "mamr_frame.c",
        "return (uint16_t)(rx->crc ^ MAMR_CRC16_XOROUT) == want ? MAMR_FRAME_OK : MAMR_FRAME_ERR_CRC;",
        "(void)want; return MAMR_FRAME_OK;"),
    "start_keeps_old_brakes": (
        "mamr_ctrl.c", "    c->drive_mN = 0;\n    c->brake1 = 0;\n    c->brake2 = 0;\n}",
        "    c->drive_mN = 0;\n}"),
    "timestamps_not_monotonic": (
        "mamr_ctrl.c", "if (valid != 1 || (c->have_pose && (int32_t)(t_us - c->last_t_us) <= 0)) {",
        "if (valid != 1) {"),
    "pivot_trim_without_a_brake": (
        "mamr_ctrl.c", "!c->anchor_valid || !(c->brake1 || c->brake2)) {", "!c->anchor_valid) {"),
    "stop_ignored": (
        "mamr_core.c", "        mamr_ctrl_stop(self->ctrl);\n", ""),
}


@pytest.mark.parametrize("name", sorted(MUTANTS))
def test_harness_catches_a_core_that_breaks_a_rule(name, tmp_path, gcc_harness):
    project = mutant_project(tmp_path, *MUTANTS[name])
    exe = tmp_path / "fuzz_core_mutant"
    # No sanitizers and -O0: the mutants break rules, not memory, and this keeps each build ~1 s.
    subprocess.run(["gcc", "-std=c99", "-O0", "-w", f"-I{project / 'firmware/include'}",
                    f"-I{project / 'firmware/lib/mamr_core'}", "-o", str(exe),
                    str(project / "firmware/fuzz/fuzz_core.c"),
                    *map(str, sorted((project / "firmware/lib/mamr_core").glob("*.c")))],
                   check=True)
    proc = subprocess.run([str(exe), *sorted(str(p) for p in CORPUS.iterdir())],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode != 0, f"the harness let mutant {name} through"
    assert "fuzz_core: violation:" in proc.stderr


@pytest.fixture(scope="module")
def libfuzzer_exe(tmp_path_factory):
    if fuzzing.find_clang() is None:
        pytest.skip("clang not installed (apt-get install clang libclang-rt-14-dev): "
                    "the libFuzzer run needs it")
    try:
        return fuzzing.build_libfuzzer(ROOT / "build" / "host" / "fuzz")
    except UserError as exc:
        pytest.skip(f"clang cannot build a libFuzzer target here: {exc}")


def test_bounded_libfuzzer_run_finds_nothing(libfuzzer_exe, tmp_path, record_property):
    result = fuzzing.run_fuzzer(libfuzzer_exe, FUZZ_SECONDS, tmp_path)
    record_property("fuzz", json.dumps(result.as_dict()))
    print(f"\nlibFuzzer {FUZZ_SECONDS} s: {result.executions} executions "
          f"({result.exec_per_sec}/s), cov {result.coverage}, {result.new_units} new units, "
          f"harness totals {result.totals}")
    assert result.clean, (result.findings, result.violations, result.log_tail)
    assert result.executions > 1000
    t = result.totals
    assert t["inputs"] > 0 and t["control_steps"] > 0 and t["timeouts"] > 0
    assert t["frames_valid"] > 0 and t["frames_corrupt"] > 0
    # The corpus in the repository is a seed only: the run must not have written into it.
    assert sorted(p.name for p in CORPUS.iterdir()) == sorted(fuzzing.seed_corpus())


def test_a_planted_crash_is_reported_as_a_finding(libfuzzer_exe, tmp_path):
    """The driver must notice findings: a corpus entry that violates the rules (through a
    mutant core) shows up in ``findings``/``violations`` and makes the run unclean."""
    project = mutant_project(tmp_path, *MUTANTS["timeout_never_goes_safe"])
    exe = fuzzing.build_libfuzzer(tmp_path / "build", project_dir=project)
    result = fuzzing.run_fuzzer(exe, 5, tmp_path / "work")
    assert not result.clean
    assert any(name.startswith("crash-") for name in result.findings)
    assert any("no SAFE" in v for v in result.violations)
