"""The tuner's hard constraint: every start of a region-of-attraction sweep must park.

The sweep is ``mamr-host sweep``'s default grid (13 x 13 starts at x = 0, y -1.5..1.5 m,
theta -90..90 deg, to the goal 7 m ahead, 120 s) on one preset (``prototype`` by default, the
robot of issue 13's "Done when"). It is noise-free and the same for every candidate, so a
candidate either keeps every start or loses some by name.
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import sweep
from ..scenarios import Goal


@dataclass(frozen=True)
class RoaConstraint:
    """The grid, preset, goal and duration of the sweep every candidate must park entirely."""

    preset: str = "prototype"
    x0: str = sweep.DEFAULT_X0
    y0: str = sweep.DEFAULT_Y0
    theta0: str = sweep.DEFAULT_THETA0
    goal: tuple[float, float, float] = sweep.DEFAULT_GOAL
    duration: float = 120.0  # s, SweepSpec's default

    def starts(self) -> list[tuple[float, float, float]]:
        axes = [sweep.parse_axis(t, w) for t, w in ((self.x0, "x0"), (self.y0, "y0"),
                                                    (self.theta0, "theta0"))]
        return sweep.grid(*axes)

    def experiments(self) -> list:
        """One noise-free experiment per start (the sweep's own scenarios, batch engine)."""
        from ..batch import Experiment

        spec = sweep.SweepSpec(Goal(*self.goal), preset=self.preset, duration=self.duration)
        return [Experiment(scenario=spec.scenario(c0)) for c0 in self.starts()]

    def describe(self) -> str:
        gx, gy, beta = self.goal
        return (f"`{self.preset}` region-of-attraction sweep ({len(self.starts())} starts, x0 "
                f"{self.x0}, y0 {self.y0} m, theta0 {self.theta0} deg, to {gx:g},{gy:g},"
                f"{beta:g}, {self.duration:g} s)")


def lost(results: list[dict], starts) -> list[tuple[float, float, float]]:
    """The starts that did not park."""
    return [c0 for c0, r in zip(starts, results) if not r["converged"]]
