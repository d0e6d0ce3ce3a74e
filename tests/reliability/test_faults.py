"""Fault injection in SIL (and PIL): each test is one fault with its named expectation.

The scenarios are ``full_parking`` (and an aligned start for the dead-zone case), cut short:
they are about what the robot does when something breaks, not about converging, so they assert
safety properties (SAFE within timeout_ms + one control period, nothing moves afterwards, nothing
acted on that should not be, counters and telemetry saying what happened). The measurements live
in mamr_host.reliability.faults, shared with scripts/safety_figures.py (the table in docs/safety.md).
"""

from __future__ import annotations

import math
import shutil

from mamr_host.reliability import faults as F
import pytest
from mamr_host import protocol
from mamr_host.commands.sim import write_log
from mamr_host.runlog import events, read_run_log, sample_rows
from mamr_host.reliability.harness import MODE, Wire, is_halt, is_off, pose_fields

TIMEOUT = F.timeout_s()
PERIOD = F.PERIOD


def assert_safe_in_time(facts: dict) -> None:
    """SAFE came after timeout_ms without a good pose, at the first poll after it, and held."""
    assert facts["safe"], "never went SAFE"
    assert TIMEOUT < facts["safe_after_s"] <= TIMEOUT + PERIOD + 1e-6, facts["safe_after_s"]
    assert facts["stayed_safe"], "left SAFE without a START"
    assert facts["halted"], "drive on or a brake off while SAFE"
    assert facts["moved_after_m"] < 1e-3, "the robot kept moving after SAFE"


# --- mocap dropouts ---------------------------------------------------------------------------

def test_dropout_50ms_rides_through_without_safe():
    f = F.measure_dropout(0.050)
    assert not f["safe"]
    assert "SAFE" not in f["modes"] and "STOPPED" not in f["modes"]
    # The lost frames went out as invalid and each was counted, not acted on.
    assert f["invalid_sent"] == f["pose_rejects"] == 5


def test_dropout_500ms_goes_safe_within_timeout_and_stays_halted_until_start(tmp_path):
    f = F.measure_dropout(0.500)
    assert_safe_in_time(f)
    # Poses came back after the dropout: the robot reports SAFE in every step, not ALIGN.
    assert f["telemetry_modes_after"] == [MODE["SAFE"]]
    assert f["pose_rejects"] == f["invalid_sent"] == 50
    # The run log says so: every row from the timeout on is SAFE with the brakes on.
    log = tmp_path / "run.csv"
    write_log(f["result"], str(log), ["sim", "--scenario", "full_parking"])
    _meta, rows = read_run_log(log)
    assert ("mode ALIGN -> SAFE" in [e for _t, e in events(rows)])  # the log's events say it too
    rows = sample_rows(rows)
    safe_rows = rows["mode"] == "SAFE"
    assert safe_rows.any() and rows["t"][safe_rows][0] == pytest.approx(f["t_safe"])
    assert all(rows["mode"][rows["t"] >= f["t_safe"]] == "SAFE")


def test_dropout_forever_goes_safe_and_runs_no_step():
    f = F.measure_dropout(math.inf)
    assert_safe_in_time(f)
    assert f["telemetry_modes_after"] == []  # invalid poses never run a control step


def test_pose_stream_silent_forever_goes_safe():
    """Nothing arrives at all (network down, the cable pulled): the firmware's own timeout."""
    f = F.measure_silence()
    assert_safe_in_time(f)
    assert f["telemetry_after"] == 0


