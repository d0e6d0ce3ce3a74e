"""Run every benchmark and write benchmarks/RESULTS.md (and the raw figures as JSON).

    python3 benchmarks/run_all.py            # full run, 4-8 minutes on 2 shared cores
    python3 benchmarks/run_all.py --quick --out /tmp/r.md   # tiny configuration (smoke test)

Every figure in RESULTS.md is written by this script from what it measured in this run;
nothing is typed by hand. The modules it calls can also be run alone (see each section).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import avr_micro
import batch_speed
import firmware_pil
import host_speed
import identify_roundtrip
import lut_accuracy

ROOT = Path(__file__).resolve().parents[1]
F_CPU = 16_000_000

FULL = {
    "micro_points": 200, "twin": True,                       # avr_micro
    "scenario_duration": None, "capacity_poses": 200,        # firmware_pil
    "ladder": firmware_pil.RATE_LADDER, "fast_ladders": firmware_pil.FAST_LADDERS,
    "acc_sizes": lut_accuracy.SIZES, "acc_widths": lut_accuracy.WIDTHS,  # lut_accuracy
    "acc_random": 100_000, "acc_grid": 41, "acc_fit": None,
    "repeats": 3, "float_points": 200_000, "sil_duration": None,        # host_speed
    "sweep_points": (3, 2), "sweep_duration": 40.0, "stream_s": 10.0, "rates": (100, 500, 1000),
    "batch_starts": 1000, "batch_duration": 90.0, "batch_single": 3,     # batch_speed
    "ident_park": 30.0, "ident_seconds": 30.0, "ident_seeds": (0, 1),   # identify_roundtrip
    "ident_workers": (1, 0), "ident_kinds": None, "ident_evals": 30,
}
# Tiny and fast for the smoke test: no Python twin of the table, the "nodes" fit, one width,
# seconds of simulated time (seconds of wall time, not minutes).
QUICK = {
    "micro_points": 8, "twin": False,
    "scenario_duration": 1.0, "capacity_poses": 20, "ladder": (100, 1000),
    "fast_ladders": {"uno_1m": (1000,)},
    "acc_sizes": ((5, 5, 5),), "acc_widths": (16,), "acc_random": 2000, "acc_grid": 9,
    "acc_fit": "nodes",
    "repeats": 1, "float_points": 2000, "sil_duration": 1.0,
    "sweep_points": (2, 1), "sweep_duration": 1.0, "stream_s": 1.0, "rates": (100,),
    "batch_starts": 6, "batch_duration": 1.0, "batch_single": 2,
    "ident_park": 0.0, "ident_seconds": 0.0, "ident_seeds": (0,), "ident_workers": (0,),
    "ident_kinds": ("drive_step",), "ident_evals": 2,
}


def _first_line(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        return (out.stdout or out.stderr).strip().splitlines()[0]
    except (OSError, IndexError):
        return "not found"


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    simavr = _first_line(["dpkg-query", "-W", "-f", "${Version}", "simavr"])
    arduino = _first_line(["dpkg-query", "-W", "-f", "${Version}", "arduino-core-avr"])
    return {"cpu": cpu, "cores": os.cpu_count(), "os": platform.platform(),
            "python": platform.python_version(), "gcc": _first_line(["gcc", "--version"]),
            "avr_gcc": _first_line(["avr-gcc", "--version"]), "simavr": simavr,
            "arduino_core": arduino,
            "commit": os.environ.get("MAMR_BENCH_EXPORT") or _first_line(
                ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"]),
            "tree": ("clean export of the commit (git archive)"
                     if os.environ.get("MAMR_BENCH_EXPORT") else "working tree as it was"),
            "date_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "load_average_1_5_15": [round(v, 2) for v in os.getloadavg()]}


STEPS = ("avr_micro", "firmware", "lut_accuracy", "host", "batch", "identify")


def run(cfg: dict, log=print, avr_dir: Path | None = None, only: tuple[str, ...] = STEPS,
        previous: dict | None = None) -> dict:
    """Every benchmark with configuration ``cfg`` (FULL or QUICK); ``avr_dir`` moves the
    micro-benchmark's build (the smoke test uses a temporary one). With ``only``, just those
    steps are measured and the others' figures are taken from ``previous`` (an earlier run's
    JSON), which is recorded in the results."""
    results = {"machine": machine(), "config": {k: v for k, v in cfg.items()}}
    if set(only) != set(STEPS):
        results = {**previous, "config": {**previous.get("config", {}), **cfg}}
        results["partial"] = {"measured": list(only), "machine": machine()}
        # Which run measured each step: earlier partial runs stay credited for theirs.
        by = dict(measured_by(previous))
        by.update({step: results["partial"]["machine"] for step in only})
        results["measured_by"] = by
    steps = [
        ("avr_micro", lambda: avr_micro.measure(cfg["micro_points"],
                                                out_dir=avr_dir or avr_micro.DEFAULT_OUT,
                                                twin=cfg["twin"])),
        ("firmware", lambda: firmware_pil.measure(duration=cfg["scenario_duration"],
                                                  capacity_poses=cfg["capacity_poses"],
                                                  ladder=cfg["ladder"],
                                                  fast_ladders=cfg["fast_ladders"])),
        ("lut_accuracy", lambda: lut_accuracy.measure(cfg["acc_sizes"], cfg["acc_widths"],
                                                      cfg["acc_random"], cfg["acc_grid"],
                                                      fit=cfg["acc_fit"])),
        ("host", lambda: host_speed.measure(cfg["repeats"], cfg["stream_s"], rates=cfg["rates"],
                                            float_points=cfg["float_points"],
                                            sil_duration=cfg["sil_duration"],
                                            sweep_points=cfg["sweep_points"],
                                            sweep_duration=cfg["sweep_duration"])),
        ("batch", lambda: batch_speed.measure(cfg["batch_starts"], cfg["batch_duration"],
                                              cfg["batch_single"])),
        ("identify", lambda: identify_roundtrip.measure(
            cfg["ident_park"], cfg["ident_seconds"], cfg["ident_seeds"], cfg["ident_workers"],
            cfg["ident_evals"], cfg["ident_kinds"])),
    ]
    for name, fn in steps:
        if name not in only:
            continue
        t0 = time.perf_counter()
        log(f"[benchmarks] {name} ...")
        results[name] = fn()
        log(f"[benchmarks] {name} done in {time.perf_counter() - t0:.0f} s")
    return results


# --- Markdown ---------------------------------------------------------------------------------

def _minutes(r: dict) -> str:
    t = r.get("total_wall_s")
    return "?" if t is None else f"{t / 60:.1f} minutes"


def _c(n: float) -> str:
    return f"{n:,.0f}"


def _us(cycles: float) -> str:
    return f"{cycles / F_CPU * 1e6:,.1f}"


NAMES = {"lut": "`mamr_lut_eval` (mamr's table, trilinear)",
         "fis": "`mamr_fis_eval` (float Mamdani, output sets evaluated per sample, as evalfis)",
         "fis_tabled": "`mamr_fis_eval_tabled` (float, output-set samples precomputed in flash)",
         "fis_per_term": "`mamr_fis_eval_per_term` (float, samples precomputed, rules combined "
                         "per output term)"}


def headline(r: dict) -> list[tuple[str, str]]:
    """(figure, value) rows quoted at the top of RESULTS.md and in the README."""
    m, fw, host = r["avr_micro"], r["firmware"], r["host"]
    sc, img = fw["scenario"], fw["image"]
    step = sc.get("control_step_cycles")
    cyc = m["cycles"]
    rows = [
        ("LUT lookup `mamr_lut_eval`, ATmega328P", (f"{_c(cyc['lut']['mean'])} cycles mean "
         f"(max {_c(cyc['lut']['max'])}) = {_us(cyc['lut']['mean'])} us at 16 MHz")),
        ("float Mamdani + 101-point centroid, evalfis-style", (f"{_c(cyc['fis']['mean'])} cycles "
         f"mean = {_us(cyc['fis']['mean'])} us: **{m['ratio_vs_lut']['fis']:g}x the LUT**")),
        ("same, fastest float form (precomputed samples, rules per term)",
         (f"{_c(cyc['fis_per_term']['mean'])} cycles mean = {_us(cyc['fis_per_term']['mean'])} "
         f"us: **{m['ratio_vs_lut']['fis_per_term']:g}x the LUT**")),
        ((f"control step on the UNO image ({sc['scenario']} in the loop): the rx call of the "
         "POSE frame's last byte (CRC check, the step taken or run, speed loop's command, TELEMETRY "
         "snapshot) + its TELEMETRY encoded; the default build decides the brakes in earlier "
         "rx calls (work ahead)"),
         (f"{_c(step['mean'])} cycles mean, max {_c(step['max'])} = {_us(step['max'])} us "
          f"({100 * step['max'] / (F_CPU * 0.010):.1f} % of a 10 ms mocap period)")
         if step else "not measurable in this image (no mamr_fw_rx symbol)"),
    ]
    cpu = sc.get("pose_cpu_cycles")
    if cpu:
        rows.append(("CPU a pose on the UNO image: every rx call of its frame + its TELEMETRY "
                     "encoded (the work ahead included) + the work the step left for after "
                     "the reply",
                     f"{_c(cpu['mean'])} cycles mean, max {_c(cpu['max'])} = "
                     f"{_us(cpu['mean'])} us mean"))
    lat = sc.get("pose_end_to_brake_pin_cycles")
    if lat:
        rows.append(("pose frame end byte -> brake pin",
                     (f"{_c(lat['mean'])} cycles mean = {_us(lat['mean'])} us "
                     f"(max {_us(lat['max'])} us, n={lat['n']})")))
    rows += [
        ("firmware image `[env:uno]`", (f"flash {img['flash']:,} B of 32,768 "
         f"(LUT {img['lut_flash']:,} B = {100 * img['lut_flash'] / img['flash']:.0f} %), "
         f"static RAM {img['ram']:,} B of 2,048")),
        ("SIL speed, full parking scenario", (f"{host['sil']['sim_s_per_wall_s']['median']:g} "
         "simulated s per wall s (sil engine)")),
        ("PIL speed, same scenario", f"{sc['sim_s_per_wall_s']:g} simulated s per wall s"),
    ]
    ident = r.get("identify")
    if ident and ident["runs"]:
        fast = min(ident["runs"], key=lambda x: x["wall_s"])
        rows.append((f"identify, {ident['logs']} logs ({ident['log_seconds']:g} s), 12 parameters",
                     (f"{fast['wall_s']:g} s wall, {fast['cpu_s']:g} CPU s on "
                      f"{fast['workers'] or ident['cpus']} thread(s) (load average "
                      f"{ident['load_average_1_5_15_at_start'][0]:g})")))
    b = r.get("batch")
    if b:
        rows.append((f"batch engine, {b['starts']:,} starts x {b['simulated_s_per_run']:g} s "
                     "(sweep to 7,0,0, sil)",
                     (f"{b['batch']['jobs_2']['wall_s']:g} s wall on 2 processes "
                      f"({b['batch']['jobs_1']['wall_s']:g} s on 1, "
                      f"{b['batch']['jobs_1'].get('cpu_s', '?')} CPU s); one run at a time: "
                      f"~{b['single_run']['projected_wall_s_2_jobs']:,.0f} s on 2 (load average "
                      f"{b['load_average_1_5_15_at_start'][0]:g})")))
    rows += [
        (f"highest pose rate without loss at {fw['link']['baud']:,} baud",
         (f"{fw['link']['measured_max_rate_hz']} Hz with every TELEMETRY back "
         f"({fw['link']['theoretical_max_rate_hz']:g} Hz from the frame sizes); poses alone: "
         f"{fw['link']['measured_max_pose_rate_hz']} Hz")),
    ]
    for env, lk in (fw.get("link_fast") or {}).items():
        rows.append((f"highest pose rate with every reply at {lk['baud']:,} baud (`{env}`)",
                     (f"{lk['measured_max_rate_hz']} Hz ({lk['theoretical_max_rate_hz']:g} Hz "
                      "from the frame sizes)")))
    sc = fw["scenario"]
    if sc.get("stack_high_water_bytes") is not None:
        rows.append(("stack high-water mark (PIL, painted RAM)",
                     (f"{sc['stack_high_water_bytes']:,} B; static RAM + stack "
                      f"{fw['image']['ram'] + sc['stack_high_water_bytes']:,} B of 2,048")))
    return rows


def markdown(r: dict, command: str) -> str:
    m, fw, acc, host, mach = (r["avr_micro"], r["firmware"], r["lut_accuracy"], r["host"],
                              r["machine"])
    sc, img, link = fw["scenario"], fw["image"], fw["link"]
    out = ["# Benchmarks", "",
           (f"Generated by `{command}` on {mach['date_utc']} at commit {mach['commit']} "
           f"in {_minutes(r)}; do not edit by hand. AVR figures are simulated ATmega328P cycles (simavr): deterministic, "
           "exact for this build. Host figures are wall-clock on a shared machine: median of "
           "repeated runs with their min..max spread."), "", _compiler_note(r), ""]
    since = _remeasured(r)
    if since:
        out += [("Re-measured since (`python3 benchmarks/run_all.py --only STEP,...`): "
                 + "; ".join(since) + ". The other figures are from the run above."), ""]
    out += ["## Headline", "", "| figure | value |", "| --- | --- |"]
    out += [f"| {a} | {b} |" for a, b in headline(r)]

    out += ["", "## On the ATmega328P: one controller evaluation, table against float", "",
            f"Reproduce: `python3 benchmarks/avr_micro.py --points {m['points']}`", "",
            ("Method: `firmware/baseline/bench_main.c`, a bare avr-libc program built with the "
            "firmware's flags (avr-gcc -Os, LTO), calls each implementation through a volatile "
            f"function pointer on the same {m['points']} inputs (the 8 corners of the universe "
            "box, then seeded uniform random points) and sends each answer over the UART; the "
            "PIL board (`mamr_host.pil.PilBoard.profile`) counts the cycles of every call, CALL "
            "to RET, no interrupts enabled. The float baseline (`firmware/baseline/"
            "mamr_fis_float.c`) is generic Mamdani inference over the spec's "
            f"{m['rules']} rules (the 3x9 table less its empty cell), its data emitted from "
            "`codegen/mamr_codegen/specs/paper.toml` by `benchmarks/fis_header.py`, centroid "
            f"over {m['samples']} samples as MATLAB does. Flash/RAM: each implementation built "
            "alone, minus the same program with none (for the table: the lookup code, its axes "
            "and its entries)."), "",
            ("| implementation | cycles mean | min | max | us @16 MHz | x LUT | flash B | RAM B |"
            " max abs error vs float64 design |"), ("| --- | ---: | ---: | ---: | ---: | ---: |"
            " ---: | ---: | ---: |")]
    for k, label in NAMES.items():
        if k == "lut" and "lut_points" in m:
            grid = "x".join(map(str, m["lut_points"]))
            label = f"`mamr_lut_eval` (mamr's table, {grid}, int{m['lut_entry_bits']}, trilinear)"
        c, s = m["cycles"][k], m.get("size", {}).get(k, {"flash": "-", "ram": "-"})
        ratio = "1" if k == "lut" else f"{m['ratio_vs_lut'][k]:g}"
        err = (m.get("lut_vs_reference_max_abs") if k == "lut"
               else m["float_vs_reference_max_abs"][k])
        err_s = "-" if err is None else f"{err:.2g}"
        out.append(f"| {label} | {_c(c['mean'])} | {_c(c['min'])} | {_c(c['max'])} | "
                   f"{_us(c['mean'])} | {ratio} | {s['flash']} | {s['ram']} | {err_s} |")
    twin = {True: "yes", False: "**no**", None: "not checked in this run"}[
        m.get("lut_bit_identical_to_python_twin")]
    out += ["", (f"The AVR table's answers bit-identical to its Python twin "
            f"(`mamr_codegen.lut`): {twin}. The float rows agree with the float64 reference "
            "(`mamr_codegen.inference.FloatInference`) to float32 rounding, so all four compute "
            "the same controller; the table's error is its interpolation error. The issue's "
            "figures for scale (other projects, not measured here): eFLL float inference "
            "~61,000 cycles, qFIS ~2,950,000, a bare 17x17x17 int8 trilinear lookup ~300."), ""]

    out += ["## The firmware image in the loop (PIL)", "",
            f"Reproduce: `python3 benchmarks/firmware_pil.py --scenario {sc['scenario']}`", "",
            ("Method: the offline build of `[env:uno]` (`mamr-host firmware build`), then the "
            f"`{sc['scenario']}` scenario closed loop with `--engine pil` "
            f"({sc['simulated_s']:g} s simulated, {sc['steps']} control steps, converged: "
            f"{sc['converged']}, parked at {sc['t_park']} s). Control step, exact: the PIL profiler "
            "times the calls the firmware keeps out of line for this (firmware/src/main.cpp), "
            "analysed as `benchmarks/control_step_cycles.py` does: the `mamr_fw_rx` call that "
            "ran the step (the UART hands the core the frame's last byte: COBS, CRC, "
            "validation, rate, the lookup, Algorithm 1, TELEMETRY snapshot) plus the next "
            "`mamr_fw_tx` call (TELEMETRY packed, CRC, COBS; the HAL then copies it from the "
            "core's frame buffer into the UART ring, outside the call); interrupts "
            "landing inside them are counted, as the firmware pays for them (but for "
            "`mamr_lut_eval`, timed by its own cycles: the handlers that cut into it apart). "
            "The default build works ahead (`MAMR_CORE_WORK_AHEAD`, docs/hardware.md): a copy "
            "of the controller is made and the step's head (the stream-timeout test, the time "
            "checks, the heading tracker) runs on it in the rx call of the byte that completes "
            "the POSE's valid flag (protocol 5 sends capture time, yaw and valid before x and "
            "y: at least 11 bytes before its end), and the rest of the step up to the brakes, "
            "on that copy, in the rx call of the body's last byte (three byte-times before the "
            "end); the frame's end takes it, before the dispatch, if nothing it read changed. "
            "Both are "
            "counted in the other rx calls, not in the step; and the speed loop's integration "
            "of the pose's interval runs after the reply, in the loop's spare time "
            "(`mamr_ctrl_speed_update`, the row \"later\"): the CPU a pose costs is the step "
            "plus its other rx calls plus that (the row \"CPU a pose\"). The reply is "
            "mostly TELEMETRY_COMPACT (26 B body), the full TELEMETRY (45 B) when its tail "
            "changed and every 10th step (docs/protocol.md), so the tx figure mixes both. "
            "Cross-check: each "
            "TELEMETRY's `compute_us` (the HAL's `micros()` around the step's rx call, 4 us "
            "ticks). Latencies from the board's cycle-stamped history: the "
            "POSE frame's 0x00 end byte reaching the MCU to the brake pin's change (only the "
            "steps whose brake bits changed) and to the first byte of its TELEMETRY leaving."), "",
            "| figure | mean | min | max | n |", "| --- | ---: | ---: | ---: | ---: |"]

    def row(label, s, unit_us=False):
        if not s:
            return f"| {label} | - | - | - | 0 |"
        if unit_us:
            return f"| {label} | {s['mean']:,.1f} us | {s['min']:,} us | {s['max']:,} us | {s['n']} |"
        return (f"| {label} | {_c(s['mean'])} cycles ({_us(s['mean'])} us) | {_c(s['min'])} | "
                f"{_c(s['max'])} | {s['n']} |")
    out += [row("control step, exact (rx call of the step + TELEMETRY encode)",
                sc.get("control_step_cycles")),
            *[row(f"control step, exact, steps that reported {mode}", st)
              for mode, st in sc.get("control_step_cycles_by_mode", {}).items()],
            row("of which: the `mamr_fw_rx` call that ran the step", sc.get("step_rx_cycles")),
            row("of which: the `mamr_fw_tx` call that encoded its TELEMETRY", sc.get("step_tx_cycles")),
            row("other `mamr_fw_rx` calls (a byte each)", sc.get("rx_byte_cycles")),
            row("CPU a pose: every `mamr_fw_rx` call since the previous step + its TELEMETRY "
                "encode + the later work outside them", sc.get("pose_cpu_cycles")),
            row("`mamr_lut_eval` in the image (its own cycles, interrupts apart)",
                sc.get("lut_eval_cycles")),
            row("control step (compute_us)", sc["compute_us"], True),
            row("control step in cycles (compute_us x 16)", sc["compute_cycles"]),
            row("POSE end byte -> brake pin", sc["pose_end_to_brake_pin_cycles"]),
            row("POSE end byte -> first TELEMETRY byte out", sc["pose_end_to_reply_first_byte_cycles"])]
    out += [row(f"part of the step, its own cycles: `{name}` ({st['what']})", st)
            for name, st in sc.get("step_parts_cycles", {}).items()]
    out += [row(f"later, after the reply, its own cycles: `{name}` ({st['what']})", st)
            for name, st in sc.get("later_cycles", {}).items()]
    out += ["", (f"Image: flash {img['flash']:,} B (budget {img['flash_budget']:,} B), of which "
            f"the fuzzy LUT (table, axes, lookup code: `mamr_lut_*` symbols) {img['lut_flash']:,}"
            f" B; static RAM {img['ram']:,} B (budget {img['ram_budget']:,} B); soft-float "
            f"routines linked: {', '.join(img['float_symbols']) or 'none'}. PIL speed: "
            f"{sc['simulated_s']:g} s simulated in {sc['wall_s']:g} s wall "
            f"({sc['sim_s_per_wall_s']:g} simulated s per wall s; simavr harness CPU "
            f"{sc['harness_cpu_s']:g} s); UART RX bytes lost: {sc['lost_rx_bytes']}."), ""]
    if sc.get("stack_high_water_bytes") is not None:
        out += [(f"Stack high-water mark over the run: {sc['stack_high_water_bytes']:,} B "
                 f"(static RAM {img['ram']:,} B + stack = "
                 f"{img['ram'] + sc['stack_high_water_bytes']:,} B of 2,048; "
                 f"{sc['stack_never_used_bytes']:,} B never touched). Measured by paint: the "
                 "firmware fills its free RAM with 0xC5 at reset (`MAMR_STACK_PAINT`), the PIL "
                 "board's RAM is read after the run and the lowest byte that lost the pattern "
                 "is the deepest the stack went (setup() included; the top 17 bytes are never "
                 "painted and count as used)."), ""]

    out += ["## Link capacity at the default baud", "",
            "Reproduce: `python3 benchmarks/firmware_pil.py` (same run)", "",
            (f"Frame sizes from the protocol definition (header 3 B + body + CRC 2 B, COBS +1, "
            f"delimiter +1): POSE {link['pose_frame_bytes']} B, TELEMETRY "
            f"{link['telemetry_frame_bytes']} B, TELEMETRY_COMPACT "
            f"{link.get('telemetry_compact_frame_bytes', '-')} B (protocol 5: the full one every "
            f"{link.get('telemetry_full_every', 1)}th step of a steady stream, "
            f"{link.get('reply_bytes_mean', link['telemetry_frame_bytes'])} B a reply on "
            f"average). At {link['baud']:,} baud 8N1 "
            f"({link['baud'] // 10:,} B/s each way) that allows "
            f"{link['max_rate_host_to_board_hz']:g} POSE/s host->board and "
            f"{link['max_rate_board_to_host_hz']:g} replies/s board->host "
            f"({link.get('max_rate_board_to_host_full_hz', link['max_rate_board_to_host_hz']):g}"
            f" with the full one every step): one reply per pose "
            f"caps the rate at {link['theoretical_max_rate_hz']:g} Hz. Measured on the PIL "
            "board: POSE frames written at a fixed rate after START. Poses carried: no RX "
            "byte lost, the firmware counted no seq gap nor CRC/framing error, its last "
            "TELEMETRY is for the last POSE, and that POSE reached the MCU within two periods "
            "of being written (the link kept up). All answered: in addition every POSE got its "
            "TELEMETRY (the firmware drops a reply rather than block when its UART is busy)."),
            "", ("| rate Hz | poses | TELEMETRY back | RX bytes lost | seq gaps | last POSE "
                 "delay us | poses carried | all answered |"),
            "| ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |"]
    for x in link["ladder"]:
        out.append(f"| {x['rate_hz']} | {x['poses']} | {x['telemetry']} | {x['lost_rx_bytes']} "
                   f"| {x['pose_gaps']} | {x['last_pose_behind_us']:g} | "
                   f"{'yes' if x['poses_ok'] else 'no'} | {'yes' if x['ok'] else 'no'} |")
    out += ["", (f"Highest rate with every POSE answered: **{link['measured_max_rate_hz']} Hz**; "
            f"with every POSE carried: **{link['measured_max_pose_rate_hz']} Hz**."), ""]

    fast = fw.get("link_fast") or {}
    if fast:
        out += ["## Link capacity on the faster builds", "",
                "Reproduce: `python3 benchmarks/firmware_pil.py` (same run)", "",
                ("Method as above, on the builds `[env:uno_500k]` and `[env:uno_1m]` of "
                 "platformio.ini (`-DMAMR_UART_BAUD`: exact with U2X at 16 MHz; the PIL "
                 "harness times every UART frame from the image's own UBRR0/U2X0). The host "
                 "talks to them with `--baud`. A caveat at 1 MBd, where a byte arrives every 160 "
                 "cycles: when the RX interrupt is held off longer than that (timer0's tick, then "
                 "a TX interrupt), simavr 1.6 signals the second byte waiting in the receive FIFO "
                 "only one byte-time after the first is read (avr_uart.c re-raises RXC by a timer), "
                 "so PIL can count an RX overrun that the 328P's two-byte FIFO would not have; "
                 "the PIL figure is then the pessimistic one."), "",
                ("| build | baud | capacity Hz (one TELEMETRY per POSE) | rate Hz | poses | "
                 "TELEMETRY back | RX bytes lost | seq gaps | poses carried | all answered |"),
                "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |"]
        for env, lk in fast.items():
            for x in lk["ladder"]:
                out.append(f"| `{env}` | {lk['baud']:,} | {lk['theoretical_max_rate_hz']:g} | "
                           f"{x['rate_hz']} | {x['poses']} | {x['telemetry']} | "
                           f"{x['lost_rx_bytes']} | {x['pose_gaps']} | "
                           f"{'yes' if x['poses_ok'] else 'no'} | {'yes' if x['ok'] else 'no'} |")
        out += [""] + [(f"`{env}`: every POSE answered up to **{lk['measured_max_rate_hz']} Hz** "
                        f"(link capacity {lk['theoretical_max_rate_hz']:g} Hz); every POSE "
                        f"carried up to {lk['measured_max_pose_rate_hz']} Hz.")
                       for env, lk in fast.items()] + [""]

    out += ["## LUT accuracy against memory", "",
            (f"Reproduce: `python3 benchmarks/lut_accuracy.py --random {acc['random_points']} "
            f"--grid {acc['grid_per_axis']}` (the full certificate: `mamr-codegen report`)"), "",
            ("Method: `mamr_codegen.report` figures for each grid size x entry width, compiled "
            f"with the spec's placement and the {acc['fit']} fit: {acc['random_points']:,} seeded uniform random "
            f"inputs and a {acc['grid_per_axis']}^3 lattice, table against the float design. "
            f"Agreement = same Algorithm-1 brake decision (threshold {acc['threshold']:g})."), "",
            ("| grid | entry bits | flash B | max abs error (random) | RMS (random) | brake "
            "agreement % (random) | max abs error (lattice) | brake agreement % (lattice) |"),
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for x in acc["rows"]:
        mark = " (shipped)" if x["is_spec_config"] else ""
        g = "x".join(map(str, x["points"]))
        out.append(f"| {g}{mark} | {x['entry_bits']} | {x['flash_bytes']:,} | "
                   f"{x['random']['max_error']:.4f} | {x['random']['rms_error']:.5f} | "
                   f"{x['random']['agreement_percent']:.3f} | {x['grid']['max_error']:.4f} | "
                   f"{x['grid']['agreement_percent']:.3f} |")
    out.append("")

    fl, sil, silf, sw = host["float_reference"], host["sil"], host["sil_float"], host["sweep"]

    def sp(s):
        return f"{s['median']:,.3g} ({s['min']:,.3g}..{s['max']:,.3g}, n={s['n']})"
    out += ["## Host tooling (wall clock)", "",
            "Reproduce: `python3 benchmarks/host_speed.py`", "",
            ("Method: median of repeated runs (min..max, n) on the machine below while other "
            f"jobs shared its cores (load average at start "
            f"{', '.join(map(str, host['load_average_1_5_15_at_start']))})."), "",
            "| figure | value |", "| --- | --- |",
            (f"| float reference `FloatInference`, {fl['points']:,} random points per call | "
            f"{sp(fl['points_per_s'])} points/s |"),
            (f"| SIL speed, {sil['scenario']} ({sil['simulated_s']:g} s), `sil` engine (core in C)"
            f" | {sp(sil['sim_s_per_wall_s'])} simulated s per wall s |"),
            (f"| SIL speed, same, `float` engine (design in numpy) | {sp(silf['sim_s_per_wall_s'])}"
            " simulated s per wall s |"),
            (f"| PIL speed, same scenario (one run, above) | {sc['sim_s_per_wall_s']:g} "
            "simulated s per wall s |"),
            f"| SIL/PIL speed ratio | {sil['sim_s_per_wall_s']['median'] / sc['sim_s_per_wall_s']:.1f}x |",
            (f"| sweep, {sw['runs']} runs of {sw['simulated_s_per_run']:g} s on {sw['jobs']} worker"
            f" processes | {sw['runs_per_minute']:g} runs per minute ({sw['wall_s']:g} s wall, one"
            " run) |"), "",
            ("Stream send jitter: `python3 benchmarks/stream_jitter.py --rate R --duration "
            f"{host['stream'][0].get('duration_s', '?')}` (`mamr-host stream --source sim` "
            "against `mamr-host virtual-board`, the SIL core behind a pty paced at the UART's "
            "baud). Jitter = |send interval - median interval| on the host clock; one run per "
            "rate. Above the link's capacity (see above) poses outrun their replies, which the "
            "TELEMETRY-missing column shows."), "",
            ("| rate Hz | poses sent | median interval ms | jitter p50 ms | p99 ms | max ms | "
            "seq consecutive | valid poses without TELEMETRY | round trip p50 ms |"),
            "| ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: |"]
    for s in host["stream"]:
        if "error" in s:
            out.append(f"| {s['rate_hz']:g} | failed: {s['error'][:120]} | | | | | | | |")
            continue
        j, lat = s["send_jitter_ms"], s["latency_ms"]
        out.append(f"| {s['rate_hz']:g} | {s['poses_sent']} | {s['send_interval_ms_median']:g} | "
                   f"{j['p50']:g} | {j['p99']:g} | {j['max']:g} | {s['seq_consecutive']} | "
                   f"{s['valid_without_telemetry']} | {lat['p50']:g} |")
    out += batch_markdown(r.get("batch"))
    out += identify_markdown(r.get("identify"))
    out += ["", "## Machine", "", "| | |", "| --- | --- |"]
    for k in ("cpu", "cores", "os", "python", "gcc", "avr_gcc", "simavr", "commit", "tree",
              "date_utc",
              "load_average_1_5_15"):
        v = mach[k]
        out.append(f"| {k} | {', '.join(map(str, v)) if isinstance(v, list) else v} |")
    out.append("")
    return "\n".join(out)


def batch_markdown(b: dict | None) -> list[str]:
    """The batch engine's section (issue 13's target: 1,000 x 90 s in <= 60 s, aim 10 s)."""
    if not b:
        return []
    one, two, single = b["batch"]["jobs_1"], b["batch"]["jobs_2"], b["single_run"]
    return ["", "## Batch closed-loop engine against single runs", "",
            (f"Reproduce: `python3 benchmarks/batch_speed.py --starts {b['starts']} --duration "
             f"{b['simulated_s_per_run']:g} --single {single['runs_timed']}`"), "",
            (f"Method: {b['starts']:,} starts of the region-of-attraction sweep (y0 x theta0 grid, "
             f"goal {b['goal']}, `{b['preset']}`, {b['simulated_s_per_run']:g} s simulated each, "
             "`sil` engine) through `mamr_host.batch.run_batch` (every firmware core, mocap and "
             "robot stepped together in C), wall clock of the whole call; against "
             f"`closed_loop.run` of {single['runs_timed']} of the same starts one after another "
             "(the single-run engine), projected to the whole sweep. The sampled starts' "
             f"summaries equal the single runs': {'yes' if b['sample_equal_to_single_run'] else '**no**'}. "
             "Load average at start: "
             f"{', '.join(map(str, b['load_average_1_5_15_at_start']))}."), "",
            "| engine | wall s | CPU s | runs per s | simulated s per wall s |",
            "| --- | ---: | ---: | ---: | ---: |",
            (f"| batch, 1 process | {one['wall_s']:g} | {one.get('cpu_s', '-')} | "
             f"{one['runs_per_s']:g} | {one['sim_s_per_wall_s']:,.0f} |"),
            (f"| batch, 2 processes | {two['wall_s']:g} | {two.get('cpu_s', '-')} | "
             f"{two['runs_per_s']:g} | {two['sim_s_per_wall_s']:,.0f} |"),
            (f"| single runs, 1 process (projected from {single['wall_s_per_run']:g} s per run) | "
             f"{single['projected_wall_s_1_job']:,.0f} | {single.get('projected_cpu_s', '-')} | "
             f"{1 / single['wall_s_per_run']:.2f} | {single['sim_s_per_wall_s']:g} |"),
            (f"| single runs, 2 processes (projected) | {single['projected_wall_s_2_jobs']:,.0f} | "
             f"{single.get('projected_cpu_s', '-')} | {2 / single['wall_s_per_run']:.2f} | "
             f"{2 * single['sim_s_per_wall_s']:g} |"), "",
            (f"Parked: {b['parked']:,} of {b['starts']:,}. Speed-up on 2 processes: "
             f"{b['speedup_2_jobs_vs_single_run_2_jobs']:g}x.")]


def _run_in_export(args) -> int:
    """Export HEAD (git archive) under build/bench/export/<commit>/ and run this script there,
    with PYTHONPATH pointing the imports at the export (the editable install points at the
    checkout). Results and README still land in this checkout."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()
    export = ROOT / "build" / "bench" / "export" / commit[:12]
    if not (export / "benchmarks" / "run_all.py").is_file():
        tmp = export.with_name(export.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
        os.replace(tmp, export)
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain",
                            "--untracked-files=no"], capture_output=True, text=True,
                           check=False).stdout.split("\n")
    print(f"[benchmarks] measuring commit {commit[:12]} (clean export in {export}); "
          f"{sum(1 for d in dirty if d.strip())} modified tracked files in the working tree "
          "are not included (use --worktree to measure them)", file=sys.stderr)
    env = dict(os.environ, MAMR_BENCH_EXPORT=commit[:12],
               PYTHONPATH=os.pathsep.join([str(export / "host"), str(export / "codegen")]))
    cmd = [sys.executable, str(export / "benchmarks" / "run_all.py"), *sys.argv[1:],
           "--worktree", "--out", str(args.out.resolve())]
    if args.json:
        cmd += ["--json", str(args.json.resolve())]
    default_out = args.out.resolve() == (ROOT / "benchmarks" / "RESULTS.md").resolve()
    if default_out:
        cmd += ["--readme", str(ROOT / "README.md")]
    return subprocess.call(cmd, env=env)


