"""Errors a user can act on: the CLIs print them as one line, never as a traceback.

One class for the whole distribution: the host tools call into the code generator (specs,
tables), so a :class:`mamr_codegen.errors.SpecError` raised under ``mamr-host`` must be caught
by the same handler as the host's own errors.
"""

from mamr_codegen.errors import UserError

__all__ = ["UserError"]
