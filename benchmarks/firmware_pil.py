"""The real UNO image in simavr: size, control-step time, latency, PIL speed, link capacity.

    python3 benchmarks/firmware_pil.py [--scenario full_parking] [--duration S] [--json out.json]

* Flash and static RAM of ``[env:uno]`` from the offline build (``mamr-host firmware build``),
  and the fuzzy LUT's share (every ``mamr_lut_*`` symbol in flash: table, axes, lookup code).
* The whole scenario closed loop on ``--engine pil`` (``mamr_host.sil.closed_loop``, the image
  in lockstep with the dynamics model), and from the board's cycle-stamped history:
  - control step, exact: the symbols the firmware keeps out of line for timing, analysed by
    benchmarks/control_step_cycles.py (the ``mamr_fw_rx`` call that ran the step + the
    ``mamr_fw_tx`` call that encoded its TELEMETRY; interrupts inside them included), the
    lookup ``mamr_lut_eval`` in place, and each TELEMETRY's ``compute_us`` (4 us ticks);
  - pose frame end byte -> brake pin change, for the poses whose step changed a brake bit, and
    pose frame end byte -> first byte of its TELEMETRY on the wire;
  - PIL speed: wall and harness-CPU time per simulated second;
  - the stack's high-water mark: the firmware paints its free RAM at reset, the board's RAM is
    read at the end of the run (``mamr_host.pil.stack_use``).
* Link capacity at the default baud and on the faster builds (``[env:uno_500k]``,
  ``[env:uno_1m]``): the frame sizes computed from the protocol definition (COBS + delimiter),
  the pose rate each direction allows, and on the PIL board the highest rate of a ladder at
  which every POSE reaches the controller (no byte lost, no seq gap, the link keeps up) and at
  which every POSE is also answered with its TELEMETRY.
Cycle counts are deterministic; wall-clock figures depend on the machine's load.
"""

from __future__ import annotations

import argparse
import bisect
import fcntl
import hashlib
import math
import os
import re
import resource
import sys
import time
from pathlib import Path

import numpy as np
from mamr_host import protocol
from mamr_host.dynamics.sensor import PoseSample
from mamr_host.firmware_build import build_firmware
from mamr_host.firmware_build_ini import read_env
from mamr_host.pil import F_CPU_HZ, frame_end_to_pin_latency, stack_use
from mamr_host.scenarios import Goal, get_scenario
from mamr_host.sil import closed_loop
from mamr_host.pil.engine import BOOT_S, BRAKE_PINS, PilEngine
from mamr_host.wire import sample_pose_fields

# The step analysis of the firmware's own benchmark (benchmarks/control_step_cycles.py): the
# same symbols, timed in this one PIL run instead of a second one.
import control_step_cycles as csc
from figures_out import add_json_option, emit

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "build" / "bench" / "firmware"
# The symbols firmware/src/main.cpp keeps out of line for timing, and the step's parts the core
# keeps out of line (csc.profile_symbols: a part this image lacks is skipped). The lookup has no
# out-of-line helpers: its warps and interpolations are inlined into mamr_lut_eval.
RATE_LADDER = (100, 200, 300, 400, 450, 475, 500, 525, 550, 575, 600, 700, 800, 1000, 1100, 1200)
# The faster builds of platformio.ini (MAMR_UART_BAUD) and the rates tried on each: up to and
# past the rate the replies allow at that speed (protocol 5, mostly TELEMETRY_COMPACT: 1,433 Hz
# at 500 kBd, 2,865 at 1 MBd; the CPU limits them sooner).
FAST_LADDERS = {"uno_500k": (800, 900, 1000, 1100, 1200, 1300, 1400, 1500),
                "uno_1m": (1000, 1100, 1200, 1300, 1400, 1500, 1700, 1900, 2100)}


def stats(values) -> dict | None:
    if len(values) == 0:
        return None
    a = np.asarray(values, dtype=float)
    return {"n": int(a.size), "mean": round(float(a.mean()), 1), "min": int(a.min()),
            "max": int(a.max())}