README_BEGIN = "<!-- benchmarks:begin (written by benchmarks/run_all.py) -->"
README_END = "<!-- benchmarks:end -->"


def measured_by(r: dict) -> dict:
    """step -> machine record of the partial run that last measured it (runs before this
    record existed credited their one ``partial`` entry)."""
    if "measured_by" in r:
        return r["measured_by"]
    part = r.get("partial")
    return {step: part["machine"] for step in part["measured"]} if part else {}


def _remeasured(r: dict) -> list[str]:
    """'steps at commit on date' per partial run, oldest first."""
    groups: dict[tuple, list[str]] = {}
    for step, m in measured_by(r).items():
        groups.setdefault((m["date_utc"], m["commit"]), []).append(step)
    return [f"{', '.join(steps)} on {date} at commit {commit}"
            for (date, commit), steps in sorted(groups.items())]


def _avr_machine(r: dict) -> dict:
    """The machine record of the run that measured the AVR figures (a partial re-run of them
    counts)."""
    by = measured_by(r)
    return by.get("firmware") or by.get("avr_micro") or r["machine"]


AVR_STEPS = {"avr_micro": "the one-evaluation micro-benchmark (a bare avr-libc program)",
             "firmware": "the image in the loop"}


def _avr_compilers(r: dict) -> list[tuple[list[str], str, str]]:
    """(AVR steps, avr-gcc, Arduino core) per toolchain that measured them: each AVR step's
    figures come from the run that last measured that step (partial re-runs included). The
    Arduino core is the firmware's (the micro-benchmark does not link it)."""
    by = measured_by(r)
    core = (by.get("firmware") or r["machine"]).get("arduino_core") or "?"
    groups: dict[str, list[str]] = {}
    for step in AVR_STEPS:
        groups.setdefault((by.get(step) or r["machine"]).get("avr_gcc") or "?", []).append(step)
    return [(steps, gcc, core) for gcc, steps in groups.items()]


