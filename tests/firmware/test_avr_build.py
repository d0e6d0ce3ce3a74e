"""The offline AVR build CI runs: image produced, budgets met, no soft-float on the control path."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from mamr_host import avr_toolchain, firmware_build
from mamr_host.cli import main as cli_main

pytestmark = pytest.mark.skipif(
    not shutil.which("avr-gcc") or not (firmware_build.DEFAULT_ARDUINO_AVR / "cores").exists(),
    reason="needs Debian's gcc-avr, avr-libc and arduino-core-avr (.ci/run installs them)")


@pytest.fixture(scope="module", params=["uno", "uno_hbridge"])
def build(request, tmp_path_factory):
    return firmware_build.build_firmware(request.param,
                                         out_dir=tmp_path_factory.mktemp(request.param))


def test_image_is_produced(build):
    assert build.elf.stat().st_size > 0
    assert build.hex.read_text().startswith(":")


def test_lut_share_is_measured(build):
    header = (firmware_build.ROOT / "firmware/include/mamr_lut_table.h").read_text()
    table = int(re.search(r"#define MAMR_LUT_FLASH_BYTES (\d+)", header).group(1))
    assert table <= build.lut_flash_bytes < table + 1024  # table + axes, plus lookup code


def test_flash_within_budget(build):
    # The UNO budget (DESIGN.md): 24 KB of the 32 KB, the rest is headroom for PlatformIO's newer
    # toolchain and the bootloader; platformio.ini must not drift above it.
    assert build.flash_budget == 24576
    assert build.flash_bytes <= build.flash_budget, build.summary()


def test_static_ram_within_budget(build):
    assert build.ram_budget == 1024
    assert build.ram_bytes <= build.ram_budget, build.summary()


def test_no_soft_float_linked(build):
    assert build.float_symbols == []  # nothing in the whole image
    assert build.core_float_refs == []  # and the core alone calls none


def test_float_detector_detects_float(tmp_path):
    # The check above is only worth something if it can fail.
    src = tmp_path / "f.c"
    src.write_text("float g(float a, float b) { return a * b + (float)(long)a; }\n")
    obj = tmp_path / "f.o"
    firmware_build._run(["avr-gcc", *avr_toolchain.mcu_flags(), *avr_toolchain.OPTIMISE, "-c",
                         str(src), "-o", str(obj)], "compile")
    assert {"__mulsf3", "__addsf3"} <= set(firmware_build.float_symbols(obj, undefined_only=True))


def test_cli_prints_elf_and_sizes(tmp_path, capsys):
    cli_main(["firmware", "build", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert out.startswith(str(tmp_path / "firmware.elf"))
    assert re.search(r"flash \d+ / 24576 B \(fuzzy LUT \d+ B\), static RAM \d+ / 1024 B", out)


def test_cli_exit_status_follows_the_budgets(tmp_path, capsys):
    rc = cli_main(["firmware", "build", "--out", str(tmp_path), "--json"])
    result = json.loads(capsys.readouterr().out)
    over = (result["flash_bytes"] > result["flash_budget"]
            or result["ram_bytes"] > result["ram_budget"])
    assert rc == (1 if over else 0)
    assert bool(result["problems"]) == over


def test_cli_names_a_missing_env(capsys):
    assert cli_main(["firmware", "build", "--env", "mega"]) == 2
    assert "no [env:mega]" in capsys.readouterr().err


def test_one_avr_toolchain_definition():
    # MCU and clock come from platformio.ini's board through mamr_host.avr_toolchain; no other
    # build, test or benchmark spells them (test_pil_bare's other-MCU image is the exception it
    # means to be).
    root = firmware_build.ROOT
    assert avr_toolchain.mcu_flags() == ["-mmcu=atmega328p", "-DF_CPU=16000000L"]
    spelled = []
    for folder in ("host", "tests", "benchmarks", "scripts", "firmware"):
        for path in (root / folder).rglob("*.py"):
            if path.name in ("avr_toolchain.py", "test_pil_bare.py", "test_avr_build.py"):
                continue
            text = path.read_text()
            if re.search(r"-mmcu=atmega|-DF_CPU=\d", text):
                spelled.append(str(path.relative_to(root)))
    assert spelled == [], f"AVR flags spelled outside mamr_host/avr_toolchain.py: {spelled}"