def image(env: str = "uno", out_dir: Path = DEFAULT_OUT) -> dict:
    """Build the image (serialised by a lock: a smoke test may run beside a full run) and pin
    the run to a content-named copy of the ELF, so a later rebuild cannot change it mid-run."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        r = build_firmware(env, out_dir=out_dir / env)
        data = r.elf.read_bytes()
        elf = out_dir / f"{env}-{hashlib.sha256(data).hexdigest()[:16]}.elf"
        if not elf.is_file():
            tmp = elf.with_suffix(".tmp")
            tmp.write_bytes(data)
            os.replace(tmp, elf)
    return {"env": env, "elf": str(elf), "flash": r.flash_bytes, "ram": r.ram_bytes,
            "flash_budget": r.flash_budget, "ram_budget": r.ram_budget,
            "lut_flash": r.lut_flash_bytes, "float_symbols": r.float_symbols}


class _Capture:
    """Builds the PIL engine with its board profiled before the run, and keeps it so that its
    history can be read after (closed_loop.run owns the engine and closes it)."""

    def __init__(self, elf: str):
        self.elf, self.engine, self.profiled, self.stack = elf, None, [], None

    def __call__(self):
        self.engine = PilEngine(elf=self.elf)
        self.profiled = csc.profile_symbols(self.engine.board)
        engine, close = self.engine, self.engine.close

        def close_reading_the_stack():  # the paint is read while the harness still runs
            self.stack = stack_use(engine.board)
            close()

        engine.close = close_reading_the_stack
        return self.engine


def scenario_run(elf: str, scenario: str = "full_parking", duration: float | None = None) -> dict:
    sc = get_scenario(scenario)
    cap = _Capture(elf)
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = closed_loop.run(sc, cap(), duration=duration)
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the harness, once it has exited
    eng = cap.engine
    board = eng.board
    sim_s = res.rows["t"][-1]
    tel = eng.telemetry_frames
    h = board.history
    ends = [b.cycle for b in h.uart_rx if b.value == 0]  # the k-th frame sent has seq k
    tx = [b.cycle for b in h.uart_tx]
    compute_us = [f["compute_us"] for f in tel]
    # one FrameLatency per frame end byte received, in order: the k-th is the frame of seq k
    pin_lat = frame_end_to_pin_latency(h.uart_rx, h.pins, watch=BRAKE_PINS)
    brake_lat, reply_lat = [], []
    prev_out = 0
    for f in tel:
        end = ends[f["pose_seq"]]
        i = bisect.bisect_left(tx, end)
        if i < len(tx):
            reply_lat.append(tx[i] - end)
        # only the steps that changed a brake bit move a brake pin
        if (f["outputs"] & 3) != prev_out and pin_lat[f["pose_seq"]].cycles is not None:
            brake_lat.append(pin_lat[f["pose_seq"]].cycles)
        prev_out = f["outputs"] & 3
    per = csc.step_cycles(h.calls)
    cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    summary = res.summary()
    return {
        "scenario": sc.name, "simulated_s": float(sim_s), "steps": len(tel),
        "converged": summary["converged"], "t_park": summary["t_park"],
        "control_step_cycles": stats(per["step"]),
        # per mode the step does different work (ALIGN runs the lookup, APPROACH_X does not)
        "control_step_cycles_by_mode": {
            mode: stats(v) for mode, v in _by_mode(tel, per["step"]).items()},
        "step_rx_cycles": stats(per["step_rx"]), "step_tx_cycles": stats(per["step_tx"]),
        "rx_byte_cycles": stats(per["rx_other"]), "pose_cpu_cycles": stats(per["pose_cpu"]), "lut_eval_cycles": stats(per["lut"]),
        "compute_us": stats(compute_us),
        "compute_cycles": stats([u * F_CPU_HZ // 1_000_000 for u in compute_us]),
        "step_parts_cycles": csc.parts_stats(per),
        "later_cycles": csc.later_stats(per),
        "pose_end_to_brake_pin_cycles": stats(brake_lat) if brake_lat else None,
        "pose_end_to_reply_first_byte_cycles": stats(reply_lat),
        "lost_rx_bytes": len(h.lost),
        "stack_high_water_bytes": cap.stack.high_water_bytes if cap.stack else None,
        "stack_never_used_bytes": cap.stack.free_bytes if cap.stack else None,
        "wall_s": round(wall, 2), "harness_cpu_s": round(cpu, 2),
        "sim_s_per_wall_s": round(sim_s / wall, 2),
    }


def _by_mode(telemetry: list[dict], cycles: list[int]) -> dict[str, list[int]]:
    """Per-step cycles grouped by the mode each step reported (as control_step_cycles.by_mode,
    keeping the raw lists so that the statistics here have one format)."""
    from mamr_host.wire import mode_name

    groups: dict[str, list[int]] = {}
    for frame, c in zip(telemetry, cycles):
        groups.setdefault(mode_name(frame["mode"]), []).append(c)
    return groups


def frame_bytes(name: str) -> int:
    """Wire bytes of one frame from the protocol definition: COBS adds one byte per started
    254-byte block of the payload (id, seq, body, CRC), then the 0x00 delimiter."""
    msg = protocol.message_by_name(name)
    payload = 3 + msg.body_len + 2
    return payload + 1 + payload // 254 + 1


def telemetry_full_every() -> int:
    """The firmware's default MAMR_TELEMETRY_FULL_EVERY (mamr_core.h): one full TELEMETRY per
    that many steps of a steady stream, TELEMETRY_COMPACT for the others."""
    text = (ROOT / "firmware/lib/mamr_core/mamr_core.h").read_text()
    m = re.search(r"#define MAMR_TELEMETRY_FULL_EVERY (\d+)", text)
    if not m:
        raise RuntimeError("firmware/lib/mamr_core/mamr_core.h: no MAMR_TELEMETRY_FULL_EVERY")
    return int(m.group(1))


def rate_ok(elf: str, rate: float, n: int) -> dict:
    """Send n POSE frames at ``rate`` Hz to a STARTed board; did everything come through?"""
    eng = PilEngine(elf=elf)
    try:
        eng.configure(Goal(x=2.3, y=0.0), {}, t=0.0)
        board = eng.board
        seq0 = eng.sender.seq
        period = 1e6 / rate
        t_start = board.time_us - BOOT_S * 1e6 + 1000.0
        got: list = []
        for k in range(n):
            t_us = t_start + k * period
            board.advance_to_us(BOOT_S * 1e6 + t_us)
            got += eng.reader.feed(board.read())
            t = t_us / 1e6
            sample = PoseSample(t=t, x=0.2, y=0.3 + 1e-4 * k, theta=0.1, valid=True, t_arrival=t)
            board.write(eng.sender.frame("POSE", **sample_pose_fields(sample)))
        write_end = board.time_us
        board.advance_to_us(write_end + 20_000)
        got += eng.reader.feed(board.read())
        tel = [f for f in got if f.name == "TELEMETRY"]
        ends = [b.cycle for b in board.history.uart_rx if b.value == 0]
        # keeping up: the last POSE reached the MCU within two periods of being written
        behind_us = (ends[-1] / F_CPU_HZ * 1e6) - write_end if ends else math.inf
        answered = sorted({f.fields["pose_seq"] for f in tel})
        last = max(tel, key=lambda f: f.fields["pose_seq"]).fields if tel else None
        # every POSE reached the controller: no byte lost, the firmware saw no seq gap and no
        # framing/CRC error, its last reply is for the last POSE, and the link kept up
        poses_ok = (last is not None and not board.history.lost and last["pose_gaps"] == 0
                    and last["crc_errors"] == 0 and last["framing_errors"] == 0
                    and last["pose_seq"] == eng.sender.seq - 1 and behind_us < 2 * period)
        # ... and every one of them was answered with its TELEMETRY
        ok = poses_ok and len(answered) == n and answered[0] == seq0
        return {"rate_hz": rate, "poses": n, "telemetry": len(tel), "lost_rx_bytes":
                len(board.history.lost), "pose_gaps": last["pose_gaps"] if last else None,
                "last_pose_behind_us": round(behind_us, 1), "poses_ok": poses_ok, "ok": ok}
    finally:
        eng.close()


def env_baud(env: str) -> int:
    """The serial speed of a platformio.ini build (its MAMR_UART_BAUD, else the default)."""
    return read_env(ROOT / "platformio.ini", env).uart_baud(protocol.DEFAULT_BAUD)


def link_capacity(elf: str, n: int = 200, ladder=RATE_LADDER,
                  baud: int = protocol.DEFAULT_BAUD) -> dict:
    bytes_per_s = baud / 10  # 8N1: 10 bit times per byte
    pose, tel = frame_bytes("POSE"), frame_bytes("TELEMETRY")
    compact, every = frame_bytes("TELEMETRY_COMPACT"), telemetry_full_every()
    # a steady stream (no counter rising): one full TELEMETRY every `every` steps, else compact
    reply = ((every - 1) * compact + tel) / every
    out = {"baud": baud, "pose_frame_bytes": pose, "telemetry_frame_bytes": tel,
           "telemetry_compact_frame_bytes": compact, "telemetry_full_every": every,
           "reply_bytes_mean": round(reply, 2),
           "max_rate_host_to_board_hz": round(bytes_per_s / pose, 1),
           "max_rate_board_to_host_hz": round(bytes_per_s / reply, 1),
           "max_rate_board_to_host_full_hz": round(bytes_per_s / tel, 1),
           "ladder": []}
    out["theoretical_max_rate_hz"] = min(out["max_rate_host_to_board_hz"],
                                         out["max_rate_board_to_host_hz"])
    best = best_poses = None
    for rate in ladder:
        r = rate_ok(elf, rate, n)
        out["ladder"].append(r)
        if r["ok"] and best == best_poses:
            best = rate
        if not r["poses_ok"]:
            break
        best_poses = rate
    out["measured_max_rate_hz"] = best  # every POSE in, every TELEMETRY back
    out["measured_max_pose_rate_hz"] = best_poses  # every POSE in (some replies may be dropped)
    return out


def measure(scenario: str = "full_parking", duration: float | None = None,
            capacity_poses: int = 200, ladder=RATE_LADDER, out_dir: Path = DEFAULT_OUT,
            fast_ladders=FAST_LADDERS) -> dict:
    img = image(out_dir=out_dir)
    fast = {}
    for env, rates in fast_ladders.items():
        fast_img = image(env, out_dir=out_dir)
        fast[env] = {"image": fast_img, **link_capacity(fast_img["elf"], capacity_poses, rates,
                                                         baud=env_baud(env))}
    return {"image": img, "scenario": scenario_run(img["elf"], scenario, duration),
            "link": link_capacity(img["elf"], capacity_poses, ladder, baud=env_baud("uno")),
            "link_fast": fast}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="full_parking")
    ap.add_argument("--duration", type=float)
    add_json_option(ap)
    args = ap.parse_args()
    return emit(measure(args.scenario, args.duration), args.json)


if __name__ == "__main__":
    sys.exit(main())
