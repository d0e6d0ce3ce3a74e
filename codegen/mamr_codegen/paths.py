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


def require_checkout(root: Path, script: str, packages=("mamr_codegen", "mamr_host")) -> None:
    """Exit with a message when any of ``packages`` is imported from another place than the
    checkout at ``root``: a script of one checkout must not measure another checkout's code."""
    import importlib.util

    root = Path(root).resolve()
    for name in packages:
        found = importlib.util.find_spec(name)
        where = Path(found.origin).resolve() if found and found.origin else None
        if where is None or root not in where.parents:
            raise SystemExit(
                f"{script}: {name} is imported from {where or 'nowhere'}, not from this checkout "
                f"({root}): pip install -e {root}, or set PYTHONPATH={root}/codegen:{root}/host")


__all__ = ["DEFAULT_HEADER", "DEFAULT_SPEC", "REPO_ROOT", "display", "in_checkout",
           "require_checkout"]
