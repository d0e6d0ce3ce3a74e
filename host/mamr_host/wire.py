"""Wire units and framing on the host: the one place where physical values become protocol
integers and back.

:mod:`mamr_host.protocol` packs and unpacks frames from the protocol definition; this module
says what the integers *mean* (the unit table of ``docs/architecture.md``):

* units: metres <-> micrometres, radians / degrees <-> binary angles (65536 per turn);
* the POSE encoder (:func:`pose_fields`; every host sender uses it, so SIL, PIL, the stream,
  the fuzz seeds and the reliability tests round the same way);
* the TELEMETRY decoder (:func:`decode_telemetry` -> :class:`Telemetry` in physical units);
* the scale of the law output (:func:`law_out_scale`: computed from the spec, never parsed from
  a header);
* the counters TELEMETRY carries (:data:`CORE_COUNTERS`, :data:`TELEMETRY_COUNTERS`);
* the host's sequence counter and frame encoder (:class:`FrameSender`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mamr_codegen import protocol as definition

from . import protocol

BAM_PER_TURN = 65536
DEG_PER_BAM = 360.0 / BAM_PER_TURN
US_PER_S = 1_000_000

#: The core's link counters (``mamr_counters_t``, in its field order).
CORE_COUNTERS = ("crc_errors", "framing_errors", "unknown_msgs", "pose_rejects", "pose_gaps",
                 "tx_overruns")
#: Every counter-like TELEMETRY field the host watches for rises (the core's, then the HAL's).
TELEMETRY_COUNTERS = CORE_COUNTERS + ("faults", "uart_overruns", "uart_frame_errors")

#: The TELEMETRY field that carries the control law's output (raw integer).
LAW_OUT_FIELD = "law_out_raw"


# --- units ----------------------------------------------------------------------------------

def to_um(m: float) -> int:
    """Metres (or seconds) -> micro-units, rounded half to even."""
    return int(round(m * 1e6))


def _turns_to_bam(turns: float) -> int:
    return int(round(turns * BAM_PER_TURN)) % BAM_PER_TURN


def to_bam(rad: float) -> int:
    """Angle in rad -> unsigned binary angle (wraps)."""
    return _turns_to_bam(rad / (2.0 * math.pi))


def deg_to_bam(deg: float) -> int:
    """Angle in deg -> unsigned binary angle (wraps)."""
    return _turns_to_bam(deg / 360.0)


def signed_bam(bam: int) -> int:
    """Unsigned binary angle -> the same angle in [-32768, 32767]."""
    return (bam + BAM_PER_TURN // 2) % BAM_PER_TURN - BAM_PER_TURN // 2


def to_bam_signed(rad: float) -> int:
    return signed_bam(to_bam(rad))


def bam_to_deg(bam: int) -> float:
    return bam * DEG_PER_BAM


def bam_to_rad(bam: int) -> float:
    return bam * 2.0 * math.pi / BAM_PER_TURN


# --- POSE -----------------------------------------------------------------------------------

def pose_fields(t_us: int, x: float, y: float, theta: float, valid: bool = True, *,
                deg: bool = False) -> dict:
    """The POSE body of a pose (x, y in m; heading theta in rad, in deg with ``deg``) captured
    at ``t_us`` (us, wraps). A pose that is flagged invalid, not finite or outside
    ``POSE_LIMIT_UM`` goes out invalid, with zero position and heading: never held."""
    ok = bool(valid) and all(math.isfinite(v) for v in (x, y, theta))
    x_um, y_um = (to_um(x), to_um(y)) if ok else (0, 0)
    limit = definition.POSE_LIMIT_UM
    if not (-limit <= x_um <= limit and -limit <= y_um <= limit):
        ok, x_um, y_um = False, 0, 0
    yaw_bam = (deg_to_bam(theta) if deg else to_bam(theta)) if ok else 0
    return {"t_us": int(t_us) & 0xFFFFFFFF, "x_um": x_um, "y_um": y_um, "yaw_bam": yaw_bam,
            "valid": int(ok)}


def sample_pose_fields(sample, t_us: int | None = None) -> dict:
    """POSE body of a pose object with t (s), x, y, theta (rad), valid: a model
    :class:`~mamr_host.dynamics.sensor.PoseSample` or a source's
    :class:`~mamr_host.sources.Pose`; ``t_us`` replaces its capture time."""
    t_us = to_um(sample.t) if t_us is None else t_us
    return pose_fields(t_us, sample.x, sample.y, sample.theta, sample.valid)


def goal_params(goal) -> dict[str, int]:
    """A :class:`~mamr_host.scenarios.Goal` as firmware parameters."""
    return {"goal_x_um": to_um(goal.x), "goal_y_um": to_um(goal.y),
            "goal_beta_bam": to_bam_signed(goal.beta), "free_x": int(goal.free_x)}


# --- the law output's scale -----------------------------------------------------------------

@dataclass(frozen=True)
class OutputScaling:
    """How the firmware represents F for a spec: raw = round(F * out_scale)."""

    out_scale: int
    brake_on_raw: int  # default of the brake_on_raw parameter
    brake_off_raw: int  # default of the brake_off_raw parameter
    #: the spec's [params]: (name, value) defaults the header compiles in over the protocol's
    params: tuple[tuple[str, int], ...] = ()


_SCALINGS: dict[str, OutputScaling] = {}


def scaling_of(spec) -> OutputScaling:
    """:func:`output_scaling` of a parsed :class:`mamr_codegen.spec.Spec`."""
    from mamr_codegen.lut import entry_q_for
    from mamr_codegen.units import round_half_away

    bits = spec.lut.entry_bits
    scale = 1 << (entry_q_for(spec, bits) + 16 - bits)
    raw = lambda v: int(round_half_away(v * scale))
    return OutputScaling(scale, raw(spec.brake.threshold), raw(spec.brake.release),
                         tuple(spec.params))


def output_scaling(spec_path=None) -> OutputScaling:
    """The LUT's output Q format and Algorithm-1 defaults of a spec file (default: the shipped
    spec), without compiling the table."""
    from mamr_codegen.spec import DEFAULT_SPEC, load_spec

    spec_path = DEFAULT_SPEC if spec_path is None else spec_path
    key = str(spec_path)
    if key not in _SCALINGS:
        _SCALINGS[key] = scaling_of(load_spec(spec_path))
    return _SCALINGS[key]


#: Laws whose output is not the fuzzy F: raw units per reported unit (the SMC law reports its
#: surface s in BAM, read as degrees).
LAW_OUT_SCALES = {"smc": BAM_PER_TURN / 360.0}


def law_out_scale(law: str = "fuzzy", spec=None) -> float:
    """Raw law output per reported unit: the fuzzy F's scale of the parsed ``spec``
    (:class:`mamr_codegen.spec.Spec`; default the shipped spec), or a law's own
    (:data:`LAW_OUT_SCALES`). ``law`` is a LAW enum name, any case."""
    name = law.lower()
    if name in LAW_OUT_SCALES:
        return LAW_OUT_SCALES[name]
    return output_scaling().out_scale if spec is None else scaling_of(spec).out_scale


def default_params(spec_path=None) -> dict[str, int]:
    """The firmware's compiled parameter defaults (LUT-derived ones and [params] from the spec)."""
    return params_for(output_scaling(spec_path))


