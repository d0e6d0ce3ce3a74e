"""A controller spec other than the committed one, as a SIL library of its own.

The firmware core includes ``mamr_lut_table.h`` from ``firmware/include``. To run the SIL on a
candidate table without touching the committed header, the spec is compiled by the table
compiler (the same path as ``mamr-codegen build``) into a header inside a cache directory that
mirrors the checkout's ``firmware/`` folders (the core's sources by symlink, the other generated
headers copied), and :func:`mamr_host.firmware_build.build_core_library` builds the library
there. Both steps are cached by content, so a worker process or Dask worker that sees the same
spec text again reuses the library.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from functools import lru_cache
from pathlib import Path

from .. import firmware_build
from ..sil.core import build_dir


def spec_digest(spec_text: str) -> str:
    return hashlib.sha256(spec_text.encode()).hexdigest()[:16]


def header_for(spec_text: str, label: str = "candidate") -> str:
    """The LUT header of a spec's text, as ``mamr-codegen build`` would write it."""
    from mamr_codegen.cemit import emit_header
    from mamr_codegen.lut import compile_lut
    from mamr_codegen.spec import parse_spec_text

    spec = parse_spec_text(spec_text, label)
    return emit_header(compile_lut(spec), label, f"mamr-codegen build {label}")


def _tree(root: Path) -> Path:
    """A checkout-shaped folder whose firmware/lib/mamr_core is the real one."""
    src = firmware_build.ROOT
    core = root / firmware_build.CORE_DIR_REL
    core.parent.mkdir(parents=True, exist_ok=True)
    if not core.exists():
        try:
            os.symlink(src / firmware_build.CORE_DIR_REL, core, target_is_directory=True)
        except FileExistsError:  # another worker made it first
            pass
    inc = root / firmware_build.INCLUDE_DIR_REL
    inc.mkdir(parents=True, exist_ok=True)
    for h in (src / firmware_build.INCLUDE_DIR_REL).glob("*.h"):
        if h.name != "mamr_lut_table.h":
            _write_if_changed(inc / h.name, h.read_text(encoding="utf-8"))
    return root


def _write_if_changed(path: Path, text: str) -> None:
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return
    tmp = path.with_suffix(path.suffix + f".{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)  # atomic: a concurrent reader sees the old or the new header


@lru_cache(maxsize=8)
def library_for(spec_text: str) -> Path:
    """The SIL core library of the spec ``spec_text`` (built on first use, then cached)."""
    root = _tree(build_dir() / "candidates" / spec_digest(spec_text))
    _write_if_changed(root / firmware_build.INCLUDE_DIR_REL / "mamr_lut_table.h",
                      header_for(spec_text, f"candidate {spec_digest(spec_text)}"))
    return firmware_build.build_core_library(root / "lib", project_dir=root)


def clear_cache() -> None:
    """Forget built candidates (tests; a lab reclaiming disk space)."""
    library_for.cache_clear()
    shutil.rmtree(build_dir() / "candidates", ignore_errors=True)
