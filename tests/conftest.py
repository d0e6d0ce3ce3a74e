"""Suite-wide guard: tests write into tmp_path, never into the checkout; and the one way tests
load a benchmarks/ script (``bench_module``).

A command run with its default output names (``sweep.png``, ``sweep.csv``) from the repository
root leaves a file there that then gets committed by mistake (sweep.png was, twice). This hook
lists the root before and after the session and fails the run if a test left something behind.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Made by tooling, not by tests: caches, the editable install's metadata, build output.
_IGNORED = {".pytest_cache", ".hypothesis", "__pycache__", ".pio", "build", ".git", ".venv"}


def _root_entries() -> set[str]:
    return {p.name for p in ROOT.iterdir()
            if p.name not in _IGNORED and not p.name.endswith(".egg-info")}


def pytest_sessionstart(session: pytest.Session) -> None:
    session.config._mamr_root_before = _root_entries()  # type: ignore[attr-defined]


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    before = getattr(session.config, "_mamr_root_before", None)
    if before is None:
        return
    left = sorted(_root_entries() - before)
    if left:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
        tr = session.config.pluginmanager.get_plugin("terminalreporter")
        msg = (f"tests left files in the checkout root {ROOT}: {', '.join(left)} "
               "(write outputs under tmp_path)")
        if tr is not None:
            tr.write_line(msg, red=True)
        else:
            print(msg)


def _load_benchmark(name: str):
    """benchmarks/<name>.py as a module. benchmarks/ is a folder of scripts, not a package (they
    import each other by name), so it is on sys.path only while the import runs."""
    folder = str(ROOT / "benchmarks")
    sys.path.insert(0, folder)
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(folder)


@pytest.fixture(scope="session")
def bench_module():
    """``bench_module("firmware_pil")``: a benchmarks/ script's module (see _load_benchmark)."""
    return _load_benchmark
