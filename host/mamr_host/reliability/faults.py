"""Fault scenarios: each injects one fault into a SIL (or PIL) run and measures what happened.

Every ``measure_*`` function returns a plain dict of facts (times, counts, distances). The tests
in test_faults.py assert the named expectation on those facts; scripts/safety_figures.py calls
the same functions to fill the table of docs/safety.md, so no figure there is typed by hand.
"""

from __future__ import annotations

import bisect
import dataclasses
import math

import numpy as np
from mamr_host import protocol
from mamr_host.dynamics import DCMotorDrive
from mamr_host.dynamics.params import PRESETS
from mamr_host.scenarios import Goal, get_scenario
from mamr_host.sil import closed_loop
from mamr_host.sil.sil_engine import SilEngine
from mamr_host.wire import default_params
from .harness import (
    EEPROM,
    MODE,
    PARAMS,
    Wire,
    duplicated,
    held_between,
    invalid_between,
    moved_after,
    pose_fields,
    silent_between,
    swapped_pairs,
)

SCENARIO = get_scenario("full_parking")
PERIOD = 1.0 / SCENARIO.mocap_rate  # s, one control period
T_FAULT = 3.0  # s into the run: the robot is driving (ALIGN) by then
DURATION = 7.0  # s: long enough to see SAFE and the robot at rest afterwards
EPS = 1e-9


def timeout_s(scenario=SCENARIO) -> float:
    """The firmware's pose timeout in this scenario (its parameter, not a copy of the number)."""
    return {**default_params(), **scenario.params}["timeout_ms"] / 1000.0


class Delivered:
    """Wraps a pose filter and records what actually went to the firmware."""

    def __init__(self, inner=None) -> None:
        self.inner = inner
        self.sent: list = []  # (arrival time, sample)
        self.offered = 0

    def __call__(self, sample):
        self.offered += 1
        out = self.inner(sample) if self.inner else [sample]
        self.sent += [(sample.t_arrival, s) for s in out]
        return out

    def last_valid_before(self, t: float) -> float:
        """Arrival time of the last valid, finite pose delivered before t (s)."""
        times = [ta for ta, s in self.sent if ta < t - EPS and s.valid
                 and all(math.isfinite(v) for v in (s.x, s.y, s.theta))]
        return max(times)

    def invalid_count(self) -> int:
        return sum(1 for _ta, s in self.sent if pose_fields_valid(s) == 0)


def pose_fields_valid(sample) -> int:
    from mamr_host.wire import sample_pose_fields as engine_pose_fields

    return engine_pose_fields(sample)["valid"]


def _run(pose_filter=None, scenario=SCENARIO, duration=DURATION, engine=None,
         engine_kwargs=None, **kw):
    """One SIL run (``engine``: a SIL engine to use instead of a fresh one); returns the result,
    the raw TELEMETRY fields of every step (counters included, with ``t``) and the filter."""
    delivered = Delivered(pose_filter)
    eng = engine or SilEngine(**(engine_kwargs or {}))
    result = closed_loop.run(scenario, eng, duration=duration, pose_filter=delivered, **kw)
    return result, eng.telemetry_frames, delivered


def _safe_facts(result, delivered, t_fault: float) -> dict:
    """When SAFE came after the last good pose, whether it held, and whether the robot stopped."""
    rows = result.rows
    after = rows["t"] >= t_fault
    safe = (rows["mode"] == "SAFE") & after
    if not safe.any():
        return {"safe": False}
    i = int(np.flatnonzero(safe)[0])
    t_safe = float(rows["t"][i])
    t_last = delivered.last_valid_before(t_safe)
    tail = slice(i, None)
    halted = bool(np.all(rows["brake1"][tail] == 1) and np.all(rows["brake2"][tail] == 1)
                  and np.all(rows["drive"][tail] == 0.0))
    return {"safe": True, "t_safe": t_safe, "t_last_valid": t_last,
            "safe_after_s": round(t_safe - t_last, 6),
            "stayed_safe": bool(np.all(rows["mode"][tail] == "SAFE")), "halted": halted,
            "moved_after_m": moved_after(rows, t_safe + 0.3)}


def baseline() -> dict:
    result, tel, delivered = _run()
    return {"result": result, "telemetry": tel, "modes": set(result.rows["mode"].tolist()),
            "poses": delivered.offered}


# --- mocap dropouts, silence, latency ---------------------------------------------------------

