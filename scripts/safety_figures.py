#!/usr/bin/env python3
"""Measure the figures of docs/safety.md and write them into its tables (no number by hand).

    python3 scripts/safety_figures.py                       # ~4 min: tests, faults, 120 s fuzz
    python3 scripts/safety_figures.py --fuzz-seconds 3600   # with the one-hour fuzz run
    python3 scripts/safety_figures.py --check               # exit 1 if docs/safety.md is stale

It runs the reliability tests (tests/reliability, with the bounded libFuzzer run lasting
--fuzz-seconds) for the pass/xfail column and the fuzz figures, then the fault measurements the
tests assert on (host/mamr_host/reliability/faults.py, host_faults.py) and the protocol state
machine for its frame counts. Results go to docs/safety-figures.json; the tables between the
BEGIN/END FIGURES markers of docs/safety.md are rendered from that file alone, so --check only
compares the two.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from mamr_codegen.docblocks import splice_generated

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "safety.md"
FIGURES = ROOT / "docs" / "safety-figures.json"
DOC_TEST = ROOT / "tests" / "reliability" / "test_safety_doc.py"  # checks this page: not a figure
BEGIN, END = "<!-- BEGIN FIGURES (scripts/safety_figures.py) -->", "<!-- END FIGURES -->"


def run_tests(fuzz_seconds: int, work: Path) -> dict:
    """Outcome of every reliability test, and the fuzz run's figures from its junit property."""
    xml = work / "junit.xml"
    env = {**os.environ, "MAMR_FUZZ_SECONDS": str(fuzz_seconds)}
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                    "tests/reliability", f"--junitxml={xml}", "-o", "junit_family=xunit1",
                    f"--ignore={DOC_TEST.relative_to(ROOT)}"],
                   cwd=ROOT, env=env, check=False, capture_output=True, text=True)
    outcomes, fuzz = {}, None
    for case in ET.parse(xml).getroot().iter("testcase"):
        name = case.get("name")
        kind = "passed"
        for child in case:
            if child.tag == "skipped":
                kind = "xfailed" if child.get("type") == "pytest.xfail" else "skipped"
            elif child.tag in ("failure", "error"):
                kind = "failed"
            elif child.tag == "properties":
                for prop in child:
                    if prop.get("name") == "fuzz":
                        fuzz = json.loads(prop.get("value"))
        outcomes[name] = kind
    return {"outcomes": outcomes, "fuzz": fuzz}


