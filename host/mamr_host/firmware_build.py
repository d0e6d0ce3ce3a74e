"""Offline firmware builds: the UNO image with Debian's avr-gcc, and the core as a host library.

The PlatformIO registry is not reachable from CI machines, so this module rebuilds what
``pio run`` would, from the same sources and the flags in ``platformio.ini``:

* :func:`build_firmware` compiles ``firmware/src`` (the sketch), ``firmware/lib/mamr_core`` and
  Debian's Arduino AVR core for the board of an ``[env:...]``, links ``firmware.elf`` and
  ``firmware.hex``, measures flash and static RAM against the ``custom_mamr_*_budget`` options, and
  lists any soft-float routine that got linked.
* :func:`build_core_library` compiles the portable core with the host gcc into a shared library
  for SIL runs and tests (cached by a content hash of sources, headers and flags).

Object files are cached per build directory; a changed command line or dependency rebuilds.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from . import avr_toolchain
from .errors import UserError
from .firmware_build_ini import read_env

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_ARDUINO_AVR = Path("/usr/share/arduino/hardware/arduino/avr")
CORE_DIR_REL = Path("firmware/lib/mamr_core")
INCLUDE_DIR_REL = Path("firmware/include")
SRC_DIR_REL = Path("firmware/src")

#: libgcc soft-float entry points: any of them in the image means float arithmetic was linked.
SOFT_FLOAT = re.compile(r"^__(add|sub|mul|div|neg|cmp|eq|ne|lt|le|gt|ge|unord)sf3?$|"
                        r"^__(fix|fixuns)sf[sd]i$|^__float(un)?s[id]sf$|^__fp_\w+$|"
                        r"^(sin|cos|tan|atan2?|sqrt|pow|exp|log|floor|ceil|fmod|round|lround)f?$")

# The toolchain definition (mamr_host.avr_toolchain): the Arduino platform's flags around
# platformio.ini's own.
_COMMON = avr_toolchain.COMMON
_CFLAGS = avr_toolchain.CFLAGS
_CXXFLAGS = avr_toolchain.CXXFLAGS
_LDFLAGS = avr_toolchain.LDFLAGS
_ARDUINO_EXTRA = avr_toolchain.ARDUINO_EXTRA


@dataclass
class BuildResult:
    """What :func:`build_firmware` produced and measured."""

    env: str
    elf: Path
    hex: Path
    flash_bytes: int  # .text + .data (initialised data is stored in flash too)
    ram_bytes: int  # .data + .bss + .noinit (static RAM; the stack is what remains)
    flash_budget: int
    ram_budget: int
    float_symbols: list[str] = field(default_factory=list)
    core_float_refs: list[str] = field(default_factory=list)
    lut_flash_bytes: int = 0  # the fuzzy table, its axes and its lookup code (mamr_lut_*)

    @property
    def over_budget(self) -> list[str]:
        out = []
        if self.flash_bytes > self.flash_budget:
            out.append(f"flash {self.flash_bytes} B > budget {self.flash_budget} B")
        if self.ram_bytes > self.ram_budget:
            out.append(f"static RAM {self.ram_bytes} B > budget {self.ram_budget} B")
        return out

    def summary(self) -> str:
        return (f"{self.elf}\nflash {self.flash_bytes} / {self.flash_budget} B "
                f"(fuzzy LUT {self.lut_flash_bytes} B), "
                f"static RAM {self.ram_bytes} / {self.ram_budget} B "
                f"(env {self.env}; soft-float routines linked: "
                f"{', '.join(self.float_symbols) or 'none'})")


def _tool(name: str) -> str:
    path = shutil.which(name)
    if not path:
        raise UserError(f"{name} not found on PATH: install Debian's gcc-avr and avr-libc "
                        f"(apt-get install gcc-avr avr-libc arduino-core-avr)")
    return path


def _run(cmd: list[str], what: str) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise UserError(f"{what} failed (exit {proc.returncode}):\n{' '.join(cmd)}\n"
                        f"{proc.stderr.strip() or proc.stdout.strip()}")
    return proc.stdout


def _deps_newer(obj: Path, depfile: Path) -> bool:
    """True when a dependency listed in the gcc .d file is newer than the object."""
    try:
        text = depfile.read_text().replace("\\\n", " ")
    except OSError:
        return True
    mtime = obj.stat().st_mtime
    for dep in text.split(":", 1)[-1].split():
        try:
            if Path(dep).stat().st_mtime > mtime:
                return True
        except OSError:
            return True
    return False


def _compile(cmd: list[str], src: Path, obj: Path) -> None:
    """Compile src into obj unless the cached object has the same command and fresh deps."""
    stamp = obj.with_suffix(".cmd")
    line = " ".join(cmd)
    if (obj.exists() and stamp.exists() and stamp.read_text() == line
            and not _deps_newer(obj, obj.with_suffix(".d"))):
        return
    obj.parent.mkdir(parents=True, exist_ok=True)
    _run(cmd + ["-c", str(src), "-o", str(obj)], f"compiling {src}")
    stamp.write_text(line)


def _sources(folder: Path, recursive: bool = False) -> list[Path]:
    pattern = "**/*" if recursive else "*"
    return sorted(p for p in folder.glob(pattern) if p.suffix in (".c", ".cpp", ".S"))


def _command(src: Path, base: list[str], extra: list[str]) -> list[str]:
    gcc = _tool("avr-g++" if src.suffix == ".cpp" else "avr-gcc")
    if src.suffix == ".S":
        lang = ["-x", "assembler-with-cpp"]
    else:
        lang = _CXXFLAGS if src.suffix == ".cpp" else _CFLAGS
    return [gcc] + _COMMON + lang + base + extra


def _sizes(elf: Path) -> dict[str, int]:
    out = _run([_tool("avr-size"), "-A", str(elf)], "avr-size")
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def float_symbols(obj_or_elf: Path, undefined_only: bool = False) -> list[str]:
    """Soft-float routines defined in (or, with undefined_only, referenced by) an AVR file."""
    cmd = [_tool("avr-nm")] + (["-u"] if undefined_only else []) + [str(obj_or_elf)]
    names = [line.split()[-1] for line in _run(cmd, "avr-nm").splitlines() if line.strip()]
    return sorted({n for n in names if SOFT_FLOAT.match(n)})


def lut_flash_bytes(elf: Path) -> int:
    """Flash taken by the fuzzy lookup (table, axes, code): every mamr_lut_* symbol in flash."""
    out = _run([_tool("avr-nm"), "-S", str(elf)], "avr-nm")
    total = 0
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3].startswith("mamr_lut_") and parts[2] in "tTrR":
            total += int(parts[1], 16)
    return total


def _core_float_refs(base: list[str], out_dir: Path) -> list[str]:
    """Compile the portable core alone without LTO and list float routines it calls."""
    refs: set[str] = set()
    for src in _sources(ROOT / CORE_DIR_REL):
        obj = out_dir / "core-check" / (src.stem + ".o")
        cmd = ([_tool("avr-gcc"), *avr_toolchain.OPTIMISE, *avr_toolchain.C_STD,
                "-ffunction-sections", "-MMD"] + base)
        _compile(cmd, src, obj)
        refs |= set(float_symbols(obj, undefined_only=True))
    return sorted(refs)


def build_firmware(env: str = "uno", out_dir: Path | None = None,
                   arduino_dir: Path | None = None, project_dir: Path = ROOT,
                   jobs: int | None = None, law: str | None = None) -> BuildResult:
    """Build the UNO image of platformio.ini's ``[env:<env>]`` offline; see the module doc.
    ``law``: compile that control law in (:func:`law_flags`; the environment must not choose
    one itself), into ``build/firmware/<env>-<law>`` unless ``out_dir`` says otherwise."""
    ini = project_dir / "platformio.ini"
    cfg = read_env(ini, env)
    flags = list(cfg.build_flags)
    if law is not None:
        if any(f.startswith("-DMAMR_LAW=") for f in flags):
            raise UserError(f"[env:{env}] already chooses a control law; build it without law=")
        flags += law_flags(law, project_dir)
    mcu, _f_cpu, variant, _macro = avr_toolchain.board(env, ini)
    arduino = Path(arduino_dir or os.environ.get("MAMR_ARDUINO_AVR", DEFAULT_ARDUINO_AVR))
    core_src = arduino / "cores" / "arduino"
    if not (core_src / "Arduino.h").exists():
        raise UserError(f"Arduino AVR core not found at {arduino} (expected cores/arduino/"
                        f"Arduino.h): apt-get install arduino-core-avr, or set MAMR_ARDUINO_AVR")
    out = Path(out_dir or project_dir / "build" / "firmware" / (f"{env}-{law}" if law else env))
    # The sketch uses the Arduino core and the header-only EEPROM library (no Wire: the HAL has
    # its own polled TWI master), which is what PlatformIO's dependency finder picks too.
    includes = [project_dir / INCLUDE_DIR_REL, project_dir / CORE_DIR_REL, core_src,
                arduino / "variants" / variant, arduino / "libraries" / "EEPROM" / "src"]
    base = (avr_toolchain.mcu_flags(env, ini) + avr_toolchain.arduino_defines(env, ini)
            + [f"-I{p}" for p in includes])
    # As in PlatformIO: -I paths are replaced by the include list above, -Wl,... go to the link.
    user_flags = [f for f in flags if not f.startswith(("-I", "-Wl,"))]
    link_flags = [f for f in flags if f.startswith("-Wl,")]
    jobs_list = []
    for src in _sources(project_dir / SRC_DIR_REL) + _sources(project_dir / CORE_DIR_REL):
        extra = user_flags + ["-Werror"]
        obj = out / "obj" / "mamr" / src.relative_to(project_dir).with_suffix(src.suffix + ".o")
        jobs_list.append((_command(src, base, extra), src, obj))
    for src in _sources(core_src, recursive=True):
        obj = out / "obj" / "arduino" / src.relative_to(core_src).with_suffix(src.suffix + ".o")
        jobs_list.append((_command(src, base, user_flags + _ARDUINO_EXTRA), src, obj))
    with ThreadPoolExecutor(max_workers=jobs or os.cpu_count() or 1) as pool:
        for fut in [pool.submit(_compile, *j) for j in jobs_list]:
            fut.result()
    elf, hexfile = out / "firmware.elf", out / "firmware.hex"
    own = [str(j[2]) for j in jobs_list if j[2].parts[len(out.parts) + 1] == "mamr"]
    # The Arduino core goes into an archive, as in the Arduino IDE and PlatformIO, so
    # only the objects something references get linked (IPAddress, Tone, ... stay out).
    archive = out / "libframework.a"
    archive.unlink(missing_ok=True)
    _run([_tool("avr-gcc-ar"), "rcs", str(archive)]
         + [str(j[2]) for j in jobs_list if str(j[2]) not in own], "archiving the Arduino core")
    _run([_tool("avr-gcc"), f"-mmcu={mcu}"] + _LDFLAGS + link_flags + ["-o", str(elf)] + own
         + [str(archive), "-lm"], "linking firmware.elf")
    _run([_tool("avr-objcopy"), "-O", "ihex", "-R", ".eeprom", str(elf), str(hexfile)],
         "avr-objcopy")
    s = _sizes(elf)
    return BuildResult(
        env=env, elf=elf, hex=hexfile,
        flash_bytes=s.get(".text", 0) + s.get(".data", 0),
        ram_bytes=s.get(".data", 0) + s.get(".bss", 0) + s.get(".noinit", 0),
        flash_budget=cfg.budget("custom_mamr_flash_budget"),
        ram_budget=cfg.budget("custom_mamr_ram_budget"),
        float_symbols=float_symbols(elf),
        core_float_refs=_core_float_refs(base + user_flags, out),
        lut_flash_bytes=lut_flash_bytes(elf))


# --- host shared library of the core (SIL, tests, fuzzers) ----------------------------------

#: Warnings of every host build of the core (SIL library, batch driver, fuzzers).
CORE_WARNINGS = ["-Wall", "-Wextra", "-Werror"]
HOST_CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", *CORE_WARNINGS]
#: The sanitised fuzz builds of firmware/fuzz/fuzz_core.c: standalone (gcc, build_fuzzer) and
#: libFuzzer (clang, mamr_host.fuzzing) add only their sanitizer set and engine flag.
FUZZ_CFLAGS = ["-std=c99", "-O1", "-g", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all",
               *CORE_WARNINGS]


def core_sources(project_dir: Path = ROOT) -> tuple[list[Path], list[Path]]:
    """The core's C files and every header they may include (core + generated)."""
    core = project_dir / CORE_DIR_REL
    inc = project_dir / INCLUDE_DIR_REL
    return sorted(core.glob("*.c")), sorted(core.glob("*.h")) + sorted(inc.glob("*.h"))


