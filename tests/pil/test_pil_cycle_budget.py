"""What one control step may cost on the UNO, asserted in simavr cycles, and the exactness of the
integer shortcuts that make it cheap.

simavr counts cycles deterministically: the same ELF fed the same poses takes the same cycles
on every run and machine, so these budgets are plain assertions, not timing. They were chosen
from benchmarks/control_step_cycles.py with a small margin (a few percent: room for a compiler
placing code differently after an unrelated edit, not for a regression). A change that makes
the step slower must either be worth it and raise the budget here, in the same commit, or be
fixed. The figures include the interrupts that land inside a call (timer0's millis tick, ~80
cycles every 1,024), as the firmware's own time budget does: where the ticks fall depends on
the run, and these runs are fixed, so their maxima are exact; other pose streams can see one
tick more inside a lookup or a step.
"""

from __future__ import annotations

import re
import subprocess
import textwrap
from pathlib import Path

import pytest

from mamr_host.avr_toolchain import program_flags

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "firmware/lib/mamr_core"
PROTOCOL_H = ROOT / "firmware/include/mamr_protocol.h"
INCLUDE = ROOT / "firmware/include"
# The seam checks' AVR programs: the toolchain definition's flags for a bare program
# (platformio.ini's board, the firmware's -Os and C standard, warnings as errors).
AVR_PROGRAM_FLAGS = program_flags()

# Two short closed-loop runs, between them every mode that runs the lookup: 8 s of full_parking
# (ALIGN with brake decisions both ways) and 5 s from just behind the goal (ALIGN, APPROACH_X,
# PARKED).
RUNS = {"full_parking": ("full_parking", 8.0), "near_goal": ((2.15, 0.01, 1.0), 5.0)}