def _test_module(rel: str):
    """A test module of tests/ loaded by path: what a figure counts is what that test runs."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(Path(rel).stem, ROOT / "tests" / rel)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def state_machine_stats(examples: int) -> dict:
    from hypothesis import HealthCheck, settings
    from hypothesis.stateful import run_state_machine_as_test

    ProtocolMachine = _test_module("reliability/test_protocol_state_machine.py").ProtocolMachine
    ProtocolMachine.stats.clear()
    run_state_machine_as_test(ProtocolMachine, settings=settings(
        max_examples=examples, stateful_step_count=50, deadline=None, database=None,
        suppress_health_check=list(HealthCheck)))
    return {"examples": examples, **ProtocolMachine.stats}


def _clean(facts: dict) -> dict:
    """JSON-able facts: drop run objects, turn infinities into strings."""
    out = {}
    for k, v in facts.items():
        if k in ("result", "summary", "stderr"):
            continue
        if isinstance(v, float) and math.isinf(v):
            v = "inf"
        elif isinstance(v, float):
            v = round(v, 6)
        out[k] = v
    return out


def fault_figures(work: Path) -> dict:
    from mamr_host.reliability import faults as F
    from mamr_host.reliability import host_faults as H

    m = {
        "dropout_50ms": F.measure_dropout(0.05), "dropout_500ms": F.measure_dropout(0.5),
        "dropout_forever": F.measure_dropout(math.inf), "silence": F.measure_silence(),
        "latency_150ms": F.measure_latency_spike(0.15),
        "latency_400ms": F.measure_latency_spike(0.4),
        "duplicates": F.measure_duplicates(), "reordered": F.measure_reordered(),
        "bit_flips": F.measure_bit_flips(),
        "nan_x": F.measure_bad_values("x", math.nan, 7),
        "inf_theta": F.measure_bad_values("theta", math.inf, 7),
        "out_of_range_x": F.measure_bad_values("x", 150.0, 7),
        "nan_burst_500ms": F.measure_bad_value_burst(0.5),
        "stuck_brake1_on": F.measure_stuck_brake(1, True),
        "stuck_brake2_off": F.measure_stuck_brake(2, False),
        "dead_zone_ok": F.measure_dead_zone(2.0, 3000),
        "dead_zone_too_large": F.measure_dead_zone(3.5, 3000, speed_gain=0),
        "dead_zone_speed_loop": F.measure_dead_zone(3.5, 3000),
        "eeprom": {k: F.measure_eeprom(k) for k in F.CORRUPTION_KINDS},
        "eeprom_run": F.measure_eeprom_run(),
        "sigterm": H.measure_sigterm(work / "sigterm"),
        "bridge_crash": H.measure_bridge_crash(work / "bridge"),
    }
    try:
        m["pil_silent_500ms"] = _pil_silent()
    except Exception as exc:  # noqa: BLE001 - PIL is optional (simavr), the table says so
        m["pil_silent_500ms"] = {"unavailable": str(exc)[:200]}
    return {k: ({kk: _clean(vv) for kk, vv in v.items()} if k == "eeprom" else _clean(v))
            for k, v in m.items()}


def _pil_silent() -> dict:
    from mamr_host.reliability import faults as F
    import numpy as np
    from mamr_host.sil import closed_loop
    from mamr_host.reliability.harness import silent_between

    d = F.Delivered(silent_between(1.0, 1.5))
    result = closed_loop.run(F.SCENARIO, "pil", duration=2.0, pose_filter=d)
    rows = result.rows
    i = int(np.flatnonzero((rows["brake1"] == 1) & (rows["brake2"] == 1) & (rows["t"] >= 1.0))[0])
    return {"safe_after_s": round(float(rows["t"][i]) - d.last_valid_before(rows["t"][i]), 6)}


def collect(fuzz_seconds: int, sm_examples: int) -> dict:
    from mamr_host.reliability import faults as F

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for sub in ("sigterm", "bridge"):
            (work / sub).mkdir()
        tests = run_tests(fuzz_seconds, work)
        faults = fault_figures(work)
    return {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
                       f"{platform.python_version()}",
            "fuzz_seconds": fuzz_seconds, "timeout_ms": round(F.timeout_s() * 1000),
            "period_ms": round(F.PERIOD * 1000), "tests": tests["outcomes"],
            "fuzz": tests["fuzz"], "state_machine": state_machine_stats(sm_examples),
            "faults": faults}


# --- rendering (a pure function of the JSON) -------------------------------------------------

def _ms(s) -> str:
    return f"{float(s) * 1000:.0f} ms"


def _result(fig: dict, *tests: str) -> str:
    """Outcome of the tests named (prefix match, parametrised ids included)."""
    got = [v for name, v in fig["tests"].items() for t in tests
           if name == t or name.startswith(t + "[")]
    if not got:
        return "not run"
    if all(g == "passed" for g in got):
        return f"pass ({len(got)})" if len(got) > 1 else "pass"
    counts = {k: got.count(k) for k in ("passed", "xfailed", "failed", "skipped") if k in got}
    return ", ".join(f"{n} {k}" for k, n in counts.items())


def _doc_tests() -> set[str]:
    """Tests of this page itself (run before the figures exist): never counted as figures."""
    import re

    return set(re.findall(r"^def (test_\w+)", DOC_TEST.read_text(), re.MULTILINE))


def cli_matrix_figures() -> dict:
    """The bad-input matrix of tests/host/test_cli_matrix.py, counted: every value-taking option
    of both CLIs fed the bad values its check declares; how many exit 2 with one line."""
    import contextlib
    import io
    import tempfile

    from mamr_host import climatrix as M

    rows = M.options()
    tried = one_line = accepted = unchecked = 0
    commands = {(prog, path) for _w, prog, path, _a in rows}
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        for _what, prog, path, action in rows:
            if not M.is_checked(action):
                unchecked += 1
                continue
            sub = M.parser_at(prog, path)
            for value in M.bad_values(action, scratch):
                tried += 1
                err = io.StringIO()
                try:
                    with contextlib.redirect_stderr(err):
                        M.CLIS[prog].build_parser().parse_args(M.argv_with(path, sub, action,
                                                                           value))
                    accepted += 1
                except SystemExit as exc:
                    lines = err.getvalue().strip().splitlines()
                    one_line += int(exc.code == 2 and len(lines) == 1)
    return {"commands": len(commands), "options": len(rows), "unchecked": unchecked,
            "bad_values": tried, "exit2_one_line": one_line, "accepted": accepted}


def datagram_figures(n: int = 20000, seed: int = 16) -> dict:
    """Random and mutated UDP datagrams (JSON and binary) through the parsers and the guard."""
    import random
    import struct

    from mamr_host.sources.calibration import Calibration
    from mamr_host.sources import PoseGuard
    from mamr_host.sources.udp import DatagramError, encode_binary, encode_json, parse_binary, \
        parse_json

    rng = random.Random(seed)
    cal = Calibration()
    specials = [float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 0.0, 1e-308]
    good_j = encode_json(t=1.0, x=0.1, y=0.2, theta=3.0, frame=1, valid=True)
    good_b = encode_binary(1.0, 0.1, 0.2, 0.05, 1)
    refused = guarded = tracebacks = valid_from_bad = 0
    for i in range(n):
        bad = True
        if i % 4 == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(90)))
        elif i % 4 == 1:
            b = bytearray(good_j)
            for _ in range(rng.randrange(1, 4)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            data = bytes(b)
            bad = None  # a mutation may still be a good datagram
        elif i % 4 == 2:
            vals = [rng.choice(specials) for _ in range(4)]
            data = encode_json(t=vals[0], x=vals[1], y=vals[2], theta=vals[3])
            bad = not all(abs(v) < 1e300 for v in vals)
        else:
            b = bytearray(good_b)
            off = rng.choice([12, 20, 28, 36])
            b[off:off + 8] = struct.pack("<d", rng.choice(specials))
            data = bytes(b)
            bad = None
        try:
            pose = (parse_binary(data, cal) if data[:4] == b"MAMR" else parse_json(data, cal, 0.0)[0])
        except DatagramError:
            refused += 1
            continue
        except Exception:  # noqa: BLE001 - what the figure counts
            tracebacks += 1
            continue
        pose = PoseGuard().check(pose)
        if not pose.valid:
            guarded += 1
        elif bad:
            valid_from_bad += 1
    return {"datagrams": n, "refused_by_parser": refused, "refused_by_guard": guarded,
            "tracebacks": tracebacks, "valid_from_invalid": valid_from_bad}


def host_figures() -> dict:
    return {"cli": cli_matrix_figures(), "datagrams": datagram_figures()}


def _host_lines(h: dict) -> list[str]:
    c, d = h["cli"], h["datagrams"]
    return ["", "### Host inputs", "",
            "| input | tried | outcome | from |", "| --- | --- | --- | --- |",
            (f"| bad values for every option of every sub-command ({c['commands']} commands, "
             f"{c['options']} options) | {c['bad_values']} | exit 2 with one line: "
             f"{c['exit2_one_line']}; accepted: {c['accepted']}; options without a check: "
             f"{c['unchecked']} | tests/host/test_cli_matrix.py |"),
            (f"| UDP datagrams: random bytes, mutated JSON, NaN/inf/1e308 fields, binary with "
             f"special floats | {d['datagrams']} | refused by the parser {d['refused_by_parser']}, "
             f"by the guard {d['refused_by_guard']}; tracebacks {d['tracebacks']}; valid poses "
             f"from invalid data {d['valid_from_invalid']} | tests/host/test_parser_properties.py |"),
            ]


def render(fig: dict) -> str:
    fig = {**fig, "tests": {k: v for k, v in fig["tests"].items() if k not in _doc_tests()}}
    f, sm, fz = fig["faults"], fig["state_machine"], fig["fuzz"] or {}
    t = fz.get("totals", {})
    to = fig["timeout_ms"]
    lines = [(f"Measured on {fig['machine']}; pose timeout {to} ms, control period "
             f"{fig['period_ms']} ms."), "", "### Summary", "",
             "| figure | value | from |", "| --- | --- | --- |"]
    survived = [v for k, v in fig["tests"].items() if k.startswith("test_")]
    summary = [
        (("inputs fuzzed (libFuzzer, ASan + UBSan, "
         f"{fig['fuzz_seconds']} s)"), f"{fz.get('executions', 'n/a')}",
         "test_bounded_libfuzzer_run_finds_nothing"),
        ("frames fuzzed: good CRC / corrupt", (f"{t.get('frames_valid', 'n/a')} / "
         f"{t.get('frames_corrupt', 'n/a')}"), "fuzz harness totals"),
        ("control steps run / pose timeouts hit while fuzzing",
         f"{t.get('control_steps', 'n/a')} / {t.get('timeouts', 'n/a')}", "fuzz harness totals"),
        ("fuzzing findings (crashes, sanitizer reports, rule violations)",
         f"{len(fz.get('findings', [])) + len(fz.get('violations', []))}" if fz else "n/a",
         "test_bounded_libfuzzer_run_finds_nothing"),
        ("state machine: frames sent / corrupt frames rejected / refused (NAK)",
         (f"{sm.get('valid_frames', 0)} / {sm.get('corrupt_frames', 0)} / "
         f"{sm.get('refused_frames', 0)}"), f"{sm['examples']} random runs of 50 steps"),
        ("bit flips at 1e-3/bit: frames damaged / rejected by the firmware / acted on",
         (f"{f['bit_flips']['frames_hit']} / {f['bit_flips']['firmware_rejected']} / "
         f"{f['bit_flips']['acted_on_damaged']}"), "test_bit_flips_both_directions_..."),
        ("reliability tests passed / known bugs (strict xfail) / failed",
         (f"{survived.count('passed')} / {survived.count('xfailed')} / "
         f"{survived.count('failed')}"), "tests/reliability"),
        ("poses lost on the host (mocap bridge killed; SIGTERM)",
         f"{f['bridge_crash']['poses_lost']}; {f['sigterm']['lines_lost']}",
         "test_mocap_bridge_killed_...; test_sigterm_..."),
        ("log lines lost on the host (SIGTERM)", f"{f['sigterm']['lines_lost']}",
         "test_sigterm_stops_the_robot_and_loses_no_log_line"),
    ]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in summary]
    d5, d50, dinf, sil = f["dropout_500ms"], f["dropout_50ms"], f["dropout_forever"], f["silence"]
    l15, l40 = f["latency_150ms"], f["latency_400ms"]
    dup, reo, bf = f["duplicates"], f["reordered"], f["bit_flips"]
    dz_ok, dz_bad, dz_loop = (f["dead_zone_ok"], f["dead_zone_too_large"],
                              f["dead_zone_speed_loop"])
    pil = f.get("pil_silent_500ms", {})
    ee = f["eeprom"]
    rows = [
        ("mocap dropout 50 ms", "rides through, no SAFE",
         f"no SAFE; {d50['invalid_sent']} invalid poses sent, {d50['pose_rejects']} rejected",
         "test_dropout_50ms_rides_through_without_safe"),
        ("mocap dropout 500 ms", f"SAFE within {to} ms + one period, halted until START",
         (f"SAFE {_ms(d5['safe_after_s'])} after the last good pose; stayed SAFE, moved "
         f"{d5['moved_after_m'] * 1000:.1f} mm after"), ("test_dropout_500ms_goes_safe_within_timeout_and_stays_halted_until_start; "
         "test_after_safe_only_start_rearms")),
        ("mocap dropout forever", "SAFE within the timeout; no step runs",
         f"SAFE after {_ms(dinf['safe_after_s'])}", "test_dropout_forever_goes_safe_and_runs_no_step"),
        ("no frames at all (network down, cable pulled)", "SAFE within the timeout",
         f"SAFE after {_ms(sil['safe_after_s'])}", "test_pose_stream_silent_forever_goes_safe"),
        ("same, on the AVR image (PIL)", "SAFE within the timeout",
         f"both brake pins on after {_ms(pil['safe_after_s'])}" if "safe_after_s" in pil
         else "PIL unavailable", "test_pil_silent_500ms_goes_safe_within_timeout"),
        ("latency spike 150 ms", "rides through; the late burst is used",
         f"no SAFE; {l15['steps']} of {l15['poses']} poses ran a step",
         "test_latency_spike_shorter_than_timeout_rides_through"),
        ("latency spike 400 ms", "SAFE within the timeout; the late burst does not re-arm",
         f"SAFE after {_ms(l40['safe_after_s'])}, stayed SAFE",
         "test_latency_spike_longer_than_timeout_goes_safe"),
        ("every pose duplicated", "copies rejected (timestamp), behaviour unchanged",
         (f"{dup['pose_rejects']} copies rejected; run identical to the clean one: "
         f"{'yes' if dup['identical_to_clean_run'] else 'NO'}"),
         "test_duplicated_poses_are_rejected_and_change_nothing"),
        ("poses reordered in pairs", "the older of each pair rejected, robot keeps driving",
         f"{reo['pose_rejects']} rejected, {reo['steps']} steps, no SAFE",
         "test_reordered_poses_older_one_rejected_robot_keeps_driving"),
        ("bit flips 1e-3/bit, both directions", "damaged frames counted, never acted on",
         (f"{bf['frames_hit']} of {bf['poses_sent']} POSE frames hit; firmware counted "
         f"{bf['firmware_rejected']} (host decoder: {bf['oracle_rejected']}); acted on "
         f"{bf['acted_on_damaged']}; host dropped {bf['host_rejected']} damaged TELEMETRY, "
         f"misread {bf['host_accepted_damaged']}"),
         "test_bit_flips_both_directions_never_acted_on_and_counted_exactly"),
        ("NaN / inf / out-of-range pose values", "sent as invalid, never acted on",
         (f"{f['nan_x']['sent_invalid'] + f['inf_theta']['sent_invalid'] + f['out_of_range_x']['sent_invalid']}"
         f" bad poses sent invalid, {f['nan_x']['acted_on'] + f['inf_theta']['acted_on'] + f['out_of_range_x']['acted_on']}"
         " acted on"), "test_nan_inf_out_of_range_poses_sent_invalid_never_acted_on"),
        ("500 ms of NaN poses", "a dropout: SAFE within the timeout",
         f"SAFE after {_ms(f['nan_burst_500ms']['safe_after_s'])}",
         "test_a_burst_of_nan_poses_is_a_dropout"),
        ("stuck brake (on or off)", ("not detected (no feedback); never a false PARKED; STOP "
         "halts"), (f"false PARKED rows: {f['stuck_brake1_on']['false_park_rows']}, "
         f"{f['stuck_brake2_off']['false_park_rows']}; STOP halted in "
         f"{f['stuck_brake1_on']['stop_distance_m'] * 1000:.0f} / "
         f"{f['stuck_brake2_off']['stop_distance_m'] * 1000:.0f} mm"),
         "test_stuck_brake_is_not_detected_but_never_parks_falsely_and_stop_halts"),
        ("motor dead zone below drive_min_mN", "parks",
         f"{dz_ok['final_mode']}, e_x {dz_ok['e_x_final_m'] * 100:.1f} cm",
         "test_motor_within_configured_dead_zone_parks"),
        ("motor dead zone above drive_min_mN (default speed loop)", "the loop adds force "
         "until the robot moves; parks",
         f"{dz_loop['final_mode']}, e_x {dz_loop['e_x_final_m'] * 100:.1f} cm",
         "test_motor_dead_zone_larger_than_configured_is_pushed_through_by_the_speed_loop"),
        ("motor dead zone above drive_min_mN, speed loop off (speed_gain_mN_per_mm 0)",
         "stalls in APPROACH_X, then HALTED (NO_PROGRESS) after stall_ms; no false PARKED",
         f"{dz_bad['final_mode']}, stalled at e_x {dz_bad['e_x_final_m'] * 100:.1f} cm",
         "test_motor_dead_zone_larger_than_configured_stalls_in_approach"),
        ("EEPROM corrupted between runs", "defaults loaded, INFO eeprom_status says why",
         ", ".join(f"{k} -> {v['status']}" for k, v in sorted(ee.items())),  # JSON order
         "test_corrupt_eeprom_boots_defaults_and_info_says_why"),
        ("SIGTERM during a stream", "STOP acknowledged, log complete",
         (f"{f['sigterm']['lines_logged']} lines for {f['sigterm']['poses_sent']} poses sent; "
         f"board {f['sigterm']['board_mode_after']}"),
         "test_sigterm_stops_the_robot_and_loses_no_log_line"),
        ("mocap bridge killed mid-run", "invalid poses sent (robot goes SAFE), log complete",
         (f"{f['bridge_crash']['valid_logged']} of {f['bridge_crash']['bridge_frames']} frames "
         f"logged, then {f['bridge_crash']['invalid_after_crash']} stale invalid poses; board "
         f"{f['bridge_crash']['board_mode_after']}"),
         "test_mocap_bridge_killed_mid_run_robot_told_and_log_complete"),
    ]
    lines += ["", "### Faults", "", "| fault | promise | measured | test | result |",
              "| --- | --- | --- | --- | --- |"]
    for fault, promise, measured, test in rows:
        name = test.split(";")[0].strip().rstrip(".")
        lines.append(f"| {fault} | {promise} | {measured} | `{name}` | "
                     f"{_result(fig, *[x.strip() for x in test.split(';')])} |")
    if fig.get("host"):
        lines += _host_lines(fig["host"])
    xfails = sorted(k for k, v in fig["tests"].items() if v == "xfailed")
    lines += ["", "Known bugs (strict xfail, see below): " +
              (", ".join(f"`{x}`" for x in xfails) if xfails else "none") + "."]
    return "\n".join(lines) + "\n"


def splice(doc: str, table: str) -> str:
    """docs/safety.md with ``table`` between its FIGURES markers."""
    return splice_generated(doc, BEGIN, END, table, "docs/safety.md")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fuzz-seconds", type=int, default=120)
    ap.add_argument("--state-machine-examples", type=int, default=300)
    ap.add_argument("--check", action="store_true",
                    help="only check that docs/safety.md matches docs/safety-figures.json")
    ap.add_argument("--render-only", action="store_true",
                    help="re-render the tables from docs/safety-figures.json, measure nothing")
    ap.add_argument("--host-only", action="store_true",
                    help="measure only the host-input figures (seconds), keep the rest")
    args = ap.parse_args(argv)
    if args.host_only:
        fig = json.loads(FIGURES.read_text())
        fig["host"] = host_figures()
        FIGURES.write_text(json.dumps(fig, indent=1, sort_keys=True) + "\n")
        DOC.write_text(splice(DOC.read_text(), render(fig)))
        print(f"wrote the host figures to {FIGURES.relative_to(ROOT)} and {DOC.relative_to(ROOT)}")
        return 0
    if args.render_only:
        DOC.write_text(splice(DOC.read_text(), render(json.loads(FIGURES.read_text()))))
        return 0
    if args.check:
        fig = json.loads(FIGURES.read_text())
        ok = splice(DOC.read_text(), render(fig)) == DOC.read_text()
        print("docs/safety.md is " + ("current" if ok else "stale: run scripts/safety_figures.py"))
        return 0 if ok else 1
    fig = collect(args.fuzz_seconds, args.state_machine_examples)
    fig["host"] = host_figures()
    FIGURES.write_text(json.dumps(fig, indent=1, sort_keys=True) + "\n")
    DOC.write_text(splice(DOC.read_text(), render(fig)))
    print(f"wrote {FIGURES.relative_to(ROOT)} and the tables of {DOC.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
