"""Shared fixtures for the codegen tests: the shipped specs and the C lookup built for the host."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from mamr_codegen.cemit import emit_header
from mamr_codegen.lut import Lut
from mamr_codegen.spec import DEFAULT_SPEC, SPEC_DIR, load_spec

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "firmware" / "lib" / "mamr_core"
INCLUDE = REPO / "firmware" / "include"
DRIVER = Path(__file__).with_name("lut_driver.c")
# The firmware's warning level: the lookup must compile clean under it for AVR and host alike.
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion", "-Wshadow"]


@pytest.fixture(scope="session")
def paper_spec():
    return load_spec(DEFAULT_SPEC)


@pytest.fixture(scope="session")
def printed_spec():
    return load_spec(SPEC_DIR / "paper_as_printed.toml")


def build_host_lookup(include_dir: Path, out_dir: Path) -> Path:
    """Compile mamr_lut.c + the stdin/stdout driver against the header in ``include_dir``."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    exe = out_dir / "lut_driver"
    cmd = ["gcc", *C_FLAGS, "-O2", f"-I{include_dir}", f"-I{CORE}", str(CORE / "mamr_lut.c"), str(DRIVER), "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def build_for_lut(lut: Lut, out_dir: Path) -> Path:
    """Write ``lut``'s header into ``out_dir`` and build the host lookup against it."""
    (out_dir / "mamr_lut_table.h").write_text(emit_header(lut, "test", "test"), encoding="utf-8")
    return build_host_lookup(out_dir, out_dir)


def run_c_lookup(exe: Path, raw: np.ndarray) -> np.ndarray:
    """mamr_lut_eval() on rows of raw (e_theta_bam, e_y_mm, de_theta_bam_s)."""
    data = np.ascontiguousarray(raw, dtype="<i2").tobytes()
    out = subprocess.run([str(exe)], input=data, capture_output=True, check=True).stdout
    return np.frombuffer(out, dtype="<i2").astype(np.int64)
