"""Coverage-guided fuzzing of the firmware core with libFuzzer, ASan and UBSan.

``firmware/fuzz/fuzz_core.c`` is the target: it feeds the fuzzer's bytes to the core as serial
chunks with time advances between them and checks the safety rules as a shadow model (see its
header comment for the input layout). This module builds it with clang, writes the seed corpus
(``firmware/fuzz/corpus``, made here from valid frames so it never goes stale), runs it for a
bounded time and parses what libFuzzer and the harness report.

Command line (the long run of ``docs/safety.md``)::

    python -m mamr_host.fuzzing run --time 3600        # one hour, prints a JSON summary
    python -m mamr_host.fuzzing corpus                  # rewrite firmware/fuzz/corpus
    python -m mamr_host.fuzzing replay CRASH_FILE       # re-run one input, see the violation
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from . import protocol
from .errors import UserError
from .wire import FrameSender, pose_fields
from .firmware_build import CORE_DIR_REL, FUZZ_CFLAGS as _SANITISED, INCLUDE_DIR_REL, ROOT, \
    core_sources

log = logging.getLogger(__name__)

FUZZ_DIR_REL = Path("firmware/fuzz")
HARNESS_REL = FUZZ_DIR_REL / "fuzz_core.c"
CORPUS_REL = FUZZ_DIR_REL / "corpus"
CLANGS = ("clang", "clang-14", "clang-15", "clang-16")
FUZZ_CFLAGS = [*_SANITISED, "-DMAMR_LIBFUZZER", "-fsanitize=fuzzer,address,undefined"]
MAX_LEN = 2048  # bytes per input: an EEPROM image plus a few dozen frames

# Harness input layout (must match the header comment of fuzz_core.c).
FLAG_EEPROM, FLAG_ONE_FRAME, FLAG_WRAP, FLAG_FIX_EEPROM = 0x01, 0x02, 0x04, 0x08
CTL_PAYLOAD = 0x40
CHUNK_MAX = 0x3F


def find_clang() -> str | None:
    """A clang on PATH, or None."""
    for name in CLANGS:
        path = shutil.which(name)
        if path:
            return path
    return None


def build_libfuzzer(out_dir: Path, project_dir: Path = ROOT, cc: str | None = None) -> Path:
    """Build the libFuzzer binary (cached by the hash of its sources and flags); returns it.

    Raises UserError naming the compiler and its complaint when clang or its libFuzzer/
    sanitizer runtimes (Debian: ``clang libclang-rt-14-dev``) are missing.
    """
    compiler = cc or find_clang()
    if compiler is None:
        raise UserError("no clang on PATH: install clang and libclang-rt-14-dev to fuzz")
    sources, headers = core_sources(project_dir)
    harness = project_dir / HARNESS_REL
    digest = hashlib.sha256(" ".join([compiler] + FUZZ_CFLAGS).encode())
    for path in sorted([harness, *sources, *headers]):
        digest.update(path.name.encode() + path.read_bytes())
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / f"fuzz_core_libfuzzer_{digest.hexdigest()[:12]}"
    if exe.exists():
        return exe
    tmp = exe.with_suffix(".tmp")
    cmd = [compiler, *FUZZ_CFLAGS, f"-I{project_dir / INCLUDE_DIR_REL}",
           f"-I{project_dir / CORE_DIR_REL}", "-o", str(tmp), str(harness),
           *(str(s) for s in sources)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise UserError(f"building the libFuzzer target with {compiler} failed: "
                        f"{(proc.stderr or proc.stdout).strip().splitlines()[-1:]}")
    tmp.replace(exe)
    return exe


# --- results --------------------------------------------------------------------------------

@dataclass
class FuzzResult:
    """What one bounded run found and did."""

    returncode: int
    seconds: int  # the -max_total_time asked for
    executions: int  # inputs run (libFuzzer's number_of_executed_units)
    exec_per_sec: int
    coverage: int  # edges covered at the end ("cov:")
    features: int  # libFuzzer features ("ft:")
    new_units: int  # inputs added to the corpus
    corpus_size: int  # files in the working corpus at the end
    totals: dict = field(default_factory=dict)  # the harness's own counters
    findings: list[str] = field(default_factory=list)  # crash/leak/timeout/oom artifacts
    violations: list[str] = field(default_factory=list)  # harness or sanitizer reports
    log_tail: str = ""

    @property
    def clean(self) -> bool:
        return self.returncode == 0 and not self.findings and not self.violations

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d.pop("log_tail")
        d["clean"] = self.clean
        return d


_STAT = re.compile(r"^stat::(\w+):\s+(\d+)", re.MULTILINE)
_DONE = re.compile(r"#\d+\s+(?:DONE|INITED|NEW|REDUCE|pulse)\s+cov: (\d+) ft: (\d+)")
_TOTALS = re.compile(r"fuzz_core totals: inputs (\d+), frames (\d+) valid (\d+) corrupt, "
                     r"(\d+) control steps, (\d+) timeouts, (\d+) frames model-checked")
_TOTAL_KEYS = ("inputs", "frames_valid", "frames_corrupt", "control_steps", "timeouts",
               "frames_model_checked")


def parse_output(text: str) -> dict:
    """libFuzzer's final stats, last coverage line and the harness totals from its stderr."""
    stats = {k: int(v) for k, v in _STAT.findall(text)}
    cov = _DONE.findall(text)
    totals = _TOTALS.findall(text)
    return {
        "stats": stats,
        "coverage": int(cov[-1][0]) if cov else 0,
        "features": int(cov[-1][1]) if cov else 0,
        "totals": dict(zip(_TOTAL_KEYS, map(int, totals[-1]))) if totals else {},
        "violations": re.findall(r"^(?:fuzz_core: violation: .*|==\d+==ERROR: .*|"
                                 r".*runtime error: .*)$", text, re.MULTILINE),
    }