def test_after_safe_only_start_rearms():
    w = Wire()
    w.send("START", 0)
    for k in range(1, 6):
        w.send("POSE", k * 10_000, **pose_fields(k * 10_000, 0.0, 0.3, 10.0))
    assert w.outputs().drive_mN != 0
    w.poll(50_000 + w.param("timeout_ms") * 1000 + 1)
    assert w.outputs().mode == MODE["SAFE"] and is_halt(w.outputs())
    # Good poses again: steps run and report SAFE, the robot stays halted.
    t0 = w.now_us
    for k in range(1, 6):
        frames = w.send("POSE", t0 + k * 10_000, **pose_fields(10**6 + k * 10_000, 0.0, 0.3))
        assert [f.fields["mode"] for f in frames if f.name == "TELEMETRY"] == [MODE["SAFE"]]
        assert is_halt(w.outputs())
    # START re-arms; nothing moves until the next pose has run a step.
    w.send("START", t0 + 60_000)
    assert w.outputs().mode == MODE["ALIGN"] and is_off(w.outputs())
    w.send("POSE", t0 + 70_000, **pose_fields(2 * 10**6, 0.0, 0.3, 10.0))
    assert w.outputs().drive_mN != 0


# --- latency, duplicates, reordering ----------------------------------------------------------

def test_latency_spike_shorter_than_timeout_rides_through():
    f = F.measure_latency_spike(0.150)
    assert not f["safe"] and "SAFE" not in f["modes"]
    # The held frames arrive in a burst, in order, and every one of them runs a step.
    assert f["delivered"] == f["poses"] == f["steps"] and f["pose_rejects"] == 0


def test_latency_spike_longer_than_timeout_goes_safe():
    f = F.measure_latency_spike(0.400)
    assert_safe_in_time(f)  # the late burst does not re-arm the robot


def test_duplicated_poses_are_rejected_and_change_nothing():
    f = F.measure_duplicates()
    assert f["identical_to_clean_run"]
    assert f["steps"] == f["poses"]
    # Every copy failed the monotonic timestamp rule; the last copy is rejected after the last
    # TELEMETRY, so its count is not reported.
    assert f["pose_rejects"] == f["sent"] - f["steps"] - 1


def test_reordered_poses_older_one_rejected_robot_keeps_driving():
    f = F.measure_reordered()
    assert "SAFE" not in f["modes"] and "STOPPED" not in f["modes"]
    assert f["steps"] == f["sent"] // 2
    assert f["pose_rejects"] == f["sent"] - f["steps"] - 1


# --- the link ---------------------------------------------------------------------------------

def test_bit_flips_both_directions_never_acted_on_and_counted_exactly():
    f = F.measure_bit_flips(rate=1e-3, n_poses=3000)
    assert f["frames_hit"] > 300  # the rate really damages frames (~17 % of POSE frames)
    # To the robot: every damaged frame is counted exactly as the host's decoder counts it,
    # no damaged pose runs a step, and every intact one does.
    assert f["firmware_crc_errors"] == f["oracle_crc_errors"]
    assert f["firmware_framing_errors"] == f["oracle_framing_errors"]
    assert f["firmware_rejected"] > 0
    assert f["acted_on_damaged"] == 0 and f["intact_not_acted_on"] == 0
    assert f["telemetry_wrong_time"] == 0
    # Back to the host: damaged telemetry is dropped and counted, never misread.
    assert f["host_accepted_damaged"] == 0 and f["host_rejected"] > 0
    # A compact TELEMETRY after a lost full one carries the older counters forward (stale
    # until the next full one): that happens at this rate, and only after a lost full one.
    assert f["host_stale_carried"] > 0 and f["host_stale_carried_unexplained"] == 0
    assert f["telemetry_received"] < f["telemetry_sent"]
    # Losses are scattered: no timeout. (The poses stand still, so after stall_ms the
    # no-progress watchdog halts the driven robot, as it should: HALTED, not SAFE.)
    assert f["modes"] in (["ALIGN"], ["ALIGN", "HALTED"])


# --- bad values from the source ---------------------------------------------------------------

@pytest.mark.parametrize("field,value", [("x", math.nan), ("y", math.inf), ("theta", -math.inf),
                                         ("theta", math.nan), ("x", 150.0), ("y", -100.001)])
def test_nan_inf_out_of_range_poses_sent_invalid_never_acted_on(field, value):
    f = F.measure_bad_values(field, value, every=7)
    assert f["corrupted"] == f["sent_invalid"] == f["pose_rejects"] == 100
    assert f["acted_on"] == 0
    assert "SAFE" not in f["modes"]  # one bad frame in seven is not a dropout