def measure_dropout(length_s: float) -> dict:
    """Mocap loses the body for ``length_s`` (inf: for good) from T_FAULT: invalid frames."""
    result, tel, d = _run(invalid_between(T_FAULT, T_FAULT + length_s))
    facts = _safe_facts(result, d, T_FAULT)
    facts.update(poses=d.offered, invalid_sent=d.invalid_count(),
                 pose_rejects=tel[-1]["pose_rejects"] if tel else 0,
                 telemetry_modes_after=sorted({f["mode"] for f in tel if f["t"] > T_FAULT}),
                 modes=sorted(set(result.rows["mode"].tolist())), result=result)
    return facts


def measure_silence() -> dict:
    """No frame reaches the robot from T_FAULT on (network down, cable pulled)."""
    result, tel, d = _run(silent_between(T_FAULT, math.inf))
    facts = _safe_facts(result, d, T_FAULT)
    facts.update(poses=d.offered, lost=d.offered - len(d.sent),
                 telemetry_after=sum(1 for f in tel if f["t"] > T_FAULT), result=result)
    return facts


def measure_latency_spike(hold_s: float) -> dict:
    """Frames captured during ``hold_s`` arrive together, late (a stalled network or host)."""
    result, tel, d = _run(held_between(T_FAULT, T_FAULT + hold_s))
    facts = _safe_facts(result, d, T_FAULT)
    facts.update(poses=d.offered, delivered=len(d.sent),
                 pose_rejects=tel[-1]["pose_rejects"], steps=len(tel),
                 modes=sorted(set(result.rows["mode"].tolist())), result=result)
    return facts


def measure_duplicates() -> dict:
    """Every frame twice: the copies fail the monotonic timestamp rule and change nothing."""
    clean = baseline()["result"]
    result, tel, d = _run(duplicated())
    same = all(np.array_equal(clean.rows[c], result.rows[c])
               for c in ("x", "y", "theta", "mode", "brake1", "brake2", "drive"))
    return {"poses": d.offered, "sent": len(d.sent), "pose_rejects": tel[-1]["pose_rejects"],
            "steps": len(tel), "identical_to_clean_run": same,
            "modes": sorted(set(result.rows["mode"].tolist()))}


def measure_reordered() -> dict:
    """Pairs of frames swapped: the older of each pair is rejected, the robot keeps driving."""
    result, tel, d = _run(swapped_pairs())
    return {"poses": d.offered, "sent": len(d.sent), "pose_rejects": tel[-1]["pose_rejects"],
            "steps": len(tel), "modes": sorted(set(result.rows["mode"].tolist()))}


def measure_bad_values(field: str, value: float, every: int) -> dict:
    """Every ``every``-th frame carries ``field`` = ``value`` (NaN, inf, out of range)."""
    def corrupt(s):
        corrupt.n += 1
        if corrupt.n % every == 0:
            corrupt.times.add(round(s.t * 1e6))
            return [dataclasses.replace(s, **{field: value})]
        return [s]
    corrupt.n, corrupt.times = 0, set()
    result, tel, d = _run(corrupt)
    acted_on = sum(1 for f in tel if f["pose_t_us"] in corrupt.times)
    return {"poses": d.offered, "corrupted": len(corrupt.times), "sent_invalid":
            d.invalid_count(), "pose_rejects": tel[-1]["pose_rejects"], "acted_on": acted_on,
            "modes": sorted(set(result.rows["mode"].tolist()))}


def measure_bad_value_burst(length_s: float) -> dict:
    """NaN x for ``length_s`` from T_FAULT: sent as invalid; a long burst is a dropout."""
    def corrupt(s):
        return [dataclasses.replace(s, x=math.nan)] if T_FAULT <= s.t < T_FAULT + length_s \
            else [s]
    result, _tel, d = _run(corrupt)
    facts = _safe_facts(result, d, T_FAULT)
    facts.update(invalid_sent=d.invalid_count())
    return facts


# --- the link: bit flips both ways -------------------------------------------------------------

def _flip_bits(data: bytes, rate: float, rng: np.random.Generator) -> tuple[bytes, int]:
    """``data`` with each bit flipped independently with probability ``rate``."""
    bits = rng.random(len(data) * 8) < rate
    if not bits.any():
        return data, 0
    mask = np.packbits(bits.astype(np.uint8), bitorder="little")
    out = bytes(a ^ b for a, b in zip(data, mask.tobytes()))
    return out, int(bits.sum())


