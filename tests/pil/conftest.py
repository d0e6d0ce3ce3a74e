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
def rx_isr_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("rx_isr_burst.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def isr_call_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("isr_in_call.c", pil_build_dir / "fixtures")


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
    """The real firmware/ image, built offline for both drive variants of platformio.ini.

    Builds are serialised with a lock (parallel test runs share the build directory) and each
    ELF is copied to a content-named file, so a later rebuild cannot change it under a run."""
    import fcntl
    import hashlib

    from mamr_host.firmware_build import build_firmware

    out_dir = pil_build_dir / "firmware"
    out_dir.mkdir(parents=True, exist_ok=True)
    elfs = {}
    with open(out_dir / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for env in ("uno", "uno_hbridge"):
            data = build_firmware(env, out_dir=out_dir / env).elf.read_bytes()
            dest = out_dir / f"{env}-{hashlib.sha256(data).hexdigest()[:16]}.elf"
            if not dest.is_file():
                tmp = dest.with_suffix(".tmp")
                tmp.write_bytes(data)
                os.replace(tmp, dest)
            elfs[env] = dest
    return elfs


@pytest.fixture(scope="session")
def twi_polled_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("twi_polled.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def pwm_release_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("pwm_release.c", pil_build_dir / "fixtures")


@pytest.fixture(scope="session")
def pca_rules_elf(harness: Path, pil_build_dir: Path) -> Path:
    return build_bare("pca_rules.c", pil_build_dir / "fixtures")
