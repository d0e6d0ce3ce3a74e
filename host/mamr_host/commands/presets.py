"""``mamr-host presets``: list the built-in dynamics presets, print any preset as TOML."""

from __future__ import annotations

import argparse

from .. import validate as V

EPILOG = """\
examples:
  mamr-host presets                          the built-in presets, one line each
  mamr-host presets prototype                the prototype preset as a complete TOML file
  mamr-host presets prototype > lab.toml     start a preset file of your own, then edit it
  mamr-host presets lab.toml                 check a preset file and print what it resolves to
  mamr-host presets lab.toml --changed       only what differs from its base
  mamr-host sim --preset lab.toml            a preset file works wherever a preset name does

A preset file has `base = "NAME"` and any RobotParams field overridden (SI units), with the
tables [drive] (kind = "dc_motor" | "ideal", force_max, damping, stiction), [brake] (delay_on,
delay_off, tau_on, tau_off) and an optional [mocap] (latency s, noise m, noise_deg deg, rate Hz);
`mamr-host identify` writes one. Reference: mamr_host.dynamics.preset_file, docs/identification.md.
"""


def register(sub) -> None:
    p = sub.add_parser("presets", help="list the dynamics presets; print one as a TOML file",
                       description="List the built-in dynamics presets, or print one (or a "
                       "preset file, validated) as TOML.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("preset", nargs="?", metavar="NAME|FILE.toml", type=V.text(what="preset"),
                   help="print this preset as TOML (default: list them all)")
    p.add_argument("--changed", action="store_true",
                   help="print only the fields that differ from the base preset")
    p.set_defaults(func=run)


def summary_line(name: str, params) -> str:
    """One line: the numbers that tell the presets apart."""
    d = params.drive
    drive = (f"dc_motor {d.force_max:g} N, {d.damping:g} N*s/m, stiction {d.stiction:g} N"
             if d.kind == "dc_motor" else "ideal force")
    b = params.brake
    brake = ("instant" if b == type(b)() else
             f"{b.delay_on * 1000:g}/{b.delay_off * 1000:g} ms on/off")
    return (f"alpha {params.alpha:g} m, m {params.m:g} kg, I {params.I:g} kg*m^2, "
            f"mu {params.mu1:g}/{params.mu2:g}, rollers {params.roller_resistance:g}; "
            f"drive {drive}; brakes {brake}")


def run(args) -> int:
    from ..dynamics import PRESETS
    from ..dynamics.preset_file import is_preset_path, load_preset_file, preset_to_toml

    if args.preset is None:
        width = max(len(n) for n in PRESETS)
        for name, params in PRESETS.items():
            print(f"{name:<{width}}  {summary_line(name, params)}")
        return 0
    if is_preset_path(args.preset):
        pf = load_preset_file(args.preset)
        print(preset_to_toml(pf.params, pf.base, mocap=pf.mocap, only_changed=args.changed,
                             header=f"{args.preset}, as loaded"), end="")
        return 0
    from ..dynamics import get_preset

    params = get_preset(args.preset)
    print(preset_to_toml(params, args.preset, only_changed=args.changed,
                         header=f"built-in preset {args.preset} (mamr-host presets "
                         f"{args.preset})"), end="")
    return 0