def run_fuzzer(exe: Path, seconds: int, work_dir: Path, seeds: Path | None = None,
               extra_args: list[str] | None = None) -> FuzzResult:
    """Run ``exe`` for ``seconds`` on a scratch copy of the seed corpus (which stays as it is)."""
    seeds = ROOT / CORPUS_REL if seeds is None else Path(seeds)
    work_dir = Path(work_dir)
    corpus = work_dir / "corpus"
    artifacts = work_dir / "artifacts"
    corpus.mkdir(parents=True, exist_ok=True)
    artifacts.mkdir(parents=True, exist_ok=True)
    cmd = [str(exe), f"-max_total_time={int(seconds)}", "-print_final_stats=1",
           f"-max_len={MAX_LEN}", "-timeout=10", "-rss_limit_mb=1024",
           f"-artifact_prefix={artifacts}/", str(corpus), str(seeds), *(extra_args or [])]
    log.info("fuzzing: %s", " ".join(cmd))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 120, check=False)
    text = proc.stderr + proc.stdout
    parsed = parse_output(text)
    stats = parsed["stats"]
    return FuzzResult(
        returncode=proc.returncode, seconds=int(seconds),
        executions=stats.get("number_of_executed_units", 0),
        exec_per_sec=stats.get("average_exec_per_sec", 0),
        coverage=parsed["coverage"], features=parsed["features"],
        new_units=stats.get("new_units_added", 0),
        corpus_size=sum(1 for _ in corpus.iterdir()), totals=parsed["totals"],
        findings=sorted(p.name for p in artifacts.iterdir()),
        violations=parsed["violations"], log_tail=text[-4000:])


def replay(exe: Path, files: list[Path]) -> subprocess.CompletedProcess:
    """Run the target once on each file (libFuzzer's replay mode); a violation exits non-zero."""
    return subprocess.run([str(exe), *map(str, files)], capture_output=True, text=True, check=False,
                          timeout=120)


# --- seed corpus ----------------------------------------------------------------------------

def _chunk(data: bytes, dt: int = 0, payload: bool = False) -> bytes:
    """Harness chunks carrying ``data`` after a clock advance of ``dt`` (raw harness code)."""
    out = bytearray()
    parts = [data[i:i + CHUNK_MAX] for i in range(0, len(data), CHUNK_MAX)] or [b""]
    for k, part in enumerate(parts):
        if payload and len(part) != len(data):
            raise ValueError("a payload chunk must fit in one chunk")
        out += bytes([len(part) | (CTL_PAYLOAD if payload else 0), dt if k == 0 else 0]) + part
    return bytes(out)


def _ms(ms: int) -> int:
    """Harness dt code for a clock advance of about ``ms`` milliseconds."""
    return ms if ms < 128 else 128 + min(127, round(ms / 25))