def law_names() -> list[str]:
    """The control laws the core can be built with (the protocol's LAW enum, lower case)."""
    from mamr_codegen import protocol as definition

    (law_enum,) = [e for e in definition.ENUMS if e.name == "LAW"]
    return [name.lower() for name, _v, _d in law_enum.values]


def law_flags(law: str = "fuzzy", project_dir: Path | None = None) -> list[str]:
    """The build flag that compiles the control law ``law`` (a name of the protocol's LAW enum,
    any case) into the core: the one choice shared by the host library and the AVR image.
    With ``project_dir``, the law's file ``mamr_law_<law>.c`` must be in its core."""
    names = law_names()
    if law.lower() not in names:
        raise UserError(f"unknown control law {law!r}; valid: {', '.join(names)}")
    if project_dir is not None:
        src = Path(project_dir) / CORE_DIR_REL / f"mamr_law_{law.lower()}.c"
        if not src.is_file():
            raise UserError(f"control law {law!r} is in the LAW enum but {src} does not exist")
    return [f"-DMAMR_LAW=MAMR_LAW_{law.upper()}"]


def law_env(law: str = "fuzzy", project_dir: Path = ROOT) -> tuple[str, str | None]:
    """(platformio environment, law to add to its flags) of the UNO image that runs ``law``:
    ``uno`` for the fuzzy law, ``[env:uno_<law>]`` when platformio.ini has one (what users
    flash), else ``uno`` built with the law's flag (:func:`build_firmware` ``law=``), so a new
    law runs in PIL with no environment of its own."""
    from .firmware_build_ini import envs

    law = law.lower()
    if law == "fuzzy":
        return "uno", None
    if f"uno_{law}" in envs(project_dir / "platformio.ini"):
        return f"uno_{law}", None
    return "uno", law


