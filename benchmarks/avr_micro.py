"""Cycles of one controller evaluation on the ATmega328P: mamr's table against float inference.

    python3 benchmarks/avr_micro.py [--points 200] [--json out.json]

Builds firmware/baseline/bench_main.c with avr-gcc (the firmware's -Os/LTO flags) against the
firmware's own lookup (firmware/lib/mamr_core/mamr_lut.c + firmware/include/mamr_lut_table.h)
and the float baseline (firmware/baseline/mamr_fis_float.c, its data emitted from the same spec
by benchmarks/fis_header.py), runs it in simavr (mamr_host.pil) and profiles every call:

* ``mamr_lut_eval``: trilinear lookup in the fixed-point table;
* ``mamr_fis_eval``: Mamdani inference + 101-point centroid in float, output sets evaluated at
  every sample each call (what MATLAB's evalfis does);
* ``mamr_fis_eval_tabled``: the same with the output sets' samples precomputed in flash;
* ``mamr_fis_eval_per_term``: precomputed samples and the rules combined per output term before
  the centroid (exact for this spec's prod/sum operators): the fastest sampled float form.

Inputs: seeded uniform random points over the spec's universes plus the corners (saturation).
Every answer comes back over the UART and is checked: the table bit-identical to its Python twin,
the float baseline against the float64 reference. Flash/RAM of each implementation alone are
measured from builds with the others left out (difference to an image with none of them).
Cycle counts are deterministic (simulated CPU), so they are exact; nothing here is timed.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

import fis_header
from figures_out import add_json_option, emit
from mamr_codegen.inference import FloatInference
from mamr_codegen.spec import load_spec
from mamr_codegen.units import RAW_PER_UNIT, to_raw
from mamr_host import avr_toolchain
from mamr_host.pil import PilBoard

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "firmware" / "baseline"
CORE = ROOT / "firmware" / "lib" / "mamr_core"
INCLUDE = ROOT / "firmware" / "include"
DEFAULT_OUT = ROOT / "build" / "bench" / "avr"
# The firmware's compile flags (mamr_host.avr_toolchain: platformio.ini's board, -Os, sections,
# LTO), warnings as errors.
CFLAGS = [*avr_toolchain.mcu_flags(), *avr_toolchain.OPTIMISE, "-g", *avr_toolchain.C_STD,
          "-flto", *avr_toolchain.SECTIONS, *avr_toolchain.WARNINGS]
LDFLAGS = ["-Wl,--gc-sections", "-lm"]
FUNCTIONS = {"lut": "mamr_lut_eval", "fis": "mamr_fis_eval", "fis_tabled": "mamr_fis_eval_tabled",
             "fis_per_term": "mamr_fis_eval_per_term"}
FLOATS = ("fis", "fis_tabled", "fis_per_term")
RECORD = struct.Struct("<hfff")
SEED = 8


def input_points(spec, n: int) -> np.ndarray:
    """(n, 3) raw int16 inputs: the 8 corners of the universe box, then seeded uniform points."""
    rng = np.random.default_rng(SEED)
    corners = np.array(list(itertools.product(*[(v.lo, v.hi) for v in spec.inputs])))
    random = np.stack([rng.uniform(v.lo, v.hi, max(0, n - 8)) for v in spec.inputs], axis=1)
    phys = np.concatenate([corners, random])[:n]
    return np.stack([to_raw(v.name, phys[:, i]) for i, v in enumerate(spec.inputs)], axis=1)


def raw_to_physical(raw: np.ndarray) -> np.ndarray:
    """What bench_main.c does before each float call (in float64 here; the AVR uses float32)."""
    return raw / np.array([RAW_PER_UNIT[name] for name in ("e_theta", "e_y", "de_theta")])


def inputs_header(raw: np.ndarray) -> str:
    rows = ",\n".join(f"    {{{a}, {b}, {c}}}" for a, b, c in raw.tolist())
    return (f"/* DO NOT EDIT: emitted by benchmarks/avr_micro.py (seed {SEED}). */\n"
            "#ifndef MAMR_BENCH_INPUTS_H\n#define MAMR_BENCH_INPUTS_H\n"
            "#include <avr/pgmspace.h>\n#include <stdint.h>\n"
            f"#define BENCH_N {len(raw)}\n"
            f"#define BENCH_DEG_PER_BAM {fis_header.c_float(1 / RAW_PER_UNIT['e_theta'])}\n"
            f"#define BENCH_M_PER_MM {fis_header.c_float(1 / RAW_PER_UNIT['e_y'])}\n"
            "/* e_theta (binary angle), e_y (mm), de_theta (binary angle/s) */\n"
            f"static const int16_t bench_raw[BENCH_N][3] PROGMEM = {{\n{rows}\n}};\n#endif\n")


def avr_size(elf: Path) -> dict[str, int]:
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    s = {p[0]: int(p[1]) for p in (line.split() for line in out.splitlines())
         if len(p) >= 2 and p[0].startswith(".") and p[1].isdigit()}
    return {"flash": s.get(".text", 0) + s.get(".data", 0),
            "ram": s.get(".data", 0) + s.get(".bss", 0)}


def build(out_dir: Path, raw: np.ndarray, spec_path: Path, only: str | None = None,
          none: bool = False) -> Path:
    """Emit both headers into ``out_dir`` and link the benchmark ELF (all three implementations,
    one of them with ``only``, or none of them with ``none``: the harness alone)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "mamr_fis_spec.h").write_text(fis_header.emit(load_spec(spec_path)))
    (out_dir / "mamr_bench_inputs.h").write_text(inputs_header(raw))
    keep = set() if none else ({only} if only else set(FUNCTIONS))
    defs = [f"-DBENCH_{k.upper()}={int(k in keep)}" for k in FUNCTIONS]
    sources = [BASELINE / "bench_main.c"]
    if "lut" in keep:
        sources.append(CORE / "mamr_lut.c")
    if keep & set(FLOATS):
        sources.append(BASELINE / "mamr_fis_float.c")
    cmd = ["avr-gcc", *CFLAGS, *defs, f"-I{out_dir}", f"-I{BASELINE}", f"-I{CORE}",
           f"-I{INCLUDE}", *map(str, sources), *LDFLAGS]
    name = "none" if none else (only or "all")
    elf = out_dir / f"bench_{name}-{hashlib.sha256(' '.join(cmd).encode()).hexdigest()[:8]}.elf"
    subprocess.run([*cmd, "-o", str(elf)], check=True, capture_output=True, text=True)
    return elf