# Budgets per table layout (points per axis, entry bits), which sets the lookup's index products
# and the warps' bins: the max that `python3 benchmarks/control_step_cycles.py` measured over
# the whole 40 s full_parking run when they were set, plus ~3 %. Offline build: Debian avr-gcc
# 5.4, Arduino core 1.8.7 (PlatformIO's avr-gcc 7.3 makes a different binary: not measured here).
# Measured maxima (warped lookup with Q8 fractions, CRC by flash table; before them the lookup
# took 1,498, rx + tx 7,988 and pose->brake 6,429):
#   18x17x17 int8: lookup 491 (mean 382); rx call 4,151 (in APPROACH_X); rx + tx 6,423;
#                  pose->brake 5,442 (mean 4,682: where the UART interrupts fall moves the max)
#   then protocol 2 (fault fields, halt reason) and the alpha-beta heading tracker with the
#   re-alignment and no-progress checks (issue 12), re-measured on the merged image:
#                  lookup 494 (mean 387); rx call 5,442 (in APPROACH_X); rx + tx 7,780;
#                  pose->brake 6,056 (mean 5,395)
#   then the tracker's known input (est_coast_q8, one multiply): lookup 487 (mean 382); rx call
#                  5,397; rx + tx 7,727; pose->brake 6,182 (mean 5,700): inside the budgets
#   then protocol 4 (EXCITE: one more mode in the driving test, the EXCITE branch after a
#                  step; mamr_ctrl_driving made inline again), measured against the tree before
#                  it, 40 s full_parking, max (mean): lookup 489 (382) both; rx call 5,573
#                  (4,566) vs 5,439 (4,490); rx + tx 7,903 (6,939) vs 7,772 (6,864);
#                  pose->brake 6,702 (5,638) vs 6,649 (5,589); other bytes 344 vs 302 mean. On
#                  the asserted 8 s run pose->brake is 6,208 (5,931 before): budgets unchanged.
#                  (Over the whole 40 s the pose->brake max exceeds its budget before and after:
#                  the budget holds for the runs asserted here, where the interrupts fall.)
#   (issue 13, on the tree before issue 19's step work) the drive speed loop (: force from the lag behind a reference path; two
#                  rough sines, two Q14 products, four divisions by 1000, four 32x32 products,
#                  the stuck test on the watchdog's anchor): lookup 496 (mean 388); rx call
#                  7,580 (mean 6,306 in ALIGN, 6,985 in APPROACH_X, were 4,579 / 4,853);
#                  rx + tx 9,983; pose->brake 8,107 (mean 6,655). The exact polynomial sine
#                  instead of the parabola cost ~800 more. Image 22,056 B flash, 797 B RAM.
#   then the steeper approach (two more divisions in the fuzzy law beyond 0.5 m of e_y) and
#                  main's merged mode rules, re-measured on the merged image: lookup 498
#                  (mean 389); rx call 7,767 (mean 6,447 in ALIGN, 7,054 in APPROACH_X);
#                  rx + tx 10,129; pose->brake 8,461 (mean 6,902). 22,660 B flash, 821 B RAM.
#   The second set includes the CRC kept up byte by byte as bytes arrive: ~340 cycles off the
#   frame's end, ~60 more on each other received byte (benchmarks/control_step_cycles.py).
#   then issue 19's step work (the brakes switched by the core's hook before TELEMETRY is built,
#   poll once per frame, the tracker's rate gain in 32 bits with the division in assembly, the
#   beta = 0 rotation by signs, TX straight from the core's buffer, housekeeping once per ms),
#   measured over the whole 40 s full_parking run and the near_goal run: lookup 491 (mean 382);
#   rx call 4,046 (mean 3,348); rx + tx 5,986 (mean 5,288); pose->brake 3,909 (mean 3,338)
#   then the EXCITE mode merged (one more mode check per step): rx call 4,071 (mean 3,400);
#   rx + tx 5,987 (mean 5,341); pose->brake 4,012 (mean 3,405), the budget raised to keep ~3 %
#   then issue 13's drive speed loop and steeper approach merged onto that (40 s full_parking):
#                  lookup 492 (mean 388); rx call 6,233 (mean 5,173 in ALIGN, 5,995 in
#                  APPROACH_X); rx + tx 8,149 (mean 6,711); pose->brake 5,651 (mean 4,366);
#                  flash 24,108 B (468 B under the 24,576 B budget), RAM 856 B
#   then issue 19 again (this tree): libgcc's 64-bit routines out (the tracker's wide gain in
#                  32 bits), the speed loop's trim, its interval and the pose bookkeeping after
#                  the brake hook (mamr_ctrl_pose_finish), the lag's correction computed once,
#                  and the tracker's update worked out ahead while the frame's last four bytes
#                  arrive (memo keyed by its inputs): 40 s full_parking max (mean): lookup 500
#                  (388); rx call 5,111 (3,880; 4,190 in ALIGN, 4,926 in APPROACH_X); rx + tx
#                  7,017 (5,808); pose->brake 3,136 (2,703); near_goal: rx call 5,097, rx + tx
#                  7,036, pose->brake 2,578. The work ahead runs inside one received byte's rx
#                  call (those now reach ~2,030 cycles, mean 258 over all bytes). Flash 23,894 B,
#                  RAM 886 B. Budgets: these maxima + ~3 % (the lookup's max moved by where an
#                  interrupt fell: the table code is unchanged).
#   then protocol 5 (issue 19: POSE sends t_us, yaw, valid before x, y, so the tracker's work
#                  ahead starts at the valid byte; TELEMETRY_COMPACT, the full body's 26-byte
#                  head, answers a step whose tail the host already has: the tx call compares
#                  and remembers the 19-byte tail, then CRCs and COBS-encodes 31 bytes of
#                  payload instead of 50): 40 s full_parking max (mean): lookup 496 (388); rx
#                  call 5,176 (3,862); tx call 2,315 (1,635: ~1,650 compact, ~2,200 full);
#                  rx + tx 7,371 (5,496); pose->brake 2,750 (2,563); near_goal: rx call 5,189,
#                  rx + tx 7,219, pose->brake 2,394. The mean step fell ~310 cycles, its max
#                  (a full reply after the longest rx call) rose ~350: the full reply pays the
#                  tail's compare and copy (~200) on top of protocol 4's. Flash 23,954 B, RAM
#                  906 B. Budgets: these maxima + ~3 %: step_rx 5,189 -> 5,350, step 7,371 ->
#                  7,590, brake 2,750 -> 2,830 (lowered: the 3,230 of before left ~17 % slack);
#                  lut unchanged (496 + 3 % = 511 <= 515, the table code is unchanged).
#                  Re-checked after merging main's watchdog work (Timer1 heartbeat): 40 s max
#                  rx call 5,166, rx + tx 7,263, pose->brake 2,770: inside them.
#   then issue 19 (this tree): half the table in flash, the speed loop's reference path memo,
#                  and the step run ahead on a copy of the controller once the POSE's body is in
#                  (taken at the frame's end: benchmarks/control_step_cycles.py). Over this
#                  test's runs (8 s full_parking, 5 s near_goal), max (mean): lookup 487 (392);
#                  rx call 5,368 (2,693) / 5,722 (2,174): the max is a frame whose body and end
#                  arrive in one chunk, so its step runs ahead and is taken in the same call;
#                  rx + tx 6,927 / 7,305; pose->brake 2,317 (2,151) / 1,845, down from 2,737 /
#                  2,462 on the tree before. The CPU a pose costs, all its rx calls and its
#                  reply, rose 10,363 -> 12,366 mean (the copy, two stream-timeout tests, the
#                  second controller behind a pointer). Budgets: step_rx 5,722 -> 5,900; step
#                  unchanged (7,305 < 7,590); brake lowered 2,830 -> 2,400 (2,317 + ~3 %), so a
#                  step that stops being taken from the work ahead fails here.
#   then the fuzzy law's yaw damper (param 41, off by default; its rate is not computed while
#                  off): pose->brake max 2,320 / 1,991, rx call 5,445 / 5,800, inside the
#                  budgets. Switched on (1820) it is 2,665 / 2,193 and 5,722 / 6,078: over them
#                  (docs/controller.md, "Yaw damper"), one reason it is off by default.
#   then issue 19 (this tree): the step split into a head (stream-timeout test, time checks,
#                  tracker) run on the copy at the valid byte and the rest at the body's last
#                  byte (the tracker's memo is gone: the head replaces it), the step taken at
#                  the frame's end before the time poll and the dispatch, the brake pins of
#                  both brakes switched in one write before the hold bookkeeping, and the
#                  loop's housekeeping held back (1 ms at most) while a step waits for its
#                  frame's end (from its valid flag on). The lookup is timed by its own
#                  cycles now (the PIL profiler counts interrupt handlers apart): the work
#                  ahead runs while the CRC bytes arrive, so their receive interrupts land in it
#                  half the time (with them, max 565, mean 443). Over this test's runs, max
#                  (mean): lookup 397 (390) / 389; rx call 3,377 (2,656) / 3,399 (2,107): the
#                  housekeeping no longer lands in it; rx + tx 5,581 / 5,627; pose->brake 1,269
#                  (1,187) / 1,110 (from 2,317 / 1,845). CPU a pose 11,816 mean (12,366
#                  before). Flash 23,886 B, RAM 874 B. Budgets: these maxima + ~3 %: lut 410,
#                  step_rx 3,500, step 5,800; brake 1,500: its max moves by ~150 cycles with
#                  where the body's last byte finds the loop, which changes elsewhere shift
#                  (1,269 -> 1,395 when the end call lost its redundant time poll), so it keeps
#                  that much room and stays under the 100 us (1,600 cycles).
#   then issue 19 (this tree): the frame encoder's CRC and COBS in one assembly pass, the
#                  TELEMETRY tail packed and compared only when one of its values was marked
#                  as changed (mamr_core.c's count_error/set_faults/set_board), the snapshot
#                  holding only the compact head, on_pose reading the run-ahead's pose in
#                  place, mamr_ctrl_pose_finish out of line. Over this test's runs, max (mean):
#                  lookup 397 (390) / 389; rx call 3,102 (2,374) / 3,110 (1,902); rx + tx
#                  4,885 (3,398) / 4,923 (2,954); pose->brake 1,351 (1,232) / 1,084. Flash
#                  23,572 B, RAM 858 B. Budgets: step_rx 3,200, step 5,070 (+ ~3 %); lut and
#                  brake unchanged. Then the speed memo's second level (the reference speed
#                  apart from the path): the same maxima within a few cycles on these exact
#                  100 Hz streams (it helps jittering ones); flash 23,634 B, RAM 862 B.
#   then issue 19 (this tree): the speed loop's integration after the reply (a pose's command
#                  takes the lag the intervals before it left; mamr_ctrl_speed_update runs in
#                  the loop's spare time, ~1,000 cycles, outside the step's calls), its
#                  correction memoised by lag and gain, the frame end's stream-timeout test on
#                  a timeout made ready at the valid flag, the housekeeping held back from a
#                  POSE frame's first byte, a POSE frame handed to on_pose without the
#                  dispatch's entry. Over this test's runs, max (mean): lookup 397 (390) / 389;
#                  rx call 1,957 (1,487) / 1,784 (1,361); rx + tx 3,810 (2,512) / 3,627
#                  (2,412); pose->brake 1,267 (1,173) / 1,076. Flash 24,206 B, RAM 893 B.
#                  Budgets: step_rx 2,020, step 3,930, step_mean 2,590 (+ ~3 %); the issue's
#                  target, 2,500, is for the mean over 40 s (RESULTS.md: 2,443), whose first
#                  8 s are ALIGN's, the dearest mode.
#   lut:      mamr_lut_eval, one call, its own cycles (max; interrupt handlers apart)
#   lut_mean: mamr_lut_eval, its own cycles, mean over the run (the target: <= 400)
#   step_rx:  the mamr_fw_rx call that decodes the POSE and runs the step
#   step:     that call + the mamr_fw_tx call that encodes the TELEMETRY
#   step_mean: that, mean over the run
#   brake:    POSE frame end byte -> brake pin change
BUDGETS = {
    (18, 17, 17, 8): {"lut": 410, "lut_mean": 400, "step_rx": 2_020, "step": 3_930,
                      "step_mean": 2_590, "brake": 1_500},
}


