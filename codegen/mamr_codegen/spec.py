"""Load and validate a controller spec (TOML) into a :class:`~mamr_codegen.model.Spec`.

The file format is documented in ``docs/spec-format.md`` and by the shipped specs in
``mamr_codegen/specs/``. Every problem is reported as a :class:`SpecError` naming the file, the
key path, what was expected and what was found; keys that match nothing are errors too (a typo
must never silently fall back to a default).
"""

from __future__ import annotations

import math
import sys
from itertools import pairwise
from pathlib import Path
from typing import Any

from . import membership
from .errors import SpecError
from .model import (
    INPUT_NAMES,
    INPUT_UNITS,
    Brake,
    Defuzzification,
    LutOptions,
    Operators,
    Rule,
    Spec,
    Term,
    Variable,
)
from .rule_table import parse_rule_list, parse_rule_table
from .units import RAW_LIMITS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

SPEC_DIR = Path(__file__).with_name("specs")
DEFAULT_SPEC = SPEC_DIR / "paper.toml"

# MATLAB's DefuzzMethod names; how each reads the sampled output set is in mamr_codegen.inference.
DEFUZZ_METHODS = ("centroid", "bisector", "mom", "som", "lom")

OPERATOR_CHOICES = {
    "and": ("min", "prod"),
    "or": ("max", "probor"),
    "implication": ("min", "prod"),
    "aggregation": ("max", "sum"),
}


class _Reader:
    """Typed access to the raw TOML tree that turns every surprise into a located SpecError."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, expected: str, found: object) -> SpecError:
        return SpecError(self.source, key, expected, found)

    def table(self, data: dict, key: str, path: str, required: bool = True) -> dict:
        if key not in data:
            if required:
                raise self.fail(f"{path}{key}", "a table", "nothing (key missing)")
            return {}
        value = data[key]
        if not isinstance(value, dict):
            raise self.fail(f"{path}{key}", "a table", value)
        return value

    def only_keys(self, data: dict, allowed: tuple[str, ...], path: str) -> None:
        for key in data:
            if key not in allowed:
                raise self.fail(f"{path}{key}", f"one of the keys {', '.join(allowed)}", key)

    def number(self, data: dict, key: str, path: str, default: float | None = None) -> float:
        if key not in data:
            if default is None:
                raise self.fail(f"{path}{key}", "a number", "nothing (key missing)")
            return default
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"{path}{key}", "a finite number", value)
        return float(value)

    def integer(self, data: dict, key: str, path: str, default: int) -> int:
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(f"{path}{key}", "an integer", value)
        return value

    def string(self, data: dict, key: str, path: str, default: str | None = None) -> str:
        if key not in data:
            if default is None:
                raise self.fail(f"{path}{key}", "a string", "nothing (key missing)")
            return default
        value = data[key]
        if not isinstance(value, str):
            raise self.fail(f"{path}{key}", "a string", value)
        return value

    def choice(self, data: dict, key: str, path: str, choices: tuple[str, ...], default: str) -> str:
        value = self.string(data, key, path, default)
        if value not in choices:
            raise self.fail(f"{path}{key}", " or ".join(f'"{c}"' for c in choices), value)
        return value

    def numbers(self, value: Any, key: str) -> tuple[float, ...]:
        ok = isinstance(value, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        )
        if not ok:
            raise self.fail(key, "an array of numbers", value)
        return tuple(float(v) for v in value)


#: Largest centroid sample count: 1e11 samples passed `check` and died in `build` (745 GiB).
MAX_SAMPLES = 100_001

def load_spec(path: str | Path) -> Spec:
    """Read, parse and validate the spec file at ``path``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(str(path), "(file)", "a readable TOML file", exc.strerror) from None
    except UnicodeDecodeError as exc:
        raise SpecError(str(path), "(file)", "a UTF-8 TOML text file",
                        f"byte 0x{exc.object[exc.start]:02X} at offset {exc.start}") from None
    return parse_spec_text(text, str(path))


