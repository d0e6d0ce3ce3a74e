"""Cycles of one control step on the UNO, measured exactly in simavr over a whole scenario.

    python3 benchmarks/control_step_cycles.py                    # full_parking, 40 s
    python3 benchmarks/control_step_cycles.py --duration 8 --json
    python3 benchmarks/control_step_cycles.py --duration 8 --mocap-rate 120

The closed loop of ``mamr-host sim --engine pil`` runs the offline AVR image; the harness times
every call of a few ELF symbols that the firmware keeps out of line for this purpose
(firmware/src/main.cpp, firmware/lib/mamr_core/mamr_lut.c):

* ``mamr_lut_eval``: the fuzzy lookup alone, its own cycles (the interrupt handlers that cut
  into it counted apart: the step runs ahead while the frame's last bytes arrive, so their
  receive interrupts land in it about half the time);
* control step: the ``mamr_fw_rx`` call that ran the step (the chunk holding the POSE frame's
  last byte: COBS, CRC check, dispatch, errors, rate, lookup, Algorithm 1, sequence, telemetry
  snapshot; identified by the ``mamr_fw_step_done`` call that follows it) plus the next
  ``mamr_fw_tx`` call (TELEMETRY encoded: pack, CRC, COBS; the HAL then moves the bytes from
  the core's frame buffer into the UART ring, outside the call);
* ``rx per byte``: the other ``mamr_fw_rx`` calls of the frame (one byte each at 250 kBd);
  the default build works ahead in two of them (MAMR_CORE_WORK_AHEAD: the step's head, the
  tracker, on a copy of the controller, then the rest of the step up to the brakes on it,
  taken at the frame's end), so
* CPU a pose: every ``mamr_fw_rx`` call since the previous step's plus this step's
  ``mamr_fw_tx`` call, what a pose costs wherever its work runs;
* pose-frame end byte -> brake pin change (cycles; frames that changed a brake);
* the parts of the step the core keeps out of line (PARTS), their own cycles;
* the work a step leaves for later (LATER: the speed loop's integration of its interval, run
  by the firmware's loop once the reply is in the UART ring, mamr_core_idle), its own cycles;
  CPU a pose counts its calls outside the rx calls too.

Interrupts that land inside a call are counted in it (the UART ISRs, timer0's millis tick):
that is what the step costs the firmware. Figures are printed (or emitted as JSON with --json,
the dict :func:`measure` returns, for benchmarks/run_all.py); nothing is asserted here, the
budget lives in tests/pil/test_pil_cycle_budget.py.
"""

from __future__ import annotations

import argparse
import bisect
import fnmatch
import json
import sys
from pathlib import Path
from statistics import mean

F_CPU = 16_000_000
BRAKE_PINS = ("D5", "D6")  # firmware/src/mamr_hal.h
RX, TX, DONE, LUT = "mamr_fw_rx", "mamr_fw_tx", "mamr_fw_step_done", "mamr_lut_eval"
# Parts of the control step that the core keeps out of line (mamr_core.c, mamr_ctrl.c), timed
# by their own cycles (interrupts apart; LTO may suffix the names, hence the patterns): what
# docs/hardware.md's "After the pins" table is made of.
PARTS = {
    "mamr_ctrl_pose_finish*": ("mamr_ctrl_pose_finish", "the speed loop's command and the "
                               "pivot's trim"),
    "pose_end_in*": ("pose_end_in", "the run-ahead step taken, the brake hook"),
    "on_pose*": ("on_pose", "a POSE frame's: the finish, the seq counting and "
                  "the TELEMETRY snapshot"),
}

# Work a step leaves for after its reply (mamr_ctrl_catch_up, mamr_ctrl.h): not in the step's
# calls, but in CPU a pose.
LATER = {
    "mamr_ctrl_speed_update*": ("mamr_ctrl_speed_update",
                                "the speed loop's integration of the step's interval"),
}


def _stats(values: list[int]) -> dict:
    if not values:
        return {"n": 0, "mean": None, "min": None, "max": None}
    return {"n": len(values), "mean": round(mean(values), 1), "min": min(values),
            "max": max(values)}


