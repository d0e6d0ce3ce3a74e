"""Where things live by default: the shipped spec, and the header inside the source checkout."""

from __future__ import annotations

from pathlib import Path

from .spec import DEFAULT_SPEC

# codegen/mamr_codegen/paths.py -> the checkout root (valid for the editable install the README uses).
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_HEADER = REPO_ROOT / "firmware" / "include" / "mamr_lut_table.h"


def in_checkout() -> bool:
    """True when running from a source checkout (so the default header path means something)."""
    return (REPO_ROOT / "pyproject.toml").is_file() and (REPO_ROOT / "firmware").is_dir()


def display(path: Path) -> str:
    """``path`` relative to the checkout when inside it (stable across machines), else absolute."""
    path = Path(path).resolve()
    try:
        return path.relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return path.as_posix()


__all__ = ["DEFAULT_HEADER", "DEFAULT_SPEC", "REPO_ROOT", "display", "in_checkout"]
