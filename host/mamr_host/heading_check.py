"""Does the robot move where its reported heading says it points? (``mamr-host stream``)

The controller trusts the heading the mocap reports. If that heading is not the robot's (the
calibration's ``body_yaw`` measured wrong, the rigid body defined with its x axis sideways, the
mocap's up axis or handedness mistaken), every brake decision is made for the wrong robot: it
drives off at an angle, and the firmware cannot tell (it sees only what it is sent). The drive
pushes the robot along its own x axis (+x_r when the drive force is positive), so wherever it
drives with both brakes released and hardly turning, its centre moves along its heading, or
against it when reversing. This module compares the two.

A *segment* is a stretch of answered stream rows with both brakes off, the drive command of one
sign and not zero, and the reported heading within ``max_turn_deg`` of where the stretch began;
it is judged once the centre has moved ``min_travel_m`` from its start. Its *misalignment* is
the direction of that motion minus the direction the drive pushes (the heading, +180 deg when
reversing), in (-180, 180] deg. A robot whose heading is right shows a few degrees (the lateral
slip of the omni rollers, the braked pivots just before); a heading off by 90 deg shows ~90. The
check raises its finding after ``needed`` segments in a row are off by more than
``max_angle_deg``, with their mean direction as the likely heading error. Any good segment in
between starts the count again, so one odd stretch (a bump, a push) is never enough. The
defaults and what they were measured on: docs/streaming.md, "The heading check"
(scripts/heading_check.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import median


def wrap_deg(a: float) -> float:
    """a in (-180, 180]."""
    a = math.fmod(a, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a


def circular_mean_deg(values) -> float:
    """Mean direction of angles (deg), in (-180, 180]: +179 and -179 average to 180, not 0."""
    sx = sum(math.cos(math.radians(v)) for v in values)
    sy = sum(math.sin(math.radians(v)) for v in values)
    return wrap_deg(math.degrees(math.atan2(sy, sx)))


@dataclass
class HeadingFinding:
    """The heading check's verdict: the robot does not move along its reported heading."""

    t: float             # s, run time of the row that decided it
    offset_deg: float    # mean direction of the deciding segments' misalignment (motion - heading)
    segments: list       # misalignments of the deciding segments, deg

    def message(self) -> str:
        o = wrap_deg(float(round(self.offset_deg)))  # whole degrees; -180 reads as +180
        return (f"the robot moves at {o:+.0f} deg to the heading the mocap reports "
                f"({len(self.segments)} straight runs with the brakes off: "
                f"{', '.join(f'{a:+.0f}' for a in self.segments)} deg). The reported heading is "
                f"not the robot's: if the calibration's body_yaw is what is off, add "
                f"{o:+.0f} deg to it (mamr-host calibrate --body-yaw; the robot's x "
                f"axis is its drive direction); else check the rigid body's axes and the "
                f"mocap's up axis (--up)")


@dataclass
class HeadingCheck:
    """Feed every answered stream row in order (:meth:`feed`); :attr:`finding` is set once."""

    min_travel_m: float = 0.10
    max_turn_deg: float = 8.0
    max_angle_deg: float = 25.0
    needed: int = 3
    judged: list = field(default_factory=list)  # misalignment of every judged segment, deg
    finding: HeadingFinding | None = None
    _start: tuple | None = None  # (x, y, heading deg, drive sign) where the segment began
    _bad: list = field(default_factory=list)

    def feed(self, t: float, x: float, y: float, theta_deg: float, drive: float,
             brake1: int, brake2: int) -> HeadingFinding | None:
        """One answered row: the pose sent (m, m, deg) and the board's answer to it (drive N,
        brakes). Returns the finding on the row that makes it, else None."""
        values = (t, x, y, theta_deg, drive)
        if not all(math.isfinite(v) for v in values):
            self._start = None
            return None
        sign = int(drive > 0) - int(drive < 0)
        if brake1 or brake2 or sign == 0:
            self._start = None  # braked (a pivot moves the centre sideways) or not driven
            return None
        s = self._start
        if s is None or s[3] != sign or abs(wrap_deg(theta_deg - s[2])) > self.max_turn_deg:
            self._start = (x, y, theta_deg, sign)
            return None
        dx, dy = x - s[0], y - s[1]
        if math.hypot(dx, dy) < self.min_travel_m:
            return None
        heading = s[2] + wrap_deg(theta_deg - s[2]) / 2.0  # mean over the segment
        pushed = heading if sign > 0 else heading + 180.0
        off = wrap_deg(math.degrees(math.atan2(dy, dx)) - pushed)
        self.judged.append(off)
        self._start = (x, y, theta_deg, sign)
        if abs(off) <= self.max_angle_deg:
            self._bad = []
            return None
        self._bad.append(off)
        if len(self._bad) >= self.needed and self.finding is None:
            self.finding = HeadingFinding(t, circular_mean_deg(self._bad), list(self._bad))
            return self.finding
        return None

    def summary(self) -> dict:
        """What the run's result reports: segments judged, the median size of their
        misalignment and the worst one."""
        j = self.judged
        return {"segments": len(j),
                "median_abs_deg": round(median(abs(a) for a in j), 1) if j else None,
                "worst_deg": round(max(j, key=abs), 1) if j else None,
                "finding": None if self.finding is None else round(self.finding.offset_deg, 1)}
