"""A controller spec other than the committed one, as a SIL library of its own.

The one implementation is :mod:`mamr_host.sil.spec_library` (shared with ``--spec`` on ``sim``,
``sweep`` and ``virtual-board``); these names are kept for the robustness code and its users.
"""

from __future__ import annotations

from ..sil.spec_library import canonical, clear_cache, header_for, library_for, spec_digest

__all__ = ["canonical", "clear_cache", "header_for", "library_for", "spec_digest"]
