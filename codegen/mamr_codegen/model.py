"""The controller design as plain immutable data (what a validated spec becomes).

Everything downstream (float inference, LUT compiler, C emitter, .fis export) reads these types
and nothing else, so there is one loader and one meaning for each field.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass, field

# The LUT contract fixes the three inputs and their order (axis 0, 1, 2 of the table).
INPUT_NAMES = ("e_theta", "e_y", "de_theta")
INPUT_UNITS = {"e_theta": "deg", "e_y": "m", "de_theta": "deg/s"}


@dataclass(frozen=True)
class Term:
    """One linguistic term: a name (N, Z, P, ...) and its membership function."""

    name: str
    mf: str
    params: tuple[float, ...]


@dataclass(frozen=True)
class Variable:
    """An input or the output: universe of discourse [lo, hi] and its terms in declared order."""

    name: str
    unit: str
    lo: float
    hi: float
    terms: tuple[Term, ...]

    def term_index(self, name: str) -> int:
        """Position of term ``name`` (the loader guarantees it exists)."""
        return [t.name for t in self.terms].index(name)


@dataclass(frozen=True)
class Antecedent:
    """``input IS term`` (or ``IS NOT term``) inside a rule."""

    input: int
    term: int
    negated: bool = False


@dataclass(frozen=True)
class Rule:
    """IF antecedents (joined by ``connective``) THEN output IS ``consequent``, scaled by weight."""

    antecedents: tuple[Antecedent, ...]
    consequent: int
    weight: float = 1.0
    connective: str = "and"


@dataclass(frozen=True)
class Operators:
    """Fuzzy operators as MATLAB names them (AndMethod, OrMethod, ImpMethod, AggMethod)."""

    and_: str = "min"
    or_: str = "max"
    implication: str = "min"
    aggregation: str = "max"


@dataclass(frozen=True)
class Defuzzification:
    """``method`` (centroid, bisector, mom, som, lom) over ``samples`` equally spaced points of
    the output universe, ends included.

    ``no_rule_fired`` is the crisp output when the aggregated set is empty: 0.0 is "no brake"
    (inside the Algorithm-1 band), MATLAB itself returns the middle of the output universe.
    """

    method: str = "centroid"
    samples: int = 101
    no_rule_fired: float = 0.0


@dataclass(frozen=True)
class Brake:
    """Algorithm 1: F >= threshold -> brake 1, F <= -threshold -> brake 2, else none.

    With hysteresis h > 0 an engaged brake stays on until |F| falls below threshold - h.
    """

    threshold: float
    hysteresis: float = 0.0

    @property
    def release(self) -> float:
        """|F| below which an engaged brake is released."""
        return self.threshold - self.hysteresis


@dataclass(frozen=True)
class LutOptions:
    """How the compiler tabulates the design: points per input axis, entry width, placement.

    ``breakpoints`` is "uniform", "adaptive" (denser where the brake decision changes) or a tuple
    of three explicit tuples in physical units. ``fit`` is "nodes" (entries = F at the
    breakpoints) or "least_squares" (entries chosen so the interpolated table tracks F near the
    brake thresholds, see mamr_codegen.fitting).
    """

    points: tuple[int, int, int] = (17, 17, 13)
    entry_bits: int = 16
    breakpoints: str | tuple[tuple[float, ...], ...] = "adaptive"
    fit: str = "least_squares"


@dataclass(frozen=True)
class Spec:
    """A complete, validated controller design."""

    name: str
    description: str
    inputs: tuple[Variable, Variable, Variable]
    output: Variable
    rules: tuple[Rule, ...]
    operators: Operators = field(default_factory=Operators)
    defuzz: Defuzzification = field(default_factory=Defuzzification)
    brake: Brake = field(default_factory=lambda: Brake(threshold=0.2))
    lut: LutOptions = field(default_factory=LutOptions)
    #: ``[params]``: firmware parameter defaults the header compiles in, as (protocol name,
    #: value) pairs in protocol id order; empty = the protocol's own defaults.
    params: tuple[tuple[str, int], ...] = ()
    source: str = "<memory>"

    def canonical_json(self) -> str:
        """The design as sorted, compact JSON: what the hash covers (not comments, not layout)."""
        data = asdict(self)
        data.pop("source")
        if not self.params:  # a spec without [params] keeps the hash it had before they existed
            data.pop("params")
        return json.dumps(data, sort_keys=True, separators=(",", ":"))

    @property
    def hash(self) -> int:
        """32-bit CRC of the canonical design; the firmware reports it, the host compares it."""
        return zlib.crc32(self.canonical_json().encode("utf-8")) & 0xFFFFFFFF
