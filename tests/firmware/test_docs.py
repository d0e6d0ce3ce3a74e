"""docs/hardware.md and docs/protocol.md match the code they describe."""

from __future__ import annotations

import re

from mamr_host.firmware_build import ROOT
from mamr_host.firmware_build_ini import read_env

HARDWARE = (ROOT / "docs/hardware.md").read_text()


def test_every_pin_default_is_in_the_pin_map():
    hal = (ROOT / "firmware/src/mamr_hal.h").read_text()
    pins = re.findall(r"#define (MAMR_PIN_\w+) (\d+)", hal)
    assert len(pins) >= 5
    for macro, number in pins:
        assert re.search(rf"\| D{number} \| `{macro}` \|", HARDWARE), f"{macro} = D{number}"


def test_every_build_flag_is_documented():
    for env in ("uno", "uno_hbridge"):
        for flag in read_env(ROOT / "platformio.ini", env).build_flags:
            m = re.match(r"-D(MAMR_\w+)", flag)
            if m:
                assert m.group(1) in HARDWARE, f"{m.group(1)} (platformio.ini) not in hardware.md"


def test_protocol_doc_names_the_host_api():
    from mamr_host import protocol

    doc = (ROOT / "docs/protocol.md").read_text()
    for name in re.findall(r"`(\w+)(?:\(|`)", doc.split("## Host API")[1].split("##")[0]):
        assert hasattr(protocol, name), f"docs/protocol.md names mamr_host.protocol.{name}"
