"""The firmware image as a closed-loop engine: its telemetry equals the SIL core's, frame for
frame, and the outputs it reads at the pins and on the bus are the ones the core commanded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mamr_host.dynamics.sensor import PoseSample
from mamr_host.pil.engine import HalConfig, PilEngine
from mamr_host.scenarios import Goal, get_scenario
from mamr_host.sil import closed_loop
from mamr_host.sil.engines import SilEngine


@pytest.fixture(scope="module")
def uno_elf(firmware_elfs):
    return firmware_elfs["uno"]


def firmware_permil(hal: HalConfig, drive_mN: int) -> int:
    """mamr_hal_drive_permil() of firmware/src/mamr_hal_drive.cpp, in Python."""
    f = drive_mN * hal.sign
    if f == 0:
        return 0
    mag = min(1000, hal.deadband_permil + (1000 - hal.deadband_permil) * abs(f)
              // hal.full_scale_mN)
    return mag if f > 0 else -mag


def test_hal_config_follows_platformio():
    uno, hb = HalConfig.from_platformio("uno"), HalConfig.from_platformio("uno_hbridge")
    assert uno.brake_pins == ("D5", "D6") and not uno.hbridge
    assert (uno.shield_motor, uno.shield_addr) == (1, 0x60)
    assert hb.hbridge and (hb.hb_pwm_register, hb.hb_dir_pin) == ("OCR2B", "D4")


def test_force_from_duty_inverts_the_calibration():
    hal = HalConfig.from_platformio("uno")
    for mN in range(-12_000, 12_001, 37):
        permil = firmware_permil(hal, mN)
        assert firmware_permil(hal, hal.force_mN(permil)) == permil
        assert abs(hal.force_mN(permil) - mN) <= hal.full_scale_mN / 920 + 1 or abs(permil) == 1000


def poses(n: int):
    for k in range(n):
        t = k / 100
        yield PoseSample(t=t, x=0.3 * t, y=0.15 * math.cos(2 * math.pi * t / 3.0),
                         theta=math.radians(30) * math.sin(math.pi * t), valid=True, t_arrival=t)


def test_open_loop_telemetry_equals_sil(uno_elf):
    goal, params = Goal(2.3, 0.0), {}
    sil, pil = SilEngine(), PilEngine(uno_elf)
    try:
        sil.configure(goal, params)
        pil.configure(goal, params)
        for sample in poses(150):
            a, b = sil.pose(sample.t, sample), pil.pose(sample.t, sample)
            assert a == b, sample
            assert pil.outputs() == sil.outputs()
            assert pil.current_mode() == sil.current_mode()
            # the duty on the motor driver is the calibrated image of the commanded force
            assert pil.drive_permil() == firmware_permil(pil.hal, round(sil.outputs()[2] * 1000))
    finally:
        sil.close()
        pil.close()


def test_closed_loop_run_equals_sil(uno_elf, monkeypatch):
    make = closed_loop.make_engine
    monkeypatch.setattr(closed_loop, "make_engine", lambda name, **kw: PilEngine(uno_elf, **kw)
                        if name == "pil" else make(name, **kw))
    scenario = get_scenario("full_parking")
    sil = closed_loop.run(scenario, "sil", duration=4.0)
    pil = closed_loop.run(scenario, "pil", duration=4.0)
    assert len(pil.telemetry) == len(sil.telemetry) > 300
    assert pil.telemetry == sil.telemetry
    for column in ("x", "y", "theta", "brake1", "brake2", "drive", "mode"):
        assert np.array_equal(pil.rows[column], sil.rows[column]), column
    assert int(np.count_nonzero(np.diff(pil.rows["brake1"]))
               + np.count_nonzero(np.diff(pil.rows["brake2"]))) > 0   # brakes did switch
