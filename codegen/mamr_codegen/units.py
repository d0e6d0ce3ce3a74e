"""Physical units <-> the firmware's raw int16 LUT inputs and output (docs/architecture.md).

=========  ==========  ===========================================================
input      physical    raw (int16)
=========  ==========  ===========================================================
e_theta    deg         binary angle, 65536 per turn (1 LSB = 360/65536 deg)
e_y        m           millimetres
de_theta   deg/s       binary angle per second (saturates at +-180 deg/s)
=========  ==========  ===========================================================

Conversions round half away from zero so that -x maps to exactly -raw(x) (the antisymmetry
property of the LUT depends on it) and saturate at the int16 range instead of wrapping.
"""

from __future__ import annotations

import numpy as np

from .model import INPUT_NAMES

INT16_MIN, INT16_MAX = -32768, 32767

# Raw LSBs per physical unit, per input.
RAW_PER_UNIT = {
    "e_theta": 65536.0 / 360.0,
    "e_y": 1000.0,
    "de_theta": 65536.0 / 360.0,
}

# Physical range a raw int16 can hold; a universe outside it would be clipped by the firmware.
RAW_LIMITS = {name: (INT16_MIN / k, INT16_MAX / k) for name, k in RAW_PER_UNIT.items()}


def round_half_away(x: np.ndarray) -> np.ndarray:
    """Round to the nearest integer, halves away from zero (symmetric under negation)."""
    x = np.asarray(x, dtype=float)
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def to_raw(name: str, value: np.ndarray) -> np.ndarray:
    """Physical input value(s) -> saturated raw int16 as int64 numpy array."""
    raw = round_half_away(np.asarray(value, dtype=float) * RAW_PER_UNIT[name])
    return np.clip(raw, INT16_MIN, INT16_MAX).astype(np.int64)


def from_raw(name: str, raw: np.ndarray) -> np.ndarray:
    """Raw input value(s) -> physical units (exact division, no rounding)."""
    return np.asarray(raw, dtype=float) / RAW_PER_UNIT[name]


def inputs_to_raw(e_theta, e_y, de_theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three physical inputs -> the three raw LUT inputs, in contract order."""
    values = (e_theta, e_y, de_theta)
    return tuple(to_raw(n, v) for n, v in zip(INPUT_NAMES, values))  # type: ignore[return-value]
