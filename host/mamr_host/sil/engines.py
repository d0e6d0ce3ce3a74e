"""The float twin of the firmware controller (:class:`FloatEngine`): the same sequence and
safety rules as ``firmware/lib/mamr_core`` written in floating point around the float fuzzy
inference, i.e. the controller the fixed-point firmware approximates. Comparing it with the
``sil`` engine measures what the LUT and the integer maths cost.

The engine protocol and the factory are in :mod:`.engine`; the wire units in
:mod:`mamr_host.wire`; the SIL engine in :mod:`.sil_engine`; the PIL engine in
:mod:`mamr_host.pil.engine`.
"""

from __future__ import annotations

import math

from mamr_codegen.inference import FloatInference as FuzzyFloat
from mamr_codegen.spec import DEFAULT_SPEC, load_spec

from ..dynamics.sensor import PoseSample
from ..errors import UserError
from ..scenarios import Goal
from ..wire import BAM_PER_TURN, Telemetry, default_params, goal_params, output_scaling, \
    scaling_of
from ..wire import params_for as _defaults

# Moved to mamr_host.wire and .sil_engine (make_engine: .engine); importable from here.
from ..wire import bam_to_deg, decode_telemetry, mode_name, sample_pose_fields, to_bam, \
    to_bam_signed, to_um  # noqa: F401  (re-exports)
from ..wire import OutputScaling  # noqa: F401
from .sil_engine import SilEngine  # noqa: F401

pose_fields = sample_pose_fields
telemetry_from_fields = decode_telemetry

# --- float design ---------------------------------------------------------------------------

def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def sin_rough(a: float) -> float:
    """mamr_ctrl_sin_rough_q14: the parabola 4 x (pi - |x|) / pi^2 of the wrapped angle."""
    x = _wrap(a)
    return 4.0 * x * (math.pi - abs(x)) / (math.pi * math.pi)


