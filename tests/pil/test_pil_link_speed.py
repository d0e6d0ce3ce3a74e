"""The faster serial builds and the stack, on the simulated UNO.

* ``[env:uno_500k]`` and ``[env:uno_1m]`` (``-DMAMR_UART_BAUD``, platformio.ini) really run the
  UART at that speed (the harness times every frame from the image's UBRR0/U2X0), and below
  what the link carries with one TELEMETRY per POSE every POSE gets its reply: no RX byte lost,
  no seq gap, no reply dropped.
* The stack's high-water mark, read from the RAM the firmware paints at reset, leaves room:
  static RAM + the deepest stack of a closed-loop run stay well inside the 2 KB.
Rates and budgets here are measured figures (benchmarks/RESULTS.md), not timers.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fast_elfs(harness, pil_build_dir) -> dict[str, Path]:
    from mamr_host.firmware_build import build_firmware

    return {env: build_firmware(env, out_dir=pil_build_dir / "firmware" / env).elf
            for env in ("uno_500k", "uno_1m")}


# (build, baud, rate): a rate below what one TELEMETRY (52 B) per POSE allows at that speed
# (961 Hz at 500 kBd; 1,923 Hz at 1 MBd, where the board's CPU, not the wire, is the limit:
# benchmarks/RESULTS.md, "Link capacity on the faster builds").
CASES = [("uno_500k", 500_000, 900), ("uno_1m", 1_000_000, 1000)]


@pytest.mark.parametrize(("env", "baud", "rate"), CASES)
def test_fast_build_answers_every_pose(fast_elfs, env, baud, rate):
    import firmware_pil as fp  # benchmarks/ is on pytest's pythonpath (pyproject.toml)

    assert fp.env_baud(env) == baud
    r = fp.rate_ok(str(fast_elfs[env]), rate, 300)
    assert r["lost_rx_bytes"] == 0 and r["pose_gaps"] == 0, r
    assert r["telemetry"] == r["poses"] == 300 and r["ok"], r


@pytest.mark.parametrize(("env", "baud", "rate"), CASES)
def test_fast_build_runs_its_uart_at_the_flagged_speed(fast_elfs, env, baud, rate):
    from mamr_host import protocol
    from mamr_host.pil import F_CPU_HZ, PilBoard

    with PilBoard(fast_elfs[env], pca9685_addr=None) as board:
        board.advance_to_us(300_000)
        board.write(protocol.encode_frame("INFO_REQ", 1))  # answered by INFO, ~40 B
        board.advance_to_us(320_000)
        tx = board.history.uart_tx
    gaps = [b.cycle - a.cycle for a, b in zip(tx, tx[1:])]
    assert gaps, "the board sent nothing"
    assert min(gaps) == 10 * F_CPU_HZ // baud  # back-to-back 8N1 frames at exactly that baud


def test_stack_paint_byte_is_the_firmwares():
    from mamr_host.pil.measure import STACK_PAINT

    hal = (ROOT / "firmware/src/mamr_hal.h").read_text()
    assert int(re.search(r"#define MAMR_STACK_PAINT (0x[0-9A-Fa-f]+)", hal).group(1), 16) \
        == STACK_PAINT


def test_stack_high_water_leaves_room(firmware_elfs):
    from mamr_host.pil import stack_use
    from mamr_host.scenarios import get_scenario
    from mamr_host.sil import closed_loop
    from mamr_host.sil.engine import make_engine

    seen = []
    engine = make_engine("pil", elf=firmware_elfs["uno"])
    close = engine.close

    def close_reading_the_stack():  # the paint is read while the harness still runs
        seen.append(stack_use(engine.board))
        close()

    engine.close = close_reading_the_stack
    closed_loop.run(get_scenario("full_parking"), engine, duration=2.0)
    use = seen[-1]
    # the paint was laid and the stack has really been used (setup, the step, the ISRs) ...
    assert use.free_bytes > 0 and use.high_water_bytes > 100, use
    # ... static RAM within its 1 KB budget and at least 256 B never reached by the stack
    # (measured: 776 B static, 490 B high-water over the 40 s run)
    assert use.static_bytes <= 1024, use
    assert use.static_bytes + use.high_water_bytes <= 2048 - 256, use
