"""PIL fixtures: the harness and the test firmwares, built once per session and cached on disk."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from mamr_host.pil import build_harness, default_build_dir
from mamr_host.pil.build import SIMAVR_INCLUDE
from pil_avr_build import build_bare, build_sketch, missing_tools


def _skip_reason() -> str | None:
    if not shutil.which("gcc"):
        return "gcc not found (Debian package gcc)"
    if not (SIMAVR_INCLUDE / "sim_avr.h").is_file():
        return "simavr headers not found (Debian package libsimavr-dev)"
    return missing_tools()


@pytest.fixture(scope="session")
def pil_build_dir() -> Path:
    return Path(os.environ.get("MAMR_PIL_BUILD_DIR", default_build_dir()))


@pytest.fixture(scope="session")
def harness(pil_build_dir: Path) -> Path:
    reason = _skip_reason()
    if reason:
        pytest.skip(f"PIL needs the AVR toolchain and simavr: {reason}")
    return build_harness(pil_build_dir)


@pytest.fixture(scope="session")
def bare_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("bare_echo.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def busy_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("busy_loop.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def sketch_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_sketch("sketch_wire.cpp", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def wdt_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("wdt_reset.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def sleep_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("sleep_tick.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def firmware_elfs(harness: Path, pil_build_dir: Path) -> dict[str, Path]:
    """The real firmware/ image, built offline for both drive variants of platformio.ini."""
    from mamr_host.firmware_build import build_firmware
    return {env: build_firmware(env, out_dir=pil_build_dir / "firmware" / env).elf
            for env in ("uno", "uno_hbridge")}


@pytest.fixture(scope="session")
def pwm_release_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("pwm_release.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def twi_polled_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("twi_polled.c", pil_build_dir / "fixtures")