def parse_spec_text(text: str, source: str = "<string>") -> Spec:
    """Parse TOML text; syntax errors keep tomllib's line and column."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(source, "(syntax)", "valid TOML", str(exc)) from None
    return parse_spec(data, source)


def parse_spec(data: dict, source: str = "<dict>") -> Spec:
    """Validate an already-parsed TOML tree."""
    r = _Reader(source)
    r.only_keys(
        data,
        ("meta", "inputs", "output", "operators", "defuzzification", "rules", "brake", "lut", "params"),
        "",
    )
    meta = r.table(data, "meta", "", required=False)
    r.only_keys(meta, ("name", "description"), "meta.")
    inputs = _inputs(r, r.table(data, "inputs", ""))
    output = _variable(r, r.table(data, "output", ""), "output.", name=None)
    operators = _operators(r, r.table(data, "operators", "", required=False))
    defuzz = _defuzz(r, r.table(data, "defuzzification", "", required=False), output)
    rules = _rules(r, r.table(data, "rules", ""), inputs, output)
    _check_terms_used(r, inputs, output, rules)
    brake = _brake(r, r.table(data, "brake", ""), output)
    lut = _lut(r, r.table(data, "lut", "", required=False), inputs)
    params = _params(r, r.table(data, "params", "", required=False))
    return Spec(
        name=r.string(meta, "name", "meta.", Path(source).stem),
        description=r.string(meta, "description", "meta.", ""),
        inputs=inputs,
        output=output,
        rules=rules,
        operators=operators,
        defuzz=defuzz,
        brake=brake,
        lut=lut,
        params=params,
        source=source,
    )


def _inputs(r: _Reader, data: dict) -> tuple[Variable, Variable, Variable]:
    names = tuple(data)
    if set(names) != set(INPUT_NAMES):
        raise r.fail("inputs", f"exactly the inputs {', '.join(INPUT_NAMES)}", ", ".join(names))
    result = []
    for name in INPUT_NAMES:
        var = _variable(r, r.table(data, name, "inputs."), f"inputs.{name}.", name)
        lo_raw, hi_raw = RAW_LIMITS[name]
        if var.lo < lo_raw or var.hi > hi_raw:
            raise r.fail(
                f"inputs.{name}.universe",
                f"a universe inside [{lo_raw:g}, {hi_raw:g}] {INPUT_UNITS[name]} "
                "(what the firmware's int16 input can represent)",
                [var.lo, var.hi],
            )
        result.append(var)
    return tuple(result)  # type: ignore[return-value]


def _variable(r: _Reader, data: dict, path: str, name: str | None) -> Variable:
    r.only_keys(data, ("name", "unit", "universe", "terms"), path)
    if name is None:
        name = r.string(data, "name", path, "F")
    elif "name" in data:
        raise r.fail(f"{path}name", "no name key (the table key names the input)", data["name"])
    unit = r.string(data, "unit", path, INPUT_UNITS.get(name, "1"))
    if name in INPUT_UNITS and unit != INPUT_UNITS[name]:
        raise r.fail(f"{path}unit", f'"{INPUT_UNITS[name]}" (the LUT contract unit)', unit)
    if "universe" not in data:
        raise r.fail(f"{path}universe", "[lo, hi]", "nothing (key missing)")
    universe = r.numbers(data["universe"], f"{path}universe")
    if len(universe) != 2 or not universe[0] < universe[1]:
        raise r.fail(f"{path}universe", "[lo, hi] with lo < hi", list(universe))
    terms_data = r.table(data, "terms", path)
    if not terms_data:
        raise r.fail(f"{path}terms", "at least one term", "an empty table")
    terms = tuple(_term(r, tname, tdata, f"{path}terms.{tname}") for tname, tdata in terms_data.items())
    return Variable(name=name, unit=unit, lo=universe[0], hi=universe[1], terms=terms)


def _term(r: _Reader, name: str, data: Any, path: str) -> Term:
    if not isinstance(data, dict):
        raise r.fail(path, '{ mf = "...", params = [...] }', data)
    if not name.isidentifier():
        raise r.fail(path, "a term name made of letters, digits and _", name)
    r.only_keys(data, ("mf", "params"), f"{path}.")
    kind = r.string(data, "mf", f"{path}.")
    if kind not in membership.FUNCTIONS:
        raise r.fail(f"{path}.mf", "one of " + ", ".join(membership.FUNCTIONS), kind)
    if "params" not in data:
        raise r.fail(f"{path}.params", "an array of numbers", "nothing (key missing)")
    params = r.numbers(data["params"], f"{path}.params")
    reason = membership.check_params(kind, params)
    if reason:
        raise r.fail(f"{path}.params", f"{kind} parameters: {reason}", list(params))
    return Term(name=name, mf=kind, params=params)


def _operators(r: _Reader, data: dict) -> Operators:
    r.only_keys(data, tuple(OPERATOR_CHOICES), "operators.")
    picked = {
        key: r.choice(data, key, "operators.", choices, choices[0])
        for key, choices in OPERATOR_CHOICES.items()
    }
    return Operators(
        and_=picked["and"],
        or_=picked["or"],
        implication=picked["implication"],
        aggregation=picked["aggregation"],
    )


def _defuzz(r: _Reader, data: dict, output: Variable) -> Defuzzification:
    path = "defuzzification."
    r.only_keys(data, ("method", "samples", "no_rule_fired"), path)
    method = r.choice(data, "method", path, DEFUZZ_METHODS, "centroid")
    samples = r.integer(data, "samples", path, 101)
    if not 2 <= samples <= MAX_SAMPLES:  # the centroid grid is held in memory, per input point
        raise r.fail(f"{path}samples", f"an integer in 2..{MAX_SAMPLES} (101 is MATLAB's "
                     f"default)", samples)
    fallback = data.get("no_rule_fired", "no_brake")
    if fallback == "no_brake":
        value = 0.0
    elif fallback == "matlab":
        value = (output.lo + output.hi) / 2.0
    else:
        value = r.number(data, "no_rule_fired", path)
    if not output.lo <= value <= output.hi:
        raise r.fail(
            f"{path}no_rule_fired",
            f'"no_brake", "matlab" or a number inside the output universe [{output.lo:g}, {output.hi:g}]',
            fallback,
        )
    return Defuzzification(method=method, samples=samples, no_rule_fired=value)


def _rules(r: _Reader, data: dict, inputs: tuple[Variable, ...], output: Variable) -> tuple[Rule, ...]:
    r.only_keys(data, ("table", "list"), "rules.")
    rules: list[Rule] = []
    if "table" in data:
        rules += parse_rule_table(r, r.table(data, "table", "rules."), inputs, output)
    if "list" in data:
        rules += parse_rule_list(r, data["list"], inputs, output)
    if not rules:
        raise r.fail("rules", "a [rules.table] or [[rules.list]] with at least one rule", "no rules")
    seen: dict[tuple, int] = {}
    for index, rule in enumerate(rules):
        key = (rule.antecedents, rule.connective)
        if key in seen:
            raise r.fail(
                f"rules (rule {index + 1})",
                f"each antecedent combination once (rule {seen[key] + 1} has the same IF part)",
                _describe(rule, inputs, output),
            )
        seen[key] = index
    return tuple(rules)


def _describe(rule: Rule, inputs: tuple[Variable, ...], output: Variable) -> str:
    parts = [
        f"{inputs[a.input].name} is {'not ' if a.negated else ''}{inputs[a.input].terms[a.term].name}"
        for a in rule.antecedents
    ]
    return f"if {f' {rule.connective} '.join(parts)} then {output.terms[rule.consequent].name}"


def _check_terms_used(
    r: _Reader, inputs: tuple[Variable, ...], output: Variable, rules: tuple[Rule, ...]
) -> None:
    used_in = {(a.input, a.term) for rule in rules for a in rule.antecedents}
    for i, var in enumerate(inputs):
        for t, term in enumerate(var.terms):
            if (i, t) not in used_in:
                raise r.fail(f"inputs.{var.name}.terms.{term.name}", "a term used by some rule", "unused")
    used_out = {rule.consequent for rule in rules}
    for t, term in enumerate(output.terms):
        if t not in used_out:
            raise r.fail(f"output.terms.{term.name}", "a term used by some rule", "unused")


def _brake(r: _Reader, data: dict, output: Variable) -> Brake:
    r.only_keys(data, ("threshold", "hysteresis"), "brake.")
    threshold = r.number(data, "threshold", "brake.")
    hysteresis = r.number(data, "hysteresis", "brake.", 0.0)
    if not (0 < threshold and output.lo < -threshold and threshold < output.hi):
        raise r.fail(
            "brake.threshold",
            f"0 < threshold with [-threshold, threshold] inside the output universe "
            f"[{output.lo:g}, {output.hi:g}]",
            threshold,
        )
    if not 0 <= hysteresis < threshold:
        raise r.fail("brake.hysteresis", f"0 <= hysteresis < threshold ({threshold:g})", hysteresis)
    return Brake(threshold=threshold, hysteresis=hysteresis)


def _lut(r: _Reader, data: dict, inputs: tuple[Variable, ...]) -> LutOptions:
    r.only_keys(data, ("points", "entry_bits", "breakpoints", "fit"), "lut.")
    defaults = LutOptions()
    points = data.get("points", list(defaults.points))
    if isinstance(points, int) and not isinstance(points, bool):
        points = [points] * 3
    if not (isinstance(points, list) and len(points) == 3 and all(isinstance(p, int) and 2 <= p <= 255 for p in points)):
        raise r.fail("lut.points", "3 integers in 2..255 (e_theta, e_y, de_theta) or one for all", points)
    bits = r.integer(data, "entry_bits", "lut.", defaults.entry_bits)
    if bits not in (8, 16):
        raise r.fail("lut.entry_bits", "8 or 16", bits)
    placement = data.get("breakpoints", defaults.breakpoints)
    if isinstance(placement, dict):
        placement = _explicit_breakpoints(r, placement, inputs, points)
    elif placement not in ("uniform", "adaptive"):
        raise r.fail("lut.breakpoints", '"uniform", "adaptive" or a table of arrays per input', placement)
    fit = r.choice(data, "fit", "lut.", ("least_squares", "nodes"), defaults.fit)
    return LutOptions(points=tuple(points), entry_bits=bits, breakpoints=placement, fit=fit)


def _explicit_breakpoints(
    r: _Reader, data: dict, inputs: tuple[Variable, ...], points: list[int]
) -> tuple[tuple[float, ...], ...]:
    r.only_keys(data, INPUT_NAMES, "lut.breakpoints.")
    axes = []
    for var, count in zip(inputs, points):
        key = f"lut.breakpoints.{var.name}"
        if var.name not in data:
            raise r.fail(key, "an array of breakpoints", "nothing (key missing)")
        values = r.numbers(data[var.name], key)
        increasing = all(a < b for a, b in pairwise(values))
        if len(values) != count or not increasing or values[0] != var.lo or values[-1] != var.hi:
            raise r.fail(
                key,
                f"{count} increasing values (lut.points) from {var.lo:g} to {var.hi:g}",
                list(values),
            )
        axes.append(values)
    return tuple(axes)


#: Parameters a spec may not set: the Algorithm 1 band is ``[brake]``'s (the header derives
#: brake_on_raw / brake_off_raw from it), and arming the open-loop EXCITE mode must stay an
#: explicit ``params set`` on the robot, never a compiled default.
PARAMS_NOT_IN_SPEC = {
    "brake_on_raw": "set [brake] threshold / hysteresis instead",
    "brake_off_raw": "set [brake] threshold / hysteresis instead",
    "excite_max_mN": "arm EXCITE on the robot with `mamr-host params set excite_max_mN N`",
}


def _params(r: _Reader, data: dict) -> tuple[tuple[str, int], ...]:
    """``[params]``: firmware parameter defaults by protocol name, each inside its range."""
    from .protocol import PARAMS

    by_name = {p.name: p for p in PARAMS}
    for key, value in data.items():
        where = f"params.{key}"
        if key in PARAMS_NOT_IN_SPEC:
            raise r.fail(where, f"a parameter a spec may set ({PARAMS_NOT_IN_SPEC[key]})", key)
        if key not in by_name:
            raise r.fail(where, "a firmware parameter name of the protocol (docs/protocol.md, "
                         "\"Parameters\")", key)
        p = by_name[key]
        if isinstance(value, bool) or not isinstance(value, int) or not p.min <= value <= p.max:
            raise r.fail(where, f"an integer in {p.min}..{p.max} [{p.unit}]", value)
    return tuple((p.name, data[p.name]) for p in PARAMS if p.name in data)
