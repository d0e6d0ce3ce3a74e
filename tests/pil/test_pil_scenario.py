"""The issue's acceptance run: the paper's full parking scenario on ``--engine pil`` equals SIL.

The same closed loop (dynamics model, mocap noise, 40 s) runs once on the firmware core built
for the host (SIL) and once on the offline AVR image executed cycle by cycle in simavr (PIL):
16-bit int, integer promotion, PROGMEM reads, the Arduino serial path and the HAL's pins and bus
are in the second run only. Equal telemetry frame for frame, and brake pins and motor-driver
duty that follow it, are the evidence that the image a user flashes is the controller SIL
certified.
"""

from __future__ import annotations

import time
from itertools import pairwise

import numpy as np
import pytest
from mamr_host.pil import PilBoard, PilHost
from mamr_host.pil.hal import DriveObserver, HalConfig, firmware_permil
from mamr_host.scenarios import get_scenario
from mamr_host.sil import closed_loop
from mamr_host.sil.engine import make_engine
from mamr_host.sil.sil_engine import SilEngine

# ~25 s of wall time on an idle 2-core machine: the one long PIL test (deselect: -m "not slow")
pytestmark = pytest.mark.slow


def identity(ask) -> dict:
    """What a build says it is: INFO hashes and every parameter's compiled default and range."""
    info = next(f for f in ask("INFO_REQ") if f.name == "INFO").fields
    ident = {k: info[k] for k in ("fw_version", "protocol_hash", "lut_spec_hash")}
    for pid in range(info["param_count"]):
        param = next(f for f in ask("GET_PARAM", param_id=pid) if f.name == "PARAM").fields
        ident[pid] = (param["default_value"], param["min_value"], param["max_value"])
    return ident


def sil_identity() -> dict:
    sil = SilEngine()
    try:
        return identity(lambda name, **f: sil._send(name, 0.0, **f))
    finally:
        sil.close()


def pil_identity(elf) -> dict:
    with PilBoard(elf) as board:
        link = PilHost(board)
        link.step(50_000)
        return identity(lambda name, **f: link.send(name, 5_000, **f))


@pytest.fixture(scope="module")
def runs(firmware_elfs):
    """SIL and PIL runs of full_parking; the PIL engine is kept to inspect its board."""
    sil_id, pil_id = sil_identity(), pil_identity(firmware_elfs["uno"])
    if sil_id != pil_id:
        differ = {k: (sil_id.get(k), pil_id.get(k)) for k in sil_id.keys() | pil_id.keys()
                  if sil_id.get(k) != pil_id.get(k)}
        pytest.fail(f"the SIL core library and the AVR image were built from different sources "
                    f"(a file changed between the builds?): (SIL, PIL) = {differ}")
    scenario = get_scenario("full_parking")
    sil = closed_loop.run(scenario, "sil")
    t0 = time.perf_counter()
    engine = make_engine("pil", elf=firmware_elfs["uno"])
    pil = closed_loop.run(scenario, engine)
    wall = time.perf_counter() - t0
    return sil, pil, engine, wall


# Known: the core times the ALIGN dwell with the arrival clock (test_pil_dwell.py shows it
# deterministically), so once the run converges the AVR may leave ALIGN one frame after SIL --
# or not, depending on the image's loop timing. Not strict: either outcome is expected today.


def test_pil_telemetry_equals_sil_frame_for_frame(runs, capsys):
    sil, pil, _, wall = runs
    assert len(pil.telemetry) == len(sil.telemetry) == 4001
    assert pil.telemetry == sil.telemetry
    with capsys.disabled():
        print(f"\nPIL full_parking: 40 s simulated in {wall:.1f} s wall")


def test_pil_trajectory_equals_sil(runs):
    sil, pil, _, _ = runs
    for column in ("x", "y", "theta", "brake1", "brake2", "drive", "mode"):
        np.testing.assert_array_equal(pil.rows[column], sil.rows[column], err_msg=column)


def test_pil_equals_sil_until_the_first_dwell_decision(runs):
    """Frame for frame up to the first ALIGN -> APPROACH_X switch (the known divergence)."""
    sil, pil, _, _ = runs
    modes = [t.mode for t in sil.telemetry]
    n = modes.index("APPROACH_X") if "APPROACH_X" in modes else len(modes)
    assert n > 1000
    assert pil.telemetry[:n] == sil.telemetry[:n]


def test_brake_pins_switch_exactly_when_the_telemetry_says(runs):
    _, pil, engine, _ = runs
    board = engine.board
    assert board.history.lost == [] and board.history.resets == []
    hal = HalConfig.from_platformio("uno")
    changes = [e for e in board.history.pins if e.pin in hal.brake_pins and e.cycle > 16_000]
    bits = [(t.brake1, t.brake2) for t in pil.telemetry]
    switches = sum((a[0] != b[0]) + (a[1] != b[1]) for a, b in pairwise(bits))
    first_on = bits[0][0] + bits[0][1]
    assert switches > 10
    assert len(changes) == switches + first_on
    # the rows hold the pin levels read after each step: they are the telemetry's bits
    by_t = {round(t.t, 6): (t.brake1, t.brake2) for t in pil.telemetry}
    rows = pil.rows
    for i, t in enumerate(rows["t"]):
        if round(float(t), 6) in by_t:
            assert (rows["brake1"][i], rows["brake2"][i]) == by_t[round(float(t), 6)], t


def test_motor_driver_duty_is_the_calibrated_command(runs):
    _, pil, engine, _ = runs
    hal = HalConfig.from_platformio("uno")
    observer = DriveObserver(engine.board, hal)
    # replay the bus: after the last frame the PCA9685 holds the last command
    assert observer.permil() == firmware_permil(hal, round(pil.telemetry[-1].drive * 1000))
    commanded = {firmware_permil(hal, round(t.drive * 1000)) for t in pil.telemetry}
    assert len(commanded) > 1                                  # the drive did change
