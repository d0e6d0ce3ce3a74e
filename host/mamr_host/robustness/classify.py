"""Why a run did not park: one class per run, from its summary and features.

The classes are checked in a fixed order, the first that applies wins, so that a run is
counted once and by the cause a lab would fix first: a fault the firmware declared beats
anything seen from the outside, a runaway beats the chatter it may have caused.
"""

from __future__ import annotations

PARKED = "parked"
#: Failure classes, in the order they are checked.
FAILURES = ("terminal_fault", "safe", "lateral_runaway", "overshoot", "chatter", "stall_crawl",
            "parked_off_target", "timeout")
CLASSES = (PARKED, *FAILURES)

#: Modes a run may end in without the firmware having declared a fault.
NON_TERMINAL = {"IDLE", "ALIGN", "APPROACH_X", "PARKED", "SAFE", "STOPPED"}
#: m: |e_y| grew this far past where it started: the lateral loop lost the robot.
RUNAWAY_MARGIN = 0.5
#: m: passed the goal along the goal axis by more than this (twice the 5 cm acceptance band).
OVERSHOOT_LIMIT = 0.10
#: brake switches per simulated second: the paper's runs switch well under 1/s; the prototype
#: preset's crawl (issue 13) switches 10-15 times a second.
CHATTER_RATE = 3.0
#: m: a robot that covered less than this in the whole run has stalled.
STALL_PATH = 0.5


def classify(result: dict, e_y0: float = 0.0) -> str:
    """The class of one run (``result``: a run_batch dict; ``e_y0``: |e_y| at the start, m)."""
    if result.get("converged"):
        return PARKED
    feats = result.get("features", {})
    mode = result.get("final_mode", "")
    duration = max(float(result.get("duration") or 0.0), 1e-9)
    if mode not in NON_TERMINAL:
        return "terminal_fault"
    if mode == "SAFE":
        return "safe"
    if feats.get("max_abs_e_y", 0.0) > abs(e_y0) + RUNAWAY_MARGIN:
        return "lateral_runaway"
    if feats.get("x_overshoot", 0.0) > OVERSHOOT_LIMIT:
        return "overshoot"
    if result.get("brake_switches", 0) / duration > CHATTER_RATE:
        return "chatter"
    if mode == "APPROACH_X" or feats.get("path_length", 1e9) < STALL_PATH:
        return "stall_crawl"
    if mode == "PARKED":
        return "parked_off_target"
    return "timeout"


DESCRIPTIONS = {
    PARKED: "ended PARKED inside 5 cm / 5 deg (and 5 cm in x unless x is free)",
    "terminal_fault": "the firmware halted in a terminal mode that names a fault",
    "safe": "ended in SAFE: no valid pose for timeout_ms while driving",
    "lateral_runaway": f"|e_y| grew more than {RUNAWAY_MARGIN} m past its start",
    "overshoot": f"passed the goal along its axis by more than {OVERSHOOT_LIMIT} m",
    "chatter": f"brakes switched more than {CHATTER_RATE:g} times per second on average",
    "stall_crawl": f"still approaching x at the end, or moved less than {STALL_PATH} m",
    "parked_off_target": "PARKED, but outside the acceptance bands",
    "timeout": "still aligning when the run ended",
}
