"""The firmware protocol as a state machine: random interleavings against a Python model.

Hypothesis drives the real core (SIL, through the byte link) with valid commands, poses of every
kind, corrupt frames (bit flips, truncation, garbage, merged frames), frames with a good CRC but a
wrong id or length, time jumps and power cycles. A Python model of docs/protocol.md predicts every
answer and every output, exactly:

* nothing moves before START; after START nothing moves until a pose has been accepted;
* STOP always wins: drive off, both brakes on, STOPPED until START;
* a driving robot with no accepted pose for more than timeout_ms is SAFE (halted) until START;
* ALIGN drives towards the goal along its axis; PARKED only inside the parking tolerances; an
  x approach that ends outside them re-aligns realign_max times, then HALTED (GAVE_UP); a
  driven robot that does not move for stall_ms, or a parked one pushed out, is HALTED too;
* corrupt frames are counted (crc_errors / framing_errors) and never acted on or answered;
* a good-CRC frame with an unknown id or wrong length is NAKed with the right reason;
* configuration is refused with NAK BUSY while driving, range-checked otherwise;
* a pose is accepted exactly when tracked, in range and later than the last (while fresh);
* parameters saved with SAVE_PARAMS survive a power cycle;
* EXCITE is refused unless armed (excite_max_mN > 0), within its limits and outside ALIGN /
  APPROACH_X; accepted, it changes nothing until the next accepted pose, whose step applies
  exactly the commanded brakes and drive; it holds for duration_ms of capture time, then the
  robot is STOPPED; the pose timeout, STOP and the no-progress watchdog apply as when driving.

The controller's arithmetic (goal-frame errors, fuzzy table) is taken from the TELEMETRY it
reports; everything that decides modes, brakes and drive from those numbers is modelled.
"""

from __future__ import annotations

import math
import os
import struct
from collections import Counter
from typing import ClassVar

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, Phase, event, settings
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    rule,
    run_state_machine_as_test,
)
from mamr_host import protocol
from mamr_host.firmware_build import build_core_library
from mamr_host.reliability.harness import (
    DRIVING,
    EEPROM,
    MODE,
    NAK,
    PARAMS,
    Wire,
    mutant_project,
    pose_fields,
)

COUNTERS = ("crc_errors", "framing_errors", "unknown_msgs", "pose_rejects")
LIMIT_UM = protocol.definition.POSE_LIMIT_UM
HALT = {name: protocol.enum_value("HALT_REASON", name)
        for name, _v, _d in protocol.enum("HALT_REASON").values}
HOST_IDS = {m.id: m for m in protocol.definition.MESSAGES if m.id < 0x80}


def ruled(event: str, mode: int) -> int:
    """The MODE that a command or the pose timeout moves ``mode`` to: the protocol's
    MODE_RULES, the one written sequence this model follows."""
    name = protocol.enum_name("MODE", mode)
    (dst,) = {r.dst for r in protocol.definition.MODE_RULES if r.event == event and name in r.src}
    return MODE[dst]


def step_may(src: int, dst: int) -> bool:
    """One control step may move ``src`` to ``dst`` (MODE_RULES)."""
    return protocol.enum_name("MODE", dst) in protocol.definition.mode_step_next(
        protocol.enum_name("MODE", src))


def c_div(a: int, b: int) -> int:
    """C integer division (truncates toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def approach_drive(e_x_um: int, p: dict) -> int:
    """APPROACH_X drive force [mN] for e_x, as docs/protocol.md states it."""
    e_mm = max(-100_000, min(100_000, c_div(e_x_um, 1000)))
    f = c_div(e_mm * p["kp_x_mN_per_m"], 1000)
    fmax, fmin = p["drive_max_mN"], min(p["drive_min_mN"], p["drive_max_mN"])
    if e_x_um > 0 and f < fmin:
        f = fmin
    elif e_x_um < 0 and f > -fmin:
        f = -fmin
    return max(-fmax, min(fmax, f))


def sin_rough_q14(bam: int) -> int:
    """The speed loop's rough sine in Q14: the parabola 4 x (pi - |x|) / pi^2 (controller.md)."""
    z = bam & 0xFFFF
    z = z - 65536 if z >= 32768 else z
    return (z * (32768 - abs(z))) >> 14


def speed_out(lag: int, p: dict, f_mN: int) -> int:
    """The drive speed loop's command (docs/controller.md): the mode's force plus
    speed_gain * lag, with the lag as the intervals before this step left it."""
    gain, f, tmax = p["speed_gain_mN_per_mm"], abs(f_mN), p["speed_trim_max_mN"]
    if gain == 0 or f == 0:
        return f_mN
    out = max(0, min(20_000, f + max(-tmax, min(tmax, c_div(lag * gain, 1000)))))
    return -out if f_mN < 0 else out


def speed_integrate(lag: int, p: dict, f_mN: int, dx: int, dy: int, dt_us: int | None,
                    heading: int) -> int:
    """The lag after the step's interval (integrated after the step's command): reference
    speed minus speed along the heading, held at the correction's bound (anti-windup)."""
    gain, f = p["speed_gain_mN_per_mm"], abs(f_mN)
    if gain == 0 or f == 0 or dt_us is None or dt_us > 500_000:
        return lag
    above = f - p["vref_dead_mN"]
    vref = c_div(above * p["vref_mm_s_per_N"], 1000) if above > 0 else 0
    ahead = c_div(vref * dt_us, 1000)
    moved = ((dx * sin_rough_q14(heading + 16384)) >> 14) + ((dy * sin_rough_q14(heading)) >> 14)
    moved = -moved if f_mN < 0 else moved
    nxt = max(-2_000_000, min(2_000_000, lag + ahead - moved))
    if abs(c_div(nxt * gain, 1000)) <= p["speed_trim_max_mN"] or abs(nxt) < abs(lag):
        return nxt
    return lag


