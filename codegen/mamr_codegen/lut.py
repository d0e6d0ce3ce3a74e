"""The fixed-point lookup table and the Python twin of its C lookup (bit-identical).

Table layout and arithmetic (mirrored line by line in firmware/lib/mamr_core/mamr_lut.c):

* Three axes (e_theta, e_y, de_theta) of raw int16 breakpoints ``bp``; an input is clamped to
  [bp[0], bp[n-1]] (saturation at the universe bounds), then the cell i is the largest with
  bp[i] <= x, i <= n-2.
* The fraction inside a cell needs no division: each cell stores ``inv[i] = round(2^30 / w)``
  with w = bp[i+1] - bp[i], and ``frac = min(((x - bp[i]) * inv[i] + 2^14) >> 15, 2^15)`` is
  Q15 (0..32768). Products fit in 32 bits: (x - bp[i]) * inv[i] <= w * inv[i] ~ 2^30.
* Entries are int8 or int16 with ``entry_q`` fraction bits (F ~ entry / 2^entry_q); int8 entries
  are shifted left by 8 first so interpolation always runs at int16 precision.
* Seven linear interpolations (de_theta, then e_y, then e_theta), each
  ``a + rshift_round((b - a) * frac, 15)`` with rounding half away from zero so the lookup of
  -x mirrors the lookup of x. |b - a| <= 65535 and frac <= 32768 keep the product in int32.
* Output raw F in Q``out_q``: F = raw / 2^out_q (MAMR_LUT_OUT_SCALE in the header).

Entries are the float design at the breakpoints (``fit = "nodes"``) or fitted so that the
interpolated surface tracks it where the brake decision is made (``"least_squares"``, see
mamr_codegen.fitting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import breakpoints
from .errors import UserError
from .fitting import fit_entries
from .inference import FloatEngine
from .model import INPUT_NAMES, Spec
from .units import from_raw, inputs_to_raw, round_half_away

FRAC_BITS = 15
INV_BITS = 30
FRAC_ONE = 1 << FRAC_BITS


@dataclass(frozen=True)
class Lut:
    """A compiled table: everything the C header carries, as numpy arrays."""

    spec: Spec
    axes: tuple[np.ndarray, np.ndarray, np.ndarray]  # raw breakpoints per input, int64
    inv: tuple[np.ndarray, np.ndarray, np.ndarray]  # round(2^30 / cell width), int64
    table: np.ndarray  # int64, shape (n_e_theta, n_e_y, n_de_theta)
    entry_bits: int
    entry_q: int

    @property
    def pre_shift(self) -> int:
        """Left shift that brings an entry to int16 precision before interpolation."""
        return 16 - self.entry_bits

    @property
    def out_q(self) -> int:
        """Fraction bits of the lookup's int16 output."""
        return self.entry_q + self.pre_shift

    @property
    def out_scale(self) -> int:
        """raw F = round(F * out_scale)."""
        return 1 << self.out_q

    @property
    def points(self) -> tuple[int, int, int]:
        return tuple(len(a) for a in self.axes)  # type: ignore[return-value]

    @property
    def table_bytes(self) -> int:
        """Flash taken by the entries alone."""
        return self.table.size * self.entry_bits // 8

    @property
    def flash_bytes(self) -> int:
        """Flash taken by entries, breakpoints (int16) and reciprocal widths (uint32)."""
        return self.table_bytes + sum(2 * len(a) + 4 * (len(a) - 1) for a in self.axes)

    @property
    def brake_on_raw(self) -> int:
        """Algorithm-1 threshold as a raw output: |F| >= this engages a brake."""
        return int(round_half_away(self.spec.brake.threshold * self.out_scale))

    @property
    def brake_off_raw(self) -> int:
        """Hysteresis release level as a raw output: an engaged brake holds while |F| >= this."""
        return int(round_half_away(self.spec.brake.release * self.out_scale))

    def eval_raw(self, e_theta_bam, e_y_mm, de_theta_bam_s) -> np.ndarray:
        """Integer lookup on raw int16 inputs, bit-identical to mamr_lut_eval()."""
        cells = [_locate(bp, inv, x) for bp, inv, x in zip(self.axes, self.inv, (e_theta_bam, e_y_mm, de_theta_bam_s))]
        (i, fi), (j, fj), (k, fk) = cells
        t = self.table << self.pre_shift

        def corner(di: int, dj: int) -> np.ndarray:
            return _lerp(t[i + di, j + dj, k], t[i + di, j + dj, k + 1], fk)

        c0 = _lerp(corner(0, 0), corner(0, 1), fj)
        c1 = _lerp(corner(1, 0), corner(1, 1), fj)
        return _lerp(c0, c1, fi)

    def eval(self, e_theta, e_y, de_theta) -> np.ndarray:
        """Lookup on physical inputs (deg, m, deg/s) -> F in output units."""
        return self.eval_raw(*inputs_to_raw(e_theta, e_y, de_theta)) / self.out_scale


