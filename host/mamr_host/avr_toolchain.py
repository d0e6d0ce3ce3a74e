"""The AVR toolchain definition: the one place for the compiler flags of every AVR build.

``platformio.ini`` holds the project's own flags (``build_flags`` of each ``[env:...]``, the
board, the budgets). What the Arduino platform adds around them (its ``platform.txt``, which
PlatformIO's atmelavr builder follows) and what each board means (MCU, clock, variant) lives
here, and every AVR build reads it:

* the offline firmware image (:mod:`mamr_host.firmware_build`);
* the PIL fixtures and test programs (``tests/pil``), and the bare benchmark programs
  (``benchmarks/avr_micro.py``), which take the MCU and clock of platformio.ini's default
  env's board from :func:`mcu_flags`.

Compiler: Debian's avr-gcc 5.4 and Arduino core 1.8.7 offline; ``pio run`` uses PlatformIO's
avr-gcc 7.3 with these same flags (a different binary: benchmarks/RESULTS.md says which
compiler measured each AVR figure).
"""

from __future__ import annotations

from pathlib import Path

from .errors import UserError
from .firmware_build_ini import read_env

ROOT = Path(__file__).resolve().parents[2]
PLATFORMIO_INI = ROOT / "platformio.ini"
DEFAULT_ENV = "uno"

#: Board id (platformio ``board``) -> MCU, clock, Arduino variant and board macro.
BOARDS = {
    "uno": ("atmega328p", 16000000, "standard", "ARDUINO_AVR_UNO"),
    "nanoatmega328": ("atmega328p", 16000000, "eightanaloginputs", "ARDUINO_AVR_NANO"),
}

#: The Arduino IDE version the core's headers are told (platform.txt's -DARDUINO).
ARDUINO_VERSION = 10807

# Flags Arduino's platform.txt uses for every compile (PlatformIO's atmelavr builder matches).
OPTIMISE = ["-Os"]
SECTIONS = ["-ffunction-sections", "-fdata-sections"]
COMMON = [*OPTIMISE, "-g", *SECTIONS, "-flto", "-MMD"]
C_STD = ["-std=gnu11"]
CFLAGS = [*C_STD, "-fno-fat-lto-objects"]
CXX_STD = ["-std=gnu++11", "-fpermissive", "-fno-exceptions", "-fno-threadsafe-statics"]
CXXFLAGS = [*CXX_STD, "-Wno-error=narrowing"]
LDFLAGS = [*OPTIMISE, "-g", "-flto", "-fuse-linker-plugin", "-Wl,--gc-sections"]
# Debian's Arduino core + avr-gcc 5.4: WString.cpp needs DECIMAL_DIG, which that libc lacks.
ARDUINO_LIBC_FIX = ["-DDECIMAL_DIG=9"]
ARDUINO_EXTRA = [*ARDUINO_LIBC_FIX, "-w"]
#: Warnings of the project's own C (the firmware adds platformio.ini's -Wall -Wextra).
WARNINGS = ["-Wall", "-Wextra", "-Werror"]


def board(env: str = DEFAULT_ENV, ini: Path = PLATFORMIO_INI) -> tuple[str, int, str, str]:
    """(mcu, f_cpu, variant, board macro) of platformio.ini's ``[env:<env>]``."""
    cfg = read_env(ini, env)
    name = cfg.get("board", "")
    if name not in BOARDS:
        raise UserError(f"{ini} [env:{env}] board: expected one of {', '.join(BOARDS)}, "
                        f"found {name!r}")
    mcu, f_cpu, variant, macro = BOARDS[name]
    mcu = cfg.get("board_build.mcu", mcu)
    f_cpu = int(cfg.get("board_build.f_cpu", str(f_cpu)).rstrip("Ll"))
    return mcu, f_cpu, variant, macro


def mcu_flags(env: str = DEFAULT_ENV, ini: Path = PLATFORMIO_INI) -> list[str]:
    """-mmcu and -DF_CPU of the env's board."""
    mcu, f_cpu, _variant, _macro = board(env, ini)
    return [f"-mmcu={mcu}", f"-DF_CPU={f_cpu}L"]


def arduino_defines(env: str = DEFAULT_ENV, ini: Path = PLATFORMIO_INI) -> list[str]:
    """The macros the Arduino platform defines for the env's board."""
    macro = board(env, ini)[3]
    return [f"-DARDUINO={ARDUINO_VERSION}", f"-D{macro}", "-DARDUINO_ARCH_AVR"]


def program_flags(env: str = DEFAULT_ENV, ini: Path = PLATFORMIO_INI) -> list[str]:
    """Flags of a bare avr-libc test or benchmark program built from the core's sources: the
    env's MCU and clock, the firmware's optimisation and C standard, warnings as errors."""
    return [*mcu_flags(env, ini), *OPTIMISE, *C_STD, *WARNINGS]