def _compiler_note(r: dict) -> str:
    """Which compiler made the AVR figures (each of them), and why a user's image differs."""
    groups = _avr_compilers(r)
    if len(groups) == 1:
        _steps, gcc, core = groups[0]
        which = (f"Every AVR figure here was measured on the offline build: {gcc} (Debian's "
                 f"gcc-avr) with Debian's Arduino core {core} (`mamr-host firmware build`).")
    else:
        parts = [f"{' and '.join(AVR_STEPS[s] for s in steps)} with {gcc}"
                 for steps, gcc, _core in groups]
        which = ("The AVR figures were measured on the offline build (`mamr-host firmware "
                 f"build`, Debian's Arduino core {groups[0][2]}) by runs on different "
                 f"compilers: {'; '.join(parts)}.")
    return (f"{which} `pio run` builds the image a user flashes with "
            "PlatformIO's toolchain (avr-gcc 7.3 and a newer Arduino core): a different binary, "
            "not measured here, so its cycles and bytes differ somewhat; the budgets asserted in "
            "tests/pil and the 24 KB flash budget keep margin for that.")


def _compilers_short(r: dict) -> str:
    """'avr-gcc ..., Arduino core ...' of the AVR figures; per step when runs differ."""
    groups = _avr_compilers(r)
    gccs = "; ".join(gcc + (f" ({', '.join(steps)})" if len(groups) > 1 else "")
                     for steps, gcc, _core in groups)
    return f"{gccs}, Arduino core {groups[0][2]}"


