"""Firmware parameter overrides by their protocol names: ``NAME=VALUE`` and params files.

A params file is what ``mamr-host tune`` writes beside a tuned spec: one ``[params]`` table of
``name = integer`` (protocol units), checked against the protocol's names and ranges.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mamr_codegen import protocol as definition

from ..errors import UserError
from .uncertainty import SetError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_BY_NAME = {p.name: p for p in definition.PARAMS}


def check(name: str, value: int, where: str) -> int:
    """``value`` if ``name`` is a parameter and value is in its range; else a UserError."""
    p = _BY_NAME.get(name)
    if p is None:
        raise UserError(f"{where}: unknown firmware parameter {name!r}; known: "
                        f"{', '.join(_BY_NAME)}")
    if isinstance(value, bool) or not isinstance(value, int) or not p.min <= value <= p.max:
        raise UserError(f"{where}: {name}: expected an integer in [{p.min}, {p.max}] {p.unit}, "
                        f"found {value!r}")
    return value


def parse_items(items: list[str]) -> dict[str, int]:
    """``--param NAME=VALUE`` items (repeatable) as a dict."""
    out: dict[str, int] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep:
            raise UserError(f"--param: expected NAME=VALUE, found {item!r}")
        try:
            value = int(text)
        except ValueError:
            raise UserError(f"--param {name.strip()}: expected an integer, found {text!r}") \
                from None
        out[name.strip()] = check(name.strip(), value, "--param")
    return out


def load_file(path: str | Path) -> dict[str, int]:
    """The ``[params]`` table of a params TOML file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SetError(str(path), "(file)", "a readable TOML file", exc.strerror) from None
    except tomllib.TOMLDecodeError as exc:
        raise SetError(str(path), "(syntax)", "valid TOML", str(exc)) from None
    extra = [k for k in data if k not in ("params", "meta")]
    if extra:
        raise SetError(str(path), extra[0], "only the tables [meta] and [params]", extra[0])
    table = data.get("params", {})
    if not isinstance(table, dict):
        raise SetError(str(path), "params", "a table", table)
    return {k: check(k, v, f"{path}: params") for k, v in table.items()}


def to_toml(params: dict[str, int], note: str) -> str:
    """A params file (the inverse of :func:`load_file`)."""
    lines = [f"# {ln}" for ln in note.splitlines()] + ["", "[params]"]
    for name, value in params.items():
        p = _BY_NAME[name]
        lines.append(f"{name} = {int(value)}  # {p.unit}: {p.doc}")
    return "\n".join(lines) + "\n"