def test_a_burst_of_nan_poses_is_a_dropout():
    assert_safe_in_time(F.measure_bad_value_burst(0.500))


# --- actuators --------------------------------------------------------------------------------

@pytest.mark.parametrize("which,stuck_on", [(1, True), (1, False), (2, True), (2, False)])
def test_stuck_brake_is_not_detected_but_never_parks_falsely_and_stop_halts(which, stuck_on):
    """The firmware has no brake feedback, so a stuck brake goes unnoticed: the robot keeps
    trying (no SAFE: poses keep coming), it never claims PARKED away from the goal, and the
    operator's STOP halts it. Detecting it needs a no-progress watchdog (docs/safety.md)."""
    f = F.measure_stuck_brake(which, stuck_on)
    assert "SAFE" not in f["modes_before_stop"]
    assert f["false_park_rows"] == 0
    assert f["final_mode"] == "STOPPED" and f["halted_after_stop"]
    assert f["moved_2s_after_stop_m"] < 1e-3


def test_motor_within_configured_dead_zone_parks():
    """The control case: drive_min_mN above the motor's dead zone parks at the goal."""
    f = F.measure_dead_zone(stiction_n=2.0, drive_min_mn=3000)
    assert f["parked"] and f["final_mode"] == "PARKED", f["summary"]
    assert abs(f["e_x_final_m"]) <= protocol.param_by_name("tol_x_um").default / 1e6


def test_motor_dead_zone_larger_than_configured_is_pushed_through_by_the_speed_loop():
    """The same too-large dead zone with the default drive speed loop: the robot lags its
    reference path, the loop adds force until it moves, and it parks at the goal."""
    f = F.measure_dead_zone(stiction_n=3.5, drive_min_mn=3000)
    assert f["reached_approach"] and f["parked"] and f["final_mode"] == "PARKED", f["summary"]
    assert abs(f["e_x_final_m"]) <= protocol.param_by_name("tol_x_um").default / 1e6
    assert not f["safe"]


def test_motor_dead_zone_larger_than_configured_stalls_in_approach():
    """A dead zone above drive_min_mN with the speed loop off (the sequence's fixed forces):
    the robot stalls where kp * e_x falls to the dead zone, in APPROACH_X, short of the goal;
    stall_ms later the no-progress watchdog halts it in HALTED (NO_PROGRESS). Not SAFE (poses
    keep coming), never a false PARKED; the log shows e_x frozen. Remedy: calibrate
    drive_min_mN above the dead zone, or keep the speed loop on."""
    f = F.measure_dead_zone(stiction_n=3.5, drive_min_mn=3000, speed_gain=0)
    assert f["reached_approach"] and f["final_mode"] == "HALTED"
    assert f["summary"]["halt_reason"] == "NO_PROGRESS"
    assert not f["parked"] and not f["safe"]
    assert f["e_x_final_m"] == pytest.approx(3.5 / 10.0, abs=0.02)  # stiction / kp_x
    assert f["moved_last_5s_m"] < 0.01


# --- EEPROM corrupted between runs ------------------------------------------------------------

@pytest.mark.parametrize("kind", F.CORRUPTION_KINDS)
def test_corrupt_eeprom_boots_defaults_and_info_says_why(kind):
    f = F.measure_eeprom(kind)
    assert f["status"] == f["expected"]
    assert f["defaults_loaded"] and f["mode"] == "IDLE" and f["outputs_off"]


def test_run_from_a_corrupt_eeprom_is_a_run_from_defaults():
    assert F.measure_eeprom_run()["identical_to_blank_eeprom_run"]


# --- PIL: the real AVR image in simavr --------------------------------------------------------

def _pil_or_skip():
    from mamr_host.pil.build import SIMAVR_INCLUDE

    if not shutil.which("avr-gcc") or not (SIMAVR_INCLUDE / "sim_avr.h").is_file():
        pytest.skip("PIL needs avr-gcc and simavr (gcc-avr, avr-libc, libsimavr-dev)")