def run_elf(elf: Path, n: int, max_cycles: int = 4_000_000_000) -> tuple[dict, list]:
    """Run the benchmark ELF to its halt; cycles of every profiled call and the UART records."""
    with PilBoard(elf, pca9685_addr=None) as board:
        for fn in FUNCTIONS.values():
            board.profile(fn)
        while not board.halted and board.cycle < max_cycles:
            board.run_cycles(50_000_000)
        if board.state != "done":
            raise RuntimeError(f"benchmark ELF did not halt cleanly: {board.state}")
        data = board.read()
        calls = board.calls()
    per_fn = {k: [c.cycles for c in calls if c.name == fn] for k, fn in FUNCTIONS.items()}
    records = [RECORD.unpack_from(data, i * RECORD.size) for i in range(n)]
    return per_fn, records


def stats(values: list[int]) -> dict:
    a = np.asarray(values)
    return {"n": int(a.size), "mean": round(float(a.mean()), 1), "min": int(a.min()),
            "max": int(a.max())}


def measure(points: int = 200, out_dir: Path = DEFAULT_OUT,
            spec_path: Path = fis_header.DEFAULT_SPEC, sizes: bool = True,
            twin: bool = True) -> dict:
    """Everything this benchmark reports, as a JSON-ready dict (``twin=False`` skips compiling
    the table in Python to check the AVR's answers, which takes seconds)."""
    if not shutil.which("avr-gcc"):
        raise RuntimeError("avr-gcc not found (Debian packages gcc-avr, avr-libc)")
    spec = load_spec(spec_path)
    raw = input_points(spec, points)
    elf = build(out_dir, raw, spec_path)
    cycles, records = run_elf(elf, len(raw))
    got_lut = np.array([r[0] for r in records])
    got_fis = np.array([r[1:] for r in records])
    truth = FloatInference(spec)(*raw_to_physical(raw).T)
    result = {
        "spec": spec.name, "spec_hash": f"0x{spec.hash:08X}", "points": len(raw),
        "rules": len(spec.rules), "samples": spec.defuzz.samples,
        "lut_points": list(spec.lut.points), "lut_entry_bits": spec.lut.entry_bits,
        "cycles": {k: stats(v) for k, v in cycles.items()},
        "float_vs_reference_max_abs": {
            k: float(np.max(np.abs(got_fis[:, i] - truth))) for i, k in enumerate(FLOATS)},
    }
    table = _python_table(spec) if twin else None
    if table is not None:
        twin = table.eval_raw(*raw.T)
        result["lut_bit_identical_to_python_twin"] = bool(np.array_equal(twin, got_lut))
        result["lut_vs_reference_max_abs"] = float(
            np.max(np.abs(got_lut / table.out_scale - truth)))
    lut_mean = result["cycles"]["lut"]["mean"]
    result["ratio_vs_lut"] = {k: round(result["cycles"][k]["mean"] / lut_mean, 1)
                              for k in FLOATS}
    if sizes:
        base = avr_size(build(out_dir, raw, spec_path, none=True))
        result["harness_alone"] = base
        result["size"] = {}
        for k in FUNCTIONS:
            s = avr_size(build(out_dir, raw, spec_path, only=k))
            result["size"][k] = {"flash": s["flash"] - base["flash"], "ram": s["ram"] - base["ram"]}
    return result


def _python_table(spec):
    """The compiled table the firmware header holds, via the codegen (None if it is stale)."""
    from mamr_codegen.lut import compile_lut
    header = (INCLUDE / "mamr_lut_table.h").read_text()
    if f"0x{spec.hash:08X}" not in header:
        return None
    return compile_lut(spec)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=200)
    add_json_option(ap)
    args = ap.parse_args()
    return emit(measure(args.points), args.json)


if __name__ == "__main__":
    sys.exit(main())
