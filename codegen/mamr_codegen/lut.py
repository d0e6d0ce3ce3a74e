"""The fixed-point lookup table and the Python twin of its C lookup (bit-identical).

Table layout and arithmetic (mirrored line by line in firmware/lib/mamr_core/mamr_lut.c):

* Each input axis has a *warp*: a piecewise-linear map from the raw int16 input to a grid
  coordinate u in Q8 (cell = u >> 8, fraction = u & 255), stored as its values ("knots") at the
  edges of uniform bins 2^shift raw units wide. Locating an input is then a clamp, a shift, two
  knot reads and one 8x8 multiply: no search and no division. Between knots
  ``u = knot[b] + ((knot[b+1] - knot[b]) * off8) >> 8`` with off8 the input's position in its
  bin scaled to 0..255; the compiler keeps every knot step <= 255 (at most one cell per bin).
* The warp's shape comes from lut.breakpoints: grid node i sits where u = 256 i, so an adaptive
  placement still puts the nodes where F bends near a brake threshold (to within a bin).
* On a mirror-symmetric axis (universe [-h, h], mirrored breakpoints) the warp is odd about the
  axis centre: u = C +- W(|x|) with C = (n - 1) * 128, so u(-x) = 256 (n - 1) - u(x) exactly.
  Otherwise u = W(x - lo). Inputs are clamped to the universe first (saturation); u stays in
  [0, 256 (n - 1) - 1], so the cell is at most n - 2.
* Entries are int8 or int16 with ``entry_q`` fraction bits (F ~ entry / 2^entry_q); int8 entries
  are shifted left by 8 first so interpolation always runs at int16 precision.
* Seven linear interpolations (de_theta, then e_y, then e_theta), each
  ``round((256 a + (b - a) f) / 256)`` rounded half away from zero: odd under (a, b, f) ->
  (-b, -a, 256 - f), so on an antisymmetric table with odd warps the lookup of -x is exactly
  minus the lookup of x.
* That exactness halves the flash: when the lookup is odd and e_y has a node at 0 (odd point
  count), only the planes e_y >= 0 are stored (``Lut.stored_table``) and the C evaluates an input
  with e_y < 0 as minus the lookup of its mirror (each odd axis' sign test flipped). This twin
  keeps the whole table: the C's answers from the half must equal its answers from the whole,
  which is what the tests compare.
* Output raw F in Q``out_q``: F = raw / 2^out_q (MAMR_LUT_OUT_SCALE in the header).

Entries are the float design at the grid nodes (``fit = "nodes"``) or fitted so that the
interpolated surface, with the warps' own Q8 fractions, tracks it where the brake decision is
made (``"least_squares"``, see mamr_codegen.fitting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import breakpoints
from .errors import UserError
from .fitting import fit_entries
from .inference import FloatInference
from .model import INPUT_NAMES, Spec
from .units import from_raw, inputs_to_raw, round_half_away

FRAC_BITS = 8
FRAC_ONE = 1 << FRAC_BITS
MAX_KNOT_STEP = 255  # one knot step must fit the 8x8 multiply: at most one cell per bin
MAX_BINS = 256  # the bin index is a uint8_t


@dataclass(frozen=True)
class Warp:
    """One input axis: raw input -> Q8 grid coordinate (see the module docstring)."""

    name: str
    lo: int  # universe in raw units: inputs are clamped to [lo, hi]
    hi: int
    points: int  # grid nodes on this axis
    odd: bool  # u = center +- W(|x|) (mirror-symmetric axis) instead of W(x - lo)
    shift: int  # bin width 2^shift raw units
    knots: np.ndarray  # W at the bin edges, Q8, int64, len = bins + 1

    @property
    def center(self) -> int:
        """u at x = 0 on an odd axis (0 otherwise)."""
        return (self.points - 1) * (FRAC_ONE // 2) if self.odd else 0

    @property
    def bins(self) -> int:
        return len(self.knots) - 1

    def u(self, x) -> np.ndarray:
        """Q8 grid coordinate of raw inputs x (any int16), bit-identical to the C."""
        x = np.clip(np.asarray(x, dtype=np.int64), self.lo, self.hi)
        d = np.abs(x) if self.odd else x - self.lo
        w = _warp(self.knots, self.shift, d)
        return self.center + np.where(x < 0, -w, w) if self.odd else w

    def locate(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(cell, Q8 fraction) of raw inputs x."""
        u = self.u(x)
        return u >> FRAC_BITS, u & (FRAC_ONE - 1)

    def nodes(self) -> np.ndarray:
        """Raw input (float) where u = 256 i, i = 0..points-1: the grid nodes (the last one,
        which u never quite reaches, extrapolated)."""
        x = np.arange(self.lo, self.hi + 1)
        u = self.u(x).astype(float)
        # u is non-decreasing with steps; interpolate on its strictly increasing samples.
        keep = np.concatenate([[True], np.diff(u) > 0])
        targets = FRAC_ONE * np.arange(self.points, dtype=float)
        nodes = np.interp(targets, u[keep], x[keep].astype(float))
        slope = (u[-1] - u[0]) / max(1, self.hi - self.lo)
        nodes[-1] = self.hi + (targets[-1] - u[-1]) / slope
        if self.odd:
            nodes = 0.5 * (nodes - nodes[::-1])
        return nodes