def test_pil_silent_500ms_goes_safe_within_timeout():
    """On the AVR image: no frame for 500 ms -> both brake pins high at the first poll after
    timeout_ms, and the telemetry after the gap says SAFE."""
    _pil_or_skip()
    import numpy as np
    from mamr_host.sil import closed_loop
    from mamr_host.reliability.harness import silent_between

    d = F.Delivered(silent_between(1.0, 1.5))
    result = closed_loop.run(F.SCENARIO, "pil", duration=2.0, pose_filter=d)
    rows = result.rows
    both = (rows["brake1"] == 1) & (rows["brake2"] == 1) & (rows["t"] >= 1.0)
    i = int(np.flatnonzero(both)[0])
    assert TIMEOUT < rows["t"][i] - d.last_valid_before(rows["t"][i]) <= TIMEOUT + PERIOD + 1e-6
    assert np.all(rows["brake1"][i:] == 1) and np.all(rows["brake2"][i:] == 1)
    assert {t.mode for t in result.telemetry if t.t > 1.5} == {"SAFE"}


def test_pil_dropout_500ms_invalid_frames_goes_safe_within_timeout():
    """The same rule with the mocap still sending, as invalid frames (a lost body); this also
    keeps the PIL engine's clock honest when a POSE gets no answer."""
    _pil_or_skip()
    f = F.measure_pil_dropout(0.5, t_fault=1.0, duration=2.0)
    assert f["safe"] and f["brakes_held"]
    assert f["telemetry_modes_after"] == ["SAFE"]
    assert TIMEOUT < f["safe_after_s"] <= TIMEOUT + PERIOD + 1e-6, f["safe_after_s"]


# --- PIL: board faults (the shield, the bus, resets, the watchdog, EEPROM) --------------------
# The AVR image with the fault injected at the board, each outcome read on the pins, on the
# motor driver's inputs (PCA9685 registers and OE) and in TELEMETRY / INFO. docs/safety.md,
# "Board faults", lists them. uno_oe is the protected build (OE wire, docs/hardware.md); uno
# is the shield as sold, whose PCA9685 keeps its duty whenever the MCU cannot write it.

@pytest.fixture(scope="module")
def images():
    from board_faults import build_images, skip_without_pil

    skip_without_pil()
    return build_images()


@pytest.fixture
def robot(images):
    from board_faults import BoardRun

    made = []

    def make(env: str = "uno_oe", **kw):
        made.append(BoardRun(images[env], env, **kw))
        return made[-1]

    yield make
    for r in made:
        r.close()


@pytest.mark.parametrize("env", ["uno_oe", "uno"])
def test_pil_reset_mid_align_drive_off_from_the_reset_on(robot, env):
    """The reset pin (DTR, the button) mid-ALIGN: with the OE wire the motor gets nothing from
    the reset's first cycle on; without it the PCA9685 keeps the duty until setup() puts it to
    sleep (here at once; on a UNO after Optiboot's ~1.4 s), and INFO says NONE."""
    from board_faults import CYCLES_PER_MS, MODE, RESET

    r = robot(env)
    r.align()
    t_reset = r.board.cycle
    r.board.reset(RESET["EXTERNAL"])
    r.link.step(50_000)
    tl = r.timeline()
    after = [(c, p) for c, p in tl if c > t_reset]
    if env == "uno_oe":
        from mamr_host.pil.hal import duty_between

        assert duty_between(tl, t_reset, r.board.cycle) == {0}
    else:
        # the duty the chip held ran on until the firmware's first bus write
        assert after and after[0][1] == 0 and all(p == 0 for _c, p in after)
        assert after[0][0] - t_reset < 3 * CYCLES_PER_MS
    assert r.channels_off() and r.drive.permil() == 0
    assert r.brakes() == (0, 0)                     # an external reset is not a fault: IDLE
    info = r.info()
    assert info["reset_flags"] == RESET["EXTERNAL"] and info["faults"] == 0
    assert info["mode"] == MODE["IDLE"]
    assert info["protection"] == protocol.enum_value("PROTECTION",
                                                     "PCA_OE" if env == "uno_oe" else "NONE")
    assert r.pose()["drive_mN"] == 0


