"""Uncertainty sets: what a lab does not know about its robot, its mocap and its starts, as TOML.

A set names a base dynamics preset and, section by section, the quantities that vary: each is a
plain number (fixed) or one distribution table. The catalogue :data:`KNOWN` is the one list of
what a set may name, with its unit; docs/robustness.md documents the format from it.

Loading is load -> validate -> :class:`UncertaintySet`; every surprise is a
:class:`SetError` that reads ``FILE: KEY: expected ..., found ...``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from mamr_codegen.errors import SpecError

from ..dynamics.params import PRESETS, get_preset
from ..errors import UserError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

SETS_DIR = Path(__file__).resolve().parent / "sets"


class SetError(SpecError):
    """An uncertainty set that cannot be used, located by file and key."""


#: section -> key -> (unit, lowest allowed, highest allowed). The only names a set may use.
KNOWN: dict[str, dict[str, tuple[str, float, float]]] = {
    "robot": {
        "m": ("kg", 0.1, 100.0), "I": ("kg m^2", 1e-3, 100.0),
        "mu": ("-", 0.0, 5.0), "mu1": ("-", 0.0, 5.0), "mu2": ("-", 0.0, 5.0),
        "static_ratio": ("-", 1.0, 3.0), "alpha": ("m", 1e-3, 10.0),
        "roller_resistance": ("-", 0.0, 0.5),
    },
    "drive": {"force_max": ("N", 0.1, 1000.0), "damping": ("N s/m", 0.0, 1000.0),
              "stiction": ("N", 0.0, 1000.0)},
    "brake": {"delay_on_ms": ("ms", 0.0, 1000.0), "delay_off_ms": ("ms", 0.0, 1000.0),
              "tau_on_ms": ("ms", 0.0, 1000.0), "tau_off_ms": ("ms", 0.0, 1000.0)},
    "mocap": {"rate_hz": ("Hz", 1.0, 10000.0), "latency_ms": ("ms", 0.0, 1000.0),
              "sigma_xy_mm": ("mm", 0.0, 1000.0), "sigma_theta_deg": ("deg", 0.0, 180.0),
              "dropout_prob": ("-", 0.0, 0.99), "dropout_burst": ("frames", 0.0, 1e6)},
    # The start, in the world frame.
    "start": {"x": ("m", -100.0, 100.0), "y": ("m", -100.0, 100.0),
              "theta_deg": ("deg", -360.0, 360.0)},
    # The goal, in the frame named by goal.frame ("world", or "start": x ahead of the robot's
    # start pose, y to its left, beta relative to its start heading).
    "goal": {"x": ("m", -100.0, 100.0), "y": ("m", -100.0, 100.0),
             "beta_deg": ("deg", -360.0, 360.0)},
}
GOAL_FRAMES = ("world", "start")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice")


@dataclass(frozen=True)
class Dist:
    """One distribution: ``kind`` of DISTRIBUTIONS with its numbers, mapped from u in [0, 1)."""

    kind: str
    args: tuple[float, ...]
    clip: tuple[float, float] | None = None  # normal only: truncate to [lo, hi]

    def ppf(self, u):
        """Value(s) at the quantile(s) u (inverse CDF), so a sampler on the unit cube suffices."""
        import numpy as np

        u = np.asarray(u, dtype=float)
        if self.kind == "uniform":
            lo, hi = self.args
            return lo + (hi - lo) * u
        if self.kind == "loguniform":
            lo, hi = self.args
            return np.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u)
        if self.kind == "choice":
            idx = np.minimum((u * len(self.args)).astype(int), len(self.args) - 1)
            return np.asarray(self.args)[idx]
        from scipy.stats import norm

        mean, sd = self.args
        lo, hi = self.clip or (-math.inf, math.inf)
        a, b = norm.cdf((lo - mean) / sd), norm.cdf((hi - mean) / sd)
        # Quantiles of the truncated normal: spread u over the kept part of the CDF.
        return mean + sd * norm.ppf(a + (b - a) * np.clip(u, 1e-12, 1 - 1e-12))

    @property
    def bounds(self) -> tuple[float, float]:
        """Smallest and largest value the distribution can give (normal: its clip or +-4 sd)."""
        if self.kind in ("uniform", "loguniform"):
            return self.args[0], self.args[1]
        if self.kind == "choice":
            return min(self.args), max(self.args)
        mean, sd = self.args
        return self.clip or (mean - 4 * sd, mean + 4 * sd)


@dataclass(frozen=True)
class UncertaintySet:
    """A validated set: fixed values and distributions by ``section.key`` name."""

    name: str
    description: str
    preset: str  # base dynamics preset: everything the set does not name comes from it
    duration: float  # s of simulated time per sample
    fixed: dict[str, float] = field(default_factory=dict)  # "section.key" -> value
    uncertain: dict[str, Dist] = field(default_factory=dict)  # "section.key" -> distribution
    goal_frame: str = "world"
    free_x: bool = False
    source: str = "<dict>"

    @property
    def names(self) -> list[str]:
        """The uncertain quantities, in file order: the columns of a sample."""
        return list(self.uncertain)

    def unit(self, name: str) -> str:
        section, key = name.split(".", 1)
        return KNOWN[section][key][0]


def resolve(path_or_name: str | Path) -> Path:
    """A set file by path, or a shipped set by name (``lab`` or ``lab.toml``)."""
    p = Path(path_or_name)
    if p.is_file():
        return p
    shipped = SETS_DIR / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if p.parent == Path(".") and shipped.is_file():
        return shipped
    names = ", ".join(sorted(f.stem for f in SETS_DIR.glob("*.toml")))
    raise SetError(str(p), "(file)", f"a readable TOML file or a shipped set ({names})",
                   "no such file")


def load_set(path_or_name: str | Path) -> UncertaintySet:
    """Read, parse and validate an uncertainty set file (or a shipped set by name)."""
    path = resolve(path_or_name)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SetError(str(path), "(file)", "a readable UTF-8 TOML file", str(exc)) from None
    return parse_set_text(text, str(path))


def parse_set_text(text: str, source: str = "<string>") -> UncertaintySet:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SetError(source, "(syntax)", "valid TOML", str(exc)) from None
    return parse_set(data, source)


def parse_set(data: dict, source: str = "<dict>") -> UncertaintySet:
    """Validate an already-parsed TOML tree into an :class:`UncertaintySet`."""
    allowed = ("meta", "run", *KNOWN)
    for key in data:
        if key not in allowed:
            raise SetError(source, key, f"one of the sections {', '.join(allowed)}", key)
    meta = _table(data, "meta", source)
    _only(meta, ("name", "description", "preset"), "meta.", source)
    run = _table(data, "run", source)
    _only(run, ("duration",), "run.", source)
    preset = _preset(_string(meta, "preset", "meta.", source, "prototype"), source)
    duration = run.get("duration", 90.0)
    if not _is_number(duration) or not 0 < duration <= 3600:
        raise SetError(source, "run.duration", "a number of seconds in (0, 3600]", duration)
    fixed: dict[str, float] = {}
    uncertain: dict[str, Dist] = {}
    goal_frame, free_x = "world", False
    for section, keys in KNOWN.items():
        table = _table(data, section, source)
        for key, value in table.items():
            where = f"{section}.{key}"
            if section == "goal" and key == "frame":
                if value not in GOAL_FRAMES:
                    raise SetError(source, where, " or ".join(f'"{f}"' for f in GOAL_FRAMES),
                                   value)
                goal_frame = value
                continue
            if section == "goal" and key == "free_x":
                if not isinstance(value, bool):
                    raise SetError(source, where, "true or false", value)
                free_x = value
                continue
            if key not in keys:
                extra = ", frame, free_x" if section == "goal" else ""
                raise SetError(source, where, f"one of the keys {', '.join(keys)}{extra}", key)
            lo, hi = keys[key][1], keys[key][2]
            if isinstance(value, dict):
                uncertain[where] = _dist(value, where, source, lo, hi)
            elif _is_number(value):
                _in_range(value, where, source, lo, hi)
                fixed[where] = float(value)
            else:
                raise SetError(source, where, "a number or a distribution table such as "
                               "{ uniform = [lo, hi] }", value)
    if "robot.mu" in {**fixed, **uncertain} and {"robot.mu1", "robot.mu2"} & {*fixed, *uncertain}:
        raise SetError(source, "robot.mu", "either mu (both brakes) or mu1/mu2, not both", "both")
    return UncertaintySet(
        name=_string(meta, "name", "meta.", source, Path(source).stem),
        description=_string(meta, "description", "meta.", source, ""),
        preset=preset, duration=float(duration), fixed=fixed, uncertain=uncertain,
        goal_frame=goal_frame, free_x=free_x, source=source)


def _preset(name: str, source: str) -> str:
    """A built-in preset name, or a preset file (``*.toml``, relative to the set's folder) such
    as ``mamr-host identify`` fits from a lab's logs."""
    if not name.lower().endswith(".toml"):
        if name not in PRESETS:
            raise SetError(source, "meta.preset", f"one of {', '.join(sorted(PRESETS))} or a "
                           f"preset file FILE.toml", name)
        return name
    path = Path(name)
    if not path.is_absolute() and source not in ("<dict>", "<string>"):
        path = Path(source).parent / path
    try:
        get_preset(str(path))
    except UserError as exc:
        raise SetError(source, "meta.preset", "a valid preset file", str(exc)) from None
    return str(path)


def _dist(value: dict, where: str, source: str, lo: float, hi: float) -> Dist:
    kinds = [k for k in value if k in DISTRIBUTIONS]
    extra = [k for k in value if k not in DISTRIBUTIONS and k != "clip"]
    if len(kinds) != 1 or extra:
        raise SetError(source, where, f"one of {', '.join(DISTRIBUTIONS)} (normal may add clip)",
                       value)
    kind = kinds[0]
    args = value[kind]
    if not (isinstance(args, list) and args and all(_is_number(a) for a in args)):
        raise SetError(source, f"{where}.{kind}", "an array of numbers", args)
    args = tuple(float(a) for a in args)
    clip = None
    if "clip" in value:
        if kind != "normal":
            raise SetError(source, f"{where}.clip", "clip only with normal", value["clip"])
        c = value["clip"]
        if not (isinstance(c, list) and len(c) == 2 and all(_is_number(a) for a in c)
                and c[0] < c[1]):
            raise SetError(source, f"{where}.clip", "[lo, hi] with lo < hi", c)
        clip = (float(c[0]), float(c[1]))
    if kind in ("uniform", "loguniform"):
        if len(args) != 2 or not args[0] <= args[1]:
            raise SetError(source, f"{where}.{kind}", "[lo, hi] with lo <= hi", list(args))
        if kind == "loguniform" and args[0] <= 0:
            raise SetError(source, f"{where}.loguniform", "[lo, hi] with 0 < lo", list(args))
    elif kind == "normal":
        if len(args) != 2 or args[1] <= 0:
            raise SetError(source, f"{where}.normal", "[mean, sd] with sd > 0", list(args))
        if clip is None and not (lo <= args[0] - 4 * args[1] and args[0] + 4 * args[1] <= hi):
            raise SetError(source, f"{where}.clip", f"a clip inside [{lo:g}, {hi:g}] (the normal "
                           f"reaches outside it)", "none")
    dist = Dist(kind, args, clip)
    for b in dist.bounds:
        _in_range(b, where, source, lo, hi)
    return dist


def _in_range(value: float, where: str, source: str, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise SetError(source, where, f"values in [{lo:g}, {hi:g}]", value)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _table(data: dict, key: str, source: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise SetError(source, key, "a table", value)
    return value


def _only(data: dict, allowed: tuple[str, ...], path: str, source: str) -> None:
    for key in data:
        if key not in allowed:
            raise SetError(source, f"{path}{key}", f"one of the keys {', '.join(allowed)}", key)


def _string(data: dict, key: str, path: str, source: str, default: str) -> str:
    value = data.get(key, default)
    if not isinstance(value, str):
        raise SetError(source, f"{path}{key}", "a string", value)
    return value