def readme_section(r: dict) -> str:
    """The README's Benchmarks section body: the headline rows of this run, nothing typed."""
    mach = r["machine"]
    lines = [README_BEGIN,
             ("What the controller costs on the UNO and how fast the tooling is, measured by "
             f"`python3 benchmarks/run_all.py` ({_minutes(r)} on this machine; it rewrites "
             "[benchmarks/RESULTS.md](benchmarks/RESULTS.md), with the method and the "
             "reproducing command of every figure, and this table). AVR figures are simulated "
             f"ATmega328P cycles in simavr, exact, of the offline build ({_compilers_short(r)}; "
             "`pio run` uses avr-gcc 7.3: a different "
             "binary); host figures are wall clock on "
             f"{mach['cpu']} ({mach['cores']} shared cores), commit {mach['commit']}."), "",
             "| figure | value |", "| --- | --- |"]
    lines += [f"| {a} | {b} |" for a, b in headline(r)]
    lines += ["", ("`python3 -m pytest -q` runs only a smoke test of these benchmarks "
              "(tests/benchmarks/test_smoke.py, tiny configuration)."), README_END]
    return "\n".join(lines)


def update_readme(r: dict, readme: Path = ROOT / "README.md") -> bool:
    """Replace the marked Benchmarks section of the README; False when the markers are absent
    (the section is then left as it is)."""
    text = readme.read_text()
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        return False
    readme.write_text(text[:start] + readme_section(r) + text[end + len(README_END):])
    return True


