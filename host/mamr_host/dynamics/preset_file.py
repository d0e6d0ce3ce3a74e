"""User presets as TOML files: a built-in preset with any RobotParams field overridden.

A preset file names its base and changes what differs (SI units, as in :class:`RobotParams`)::

    base = "prototype"          # any built-in preset (default "paper")
    I = 0.21                    # top-level keys: the scalar RobotParams fields
    mu1 = 0.52

    [drive]                     # the drive model; kind defaults to the base's
    kind = "dc_motor"           # "dc_motor" | "ideal"
    force_max = 17.5            # N
    damping = 31.0              # N*s/m
    stiction = 1.2              # N

    [brake]                     # solenoid timing, s
    delay_on = 0.018
    delay_off = 0.027

    [mocap]                     # optional: what the lab's capture system adds
    latency = 0.014             # s
    noise = 0.0005              # m, position noise (per axis)
    noise_deg = 0.2             # deg, heading noise

:func:`resolve_preset` is the one entry point for anything that accepts "a preset": a built-in
name or a path ending in ``.toml``; :func:`mamr_host.dynamics.get_preset` calls it for paths, so
every command that takes ``--preset NAME`` takes ``--preset FILE.toml`` too. Errors name the file,
the key, what was expected and what was found.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from numbers import Real
from pathlib import Path

from .params import (
    PRESETS,
    BrakeActuator,
    DCMotorDrive,
    IdealDrive,
    ParameterError,
    RobotParams,
)

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

#: RobotParams fields a file may set at the top level (the nested models have their tables).
SCALAR_FIELDS = tuple(f.name for f in dataclasses.fields(RobotParams)
                      if f.name not in ("drive", "brake"))
DRIVE_KINDS = {"dc_motor": DCMotorDrive, "ideal": IdealDrive}
DRIVE_FIELDS = ("force_max", "damping", "stiction")
BRAKE_FIELDS = tuple(f.name for f in dataclasses.fields(BrakeActuator))
MOCAP_FIELDS = ("latency", "noise", "noise_deg", "rate")


@dataclass(frozen=True)
class MocapOverrides:
    """The optional ``[mocap]`` table; None means "not given, keep the scenario's"."""

    latency: float | None = None  # s
    noise: float | None = None  # m, position noise std (each axis)
    noise_deg: float | None = None  # deg, heading noise std
    rate: float | None = None  # Hz

    def given(self) -> dict[str, float]:
        """The fields the file set."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class PresetFile:
    """A loaded preset file."""

    path: str
    base: str
    params: RobotParams
    mocap: MocapOverrides


def is_preset_path(name: object) -> bool:
    """True when ``name`` names a preset file rather than a built-in preset."""
    return isinstance(name, (str, Path)) and str(name).lower().endswith(".toml")


def resolve_preset(name_or_path: str | Path) -> RobotParams:
    """The RobotParams of a built-in preset name or of a preset file (``*.toml``)."""
    if is_preset_path(name_or_path):
        return load_preset_file(name_or_path).params
    from .params import get_preset
    return get_preset(str(name_or_path))


def _number(where: str, key: str, value: object) -> float:
    if not isinstance(value, Real) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(f"{where}: {key}: expected a finite number, found {value!r}")
    return float(value)


def _check_keys(where: str, table: dict, allowed: tuple[str, ...], what: str) -> None:
    for key in table:
        if key not in allowed:
            raise ParameterError(f"{where}: {what}{key}: unknown key; expected one of "
                                 f"{', '.join(allowed)}")


def _drive(where: str, table: object, base: RobotParams):
    if not isinstance(table, dict):
        raise ParameterError(f"{where}: drive: expected a table [drive], found {table!r}")
    _check_keys(where, table, ("kind", *DRIVE_FIELDS), "drive.")
    kind = table.get("kind", base.drive.kind)
    if kind not in DRIVE_KINDS:
        raise ParameterError(f"{where}: drive.kind: expected one of "
                             f"{', '.join(repr(k) for k in DRIVE_KINDS)}, found {kind!r}")
    values = {k: _number(where, f"drive.{k}", table[k]) for k in DRIVE_FIELDS if k in table}
    if kind == "ideal":
        if values:
            raise ParameterError(f"{where}: drive: {', '.join(values)} need kind = \"dc_motor\" "
                                 f"(the ideal drive has no parameters), found kind = \"ideal\"")
        return IdealDrive()
    start = base.drive if isinstance(base.drive, DCMotorDrive) else DCMotorDrive()
    try:
        return dataclasses.replace(start, **values)
    except ParameterError as exc:
        raise ParameterError(f"{where}: drive: {exc}") from None


def _brake(where: str, table: object, base: RobotParams) -> BrakeActuator:
    if not isinstance(table, dict):
        raise ParameterError(f"{where}: brake: expected a table [brake], found {table!r}")
    _check_keys(where, table, BRAKE_FIELDS, "brake.")
    values = {k: _number(where, f"brake.{k}", v) for k, v in table.items()}
    try:
        return dataclasses.replace(base.brake, **values)
    except ParameterError as exc:
        raise ParameterError(f"{where}: brake: {exc}") from None


