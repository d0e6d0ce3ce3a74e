"""Generated blocks inside hand-written docs: the prose around them is kept, the block rewritten.

A block runs from a *begin* line (the line that holds the ``begin`` marker, kept whole: it may
name the generator after the marker) to the next ``end`` marker (kept). Every generator that
writes into a doc (docs/protocol.md, docs/safety.md, docs/robustness.md) splices with
:func:`splice_generated`, so the rule is written once.
"""

from __future__ import annotations


def splice_generated(text: str, begin: str, end: str, body: str, where: str = "doc") -> str:
    """``text`` with what stands between each begin line holding ``begin`` and the ``end`` after
    it replaced by ``body``; ValueError naming ``where`` when there is no such block."""
    out: list[str] = []
    pos = 0
    while True:
        start = text.find(begin, pos)
        if start < 0:
            break
        line_end = text.find("\n", start)
        stop = -1 if line_end < 0 else text.find(end, line_end + 1)
        if stop < 0:
            raise ValueError(f"{where}: marker {begin!r} has no {end!r} after it")
        out += [text[pos:line_end + 1], body, end]
        pos = stop + len(end)
    if not out:
        raise ValueError(f"{where}: marker {begin!r} not found")
    return "".join(out) + text[pos:]


__all__ = ["splice_generated"]
