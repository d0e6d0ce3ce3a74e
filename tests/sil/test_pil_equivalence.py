"""PIL == SIL: the AVR image in simavr decides exactly what the host build of the same C does.

The full parking scenario runs twice in lockstep with the same dynamics model and mocap noise:
once on the firmware core built for the host (SIL), once on the offline AVR build executed
cycle by cycle in simavr (PIL). 16-bit int, integer promotion, PROGMEM reads and the Arduino
serial path are all in the second run and none in the first, so equal telemetry frame for frame
is the evidence that the image the user flashes is the controller SIL certified.
"""

import shutil

import numpy as np
import pytest

from mamr_host.scenarios import get_scenario
from mamr_host.sil.closed_loop import run

pytestmark = pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="needs Debian gcc-avr")

DECISIONS = ("mode", "brake1", "brake2", "drive", "F", "e_x", "e_y", "e_theta", "de_theta")


@pytest.fixture(scope="module")
def runs():
    sc = get_scenario("full_parking")
    return run(sc, "sil"), run(sc, "pil")


def test_pil_telemetry_equals_sil_frame_for_frame(runs):
    sil, pil = runs
    assert len(pil.telemetry) == len(sil.telemetry) > 3000
    for k, (a, b) in enumerate(zip(sil.telemetry, pil.telemetry)):
        assert [getattr(a, f) for f in DECISIONS] == [getattr(b, f) for f in DECISIONS], k


def test_pil_trajectory_equals_sil(runs):
    sil, pil = runs
    for col in ("x", "y", "theta", "brake1", "brake2", "drive"):
        np.testing.assert_array_equal(pil.rows[col], sil.rows[col], err_msg=col)


def test_brake_pins_follow_telemetry(runs):
    """PIL rows hold the brake *pin* levels; after each step they equal the telemetry bits."""
    _, pil = runs
    by_t = {round(t.t, 6): t for t in pil.telemetry}
    rows = pil.rows
    checked = 0
    for i, t in enumerate(rows["t"]):
        tel = by_t.get(round(float(t), 6))
        if tel is not None:
            assert (rows["brake1"][i], rows["brake2"][i]) == (tel.brake1, tel.brake2), t
            checked += 1
    assert checked > 3000
    assert rows["brake1"].any() and rows["brake2"].any()  # both brakes were exercised