def _locate(bp: np.ndarray, inv: np.ndarray, x) -> tuple[np.ndarray, np.ndarray]:
    """Cell index and Q15 fraction of x on one axis (after saturation)."""
    x = np.clip(np.asarray(x, dtype=np.int64), bp[0], bp[-1])
    i = np.clip(np.searchsorted(bp, x, side="right") - 1, 0, len(bp) - 2)
    frac = ((x - bp[i]) * inv[i] + (1 << (FRAC_BITS - 1))) >> FRAC_BITS
    return i, np.minimum(frac, FRAC_ONE)


def _lerp(a: np.ndarray, b: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """a + (b - a) * frac / 2^15, rounded half away from zero (as in C)."""
    p = (b - a) * frac
    half = 1 << (FRAC_BITS - 1)
    step = np.where(p >= 0, (p + half) >> FRAC_BITS, -((-p + half) >> FRAC_BITS))
    return a + step


def entry_q_for(spec: Spec, entry_bits: int) -> int:
    """Largest number of fraction bits that still holds the whole output universe."""
    limit = (1 << (entry_bits - 1)) - 1
    bound = max(abs(spec.output.lo), abs(spec.output.hi))
    if bound > limit:
        raise UserError(
            f"{spec.source}: output.universe: expected |bound| <= {limit} for {entry_bits}-bit "
            f"entries, found {bound:g}"
        )
    q = 0
    while bound * (1 << (q + 1)) <= limit:
        q += 1
    return q


def is_antisymmetric(axes, node_values: np.ndarray) -> bool:
    """True when the grid is mirror-symmetric and F(-e) = -F(e) on it (to float precision)."""
    symmetric = all(np.array_equal(a, -a[::-1]) for a in axes)
    mirrored = node_values[::-1, ::-1, ::-1]
    return symmetric and bool(np.all(np.abs(node_values + mirrored) <= 1e-9))


def compile_lut(
    spec: Spec,
    points: tuple[int, int, int] | None = None,
    entry_bits: int | None = None,
    placement=None,
    engine: FloatEngine | None = None,
    fit: str | None = None,
) -> Lut:
    """Tabulate the float design on the breakpoint grid; options default to the spec's [lut]."""
    points = tuple(points or spec.lut.points)
    entry_bits = entry_bits or spec.lut.entry_bits
    placement = placement if placement is not None else spec.lut.breakpoints
    engine = engine or FloatEngine(spec)
    if placement == "uniform":
        axes = breakpoints.uniform(spec, points)
    elif placement == "adaptive":
        axes = breakpoints.adaptive(spec, points, engine)
    else:
        axes = breakpoints.explicit(spec, placement)
    grid = np.meshgrid(*(from_raw(n, a) for n, a in zip(INPUT_NAMES, axes)), indexing="ij")
    values = engine(*grid)
    antisymmetric = is_antisymmetric(axes, values)
    if (fit or spec.lut.fit) == "least_squares":
        values = fit_entries(spec, axes, values, engine)
    if antisymmetric:
        # Keep an antisymmetric design exactly antisymmetric in the integers (the fit samples
        # are random and would break it by a hair).
        values = 0.5 * (values - values[::-1, ::-1, ::-1])
    q = entry_q_for(spec, entry_bits)
    limit = (1 << (entry_bits - 1)) - 1
    table = np.clip(round_half_away(values * (1 << q)), -limit, limit).astype(np.int64)
    inv = tuple(round_half_away((1 << INV_BITS) / np.diff(a)).astype(np.int64) for a in axes)
    return Lut(spec=spec, axes=tuple(axes), inv=inv, table=table, entry_bits=entry_bits, entry_q=q)
