"""Exact cycles of the whole control step on the ATmega328P, over a scenario's poses.

    python3 benchmarks/avr_step.py [--scenario full_parking] [--duration S] [--json out.json]

The scenario runs closed loop in SIL first (``mamr_host.sil.closed_loop``, engine ``sil``: the
same core compiled for the host, frame for frame equal to the AVR image per tests/pil), and its
mocap samples are recorded. firmware/baseline/bench_step.c (the firmware core in a bare AVR
program, no interrupts, see there) then gets the same SET_PARAM/START frames and every POSE
frame at its arrival time in simavr, and the PIL profiler counts the cycles of each
``mamr_core_rx`` call (one whole POSE frame: decode, CRC, validation, the control step with its
LUT lookup) and of the ``mamr_core_tx`` call that encodes its TELEMETRY. The TELEMETRY frames
that come back are counted and compared with the SIL run's, so the AVR ran the same steps.
Cycle counts are deterministic, so they are exact; nothing here is timed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from mamr_host import protocol
from mamr_host.pil import PilBoard
from mamr_host.scenarios import get_scenario
from mamr_host.sil import closed_loop
from mamr_host.sil.engines import goal_params, pose_fields

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "firmware" / "lib" / "mamr_core"
INCLUDE = ROOT / "firmware" / "include"
BASELINE = ROOT / "firmware" / "baseline"
DEFAULT_OUT = ROOT / "build" / "bench" / "avr"
# The firmware's compile flags (as benchmarks/avr_micro.py): -Os, sections, LTO.
CFLAGS = ["-mmcu=atmega328p", "-DF_CPU=16000000L", "-Os", "-g", "-std=gnu11", "-flto",
          "-ffunction-sections", "-fdata-sections", "-Wall", "-Wextra", "-Werror"]
BOOT_US = 10_000
CONFIG_GAP_US = 5_000  # between configuration frames: each ACK is out before the next frame


def build(out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    sources = [BASELINE / "bench_step.c", *sorted(CORE.glob("*.c"))]
    cmd = ["avr-gcc", *CFLAGS, f"-I{CORE}", f"-I{INCLUDE}", *map(str, sources),
           "-Wl,--gc-sections"]
    digest = hashlib.sha256(" ".join(cmd).encode())
    for path in [*sources, *CORE.glob("*.h"), *INCLUDE.glob("*.h")]:
        digest.update(path.read_bytes())
    elf = out_dir / f"bench_step-{digest.hexdigest()[:12]}.elf"
    if not elf.is_file():
        subprocess.run([*cmd, "-o", str(elf)], check=True, capture_output=True, text=True)
    return elf


def stats(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {"n": int(a.size), "mean": round(float(a.mean()), 1), "min": int(a.min()),
            "max": int(a.max())}


def measure(scenario: str = "full_parking", duration: float | None = None,
            out_dir: Path = DEFAULT_OUT) -> dict:
    sc = get_scenario(scenario)
    samples = []

    def record(sample):
        samples.append(sample)
        return [sample]

    sil = closed_loop.run(sc, "sil", duration=duration, pose_filter=record)
    elf = build(out_dir)
    reader = protocol.FrameReader()
    frames = []
    with PilBoard(elf, pca9685_addr=None) as board:
        board.profile("mamr_core_rx")
        board.profile("mamr_core_tx")
        seq = 0
        t_us = BOOT_US
        for name, value in {**dict(sc.params), **goal_params(sc.goal)}.items():
            board.advance_to_us(t_us)
            board.write(protocol.encode_frame("SET_PARAM", seq, param_id=protocol.param_by_name(
                name).id, value=value))
            seq, t_us = seq + 1, t_us + CONFIG_GAP_US
        board.advance_to_us(t_us)
        board.write(protocol.encode_frame("START", seq))
        seq, t_us = seq + 1, t_us + CONFIG_GAP_US
        board.advance_to_us(t_us)
        frames += reader.feed(board.read())
        n_config = seq
        start_us = t_us
        for s in samples:
            board.advance_to_us(start_us + s.t_arrival * 1e6)
            frames += reader.feed(board.read())
            board.write(protocol.encode_frame("POSE", seq, **pose_fields(s)))
            seq = (seq + 1) & 0xFFFF
        board.advance_to_us(board.time_us + 20_000)
        frames += reader.feed(board.read())
        calls = board.calls()
    rx = [c for c in calls if c.name == "mamr_core_rx"]
    tx = [c for c in calls if c.name == "mamr_core_tx"]
    pose_rx = rx[n_config:]
    # the first mamr_core_tx after a POSE's rx encodes its TELEMETRY (later calls find nothing)
    encode, j = [], 0
    for c in pose_rx:
        while j < len(tx) and tx[j].cycle < c.cycle:
            j += 1
        if j < len(tx):
            encode.append(tx[j].cycles)
    telemetry = [f for f in frames if f.name == "TELEMETRY"]
    acks = [f for f in frames if f.name == "ACK"]
    step = [a.cycles + b for a, b in zip(pose_rx, encode)]
    return {
        "scenario": sc.name, "simulated_s": float(sil.rows["t"][-1]), "poses": len(samples),
        "config_frames": n_config, "acks": len(acks),
        "telemetry_avr": len(telemetry), "telemetry_sil": len(sil.telemetry),
        "rx_pose_cycles": stats([c.cycles for c in pose_rx]),
        "tx_encode_cycles": stats(encode),
        "step_cycles": stats(step),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="full_parking")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    text = json.dumps(measure(args.scenario, args.duration), indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
