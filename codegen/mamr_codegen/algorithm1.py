"""Algorithm 1 of the paper: crisp fuzzy output F -> the two ON/OFF brake states.

``F is P`` means F >= threshold (brake 1 on), ``F is N`` means F <= -threshold (brake 2 on), and
anything in between releases both. With hysteresis h an engaged brake is held until |F| drops
below threshold - h, which stops the solenoids chattering when F hovers at the threshold.
The same rule runs in the firmware on raw integers (MAMR_LUT_BRAKE_ON_RAW / _OFF_RAW).
"""

from __future__ import annotations

import numpy as np

from .model import Brake

BRAKE_NONE, BRAKE_1, BRAKE_2 = 0, 1, -1


def decide(brake: Brake, f: np.ndarray) -> np.ndarray:
    """Stateless decision per point (a controller with no brake engaged): +1, -1 or 0."""
    f = np.asarray(f, dtype=float)
    return np.where(f >= brake.threshold, BRAKE_1, np.where(f <= -brake.threshold, BRAKE_2, BRAKE_NONE))


def decide_sequence(brake: Brake, f: np.ndarray) -> np.ndarray:
    """Decisions for F as a time series, carrying the hysteresis state from sample to sample."""
    state = BRAKE_NONE
    out = np.empty(len(f), dtype=int)
    for i, value in enumerate(np.asarray(f, dtype=float)):
        state = step(brake, state, value)
        out[i] = state
    return out


def step(brake: Brake, state: int, f: float) -> int:
    """Next brake state from the current one and the new crisp output."""
    if f >= brake.threshold:
        return BRAKE_1
    if f <= -brake.threshold:
        return BRAKE_2
    if state == BRAKE_1 and f >= brake.release:
        return BRAKE_1
    if state == BRAKE_2 and f <= -brake.release:
        return BRAKE_2
    return BRAKE_NONE


def brake_bits(decision: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(brake1, brake2) as 0/1 arrays from decisions."""
    decision = np.asarray(decision)
    return (decision == BRAKE_1).astype(int), (decision == BRAKE_2).astype(int)
