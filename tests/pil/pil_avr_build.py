"""Compile the PIL test firmwares in ``fixtures/`` with avr-gcc, cached by content hash.

Two flavours, matching what the real firmware build uses: a bare avr-libc program, and an
Arduino sketch linked with Debian's Arduino core (arduino-core-avr) and its Wire library.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mamr_host import avr_toolchain
from mamr_host.firmware_build import DEFAULT_ARDUINO_AVR as ARDUINO

FIXTURES = Path(__file__).with_name("fixtures")
# The toolchain definition (mamr_host.avr_toolchain): platformio.ini's default board, the
# firmware's optimisation and sections (no LTO: the fixtures are small), Arduino's macros.
MCU_FLAGS = avr_toolchain.mcu_flags()
ARDUINO_DEFS = [*avr_toolchain.arduino_defines(), *avr_toolchain.ARDUINO_LIBC_FIX]
COMMON = [*avr_toolchain.OPTIMISE, *avr_toolchain.SECTIONS]
CXX_FLAGS = avr_toolchain.CXX_STD


def missing_tools() -> str | None:
    """Why the fixtures cannot be built here (naming the Debian package), or None."""
    if not shutil.which("avr-gcc") or not shutil.which("avr-g++"):
        return "avr-gcc not found (Debian packages gcc-avr and avr-libc)"
    if not (ARDUINO / "cores" / "arduino" / "Arduino.h").is_file():
        return f"Arduino core not found under {ARDUINO} (Debian package arduino-core-avr)"
    return None


def _digest(*parts: bytes) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p).digest())
    return h.hexdigest()[:16]


def _run(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}\n{proc.stderr}")


def _atomic_link(out: Path, link_cmd) -> Path:
    """Build into a temporary file, then rename, so parallel runs never see half an ELF."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".elf", dir=out.parent)
    os.close(fd)
    try:
        link_cmd(tmp)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def build_bare(name: str, cache_dir: Path) -> Path:
    """``fixtures/<name>`` (C, avr-libc only) -> cached ELF."""
    src = FIXTURES / name
    flags = [*MCU_FLAGS, *COMMON, "-Wall", "-Werror", "-Wl,--gc-sections"]
    out = cache_dir / f"{src.stem}-{_digest(src.read_bytes(), ' '.join(flags).encode())}.elf"
    if out.is_file():
        return out
    return _atomic_link(out, lambda tmp: _run(["avr-gcc", *flags, str(src), "-o", tmp]))


def _arduino_sources() -> list[Path]:
    core = ARDUINO / "cores" / "arduino"
    wire = ARDUINO / "libraries" / "Wire" / "src"
    return sorted([*core.glob("*.c"), *core.glob("*.cpp"), wire / "Wire.cpp",
                   wire / "utility" / "twi.c"])


def build_sketch(name: str, cache_dir: Path) -> Path:
    """``fixtures/<name>`` (C++ sketch) + Arduino core + Wire -> cached ELF."""
    src = FIXTURES / name
    sources = [*_arduino_sources(), src]
    includes = [f"-I{ARDUINO / 'cores' / 'arduino'}", f"-I{ARDUINO / 'variants' / 'standard'}",
                f"-I{ARDUINO / 'libraries' / 'Wire' / 'src'}"]
    flags = [*MCU_FLAGS, *ARDUINO_DEFS, *COMMON, *includes]
    key = _digest(*(s.read_bytes() for s in sources), " ".join(flags).encode())
    out = cache_dir / f"{src.stem}-{key}.elf"
    if out.is_file():
        return out

    def link(tmp: str) -> None:
        with tempfile.TemporaryDirectory(dir=cache_dir) as objdir:
            def compile_one(i_s: tuple[int, Path]) -> str:
                i, s = i_s
                obj = str(Path(objdir) / f"{i:02d}-{s.name}.o")
                if s.suffix == ".c":
                    _run(["avr-gcc", *flags, *avr_toolchain.C_STD, "-c", str(s), "-o", obj])
                else:
                    _run(["avr-g++", *flags, *CXX_FLAGS, "-c", str(s), "-o", obj])
                return obj
            with ThreadPoolExecutor(max_workers=2) as pool:
                objs = list(pool.map(compile_one, enumerate(sources)))
            _run(["avr-gcc", *MCU_FLAGS, *avr_toolchain.OPTIMISE, "-Wl,--gc-sections", "-o", tmp,
                  *objs, "-lm"])

    return _atomic_link(out, link)
