"""PIL simulation speed: wall time per simulated second, free-running and in 1 kHz lockstep.

    python benchmarks/pil_speed.py                 # the busy-loop test fixture
    python benchmarks/pil_speed.py --elf build/firmware/firmware.elf --seconds 30

Prints measured figures only; nothing is asserted (see tests/pil for the deterministic checks).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mamr_host.pil import F_CPU_HZ, PilBoard, default_build_dir

ROOT = Path(__file__).resolve().parents[1]


def fixture_elf() -> Path:
    """Build (or reuse) the busy-loop fixture with the tests' AVR build helper."""
    sys.path.insert(0, str(ROOT / "tests" / "pil"))
    from pil_avr_build import build_bare
    return build_bare("busy_loop.c", default_build_dir() / "fixtures")


def free_run(elf: Path, seconds: float) -> tuple[float, float]:
    """Wall and harness-CPU seconds for one RUN of ``seconds`` simulated."""
    with PilBoard(elf) as board:
        t0, cpu0 = time.perf_counter(), board.cpu_seconds() or 0.0
        board.run_until(int(seconds * F_CPU_HZ))
        return time.perf_counter() - t0, (board.cpu_seconds() or 0.0) - cpu0


def lockstep(elf: Path, seconds: float, step_us: int = 1000) -> float:
    with PilBoard(elf) as board:
        t0 = time.perf_counter()
        for k in range(1, int(seconds * 1e6 / step_us) + 1):
            board.advance_to_us(k * step_us)
            board.read()
            board.pin_events()
        return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elf", type=Path, help="firmware ELF (default: busy-loop fixture)")
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds")
    args = parser.parse_args()
    elf = args.elf or fixture_elf()
    wall, cpu = free_run(elf, args.seconds)
    cycles = args.seconds * F_CPU_HZ
    print(f"{elf.name}: free run   {args.seconds:g} s simulated in {wall:.2f} s wall "
          f"(harness CPU {cpu:.2f} s): {cycles / wall / 1e6:.0f} M cycles/s wall, "
          f"{wall / args.seconds * 1e3:.0f} ms wall per simulated s "
          f"({cycles / wall / F_CPU_HZ:.1f}x real time)")
    wall = lockstep(elf, args.seconds)
    print(f"{elf.name}: 1 kHz lockstep {args.seconds:g} s simulated in {wall:.2f} s wall: "
          f"{wall / args.seconds * 1e3:.0f} ms wall per simulated s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
