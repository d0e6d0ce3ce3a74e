"""What the controller costs on the UNO: the real firmware image, cycle by cycle, in simavr.

    python benchmarks/pil_firmware.py                   # [env:uno], 200 poses
    python benchmarks/pil_firmware.py --env uno_hbridge --poses 500
    python benchmarks/pil_firmware.py --scenario full_parking    # the issue's figures

Builds the image offline (``mamr-host firmware build``), STARTs it towards a goal and feeds POSE
frames at 100 Hz along a smooth path of heading and lateral errors (the ALIGN phase, where the
fuzzy table runs every step). Prints measured figures only (nothing is asserted):

* control step: the firmware's own ``compute_us`` (micros() around mamr_core_rx, 4 us ticks);
* cycles per call of the lookup and other hot routines, and how often they
  run per pose period (LTO inlines the rest, so these are lower bounds on the lookup);
* pose-frame end byte -> brake pin change, and -> first TELEMETRY byte on the wire (cycles);
* wall time per simulated second.
"""

from __future__ import annotations

import argparse
import bisect
import math
import sys
import time
from statistics import mean

from mamr_host.dynamics.sensor import PoseSample
from mamr_host.firmware_build import build_firmware
from mamr_host.pil import (
    PilBoard,
    PilError,
    PilLink,
    call_stats,
    default_build_dir,
    frame_end_to_pin_latency,
    uno_pin,
)
from mamr_host.protocol import param_by_name
from mamr_host.scenarios import Goal
from mamr_host.sil.engines import goal_params, pose_fields

F_CPU = 16_000_000
PERIOD_US = 10_000
BRAKES = (uno_pin(5), uno_pin(6))   # firmware/src/mamr_hal.h defaults
PROFILED = ("mamr_lut_eval", "mamr_crc16",
            "mamr_sin_q14", "__divmodsi4", "__udivmodsi4")


def poses(n: int):
    """(y, theta) along a smooth path (lateral +-0.15 m, heading +-30 deg, periods 3 s and 2 s),
    so heading rates stay physical and the brake decisions change now and then."""
    for k in range(n):
        t = k * PERIOD_US / 1e6
        yield 0.15 * math.cos(2 * math.pi * t / 3.0), math.radians(30) * math.sin(math.pi * t)


def fmt(values, unit="cycles") -> str:
    return f"mean {mean(values):8.0f}  max {max(values):8.0f} {unit} (n={len(values)})"


def profile_all(board: PilBoard) -> list[str]:
    """Profile what this image has of PROFILED (LTO may have inlined some away)."""
    found = []
    for name in PROFILED:
        try:
            board.profile(name)
            found.append(name)
        except PilError:
            print(f"(not in this image, inlined: {name})")
    return found


def path_run(elf, n_poses: int):
    """Poses along poses(): the board, the TELEMETRY fields, profiled names, timings."""
    board = PilBoard(elf)
    link = PilLink(board)
    profiled = profile_all(board)
    link.step(50_000)
    for name, value in goal_params(Goal(x=1.0, y=0.0)).items():
        link.send("SET_PARAM", 2_000, param_id=param_by_name(name).id, value=value)
    link.send("START", 2_000)
    board.calls()
    telemetry, t0, cpu0, sim0 = [], time.perf_counter(), board.cpu_seconds() or 0.0, board.time_us
    for y, theta in poses(n_poses):
        t = board.time_us / 1e6
        sample = PoseSample(t=t, x=0.0, y=y, theta=theta, valid=True, t_arrival=t)
        frames = link.send("POSE", PERIOD_US, **pose_fields(sample))
        telemetry += [f.fields for f in frames if f.name == "TELEMETRY"]
    timing = (time.perf_counter() - t0, (board.cpu_seconds() or 0.0) - cpu0,
              (board.time_us - sim0) / 1e6)
    return board, telemetry, profiled, timing, n_poses


def scenario_run(elf, name: str):
    """A whole closed-loop scenario on ``--engine pil`` (mamr_host.sil.pil_engine)."""
    from mamr_host.scenarios import get_scenario
    from mamr_host.sil import closed_loop

    make_engine, kept = closed_loop.make_engine, []

    cpu = []

    def keep(engine_name, **kw):
        engine = make_engine(engine_name, **({**kw, "elf": elf} if engine_name == "pil" else kw))
        kept.append((engine, profile_all(engine.board)))
        close = engine.close

        def close_after_measuring():
            cpu.append(engine.board.cpu_seconds() or float("nan"))
            close()

        engine.close = close_after_measuring
        return engine

    closed_loop.make_engine = keep
    try:
        t0 = time.perf_counter()
        result = closed_loop.run(get_scenario(name), "pil")
        wall = time.perf_counter() - t0
    finally:
        closed_loop.make_engine = make_engine
    engine, profiled = kept[-1]
    board = engine.board
    sim_s = float(result.rows["t"][-1])
    return board, engine.telemetry_frames, profiled, (wall, cpu[-1], sim_s), \
        len(engine.telemetry_frames)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="uno", help="platformio.ini environment")
    parser.add_argument("--poses", type=int, default=200, help="POSE frames to send")
    parser.add_argument("--scenario", help="run this closed-loop scenario instead (e.g. "
                        "full_parking): the issue's figures over a whole run")
    args = parser.parse_args()
    elf = build_firmware(args.env, out_dir=default_build_dir() / "firmware" / args.env).elf
    if args.scenario:
        board, telemetry, profiled, timing, n = scenario_run(elf, args.scenario)
        label = f"scenario {args.scenario}"
    else:
        board, telemetry, profiled, timing, n = path_run(elf, args.poses)
        label = f"{args.poses} poses"
    try:
        h, calls = board.history, board.calls()
    finally:
        board.close()
    wall, cpu, sim_s = timing

    print(f"{elf} ({args.env}, {label}): {len(telemetry)} control steps")
    compute = [f["compute_us"] * F_CPU // 1_000_000 for f in telemetry]
    print(f"control step (firmware compute_us x 16): {fmt(compute)}")
    for name in profiled:
        try:
            st = call_stats(calls, name)
        except ValueError:
            continue
        print(f"  {name:18s} {st.count / max(1, n):6.1f} calls per pose period, "
              f"mean {st.mean:6.0f}  max {st.max:6d} cycles/call")
    lat = [x.cycles for x in frame_end_to_pin_latency(h.uart_rx, h.pins, watch=BRAKES)
           if x.cycles is not None]
    if lat:
        print(f"pose end byte -> brake pin change: {fmt(lat)}")
    ends = [b.cycle for b in h.uart_rx if b.value == 0]
    tx = [b.cycle for b in h.uart_tx]
    first_tx = [tx[i] - e for e in ends if (i := bisect.bisect_left(tx, e)) < len(tx)]
    if first_tx:
        print(f"pose end byte -> first reply byte out: {fmt(first_tx)}")
    print(f"wall: {wall:.2f} s (harness CPU {cpu:.2f} s) for {sim_s:.2f} s simulated "
          f"({wall / sim_s * 1e3:.0f} ms wall per simulated s, {len(profiled)} functions "
          "profiled)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