def _last_full_arrived(full_seqs: list[int], arrived: set[int], seq: int) -> bool:
    """True if the last full TELEMETRY sent before frame ``seq`` reached the host."""
    i = bisect.bisect_left(full_seqs, seq) - 1
    return i >= 0 and full_seqs[i] in arrived


def measure_bit_flips(rate: float = 1e-3, n_poses: int = 3000, seed: int = 7) -> dict:
    """START then ``n_poses`` poses at 100 Hz over a link flipping bits at ``rate`` per bit in
    both directions. The host's FrameReader is the oracle for what arrived intact."""
    rng = np.random.default_rng(seed)
    w = Wire()
    w.send("START", 0)  # armed over a clean link: the test is about the stream that follows
    oracle = protocol.FrameReader()  # what the firmware should see
    clean_up = protocol.FrameReader()  # robot -> host, before the flips
    host = protocol.FrameReader()  # robot -> host, after the flips (what the host gets)
    sent_t: dict[int, int] = {}
    intact_poses: set[int] = set()
    flipped_frames = flipped_bits_down = flipped_bits_up = 0
    telemetry_clean: list = []
    telemetry_host: list = []
    modes = set()
    for k in range(1, n_poses + 1):
        now = k * 10_000
        seq = w.sender.seq
        fields = pose_fields(1_000_000 + now, 0.0, 0.3, 10.0)
        sent_t[seq] = fields["t_us"]
        raw, nbits = _flip_bits(w.frame_bytes("POSE", **fields), rate, rng)
        flipped_frames += nbits > 0
        flipped_bits_down += nbits
        intact_poses |= {f.seq for f in oracle.feed(raw) if f.name == "POSE"}
        w.core.rx(raw, now)
        up = w.core.tx()
        up_flipped, nbits = _flip_bits(up, rate, rng)
        flipped_bits_up += nbits
        telemetry_clean += [f for f in clean_up.feed(up) if f.name == "TELEMETRY"]
        telemetry_host += [f for f in host.feed(up_flipped) if f.name == "TELEMETRY"]
        modes.add(w.core.mode)
    acted = {f.fields["pose_seq"] for f in telemetry_clean}
    wrong_time = [f for f in telemetry_clean if sent_t.get(f.fields["pose_seq"])
                  != f.fields["pose_t_us"]]
    last = telemetry_clean[-1].fields
    # A frame is misread when what it carries differs from what was sent: for a
    # TELEMETRY_COMPACT its own fields. The fields it stands on (carried forward from the last
    # full TELEMETRY the host got) are stale when a full one was lost since: counted apart, and
    # each stale one must have such a lost full one before it.
    head = [x.name for x in protocol.message_by_name("TELEMETRY_COMPACT").fields]
    clean_by_seq = {f.seq: f.fields for f in telemetry_clean}

    def carried(f) -> dict:
        return {k: f.fields[k] for k in head} if f.compact else f.fields

    host_mismatch = [f for f in telemetry_host if f.seq not in clean_by_seq or
                     carried(f) != {k: clean_by_seq[f.seq][k] for k in carried(f)}]
    stale = [f for f in telemetry_host if f.compact and f not in host_mismatch
             and clean_by_seq[f.seq] != f.fields]
    full_seqs = [f.seq for f in telemetry_clean if not f.compact]
    host_seqs = {f.seq for f in telemetry_host}
    unexplained = [f for f in stale if _last_full_arrived(full_seqs, host_seqs, f.seq)]
    return {
        "rate_per_bit": rate, "poses_sent": n_poses, "frames_hit": flipped_frames,
        "bits_flipped_to_robot": flipped_bits_down, "bits_flipped_to_host": flipped_bits_up,
        "oracle_rejected": oracle.crc_errors + oracle.framing_errors,
        "firmware_rejected": last["crc_errors"] + last["framing_errors"],
        "firmware_crc_errors": last["crc_errors"], "oracle_crc_errors": oracle.crc_errors,
        "firmware_framing_errors": last["framing_errors"],
        "oracle_framing_errors": oracle.framing_errors,
        "intact_poses": len(intact_poses), "steps": len(telemetry_clean),
        "acted_on_damaged": len(acted - intact_poses), "intact_not_acted_on":
            len(intact_poses - acted), "telemetry_wrong_time": len(wrong_time),
        "telemetry_sent": len(telemetry_clean), "telemetry_received": len(telemetry_host),
        "host_rejected": host.crc_errors + host.framing_errors,
        "host_accepted_damaged": len(host_mismatch),
        "host_stale_carried": len(stale), "host_stale_carried_unexplained": len(unexplained),
        "modes": sorted(protocol.enum_name("MODE", m) for m in modes),
    }