class _Seed:
    """Builds one seed input: frames with their seqs and times, as chunks."""

    def __init__(self, flags: int = FLAG_ONE_FRAME, eeprom: bytes = b"") -> None:
        self.data = bytearray([flags]) + eeprom
        self.sender = FrameSender()
        self.t_us = 1_000_000

    def frame(self, name: str, dt_ms: int = 0, **fields) -> _Seed:
        self.data += _chunk(self.sender.frame(name, **fields), _ms(dt_ms))
        return self

    def payload(self, raw: bytes, dt_ms: int = 0) -> _Seed:
        """A payload the harness encodes with a valid CRC (id, seq, body)."""
        self.data += _chunk(raw, _ms(dt_ms), payload=True)
        return self

    def raw(self, raw: bytes, dt_ms: int = 0) -> _Seed:
        self.data += _chunk(raw, _ms(dt_ms))
        return self

    def poses(self, n: int, x: float, y: float, yaw_deg: float = 0.0, dt_ms: int = 10,
              step_us: int = 10_000) -> _Seed:
        for _ in range(n):
            self.t_us = (self.t_us + step_us) & 0xFFFFFFFF
            self.frame("POSE", dt_ms, **pose(self.t_us, x, y, yaw_deg))
        return self

    def bytes(self) -> bytes:
        return bytes(self.data)


def pose(t_us: int, x: float, y: float, yaw_deg: float = 0.0, valid: int = 1) -> dict:
    """POSE fields for a pose in m, m, deg (:func:`mamr_host.wire.pose_fields`)."""
    return pose_fields(t_us, x, y, yaw_deg, bool(valid), deg=True)


def _raw_pose(t_us: int, x_um: int = 0, y_um: int = 0, valid: int = 1) -> dict:
    """POSE fields the host encoder would never send (beyond the limit, a bad valid flag):
    what the firmware must refuse on its own."""
    return {"t_us": t_us, "x_um": x_um, "y_um": y_um, "yaw_bam": 0, "valid": valid}


def _param_id(name: str) -> int:
    return protocol.param_by_name(name).id