def _host_compiler(cc: str | None) -> str:
    compiler = cc or os.environ.get("CC", "gcc")
    if not shutil.which(compiler):
        raise UserError(f"host C compiler {compiler!r} not found (set CC or install gcc)")
    return compiler


def _cached_shared_library(out_dir: Path, stem: str, key: list[str], inputs: list[Path],
                           command: list[str], what: str) -> Path:
    """``out_dir/STEM-HASH.so`` built by ``command + ["-o", OUT]`` unless already there. The hash
    covers ``key`` (compiler, flags) and every input file's name and bytes, so a cached library
    is reused exactly when nothing changed and several versions can coexist (xdist, bisects);
    the rename is atomic, so concurrent builders never see half a library."""
    digest = hashlib.sha256(" ".join(key).encode())
    for path in inputs:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    lib = out_dir / f"{stem}-{digest.hexdigest()[:16]}.so"
    if lib.exists():
        return lib
    with tempfile.NamedTemporaryFile(dir=out_dir, suffix=".so", delete=False) as tmp:
        tmp_path = Path(tmp.name)
    try:
        _run(command + ["-o", str(tmp_path)], what)
        os.replace(tmp_path, lib)
    finally:
        tmp_path.unlink(missing_ok=True)
    return lib


def build_core_library(out_dir: Path, project_dir: Path = ROOT, cc: str | None = None,
                       law: str = "fuzzy", defines: tuple[str, ...] = ()) -> Path:
    """Compile the firmware core for the host into ``out_dir``; returns the shared library.

    ``law``: the control law compiled in (:func:`law_flags`); ``defines``: further ``-D``
    flags, the core's build options (e.g. ``"-DMAMR_CORE_WORK_AHEAD=0"``, as platformio.ini's
    uno_1m). Cached by content (:func:`_cached_shared_library`), so several versions, laws and
    options can coexist.
    """
    compiler = _host_compiler(cc)
    bad = [d for d in defines if not d.startswith("-D")]
    if bad:
        raise UserError(f"core build option {bad[0]!r}: expected -DNAME or -DNAME=VALUE")
    flags = HOST_CFLAGS + law_flags(law, project_dir) + list(defines)
    sources, headers = core_sources(project_dir)
    if not sources:
        raise UserError(f"no C sources in {project_dir / CORE_DIR_REL}")
    command = ([compiler] + flags + [f"-I{project_dir / INCLUDE_DIR_REL}",
               f"-I{project_dir / CORE_DIR_REL}"] + [str(x) for x in sources])
    return _cached_shared_library(out_dir, "libmamr_core", [compiler] + flags, sources + headers,
                                  command, "compiling the firmware core for the host")