def step_cycles(calls) -> dict:
    """Per control step: cycles of the rx call that ran it, of the tx call that encoded its
    TELEMETRY, and their sum; plus the lookup's calls, the byte-by-byte rx calls, the parts
    (PARTS) and the later work (LATER) by pattern, and how many later calls ran inside a step's
    rx call. CPU a pose counts the later work that ran outside the rx calls in the window up to
    the next step's rx call (so a step's is in the next pose's figure: the same mean)."""
    rx = [c for c in calls if c.name == RX]
    tx = [c for c in calls if c.name == TX]
    rx_starts, tx_starts = [c.cycle for c in rx], [c.cycle for c in tx]
    later = {pattern: [c for c in calls if fnmatch.fnmatchcase(c.name, pattern)]
             for pattern in LATER}

    def outside_rx(c) -> bool:
        i = bisect.bisect_right(rx_starts, c.cycle) - 1
        return i < 0 or c.cycle >= rx[i].cycle + rx[i].cycles

    # the later work that ran outside the rx calls (an rx call's is counted in it already)
    apart = sorted((c.cycle, c.cycles) for cs in later.values() for c in cs if outside_rx(c))
    apart_starts = [a[0] for a in apart]
    step_rx, step_tx, step_total, step_rx_ids, pose_cpu = [], [], [], set(), []
    previous = -1
    for done in (c for c in calls if c.name == DONE):
        i = bisect.bisect_left(rx_starts, done.cycle) - 1   # last rx call begun before it
        j = bisect.bisect_left(tx_starts, done.cycle)       # first tx call after it
        if i < 0 or j >= len(tx):
            continue
        step_rx_ids.add(i)
        step_rx.append(rx[i].cycles)
        step_tx.append(tx[j].cycles)
        step_total.append(rx[i].cycles + tx[j].cycles)
        # and the later work between the previous step's rx call and this one's (the
        # previous step's)
        lo = bisect.bisect_left(apart_starts, rx[previous].cycle if previous >= 0 else -1)
        hi = bisect.bisect_left(apart_starts, rx[i].cycle)
        pose_cpu.append(sum(c.cycles for c in rx[previous + 1:i + 1]) + tx[j].cycles
                        + sum(a[1] for a in apart[lo:hi]))
        previous = i
    other_rx = [c.cycles for k, c in enumerate(rx) if k not in step_rx_ids]
    # later work that ran inside a step's own rx call (then it is in the row after all)
    in_step = sum(1 for cs in later.values() for c in cs if not outside_rx(c)
                  and bisect.bisect_right(rx_starts, c.cycle) - 1 in step_rx_ids)
    parts = {pattern: [c.own_cycles for c in calls if fnmatch.fnmatchcase(c.name, pattern)]
             for pattern in PARTS}
    return {"step": step_total, "step_rx": step_rx, "step_tx": step_tx, "pose_cpu": pose_cpu,
            "rx_other": other_rx, "lut": [c.own_cycles for c in calls if c.name == LUT],
            "parts": parts,
            "later": {k: [c.own_cycles for c in v] for k, v in later.items()},
            "later_in_step": in_step}


def profile_symbols(board) -> list[str]:
    """Profile the step's symbols on ``board`` (a PilBoard); the parts an image lacks (another
    build inlined them) are skipped. -> the symbols and patterns profiled."""
    from mamr_host.pil import PilError

    done = []
    for symbol in (RX, TX, DONE, LUT, *PARTS, *LATER):
        try:
            board.profile(symbol)
        except PilError:
            if symbol not in PARTS and symbol not in LATER:
                raise
            continue
        done.append(symbol)
    return done


def parts_stats(per: dict) -> dict[str, dict]:
    """The parts' statistics by function name, each with what it does (the ones that ran)."""
    return {PARTS[k][0]: {**_stats(v), "what": PARTS[k][1]} for k, v in per["parts"].items()
            if v}


def later_stats(per: dict) -> dict[str, dict]:
    """The same for the work left for later (LATER)."""
    return {LATER[k][0]: {**_stats(v), "what": LATER[k][1]} for k, v in per["later"].items()
            if v}


def _profiled_pil_engine(elf, kept: list):
    """A pil engine on ``elf`` with our symbols profiled; its history is kept when it closes."""
    from mamr_host.sil.engine import make_engine

    engine = make_engine("pil", elf=elf)
    profile_symbols(engine.board)
    close = engine.close

    def close_keeping_history():
        kept.append((engine.board.history, engine.board.calls(), engine.telemetry_frames))
        close()

    engine.close = close_keeping_history
    return engine


def run_profiled(elf, scenario="full_parking", duration: float | None = None):
    """Run ``scenario`` (a name or a Scenario) on the pil engine; -> (history, profiled calls,
    telemetry dicts)."""
    from mamr_host.scenarios import get_scenario
    from mamr_host.sil import closed_loop

    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    kept: list = []
    closed_loop.run(scenario, _profiled_pil_engine(elf, kept), duration=duration)
    return kept[-1]


def by_mode(telemetry, cycles: list[int]) -> dict[str, dict]:
    """Statistics of per-step cycles grouped by the mode each step reported."""
    from mamr_host.wire import mode_name

    groups: dict[str, list[int]] = {}
    for frame, c in zip(telemetry, cycles):
        groups.setdefault(mode_name(frame["mode"]), []).append(c)
    return {mode: _stats(v) for mode, v in groups.items()}


