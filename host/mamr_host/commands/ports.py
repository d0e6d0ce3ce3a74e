"""``mamr-host ports``: the serial ports a board could be on (as ``pio device list`` shows)."""

from __future__ import annotations

import argparse
import json

EPILOG = """\
examples:
  mamr-host ports                 every serial port, a likely UNO first
  mamr-host ports --json          one JSON object per port, one per line
  MAMR_PORT=$(mamr-host ports --board-only | head -1) mamr-host info

A port is marked "UNO?" when its USB vendor is one an UNO or a clone enumerates as (Arduino,
its USB-serial chips: ATmega16U2, CH340, FTDI, CP210x). Prefer the /dev/serial/by-id/ name
for --port: it survives a replug (docs/streaming.md, "Links"). Virtual boards are ptys and are
not listed: their path is the first line `mamr-host virtual-board` prints.

exit status: 0 (also when no port is found), 2 on bad input.
"""

#: USB vendor ids of UNOs and their clones' USB-serial chips.
BOARD_VENDORS = {0x2341: "Arduino", 0x2A03: "Arduino", 0x1A86: "CH340", 0x0403: "FTDI",
                 0x10C4: "CP210x"}


def register(sub) -> None:
    p = sub.add_parser("ports", help="list serial ports (a likely UNO first)",
                       description="List the serial ports of this machine, with their USB ids "
                       "and descriptions, marking the ones an Arduino UNO (or a clone) uses.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="one JSON object per port, one per line")
    p.add_argument("--board-only", action="store_true",
                   help="only the ports that look like an UNO (device paths, one per line)")
    p.set_defaults(func=run)


def list_ports() -> list[dict]:
    """Every serial port pyserial finds, likely boards first, then by device name."""
    from serial.tools import list_ports as lp

    out = []
    for info in lp.comports():
        vendor = BOARD_VENDORS.get(info.vid) if info.vid is not None else None
        out.append({"device": info.device, "description": info.description,
                    "hwid": info.hwid, "vid": info.vid, "pid": info.pid,
                    "serial_number": info.serial_number, "manufacturer": info.manufacturer,
                    "board": vendor is not None, "chip": vendor})
    return sorted(out, key=lambda d: (not d["board"], d["device"]))


def run(args) -> int:
    ports = list_ports()
    if args.board_only:
        ports = [p for p in ports if p["board"]]
    if args.json:
        for p in ports:
            print(json.dumps(p))
        return 0
    if args.board_only:
        for p in ports:
            print(p["device"])
        return 0
    if not ports:
        print("no serial ports found (is the UNO plugged in? on Linux: is your user in the "
              "dialout group?)")
        return 0
    width = max(len(p["device"]) for p in ports)
    for p in ports:
        ids = (f"{p['vid']:04X}:{p['pid']:04X}" if p["vid"] is not None and p["pid"] is not None
               else "-")
        mark = f"UNO? ({p['chip']})" if p["board"] else ""
        print(f"{p['device']:<{width}}  {ids:<9}  {p['description'] or '-'}  {mark}".rstrip())
    return 0
