"""A run that must reverse (the goal behind the robot), on the AVR image in simavr: PIL equals
SIL frame for frame, and the float design runs the same mode sequence (issue 12).

The full parking run (test_pil_scenario.py) only drives forward; this one exercises the law's
backward mirror, the x-aware ALIGN direction and the honest PARKED gate on the real image.
"""

from __future__ import annotations

import pytest
from mamr_host.scenarios import Goal, Scenario
from mamr_host.sil import closed_loop

pytestmark = pytest.mark.slow  # ~10 s of wall time on an idle machine

REVERSE = Scenario("goal_behind", "goal 1 m behind the robot", (1.0, 0.2, 0.0),
                   Goal(0.0, 0.0, 0.0), duration=20.0)


def _modes(rows) -> list[str]:
    m = rows["mode"]
    return [m[i] for i in range(len(m)) if i == 0 or m[i] != m[i - 1]]


@pytest.fixture(scope="module")
def runs(firmware_elfs):
    sil = closed_loop.run(REVERSE, "sil")
    pil = closed_loop.run(REVERSE, "pil", engine_kwargs={"elf": firmware_elfs["uno"]})
    flt = closed_loop.run(REVERSE, "float")
    return sil, pil, flt


def test_reversing_run_pil_equals_sil_frame_for_frame(runs):
    sil, pil, _ = runs
    assert len(pil.telemetry) == len(sil.telemetry) == 2001
    assert pil.telemetry == sil.telemetry
    assert (sil.rows["drive"][sil.rows["mode"] == "ALIGN"] < 0).all()  # it did reverse


def test_reversing_run_modes_agree_on_sil_pil_and_float(runs):
    sil, pil, flt = runs
    assert _modes(sil.rows) == _modes(pil.rows) == _modes(flt.rows) == [
        "ALIGN", "APPROACH_X", "PARKED"]
    assert sil.summary()["converged"] and flt.summary()["converged"]