class FloatEngine:
    """The controller of ``firmware/lib/mamr_core`` (mamr_ctrl.c, mamr_est.c, mamr_law.c) in
    floating point.

    Same modes, rules, decisions, parameters and their units; the fuzzy output comes from the
    float Mamdani inference of the spec instead of the table, the heading tracker runs in
    floats, and nothing is quantised. Every branch below has its twin in the C, in the same
    order (tests/sil compare the two run by run).
    """

    name = "float"

    def __init__(self, spec_path=DEFAULT_SPEC, f_offset: float = 0.0, spec=None) -> None:
        """``f_offset`` (output units) is added to every F: how much does the closed loop move
        when the fuzzy output is off by that much (scripts/reproduce_paper.py measures it).
        ``spec``: a spec file or :class:`~.spec_library.SpecDesign` (instead of ``spec_path``)."""
        if spec is not None:
            from .spec_library import load_design

            parsed = load_design(spec).spec
            sc = scaling_of(parsed)
            self.fuzzy = FuzzyFloat(parsed)
            self.p = _defaults(sc)
        else:
            sc = output_scaling(spec_path)
            self.fuzzy = FuzzyFloat(load_spec(spec_path))
            self.p = default_params(spec_path)
        self.f_offset = float(f_offset)
        self.speed_lag = 0.0
        self.out_scale = sc.out_scale
        self.mode = "IDLE"
        self.halt_reason = "NONE"
        self.attempts = 0
        self.dir = 0
        self.b1 = self.b2 = 0
        self.drive = 0.0
        self._forget()
        self.last_rx = 0.0

    def _forget(self) -> None:
        self.have_pose = False
        self.primed = False  # heading tracker
        self.heading = 0.0  # rad, tracked yaw
        self.rate = 0.0  # rad/s, tracked yaw rate
        self.converged_since: float | None = None
        self.side, self.law_dir = 0, 1  # the law's Algorithm-1 memory and its direction
        self.anchor: tuple[float, float, float] | None = None  # watchdog (t, x, y)
        self.last_xy = (0.0, 0.0)  # m, world position of the last accepted pose
        self.speed_free_t = 0.0  # s, capture time since which both brakes have been released
        self.yaw_rate = 0.0  # rad/s, the raw poses' low-passed yaw rate (the yaw damper's)
        self.last_yaw = 0.0  # rad, measured yaw of the last accepted pose
        self.damp = 0  # the yaw damper's brake this step (+1, -1, 0)

    def configure(self, goal: Goal, params: dict[str, int], t: float = 0.0) -> None:
        unknown = set(params) - set(self.p)
        if unknown:
            raise UserError(f"unknown firmware parameter(s) {sorted(unknown)}")
        self.p.update(params)
        self.p.update(goal_params(goal))
        self._forget()
        self._enter_align()
        self.halt_reason, self.attempts, self.last_rx = "NONE", 0, t
        self.speed_lag = 0.0  # m, the drive speed loop's lag behind its reference path
        self.b1 = self.b2 = 0
        self.drive = 0.0

    def _enter_align(self) -> None:
        self.mode, self.dir = "ALIGN", 0
        self.converged_since = None
        self.anchor = None

    def _halt(self, reason: str) -> None:
        self.mode, self.halt_reason = "HALTED", reason
        self.b1, self.b2, self.drive = 1, 1, 0.0

    def stop(self, t: float) -> None:
        self.mode, self.b1, self.b2, self.drive = "STOPPED", 1, 1, 0.0
        self.halt_reason = "NONE"

    def _driving(self) -> bool:
        return self.mode in ("ALIGN", "APPROACH_X")

    def poll(self, t: float) -> None:
        if self._driving() and t - self.last_rx > self.p["timeout_ms"] / 1000.0:
            self.mode, self.b1, self.b2, self.drive = "SAFE", 1, 1, 0.0
            self.halt_reason = "NONE"

    def outputs(self) -> tuple[int, int, float]:
        return self.b1, self.b2, self.drive

    def current_mode(self) -> str:
        return self.mode

    def _approach_drive(self, e_x: float) -> float:
        p = self.p
        fmax, fmin = p["drive_max_mN"] / 1000.0, min(p["drive_min_mN"], p["drive_max_mN"]) / 1000.0
        f = p["kp_x_mN_per_m"] / 1000.0 * e_x
        if e_x > 0:
            f = max(f, fmin)
        elif e_x < 0:
            f = min(f, -fmin)
        return max(-fmax, min(fmax, f))

    def _algorithm1(self, F: float) -> int:
        on = self.p["brake_on_raw"] / self.out_scale
        off = min(self.p["brake_off_raw"], self.p["brake_on_raw"]) / self.out_scale
        if F >= on:
            return 1
        if F <= -on:
            return -1
        if self.side > 0 and F > off:
            return 1
        if self.side < 0 and F < -off:
            return -1
        return 0

    def _speed_dt(self, s: PoseSample) -> float:
        """speed_dt_us: the interval to integrate over, or inf (hold) after a gap, while a
        brake was on over it and for speed_settle_ms after, unless the robot is stuck (no
        progress for a quarter of stall_ms)."""
        p = self.p
        if not self.have_pose:
            self.speed_free_t = s.t
            return math.inf
        a = self.anchor
        if a is not None and p["stall_ms"] != 0 and s.t - a[0] >= p["stall_ms"] / 4000.0 - 1e-9:
            return s.t - self.last_t  # stuck, braked or not
        if self.b1 or self.b2:
            self.speed_free_t = s.t
            return math.inf
        if s.t - self.speed_free_t < p["speed_settle_ms"] / 1000.0 - 1e-9:
            return math.inf
        return s.t - self.last_t

    def _speed_loop(self, f: float, s: PoseSample) -> float:
        """mamr_ctrl_pose_finish's speed loop: the mode's force f (N, its sign the direction)
        plus gain * lag, the lag as the intervals before this pose left it; then this pose's
        interval integrated into the lag (reference speed minus the speed along the heading),
        as mamr_ctrl_speed_update does after the reply."""
        p = self.p
        gain = p["speed_gain_mN_per_mm"]  # mN/mm = N/m
        if gain == 0 or f == 0.0:
            self._speed_dt(s)  # its bookkeeping of the brakes' release, as the firmware's
            return f
        tmax = p["speed_trim_max_mN"] / 1000.0
        out = abs(f) + max(-tmax, min(tmax, gain * self.speed_lag))
        out = max(0.0, min(DRIVE_LIMIT, out))
        dt = self._speed_dt(s)
        if dt <= MAX_GAP_S:
            vref = max(0.0, abs(f) - p["vref_dead_mN"] / 1000.0) * p["vref_mm_s_per_N"] / 1000.0
            moved = ((s.x - self.last_xy[0]) * sin_rough(self.heading + math.pi / 2)
                     + (s.y - self.last_xy[1]) * sin_rough(self.heading))
            if f < 0:
                moved = -moved
            nxt = max(-SPEED_LAG_MAX, min(SPEED_LAG_MAX, self.speed_lag + vref * dt - moved))
            if abs(gain * nxt) <= tmax or abs(nxt) < abs(self.speed_lag):  # anti-windup
                self.speed_lag = nxt
        return -out if f < 0 else out

    def _pivot_trim(self, f: float, s: PoseSample) -> float:
        """pivot_trim (mamr_ctrl.c): while a brake is on, the robot not turning and stuck for
        more than half of stall_ms, pivot_trim_mN_per_s per s beyond that; else nothing."""
        p = self.p
        rate, a = p["pivot_trim_mN_per_s"], self.anchor
        if rate == 0 or f == 0.0 or p["stall_ms"] == 0 or a is None or not (self.b1 or self.b2):
            return f
        beyond = s.t - a[0] - p["stall_ms"] / 2000.0
        if beyond <= 0 or abs(self.rate) > PIVOT_TURNING:
            return f
        out = min(DRIVE_LIMIT, abs(f) + beyond * rate / 1000.0)
        return -out if f < 0 else out

    def _track(self, s: PoseSample) -> None:
        """mamr_est_update: alpha-beta tracker of heading and rate on the capture clock."""
        dt = s.t - self.last_t if self.have_pose else 0.0
        if not self.primed or not (0.0 < dt <= MAX_GAP_S):
            self.heading, self.rate, self.primed = s.theta, 0.0, True
            return
        if self._driving() and not (self.b1 or self.b2):  # the known input (mamr_ctrl.c)
            self.rate *= self.p["est_coast_q8"] / 256.0
        predicted = self.heading + self.rate * dt
        residual = _wrap(s.theta - predicted)
        self.heading = _wrap(predicted + self.p["est_alpha_q8"] / 256.0 * residual)
        rate = self.rate + self.p["est_beta_q16"] / 65536.0 * residual / dt
        self.rate = max(-RATE_MAX, min(RATE_MAX, rate))

    def _yaw_rate_step(self, s: PoseSample) -> None:
        """yaw_rate_next (mamr_ctrl.c): d(yaw)/dt of the raw poses through a first-order low
        pass of time constant YAW_RATE_TAU_S (the interval capped at it); 0 after a gap."""
        dt = s.t - self.last_t if self.have_pose else 0.0
        if self.p["yaw_damp_bam_s"] == 0 or not (0.0 < dt <= MAX_GAP_S):
            self.yaw_rate = 0.0  # off: not computed (mamr_ctrl.c's yaw_rate_step)
        else:
            dt = min(dt, YAW_RATE_TAU_S)
            self.yaw_rate += (_wrap(s.theta - self.last_yaw) - self.yaw_rate * dt) / YAW_RATE_TAU_S
        self.last_yaw = s.theta

    def _yaw_damp(self, F: float, direction: int) -> int:
        """yaw_damp (mamr_law_fuzzy.c): where Algorithm 1 brakes neither wheel, the brake that
        stops a turn carrying e_theta back against F's side faster than yaw_damp_bam_s."""
        on = self.p["yaw_damp_bam_s"] * 2.0 * math.pi / BAM_PER_TURN
        de = self.yaw_rate if direction < 0 else -self.yaw_rate  # the forward mirror
        if on == 0 or abs(de) < on or not ((F > 0 > de) or (F < 0 < de)):
            return 0
        return 1 if de > 0 else -1

    def _steer(self, e_y: float, e_th: float) -> float:
        """mamr_law_steer: beyond steer_from, the heading error the table sees shifts towards
        the goal line by up to steer_max (a steeper approach far from the line)."""
        p = self.p
        beyond = abs(e_y) - p["steer_from_um"] / 1e6
        if beyond <= 0:
            return e_th
        shift = min(min(beyond, 50.0) * p["steer_bam_per_m"], p["steer_max_bam"])
        shift *= 2.0 * math.pi / BAM_PER_TURN
        return e_th - shift if e_y < 0 else e_th + shift

    def _law(self, e_y: float, e_th: float, de_th: float, direction: int) -> float:
        """mamr_law_step: the lookup in the forward mirror of the motion, then Algorithm 1."""
        if direction != self.law_dir:
            self.side, self.law_dir = 0, direction
        if direction < 0:
            e_th, de_th = -e_th, -de_th
        e_th = self._steer(e_y, e_th)
        F = float(self.fuzzy(math.degrees(e_th), e_y, math.degrees(de_th))) + self.f_offset
        self.side = self._algorithm1(F)
        self.damp = 0 if self.side else self._yaw_damp(F, direction)
        return F

    def pose(self, t: float, s: PoseSample) -> Telemetry | None:
        p = self.p
        if self.have_pose and t - self.last_rx > p["timeout_ms"] / 1000.0:
            self.have_pose = False
        if not (s.valid and all(math.isfinite(v) for v in (s.x, s.y, s.theta))):
            return None
        if self.have_pose and s.t <= self.last_t:
            return None
        beta = p["goal_beta_bam"] * 2.0 * math.pi / BAM_PER_TURN
        dx, dy = s.x - p["goal_x_um"] / 1e6, s.y - p["goal_y_um"] / 1e6
        cb, sb = math.cos(beta), math.sin(beta)
        e_x, e_y = -(dx * cb + dy * sb), -(dy * cb - dx * sb)
        if not self.have_pose:
            self.primed = False
        self._track(s)
        self._yaw_rate_step(s)
        e_th, de_th = _wrap(beta - self.heading), -self.rate
        self._advance(s.t, e_x, e_y, e_th)  # dwell on the capture clock, as the firmware
        if self._driving() and self._stalled(s):
            self._halt("NO_PROGRESS")
        self.drive = self._mode_drive(e_x)
        direction = -1 if self.drive < 0 or (self.drive == 0 and self.dir < 0) else 1
        F = self._law(e_y, e_th, de_th, direction)
        self.drive = self._speed_loop(self.drive, s)
        self._set_outputs()
        if self._driving():
            self.drive = self._pivot_trim(self.drive, s)
        self.have_pose, self.last_rx, self.last_t = True, t, s.t
        self.last_xy = (s.x, s.y)
        return Telemetry(t=t, pose_seq=0, mode=self.mode, brake1=self.b1, brake2=self.b2,
                         drive=self.drive, F=F, e_x=e_x, e_y=e_y, e_theta=math.degrees(e_th),
                         de_theta=math.degrees(de_th), halt_reason=self.halt_reason,
                         attempts=self.attempts)

    def _align_dir(self, e_x: float) -> int:
        if self.p["free_x"]:
            return -1 if self.p["align_drive_mN"] < 0 else 1
        return 1 if e_x >= 0 else -1

    def _turned_back(self, e_x: float) -> bool:
        """ALIGN passed the goal's x by more than align_turn_back_um (mamr_ctrl.c's turned_back)."""
        back = self.p["align_turn_back_um"]
        past = -e_x if self.dir > 0 else e_x
        return back != 0 and not self.p["free_x"] and past * 1e6 > back

    def _inside_park_tol(self, e_x, e_y, e_th, scale: int, check_x: bool) -> bool:
        p = self.p
        return (abs(e_y) * 1e6 <= p["park_tol_y_um"] * scale
                and abs(e_th) / (2 * math.pi) * BAM_PER_TURN <= p["park_tol_theta_bam"] * scale
                and (not check_x or bool(p["free_x"]) or abs(e_x) * 1e6 <= p["tol_x_um"] * scale))

    def _advance(self, t_pose: float, e_x: float, e_y: float, e_th: float) -> None:
        p = self.p
        if self.mode == "ALIGN":
            if self.dir == 0:
                self.dir = self._align_dir(e_x)
            elif self._turned_back(e_x):
                self.dir = -self.dir
            inside = (abs(e_y) * 1e6 <= p["tol_y_um"]
                      and abs(e_th) / (2 * math.pi) * BAM_PER_TURN <= p["tol_theta_bam"])
            if not inside:
                self.converged_since = None
            else:
                if self.converged_since is None:
                    self.converged_since = t_pose
                if t_pose - self.converged_since >= p["dwell_ms"] / 1000.0 - 1e-9:
                    self.mode = "PARKED" if p["free_x"] else "APPROACH_X"
                    self.anchor = None
        elif self.mode == "APPROACH_X" and abs(e_x) * 1e6 <= p["tol_x_um"]:
            if self._inside_park_tol(e_x, e_y, e_th, 1, False):
                self.mode = "PARKED"
            elif self.attempts >= p["realign_max"]:
                self._halt("GAVE_UP")
            else:
                self.attempts += 1
                self._enter_align()
                self.dir = self._align_dir(e_x)
        elif self.mode == "PARKED" and not self._inside_park_tol(e_x, e_y, e_th, 2, True):
            self._halt("LEFT_PARK")

    def _stalled(self, s: PoseSample) -> bool:
        p = self.p
        if p["stall_ms"] == 0:
            return False
        moved = p["stall_um"] / 1e6
        a = self.anchor
        if a is None or abs(s.x - a[1]) > moved or abs(s.y - a[2]) > moved:
            self.anchor = (s.t, s.x, s.y)
            return False
        return s.t - a[0] >= p["stall_ms"] / 1000.0 - 1e-9

    def _mode_drive(self, e_x: float) -> float:
        if self.mode == "ALIGN":
            f = abs(self.p["align_drive_mN"]) / 1000.0
            return -f if self.dir < 0 else f
        return self._approach_drive(e_x) if self.mode == "APPROACH_X" else 0.0

    def _set_outputs(self) -> None:
        if self._driving():
            brake = self.side or self.damp
            self.b1, self.b2 = int(brake > 0), int(brake < 0)
        elif self.mode == "PARKED":
            self.drive = 0.0
            self.b1 = self.b2 = int(self.p["parked_brakes"] != 0)
        elif self.mode in ("SAFE", "STOPPED", "HALTED"):
            self.b1, self.b2, self.drive = 1, 1, 0.0
        else:
            self.b1, self.b2, self.drive = 0, 0, 0.0

    def close(self) -> None:
        pass


#: The tracker restarts after a capture gap longer than this (MAMR_EST_MAX_GAP_US).
MAX_GAP_S = 0.5
#: The yaw damper's rate filter time constant (MAMR_YAW_RATE_TAU_TICKS of 256 us).
YAW_RATE_TAU_S = 512 * 256e-6
#: Tracked rate bound: int16 BAM/s (MAMR_EST_RATE_MAX_Q8).
RATE_MAX = 32767 * 2.0 * math.pi / BAM_PER_TURN
#: |lag| bound of the drive speed loop (MAMR_SPEED_LAG_MAX_UM) [m].
SPEED_LAG_MAX = 2.0
#: Largest drive force the controller commands (MAMR_DRIVE_LIMIT_MN) [N].
DRIVE_LIMIT = 20.0
#: Heading rate above which a braked robot is turning, not stuck (MAMR_PIVOT_TURNING_BAM_S).
PIVOT_TURNING = 364 * 2.0 * math.pi / BAM_PER_TURN