def measure(elf=None, scenario: str = "full_parking", duration: float | None = None,
            mocap_rate: float | None = None) -> dict:
    """Every figure of this benchmark as a JSON-able dict (cycles at 16 MHz)."""
    from mamr_host.firmware_build import build_firmware
    from mamr_host.pil import default_build_dir, frame_end_to_pin_latency

    build = None
    if elf is None:
        build = build_firmware("uno", out_dir=default_build_dir() / "firmware" / "uno")
        elf = build.elf
    from mamr_host.scenarios import get_scenario

    run = get_scenario(scenario)
    if mocap_rate is not None:
        run = run.with_overrides(mocap_rate=mocap_rate)
    history, calls, telemetry = run_profiled(elf, run, duration)
    per = step_cycles(calls)
    latency = [x.cycles for x in frame_end_to_pin_latency(history.uart_rx, history.pins,
                                                          watch=BRAKE_PINS)
               if x.cycles is not None]
    out = {
        "elf": str(elf), "scenario": scenario, "duration_s": duration,
        "mocap_rate_hz": run.mocap_rate,
        "control_steps": len(telemetry),
        "lut_eval_cycles": _stats(per["lut"]),
        "control_step_cycles": _stats(per["step"]),
        "step_rx_cycles": _stats(per["step_rx"]),
        "step_rx_cycles_by_mode": by_mode(telemetry, per["step_rx"]),
        "step_tx_cycles": _stats(per["step_tx"]),
        "rx_byte_cycles": _stats(per["rx_other"]),
        "pose_cpu_cycles": _stats(per["pose_cpu"]),
        "step_parts_cycles": parts_stats(per),
        "later_cycles": later_stats(per),
        "compute_us_cycles": _stats([f["compute_us"] * F_CPU // 1_000_000 for f in telemetry]),
        "pose_to_brake_cycles": _stats(latency),
    }
    if build is not None:
        out["flash_bytes"], out["ram_bytes"] = build.flash_bytes, build.ram_bytes
    return out


def _line(label: str, s: dict) -> str:
    if not s["n"]:
        return f"{label:34s} (none)"
    us = s["mean"] / (F_CPU / 1e6)
    return (f"{label:34s} mean {s['mean']:8.0f}  max {s['max']:6d} cycles "
            f"(mean {us:6.1f} us, n={s['n']})")


def report(r: dict) -> str:
    lines = [f"{r['elf']}: scenario {r['scenario']}"
             + (f" ({r['duration_s']:g} s)" if r["duration_s"] else "")
             + f", poses at {r['mocap_rate_hz']:g} Hz"
             + f", {r['control_steps']} control steps"]
    if "flash_bytes" in r:
        lines.append(f"image: flash {r['flash_bytes']} B, static RAM {r['ram_bytes']} B")
    lines += [
        _line("lookup (mamr_lut_eval)", r["lut_eval_cycles"]),
        _line("control step (rx step + tx encode)", r["control_step_cycles"]),
        _line("  rx call that ran the step", r["step_rx_cycles"]),
        *[_line(f"    in {mode}", st) for mode, st in r["step_rx_cycles_by_mode"].items()],
        _line("  tx call that encoded TELEMETRY", r["step_tx_cycles"]),
        *[_line(f"  part: {name}", st) for name, st in r["step_parts_cycles"].items()],
        *[_line(f"later: {name}", st) for name, st in r.get("later_cycles", {}).items()],
        _line("other rx calls (per byte)", r["rx_byte_cycles"]),
        _line("CPU a pose (all rx calls + tx)", r["pose_cpu_cycles"]),
        _line("firmware compute_us x 16", r["compute_us_cycles"]),
        _line("pose end byte -> brake pin", r["pose_to_brake_cycles"]),
    ]
    return "\n".join(lines)


def _positive_hz(text: str) -> float:
    try:
        hz = float(text)
    except ValueError:
        hz = 0.0
    if not hz > 0 or hz == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a pose rate in Hz above 0, got {text!r}")
    return hz


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="full_parking")
    parser.add_argument("--duration", type=float, help="s of the scenario (default: all)")
    parser.add_argument("--elf", type=Path, help="firmware ELF (default: the offline build)")
    parser.add_argument("--mocap-rate", type=_positive_hz, metavar="HZ",
                        help="pose rate instead of the scenario's (e.g. 120: capture times "
                        "rounded to the us, 8,333/8,334 us apart)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    r = measure(args.elf, args.scenario, args.duration, args.mocap_rate)
    print(json.dumps(r, indent=2) if args.json else report(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
