"""The paper's experiments as named, runnable scenarios.

Each scenario fixes everything a closed-loop run needs: the initial configuration C0, the goal
(x_d, y_d, beta), whether x is free, the dynamics preset, the mocap model and the duration, plus
what the paper reports for it, so the reproduction report can put the two side by side.

Presets (see docs/dynamics.md and docs/paper-reproduction.md): every scenario runs on
``paper_093_dc``, the paper's table with the brake axle at 0.093 m instead of the printed 0.93 m
and a DC-motor drive. The printed value makes a 6.8 kg robot with a 2.8 m wheelbase, which the
prototype photo and the capture volume rule out; with it the yaw inertia about the brake axle is
6.9 kg m^2 and the robot turns an order of magnitude slower than the paper's figures show. The DC
drive (back-EMF damping, gearbox stiction) gives the steady ~0.1 m/s of the paper's runs, where
the paper's ideal force accelerates without bound. Its omni rollers resist sliding sideways,
so a coasting turn stops, where the paper's frictionless ones let it go on and grow (the SIL
and the float design could not then agree sample by sample). The "increased friction" runs use
``high_friction_093_dc`` (ballast plus skid-resistant paint, as the paper describes; it gives no
numbers, the preset documents ours).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from .errors import UserError


@dataclass(frozen=True)
class Goal:
    """Desired final configuration in the world frame."""

    x: float  # m
    y: float  # m
    beta_deg: float = 0.0  # deg, parking angle (the paper's beta; theta_d of the goal frame)
    free_x: bool = False  # True: stop once y and theta converge, x uncontrolled

    @property
    def beta(self) -> float:
        """rad."""
        return math.radians(self.beta_deg)


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment."""

    name: str
    description: str
    c0: tuple[float, float, float]  # (m, m, deg) initial x, y, theta
    goal: Goal
    preset: str = "paper_093_dc"
    duration: float = 40.0  # s of simulated time
    mocap_rate: float = 100.0  # Hz, pose rate fed to the controller
    mocap_latency: float = 0.0  # s
    mocap_noise_m: float = 0.0  # m, std of position noise
    mocap_noise_deg: float = 0.0  # deg, std of heading noise
    mocap_dropout: float = 0.0  # -, long-run fraction of frames lost
    mocap_dropout_burst: float = 0.0  # frames, mean dropout burst length (0 = independent)
    substep: float | None = None  # s, integration sub-step (None: closed_loop's default)
    paper: str = ""  # what the paper reports (figure, times)
    paper_t_align: float | None = None  # s, the paper's time for y and theta to converge
    paper_t_park: float | None = None  # s, the paper's time to the full goal
    params: dict = field(default_factory=dict)  # firmware parameter overrides by name

    @property
    def c0_rad(self) -> tuple[float, float, float]:
        return (self.c0[0], self.c0[1], math.radians(self.c0[2]))

    def with_overrides(self, **changes) -> Scenario:
        return replace(self, **changes)


_TO_23 = Goal(2.30, 0.0, 0.0)
_TO_7 = Goal(7.00, 0.0, 0.0)
# The paper gives neither C0 nor the goal of its beta = 22 deg run, only that beta = 0 and 22 deg
# start from "the same initial configuration". We take the start of its larger-region runs,
# [0, 1.0, 0], and the goal 7 m along an x' axis through the origin, so that the beta = 0 twin
# is exactly wide_y1_th0 ([0, 1.0, 0] to [7, 0, 0]).
_BETA22 = Goal(round(7.0 * math.cos(math.radians(22.0)), 4),
               round(7.0 * math.sin(math.radians(22.0)), 4), 22.0)


def _wide(y0: float, th0: float) -> Scenario:
    return Scenario(
        f"wide_y{y0:g}_th{th0:g}",
        f"simulation over a larger region: C0 = [0, {y0:g}, {th0:g} deg] to [7, 0, 0]",
        (0.0, y0, th0), _TO_7, duration=90.0,  # they park by about 70 s
        paper="Fig. 'Simulation result for different initial conditions': converges in all six "
              "runs (no times given)")


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("full_parking", "the paper's full parking run: C0 = [-0.20, 0.60, 0] to [2.30, 0, 0]",
             (-0.20, 0.60, 0.0), _TO_23, duration=40.0,
             paper="Fig. 'Experimental results for parking control': y and theta converge in "
                   "about 18 s, then about 7 s more in x", paper_t_align=18.0, paper_t_park=25.0),
    Scenario("free_x", "fuzzy control with x free: C0 = [0, 0.63, 0] to [-, 0, 0]",
             (0.0, 0.63, 0.0), Goal(0.0, 0.0, 0.0, free_x=True), duration=40.0,
             paper="Figs. 'FLC results': brake 2 first, parks along the x axis in about 20 s",
             paper_t_align=20.0),
    Scenario("hf_y0.8_th-40", "increased friction: C0 = [0, 0.80, -40] to [2.30, 0, 0]",
             (0.0, 0.80, -40.0), _TO_23, preset="high_friction_093_dc", duration=50.0,
             paper="Fig. 'positive initial y' (top): converges faster than the full parking run"),
    Scenario("hf_y0.5_th30", "increased friction: C0 = [0, 0.50, 30] to [2.30, 0, 0]",
             (0.0, 0.50, 30.0), _TO_23, preset="high_friction_093_dc", duration=50.0,
             paper="Fig. 'positive initial y' (bottom): converges faster than the full parking run"),
    Scenario("hf_y-0.5_th-40", "increased friction: C0 = [0, -0.50, -40] to [2.30, 0, 0]",
             (0.0, -0.50, -40.0), _TO_23, preset="high_friction_093_dc", duration=50.0,
             paper="Fig. 'negative initial y': converges"),
    _wide(1.0, 0.0), _wide(1.0, -60.0), _wide(1.0, 60.0),
    _wide(1.5, 0.0), _wide(1.5, -60.0), _wide(1.5, 60.0),
    Scenario("beta22", "parking to beta = 22 deg by the frame change: C0 = [0, 1.0, 0] to the "
             "point 7 m along the x' axis (x' through the origin at 22 deg)",
             (0.0, 1.0, 0.0), _BETA22, duration=90.0,  # parks at about 69 s (48 s before the tracker)
             paper="Fig. 'parking about the x' axis': beta = 0 (black) and 22 deg (red) from the "
                   "same initial configuration converge alike (no numbers given); our beta = 0 "
                   "twin is wide_y1_th0"),
)}

DEFAULT_SCENARIO = "full_parking"


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; an unknown name is a UserError listing the valid ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise UserError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)} "
                        f"(see `mamr-host sim --list`)") from None


def parse_config(text: str, what: str) -> tuple[float, float, float]:
    """Parse ``x,y,theta`` (m, m, deg) as given on the command line."""
    parts = text.split(",")
    if len(parts) != 3:
        raise UserError(f"{what}: expected x,y,theta (m, m, deg), e.g. -0.2,0.6,0; got {text!r}")
    try:
        x, y, th = (float(p) for p in parts)
    except ValueError:
        raise UserError(f"{what}: x,y,theta must be numbers (m, m, deg); got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise UserError(f"{what}: values must be finite; got {text!r}")
    if abs(x) > 100 or abs(y) > 100:
        raise UserError(f"{what}: |x| and |y| must be <= 100 m (the firmware's pose range); "
                        f"got {text!r}")
    if abs(th) > 360:  # 1e308 deg would overflow the BAM conversion of the wire format
        raise UserError(f"{what}: |theta| must be <= 360 deg; got {text!r}")
    return (x, y, th)