def _table_layout() -> tuple[int, ...]:
    text = (INCLUDE / "mamr_lut_table.h").read_text()
    names = ("N_E_THETA", "N_E_Y", "N_DE_THETA", "ENTRY_BITS")
    return tuple(int(re.search(rf"#define MAMR_LUT_{n} (\d+)", text).group(1)) for n in names)


@pytest.fixture(scope="module")
def budget() -> dict[str, int]:
    layout = _table_layout()
    if layout not in BUDGETS:
        pytest.fail(f"no cycle budget for a {'x'.join(map(str, layout[:3]))} table of "
                    f"{layout[3]}-bit entries: measure it with `python3 "
                    "benchmarks/control_step_cycles.py` and add its budgets to BUDGETS here")
    return BUDGETS[layout]


@pytest.fixture(scope="module", params=sorted(RUNS))
def run(request, firmware_elfs):
    """(step cycles as benchmarks/control_step_cycles.step_cycles gives them, history,
    telemetry) of one run."""
    from mamr_host.scenarios import get_scenario

    import control_step_cycles as bench  # benchmarks/ is on pytest's pythonpath (pyproject.toml)
    what, duration = RUNS[request.param]
    scenario = (get_scenario(what) if isinstance(what, str) else
                get_scenario("full_parking").with_overrides(name=request.param, c0=what))
    history, calls, telemetry = bench.run_profiled(firmware_elfs["uno"], scenario, duration)
    return bench.step_cycles(calls), history, telemetry


def test_every_step_was_timed(run):
    per, _history, telemetry = run
    assert len(per["step"]) == len(per["lut"]) == len(telemetry) > 400


def test_lookup_within_budget(run, budget):
    lut = max(run[0]["lut"])
    assert lut <= budget["lut"], f"mamr_lut_eval: max {lut} cycles > {budget['lut']}"
    mean = sum(run[0]["lut"]) / len(run[0]["lut"])
    assert mean <= budget["lut_mean"], f"mamr_lut_eval: mean {mean:.1f} cycles > {budget['lut_mean']}"


