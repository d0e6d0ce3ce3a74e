"""Progress for commands that can take more than a couple of seconds, on a terminal only.

One helper for every command (``mamr-codegen report``/``build``, ``mamr-host sweep``,
``robustness``, ``tune``, ``sim --engine pil``, ``firmware build``): a bar redrawn in place with
``\\r`` when stderr is a terminal, and nothing at all when it is a pipe or a file, so logs and
CI output carry no carriage returns or partial lines. Redraws are throttled (10 a second).
"""

from __future__ import annotations

import contextlib
import sys
import time


def _is_tty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """``progress(done, total)`` draws ``what: [####    ] done/total  elapsed  eta``.

    Callable the way :meth:`mamr_host.executor.Executor.map` calls its ``progress``; also
    :meth:`note` for a free-form status and :meth:`stage` around a step of unknown length.
    ``enabled`` defaults to "stderr is a terminal" (looked up when drawing, so a redirected
    stderr is honoured).
    """

    def __init__(self, what: str = "", stream=None, enabled: bool | None = None,
                 width: int = 24, interval_s: float = 0.1) -> None:
        self.what, self._stream, self._enabled = what, stream, enabled
        self.width, self.interval_s = width, interval_s
        self.t0 = time.monotonic()
        self._last_draw = -float("inf")
        self._open = False  # a line is drawn and not yet ended

    @property
    def stream(self):
        return self._stream or sys.stderr

    @property
    def enabled(self) -> bool:
        return _is_tty(self.stream) if self._enabled is None else self._enabled

    def __call__(self, done: float, total: float) -> None:
        final = total and done >= total
        now = time.monotonic()
        if not self.enabled or (not final and now - self._last_draw < self.interval_s):
            return
        self._last_draw = now
        el = now - self.t0
        frac = min(max(done / total, 0.0), 1.0) if total else 1.0
        bar = "#" * round(frac * self.width)
        eta = el / frac * (1 - frac) if frac > 0 else 0.0
        head = f"{self.what}: " if self.what else ""
        count = f"{done:g}/{total:g}"
        self._draw(f"{head}[{bar:<{self.width}}] {count}  {el:4.0f} s  eta {eta:4.0f} s")
        if final:
            self.end()

    def note(self, text: str) -> None:
        """A status line redrawn in place (nothing on a pipe)."""
        if self.enabled:
            self._draw(text)

    def _draw(self, text: str) -> None:
        self.stream.write("\r" + text + "\x1b[K")  # erase what a longer line left behind
        self.stream.flush()
        self._open = True

    def end(self) -> None:
        """End the drawn line (call before printing anything else)."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False

    @contextlib.contextmanager
    def stage(self, text: str):
        """``with progress.stage("building firmware"):`` shows the step and how long it took."""
        t0 = time.monotonic()
        self.note(f"{text} ...")
        try:
            yield self
        finally:
            if self.enabled:
                self.note(f"{text}: {time.monotonic() - t0:.1f} s")
                self.end()