@pytest.mark.parametrize("env", ["uno_oe", "uno"])
def test_pil_shield_vanishing_mid_run_latches_a_drive_fault(robot, env):
    """The shield stops answering mid-ALIGN (wire off, chip still powered): the next write
    fails, the robot halts (SAFE, both brakes on), OE cuts the outputs at once, the firmware
    keeps trying to write every channel off, START and CLEAR_FAULTS are refused until it
    answers again; then the drive is off on the chip and only CLEAR_FAULTS re-arms START."""
    from board_faults import CYCLES_PER_MS, FAULT, MODE, NAK
    from mamr_host.pil.hal import duty_between

    r = robot(env)
    held = r.align()["drive_mN"]
    t_fault = r.board.cycle
    r.board.bus("gone")
    tel = [r.pose() for _ in range(12)]
    nacks = r.nacks_since(t_fault)
    assert nacks and nacks[0] - t_fault <= 60 * CYCLES_PER_MS   # the 50 ms check found it
    faulted = [t for t in tel if t and t["faults"] & FAULT["DRIVE"]]
    assert faulted and all(t["mode"] == MODE["SAFE"] and t["drive_mN"] == 0 for t in faulted)
    assert r.brakes() == (1, 1)
    tl = r.timeline()
    if env == "uno_oe":
        assert duty_between(tl, nacks[0] + CYCLES_PER_MS, r.board.cycle) == {0}
    else:
        assert held != 0 and r.drive.permil() != 0   # what the OE wire is for: the chip holds it
    # retried every 20 ms while it is gone
    span_ms = (r.board.cycle - nacks[0]) / CYCLES_PER_MS
    assert len(r.nacks_since(t_fault)) >= span_ms // 20 - 1
    assert r.answer("START") == ("NAK", NAK["FAULT"])
    assert r.answer("CLEAR_FAULTS") == ("NAK", NAK["FAULT"])
    r.board.bus("ok")
    r.link.step(40_000)
    assert r.channels_off() and r.drive.permil() == 0
    if env == "uno_oe":
        assert r.board.pin_level("D7") == 0               # outputs enabled again, all off
    assert r.info()["faults"] == FAULT["DRIVE"]         # latched until cleared
    assert r.answer("START") == ("NAK", NAK["FAULT"])
    assert r.answer("CLEAR_FAULTS") == ("ACK", None)
    assert r.answer("START") == ("ACK", None)


def test_pil_stuck_bus_is_clocked_free_and_the_drive_zeroed(robot):
    """A slave holds SDA low mid-ALIGN (it lost a clock mid-byte): the TWI times out, the
    firmware clocks SCL by hand until SDA is released (5 pulses here), sends a STOP, and the
    retry writes every channel off; BUS and DRIVE latched, bus_recoveries counted."""
    from board_faults import FAULT, MODE

    r = robot("uno")
    r.align()
    r.board.bus("stuck", 5)
    tel = [r.pose() for _ in range(8)]
    assert r.board.info()["scl_pulses"] == "5"            # exactly what the slave needed
    assert r.board.info()["bus"] == "ok"
    assert r.brakes() == (1, 1)
    assert tel[-1]["mode"] == MODE["SAFE"]
    assert tel[-1]["faults"] & (FAULT["DRIVE"] | FAULT["BUS"]) == FAULT["DRIVE"] | FAULT["BUS"]
    assert r.channels_off() and r.drive.permil() == 0
    info = r.info()
    assert info["bus_recoveries"] == 1
    assert r.answer("CLEAR_FAULTS") == ("ACK", None)
    assert r.info()["faults"] == 0


def test_pil_bus_stuck_for_ever_keeps_the_link_served(robot):
    """SDA never comes free: every retry costs one bounded TWI timeout and a bus clear, poses
    are still answered, the robot stays halted with DRIVE latched."""
    from board_faults import FAULT, MODE

    r = robot("uno_oe")
    r.align()
    r.board.bus("stuck", 0)
    tel = [r.pose() for _ in range(20)]
    assert sum(t is not None for t in tel[2:]) == len(tel) - 2
    assert all(t["mode"] == MODE["SAFE"] and t["faults"] & FAULT["DRIVE"] for t in tel[2:])
    assert r.brakes() == (1, 1) and r.board.pin_level("D7") == 1 and r.drive.permil() == 0
    assert r.board.history.lost == [] and r.board.history.resets == []


