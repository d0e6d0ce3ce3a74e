"""30 s of simulated time must be affordable in CI. Wall time is measured and reported, never
asserted (shared machines); what is asserted is that the run is complete and deterministic."""

from __future__ import annotations

import time
from itertools import pairwise

from mamr_host.pil import F_CPU_HZ, PilBoard

SIM_SECONDS = 30


def test_thirty_simulated_seconds_of_a_busy_loop(busy_elf, record_property, capsys):
    target = SIM_SECONDS * F_CPU_HZ                  # 480,000,000 cycles
    with PilBoard(busy_elf) as board:
        t0, cpu0 = time.perf_counter(), board.cpu_seconds()
        result = board.run_until(target)
        wall = time.perf_counter() - t0
        cpu = board.cpu_seconds() - cpu0 if cpu0 is not None else float("nan")
        toggles = [e for e in board.pin_events() if e.pin == "B1"]
    assert result.reason == "target" and 0 <= result.cycle - target <= 4
    assert board.time_us >= SIM_SECONDS * 1e6
    # PB1 toggles every 65536 loop iterations: evenly spaced, to the cycle
    periods = {b.cycle - a.cycle for a, b in pairwise(toggles[1:])}
    assert len(toggles) > 100 and len(periods) == 1
    record_property("pil_wall_s_per_30_sim_s", round(wall, 3))
    with capsys.disabled():
        print(f"\nPIL busy loop: {SIM_SECONDS} s simulated in {wall:.2f} s wall "
              f"({target / wall / 1e6:.0f} M cycles/s, {wall / SIM_SECONDS * 1e3:.0f} ms wall "
              f"per simulated s; harness CPU {cpu:.2f} s)")


def test_lockstep_at_one_kilohertz_for_one_simulated_second(sketch_elf, capsys):
    """The sim engine's loop shape: one RUN per 1 ms model step, poses written every 10 ms."""
    steps = 1000
    with PilBoard(sketch_elf) as board:
        t0 = time.perf_counter()
        for k in range(1, steps + 1):
            if k % 10 == 0:
                board.write(b"p\x00")
            board.advance_to_us(k * 1000)
            board.read()
        wall = time.perf_counter() - t0
        assert board.history.lost == []
        echoed = sum(1 for b in board.history.uart_tx if b.value == ord("p"))
    assert echoed == steps // 10
    with capsys.disabled():
        print(f"\nPIL lockstep 1 kHz: 1 s simulated in {wall:.2f} s wall "
              f"({wall / steps * 1e6:.0f} us wall per 1 ms step)")