# --- actuators: stuck brake, motor dead zone -------------------------------------------------

class _StopAt(SilEngine):
    """A SIL engine whose operator sends STOP at ``t_stop`` (the host's STOP button)."""

    t_stop = math.inf

    def poll(self, t: float) -> None:
        super().poll(t)
        if t >= self.t_stop and self.core.mode != MODE["STOPPED"]:
            self.stop(t)


def measure_stuck_brake(which: int, stuck_on: bool, t_stop: float = 12.0,
                        duration: float = 15.0) -> dict:
    """Brake ``which`` (1 or 2) ignores its command (held on or off); STOP at ``t_stop``."""
    real_robot = closed_loop.Robot

    class StuckRobot(real_robot):
        def step(self, state, brake1, brake2, F_d, dt):
            if which == 1:
                brake1 = int(stuck_on)
            else:
                brake2 = int(stuck_on)
            return super().step(state, brake1, brake2, F_d, dt)

    class Engine(_StopAt):
        pass

    Engine.t_stop = t_stop
    closed_loop.Robot = StuckRobot
    try:
        result, _tel, _d = _run(duration=duration, engine=Engine())
    finally:
        closed_loop.Robot = real_robot
    rows = result.rows
    parked = rows["mode"] == "PARKED"
    false_park = 0
    if parked.any():
        for i in np.flatnonzero(parked):
            _ex, ey, eth = closed_loop.goal_errors(SCENARIO, rows["x"][i], rows["y"][i],
                                                  rows["theta"][i])
            false_park += not (abs(ey) <= closed_loop.TOL_Y
                               and abs(eth) <= closed_loop.TOL_THETA_DEG)
    before_stop = rows["t"] < t_stop
    return {"modes_before_stop": sorted(set(rows["mode"][before_stop].tolist())),
            "final_mode": str(rows["mode"][-1]), "parked": bool(parked.any()),
            "false_park_rows": int(false_park),
            "stop_distance_m": moved_after(rows, t_stop),
            "moved_2s_after_stop_m": moved_after(rows, t_stop + 2.0),
            "halted_after_stop": bool(np.all(rows["drive"][~before_stop] == 0.0))}


def measure_dead_zone(stiction_n: float, drive_min_mn: int, duration: float = 20.0,
                      speed_gain: int | None = None) -> dict:
    """Motor dead zone ``stiction_n`` N vs the firmware's ``drive_min_mN``: aligned start, goal
    1.5 m ahead, so everything hangs on APPROACH_X moving the robot the last stretch.
    ``speed_gain``: the drive speed loop's ``speed_gain_mN_per_mm`` (None: the default; 0: the
    fixed forces of the sequence alone)."""
    extra = {} if speed_gain is None else {"speed_gain_mN_per_mm": int(speed_gain)}
    name = f"_dead_zone_{stiction_n:g}"
    PRESETS[name] = PRESETS["paper_093_dc"].replace(drive=DCMotorDrive(stiction=stiction_n))
    try:
        sc = SCENARIO.with_overrides(
            name=f"dead_zone_{stiction_n:g}N_min_{drive_min_mn}mN", c0=(0.0, 0.0, 0.0),
            goal=Goal(1.5, 0.0, 0.0), preset=name, duration=duration,
            params={"kp_x_mN_per_m": 10000, "drive_max_mN": 8000, "drive_min_mN": drive_min_mn,
                    "dwell_ms": 200, **extra})
        result, _tel, _d = _run(scenario=sc, duration=duration)
    finally:
        del PRESETS[name]
    rows = result.rows
    ex, _ey, _eth = closed_loop.goal_errors(sc, rows["x"][-1], rows["y"][-1], rows["theta"][-1])
    approach = rows["mode"] == "APPROACH_X"
    return {"stiction_N": stiction_n, "drive_min_mN": drive_min_mn,
            "final_mode": str(rows["mode"][-1]), "e_x_final_m": round(ex, 4),
            "reached_approach": bool(approach.any()),
            "parked": bool((rows["mode"] == "PARKED").any()),
            "safe": bool((rows["mode"] == "SAFE").any()),
            "moved_last_5s_m": moved_after(rows, duration - 5.0),
            "summary": result.summary()}