def test_control_step_within_budget(run, budget):
    per = run[0]
    assert max(per["step_rx"]) <= budget["step_rx"], f"rx call: max {max(per['step_rx'])}"
    assert max(per["step"]) <= budget["step"], f"rx + tx calls: max {max(per['step'])}"
    mean = sum(per["step"]) / len(per["step"])
    assert mean <= budget["step_mean"], f"rx + tx calls: mean {mean:.0f}"


def test_the_speed_loop_integrates_after_the_reply(run):
    # mamr_ctrl_speed_update runs once a step, in the loop's spare time (mamr_core_idle after
    # pump_tx), never inside the rx call that runs the step: the row leaves it out because the
    # firmware does.
    per, _history, telemetry = run
    later = next(iter(per["later"].values()))
    assert len(later) >= len(telemetry) - 1, (len(later), len(telemetry))
    assert per["later_in_step"] == 0


def test_pose_to_brake_latency_within_budget(run, budget):
    from mamr_host.pil import frame_end_to_pin_latency

    _per, history, _telemetry = run
    lat = [x.cycles for x in frame_end_to_pin_latency(history.uart_rx, history.pins,
                                                      watch=("D5", "D6"))
           if x.cycles is not None]
    assert max(lat, default=0) <= budget["brake"], lat