def identify_markdown(d: dict | None) -> list[str]:
    """The identification round trip: accuracy over seeds and the fit's cost per worker count
    (issue 14: 5 logs of 30 s in under a minute)."""
    if not d:
        return []
    out = ["", "## Identification round trip (`mamr-host identify`)", "",
           ("Reproduce: `python3 benchmarks/identify_roundtrip.py --park 30 --seconds 30 --seed S "
            "--workers W` (one row of the table)"), "",
           (f"Method: {d['logs']} logs ({d['log_seconds']:g} s: the four excitation experiments "
            "repeated to 30 s and a parking run) made on the model of a robot that is no built-in "
            "preset, through a mocap with 0.5 mm / 0.2 deg noise and 17-20 ms latency; all twelve "
            "default parameters fitted from the prototype preset. Wall and CPU seconds of the fit "
            f"(CPU of every thread); workers 0 = one thread per CPU ({d['cpus']} here). Load "
            f"average at start: {', '.join(map(str, d['load_average_1_5_15_at_start']))}."), "",
           "| seed | workers | model evaluations | wall s | CPU s | reduced chi-square |",
           "| ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in d["runs"]:
        out.append(f"| {r['seed']} | {r['workers']} | {r['evaluations']} | {r['wall_s']:g} | "
                   f"{r['cpu_s']:g} | {r['reduced_chi2']:.2f} |")
    worst = ", ".join(f"{k} {v:.2g} {'ms' if k in ('delay_on', 'delay_off', 'tau_on', 'tau_off', 'latency') else '%'}"
                      for k, v in d["worst_abs_error"].items())
    out += ["", f"Largest error over the runs: {worst}."]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny configuration (smoke test)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "RESULTS.md")
    ap.add_argument("--json", type=Path, help="raw figures (default: next to --out as .json)")
    ap.add_argument("--no-readme", action="store_true",
                    help="leave README.md alone (implied by --quick and by a non-default --out)")
    ap.add_argument("--worktree", action="store_true",
                    help="measure the working tree as it is; by default a clean export of HEAD "
                         "is measured, so uncommitted edits (yours or a colleague's, half done) "
                         "cannot mix into the figures")
    ap.add_argument("--only", metavar="STEP[,STEP]",
                    help=f"measure only these steps ({', '.join(STEPS)}) and keep the others' "
                         "figures from the existing --json file, e.g. --only batch")
    ap.add_argument("--readme", type=Path, help=argparse.SUPPRESS)  # set for the export run
    args = ap.parse_args()
    only = STEPS
    if args.only:
        only = tuple(x.strip() for x in args.only.split(",") if x.strip())
        unknown = sorted(set(only) - set(STEPS))
        if unknown:
            ap.error(f"--only: unknown step(s) {unknown}; valid: {', '.join(STEPS)}")
    if not args.worktree:
        return _run_in_export(args)
    cfg = QUICK if args.quick else FULL
    t0 = time.perf_counter()
    json_path = args.json or args.out.with_suffix(".json")
    previous = None
    if set(only) != set(STEPS):
        if not json_path.is_file():
            ap.error(f"--only needs the earlier figures in {json_path} (not found)")
        previous = json.loads(json_path.read_text())
    results = run(cfg, log=lambda s: print(s, file=sys.stderr, flush=True), only=only,
                  previous=previous)
    if previous is None:
        results["total_wall_s"] = round(time.perf_counter() - t0, 1)
    command = "python3 benchmarks/run_all.py" + (" --quick" if args.quick else "")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(markdown(results, command))
    json_path.write_text(json.dumps(results, indent=2, default=str) + "\n")
    print(f"wrote {args.out} and {json_path} in {results['total_wall_s']:g} s")
    default_out = args.out.resolve() == (ROOT / "benchmarks" / "RESULTS.md").resolve()
    readme = args.readme or (ROOT / "README.md" if default_out else None)
    if not (args.quick or args.no_readme) and readme and update_readme(results, readme):
        print(f"updated the Benchmarks section of {readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