@pytest.mark.parametrize("interrupts", [True, False], ids=["interrupts-on", "interrupts-off"])
def test_pil_watchdog_reset_boots_halted_and_says_why(robot, interrupts):
    """The main loop stops coming round (a hang), with interrupts on or off (hung inside an ISR
    or a cli section): the watchdog, in reset mode, resets the MCU one time-out after the last
    loop pass (120 ms nominal; simavr's 128 kHz watchdog clock: 128 ms). With interrupts on the
    early stop (Timer1's heartbeat check) has put both brakes on and OE high 50-60 ms after that
    pass; with them off nothing runs until the reset. Either way the robot boots halted: brakes
    on, SAFE, RESET latched, INFO reset_flags WATCHDOG, START refused until CLEAR_FAULTS."""
    from board_faults import BRAKES, CYCLES_PER_MS, FAULT, MODE, NAK, OE_PIN, RESET
    from mamr_host.pil.hal import duty_between

    r = robot("uno_oe")
    r.align()
    t_hang = r.board.cycle
    r.board.hang(interrupts=interrupts)
    r.link.step(300_000)
    resets = r.board.history.resets
    assert len(resets) == 1
    assert 120 <= (resets[0] - t_hang) / CYCLES_PER_MS <= 130               # the reset
    before = [e for e in r.board.history.pins if t_hang < e.cycle < resets[0]]
    braked = [e.cycle for e in before if e.pin in BRAKES and e.level == 1]
    oe_high = [e.cycle for e in before if e.pin == OE_PIN and e.level == 1]
    if interrupts:
        assert braked and 48 <= (braked[0] - t_hang) / CYCLES_PER_MS <= 61  # the early stop
        assert oe_high and oe_high[0] <= braked[0]
        assert duty_between(r.timeline(), oe_high[0], r.board.cycle) == {0}
    else:
        assert before == []                                                 # nothing ran
        assert duty_between(r.timeline(), resets[0], r.board.cycle) == {0}
    assert r.brakes() == (1, 1)
    tel = r.pose()
    assert tel["mode"] == MODE["SAFE"] and tel["faults"] == FAULT["RESET"]
    info = r.info()
    assert info["reset_flags"] == RESET["WATCHDOG"]
    assert r.answer("START") == ("NAK", NAK["FAULT"])
    assert r.answer("CLEAR_FAULTS") == ("ACK", None)
    assert r.answer("START") == ("ACK", None)


def test_pil_watchdog_reset_is_recognised_when_the_bootloader_cleared_mcusr(robot):
    """Stock Optiboot clears MCUSR before the sketch runs: the mark the early stop left in RAM
    (before the reset) still says WATCHDOG, and the robot boots halted (here: the reset's MCUSR
    zeroed by hand right after the early stop, as the bootloader would). A hang with interrupts
    off leaves no mark: there the cause reads 0, unknown (docs/hardware.md)."""
    from board_faults import FAULT, RESET

    r = robot("uno")
    r.align()
    r.board.hang()
    r.link.step(80_000)                      # past the early stop, before the reset
    assert not r.board.history.resets
    r.board.reset(0x00)                      # a reset whose cause reads "unknown"
    r.link.step(20_000)
    assert r.info()["reset_flags"] == RESET["WATCHDOG"]
    assert r.brakes() == (1, 1) and r.info()["faults"] == FAULT["RESET"]