def _warp(knots: np.ndarray, shift: int, d: np.ndarray) -> np.ndarray:
    """knot[b] + ((knot[b+1] - knot[b]) * off8) >> 8 for offsets d >= 0 from the axis origin."""
    b = d >> shift
    off8 = (d >> (shift - 8)) & 255 if shift >= 8 else (d << (8 - shift)) & 255
    return knots[b] + (((knots[b + 1] - knots[b]) * off8) >> 8)


def build_warp(name: str, lo: int, hi: int, target: np.ndarray) -> Warp:
    """The warp whose nodes sit at the raw breakpoints ``target`` (to within a bin).

    The ideal map is piecewise-linear through (target[i], 256 i); it is sampled at the edges of
    the widest uniform bins whose knot steps stay <= 255, rounded to integers, and pinned so
    that u stays below 256 (n - 1) at the universe's end."""
    n = len(target)
    target = np.asarray(target, dtype=float)
    odd = lo == -hi and np.allclose(target, -target[::-1], atol=0.5)
    grid = FRAC_ONE * np.arange(n, dtype=float)
    if odd:
        span = hi  # W on d = |x| in [0, hi], W(0) = 0, W(hi) <= C - 1
        top = (n - 1) * (FRAC_ONE // 2) - 1

        def ideal(d):
            return np.interp(d, target, grid) - (n - 1) * (FRAC_ONE // 2)
    else:
        span = hi - lo  # W on d = x - lo in [0, hi - lo], W(0) = 0, W(hi - lo) <= U - 1
        top = (n - 1) * FRAC_ONE - 1

        def ideal(d):
            return np.interp(lo + d, target, grid)

    if top < 1 or span < 1:
        raise UserError(f"lut: axis {name}: a raw range of {span} cannot hold {n} points")
    for shift in range(15, -1, -1):
        bins = (span >> shift) + 1
        if bins > MAX_BINS:
            break
        knots = _knots(ideal, span, shift, bins, top)
        if knots is not None:
            return Warp(name=name, lo=lo, hi=hi, points=n, odd=bool(odd), shift=shift, knots=knots)
    raise UserError(
        f"lut.points: axis {name}: expected at most one grid cell per {MAX_BINS}th of the raw "
        f"range {span} (knot steps <= {MAX_KNOT_STEP}), found {n} points placed too densely"
    )


def _knots(ideal, span: int, shift: int, bins: int, top: int) -> np.ndarray | None:
    """Integer knots for one bin width, or None when a step would exceed MAX_KNOT_STEP."""
    width = 1 << shift
    edges = np.arange(bins + 1) * width
    scale = top / ideal(float(span))
    values = ideal(np.minimum(edges, span).astype(float)) * scale
    # The last edge lies past the universe's end: continue the last bin's slope up to it, so
    # that u reaches ``top`` exactly at the end.
    start = edges[bins - 1]
    if span > start:
        values[bins] = values[bins - 1] + (top - values[bins - 1]) * width / (span - start)
    else:
        values[bins] = values[bins - 1]
    knots = round_half_away(values).astype(np.int64)
    knots[0] = 0
    knots = np.maximum.accumulate(knots)
    # Pin the end: u at the universe's end must stay below the last node.
    while int(_warp(knots, shift, np.array([span]))[0]) > top:
        knots[-1] -= 1
        knots = np.minimum.accumulate(knots[::-1])[::-1]
    steps = np.diff(knots)
    if np.any(steps > MAX_KNOT_STEP) or np.any(steps < 0):
        return None
    return knots


@dataclass(frozen=True)
class Lut:
    """A compiled table: everything the C header carries, as numpy arrays."""

    spec: Spec
    warps: tuple[Warp, Warp, Warp]  # per input: raw -> Q8 grid coordinate
    table: np.ndarray  # int64, shape (n_e_theta, n_e_y, n_de_theta)
    entry_bits: int
    entry_q: int

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grid nodes per input in raw units (float): where each warp's u is a multiple of 256."""
        return tuple(w.nodes() for w in self.warps)  # type: ignore[return-value]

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
        return tuple(w.points for w in self.warps)  # type: ignore[return-value]

    @property
    def half(self) -> bool:
        """True when only the e_y >= 0 half of the table is stored (``stored_table``): the
        lookup is exactly odd and e_y has a node at 0, so the firmware evaluates an input with
        e_y < 0 as -F(-x) on that half. Same answers, bit for bit; ~46 % less flash."""
        return self.is_odd and self.points[1] % 2 == 1

    @property
    def stored_table(self) -> np.ndarray:
        """The entries the firmware keeps: the e_y >= 0 planes when ``half``, else the table."""
        return self.table[:, self.points[1] // 2:, :] if self.half else self.table

    @property
    def table_bytes(self) -> int:
        """Flash taken by the stored entries alone."""
        return self.stored_table.size * self.entry_bits // 8

    @property
    def flash_bytes(self) -> int:
        """Flash taken by entries and warp knots (uint16)."""
        return self.table_bytes + sum(2 * len(w.knots) for w in self.warps)

    @property
    def is_odd(self) -> bool:
        """True when lookup(-x) == -lookup(x) exactly: odd warps and an antisymmetric table."""
        return all(w.odd for w in self.warps) and bool(np.all(self.table == -self.table[::-1, ::-1, ::-1]))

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
        cells = [w.locate(x) for w, x in zip(self.warps, (e_theta_bam, e_y_mm, de_theta_bam_s))]
        (i, fi), (j, fj), (k, fk) = cells
        t = self.table << self.pre_shift

        def edge(di: int, dj: int) -> np.ndarray:
            return lerp(t[i + di, j + dj, k], t[i + di, j + dj, k + 1], fk)

        c0 = lerp(edge(0, 0), edge(0, 1), fj)
        c1 = lerp(edge(1, 0), edge(1, 1), fj)
        return lerp(c0, c1, fi)

    def eval(self, e_theta, e_y, de_theta) -> np.ndarray:
        """Lookup on physical inputs (deg, m, deg/s) -> F in output units."""
        return self.eval_raw(*inputs_to_raw(e_theta, e_y, de_theta)) / self.out_scale


def lerp(a: np.ndarray, b: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """(256 a + (b - a) frac) / 256 rounded half away from zero (the C's mamr_lut_lerp)."""
    s = (np.asarray(a) << FRAC_BITS) + (np.asarray(b) - a) * frac
    half = 1 << (FRAC_BITS - 1)
    return np.where(s >= 0, (s + half) >> FRAC_BITS, -((-s + half) >> FRAC_BITS))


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


def is_antisymmetric(warps, node_values: np.ndarray) -> bool:
    """True when every warp is odd and F(-e) = -F(e) at the nodes (to float precision)."""
    mirrored = node_values[::-1, ::-1, ::-1]
    return all(w.odd for w in warps) and bool(np.all(np.abs(node_values + mirrored) <= 1e-9))


def compile_lut(
    spec: Spec,
    points: tuple[int, int, int] | None = None,
    entry_bits: int | None = None,
    placement=None,
    engine: FloatInference | None = None,
    fit: str | None = None,
) -> Lut:
    """Tabulate the float design on the warped grid; options default to the spec's [lut]."""
    points = tuple(points or spec.lut.points)
    entry_bits = entry_bits or spec.lut.entry_bits
    placement = placement if placement is not None else spec.lut.breakpoints
    engine = engine or FloatInference(spec)
    if placement == "uniform":
        targets = breakpoints.uniform(spec, points)
    elif placement == "adaptive":
        targets = breakpoints.adaptive(spec, points, engine)
    else:
        targets = breakpoints.explicit(spec, placement)
    warps = tuple(
        build_warp(name, lo, hi, target)
        for name, (lo, hi), target in zip(INPUT_NAMES, breakpoints.raw_universe(spec), targets)
    )
    nodes = [w.nodes() for w in warps]
    grid = np.meshgrid(*(from_raw(n, a) for n, a in zip(INPUT_NAMES, nodes)), indexing="ij")
    values = engine(*grid)
    antisymmetric = is_antisymmetric(warps, values)
    if (fit or spec.lut.fit) == "least_squares":
        values = fit_entries(spec, [w.locate for w in warps], values, engine)
    if antisymmetric:
        # Keep an antisymmetric design exactly antisymmetric in the integers (the fit samples
        # are random and would break it by a hair).
        values = 0.5 * (values - values[::-1, ::-1, ::-1])
    q = entry_q_for(spec, entry_bits)
    limit = (1 << (entry_bits - 1)) - 1
    table = np.clip(round_half_away(values * (1 << q)), -limit, limit).astype(np.int64)
    return Lut(spec=spec, warps=warps, table=table, entry_bits=entry_bits, entry_q=q)
