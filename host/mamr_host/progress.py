"""Terminal-only progress for long commands: the one helper, shared with mamr-codegen
(:mod:`mamr_codegen.progress`)."""

from mamr_codegen.progress import Progress

__all__ = ["Progress"]
