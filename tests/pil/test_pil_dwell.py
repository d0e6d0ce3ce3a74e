"""Decisions must not depend on when a frame arrives, only on what it says.

The ALIGN dwell (y and theta inside their bands for dwell_ms) is timed with the poses' capture
timestamps (``pose->t_us``), not with the clock of frame *arrival*: SIL passes exact 10 ms steps,
the AVR passes micros() at processing, which moves with the main loop's phase. Timed on arrival,
the same pose stream with one frame 0.2 ms early or late switched ALIGN -> APPROACH_X one frame
apart (transport timing changing a decision, and PIL differing from SIL); this test holds it.
"""

from __future__ import annotations

from mamr_host import protocol
from mamr_host.dynamics.sensor import PoseSample
from mamr_host.pil import PilBoard, PilHost
from mamr_host.scenarios import Goal
from mamr_host.wire import goal_params
from mamr_host.wire import sample_pose_fields as pose_fields

PERIOD_US = 10_000
DWELL_FRAMES = 50          # dwell_ms = 500 (the default) at 100 Hz


def first_approach_frame(elf, shift_us: int) -> int | None:
    """Poses on the goal line from the first frame; frame DWELL_FRAMES is sent shift_us late."""
    with PilBoard(elf) as board:
        link = PilHost(board)
        link.step(50_000)
        for name, value in {**goal_params(Goal(2.3, 0.0)), "dwell_ms": 500}.items():
            link.send("SET_PARAM", 2_000, param_id=protocol.param_by_name(name).id, value=value)
        link.send("START", 2_000)
        t0 = board.time_us
        for k in range(DWELL_FRAMES + 5):
            shift = shift_us if k == DWELL_FRAMES else 0
            board.advance_to_us(t0 + k * PERIOD_US + shift)
            t = k * PERIOD_US / 1e6                   # the pose's own timestamp: unchanged
            sample = PoseSample(t=t, x=0.0, y=0.0, theta=0.0, valid=True, t_arrival=t)
            frames = link.send("POSE", PERIOD_US // 2, **pose_fields(sample))
            modes = [protocol.enum_name("MODE", f.fields["mode"]) for f in frames
                     if f.name == "TELEMETRY"]
            if "APPROACH_X" in modes:
                return k
    return None


def test_dwell_ends_on_the_same_frame_whatever_the_arrival_jitter(firmware_elfs):
    late = first_approach_frame(firmware_elfs["uno"], +200)
    early = first_approach_frame(firmware_elfs["uno"], -200)
    assert late is not None and early is not None
    assert late == early