def test_pil_hang_with_interrupts_off_on_stock_optiboot_boots_idle_with_the_drive_off(robot):
    """What cannot be told apart: a hang with interrupts off leaves no mark (nothing ran), and
    stock Optiboot clears the WDRF of the reset that ends it, so the boot reads 0 (unknown), like
    the host opening the port. The safe thing still happens: no halt latched, but the board boots
    IDLE with every PCA9685 channel written off, brakes off, and nothing moves before START.
    (Here the reset whose MCUSR reads 0 is injected 100 ms into the hang, before the watchdog's.)"""
    from board_faults import MODE

    r = robot("uno")
    assert r.align()["drive_mN"] != 0
    r.board.hang(interrupts=False)
    r.link.step(100_000)
    assert not r.board.history.resets and r.drive.permil() != 0   # the shield as sold: held
    r.board.reset(0x00)
    r.link.step(20_000)
    info = r.info()
    assert info["reset_flags"] == 0 and info["faults"] == 0 and info["mode"] == MODE["IDLE"]
    assert r.channels_off() and r.drive.permil() == 0 and r.brakes() == (0, 0)
    assert r.pose()["drive_mN"] == 0


@pytest.mark.parametrize(("mcusr", "mark", "reported"), [
    ("EXTERNAL+WATCHDOG", False, "EXTERNAL"),   # Optiboot 8 leaving its bootloader after DTR
    ("POWER_ON", True, "POWER_ON"),             # power-on: the RAM (mark) is random
])
def test_pil_resets_that_are_not_the_firmware_watchdog_boot_idle(robot, mcusr, mark, reported):
    """Resets the firmware's watchdog did not cause are not reported as WATCHDOG and do not halt:
    the host opening the port on an Optiboot 8 board (its bootloader exits through a watchdog
    reset of its own, EXTRF kept next to WDRF), and a power-on with a watchdog mark in RAM."""
    from board_faults import MODE, RESET

    r = robot("uno")
    if mark:
        r.board.hang()
        r.link.step(80_000)                  # the early stop left its mark
        assert not r.board.history.resets
    r.board.reset(sum(RESET[n] for n in mcusr.split("+")))
    r.link.step(20_000)
    info = r.info()
    assert info["reset_flags"] == RESET[reported] and info["faults"] == 0
    assert info["mode"] == MODE["IDLE"] and r.brakes() == (0, 0)


@pytest.mark.parametrize(("mcusr", "halted"), [("BROWN_OUT", True), ("POWER_ON+BROWN_OUT", False)])
def test_pil_brown_out_boots_halted(robot, mcusr, halted):
    """A brown-out alone boots halted; next to the power-on flag it is the supply ramping up."""
    from board_faults import FAULT, RESET

    r = robot("uno")
    flags = sum(RESET[n] for n in mcusr.split("+"))
    r.board.reset(flags)
    r.link.step(20_000)
    assert r.info()["reset_flags"] == flags
    assert r.brakes() == ((1, 1) if halted else (0, 0))
    assert r.info()["faults"] == (FAULT["RESET"] if halted else 0)


def _saved_values(r, tol_x_um: int) -> list[int]:
    values = []
    for p in protocol.definition.PARAMS:
        frame = next(f for f in r.send("GET_PARAM", param_id=p.id) if f.name == "PARAM")
        values.append(frame.fields["value"])
    assert values[protocol.param_by_name("tol_x_um").id] == tol_x_um
    return values


