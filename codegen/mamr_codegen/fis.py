"""MATLAB Fuzzy Logic Designer ``.fis`` files <-> specs, and specs -> TOML text.

Labs design in MATLAB; ``mamr-codegen import-fis`` turns their ``.fis`` (text, [System] /
[InputN] / [Output1] / [Rules] sections) into a spec. The three inputs are taken in file order
as e_theta, e_y, de_theta (their names in the .fis are kept in the description). Rule lines read
``a b c, o (weight) : connection`` with 0 = "any", a negative index = NOT, connection 1 = AND,
2 = OR. Only Mamdani systems with centroid defuzzification are accepted; anything else is
refused by name rather than approximated.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from .errors import SpecError
from .model import INPUT_NAMES, Spec, Variable
from .spec import parse_spec

_MF_LINE = re.compile(r"^'(?P<name>[^']*)'\s*:\s*'(?P<kind>[^']*)'\s*,\s*\[(?P<params>[^\]]*)\]$")
_RULE_LINE = re.compile(r"^(?P<terms>[-\d\s,]+)\((?P<weight>[^)]*)\)\s*:\s*(?P<conn>\d+)$")
_FIS_OPERATORS = {
    "AndMethod": ("and", ("min", "prod")),
    "OrMethod": ("or", ("max", "probor")),
    "ImpMethod": ("implication", ("min", "prod")),
    "AggMethod": ("aggregation", ("max", "sum")),
}


def _sections(text: str, source: str) -> dict[str, dict | list]:
    """Split a .fis into {section: {key: value}} ([Rules] as a list of (line, text))."""
    sections: dict[str, dict | list] = {}
    current = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("%"):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = line[1:-1]
            sections[current] = [] if current == "Rules" else {}
        elif current == "Rules":
            sections[current].append((number, line))  # type: ignore[union-attr]
        elif current is not None and "=" in line:
            key, value = line.split("=", 1)
            sections[current][key.strip()] = (number, value.strip())  # type: ignore[index]
        else:
            raise SpecError(source, f"line {number}", "a [Section] header or Key=Value", line)
    return sections


def _value(section: dict, key: str, source: str, where: str) -> str:
    if key not in section:
        raise SpecError(source, f"[{where}] {key}", "a value", "nothing (key missing)")
    return section[key][1].strip("'")


def _numbers(text: str, source: str, key: str) -> list[float]:
    try:
        return [float(v) for v in text.strip("[]").replace(",", " ").split()]
    except ValueError:
        raise SpecError(source, key, "numbers in [ ]", text) from None


def read_fis(path: str | Path, threshold: float = 0.2) -> Spec:
    """Parse a .fis file into a validated spec (Algorithm-1 threshold supplied by the caller)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise SpecError(str(path), "(file)", "a readable .fis file", exc.strerror) from None
    return parse_fis(text, str(path), threshold)


def parse_fis(text: str, source: str = "<fis>", threshold: float = 0.2) -> Spec:
    """Parse .fis text (see the module docstring for what is accepted)."""
    sections = _sections(text, source)
    system = sections.get("System")
    if not isinstance(system, dict):
        raise SpecError(source, "[System]", "a [System] section", "nothing")
    kind = _value(system, "Type", source, "System").lower()
    if kind != "mamdani":
        raise SpecError(source, "[System] Type", "'mamdani'", kind)
    for key, expected in (("NumInputs", "3"), ("NumOutputs", "1")):
        found = _value(system, key, source, "System")
        if found != expected:
            raise SpecError(source, f"[System] {key}", f"{expected} (e_theta, e_y, de_theta -> F)", found)
    defuzz = _value(system, "DefuzzMethod", source, "System").lower()
    if defuzz != "centroid":
        raise SpecError(source, "[System] DefuzzMethod", "'centroid'", defuzz)
    operators = {}
    for key, (name, choices) in _FIS_OPERATORS.items():
        value = _value(system, key, source, "System").lower() if key in system else choices[0]
        if value not in choices:
            raise SpecError(source, f"[System] {key}", " or ".join(choices), value)
        operators[name] = value
    variables = [_variable(sections, f"Input{i + 1}", source) for i in range(3)]
    output = _variable(sections, "Output1", source)
    data = {
        "meta": {
            "name": _value(system, "Name", source, "System") or Path(source).stem,
            "description": "imported from MATLAB .fis; inputs " + ", ".join(
                f"{v['_fis_name']} -> {n}" for v, n in zip(variables, INPUT_NAMES)
            ),
        },
        "inputs": {n: _strip(v) for n, v in zip(INPUT_NAMES, variables)},
        "output": {"name": output["_fis_name"], **_strip(output)},
        "operators": operators,
        "rules": {"list": _rules(sections.get("Rules", []), variables, output, source)},
        "brake": {"threshold": threshold},
    }
    return parse_spec(data, source)


def _strip(var: dict) -> dict:
    return {k: v for k, v in var.items() if not k.startswith("_")}


def _variable(sections: dict, name: str, source: str) -> dict:
    section = sections.get(name)
    if not isinstance(section, dict):
        raise SpecError(source, f"[{name}]", f"a [{name}] section", "nothing")
    universe = _numbers(_value(section, "Range", source, name), source, f"[{name}] Range")
    count = int(_value(section, "NumMFs", source, name))
    terms = {}
    for index in range(1, count + 1):
        key = f"MF{index}"
        match = _MF_LINE.match(section.get(key, (0, ""))[1])
        if not match:
            raise SpecError(source, f"[{name}] {key}", "'name':'kind',[params]", section.get(key, (0, None))[1])
        params = _numbers(match["params"], source, f"[{name}] {key}")
        terms[match["name"]] = {"mf": match["kind"], "params": params}
    return {"_fis_name": _value(section, "Name", source, name), "universe": universe, "terms": terms}


def _rules(lines: list, inputs: list[dict], output: dict, source: str) -> list[dict]:
    rules = []
    for number, line in lines:
        match = _RULE_LINE.match(line)
        if not match:
            raise SpecError(source, f"[Rules] line {number}", "'a b c, o (weight) : connection'", line)
        indices = [int(v) for v in match["terms"].replace(",", " ").split()]
        if len(indices) != 4:
            raise SpecError(source, f"[Rules] line {number}", "3 input indices and 1 output index", line)
        condition = {}
        for name, var, index in zip(INPUT_NAMES, inputs, indices[:3]):
            if index:
                term = list(var["terms"])[abs(index) - 1] if abs(index) <= len(var["terms"]) else f"#{index}"
                condition[name] = f"not {term}" if index < 0 else term
        out_index = indices[3]
        if out_index <= 0 or out_index > len(output["terms"]):
            raise SpecError(source, f"[Rules] line {number}", "an output index 1..NumMFs (no NOT)", out_index)
        connection = match["conn"]
        if connection not in ("1", "2"):
            raise SpecError(source, f"[Rules] line {number}", "connection 1 (AND) or 2 (OR)", connection)
        rules.append({
            "if": condition,
            "then": list(output["terms"])[out_index - 1],
            "weight": float(match["weight"]),
            "connective": "and" if connection == "1" else "or",
        })
    return rules


def _num(value: float) -> str:
    """Shortest text that reads back as the same float (MATLAB style: 10 rather than 10.0)."""
    text = repr(float(value))
    return text.removesuffix(".0")


def write_fis(spec: Spec) -> str:
    """The spec as a MATLAB .fis (Mamdani, version 2.0 syntax)."""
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
        "DefuzzMethod='centroid'",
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