# ---------------------------------------------------------------- exactness of the shortcuts
# The step's integer shortcuts (mamr_fix.h, mamr_frame.c) replace divisions, 32x32 products and
# the bitwise CRC by cheaper forms; each must give the plain form's result for every input it
# can see. Checked on the host build of the same sources, exhaustively where the range allows.
CHECKER = textwrap.dedent(r"""
    #include <stdio.h>
    #include "mamr_fix.h"
    #include "mamr_frame.h"

    static unsigned long bad, fast;
    #define CHECK(cond) do { if (!(cond)) { if (bad++ < 5) printf("mismatch line %d\n", __LINE__); } } while (0)

    static uint16_t crc_bitwise(uint16_t crc, uint8_t byte)
    {
        crc ^= (uint16_t)(byte << 8);
        for (int i = 0; i < 8; i++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        return crc;
    }

    static int32_t mul_q14_plain(int32_t a, int16_t c)
    {
        return (a >> 14) * (int32_t)c + (((a & 0x3FFF) * (int32_t)c) >> 14);
    }

    static int16_t sat16(int64_t v) { return (int16_t)(v > 32767 ? 32767 : v < -32768 ? -32768 : v); }

    static uint32_t rng = 12345u;
    static uint32_t next(void) { rng ^= rng << 13; rng ^= rng >> 17; rng ^= rng << 5; return rng; }

    int main(void)
    {
        for (uint32_t c = 0; c < 65536u; c++)          /* CRC: every register and byte */
            for (uint32_t b = 0; b < 256u; b++)
                CHECK(mamr_crc16_update((uint16_t)c, (uint8_t)b) == crc_bitwise((uint16_t)c, (uint8_t)b));
        for (int32_t v = 0; v <= (1 << 25); v++) {    /* div1000: fast range and beyond */
            CHECK(mamr_div1000(v) == v / 1000);
            CHECK(mamr_div1000(-v) == -v / 1000);
        }
        CHECK(mamr_div1000(2147483647) == 2147483647 / 1000);
        CHECK(mamr_div1000(-2147483647) == -2147483647 / 1000);
        for (int64_t v = INT32_MIN; v <= INT32_MAX; v += 4099)  /* asr14: the whole int32 range */
            CHECK(mamr_asr14((int32_t)v) == ((int32_t)v >> 14));
        for (int i = 0; i < 20000000; i++) {          /* mul_q14 over its contract |a| < 2^30 */
            int32_t a = (int32_t)(next() % ((1u << 31) - 1u)) - ((1 << 30) - 1);
            int16_t c = (int16_t)((int32_t)(next() % 32769u) - 16384);
            CHECK(mamr_mul_q14(a, c) == mul_q14_plain(a, c));
            /* the rotation's beta = 0 / half-turn shortcut (mamr_ctrl.c) relies on these */
            CHECK(mamr_mul_q14(a, 16384) == a && mamr_mul_q14(a, -16384) == -a);
            CHECK(mamr_mul_q14(a, 0) == 0);
        }
        for (int32_t a = -40000; a <= 40000; a++)      /* mul_q14_small: its 16-bit path, every a */
            for (int j = 0; j < 64; j++) {
                int16_t c = (int16_t)((int32_t)(next() % 32769u) - 16384);
                CHECK(mamr_mul_q14_small(a, c) == mul_q14_plain(a, c));
            }
        for (int i = 0; i < 2000000; i++) {           /* and beyond it, over the contract */
            int32_t a = (int32_t)(next() % ((1u << 31) - 1u)) - ((1 << 30) - 1);
            int16_t c = (int16_t)((int32_t)(next() % 32769u) - 16384);
            CHECK(mamr_mul_q14_small(a, c) == mul_q14_plain(a, c));
        }
        static const int32_t edge_a[] = {0, 1, -1, 16383, -16384, 32767, -32768, 32768, -32769,
                                         65535, -65536,
                                         (1 << 30) - 1, -(1 << 30) + 1};
        static const int16_t edge_c[] = {0, 1, -1, 16384, -16384, 12345};
        for (unsigned i = 0; i < sizeof edge_a / sizeof edge_a[0]; i++)
            for (unsigned j = 0; j < sizeof edge_c / sizeof edge_c[0]; j++)
                CHECK(mamr_mul_q14(edge_a[i], edge_c[j]) == mul_q14_plain(edge_a[i], edge_c[j]));
        for (int i = 0; i < 20000000; i++) {          /* div_sat16: raw_rate's n and dt ranges */
            uint32_t u = next();
            int32_t n = u == 0x80000000u ? 0 : (int32_t)u;
            uint32_t d = 1u + next() % ((i & 1) ? 40000u : 2147483647u);
            CHECK(mamr_div_sat16(n, d) == sat16((int64_t)n / (int64_t)d));
        }
        for (int32_t k = -3; k <= 3; k++)              /* quotients at the saturation edges */
            for (uint32_t d = 1; d < 3000u; d += 7) {
                int64_t n1 = 32768LL * d + k, n2 = -32769LL * d + k;
                if (n1 <= INT32_MAX) CHECK(mamr_div_sat16((int32_t)n1, d) == sat16(n1 / (int64_t)d));
                if (n2 >= -INT32_MAX) CHECK(mamr_div_sat16((int32_t)n2, d) == sat16(n2 / (int64_t)d));
            }
        for (int i = 0; i < 20000000; i++) {          /* gain_q18: the tracker's rate gain */
            int32_t b = (int32_t)(next() % ((i % 7) ? 16385u : 65536u));
            int32_t r = (int32_t)(next() >> (next() % 32));
            if (next() & 1u) r = -r;
            if (i % 1000 == 0) r = INT32_MIN;
            uint32_t d = 1u + next() % ((i & 1) ? 65535u : (1u << (1 + next() % 16)));
            int64_t want = (int64_t)b * r * 15625 / ((int64_t)d << 18);
            int64_t cap = want > MAMR_GAIN_Q18_CAP ? MAMR_GAIN_Q18_CAP
                        : want < -MAMR_GAIN_Q18_CAP ? -MAMR_GAIN_Q18_CAP : want;
            int32_t q = 0x7EADBEEF;
            if (mamr_gain_q18(b, r, d, &q)) {
                fast++;
                CHECK(q == cap);
            } else {
                CHECK(q == 0x7EADBEEF);
            }
        }
        CHECK(fast > 10000000u);                        /* the fast path is the usual one */
        for (int i = 0; i < 20000000; i++) {          /* gain_q18_wide: every case, 64-bit-free */
            uint16_t b = (uint16_t)((i % 5) ? next() % 16385u : next());
            int32_t r = (int32_t)(next() >> (next() % 32));
            if (next() & 1u) r = -r;
            if (i % 1000 == 0) r = INT32_MIN;
            if (i % 1000 == 1) r = INT32_MAX;
            uint32_t d = (i % 3 == 0) ? 1u + next() % 500000u  /* the tracker's dt range */
                       : (i % 3 == 1) ? 1u + (next() >> (1 + next() % 31))
                       : 1u + next() % 0x7FFFFFFEu;
            int64_t want = (int64_t)b * r * 15625 / ((int64_t)d << 18);
            int64_t cap = want > MAMR_GAIN_Q18_CAP ? MAMR_GAIN_Q18_CAP
                        : want < -MAMR_GAIN_Q18_CAP ? -MAMR_GAIN_Q18_CAP : want;
            CHECK(mamr_gain_q18_wide(b, r, d) == cap);
        }
        for (uint32_t d = 1; d < 3000u; d++)           /* quotients at the cap's edge */
            for (int32_t k = -2; k <= 2; k++) {
                /* b = 16384 and |r| around where the quotient reaches the cap */
                int64_t r64 = (((int64_t)MAMR_GAIN_Q18_CAP * d + k) << 18) / (16384LL * 15625);
                for (int64_t rr = r64 - 1; rr <= r64 + 1; rr++) {
                    if (rr > INT32_MAX) continue;
                    int64_t want = 16384LL * rr * 15625 / ((int64_t)d << 18);
                    int64_t cap = want > MAMR_GAIN_Q18_CAP ? MAMR_GAIN_Q18_CAP : want;
                    CHECK(mamr_gain_q18_wide(16384u, (int32_t)rr, d) == cap);
                    CHECK(mamr_gain_q18_wide(16384u, (int32_t)-rr, d) == -cap);
                }
            }
        printf("%lu mismatches\n", bad);
        return bad != 0;
    }
""")


def test_integer_shortcuts_equal_the_plain_arithmetic(tmp_path):
    src = tmp_path / "check.c"
    src.write_text(CHECKER)
    exe = tmp_path / "check"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{CORE}",
                    f"-I{INCLUDE}", str(src), str(CORE / "mamr_frame.c"), "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout


# ---------------------------------------------------------------- the port seams, on the AVR
# Each seam check builds one source twice for the AVR (the AVR form and the portable C, told
# apart by -D flags), links both with a main program that runs them against each other and
# sends (mismatches, cases checked) as two little-endian uint32 over the UART (SEAM_IO), and
# runs it.
SEAM_IO = textwrap.dedent(r"""
    #include <avr/interrupt.h>
    #include <avr/io.h>
    #include <avr/sleep.h>
    #include <stdint.h>
    static void put(uint8_t b) { while (!(UCSR0A & _BV(UDRE0))) {} UDR0 = b; }
    /* TX at 1 MBd (U2X, UBRR 0): the PIL board reads what comes. */
    static void seam_begin(void)
    {
        UBRR0H = 0; UBRR0L = 0; UCSR0A = _BV(U2X0);
        UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); UCSR0B = _BV(TXEN0);
    }
    /* Send the two counts, let the last byte leave, and stop the CPU (the board sees "done"). */
    static void seam_report(uint32_t bad, uint32_t checked)
    {
        for (uint8_t k = 0; k < 4; k++) put((uint8_t)(bad >> (8 * k)));
        for (uint8_t k = 0; k < 4; k++) put((uint8_t)(checked >> (8 * k)));
        put('\n'); put('\n');
        while (!(UCSR0A & _BV(UDRE0))) {}
        cli(); set_sleep_mode(SLEEP_MODE_PWR_DOWN); sleep_enable(); sleep_cpu();
        for (;;) {}
    }
""")


