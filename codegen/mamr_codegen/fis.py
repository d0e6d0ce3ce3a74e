"""MATLAB Fuzzy Logic Designer ``.fis`` files <-> specs, and specs -> TOML text.

Labs design in MATLAB, Octave's fuzzy-logic-toolkit or fuzzylite; ``mamr-codegen import-fis``
turns their ``.fis`` (text, [System] / [InputN] / [Output1] / [Rules] sections) into a spec. The
three inputs are taken in file order as e_theta, e_y, de_theta (their names in the .fis are kept
in the description). Rule lines read ``a b c, o (weight) : connection`` with 0 = "any", a
negative index = NOT, connection 1 = AND, 2 = OR; indices may be written ``1.000``. Only Mamdani
systems are accepted; anything else is refused by name rather than approximated.

What the .fis format has no key for (the Algorithm-1 threshold and hysteresis, the table options,
the number of output samples) travels in comment lines ``% mamr: KEY = TOML value`` that
:func:`write_fis` appends and the importer reads back; MATLAB's readfis skips them as comments.
Whatever is neither in the file nor given by the caller is defaulted, and every default, renamed
term or dropped parameter is returned as a note for the CLI to print.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import membership
from .errors import SpecError
from .fis_options import located, options_of, parse_option, resolve, toml_value
from .model import INPUT_NAMES, Spec, Variable
from .spec import DEFUZZ_METHODS, parse_spec

_MF_LINE = re.compile(r"^'(?P<name>[^']*)'\s*:\s*'(?P<kind>[^']*)'\s*,\s*\[(?P<params>[^\]]*)\]$")
_RULE_LINE = re.compile(r"^(?P<terms>[-+\d\s,.]+)\((?P<weight>[^)]*)\)\s*:\s*(?P<conn>[\d.]+)$")
_FIS_OPERATORS = {
    "AndMethod": ("and", ("min", "prod")),
    "OrMethod": ("or", ("max", "probor")),
    "ImpMethod": ("implication", ("min", "prod")),
    "AggMethod": ("aggregation", ("max", "sum")),
}
@dataclass(frozen=True)
class Imported:
    """A spec read from a .fis and what the reader had to decide for it (one line per note)."""

    spec: Spec
    notes: tuple[str, ...]


def _comment(line: str) -> str | None:
    """The text of a comment line (MATLAB writes %, fuzzylite and Octave #), else None."""
    if line.startswith(("%", "#")):
        return line.lstrip("%#").strip()
    return None


def _sections(text: str, source: str) -> tuple[dict[str, dict | list], dict[str, tuple[int, Any]]]:
    """Split a .fis into {section: {key: (line, value)}} ([Rules]: a list of (line, text)) and
    the ``% mamr:`` options {key: (line, value)}."""
    sections: dict[str, dict | list] = {}
    options: dict[str, tuple[int, Any]] = {}
    current = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        comment = _comment(line)
        if comment is not None:
            if comment.startswith("mamr:"):
                key, value = parse_option(comment, source, number)
                options[key] = (number, value)
            continue
        if not line:
            continue
        if line.startswith("[") and line.endswith("]"):
            current = line[1:-1].strip()
            sections[current] = [] if current == "Rules" else {}
        elif current == "Rules":
            sections[current].append((number, line))  # type: ignore[union-attr]
        elif current is not None and "=" in line:
            key, value = line.split("=", 1)
            sections[current][key.strip()] = (number, value.strip())  # type: ignore[index]
        else:
            raise SpecError(source, f"line {number}", "a [Section] header or Key=Value", line)
    return sections, options


def _value(section: dict, key: str, source: str, where: str) -> str:
    if key not in section:
        raise SpecError(source, f"[{where}] {key}", "a value", "nothing (key missing)")
    return section[key][1].strip("'")


def _numbers(text: str, source: str, key: str) -> list[float]:
    try:
        return [float(v) for v in text.strip("[]").replace(",", " ").split()]
    except ValueError:
        raise SpecError(source, key, "numbers in [ ]", text) from None


def _whole(text: str, source: str, key: str) -> int:
    """An integer that may be written 3 or 3.000 (Octave and fuzzylite write the latter)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value.is_integer():
        raise SpecError(source, key, "a whole number", text)
    return int(value)


def read_fis(
    path: str | Path, options: dict[str, Any] | None = None, like: Spec | None = None,
    brake_zero: float | None = None,
) -> Imported:
    """Import the .fis at ``path`` (see :func:`import_fis` for the other arguments)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise SpecError(str(path), "(file)", "a readable .fis file", exc.strerror) from None
    return import_fis(text, str(path), options, like, brake_zero)


def parse_fis(text: str, source: str = "<fis>", threshold: float | None = None) -> Spec:
    """The spec of .fis text, with an optional Algorithm-1 threshold (notes dropped)."""
    options = {} if threshold is None else {"brake.threshold": threshold}
    return import_fis(text, source, options).spec


def import_fis(
    text: str, source: str = "<fis>", options: dict[str, Any] | None = None, like: Spec | None = None,
    brake_zero: float | None = None,
) -> Imported:
    """Parse .fis text into a validated spec.

    The keys of :data:`~mamr_codegen.fis_options.CARRIED` are taken, in this order of precedence, from ``options`` (the
    caller's flags, spec keys such as ``"brake.threshold"``), the file's ``% mamr:`` lines, the
    spec ``like``, and defaults; every default and every key taken from ``like`` is noted.
    ``brake_zero`` is the output value that means "no brake" when it is not 0 (a range such as
    [0 1]): the output variable is moved by -brake_zero, so the spec's F is the file's F minus it.
    """
    # Windows editors start files with a byte-order mark and end lines with CR LF.
    sections, in_file = _sections(text.removeprefix("\ufeff"), source)
    notes: list[str] = []
    system = sections.get("System")
    if not isinstance(system, dict):
        raise SpecError(source, "[System]", "a [System] section", "nothing")
    kind = _value(system, "Type", source, "System").lower()
    if kind != "mamdani":
        raise SpecError(source, "[System] Type", "'mamdani'", kind)
    for key, expected in (("NumInputs", 3), ("NumOutputs", 1)):
        found = _value(system, key, source, "System")
        if _whole(found, source, f"[System] {key}") != expected:
            raise SpecError(source, f"[System] {key}", f"{expected} (e_theta, e_y, de_theta -> F)", found)
    defuzz = _value(system, "DefuzzMethod", source, "System").lower()
    if defuzz not in DEFUZZ_METHODS:
        raise SpecError(source, "[System] DefuzzMethod", " or ".join(DEFUZZ_METHODS), defuzz)
    operators = {}
    for key, (name, choices) in _FIS_OPERATORS.items():
        value = _value(system, key, source, "System").lower() if key in system else choices[0]
        if value not in choices:
            raise SpecError(source, f"[System] {key}", " or ".join(choices), value)
        operators[name] = value
    variables = [_variable(sections, f"Input{i + 1}", source, notes) for i in range(3)]
    output = _variable(sections, "Output1", source, notes)
    if brake_zero is not None and brake_zero != 0:
        _recentre(output, brake_zero, notes)
        if defuzz in ("som", "lom"):
            notes.append(f"{defuzz} picks among equal maxima by |F|: about the spec's 0 (the file's "
                         f"{brake_zero:g}), where MATLAB measures from the file's 0")
    carried, sources = resolve(options or {}, in_file, like, output, source, notes)
    threshold = carried.get("brake.threshold")
    _check_output_range(output, threshold, sources.get("brake.threshold"), source)
    if carried["defuzzification.no_rule_fired"] == "matlab" and isinstance(threshold, (int, float)):
        middle = sum(output["universe"]) / 2.0
        if abs(middle) >= threshold:
            notes.append(f"where no rule fires F = {middle:g} (the middle of the output range, as MATLAB) "
                         "engages a brake; pass --no-rule-fired no_brake for F = 0")
    described = "imported from MATLAB .fis; inputs " + ", ".join(
        f"{v['_fis_name']} -> {n}" for v, n in zip(variables, INPUT_NAMES)
    )
    data = {
        "meta": {
            "name": _value(system, "Name", source, "System") or Path(source).stem,
            "description": carried.get("meta.description", described),
        },
        "inputs": {n: _strip(v) for n, v in zip(INPUT_NAMES, variables)},
        "output": {"name": output["_fis_name"], **_strip(output)},
        "operators": operators,
        "defuzzification": {"method": defuzz},
        "rules": {"list": _rules(sections.get("Rules", []), variables, output, source)},
        "brake": {},
        "lut": {},
    }
    for key, value in carried.items():
        if key == "params":
            data["params"] = value
        elif key != "meta.description":
            table, name = key.split(".")
            data[table][name] = value
    try:
        spec = parse_spec(data, source)
    except SpecError as exc:
        raise located(exc, sources) from None
    return Imported(spec=spec, notes=tuple(notes))


def _recentre(output: dict, zero: float, notes: list[str]) -> None:
    """Move the output variable by -zero (range and every MF), so that F = zero becomes F = 0."""
    lo, hi = output["universe"]
    output["universe"] = [lo - zero, hi - zero]
    for term in output["terms"].values():
        if term["mf"] in membership.LOCATION_PARAMS:  # an unknown kind is refused by the loader
            term["params"] = list(membership.shifted(term["mf"], tuple(term["params"]), -zero))
    notes.append(f"output moved by {-zero:g} (--brake-zero {zero:g}): range [{lo:g} {hi:g}] becomes "
                 f"[{lo - zero:g} {hi - zero:g}]; the spec's F is the file's F minus {zero:g}")


def _check_output_range(output: dict, threshold: Any, origin: str | None, source: str) -> None:
    """Algorithm 1 brakes on the sign of F: the output range must hold [-T, T]."""
    lo, hi = output["universe"]
    found = f"[{lo:g} {hi:g}]"
    if not lo < 0 < hi:
        raise SpecError(
            source, "[Output1] Range",
            "a range with negative and positive F (Algorithm 1: F >= T brake 1, F <= -T brake 2, "
            "|F| < T none); pass --brake-zero Z, the output value that means 'no brake' (e.g. the "
            "middle of the range), to move the output so that it is F = 0",
            found,
        )
    if isinstance(threshold, (int, float)) and not isinstance(threshold, bool):
        if not 0 < threshold < min(-lo, hi):
            raise SpecError(
                source, "[Output1] Range",
                f"a range containing [-T, T] for the brake threshold T = {threshold:g} "
                f"(from {origin}); pass --threshold T with 0 < T < {min(-lo, hi):g}, in F's units",
                found,
            )


def _strip(var: dict) -> dict:
    return {k: v for k, v in var.items() if not k.startswith("_")}


def term_key(name: str) -> str:
    """A spec term name (ASCII letters, digits, _; not starting with a digit) for a .fis MF name."""
    key = re.sub(r"[^A-Za-z0-9_]+", "_", name.strip()).strip("_") or "mf"
    return f"t_{key}" if key[0].isdigit() else key


def _variable(sections: dict, name: str, source: str, notes: list[str]) -> dict:
    section = sections.get(name)
    if not isinstance(section, dict):
        raise SpecError(source, f"[{name}]", f"a [{name}] section", "nothing")
    universe = _numbers(_value(section, "Range", source, name), source, f"[{name}] Range")
    if len(universe) != 2:
        raise SpecError(source, f"[{name}] Range", "[lo hi]", section["Range"][1])
    count = _whole(_value(section, "NumMFs", source, name), source, f"[{name}] NumMFs")
    terms: dict[str, dict] = {}
    first_mf: dict[str, str] = {}
    for index in range(1, count + 1):
        key = f"MF{index}"
        match = _MF_LINE.match(section.get(key, (0, ""))[1])
        if not match:
            raise SpecError(source, f"[{name}] {key}", "'name':'kind',[params]", section.get(key, (0, None))[1])
        label, kind = match["name"], match["kind"]
        if label in first_mf:
            raise SpecError(
                source, f"[{name}] {key}",
                f"an MF name not used by another MF of this variable ({first_mf[label]} is also {label!r}; "
                "rules address MFs by position, so rename one)",
                label,
            )
        first_mf[label] = key
        params = _numbers(match["params"], source, f"[{name}] {key}")
        if kind == "trimf" and len(params) == 4:
            # Old files carry a 4th number; MATLAB's trimf reads the first three and ignores it.
            notes.append(f"[{name}] {key} {label!r}: trimf with 4 parameters, the 4th ({params[3]:g}) "
                         "dropped as MATLAB does")
            params = params[:3]
        term = term_key(label)
        if term != label:
            notes.append(f"[{name}] {key}: MF name {label!r} becomes the term {term} "
                         "(spec term names are letters, digits and _)")
        if term in terms:
            raise SpecError(source, f"[{name}] {key}",
                            f"MF names that stay distinct as term names (two become {term})", label)
        terms[term] = {"mf": kind, "params": params}
    return {"_fis_name": _value(section, "Name", source, name), "universe": universe, "terms": terms}


def _rules(lines: list, inputs: list[dict], output: dict, source: str) -> list[dict]:
    rules = []
    for number, line in lines:
        match = _RULE_LINE.match(line)
        where = f"[Rules] line {number}"
        if not match:
            raise SpecError(source, where, "'a b c, o (weight) : connection'", line)
        indices = [_whole(v, source, where) for v in match["terms"].replace(",", " ").split()]
        if len(indices) != 4:
            raise SpecError(source, where, "3 input indices and 1 output index", line)
        condition = {}
        for name, var, index in zip(INPUT_NAMES, inputs, indices[:3]):
            if index:
                term = list(var["terms"])[abs(index) - 1] if abs(index) <= len(var["terms"]) else f"#{index}"
                condition[name] = f"not {term}" if index < 0 else term
        out_index = indices[3]
        if out_index <= 0 or out_index > len(output["terms"]):
            raise SpecError(source, where, "an output index 1..NumMFs (no NOT)", out_index)
        connection = _whole(match["conn"], source, where)
        if connection not in (1, 2):
            raise SpecError(source, where, "connection 1 (AND) or 2 (OR)", connection)
        try:
            weight = float(match["weight"])
        except ValueError:
            raise SpecError(source, where, "a weight in ( )", match["weight"]) from None
        rules.append({
            "if": condition,
            "then": list(output["terms"])[out_index - 1],
            "weight": weight,
            "connective": "and" if connection == 1 else "or",
        })
    return rules


def _num(value: float) -> str:
    """Shortest text that reads back as the same float (MATLAB style: 10 rather than 10.0)."""
    text = repr(float(value))
    return text.removesuffix(".0")


def write_fis(spec: Spec) -> str:
    """The spec as a MATLAB .fis (Mamdani, version 2.0 syntax) plus ``% mamr:`` option lines."""
    ops = spec.operators
    lines = [
        "[System]",
        f"Name='{spec.name}'",
        "Type='mamdani'",
        "Version=2.0",
        "NumInputs=3",
        "NumOutputs=1",
        f"NumRules={len(spec.rules)}",
        f"AndMethod='{ops.and_}'",
        f"OrMethod='{ops.or_}'",
        f"ImpMethod='{ops.implication}'",
        f"AggMethod='{ops.aggregation}'",
        f"DefuzzMethod='{spec.defuzz.method}'",
        "",
    ]
    for index, var in enumerate(spec.inputs, start=1):
        lines += _fis_variable(f"Input{index}", var)
    lines += _fis_variable("Output1", spec.output)
    lines.append("[Rules]")
    for rule in spec.rules:
        terms = [0, 0, 0]
        for a in rule.antecedents:
            terms[a.input] = -(a.term + 1) if a.negated else a.term + 1
        conn = 1 if rule.connective == "and" else 2
        lines.append(f"{' '.join(map(str, terms))}, {rule.consequent + 1} ({_num(rule.weight)}) : {conn}")
    lines += ["", "% What a .fis has no key for, read back by mamr-codegen import-fis (MATLAB skips comments):"]
    lines += [f"% mamr: {key} = {toml_value(value)}" for key, value in options_of(spec).items()]
    return "\n".join(lines) + "\n"


def _fis_variable(section: str, var: Variable) -> list[str]:
    lines = [f"[{section}]", f"Name='{var.name}'", f"Range=[{_num(var.lo)} {_num(var.hi)}]", f"NumMFs={len(var.terms)}"]
    for index, term in enumerate(var.terms, start=1):
        params = " ".join(_num(p) for p in term.params)
        lines.append(f"MF{index}='{term.name}':'{term.mf}',[{params}]")
    return lines + [""]


def spec_to_toml(spec: Spec, note: str = "") -> str:
    """The spec as TOML in the loader's format (rules as an explicit list)."""
    q = json.dumps
    out = [f"# {note}" if note else "# mamr controller spec", ""]
    out += ["[meta]", f"name = {q(spec.name)}", f"description = {q(spec.description)}", ""]
    for var in spec.inputs:
        out += _toml_variable(f"inputs.{var.name}", var, with_name=False)
    out += _toml_variable("output", spec.output, with_name=True)
    ops = spec.operators
    out += [
        "[operators]",
        f"and = {q(ops.and_)}",
        f"or = {q(ops.or_)}",
        f"implication = {q(ops.implication)}",
        f"aggregation = {q(ops.aggregation)}",
        "",
        "[defuzzification]",
        f"method = {q(spec.defuzz.method)}",
        f"samples = {spec.defuzz.samples}",
        f"no_rule_fired = {spec.defuzz.no_rule_fired!r}",
        "",
    ]
    for rule in spec.rules:
        condition = ", ".join(
            f"{INPUT_NAMES[a.input]} = {q(('not ' if a.negated else '') + spec.inputs[a.input].terms[a.term].name)}"
            for a in rule.antecedents
        )
        out += [
            "[[rules.list]]",
            f"if = {{ {condition} }}",
            f"then = {q(spec.output.terms[rule.consequent].name)}",
            f"weight = {rule.weight!r}",
            f"connective = {q(rule.connective)}",
            "",
        ]
    lut = spec.lut
    out += ["[brake]", f"threshold = {spec.brake.threshold!r}", f"hysteresis = {spec.brake.hysteresis!r}", ""]
    if spec.params:
        out += ["[params]", *(f"{name} = {value}" for name, value in spec.params), ""]
    out += ["[lut]", f"points = [{', '.join(map(str, lut.points))}]", f"entry_bits = {lut.entry_bits}", f"fit = {q(lut.fit)}"]
    if isinstance(lut.breakpoints, str):
        out.append(f"breakpoints = {q(lut.breakpoints)}")
    else:
        out.append("[lut.breakpoints]")
        out += [f"{n} = [{', '.join(repr(v) for v in axis)}]" for n, axis in zip(INPUT_NAMES, lut.breakpoints)]
    return "\n".join(out) + "\n"


def _toml_variable(table: str, var: Variable, with_name: bool) -> list[str]:
    q = json.dumps
    lines = [f"[{table}]"]
    if with_name:
        lines.append(f"name = {q(var.name)}")
    lines += [f"unit = {q(var.unit)}", f"universe = [{var.lo!r}, {var.hi!r}]"]
    for term in var.terms:
        params = ", ".join(repr(p) for p in term.params)
        lines.append(f"terms.{term.name} = {{ mf = {q(term.mf)}, params = [{params}] }}")
    return lines + [""]
