"""Build the PIL harness (``harness.c`` and friends) with the host gcc against libsimavr, cached
by content.

The harness is compiled at run time rather than shipped: it must match the installed simavr
(it reads simavr's UART struct, whose layout is in the installed headers). The cache key hashes
the source, the compile command and the simavr headers it depends on, so upgrading
``libsimavr-dev`` or editing the harness rebuilds it, and nothing else does.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import UserError

log = logging.getLogger(__name__)

HERE = Path(__file__).parent
HARNESS_SOURCE = HERE / "harness.c"
# The harness's C files (harness.c: entry point and protocol) and their shared header.
SOURCES = tuple(HERE / name for name in ("harness.c", "pil_uart.c", "pil_twi.c", "pil_io.c"))
HEADERS = (HERE / "pil.h",)
SIMAVR_INCLUDE = Path("/usr/include/simavr")
# The headers whose structs and macros the harness compiles against.
SIMAVR_HEADERS = ("sim_avr.h", "sim_elf.h", "sim_irq.h", "sim_io.h", "sim_cycle_timers.h",
                  "avr_uart.h", "avr_ioport.h", "avr_twi.h", "avr_extint.h", "avr_eeprom.h", "fifo_declare.h")
CFLAGS = ("-O2", "-std=gnu11", "-Wall", "-Wextra", "-Werror")
LIBS = ("-lsimavr",)
BINARY_PREFIX = "mamr-pil-harness-"


def default_build_dir() -> Path:
    """``$MAMR_PIL_BUILD_DIR``, else ``build/pil`` in a source checkout, else the user cache."""
    env = os.environ.get("MAMR_PIL_BUILD_DIR")
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[3]
    if (root / "pyproject.toml").is_file() and (root / "host" / "mamr_host").is_dir():
        return root / "build" / "pil"
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return cache / "mamr" / "pil"


def _check_toolchain(cc: str, include_dir: Path) -> str:
    """Resolve the compiler and check simavr's headers; errors say which Debian package."""
    cc_path = shutil.which(cc)
    if not cc_path:
        raise UserError(f"PIL harness: C compiler {cc!r} not found (Debian package: gcc)")
    if not (include_dir / "sim_avr.h").is_file():
        raise UserError(
            f"PIL harness: simavr headers not found ({include_dir}/sim_avr.h); "
            "install the Debian package libsimavr-dev (it brings libsimavr2)")
    return cc_path


def _check_sources() -> None:
    """The C files ship inside the package; a build without them is an installation error."""
    missing = [p.name for p in (*SOURCES, *HEADERS) if not p.is_file()]
    if missing:
        raise UserError(f"PIL harness sources missing from {HERE}: {', '.join(missing)} "
                        "(the package must ship mamr_host/pil/*.c and *.h as package data)")


def _cache_key(cc_path: str, include_dir: Path) -> str:
    """Hash of everything that changes the binary: source, flags, compiler, simavr headers."""
    h = hashlib.sha256()
    for path in (*SOURCES, *HEADERS):
        h.update(path.name.encode() + path.read_bytes())
    h.update(" ".join((cc_path, *CFLAGS, *LIBS)).encode())
    version = subprocess.run([cc_path, "--version"], capture_output=True, text=True,
                             check=False).stdout
    h.update(version.encode())
    for name in SIMAVR_HEADERS:
        header = include_dir / name
        if header.is_file():
            h.update(name.encode() + header.read_bytes())
    return h.hexdigest()[:16]


def build_harness(build_dir: Path | None = None, *, cc: str = "gcc",
                  include_dir: Path = SIMAVR_INCLUDE) -> Path:
    """Return the path of the harness binary, compiling it first if the cache has no match."""
    cc_path = _check_toolchain(cc, include_dir)
    _check_sources()
    out_dir = Path(build_dir) if build_dir else default_build_dir()
    binary = out_dir / f"{BINARY_PREFIX}{_cache_key(cc_path, include_dir)}"
    if binary.is_file() and os.access(binary, os.X_OK):
        return binary
    out_dir.mkdir(parents=True, exist_ok=True)
    # Compile to a temporary name and rename: concurrent test workers never see half a file.
    fd, tmp = tempfile.mkstemp(prefix=".harness-", dir=out_dir)
    os.close(fd)
    cmd = [cc_path, *CFLAGS, f"-I{include_dir}", *map(str, SOURCES), "-o", tmp, *LIBS]
    log.info("building PIL harness: %s", " ".join(cmd))
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        os.unlink(tmp)
        detail = proc.stderr.strip()
        if "cannot find -lsimavr" in detail:
            raise UserError("PIL harness: libsimavr.so not found; install the Debian package "
                            "libsimavr-dev")
        raise UserError(f"PIL harness: compiling {HERE} failed:\n{detail}")
    os.chmod(tmp, 0o755)
    os.replace(tmp, binary)
    return binary