# --- EEPROM corrupted between runs -------------------------------------------------------------

def saved_image() -> bytes:
    """The image a robot persists after tuning timeout_ms and saving."""
    w = Wire()
    w.set_param("timeout_ms", 400)
    w.send("SAVE_PARAMS")
    image = w.core.take_eeprom()
    assert image is not None
    return image


CORRUPTION_KINDS = ("bit_flip", "truncated", "erased", "foreign_magic", "other_firmware_layout",
                    "value_out_of_range")


def corruptions(image: bytes) -> dict[str, tuple[bytes, str]]:
    """Ways an EEPROM image goes bad between runs -> (image, expected INFO eeprom_status)."""
    n = protocol.definition.eeprom_image_len()
    flipped = bytearray(image)
    flipped[n // 2] ^= 0x10
    values = protocol.unpack_eeprom(image)
    values[protocol.param_by_name("timeout_ms").id] = 0  # below its minimum, CRC recomputed
    magic = bytearray(image)
    magic[0] ^= 0xFF
    layout = bytearray(image)
    layout[2] ^= 0x01
    layout[n - 2:n] = protocol.crc16(bytes(layout[:n - 2])).to_bytes(2, "little")
    return {
        "bit_flip": (bytes(flipped), "BAD_CRC"),
        "truncated": (image[: n // 2], "SHORT"),
        "erased": (b"\xff" * n, "BLANK"),
        "foreign_magic": (bytes(magic), "BAD_MAGIC"),
        "other_firmware_layout": (bytes(layout), "BAD_LAYOUT"),
        "value_out_of_range": (protocol.pack_eeprom(values), "BAD_RANGE"),
    }


def measure_eeprom(kind: str) -> dict:
    image, want = corruptions(saved_image())[kind]
    w = Wire(image)
    info = w.info()
    params = {p.name: w.param(p.name) for p in PARAMS}
    defaults = {p.name: Wire().param(p.name) for p in PARAMS}
    o = w.outputs()
    return {"status": protocol.enum_name("EEPROM_STATUS", info["eeprom_status"]),
            "expected": want, "defaults_loaded": params == defaults,
            "mode": protocol.enum_name("MODE", info["mode"]),
            "outputs_off": (o.drive_mN, o.brake1, o.brake2) == (0, 0, 0)}


def measure_eeprom_run() -> dict:
    """A closed-loop run booted from a corrupt image behaves exactly as one from a blank one."""
    image, _ = corruptions(saved_image())["bit_flip"]
    clean, _tel, _d = _run()
    corrupt, _tel2, _d2 = _run(engine_kwargs={"eeprom": image})
    same = all(np.array_equal(clean.rows[c], corrupt.rows[c]) for c in ("x", "y", "mode"))
    return {"identical_to_blank_eeprom_run": same}


# --- PIL ---------------------------------------------------------------------------------------

def measure_pil_dropout(length_s: float = 0.5, t_fault: float = 1.0,
                        duration: float = 2.5) -> dict:
    """The 500 ms dropout on the real AVR image in simavr: brake pins and telemetry."""
    d = Delivered(invalid_between(t_fault, t_fault + length_s))
    result = closed_loop.run(SCENARIO, "pil", duration=duration, pose_filter=d)
    rows = result.rows
    both = (rows["brake1"] == 1) & (rows["brake2"] == 1) & (rows["t"] >= t_fault)
    if not both.any():
        return {"safe": False}
    i = int(np.flatnonzero(both)[0])
    t_safe = float(rows["t"][i])
    t_last = d.last_valid_before(t_safe)
    after = [tel.mode for tel in result.telemetry if tel.t > t_fault + length_s]
    return {"safe": True, "t_safe": t_safe, "safe_after_s": round(t_safe - t_last, 6),
            "brakes_held": bool(np.all(rows["brake1"][i:] == 1) and np.all(rows["brake2"][i:] == 1)),
            "telemetry_modes_after": sorted(set(after))}


__all__ = [n for n in dir() if n.startswith("measure_")] + ["timeout_s", "PERIOD", "EEPROM"]
