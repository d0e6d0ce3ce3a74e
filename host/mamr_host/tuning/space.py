"""What the tuner may change: membership functions, Algorithm 1 and firmware parameters.

Each :class:`Knob` has physical bounds and maps to [0, 1] for the optimiser. Membership knobs
move a term pair together (N is the mirror of P), so a tuned spec keeps the antisymmetry the
rule table relies on (F(-e) = -F(e)); Z terms keep their centre at 0. A candidate is the start
spec and the start parameters with the knob values written in.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mamr_codegen import protocol as definition
from mamr_codegen.model import Brake, Spec

from ..errors import UserError


@dataclass(frozen=True)
class Knob:
    """One searched quantity: ``kind`` mf / brake / param, its target and its bounds."""

    name: str
    kind: str
    lo: float
    hi: float
    unit: str
    integer: bool = False

    def decode(self, u: float) -> float:
        v = self.lo + (self.hi - self.lo) * float(np.clip(u, 0.0, 1.0))
        return float(round(v)) if self.integer else round(v, 6)

    def encode(self, v: float) -> float:
        return float(np.clip((v - self.lo) / (self.hi - self.lo), 0.0, 1.0))


def _mf(name, lo, hi, unit):
    return Knob(name, "mf", lo, hi, unit)


def _param(name, lo, hi):
    unit = {p.name: p.unit for p in definition.PARAMS}[name]
    return Knob(name, "param", lo, hi, unit, integer=True)


#: Every knob; ``--knobs`` picks a subset by name. Bounds: a factor of ~2-3 around the
#: hand-tuned design, inside what the spec loader and the firmware ranges accept.
KNOBS: tuple[Knob, ...] = (
    _mf("e_theta.slope", 0.05, 0.40, "1/deg"), _mf("e_theta.centre", 5.0, 30.0, "deg"),
    _mf("e_theta.z_sigma", 10.0, 50.0, "deg"),
    _mf("e_y.slope", 10.0, 60.0, "1/m"), _mf("e_y.centre", 0.05, 0.25, "m"),
    _mf("e_y.z_sigma", 0.03, 0.20, "m"),
    _mf("de_theta.slope", 0.08, 0.60, "1/(deg/s)"), _mf("de_theta.centre", 4.0, 25.0, "deg/s"),
    _mf("de_theta.z_sigma", 4.0, 25.0, "deg/s"),
    Knob("brake.threshold", "brake", 0.08, 0.25, "F"),
    Knob("brake.hysteresis_fraction", "brake", 0.0, 0.6, "of threshold"),
    _param("align_drive_mN", 2000, 8000), _param("drive_min_mN", 1000, 6000),
    _param("drive_max_mN", 4000, 15000), _param("kp_x_mN_per_m", 2000, 20000),
    _param("tol_y_um", 10000, 45000), _param("tol_theta_bam", 182, 910),
    _param("dwell_ms", 100, 1500), _param("est_alpha_q8", 64, 255),
    _param("est_beta_q16", 100, 3000),
    _param("speed_gain_mN_per_mm", 0, 60), _param("speed_trim_max_mN", 2000, 14000),
    _param("vref_mm_s_per_N", 20, 80), _param("vref_dead_mN", 500, 3500),
    _param("speed_settle_ms", 100, 1500),
    _param("steer_from_um", 300000, 1200000), _param("steer_bam_per_m", 0, 14564),
    _param("steer_max_bam", 1820, 10923),
)
DEFAULT_KNOBS = tuple(k.name for k in KNOBS)


def select(names: str | None) -> tuple[Knob, ...]:
    """The knobs named in a comma list (None: all); unknown names are a UserError."""
    if not names:
        return KNOBS
    by = {k.name: k for k in KNOBS}
    out = []
    for n in (s.strip() for s in names.split(",") if s.strip()):
        if n not in by:
            raise UserError(f"--knobs: unknown knob {n!r}; known: {', '.join(by)}")
        out.append(by[n])
    return tuple(out)


def _pair(spec: Spec, var: str) -> tuple[int, tuple]:
    idx = [v.name for v in spec.inputs].index(var)
    terms = {t.name: t for t in spec.inputs[idx].terms}
    if set(terms) != {"N", "Z", "P"} or terms["P"].mf != "sigmf" or terms["Z"].mf != "gaussmf":
        raise UserError(f"{spec.source}: inputs.{var}: the tuner needs terms N, Z, P as sigmf, "
                        f"gaussmf, sigmf; found {[(t.name, t.mf) for t in terms.values()]}")
    return idx, terms


def current(spec: Spec, params: dict[str, int], knob: Knob) -> float:
    """The knob's value in the start design."""
    if knob.kind == "param":
        return float(params[knob.name])
    if knob.kind == "brake":
        b = spec.brake
        return b.threshold if knob.name == "brake.threshold" else b.hysteresis / b.threshold
    var, what = knob.name.split(".")
    _idx, t = _pair(spec, var)
    slope, centre = t["P"].params
    return {"slope": slope, "centre": centre, "z_sigma": t["Z"].params[0]}[what]


def apply(spec: Spec, params: dict[str, int], knobs, values) -> tuple[Spec, dict[str, int]]:
    """The start design with ``values`` (physical, one per knob) written in."""
    params = dict(params)
    inputs = list(spec.inputs)
    brake = {"threshold": spec.brake.threshold, "fraction": spec.brake.hysteresis /
             spec.brake.threshold}
    for knob, v in zip(knobs, values):
        if knob.kind == "param":
            params[knob.name] = int(v)
        elif knob.kind == "brake":
            brake["threshold" if knob.name == "brake.threshold" else "fraction"] = v
        else:
            var, what = knob.name.split(".")
            idx, t = _pair(replace(spec, inputs=tuple(inputs)), var)
            slope, centre = t["P"].params
            sigma = t["Z"].params[0]
            slope, centre, sigma = (v if what == "slope" else slope, v if what == "centre"
                                    else centre, v if what == "z_sigma" else sigma)
            new = {"N": replace(t["N"], params=(-slope, -centre)),
                   "Z": replace(t["Z"], params=(sigma, t["Z"].params[1])),
                   "P": replace(t["P"], params=(slope, centre))}
            var_obj = inputs[idx]
            inputs[idx] = replace(var_obj, terms=tuple(new[x.name] for x in var_obj.terms))
    threshold = round(brake["threshold"], 4)
    b = Brake(threshold=threshold, hysteresis=round(threshold * brake["fraction"], 4))
    return replace(spec, inputs=tuple(inputs), brake=b), params
