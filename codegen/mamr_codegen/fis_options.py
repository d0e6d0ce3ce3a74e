"""What a MATLAB ``.fis`` cannot hold: the spec keys carried in ``% mamr:`` comment lines.

A ``.fis`` has keys for the fuzzy system only. The Algorithm-1 threshold and hysteresis, the
table options and the output sampling travel as ``% mamr: KEY = VALUE`` lines (the value in TOML
syntax) that ``export-fis`` appends and ``import-fis`` reads back. On import each key comes from
the caller's flags, else the file's line, else a ``--like`` spec, else a default, and every value
that did not come from the file or a flag is returned as a note, so nothing changes silently.
"""

from __future__ import annotations

import json
import re
import sys
from typing import Any

from .errors import SpecError
from .model import INPUT_NAMES, LutOptions, Spec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

OPTION_LINE = re.compile(r"^mamr:\s*(?P<key>[\w.]+)\s*=\s*(?P<value>.+)$")
# Spec keys a .fis cannot hold, carried in "% mamr:" lines; the value is the CLI flag, if any.
CARRIED = {
    "brake.threshold": "--threshold",
    "brake.hysteresis": "--hysteresis",
    "defuzzification.samples": None,
    "defuzzification.no_rule_fired": "--no-rule-fired",
    "lut.points": None,
    "lut.entry_bits": None,
    "lut.breakpoints": None,
    "lut.fit": None,
    "output.unit": None,
    "meta.description": None,
    "params": None,  # the spec's [params] as one inline table
}
# A fifth of the output's smaller half-width: 0.2 on MATLAB's usual [-1, 1], in F's own units.
DEFAULT_THRESHOLD_FRACTION = 0.2


def parse_option(comment: str, source: str, number: int) -> tuple[str, Any]:
    """One ``mamr: KEY = VALUE`` comment, the value in TOML syntax."""
    match = OPTION_LINE.match(comment)
    if not match:
        raise SpecError(source, f"line {number}", "'% mamr: KEY = VALUE'", comment)
    key = match["key"]
    if key not in CARRIED:
        raise SpecError(source, f"line {number}", "a mamr option key (" + ", ".join(CARRIED) + ")", key)
    try:
        value = tomllib.loads(f"v = {match['value']}")["v"]
    except tomllib.TOMLDecodeError:
        raise SpecError(source, f"line {number} ({key})", "a TOML value", match["value"]) from None
    return key, value


def resolve(
    options: dict[str, Any], in_file: dict, like: Spec | None, output: dict, source: str, notes: list[str]
) -> tuple[dict[str, Any], dict[str, str]]:
    """Each carried key's value and where it came from (noting defaults and --like values)."""
    # A --like spec lends its options, not its description (the design is the file's).
    from_like = options_of(like) if like is not None else {}
    from_like.pop("meta.description", None)
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    quiet_defaults = []
    for key, flag in CARRIED.items():
        if key in options:
            values[key], sources[key] = options[key], flag or key
        elif key in in_file:
            values[key], sources[key] = in_file[key][1], f"{source} line {in_file[key][0]}"
        elif key in from_like:
            values[key], sources[key] = from_like[key], f"--like {like.source}"  # type: ignore[union-attr]
            notes.append(f"{key} = {toml_value(values[key])} (from --like {like.source})")  # type: ignore[union-attr]
        else:
            default = _default(key, output)
            if default is None:
                continue
            values[key], sources[key] = default, "default"
            if flag:
                notes.append(f"{key} = {toml_value(default)} (default{_DEFAULT_WHY.get(key, '')}; "
                             f"pass {flag} to choose)")
            else:
                quiet_defaults.append(f"{key} = {toml_value(default)}")
    if quiet_defaults:
        notes.append("defaults (pass --like SPEC to choose): " + ", ".join(quiet_defaults))
    return values, sources


_DEFAULT_WHY = {
    "brake.threshold": ": a fifth of the output range's smaller half-width, in F's units",
    "brake.hysteresis": ": none",
    "defuzzification.no_rule_fired": ": MATLAB's middle of the output range",
}


def _default(key: str, output: dict) -> Any:
    """What an imported design gets when nothing says otherwise (None: the spec's own default)."""
    lo, hi = output["universe"]
    lut = LutOptions()
    defaults = {
        "brake.threshold": round(DEFAULT_THRESHOLD_FRACTION * min(-lo, hi), 12) if lo < 0 < hi else None,
        "brake.hysteresis": 0.0,
        "defuzzification.samples": 101,
        # MATLAB's evalfis answers the mid-range when no rule fires, and the lab checked its
        # design against evalfis: an imported file keeps MATLAB's meaning (see docs/spec-format.md).
        "defuzzification.no_rule_fired": "matlab",
        "lut.points": list(lut.points),
        "lut.entry_bits": lut.entry_bits,
        "lut.breakpoints": lut.breakpoints,
        "lut.fit": lut.fit,
    }
    return defaults.get(key)


def options_of(spec: Spec) -> dict[str, Any]:
    """The carried keys of ``spec`` as spec-file values."""
    lut = spec.lut
    breakpoints = (
        lut.breakpoints if isinstance(lut.breakpoints, str)
        else {n: list(axis) for n, axis in zip(INPUT_NAMES, lut.breakpoints)}
    )
    carried = {
        "brake.threshold": spec.brake.threshold,
        "brake.hysteresis": spec.brake.hysteresis,
        "defuzzification.samples": spec.defuzz.samples,
        "defuzzification.no_rule_fired": spec.defuzz.no_rule_fired,
        "lut.points": list(lut.points),
        "lut.entry_bits": lut.entry_bits,
        "lut.breakpoints": breakpoints,
        "lut.fit": lut.fit,
        "output.unit": spec.output.unit,
        "meta.description": spec.description,
    }
    if spec.params:
        carried["params"] = dict(spec.params)
    return carried


def located(exc: SpecError, sources: dict[str, str]) -> SpecError:
    """A spec error about a carried key, re-addressed to where its value came from."""
    carried = [k for k in sources if exc.key == k or exc.key.startswith(k + ".")]
    origin = sources[carried[0]] if carried else None
    if origin is None or origin == exc.key:
        return exc
    return SpecError(exc.source, f"{exc.key} (from {origin})", exc.expected, exc.found)


def toml_value(value: Any) -> str:
    """A carried value as TOML text (what a ``% mamr:`` line holds)."""
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return json.dumps(value)