# The batch engine's host-only C (mamr_host.batch): a driver that steps N cores (of a core
# library from build_core_library, called through its public API), mocap models and robots
# together. No FMA contraction: the driver's doubles must round
# exactly as the Python dynamics model's do (tests/host/test_batch_dynamics.py).
BATCH_DIR_REL = Path("host/mamr_host/batch")
BATCH_CFLAGS = HOST_CFLAGS + ["-ffp-contract=off"]


def numpy_random_c() -> tuple[Path, Path]:
    """(include dir, static library) of numpy's C random API (``numpy/random/bitgen.h``,
    ``libnpyrandom.a``): the batch engine draws each experiment's mocap noise from its own
    Generator with the very functions Generator.random() and .normal() use."""
    import numpy

    lib = Path(numpy.__file__).parent / "random" / "lib" / "libnpyrandom.a"
    inc = Path(numpy.get_include())
    if not (lib.is_file() and (inc / "numpy" / "random" / "bitgen.h").is_file()):
        raise UserError(f"numpy {numpy.__version__} has no C random API here ({lib}); the "
                        "batch engine needs it (any numpy wheel >= 1.19 ships it)")
    return inc, lib


def build_batch_library(out_dir: Path, project_dir: Path = ROOT, cc: str | None = None) -> Path:
    """Compile the batch driver into ``out_dir`` (cached by content hash, as
    :func:`build_core_library`; the core's headers give it the types and the POSE layout);
    returns the shared library."""
    import numpy

    compiler = _host_compiler(cc)
    np_inc, np_random = numpy_random_c()
    _core, headers = core_sources(project_dir)  # the core itself stays in its own library
    batch_dir = project_dir / BATCH_DIR_REL
    sources = sorted(batch_dir.glob("*.c"))
    headers = headers + sorted(batch_dir.glob("*.h"))
    command = ([compiler] + BATCH_CFLAGS + [f"-I{project_dir / INCLUDE_DIR_REL}",
               f"-I{project_dir / CORE_DIR_REL}", f"-I{batch_dir}", f"-I{np_inc}"]
               + [str(x) for x in sources] + [str(np_random), "-lm"])
    return _cached_shared_library(out_dir, "libmamr_batch",
                                  [compiler, numpy.__version__, str(np_random)] + BATCH_CFLAGS,
                                  sources + headers, command,
                                  "compiling the batch engine for the host")


def build_fuzzer(out_dir: Path, project_dir: Path = ROOT, cc: str | None = None) -> Path:
    """Build ``firmware/fuzz/fuzz_core.c`` with the core under ASan + UBSan (any UB aborts).

    Run the result with an iteration count: ``fuzz_core 20000``. With clang and libFuzzer,
    compile the same file with ``-fsanitize=fuzzer,address,undefined -DMAMR_LIBFUZZER``.
    """
    compiler = cc or os.environ.get("CC", "gcc")
    sources, _headers = core_sources(project_dir)
    driver = project_dir / "firmware" / "fuzz" / "fuzz_core.c"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / "fuzz_core"
    _run([compiler, *FUZZ_CFLAGS, "-fsanitize=address,undefined",
          f"-I{project_dir / INCLUDE_DIR_REL}", f"-I{project_dir / CORE_DIR_REL}",
          "-o", str(exe), str(driver)] + [str(s) for s in sources], "building the core fuzzer")
    return exe