@pytest.mark.parametrize("start", ["blank", "corrupt"])
def test_pil_save_params_writes_without_stalling_and_acks_after_read_back(robot, start):
    """SAVE_PARAMS onto a blank (every byte changes) or a corrupt EEPROM: each cell takes its
    3.3 ms while poses keep being answered and nothing is lost; START meanwhile is NAK BUSY;
    the ACK comes only after the last byte was written and read back; the image reloads."""
    from board_faults import MODE, NAK, PERIOD_US

    n = protocol.definition.eeprom_image_len()
    image = b"\xff" * 1024
    if start == "corrupt":
        good = protocol.pack_eeprom([0] * len(protocol.definition.PARAMS))
        image = bytes([good[0], good[1], good[2] ^ 0x40]) + good[3:] + b"\xff" * (1024 - n)
    r = robot("uno", eeprom=image)
    assert r.info()["eeprom_status"] == protocol.enum_value(
        "EEPROM_STATUS", "BLANK" if start == "blank" else "BAD_LAYOUT")
    r.set_param("tol_x_um", 12_345)
    expected = protocol.pack_eeprom(_saved_values(r, 12_345))
    changed = sum(a != b for a, b in zip(expected, image[:n], strict=True))
    save_id = protocol.message_by_name("SAVE_PARAMS").id
    t0 = r.board.cycle
    r.send("SAVE_PARAMS", 0)
    start_answer = r.answer("START")
    telemetry = poses = 0
    # every changed cell takes 3.3 ms; allow that many pose periods and a margin
    max_poses = int(changed * 3.296 / (PERIOD_US / 1000)) + 10
    while not r.answers_to(save_id) and poses < max_poses:
        telemetry += r.pose() is not None
        poses += 1
    assert [a[1:] for a in r.answers_to(save_id)] == [("ACK", None)]
    assert start_answer == ("NAK", NAK["BUSY"])
    assert telemetry == poses and poses * PERIOD_US / 1000 >= changed * 3.296 - PERIOD_US / 1000
    assert r.board.history.lost == []
    assert int(r.board.info()["ee_writes"]) == changed
    elapsed_ms = (r.answers_to(save_id)[0][0] - t0) / 16_000
    assert changed * 3.296 <= elapsed_ms <= changed * 3.296 + 2 * PERIOD_US / 1000
    assert r.board.eeprom()[:n] == expected
    r.board.reset(0x02)
    r.link.step(20_000)
    info = r.info()
    assert info["eeprom_status"] == protocol.enum_value("EEPROM_STATUS", "OK")
    assert info["mode"] == MODE["IDLE"]
    _saved_values(r, 12_345)


def test_pil_save_params_onto_a_worn_cell_is_refused_and_boots_defaults(robot):
    """One cell does not keep its value: the read-back finds it, SAVE_PARAMS is NAK EEPROM and
    EEPROM latched (not halting); after a reset the corrupt image boots the defaults."""
    from board_faults import FAULT, NAK

    r = robot("uno")
    r.board.eeprom_fail(10)
    r.set_param("tol_x_um", 12_345)
    # long enough for every cell of the image to be written (3.3 ms each) and read back
    n = protocol.definition.eeprom_image_len()
    frames = r.send("SAVE_PARAMS", int(n * 3_300 * 1.5))
    answers = [(f.name, f.fields.get("reason")) for f in frames if f.name in ("ACK", "NAK")]
    assert answers == [("NAK", NAK["EEPROM"])]
    assert r.info()["faults"] == FAULT["EEPROM"]
    assert r.answer("START") == ("ACK", None)
    r.board.reset(0x02)
    r.link.step(20_000)
    assert r.info()["eeprom_status"] == protocol.enum_value("EEPROM_STATUS", "BAD_CRC")
    default = protocol.param_by_name("tol_x_um").default
    frame = next(f for f in r.send("GET_PARAM", param_id=protocol.param_by_name("tol_x_um").id)
                 if f.name == "PARAM")
    assert frame.fields["value"] == default


def test_pil_serial_bytes_lost_in_loop_stalls_are_counted(robot):
    """A stuck bus stalls the loop ~3.5 ms at each 20 ms retry (the bounded TWI wait and the
    bus clear); an 80 ms burst of serial bytes then overflows the 64-byte receive ring in each
    stall: the lost bytes are counted in uart_overruns and UART is latched, the frame they broke
    is counted as a framing error, and the next frames are served again."""
    from board_faults import FAULT

    r = robot("uno")
    r.align()
    r.board.bus("stuck", 0)
    r.link.step(30_000)
    before = r.pose()
    assert before["uart_overruns"] == 0 and not before["faults"] & FAULT["UART"]
    r.board.write(b"\x55" * 2000 + b"\x00")                 # 80 ms of bytes at 250 kbaud
    r.link.step(100_000)
    r.link.collect()
    tel = [r.pose() for _ in range(3)]
    last = tel[-1]
    assert 0 < last["uart_overruns"] <= 2000
    assert last["faults"] & FAULT["UART"] and last["framing_errors"] > before["framing_errors"]
    assert r.board.history.lost == []                        # the UART itself kept up: the ring