def _mocap(where: str, table: object) -> MocapOverrides:
    if not isinstance(table, dict):
        raise ParameterError(f"{where}: mocap: expected a table [mocap], found {table!r}")
    _check_keys(where, table, MOCAP_FIELDS, "mocap.")
    values = {k: _number(where, f"mocap.{k}", v) for k, v in table.items()}
    limits = {"latency": (0.0, 10.0), "noise": (0.0, 1.0), "noise_deg": (0.0, 180.0),
              "rate": (1e-3, 10000.0)}
    for k, v in values.items():
        lo, hi = limits[k]
        if not lo <= v <= hi:
            raise ParameterError(f"{where}: mocap.{k}: expected a value in [{lo:g}, {hi:g}], "
                                 f"found {v!r}")
    return MocapOverrides(**values)


def parse_preset(data: dict, where: str = "<preset>") -> PresetFile:
    """A PresetFile from a parsed TOML document (``where`` names it in errors)."""
    allowed = ("base", *SCALAR_FIELDS, "drive", "brake", "mocap")
    _check_keys(where, data, allowed, "")
    base_name = data.get("base", "paper")
    if base_name not in PRESETS:
        raise ParameterError(f"{where}: base: expected a built-in preset "
                             f"({', '.join(sorted(PRESETS))}), found {base_name!r}")
    base = PRESETS[base_name]
    changes = {k: _number(where, k, data[k]) for k in SCALAR_FIELDS if k in data}
    if "drive" in data:
        changes["drive"] = _drive(where, data["drive"], base)
    if "brake" in data:
        changes["brake"] = _brake(where, data["brake"], base)
    mocap = _mocap(where, data["mocap"]) if "mocap" in data else MocapOverrides()
    try:
        params = base.replace(**changes)
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None
    return PresetFile(where, base_name, params, mocap)


def load_preset_file(path: str | Path) -> PresetFile:
    """Read and validate a preset file; every error names the file and the key."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"preset file {p} not found") from None
    except OSError as exc:
        raise ParameterError(f"preset file {p}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{p}: not valid TOML ({exc})") from None
    return parse_preset(data, str(p))


def _value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(v))


def preset_to_toml(params: RobotParams, base: str = "paper", *,
                   mocap: MocapOverrides | None = None, header: str = "",
                   comments: dict[str, str] | None = None, only_changed: bool = False) -> str:
    """TOML text that :func:`load_preset_file` reads back to exactly ``params``.

    ``only_changed`` writes just the fields that differ from ``base`` (with the drive's kind
    whenever the drive table is written); ``comments`` maps a key (``"I"``, ``"drive.damping"``,
    ``"mocap.latency"``) to a note written after its value; ``header`` lines become comments.
    """
    if base not in PRESETS:
        raise ParameterError(f"preset_to_toml: unknown base preset {base!r}")
    ref = PRESETS[base]
    notes = comments or {}

    def line(key: str, name: str, value) -> str:
        note = notes.get(key)
        return f"{name} = {_value(value)}" + (f"  # {note}" if note else "")

    out = [f"# {h}" if h else "#" for h in header.splitlines()]
    out.append(f"base = {_value(base)}")
    for name in SCALAR_FIELDS:
        v = getattr(params, name)
        if not only_changed or v != getattr(ref, name):
            out.append(line(name, name, v))
    if not only_changed or params.drive != ref.drive:
        out += ["", "[drive]", line("drive.kind", "kind", params.drive.kind)]
        if isinstance(params.drive, DCMotorDrive):
            for name in DRIVE_FIELDS:
                v = getattr(params.drive, name)
                same = isinstance(ref.drive, DCMotorDrive) and v == getattr(ref.drive, name)
                if not only_changed or not same:
                    out.append(line(f"drive.{name}", name, v))
    if not only_changed or params.brake != ref.brake:
        out += ["", "[brake]"]
        for name in BRAKE_FIELDS:
            v = getattr(params.brake, name)
            if not only_changed or v != getattr(ref.brake, name):
                out.append(line(f"brake.{name}", name, v))
    given = (mocap or MocapOverrides()).given()
    if given:
        out += ["", "[mocap]"] + [line(f"mocap.{k}", k, v) for k, v in given.items()]
    return "\n".join(out) + "\n"


def mocap_scenario_fields(name_or_path: str | Path) -> dict[str, float]:
    """Scenario overrides (``mocap_latency``, ...) from a preset file's ``[mocap]`` table; {} for
    a built-in name or a file without one."""
    if not is_preset_path(name_or_path):
        return {}
    given = load_preset_file(name_or_path).mocap.given()
    names = {"latency": "mocap_latency", "noise": "mocap_noise_m",
             "noise_deg": "mocap_noise_deg", "rate": "mocap_rate"}
    return {names[k]: v for k, v in given.items()}