def params_for(sc: OutputScaling) -> dict[str, int]:
    """Compiled parameter defaults, with the LUT-derived ones and the spec's [params] of ``sc``
    (what mamr_params.c's table holds for that spec's header)."""
    symbols = {"MAMR_LUT_BRAKE_ON_RAW": sc.brake_on_raw, "MAMR_LUT_BRAKE_OFF_RAW": sc.brake_off_raw}
    out = {p.name: (symbols[p.default] if isinstance(p.default, str) else p.default)
           for p in definition.PARAMS}
    out.update(sc.params)
    return out


# --- TELEMETRY ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Telemetry:
    """What one control step reported, in physical units."""

    t: float  # s, host time the step ran
    pose_seq: int
    mode: str  # MODE enum name
    brake1: int  # 0/1
    brake2: int  # 0/1
    drive: float  # N
    F: float  # law output, reported units (fuzzy F; SMC: s in deg)
    e_x: float  # m, goal frame
    e_y: float  # m, goal frame
    e_theta: float  # deg
    de_theta: float  # deg/s
    halt_reason: str = "NONE"  # HALT_REASON enum name (why the mode is HALTED)
    attempts: int = 0  # re-alignments since START
    law_out_raw: int = 0  # the law output as sent (raw integer)
    # What the HAL measures and counts (not the controller's decisions; SIL and PIL differ):
    compute_us: int = field(default=0, compare=False)  # us, control-step compute time
    counters: dict = field(default_factory=dict, compare=False)  # TELEMETRY_COUNTERS by name


def mode_name(value: int) -> str:
    return protocol.enum_name("MODE", value)


def decode_telemetry(t: float, f: dict, out_scale: float) -> Telemetry:
    """TELEMETRY frame fields -> physical units (every host reader of TELEMETRY uses this)."""
    bits = f["outputs"]
    raw = f[LAW_OUT_FIELD]
    return Telemetry(
        t=t, pose_seq=f["pose_seq"], mode=mode_name(f["mode"]), brake1=bits & 1,
        brake2=(bits >> 1) & 1, drive=f["drive_mN"] / 1000.0, F=raw / out_scale,
        e_x=f["e_x_um"] / 1e6, e_y=f["e_y_um"] / 1e6, e_theta=bam_to_deg(f["e_theta_bam"]),
        de_theta=bam_to_deg(f["de_theta_bam_s"]),
        halt_reason=protocol.enum_name("HALT_REASON", f["halt_reason"]), attempts=f["attempts"],
        law_out_raw=raw, compute_us=f["compute_us"],
        counters={k: f[k] for k in TELEMETRY_COUNTERS})


# --- framing --------------------------------------------------------------------------------

class FrameSender:
    """The host's sequence counter and frame encoder: each :meth:`frame` takes the next seq.

    ``first`` is the seq of the first frame (0 for the engines; 1 for the serial client, whose
    counter starts after a handshake frame of seq 0 would be ambiguous)."""

    def __init__(self, first: int = 0) -> None:
        self.seq = first & 0xFFFF

    def take(self) -> int:
        """The next seq (and advance the counter)."""
        seq, self.seq = self.seq, (self.seq + 1) & 0xFFFF
        return seq

    def frame(self, name: str, **fields) -> bytes:
        """Wire bytes of frame ``name`` with the next seq."""
        return protocol.encode_frame(name, self.take(), **fields)
