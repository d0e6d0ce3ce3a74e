"""The run options ``mamr-host sim`` and ``mamr-host sweep`` share: the mocap model (noise,
latency, rate, dropouts), firmware parameters by name and the integrator's sub-step.

Each option is validated here, once, with a one-line error naming the option, what it expects
and what it got; :func:`scenario_changes` turns the parsed values into :class:`Scenario` fields,
so a sweep carries them to every run exactly as ``sim`` does for one.
"""

from __future__ import annotations

import argparse
import math

from .errors import UserError

EPILOG = """\
capture and integration (the same on sim and sweep):
  --mocap-noise 0.3,1      1-sigma heading noise 0.3 deg and position noise 1 mm per axis
  --latency-ms 30          capture to delivery, ms
  --rate-hz 120            pose rate, Hz
  --dropout 0.05,3         5 % of frames lost, in bursts of 3 frames on average
  --param est_beta_q16=800 any firmware parameter by its protocol name (repeatable)
  --substep-ms 0.25        the dynamics model's integration sub-step
"""


def add_run_options(p: argparse.ArgumentParser) -> None:
    from . import validate as V

    def checked(option: str, bad: list[str], example: str):
        """The option's own parser (below) as the validation layer's check: refused at parse
        time, one line; the text is kept for :func:`scenario_changes`."""
        def parse(text: str) -> str:
            _parse_one(option, text)
            return text

        return V.parsed(parse, bad=bad, kind=option.lstrip("-"), keep_text=True, example=example)

    g = p.add_argument_group("capture, firmware parameters, integration")
    g.add_argument("--mocap-noise", metavar="DEG,MM",
                   type=checked("--mocap-noise", ["", "0.3", "nan,1", "-1,1", "0.3,inf"], "0.3,1"),
                   help="1-sigma mocap noise: heading in deg, position in mm (default 0,0)")
    g.add_argument("--latency-ms", metavar="MS",
                   type=checked("--latency-ms", ["", "-1", "nan", "1e9"], "30"),
                   help="mocap latency, ms (default 0)")
    g.add_argument("--rate-hz", metavar="HZ", type=checked("--rate-hz", ["", "0", "inf", "x"], "100"),
                   help="pose rate, Hz (default 100)")
    g.add_argument("--dropout", metavar="P[,BURST]",
                   type=checked("--dropout", ["", "1.5", "nan", "0.1,2,3", "0.5,0.1"], "0.05,3"),
                   help="fraction of frames lost (0..0.99), optional mean burst length in frames")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   type=V.param_assignment(keep_text=True),
                   help="firmware parameter by its protocol name (repeatable; "
                        "`mamr-host params --help` and docs/protocol.md list them)")
    g.add_argument("--substep-ms", metavar="MS",
                   type=checked("--substep-ms", ["", "0", "-1", "nan", "100"], "0.5"),
                   help="integration sub-step of the dynamics model, ms "
                        "(default 1, converged: docs/envelope.md)")


def _parse_one(option: str, text: str) -> None:
    """Validate one option's text as :func:`scenario_changes` reads it (raises UserError)."""
    ns = argparse.Namespace(mocap_noise=None, latency_ms=None, rate_hz=None, dropout=None,
                            param=[], substep_ms=None)
    setattr(ns, option.lstrip("-").replace("-", "_"), text)
    scenario_changes(ns)


def _number(text: str, option: str, expected: str, lo: float, hi: float,
            lo_open: bool = False) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise UserError(f"{option}: expected {expected}, got {text!r}") from None
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        bound = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
        raise UserError(f"{option}: expected {expected} in {bound}, got {text!r}")
    return v


def parse_params(items: list[str]) -> dict[str, int]:
    """``NAME=VALUE`` items -> {name: int}, each name and range checked against the protocol."""
    from . import protocol

    out: dict[str, int] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise UserError(f"--param: expected NAME=VALUE, got {item!r}")
        try:
            prm = protocol.param_by_name(name)
        except Exception:  # noqa: BLE001 - the protocol module's own error type
            raise UserError(f"--param: unknown firmware parameter {name!r} "
                            "(docs/protocol.md lists them)") from None
        try:
            v = int(value)
        except ValueError:
            raise UserError(f"--param {name}: expected an integer ({prm.unit}), got {value!r}") \
                from None
        if not prm.min <= v <= prm.max:
            raise UserError(f"--param {name}: expected {prm.min}..{prm.max} ({prm.unit}), "
                            f"got {v}")
        out[name] = v
    return out


def scenario_changes(args) -> dict:
    """Scenario fields from the parsed options (only those given)."""
    ch: dict = {}
    if args.mocap_noise is not None:
        parts = args.mocap_noise.split(",")
        if len(parts) != 2:
            raise UserError(f"--mocap-noise: expected DEG,MM (e.g. 0.3,1), got "
                            f"{args.mocap_noise!r}")
        ch["mocap_noise_deg"] = _number(parts[0], "--mocap-noise", "a heading sigma in deg",
                                        0.0, 180.0)
        ch["mocap_noise_m"] = _number(parts[1], "--mocap-noise", "a position sigma in mm",
                                      0.0, 1000.0) / 1000.0
    if args.latency_ms is not None:
        ch["mocap_latency"] = _number(args.latency_ms, "--latency-ms", "ms", 0.0, 10000.0) / 1e3
    if args.rate_hz is not None:
        ch["mocap_rate"] = _number(args.rate_hz, "--rate-hz", "Hz", 0.0, 10000.0, lo_open=True)
    if args.dropout is not None:
        parts = args.dropout.split(",")
        if len(parts) not in (1, 2):
            raise UserError(f"--dropout: expected P or P,BURST (e.g. 0.05,3), got "
                            f"{args.dropout!r}")
        prob = _number(parts[0], "--dropout", "a probability", 0.0, 0.99)
        burst = _number(parts[1], "--dropout", "a mean burst length in frames (0 = single)",
                        0.0, 1e6) if len(parts) == 2 else 0.0
        from .dynamics import MocapParams
        from .dynamics.params import ParameterError

        try:
            MocapParams(dropout_prob=prob, dropout_burst=burst)
        except ParameterError as exc:
            raise UserError(f"--dropout: {exc}") from None
        ch["mocap_dropout"], ch["mocap_dropout_burst"] = prob, burst
    if args.param:
        ch["params"] = parse_params(args.param)
    if args.substep_ms is not None:
        ch["substep"] = _number(args.substep_ms, "--substep-ms", "ms", 0.001, 50.0) / 1000.0
    return ch