def _flip(frame: bytes, bit: int) -> bytes:
    """``frame`` with one bit flipped (the delimiter kept, so only this frame is hurt)."""
    b = bytearray(frame)
    i = (bit // 8) % (len(b) - 1)
    b[i] ^= 1 << (bit % 8)
    return bytes(b)


def seed_corpus() -> dict[str, bytes]:
    """The committed seed corpus: each rule of the protocol exercised once, from valid frames."""
    seeds: dict[str, bytes] = {}
    one, chunked = FLAG_ONE_FRAME, 0
    # EEPROM images carry the FIX flag (the harness writes magic, layout and CRC), so the seeds
    # do not go stale when a default changes the layout digest; values: each range's midpoint.
    values = [(p.min + p.max) // 2 for p in protocol.definition.PARAMS]
    good_image = struct.pack("<HH", 0, 0) + struct.pack(f"<{len(values)}i", *values) + bytes(2)
    fixed = FLAG_ONE_FRAME | FLAG_EEPROM | FLAG_FIX_EEPROM

    for flags, tag in ((one, ""), (chunked, "_chunked")):
        seeds[f"start_then_poses{tag}"] = (
            _Seed(flags).frame("START").poses(30, 0.0, 0.3, 10.0).bytes())
        # Converged at once: ALIGN -> APPROACH_X after a short dwell, then PARKED at the goal.
        dwell = {"param_id": _param_id("dwell_ms"), "value": 30}
        seeds[f"align_approach_park{tag}"] = (
            _Seed(flags).frame("SET_PARAM", **dwell).frame("START").poses(6, 0.0, 0.0)
            .poses(4, 1.5, 0.0).poses(4, 2.3, 0.0).bytes())
        seeds[f"free_x_parks{tag}"] = (
            _Seed(flags).frame("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=1)
            .frame("SET_PARAM", **dwell).frame("START").poses(8, 0.5, 0.0).bytes())
    seeds["timeout_then_safe"] = (
        _Seed().frame("START").poses(5, 0.0, 0.2).poses(3, 0.0, 0.2, dt_ms=300).bytes())
    seeds["timeout_before_first_pose"] = _Seed().frame("START").poses(1, 0.0, 0.1, dt_ms=600).bytes()
    seeds["stop_while_driving"] = (
        _Seed().frame("START").poses(5, 0.0, 0.2).frame("STOP").poses(5, 0.0, 0.2).bytes())
    seeds["stop_before_start"] = _Seed().frame("STOP").poses(3, 0.0, 0.2).bytes()
    seeds["poses_without_start"] = _Seed().poses(20, 0.1, 0.4, 30.0).bytes()
    seeds["restart_after_safe"] = (
        _Seed().frame("START").poses(3, 0.0, 0.2).raw(b"", dt_ms=400).frame("START")
        .poses(5, 0.0, 0.2).bytes())
    s = _Seed().frame("START").poses(3, 0.0, 0.2)
    s.t_us -= 20_000  # a reordered pose, then a duplicate
    seeds["reordered_and_duplicate_poses"] = (
        s.poses(1, 0.0, 0.2).poses(1, 0.0, 0.2, step_us=0).poses(3, 0.0, 0.2).bytes())
    seeds["invalid_and_out_of_range_poses"] = (
        _Seed().frame("START")
        .frame("POSE", 10, **pose(2_000_000, 0, 0, valid=0))
        .frame("POSE", 10, **_raw_pose(2_010_000, x_um=100_500_000))
        .frame("POSE", 10, **_raw_pose(2_020_000, y_um=-100_500_000))
        .frame("POSE", 10, **_raw_pose(2_030_000, valid=2)).poses(3, 0, 0.1).bytes())
    seeds["clock_wrap"] = (
        _Seed(FLAG_ONE_FRAME | FLAG_WRAP).frame("START").poses(40, 0.0, 0.1, dt_ms=10).bytes())
    s = _Seed()
    s.t_us = 0xFFFFFFFF - 50_000  # pose timestamps wrap too
    seeds["pose_time_wrap"] = s.frame("START").poses(10, 0.0, 0.1).bytes()
    s = _Seed()
    for p in protocol.definition.PARAMS:
        s.frame("SET_PARAM", param_id=p.id, value=p.max)
        s.frame("SET_PARAM", param_id=p.id, value=p.min)
    seeds["set_every_param_to_its_bounds"] = s.bytes()
    s = _Seed()
    for p in protocol.definition.PARAMS:
        s.frame("SET_PARAM", param_id=p.id, value=p.max + 1)
    seeds["set_params_out_of_range"] = s.frame("SET_PARAM", param_id=200, value=0).bytes()
    s = _Seed()
    for pid in range(len(protocol.definition.PARAMS) + 2):
        s.frame("GET_PARAM", param_id=pid)
    seeds["get_every_param"] = s.frame("INFO_REQ").bytes()
    seeds["save_and_load_defaults"] = (
        _Seed().frame("SET_PARAM", param_id=_param_id("timeout_ms"), value=100)
        .frame("SAVE_PARAMS").frame("LOAD_DEFAULTS").frame("SAVE_PARAMS").bytes())
    seeds["config_while_driving_is_busy"] = (
        _Seed().frame("START").poses(2, 0.0, 0.2)
        .frame("SET_PARAM", param_id=0, value=100).frame("SAVE_PARAMS").frame("LOAD_DEFAULTS")
        .frame("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=0).frame("STOP")
        .frame("SET_PARAM", param_id=0, value=100).bytes())
    seeds["short_timeout_param"] = (
        _Seed().frame("SET_PARAM", param_id=_param_id("timeout_ms"), value=20).frame("START")
        .poses(5, 0.0, 0.2, dt_ms=15).poses(2, 0.0, 0.2, dt_ms=30).bytes())
    seeds["negative_align_drive"] = (
        _Seed().frame("SET_PARAM", param_id=_param_id("align_drive_mN"), value=-4000)
        .frame("START").poses(20, 0.0, 0.3, -20.0).bytes())
    # HALTED: a robot driven without moving (the no-progress watchdog), one that misses the
    # goal's line after its re-alignments (GAVE_UP), one pushed out of PARKED (LEFT_PARK).
    seeds["stall_halts"] = (
        _Seed().frame("SET_PARAM", param_id=_param_id("stall_ms"), value=100)
        .frame("START").poses(15, 0.0, 0.3).frame("START").poses(2, 0.0, 0.3).bytes())
    # The braked pivot's trim: stuck with a brake on for over half of stall_ms, the drive grows
    # past align_drive_mN (the speed loop off here: up to 5 N more) before the watchdog halts.
    seeds["braked_pivot_pushes"] = (
        _Seed().frame("SET_PARAM", param_id=_param_id("speed_gain_mN_per_mm"), value=0)
        .frame("SET_PARAM", param_id=_param_id("stall_ms"), value=800)
        .frame("START").poses(42, 0.0, 0.3, dt_ms=20, step_us=20_000).bytes())
    seeds["stuck_on_the_line_no_push"] = (  # both brakes off: no trim, ALIGN's force exactly
        _Seed().frame("SET_PARAM", param_id=_param_id("speed_gain_mN_per_mm"), value=0)
        .frame("SET_PARAM", param_id=_param_id("stall_ms"), value=800)
        .frame("START").poses(42, 0.0, 0.0, dt_ms=20, step_us=20_000).bytes())
    seeds["gave_up_halts"] = (
        _Seed().frame("SET_PARAM", **dwell).frame("SET_PARAM", param_id=_param_id("realign_max"),
                                                  value=0)
        .frame("START").poses(4, 2.3, 0.0).poses(2, 2.3, 0.2).bytes())
    seeds["pushed_out_of_park"] = (
        _Seed().frame("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=1).frame("SET_PARAM", **dwell)
        .frame("START").poses(8, 0.5, 0.0).poses(3, 0.5, 0.2).bytes())
    # EXCITE: refused disarmed, beyond its limits and while the closed loop drives; armed, a
    # schedule of two commands (the second replaces the first at a step), one that runs out
    # (STOPPED), a pose timeout in EXCITE (SAFE), STOP in EXCITE, and the stall watchdog.
    arm = {"param_id": _param_id("excite_max_mN"), "value": 5000}
    ex = {"brakes": 1, "drive_mN": 3000, "duration_ms": 200}
    seeds["excite_refused"] = (
        _Seed().frame("EXCITE", **ex).frame("SET_PARAM", **arm)
        .frame("EXCITE", brakes=4, drive_mN=0, duration_ms=10)
        .frame("EXCITE", brakes=0, drive_mN=5001, duration_ms=10)
        .frame("EXCITE", brakes=0, drive_mN=0, duration_ms=0)
        .frame("EXCITE", brakes=0, drive_mN=0, duration_ms=3001)
        .frame("START").poses(2, 0.0, 0.2).frame("EXCITE", **ex).bytes())
    seeds["excite_schedule_runs_out"] = (
        _Seed().frame("SET_PARAM", **arm).poses(2, 0.0, 0.0).frame("EXCITE", **ex)
        .poses(5, 0.0, 0.0).frame("EXCITE", brakes=2, drive_mN=-4000, duration_ms=50)
        .poses(10, 0.01, 0.0).frame("EXCITE", brakes=0, drive_mN=0, duration_ms=100)
        .poses(2, 0.02, 0.0).frame("STOP").poses(2, 0.02, 0.0).bytes())
    seeds["excite_timeout_then_safe"] = (
        _Seed().frame("SET_PARAM", **arm).frame("EXCITE", **ex).poses(3, 0.0, 0.0)
        .poses(2, 0.0, 0.0, dt_ms=300).frame("EXCITE", **ex).poses(2, 0.0, 0.0).bytes())
    seeds["excite_stall_halts"] = (
        _Seed().frame("SET_PARAM", **arm).frame("SET_PARAM", param_id=_param_id("stall_ms"),
                                                value=50)
        .frame("EXCITE", brakes=0, drive_mN=2000, duration_ms=2000).poses(10, 0.0, 0.0)
        .bytes())
    seeds["goal_rotated"] = (
        _Seed().frame("GOAL", x_um=3_000_000, y_um=-500_000, beta_bam=4000, free_x=0)
        .frame("START").poses(20, 0.0, 0.0, 22.0).bytes())
    # Payloads the harness encodes: unknown ids, robot ids, wrong lengths, odd bodies.
    seeds["nak_reasons"] = (
        _Seed().payload(b"\x42\x01\x00").payload(b"\x81\x02\x00" + bytes(38))
        .payload(b"\x03\x03\x00\x00").payload(b"\x01\x04\x00" + bytes(14))
        .payload(b"\x06\x05\x00\x63").bytes())
    seeds["payload_start_pose"] = (
        _Seed().payload(b"\x03\x00\x00")
        .payload(b"\x01\x01\x00" + struct.pack("<IiiHB", 10_000, 0, 300_000, 0, 1), 10)
        .payload(b"\x01\x02\x00" + struct.pack("<IiiHB", 20_000, 0, 290_000, 100, 1), 10)
        .bytes())
    # Corrupt bytes: bit flips, truncation, garbage, an over-long frame, double delimiters.
    start = protocol.encode_frame("START", 0)
    p1 = protocol.encode_frame("POSE", 1, **pose(1_010_000, 0.0, 0.2))
    seeds["bit_flips"] = (
        _Seed().raw(_flip(start, 3)).raw(start).raw(_flip(p1, 20)).raw(_flip(p1, 77))
        .raw(p1, 10).bytes())
    seeds["truncated_frames"] = (
        _Seed().raw(start[:-2] + b"\x00").raw(p1[:7]).raw(p1, 10).raw(b"\x00" + start).bytes())
    seeds["garbage_then_frames"] = (
        _Seed().raw(bytes(range(1, 60))).raw(b"\x00\x00\x00").raw(start).raw(p1, 10).bytes())
    seeds["over_long_frame"] = (
        _Seed().raw(b"\x40" + bytes([0x11] * 62)).raw(bytes([0x22] * 30) + b"\x00")
        .raw(start).bytes())
    # EEPROM images: good, blank, corrupt, out of range, short-circuited CRC (fix flag).
    seeds["eeprom_good_fixed_crc"] = _Seed(fixed, good_image).frame("INFO_REQ").bytes()
    seeds["eeprom_blank"] = (
        _Seed(FLAG_ONE_FRAME | FLAG_EEPROM, b"\xff" * len(good_image)).frame("INFO_REQ").bytes())
    seeds["eeprom_bad_magic"] = (
        _Seed(FLAG_ONE_FRAME | FLAG_EEPROM, bytes(len(good_image))).frame("INFO_REQ").bytes())
    unfixed_crc = bytearray(good_image)  # magic and layout of no firmware, and a zero CRC
    seeds["eeprom_wrong_layout"] = (
        _Seed(FLAG_ONE_FRAME | FLAG_EEPROM, b"\x4d\x52" + bytes(unfixed_crc[2:]))
        .frame("INFO_REQ").bytes())
    out_of_range = bytearray(good_image)
    at = 4 + 4 * _param_id("timeout_ms")
    out_of_range[at:at + 4] = bytes(4)
    seeds["eeprom_out_of_range_fixed_crc"] = _Seed(fixed, bytes(out_of_range)).frame(
        "INFO_REQ").bytes()
    seeds["eeprom_good_fixed_crc_then_run"] = (
        _Seed(fixed, good_image).frame("START").poses(10, 0.0, 0.2).bytes())
    return seeds


def write_corpus(directory: Path | None = None) -> list[Path]:
    """Write :func:`seed_corpus` into ``directory`` (default: the committed corpus)."""
    directory = ROOT / CORPUS_REL if directory is None else Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, data in seed_corpus().items():
        if len(data) > MAX_LEN:
            raise ValueError(f"seed {name} is {len(data)} bytes > {MAX_LEN}")
        path = directory / name
        path.write_bytes(data)
        written.append(path)
    return written


# --- command line ---------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mamr_host.fuzzing", description=__doc__.split(
        "\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="build and fuzz for a bounded time; JSON summary on stdout")
    r.add_argument("--time", type=int, default=60, help="seconds (default 60)")
    r.add_argument("--work", type=Path, help="keep corpus and artifacts here (default: temp)")
    sub.add_parser("corpus", help="rewrite firmware/fuzz/corpus from seed_corpus()")
    p = sub.add_parser("replay", help="run the target on the given input files")
    p.add_argument("files", nargs="+", type=Path)
    args = ap.parse_args(argv)
    try:
        if args.cmd == "corpus":
            print(f"wrote {len(write_corpus())} seeds to {CORPUS_REL}")
            return 0
        exe = build_libfuzzer(ROOT / "build" / "host" / "fuzz")
        if args.cmd == "replay":
            proc = replay(exe, args.files)
            sys.stderr.write(proc.stderr[-4000:])
            return proc.returncode
        if args.time <= 0:
            raise UserError(f"--time must be a positive number of seconds, got {args.time}")
        with tempfile.TemporaryDirectory() as tmp:
            result = run_fuzzer(exe, args.time, args.work or Path(tmp))
        print(json.dumps(result.as_dict(), indent=2))
        return 0 if result.clean else 1
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
