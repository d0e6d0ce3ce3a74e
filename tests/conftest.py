"""Suite-wide guard: tests write into tmp_path, never into the checkout.

A command run with its default output names (``sweep.png``, ``sweep.csv``) from the repository
root leaves a file there that then gets committed by mistake (sweep.png was, twice). This hook
lists the root before and after the session and fails the run if a test left something behind.
"""

from __future__ import annotations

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