def pivot_trim(f_mN: int, p: dict, braked: bool, anchor, t_us: int, de_theta: int) -> int:
    """The braked pivot's push (docs/controller.md): with a brake on, the robot turning under
    2 deg/s (364 BAM/s) and no progress for over half of stall_ms, pivot_trim_mN_per_s per s
    beyond that is added to the force, up to the 20 N limit; nothing otherwise."""
    rate, half_us = p["pivot_trim_mN_per_s"], p["stall_ms"] * 1000 // 2
    if rate == 0 or f_mN == 0 or half_us == 0 or anchor is None or not braked \
            or abs(de_theta) > 364:
        return f_mN
    stuck = (t_us - anchor[0]) % 2**32
    if stuck <= half_us:
        return f_mN
    out = min(20_000, abs(f_mN) + (stuck - half_us) // 1000 * rate // 1000)
    return -out if f_mN < 0 else out


def algorithm1(prev: int, f: int, on: int, off: int) -> int:
    """Brake side (+1 brake 1, -1 brake 2, 0 none) with the threshold band and hysteresis."""
    off = min(off, on)
    if f >= on:
        return 1
    if f <= -on:
        return -1
    if prev > 0 and f > off:
        return 1
    if prev < 0 and f < -off:
        return -1
    return 0


def yaw_rate(r: int, have: bool, last_t: int, t_us: int, yaw: int, last_yaw: int) -> int:
    """The yaw damper's rate [BAM/s] (docs/controller.md): d(yaw)/dt of the raw poses through a
    first-order low pass, time in ticks of 256 us (3,906 a second), tau 512 ticks (the interval
    capped at it); 0 on the first pose after a gap."""
    dt = (t_us - last_t) % 2**32
    if not have or dt == 0 or dt > 500_000:
        return 0
    ticks = min(dt >> 8, 512)
    d = max(-16383, min(16383, (yaw - last_yaw + 32768) % 65536 - 32768))
    return max(-32767, min(32767, r + ((d * 3906 - r * ticks) >> 9)))


def yaw_damp(p: dict, f: int, rate: int, law_dir: int) -> int:
    """The yaw damper's brake where Algorithm 1 brakes neither wheel: the one that stops a turn
    carrying e_theta (in the forward mirror) back against F's side faster than yaw_damp_bam_s."""
    de = rate if law_dir < 0 else -rate
    on = p["yaw_damp_bam_s"]
    if on == 0 or abs(de) < on or not ((f > 0 > de) or (f < 0 < de)):
        return 0
    return 1 if de > 0 else -1


def param_values(p) -> st.SearchStrategy[int]:
    """Values for SET_PARAM: the bounds, just outside them, the default, anything in range."""
    inside = st.integers(p.min, p.max)
    edges = st.sampled_from([p.min, p.max, p.min - 1, p.max + 1])
    return st.one_of(edges, inside, inside)


class ProtocolMachine(RuleBasedStateMachine):
    """The model; each rule sends something and checks the exact answer and the outputs."""

    #: What all runs in this process sent (scripts/safety_figures.py reports it).
    stats: ClassVar[Counter] = Counter()

    @initialize(dwell_ms=st.sampled_from([None, 0, 20]))
    def boot(self, dwell_ms):
        self._power_on(None)
        self.defaults = dict(self.params)
        self.saved: tuple[bytes, dict] | None = None
        if dwell_ms is not None:  # most runs: a short dwell, so they reach APPROACH_X and PARKED
            self._set_param(protocol.param_by_name("dwell_ms").id, dwell_ms)

    def _power_on(self, image: bytes | None, params: dict | None = None,
                  status: int | None = None) -> None:
        self.w = Wire(image)
        self.now = 0xFFFFFFFF - 5_000_000  # HAL clock, us: wraps 5 s in, as on a long-running UNO
        self.host_t = 1_000_000  # host capture clock, us (pose timestamps)
        self.mode = MODE["IDLE"]
        self.started = False
        self.have_pose = False
        self.last_t = 0
        self.last_rx = 0
        self.side = 0  # Algorithm 1 memory
        self.law_dir = 1  # the drive direction that memory belongs to
        self.dir = 0  # ALIGN's drive direction (0: chosen by the next step)
        self.attempts = 0
        self.halt_reason = HALT["NONE"]
        self.anchor: tuple[int, int, int] | None = None  # watchdog: (t_us, x_um, y_um)
        self.conv_since: int | None = None
        self.stepped_since_start = False
        self.ex: dict | None = None  # the EXCITE command the core holds
        self.ex_out: tuple[int, int, int] | None = None  # (drive, b1, b2) expected in EXCITE
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.last_xy = (0, 0)  # position of the last accepted pose, um
        self.yaw_rate, self.last_yaw = 0, 0  # the yaw damper's rate [BAM/s]; last yaw [BAM]
        self.braking = False  # a brake commanded (the speed loop holds over such intervals)
        self.speed_lag, self.speed_free_t = 0, 0  # speed loop: lag um, brakes-off since us
        if params is None:
            params = {p.name: self.w.param(p.name) for p in PARAMS}
        self.params = dict(params)
        info = self.w.info()
        want = EEPROM["BLANK"] if status is None else status
        assert info["eeprom_status"] == want and info["mode"] == MODE["IDLE"]
        assert {p.name: self.w.param(p.name) for p in PARAMS} == self.params

    # --- helpers ----------------------------------------------------------------------------

    def _elapse(self, dt_us: int) -> None:
        """Advance the HAL clock; the model applies the pose timeout like the core's poll."""
        self.now = (self.now + dt_us) & 0xFFFFFFFF
        if self.mode in DRIVING and (self.now - self.last_rx) % 2**32 > self._timeout_us():
            self.mode, self.halt_reason = ruled("TIMEOUT", self.mode), HALT["NONE"]
            self.braking = True  # SAFE: both brakes on

    def _timeout_us(self) -> int:
        return self.params["timeout_ms"] * 1000

    def _send(self, name: str, **fields) -> tuple[int, list[protocol.Frame]]:
        self.stats["valid_frames"] += 1
        seq = self.w.sender.seq
        return seq, self.w.send(name, self.now, **fields)

    def _expect(self, frames, msg: str, req_id: int, seq: int, reason: int | None = None):
        assert [f.name for f in frames] == [msg], (frames, msg)
        f = frames[0]
        if msg in ("ACK", "NAK"):
            assert (f.fields["msg_id"], f.fields["msg_seq"]) == (req_id, seq)
        if msg == "NAK":
            assert protocol.enum_name("NAK_REASON", f.fields["reason"]) == \
                protocol.enum_name("NAK_REASON", reason)
        return f

    def _answer(self, frames, name: str, seq: int, reason: int) -> None:
        req = protocol.message_by_name(name).id
        if reason:
            self._expect(frames, "NAK", req, seq, reason)
        else:
            self._expect(frames, "ACK", req, seq)

    def _check_range(self, name: str, value: int) -> int:
        p = protocol.param_by_name(name)
        return 0 if p.min <= value <= p.max else NAK["OUT_OF_RANGE"]

    # --- commands ---------------------------------------------------------------------------

    @rule()
    def start(self):
        seq, frames = self._send("START")
        self._expect(frames, "ACK", protocol.message_by_name("START").id, seq)
        self.mode, self.started = ruled("START", self.mode), True
        self.have_pose, self.side, self.conv_since = False, 0, None
        self.law_dir, self.dir, self.attempts, self.anchor = 1, 0, 0, None
        self.halt_reason = HALT["NONE"]
        self.last_rx = self.now
        self.stepped_since_start = False
        self.braking, self.speed_lag = False, 0

    @rule()
    def stop(self):
        seq, frames = self._send("STOP")
        self._expect(frames, "ACK", protocol.message_by_name("STOP").id, seq)
        self.mode, self.halt_reason = ruled("STOP", self.mode), HALT["NONE"]
        self.braking = True

    @rule(value=st.sampled_from([0, 3000, 20000]))
    def arm_excite(self, value):
        self._set_param(protocol.param_by_name("excite_max_mN").id, value)

    @rule(brakes=st.integers(0, 4), drive=st.sampled_from([0, 1500, -3000, 3001, -20000, 20000]),
          duration=st.sampled_from([0, 1, 30, 200, 3000, 3001, 10000]))
    def excite(self, brakes, drive, duration):
        before = self.w.outputs()
        seq, frames = self._send("EXCITE", brakes=brakes, drive_mN=drive, duration_ms=duration)
        fmax = self.params["excite_max_mN"]
        if self.mode in (MODE["ALIGN"], MODE["APPROACH_X"]):
            reason = NAK["BUSY"]
        elif fmax == 0:
            reason = NAK["DISARMED"]
        elif brakes > 3 or abs(drive) > fmax or not 0 < duration <= self.params["excite_max_ms"]:
            reason = NAK["OUT_OF_RANGE"]
        else:
            reason = 0
        event(f"EXCITE {'ACK' if not reason else protocol.enum_name('NAK_REASON', reason)}")
        self._answer(frames, "EXCITE", seq, reason)
        after = self.w.outputs()
        if reason:
            assert after == before
            return
        assert (after.mode, after.drive_mN, after.brake1, after.brake2) == \
            (MODE["EXCITE"], before.drive_mN, before.brake1, before.brake2)
        if self.mode != MODE["EXCITE"]:  # entering: the history is forgotten, as by START
            self.last_rx, self.anchor = self.now, None
            self.have_pose, self.side, self.law_dir, self.conv_since = False, 0, 1, None
            self.ex_out = (before.drive_mN, before.brake1, before.brake2)
        self.mode, self.halt_reason, self.started = ruled("EXCITE", self.mode), HALT["NONE"], True
        since = self.ex["since"] if self.ex else 0
        self.ex = {"brakes": brakes, "drive": drive, "dur_us": duration * 1000,
                   "pending": True, "since": since}

    @rule(n=st.integers(1, 8), dt_ms=st.integers(5, 30), duration=st.sampled_from([20, 60, 500]))
    def excite_run(self, n, dt_ms, duration):
        """Armed, one command, then poses: the command applies, holds and runs out."""
        if self.params["excite_max_mN"] == 0:
            self.arm_excite(3000)
        self.excite(brakes=n % 4, drive=1500 if n % 2 else -3000, duration=duration)
        for _ in range(n):
            self.pose(kind="next", dt_ms=dt_ms, x=0, y=0, yaw=0)

    @rule(pid=st.integers(0, len(PARAMS) + 2), data=st.data())
    def set_param(self, pid, data):
        value = data.draw(param_values(PARAMS[pid]) if pid < len(PARAMS)
                          else st.integers(-(2**31), 2**31 - 1))
        self._set_param(pid, value)

    @rule(value=st.sampled_from([0, 20, 50]))
    def short_dwell(self, value):
        """A short dwell, so random runs reach APPROACH_X and PARKED in a few poses."""
        self._set_param(protocol.param_by_name("dwell_ms").id, value)

    def _set_param(self, pid: int, value: int) -> None:
        seq, frames = self._send("SET_PARAM", param_id=pid, value=value)
        if self.mode in DRIVING:
            reason = NAK["BUSY"]
        elif pid >= len(PARAMS):
            reason = NAK["BAD_PARAM_ID"]
        else:
            reason = self._check_range(PARAMS[pid].name, value)
        self._answer(frames, "SET_PARAM", seq, reason)
        if not reason:
            self.params[PARAMS[pid].name] = value

    @rule(x=st.sampled_from([0, 2_300_000, -3_000_000, LIMIT_UM, LIMIT_UM + 1]),
          y=st.sampled_from([0, 500_000, -LIMIT_UM, -LIMIT_UM - 1]),
          beta=st.sampled_from([0, 4000, -32768, 32767]), free_x=st.sampled_from([0, 1, 2]))
    def goal(self, x, y, beta, free_x):
        seq, frames = self._send("GOAL", x_um=x, y_um=y, beta_bam=beta, free_x=free_x)
        fields = {"goal_x_um": x, "goal_y_um": y, "goal_beta_bam": beta, "free_x": free_x}
        reason = NAK["BUSY"] if self.mode in DRIVING else 0
        for name, value in fields.items():
            reason = reason or self._check_range(name, value)
        self._answer(frames, "GOAL", seq, reason)
        if not reason:
            self.params.update(fields)

    @rule(pid=st.integers(0, len(PARAMS) + 1))
    def get_param(self, pid):
        seq, frames = self._send("GET_PARAM", param_id=pid)
        if pid >= len(PARAMS):
            self._expect(frames, "NAK", protocol.message_by_name("GET_PARAM").id, seq,
                         NAK["BAD_PARAM_ID"])
        else:
            f = self._expect(frames, "PARAM", 0, seq)
            assert f.fields["value"] == self.params[PARAMS[pid].name]

    @rule()
    def info(self):
        seq, frames = self._send("INFO_REQ")
        f = self._expect(frames, "INFO", 0, seq)
        assert f.fields["mode"] == self.mode

    @rule()
    def save_params(self):
        seq, frames = self._send("SAVE_PARAMS")
        if self.mode in DRIVING:
            self._answer(frames, "SAVE_PARAMS", seq, NAK["BUSY"])
            assert self.w.core.take_eeprom() is None
            return
        self._answer(frames, "SAVE_PARAMS", seq, 0)
        image = self.w.core.take_eeprom()
        assert image is not None and len(image) == protocol.definition.eeprom_image_len()
        assert protocol.unpack_eeprom(image) == [self.params[p.name] for p in PARAMS]
        self.saved = (image, dict(self.params))

    @rule()
    def load_defaults(self):
        seq, frames = self._send("LOAD_DEFAULTS")
        reason = NAK["BUSY"] if self.mode in DRIVING else 0
        self._answer(frames, "LOAD_DEFAULTS", seq, reason)
        if not reason:
            self.params = dict(self.defaults)

    @rule(use_saved=st.booleans())
    def power_cycle(self, use_saved):
        """Reset: boot from the last saved image (parameters kept) or a blank EEPROM."""
        if use_saved and self.saved:
            image, params = self.saved
            self._power_on(image, params, EEPROM["OK"])
        else:
            self._power_on(None, self.defaults, EEPROM["BLANK"])

    # --- time and poses ---------------------------------------------------------------------

    @rule(dt_ms=st.one_of(st.integers(0, 40), st.integers(200, 300), st.integers(0, 6000)))
    def time_passes(self, dt_ms):
        self.stats["time_jumps"] += 1
        self._elapse(dt_ms * 1000)
        self.w.poll(self.now)

    @rule(dt_ms=st.integers(0, 40))
    def pose_at_goal(self, dt_ms):
        self.pose(kind="at_goal", dt_ms=dt_ms, x=0, y=0, yaw=0)

    @rule(n=st.integers(1, 6), dt_ms=st.integers(5, 30))
    def arm_and_converge(self, n, dt_ms):
        """START, then a run of converged poses: the path to APPROACH_X and PARKED."""
        self.start()
        for _ in range(n):
            self.pose(kind="at_goal", dt_ms=dt_ms, x=0, y=0, yaw=0)

    @rule(stall_ms=st.sampled_from([300, 800]), n=st.integers(10, 90),
          y_um=st.sampled_from([0, 400_000, -400_000]), turn_bam=st.sampled_from([0, 0, 40]))
    def stuck(self, stall_ms, n, y_um, turn_bam):
        """START, then poses 10 ms apart of a robot whose centre does not move: with a brake on
        and not turning, the braked pivot's trim pushes after half of stall_ms (not with both
        brakes off, nor while it turns in place); the no-progress watchdog halts it at
        stall_ms."""
        self._set_param(protocol.param_by_name("stall_ms").id, stall_ms)
        self.start()
        x = self.params["goal_x_um"] - 500_000 if abs(self.params["goal_x_um"]) < LIMIT_UM \
            else 0
        for k in range(n):  # 40 BAM per 10 ms: 22 deg/s, over the trim's 2 deg/s
            self.pose(kind="next", dt_ms=10, x=x, y=y_um, yaw=k * turn_bam)

    @rule(n=st.integers(8, 30), past_um=st.sampled_from([1_600_000, 3_000_000]),
          turn_bam=st.sampled_from([0, 300, -300]))
    def align_past_goal(self, n, past_um, turn_bam):
        """START 0.3 m before the goal on its axis, facing across it, then poses 10 ms apart
        ever farther along the axis, to past_um beyond the goal's x, the heading swinging by
        turn_bam a pose: ALIGN turns back towards the goal once past it by align_turn_back_um,
        and the yaw damper (on here, at 10 deg/s) sees the swing."""
        self._set_param(protocol.param_by_name("yaw_damp_bam_s").id, 1820)
        self.start()
        gx, gy = self.params["goal_x_um"], self.params["goal_y_um"]
        beta = self.params["goal_beta_bam"] * 2 * math.pi / 65536
        if abs(gx) > LIMIT_UM - 4_000_000 or abs(gy) > LIMIT_UM - 4_000_000:
            gx, gy = 0, 0
        yaw = (self.params["goal_beta_bam"] + 16384) & 0xFFFF  # 90 deg off: still aligning
        for k in range(n):
            d = -300_000 + (past_um + 300_000) * k // (n - 1)
            self.pose(kind="next", dt_ms=10, x=gx + round(d * math.cos(beta)),
                      y=gy + round(d * math.sin(beta)), yaw=(yaw + (k % 4 - 1) * turn_bam) & 0xFFFF)

    @rule(n=st.integers(20, 90), dt_ms=st.integers(5, 30), step_um=st.integers(-3000, 3000),
          y_um=st.sampled_from([0, 20_000, 60_000, 400_000]), every=st.integers(3, 30),
          gap_ms=st.sampled_from([0, 0, 300, 6000]))
    def drive_along(self, n, dt_ms, step_um, y_um, every, gap_ms):
        """START, then poses 10 ms apart moving along x, the lateral offset changing side every
        few poses: the brakes engage and release, and the drive's speed loop integrates."""
        self.start()
        x = self.params["goal_x_um"] - 500_000 if abs(self.params["goal_x_um"]) < LIMIT_UM \
            else 0
        for k in range(n):
            x += step_um
            self.pose(kind="next", dt_ms=dt_ms, x=x, y=y_um if (k // every) % 2 else -y_um,
                      yaw=0)
        if gap_ms:  # then the stream stalls (SAFE, a stale stream) as time_passes does
            self.time_passes(gap_ms)

    @rule(kind=st.sampled_from(["next", "next", "next", "at_goal", "repeat", "older",
                                "untracked", "flag_2", "out_of_range", "wrapped"]),
          dt_ms=st.integers(0, 40), x=st.integers(-3_000_000, 3_000_000),
          y=st.integers(-1_000_000, 1_000_000), yaw=st.integers(0, 65535))
    def pose(self, kind, dt_ms, x, y, yaw):
        self._elapse(dt_ms * 1000)  # the core polls on every rx, before the frame
        valid = 1
        t = (self.host_t + 10_000) & 0xFFFFFFFF
        if kind == "at_goal":  # converged: exercises the dwell and the ALIGN -> ... sequence
            x, y, yaw = self.params["goal_x_um"], self.params["goal_y_um"], \
                self.params["goal_beta_bam"] % 65536
            if abs(x) > LIMIT_UM or abs(y) > LIMIT_UM:
                x, y = 0, 0
        elif kind == "repeat":
            t = self.host_t
        elif kind == "older":
            t = (self.host_t - 5_000) & 0xFFFFFFFF
        elif kind == "untracked":
            valid = 0
        elif kind == "flag_2":
            valid = 2
        elif kind == "out_of_range":
            x = LIMIT_UM + 1 + abs(x)
        elif kind == "wrapped":
            t = (self.host_t + 2**31 + 1) & 0xFFFFFFFF  # "later" by more than half the circle
        fields = {"t_us": t, "x_um": x, "y_um": y, "yaw_bam": yaw, "valid": valid}
        seq, frames = self._send("POSE", **fields)
        if self.have_pose and (self.now - self.last_rx) % 2**32 > self._timeout_us():
            self.have_pose = False  # stale stream: any timestamp is welcome again
        later = not self.have_pose or 0 < (t - self.last_t) % 2**32 < 2**31
        accepted = valid == 1 and abs(x) <= LIMIT_UM and abs(y) <= LIMIT_UM and later
        event(f"pose {kind}: {'accepted' if accepted else 'rejected'}")
        if kind in ("next", "at_goal", "wrapped"):
            self.host_t = t
        if not accepted:
            assert frames == [], frames
            self.counts["pose_rejects"] += 1
            return
        assert [f.name for f in frames] == ["TELEMETRY"], (kind, frames)
        tel = frames[0]
        assert tel.fields["pose_seq"] == seq
        assert tel.fields["pose_t_us"] == t
        prev = (self.have_pose, self.last_t, self.last_xy)
        self.yaw_rate = 0 if self.params["yaw_damp_bam_s"] == 0 else yaw_rate(
            self.yaw_rate, self.have_pose, self.last_t, t, yaw & 0xFFFF, self.last_yaw)
        self.last_yaw = yaw & 0xFFFF
        self.have_pose, self.last_t, self.last_rx = True, t, self.now
        self.host_t = t
        self._step(tel.fields, t, x, y, prev)
        self.last_xy = (x, y)
        self._check_counters(tel.fields)

    def _align_dir(self, e_x: int) -> int:
        if self.params["free_x"]:
            return -1 if self.params["align_drive_mN"] < 0 else 1
        return 1 if e_x >= 0 else -1

    def _inside_park(self, f: dict, scale: int, check_x: bool) -> bool:
        p = self.params
        return (abs(f["e_y_um"]) <= p["park_tol_y_um"] * scale
                and abs(f["e_theta_bam"]) <= p["park_tol_theta_bam"] * scale
                and (not check_x or bool(p["free_x"]) or abs(f["e_x_um"]) <= p["tol_x_um"] * scale))

    def _halt(self, reason: str) -> None:
        self.mode, self.halt_reason = MODE["HALTED"], HALT[reason]

    def _stalled(self, t_us: int, x: int, y: int) -> bool:
        p = self.params
        if p["stall_ms"] == 0:
            return False
        a = self.anchor
        if a is None or abs(x - a[1]) > p["stall_um"] or abs(y - a[2]) > p["stall_um"]:
            self.anchor = (t_us, x, y)
            return False
        return (t_us - a[0]) % 2**32 >= p["stall_ms"] * 1000

    def _speed_dt(self, t_us: int, prev, braked: bool) -> int | None:
        """The interval the speed loop integrates over; None holds it (after a gap, while a
        brake was on, for speed_settle_ms after), unless the robot is stuck (no progress for a
        quarter of stall_ms: the watchdog's anchor)."""
        have, last_t, _xy = prev
        p = self.params
        if not have:
            self.speed_free_t = t_us
            return None
        a = self.anchor
        if a is not None and p["stall_ms"] and (t_us - a[0]) % 2**32 >= p["stall_ms"] * 250:
            return (t_us - last_t) % 2**32
        if braked:
            self.speed_free_t = t_us
            return None
        if (t_us - self.speed_free_t) % 2**32 < p["speed_settle_ms"] * 1000:
            return None
        return (t_us - last_t) % 2**32

    def _step(self, f: dict, t_us: int, x: int, y: int, prev) -> None:
        """Mode sequence and outputs of one control step, from the errors the step reported
        (docs/controller.md). The dwell and the watchdog are timed on the poses' capture clock
        (``t_us``), not on HAL time."""
        p = self.params
        before = self.mode
        if self.mode == MODE["ALIGN"]:
            if self.dir == 0:
                self.dir = self._align_dir(f["e_x_um"])
            elif (p["align_turn_back_um"] and not p["free_x"]
                  and (-f["e_x_um"] if self.dir > 0 else f["e_x_um"]) > p["align_turn_back_um"]):
                self.dir = -self.dir  # passed the goal's x: back towards it
                event("ALIGN turned back towards the goal")
            inside = abs(f["e_y_um"]) <= p["tol_y_um"] and abs(f["e_theta_bam"]) <= \
                p["tol_theta_bam"]
            if not inside:
                self.conv_since = None
            else:
                if self.conv_since is None:
                    self.conv_since = t_us
                if (t_us - self.conv_since) % 2**32 >= p["dwell_ms"] * 1000:
                    self.mode = MODE["PARKED"] if p["free_x"] else MODE["APPROACH_X"]
                    self.anchor = None
        elif self.mode == MODE["APPROACH_X"] and abs(f["e_x_um"]) <= p["tol_x_um"]:
            if self._inside_park(f, 1, False):
                self.mode = MODE["PARKED"]
            elif self.attempts >= p["realign_max"]:
                self._halt("GAVE_UP")
            else:
                self.attempts += 1
                self.mode, self.conv_since, self.anchor = MODE["ALIGN"], None, None
                self.dir = self._align_dir(f["e_x_um"])
        elif self.mode == MODE["PARKED"] and not self._inside_park(f, 2, True):
            self._halt("LEFT_PARK")
        if self.mode in DRIVING and self._stalled(t_us, x, y):
            self._halt("NO_PROGRESS")
        assert step_may(before, self.mode), (before, self.mode)  # the model keeps MODE_RULES
        drive = 0
        if self.mode == MODE["ALIGN"]:
            drive = -abs(p["align_drive_mN"]) if self.dir < 0 else abs(p["align_drive_mN"])
        elif self.mode == MODE["APPROACH_X"]:
            drive = approach_drive(f["e_x_um"], p)
        law_dir = -1 if drive < 0 or (drive == 0 and self.dir < 0) else 1
        if law_dir != self.law_dir:
            self.side, self.law_dir = 0, law_dir
        self.side = algorithm1(self.side, f["law_out_raw"], p["brake_on_raw"], p["brake_off_raw"])
        brake = self.side or yaw_damp(p, f["law_out_raw"], self.yaw_rate, law_dir)
        if brake != self.side and self.mode in (MODE["ALIGN"], MODE["APPROACH_X"]):
            event("the yaw damper braked")
        heading = (p["goal_beta_bam"] - f["e_theta_bam"]) & 0xFFFF  # the tracker's, reported
        lx, ly = prev[2]
        braked = self.braking or self.mode == MODE["HALTED"]  # a halt this step brakes
        dt = self._speed_dt(t_us, prev, braked)
        drive, law_drive = speed_out(self.speed_lag, p, drive), drive
        self.speed_lag = speed_integrate(self.speed_lag, p, law_drive, x - lx, y - ly, dt, heading)
        if self.mode in (MODE["ALIGN"], MODE["APPROACH_X"]):
            pushed = pivot_trim(drive, p, brake != 0, self.anchor, t_us, f["de_theta_bam_s"])
            if pushed != drive:
                event("the braked pivot's trim pushed")
            drive = pushed
        if self.mode == MODE["EXCITE"]:
            ex = self.ex
            if ex["pending"]:
                ex["pending"], ex["since"] = False, t_us
            elif (t_us - ex["since"]) % 2**32 >= ex["dur_us"]:
                self.mode = MODE["STOPPED"]
                event("EXCITE ran out")
            if self.mode == MODE["EXCITE"]:
                self.ex_out = (ex["drive"], ex["brakes"] & 1, (ex["brakes"] >> 1) & 1)
        assert step_may(before, self.mode), (before, self.mode)  # EXCITE's end is a rule too
        self.stepped_since_start = True
        assert f["mode"] == self.mode, (f["mode"], self.mode)
        assert (f["halt_reason"], f["attempts"]) == (self.halt_reason, self.attempts)
        o = self.w.outputs()
        if self.mode == MODE["EXCITE"]:
            assert (o.drive_mN, o.brake1, o.brake2) == self.ex_out
        elif self.mode in DRIVING:
            # the law already looked up the forward mirror: its brake is the brake, unswapped
            assert (o.drive_mN, o.brake1, o.brake2) == (drive, int(brake > 0), int(brake < 0))
        elif self.mode == MODE["PARKED"]:
            pb = int(p["parked_brakes"] != 0)
            assert (o.drive_mN, o.brake1, o.brake2) == (0, pb, pb)
        elif self.mode == MODE["HALTED"]:
            assert (o.drive_mN, o.brake1, o.brake2) == (0, 1, 1)
        assert f["drive_mN"] == o.drive_mN
        assert f["outputs"] == o.brake1 | (o.brake2 << 1)
        self.braking = bool(o.brake1 or o.brake2)

    def _check_counters(self, f: dict) -> None:
        assert {k: f[k] for k in COUNTERS} == self.counts
        assert f["tx_overruns"] == 0  # every answer was drained before the next frame

    # --- damaged bytes ----------------------------------------------------------------------

    @rule(name=st.sampled_from(["START", "STOP", "POSE", "SET_PARAM", "GOAL", "SAVE_PARAMS"]),
          kind=st.sampled_from(["flip", "flip", "truncate", "garbage", "merged"]),
          data=st.data())
    def corrupt_frame(self, name, kind, data):
        """A damaged frame: never acted on, never answered, counted exactly as the host counts."""
        fields = {"POSE": pose_fields(self.host_t + 10_000, 0.0, 0.1),
                  "SET_PARAM": {"param_id": 0, "value": 1},
                  "GOAL": {"x_um": 0, "y_um": 0, "beta_bam": 0, "free_x": 1}}.get(name, {})
        good = protocol.encode_frame(name, self.w.sender.seq, **fields)
        if kind == "flip":
            raw = bytearray(good)
            for _ in range(data.draw(st.integers(1, 3))):
                bit = data.draw(st.integers(0, 8 * (len(good) - 1) - 1))
                raw[bit // 8] ^= 1 << (bit % 8)
            raw = bytes(raw)
        elif kind == "truncate":
            raw = good[:data.draw(st.integers(0, len(good) - 2))] + b"\x00"
        elif kind == "garbage":
            raw = data.draw(st.binary(min_size=1, max_size=80)) + b"\x00"
        else:  # a lost delimiter glues this frame to the next one
            raw = good[:-1] + protocol.encode_frame("STOP", self.w.sender.seq)
        oracle = protocol.FrameReader()
        if oracle.feed(raw) or oracle.unknown_msgs:
            event("corruption left a decodable frame: not sent")
            return
        event(f"corrupt {kind}")
        before = self.w.outputs()
        frames = self.w.raw(raw, self.now)
        assert frames == [], frames
        assert self.w.outputs() == before
        self.stats["corrupt_frames"] += oracle.crc_errors + oracle.framing_errors
        self.stats["corrupt_sends"] += 1
        self.counts["crc_errors"] += oracle.crc_errors
        self.counts["framing_errors"] += oracle.framing_errors

    @rule(kind=st.sampled_from(["unknown_id", "robot_id", "bad_length"]), data=st.data())
    def good_crc_bad_message(self, kind, data):
        """A frame the CRC accepts but the robot must refuse: NAK with the right reason."""
        if kind == "unknown_id":
            msg_id = data.draw(st.integers(0, 0x7F).filter(lambda i: i not in HOST_IDS))
            body, reason = data.draw(st.binary(max_size=8)), NAK["UNKNOWN_MSG"]
        elif kind == "robot_id":
            msg_id = data.draw(st.integers(0x80, 0xFF))
            body, reason = data.draw(st.binary(max_size=8)), NAK["NOT_FOR_ROBOT"]
        else:
            msg = HOST_IDS[data.draw(st.sampled_from(sorted(HOST_IDS)))]
            n = data.draw(st.integers(0, protocol.definition.FRAME_MAX_BODY).filter(
                lambda k: k != msg.body_len))
            msg_id, body, reason = msg.id, bytes(n), NAK["BAD_LENGTH"]
        seq = self.w.sender.seq
        self.w.sender.seq += 1
        head = struct.pack("<BH", msg_id, seq) + body
        raw = protocol.cobs_encode(head + struct.pack("<H", protocol.crc16(head))) + b"\x00"
        before = self.w.outputs()
        frames = self.w.raw(raw, self.now)
        self._expect(frames, "NAK", msg_id, seq, reason)
        assert self.w.outputs() == before
        self.counts["unknown_msgs"] += 1
        self.stats["refused_frames"] += 1

    # --- what must hold after every step ----------------------------------------------------

    @invariant()
    def outputs_follow_the_mode(self):
        if not hasattr(self, "w"):
            return
        o = self.w.outputs()
        assert o.mode == self.mode, (o.mode, self.mode)
        event(f"mode {protocol.enum_name('MODE', self.mode)} reached")
        halt = o.drive_mN == 0 and o.brake1 == 1 and o.brake2 == 1
        off = o.drive_mN == 0 and o.brake1 == 0 and o.brake2 == 0
        if self.mode == MODE["IDLE"]:
            assert off
        elif self.mode in (MODE["SAFE"], MODE["STOPPED"], MODE["HALTED"]):
            assert halt
        elif self.mode == MODE["PARKED"]:
            assert o.drive_mN == 0 and o.brake1 == o.brake2
        elif self.mode == MODE["EXCITE"]:
            assert (o.drive_mN, o.brake1, o.brake2) == self.ex_out  # changed only at a step
        elif not self.stepped_since_start:
            assert off  # armed, but nothing moves before the first accepted pose
        if not self.started:
            assert self.mode in (MODE["IDLE"], MODE["STOPPED"]) and o.drive_mN == 0


# The model must be able to fail: each mutant core breaks one rule and the machine must notice.
MUTANTS = {
    "config_accepted_while_driving": (
        "mamr_core.c", "    if (mamr_ctrl_driving(self->ctrl)) {\n        nak(self, req, MAMR_NAK_REASON_BUSY);",
        "    if (0 && mamr_ctrl_driving(self->ctrl)) {\n        nak(self, req, MAMR_NAK_REASON_BUSY);"),
    "crc_errors_not_counted": (
        "mamr_core.c", "            count_error(self, &self->counters.crc_errors, 1);\n", ""),
    "excite_never_runs_out": (
        "mamr_core.c", "    } else if ((uint32_t)(t_us - e->since_us) >= e->duration_us) {",
        "    } else if (0) {"),
    "excite_applied_at_once": (
        "mamr_core.c", "    mamr_ctrl_excite(self->ctrl, now_us);\n    return 0;",
        "    mamr_ctrl_excite(self->ctrl, now_us);\n    self->ctrl->drive_mN = m.drive_mN;\n"
        "    return 0;"),
    "stale_stream_keeps_history": (
        "mamr_ctrl.c", "        c->have_pose = 0; /* stale stream", "        (void)0; /* stale stream"),
    "pivot_trim_without_a_brake": (
        "mamr_ctrl.c", "!c->anchor_valid || !(c->brake1 || c->brake2)) {", "!c->anchor_valid) {"),
    "pivot_trim_while_turning": (
        "mamr_ctrl.c", "mamr_abs32(c->err.de_theta_bam_s) > MAMR_PIVOT_TURNING_BAM_S", "0"),
    "align_never_turns_back": (
        "mamr_ctrl.c", "            c->dir = (int8_t)-c->dir;", "            (void)0;"),
    "no_yaw_damper": (
        "mamr_law_fuzzy.c", "s->r[SIDE] != 0 ? s->r[SIDE] : yaw_damp(p, in, out->u_raw)",
        "s->r[SIDE] != 0 ? s->r[SIDE] : 0 * yaw_damp(p, in, out->u_raw)"),
    "speed_interval_never_integrated": (
        "mamr_ctrl.c", "    later->pending = 1;\n", "    later->pending = 0;\n"),
    "speed_loop_integrates_against_a_brake": (
        "mamr_ctrl.c", "    if (c->speed_braked) {\n        c->speed_free_t_us",
        "    if (0) {\n        c->speed_free_t_us"),
}


@pytest.mark.parametrize("name", sorted(MUTANTS))
def test_the_model_catches_a_core_that_breaks_a_rule(name, tmp_path, monkeypatch):
    project = mutant_project(tmp_path, *MUTANTS[name])
    monkeypatch.setattr(Wire, "library", str(build_core_library(tmp_path / "lib", project)))
    with pytest.raises(AssertionError):
        run_state_machine_as_test(ProtocolMachine, settings=settings(
            # Up to 1,000 examples: a run stops at the first one the model catches, and the
            # yaw damper's mutant needed over 300 once the speed loop's timing changed the path.
            max_examples=1000, stateful_step_count=50, deadline=None, phases=[Phase.generate],
            database=None, suppress_health_check=list(HealthCheck),
            # One fixed search: a random one missed the stale-stream mutant once in ~10 runs.
            derandomize=True))


ProtocolMachine.TestCase.settings = settings(
    max_examples=int(os.environ.get("MAMR_STATE_MACHINE_EXAMPLES", "200")),
    stateful_step_count=50, deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
test_protocol_state_machine = ProtocolMachine.TestCase
