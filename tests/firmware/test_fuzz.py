"""The core under AddressSanitizer + UndefinedBehaviorSanitizer, fed generated inputs."""

from __future__ import annotations

import re
import subprocess

import pytest

from mamr_host.errors import UserError
from mamr_host.firmware_build import build_fuzzer


def test_sanitized_core_survives_generated_inputs(tmp_path):
    try:
        exe = build_fuzzer(tmp_path)
    except UserError as exc:  # a gcc without libasan/libubsan
        pytest.skip(f"sanitizers unavailable: {exc}")
    proc = subprocess.run([str(exe), "30000"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    steps = int(re.search(r"(\d+) control steps", proc.stdout).group(1))
    assert steps > 10000  # the generator reaches the control path, not only the parser
