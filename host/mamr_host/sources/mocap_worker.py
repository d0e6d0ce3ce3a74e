"""The process that owns a ``motioncapture`` connection, for :class:`.mocap.MocapSource`.

Why a process: libmotioncapture's ``connect`` and ``waitForNextFrame`` hold Python's GIL while
they block, so an unreachable host freezes every thread of the process, signal handlers
included (Ctrl-C and SIGTERM did nothing for minutes; only SIGKILL ended ``stream``). In a child
process the SDK can block as it likes: the host waits with a timeout and kills the child.

Run as ``python -m mamr_host.sources.mocap_worker KIND BODY CONFIG_JSON``. It writes JSON lines
on stdout: ``{"connected": true}`` once, then per frame ``{"t": T, "p": [x, y, z],
"q": [w, x, y, z]}`` for the followed body, or ``{"t": T, "bodies": [...]}`` when that body is
not in the frame; ``{"error": "..."}`` before it exits on a failure. ``t`` is the host's
CLOCK_MONOTONIC (shared by all processes), taken when the frame arrived.
"""

from __future__ import annotations

import json
import os
import sys
import time


def _emit(obj: dict) -> None:
    try:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()
    except (BrokenPipeError, OSError):
        os._exit(0)  # the host is gone: nothing to deliver to


def serve(kind: str, body: str, config: dict) -> int:
    try:
        import motioncapture
    except ImportError:
        _emit({"error": "the mocap source needs the motioncapture package: "
                        "pip install 'mamr[mocap]'"})
        return 1
    try:
        mc = motioncapture.connect(kind, {k: str(v) for k, v in config.items()})
    except RuntimeError as exc:
        _emit({"error": f"cannot connect ({exc})"})
        return 1
    _emit({"connected": True})
    while True:
        try:
            mc.waitForNextFrame()
            bodies = mc.rigidBodies
        except RuntimeError as exc:
            _emit({"error": f"connection lost ({exc})"})
            return 1
        t = time.monotonic()
        b = bodies.get(body)
        if b is None:
            _emit({"t": t, "bodies": sorted(bodies)})
            continue
        p, q = b.position, b.rotation
        _emit({"t": t, "p": [float(p[0]), float(p[1]), float(p[2])],
               "q": [float(q.w), float(q.x), float(q.y), float(q.z)]})


def main(argv: list[str]) -> int:
    kind, body, config = argv[0], argv[1], json.loads(argv[2])
    return serve(kind, body, config)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