def _build_seam_check(tmp_path, name: str, main: str, source, variants) -> tuple[Path, list[str]]:
    """-> (ELF, the two objects); ``source`` is a Path or C text, ``variants`` two
    (suffix, -D flags) pairs."""
    if isinstance(source, str):
        (tmp_path / f"{name}_check.c").write_text(source)
        source = tmp_path / f"{name}_check.c"
    (tmp_path / f"{name}_main.c").write_text(SEAM_IO + main)
    flags = [*AVR_PROGRAM_FLAGS, f"-I{CORE}", f"-I{INCLUDE}"]
    objs = []
    for suffix, defs in variants:
        obj = tmp_path / f"{name}_{suffix}.o"
        subprocess.run(["avr-gcc", *flags, *defs, "-c", str(source), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        objs.append(str(obj))
    elf = tmp_path / f"{name}.elf"
    subprocess.run(["avr-gcc", *flags, str(tmp_path / f"{name}_main.c"), *objs, "-o", str(elf)],
                   check=True, capture_output=True, text=True)
    return elf, objs


def _run_seam_check(elf: Path, max_cycles: int) -> tuple[int, int]:
    """Run a seam check's ELF to its end on the PIL board -> (mismatches, cases checked)."""
    from mamr_host.pil import PilBoard

    with PilBoard(elf, pca9685_addr=None) as board:
        while not board.halted and board.cycle < max_cycles:
            board.run_cycles(5_000_000)
        assert board.state == "done"
        out = board.read()
    return int.from_bytes(out[0:4], "little"), int.from_bytes(out[4:8], "little")


# ---------------------------------------------------------------- the lookup's port seam
# mamr_lut_port.h: on the AVR inline MUL / MULSU / LPM, elsewhere portable C. Both are built for
# the AVR here (the C with MAMR_LUT_PORTABLE) and compared on every byte pair and every knot and
# entry pair of a flash table, on the simulated CPU; the mismatch count comes back over the UART.
PORT_CHECK = textwrap.dedent(r"""
    #include <avr/interrupt.h>
    #include <avr/io.h>
    #include <avr/sleep.h>
    #include "mamr_lut_port.h"

    #ifdef MAMR_LUT_PORTABLE
    #define NAME(x) c_##x
    #else
    #define NAME(x) asm_##x
    #endif
    uint16_t NAME(uu)(uint8_t a, uint8_t b) { return mamr_mul_u8u8(a, b); }
    int16_t NAME(su)(int8_t a, uint8_t b) { return mamr_mul_s8u8(a, b); }
    uint16_t NAME(pair)(const int8_t *p) { return mamr_pgm_read_pair(p); }
    uint32_t NAME(knot)(const uint16_t *p) { return mamr_pgm_read_knot(p); }
""")
PORT_MAIN = textwrap.dedent(r"""
    #include <avr/interrupt.h>
    #include <avr/io.h>
    #include <avr/pgmspace.h>
    #include <avr/sleep.h>
    #include <stdint.h>
    uint16_t c_uu(uint8_t, uint8_t), asm_uu(uint8_t, uint8_t);
    int16_t c_su(int8_t, uint8_t), asm_su(int8_t, uint8_t);
    uint16_t c_pair(const int8_t *), asm_pair(const int8_t *);
    uint32_t c_knot(const uint16_t *), asm_knot(const uint16_t *);
    static const int8_t bytes[64] PROGMEM = {
        0, 1, -1, 127, -128, 5, -7, 99, -100, 64, -64, 3, 2, -2, 126, -127,
        40, -41, 42, -43, 44, -45, 46, -47, 48, -49, 50, -51, 52, -53, 54, -55,
        1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16,
        -1, -2, -3, -4, -5, -6, -7, -8, -9, -10, -11, -12, -13, -14, -15, -16};
    static const uint16_t words[16] PROGMEM = {
        0, 1, 255, 256, 257, 4095, 4096, 65535, 65280, 511, 512, 1000, 2175, 2176, 30000, 12345};
    int main(void)
    {
        seam_begin();
        uint32_t bad = 0, checked = 0;
        for (uint16_t a = 0; a < 256; a++)
            for (uint16_t b = 0; b < 256; b++) {
                bad += asm_uu((uint8_t)a, (uint8_t)b) != c_uu((uint8_t)a, (uint8_t)b);
                bad += asm_su((int8_t)a, (uint8_t)b) != c_su((int8_t)a, (uint8_t)b);
                checked += 2;
            }
        for (uint8_t i = 0; i < 63; i++, checked++) bad += asm_pair(&bytes[i]) != c_pair(&bytes[i]);
        for (uint8_t i = 0; i < 15; i++, checked++) bad += asm_knot(&words[i]) != c_knot(&words[i]);
        seam_report(bad, checked);
    }
""")


def test_lookup_port_seam_asm_equals_portable_c_on_the_avr(harness, tmp_path):
    elf, _objs = _build_seam_check(tmp_path, "port", PORT_MAIN, PORT_CHECK,
                                   (("asm", []), ("c", ["-DMAMR_LUT_PORTABLE"])))
    disasm = subprocess.run(["avr-objdump", "-d", str(elf)], check=True, capture_output=True, text=True).stdout
    asm_uu = disasm.split("<asm_uu>:")[1].split("\n\n")[0]
    assert "mul\t" in asm_uu and "__mul" not in asm_uu  # the AVR side really is the instruction
    bad, checked = _run_seam_check(elf, 200_000_000)
    assert checked == 2 * 65536 + 63 + 15
    assert bad == 0, f"{bad} of {checked} results differ between the AVR assembly and the C"


# ---------------------------------------------------------------- the CRC's port seam
# mamr_crc_port.h: on the AVR a flash table and an assembly loop, elsewhere the portable fold.
# Both are built for the AVR (the fold with MAMR_CRC_PORTABLE, its symbols renamed) and run
# against each other on the simulated CPU: one byte from every register value (the step only
# depends on (high byte ^ data, low byte), so this is exhaustive), and whole buffers of every
# length 0..300 (the loop runs in chunks of at most 255 bytes); and the frame encoder, whose one
# pass does the CRC and finds COBS's zeros, frame for frame on bodies of every length, from no
# zeros to all zeros, with ids and seqs that are zero or hold one.
CRC_RENAME = ["-Dmamr_crc16=c_crc16", "-Dmamr_crc16_update=c_crc16_update",
              "-Dmamr_frame_encode=c_frame_encode", "-Dmamr_frame_rx_byte=c_frame_rx_byte",
              "-Dmamr_frame_rx_reset=c_frame_rx_reset"]
CRC_MAIN = textwrap.dedent(r"""
    #include <avr/interrupt.h>
    #include <avr/io.h>
    #include <avr/sleep.h>
    #include "mamr_frame.h"
    uint16_t c_crc16(const uint8_t *, uint16_t);
    uint16_t c_crc16_update(uint16_t, uint8_t);
    uint16_t c_frame_encode(uint8_t *, uint16_t, uint8_t, uint16_t, const uint8_t *, uint8_t);
    static uint8_t buf[300];
    static uint16_t zero_crcs;
    int main(void)
    {
        seam_begin();
        uint32_t bad = 0, checked = 0;
        uint16_t c = 0;
        do {
            bad += mamr_crc16_update(c, 0x5A) != c_crc16_update(c, 0x5A);
            checked++;
        } while (++c != 0);
        uint16_t s = 12345;
        for (uint16_t i = 0; i < sizeof buf; i++) { s = (uint16_t)(s * 25173u + 13849u); buf[i] = (uint8_t)(s >> 8); }
        for (uint16_t n = 0; n <= sizeof buf; n++, checked++) bad += mamr_crc16(buf, n) != c_crc16(buf, n);
        /* The encoder's CRC and COBS pass: bodies of every length, zeros from none to all (and
         * so CRC bytes that are zero too), against the portable encoder, byte for byte. */
        static uint8_t body[MAMR_FRAME_HEADER_LEN + MAMR_FRAME_MAX_BODY], a[MAMR_FRAME_MAX_PAYLOAD + 2], b[sizeof a];
        for (uint8_t round = 0; round < 4 * 9; round++)
            for (uint8_t len = 0; len <= MAMR_FRAME_MAX_BODY; len++, checked++) {
                uint8_t density = round % 9u;
                for (uint8_t i = 0; i < len; i++) {
                    s = (uint16_t)(s * 25173u + 13849u);
                    body[MAMR_FRAME_HEADER_LEN + i] = (uint8_t)(s >> 8) % 8u < density ? 0u : (uint8_t)s;
                }
                s = (uint16_t)(s * 25173u + 13849u);
                uint8_t id = (uint8_t)(density & 1u ? 0u : s);
                uint16_t seq = (uint16_t)(density & 2u ? s & 0xFF00u : s);
                uint8_t *in = body + MAMR_FRAME_HEADER_LEN;
                uint16_t na = mamr_frame_encode(a, sizeof a, id, seq, in, len);
                uint16_t nb = c_frame_encode(b, sizeof b, id, seq, in, len);
                uint8_t differ = na != nb || na == 0;
                for (uint16_t i = 0; i < na && !differ; i++) differ = a[i] != b[i];
                bad += differ;
                body[0] = id;
                body[1] = (uint8_t)seq;
                body[2] = (uint8_t)(seq >> 8);
                uint16_t crc = c_crc16(body, (uint16_t)(MAMR_FRAME_HEADER_LEN + len));
                zero_crcs += (uint8_t)crc == 0 || (uint8_t)(crc >> 8) == 0;
            }
        bad += zero_crcs < 4; /* the cases above must include zero CRC bytes */
        seam_report(bad, checked);
    }
""")


def test_crc_port_seam_table_and_asm_equal_the_portable_fold_on_the_avr(harness, tmp_path):
    elf, _objs = _build_seam_check(tmp_path, "crc", CRC_MAIN, CORE / "mamr_frame.c",
                                   (("table", []), ("fold", ["-DMAMR_CRC_PORTABLE", *CRC_RENAME])))
    symbols = subprocess.run(["avr-nm", str(elf)], check=True, capture_output=True, text=True).stdout
    table = next(int(line.split()[0], 16) for line in symbols.splitlines() if line.endswith(" mamr_crc16_table"))
    assert table % 256 == 0  # the assembly loop indexes it with one register
    bad, checked = _run_seam_check(elf, 400_000_000)
    max_body = int(re.search(r"#define MAMR_FRAME_MAX_BODY (\d+)u", PROTOCOL_H.read_text()).group(1))
    assert checked == 65536 + 301 + 4 * 9 * (max_body + 1)
    assert bad == 0, f"{bad} of {checked} CRCs or frames differ between the AVR table and the portable fold"


# ---------------------------------------------------------------- the division's port seam
# mamr_fix.h: mamr_udiv16_step (the tracker's rate gain, mamr_div_sat16) is assembly on the AVR
# and C elsewhere. Both are built for the AVR (the C with MAMR_FIX_PORTABLE) and run against
# each other on the simulated CPU: every divisor's edges and seeded random operands, and the
# whole rate gain (mamr_gain_q18) on top of each; and the wide gain (mamr_gain_q18_wide, no
# 64-bit arithmetic) against libgcc's 64-bit division on the AVR itself.
DIV_CHECK = textwrap.dedent(r"""
    #include "mamr_fix.h"
    uint16_t DIV(uint32_t x, uint16_t d) { return mamr_udiv16_step(x, d); }
    int32_t GAIN(int32_t b, int32_t r, uint32_t d)
    {
        int32_t q = 0x7EADBEEF;
        return mamr_gain_q18(b, r, d, &q) ? q : 0x7EADBEEF;
    }
""")
DIV_MAIN = textwrap.dedent(r"""
    #include <avr/interrupt.h>
    #include <avr/io.h>
    #include <avr/sleep.h>
    #include <stdint.h>
    #include "mamr_fix.h"
    uint16_t asm_div(uint32_t, uint16_t), c_div(uint32_t, uint16_t);
    int32_t asm_gain(int32_t, int32_t, uint32_t), c_gain(int32_t, int32_t, uint32_t);
    static uint32_t rng = 2463534242u;
    static uint32_t next(void) { rng ^= rng << 13; rng ^= rng >> 17; rng ^= rng << 5; return rng; }
    int main(void)
    {
        seam_begin();
        uint32_t bad = 0, checked = 0;
        for (uint32_t d = 1; d < 65536u; d += 257u) {     /* each divisor's edges */
            uint32_t xs[4] = {0, ((d - 1) << 16) | 0xFFFFu, (d - 1) << 16, d * 3u};
            for (uint8_t k = 0; k < 4; k++, checked++) bad += asm_div(xs[k], (uint16_t)d) != c_div(xs[k], (uint16_t)d);
        }
        for (uint16_t i = 0; i < 20000; i++, checked++) {  /* random operands, quotient < 2^16 */
            uint16_t d = (uint16_t)(1u + next() % 65535u);
            uint32_t x = ((next() % d) << 16) | (next() & 0xFFFFu);
            bad += asm_div(x, d) != c_div(x, d);
        }
        for (uint16_t i = 0; i < 5000; i++, checked++) {   /* the rate gain on top */
            int32_t b = (int32_t)(next() % 16385u), r = (int32_t)(next() >> (next() % 32));
            uint32_t d = 1u + next() % 65535u;
            bad += asm_gain(b, (i & 1) ? r : -r, d) != c_gain(b, (i & 1) ? r : -r, d);
        }
        for (uint16_t i = 0; i < 3000; i++, checked++) {   /* the wide gain against libgcc's 64 bits */
            uint16_t b = (uint16_t)(next() % 16385u);
            int32_t r = (int32_t)(next() >> (next() % 32));
            uint32_t d = 1u + next() % ((i & 1) ? 500000u : 70000u);
            if (i & 2) r = -r;
            int64_t want = (int64_t)b * r * 15625 / ((int64_t)d << 18);
            want = want > MAMR_GAIN_Q18_CAP ? MAMR_GAIN_Q18_CAP : want < -MAMR_GAIN_Q18_CAP ? -MAMR_GAIN_Q18_CAP : want;
            bad += mamr_gain_q18_wide(b, r, d) != (int32_t)want;
        }
        seam_report(bad, checked);
    }
""")


def test_division_port_seam_asm_equals_portable_c_on_the_avr(harness, tmp_path):
    elf, objs = _build_seam_check(
        tmp_path, "div", DIV_MAIN, DIV_CHECK,
        [(n, [*defs, f"-DDIV={n}_div", f"-DGAIN={n}_gain"])
         for n, defs in (("asm", []), ("c", ["-DMAMR_FIX_PORTABLE"]))])
    code = [subprocess.run(["avr-objdump", "-d", o], check=True, capture_output=True, text=True)
            .stdout.split("<mamr_udiv16_step>:")[1].split("\n\n")[0] for o in objs]
    assert code[0] != code[1]  # the two sides really are two implementations
    bad, checked = _run_seam_check(elf, 400_000_000)
    assert checked == 4 * 255 + 20000 + 5000 + 3000
    assert bad == 0, f"{bad} of {checked} results differ between the AVR assembly and the C"
