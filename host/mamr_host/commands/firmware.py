"""``mamr-host firmware``: build the UNO firmware offline and inspect the protocol it speaks."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .. import firmware_build
from .. import validate as V
from ..errors import UserError
from ..firmware_build_ini import envs

_BUILD_EPILOG = """\
what it does:
  Compiles firmware/src (the sketch), firmware/lib/mamr_core (the portable core) and Debian's
  Arduino AVR core with avr-gcc -Os for the board of platformio.ini's [env:ENV], using that
  env's build_flags, so CI proves the same image `pio run` would build. Prints the ELF path and
  flash / static-RAM use; exits 1 when either exceeds the env's custom_mamr_*_budget or when a
  soft-float routine got linked.

examples:
  mamr-host firmware build                    # [env:uno], Adafruit Motor Shield V2 drive
  mamr-host firmware build --env uno_hbridge  # PWM+DIR H-bridge drive
  mamr-host firmware build --json             # machine-readable result

needs: apt-get install gcc-avr avr-libc arduino-core-avr (or MAMR_ARDUINO_AVR=<core dir>)
flash a board with the result: avrdude -p m328p -c arduino -P /dev/ttyACM0 -b 115200 \\
  -U flash:w:build/firmware/uno/firmware.hex
"""


def register(subparsers) -> None:
    fw = subparsers.add_parser(
        "firmware", help="build the UNO firmware offline (avr-gcc) and show its protocol",
        description="Firmware tools: an offline AVR build that matches `pio run`, and the wire "
        "protocol the firmware speaks.")
    sub = fw.add_subparsers(dest="firmware_command", metavar="ACTION")
    fw.set_defaults(func=lambda _args: (fw.print_help(), 2)[1])

    b = sub.add_parser("build", help="compile firmware.elf/.hex and check flash/RAM budgets",
                       description="Build the UNO firmware without PlatformIO.",
                       epilog=_BUILD_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("--env", default="uno", type=V.text(80, "environment"), help="platformio.ini environment (default: uno)")
    b.add_argument("--out", type=V.output_dir(as_path=True), default=None,
                   help="build directory (default: build/firmware/ENV in the checkout)")
    b.add_argument("--arduino-dir", type=V.input_dir(as_path=True), default=None,
                   help="Arduino AVR core (default: $MAMR_ARDUINO_AVR or "
                   f"{firmware_build.DEFAULT_ARDUINO_AVR})")
    b.add_argument("--project", type=V.input_dir(as_path=True), default=firmware_build.ROOT,
                   help="directory holding platformio.ini and firmware/ (default: this checkout)")
    b.add_argument("--json", action="store_true", help="print the result as JSON")
    b.set_defaults(func=_build)

    p = sub.add_parser("protocol", help="print the protocol definition (ids, layouts, hash)",
                       description="Dump the one protocol definition (codegen/mamr_codegen/"
                       "protocol.py) as JSON, with its hash as the firmware reports it in INFO.")
    p.set_defaults(func=_protocol)


def _build(args) -> int:
    ini = args.project / "platformio.ini"
    if ini.exists() and args.env not in envs(ini):
        raise UserError(f"{ini}: no [env:{args.env}]; environments: {', '.join(envs(ini))}")
    from ..progress import Progress
    with Progress().stage(f"building firmware [{args.env}]"):
        result = firmware_build.build_firmware(args.env, out_dir=args.out,
                                               arduino_dir=args.arduino_dir,
                                               project_dir=args.project)
    problems = list(result.over_budget)
    if result.float_symbols or result.core_float_refs:
        problems.append("soft-float linked: "
                        + ", ".join(sorted(set(result.float_symbols + result.core_float_refs))))
    if args.json:
        print(json.dumps({"env": result.env, "elf": str(result.elf), "hex": str(result.hex),
                          "flash_bytes": result.flash_bytes, "flash_budget": result.flash_budget,
                          "ram_bytes": result.ram_bytes, "ram_budget": result.ram_budget,
                          "lut_flash_bytes": result.lut_flash_bytes,
                          "float_symbols": result.float_symbols,
                          "core_float_refs": result.core_float_refs, "problems": problems},
                         indent=2))
    else:
        print(result.summary())
    for problem in problems:
        print(f"mamr-host: firmware over budget: {problem}", file=sys.stderr)
    return 1 if problems else 0


def _protocol(_args) -> int:
    from mamr_codegen import protocol as definition

    data = definition.canonical()
    data["protocol_hash"] = f"0x{definition.protocol_hash():08X}"
    print(json.dumps(data, indent=2))
    return 0
