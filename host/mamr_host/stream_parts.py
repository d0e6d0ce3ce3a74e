"""The parts of ``mamr-host stream`` that keep state between frames, each on its own:

* :class:`RowJoiner`: one log row per pose sent, in send order, joined with the TELEMETRY that
  echoes its seq (or written bare once its telemetry is given up);
* :class:`StartArming`: START owed to the board, (re)sent and matched with its ACK/NAK;
* :class:`CaptureClock`: the source's capture times mapped onto the POSE frame's us counter;
* :class:`LinkHealth`: what the user is told about the link: the status line, the board's error
  counters and the warnings (one of a kind per ``warn_repeat``).

:class:`mamr_host.stream.Streamer` owns one of each and the link; these know nothing of the
link, the source or the clock beyond the times they are given.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import protocol as P
from .board_client import flag_names
from .errors import UserError

if TYPE_CHECKING:
    from .stream import StreamConfig, StreamResult
    from .wire import Telemetry


@dataclass
class _Pending:
    row: dict
    valid: bool
    t_send: float


class RowJoiner:
    """Rows of sent poses waiting for their telemetry; ``latencies`` holds every round trip
    (ms), ``recent`` the (receive time, latency) pairs not yet aged out by the caller."""

    def __init__(self) -> None:
        self._pending: deque[_Pending] = deque()
        self._by_seq: dict[int, _Pending] = {}
        self.latencies: list[float] = []
        self.recent: deque[tuple[float, float]] = deque()
        self.joined = 0  # rows that got their telemetry
        self.lost = 0  # valid rows written without it

    @property
    def waiting(self) -> bool:
        """Some valid pose still waits for its telemetry."""
        return bool(self._by_seq)

    def sent(self, seq: int, row: dict, valid: bool, t_send: float) -> None:
        """A pose went out (``valid``: telemetry will echo ``seq``)."""
        pend = _Pending(row, valid, t_send)
        self._pending.append(pend)
        if valid:
            self._by_seq[seq] = pend

    def telemetry(self, f: dict, t_recv: float, cells: Callable[[dict, float, float], dict]
                  ) -> None:
        """A TELEMETRY frame arrived: fill its pose's row with ``cells(f, t_recv, latency)``."""
        pend = self._by_seq.pop(f["pose_seq"], None)
        if pend is None:
            return
        lat = (t_recv - pend.t_send) * 1000.0
        self.latencies.append(lat)
        self.recent.append((t_recv, lat))
        pend.row.update(cells(f, t_recv, lat))
        self.joined += 1

    def recent_latencies(self, since: float) -> list[float]:
        """Round trips (ms) of the telemetry received at or after host time ``since``; older
        ones are dropped from :attr:`recent`."""
        while self.recent and self.recent[0][0] < since:
            self.recent.popleft()
        return [lat for _t, lat in self.recent]

    def flush(self, write: Callable[[dict], None], force_before: float) -> None:
        """Write rows from the oldest while each is complete or was sent before
        ``force_before`` (its telemetry is then given up)."""
        while self._pending:
            head = self._pending[0]
            done = not head.valid or "mode" in head.row
            if not done and head.t_send > force_before:
                return
            self._pending.popleft()
            if head.valid and "mode" not in head.row:
                self._by_seq.pop(head.row["seq"], None)
                self.lost += 1
                head.row["reason"] = "no telemetry"
            write(head.row)


class StartArming:
    """START while one is owed: sent after a valid pose, resent every ``retry`` s, at most
    ``tries`` times; :meth:`answer` matches its ACK or NAK."""

    def __init__(self, retry: float, tries: int) -> None:
        self.retry, self.tries = retry, tries
        self.owed: str | None = None  # event text of a START still to be sent and acknowledged
        self._inflight: tuple[int, float, int] | None = None  # (seq, sent at, tries)

    def owe(self, event: str | None) -> None:
        """Owe a START (``event``: the log's text once it is acknowledged; None: none owed)."""
        self.owed, self._inflight = event, None

    def send(self, client, now: float) -> None:
        """Send (or resend) the owed START through ``client`` when it is due."""
        if self.owed is None:
            return
        tries = 0
        if self._inflight is not None:
            _seq, sent, tries = self._inflight
            if now - sent < self.retry:
                return
            if tries >= self.tries:
                raise UserError(f"START not acknowledged after {tries} tries on "
                                f"{client.link.url}")
        self._inflight = (client.send("START"), now, tries + 1)

    def answer(self, fr) -> tuple[str, str] | None:
        """("ack", event text) or ("nak", reason) when ``fr`` answers the START in flight;
        None for any other ACK/NAK (late retries, other commands)."""
        inflight = self._inflight
        if inflight is None or fr.fields["msg_id"] != P.message_by_name("START").id \
                or fr.fields["msg_seq"] != inflight[0]:
            return None
        self._inflight = None
        text, self.owed = self.owed, None
        if fr.name == "ACK":
            return "ack", text or ""
        return "nak", P.enum_name("NAK_REASON", fr.fields["reason"])


class CaptureClock:
    """POSE timestamps: capture times (source clock, s) mapped onto a us counter that starts at
    ``start_us`` and only moves forward; a source clock that goes back (a restarted bridge) is
    re-anchored ``restart_gap_us`` after the last valid stamp."""

    def __init__(self, start_us: int = 1000, restart_gap_us: int = 1000) -> None:
        self.start_us, self.restart_gap_us = start_us, restart_gap_us
        self._anchor: tuple[float, int] | None = None  # (capture t, t_us) it counts from
        self._last_us = -1  # last valid stamp (unwrapped)

    def stamp(self, t_capture: float, valid: bool) -> int:
        """The 32-bit t_us of a pose captured at ``t_capture``."""
        if self._anchor is None:
            self._anchor = (t_capture, self.start_us)
        t_cap, base = self._anchor
        t_us = base + round((t_capture - t_cap) * 1e6)
        if valid and t_us <= self._last_us:
            self._anchor = (t_capture, self._last_us + self.restart_gap_us)
            t_us = self._last_us + self.restart_gap_us
        if valid:
            self._last_us = t_us
        return t_us & 0xFFFFFFFF


@dataclass
class _Shown:
    """What the status line shows of the last pose sent and the last telemetry."""

    pose: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # x, y [m], theta [deg]
    errors: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # e_y m, e_theta deg, F
    outputs: int = 0  # brake bits of the last telemetry
    drive: float = 0.0  # N
    counters: dict = field(default_factory=dict)  # the board's error counters, last seen


class LinkHealth:
    """The user's view of the link: :meth:`status_line` every ``status_interval``, the board's
    counters watched for rises, warnings of one kind at most every ``cfg.warn_repeat`` s (each
    also a log event once :meth:`log_to` has a log). ``cfg``: the run's StreamConfig."""

    def __init__(self, cfg: StreamConfig, status: Callable[[str], None],
                 warn: Callable[[str], None], warnings: list[str]) -> None:
        self.cfg, self._status, self._say = cfg, status, warn
        self.warnings = warnings  # every warning given, in order
        self.sends: list[float] = []  # host time of every pose sent
        self._recent_sends: deque[float] = deque()
        self._shown = _Shown()
        self._last_warn: dict[str, float] = {}
        self._last_valid: float | None = None  # host time of the last valid pose sent
        self._last_reason = ""  # why the last invalid pose was invalid
        self._event: Callable[[str, float], None] | None = None
        self._t0 = time.monotonic()

    @property
    def counters(self) -> dict:
        """The board's error counters as last reported."""
        return self._shown.counters

    def log_to(self, event: Callable[[str, float], None], t0: float) -> None:
        """From now on, every warning is also ``event(text, t - t0)`` in the run log."""
        self._event, self._t0 = event, t0

    def warn(self, text: str, key: str) -> None:
        """Warn ``text`` unless a warning of kind ``key`` was given less than warn_repeat ago."""
        now = time.monotonic()
        if now - self._last_warn.get(key, -1e9) < self.cfg.warn_repeat:
            return
        self._last_warn[key] = now
        self.warnings.append(text)
        self._say(text)
        if self._event is not None:
            self._event(f"warning: {text}", now - self._t0)

    def source_pose(self, valid: bool, reason: str) -> None:
        """The source gave a pose to send (``reason``: why an invalid one is invalid)."""
        if valid:
            self._last_valid = time.monotonic()
        else:
            self._last_reason = reason

    def sent(self, t_send: float, pose: tuple[float, float, float] | None) -> None:
        """A pose went out at ``t_send``; ``pose`` (x, y m, theta deg) of a valid one."""
        self.sends.append(t_send)
        self._recent_sends.append(t_send)
        if pose is not None:
            self._shown.pose = pose

    def telemetry(self, tel: Telemetry, outputs: int) -> None:
        """A TELEMETRY frame: what the status line shows, and any board counter that rose."""
        shown = self._shown
        shown.outputs, shown.drive = outputs, tel.drive
        shown.errors = (tel.e_y, tel.e_theta, tel.F)
        for k, v in tel.counters.items():
            prev = shown.counters.get(k)
            if prev is not None and v != prev:
                self.warn(f"board counter {k} rose {prev} -> {v}", key=k)
            shown.counters[k] = v

    def status_line(self, mode: str, result: StreamResult, rows: RowJoiner,
                    nominal: float | None) -> None:
        """Say the status line, and warn of a silent source, a low send rate, a slow link."""
        cfg, shown = self.cfg, self._shown
        now = time.monotonic()
        window = cfg.rate_window
        while self._recent_sends and self._recent_sends[0] < now - window:
            self._recent_sends.popleft()
        rate = int(round(len(self._recent_sends) / window))
        lats = rows.recent_latencies(now - window)
        lat = f"{np.median(lats):.1f} ms" if lats else "-"
        bits = shown.outputs
        (x, y, th), (e_y, e_th, force) = shown.pose, shown.errors
        line = (f"t {now - self._t0:6.1f} s | {rate:4d} Hz | latency {lat} | "
                f"{mode or '-':10s} | x {x:6.3f} y {y:6.3f} m theta {th:6.1f} deg | "
                f"e_y {e_y:6.3f} m e_theta {e_th:6.1f} deg F {force:6.3f} | "
                f"brakes {bits & 1} {(bits >> 1) & 1} | "
                f"drive {shown.drive:5.2f} N | invalid {result.poses_sent - result.valid_sent} | "
                f"no-telemetry {result.telemetry_lost} | "
                f"crc {shown.counters.get('crc_errors', 0)}")
        if shown.counters.get("faults"):
            line += f" | FAULT {','.join(flag_names('FAULT', shown.counters['faults']))}"
        self._status(line)
        silent = now - (self._last_valid or self._t0)
        if silent > cfg.silent_warn:
            self.warn(f"no valid pose from the source for {silent:.0f} s (last: "
                      f"{self._last_reason or 'nothing received'}): body tracked? "
                      f"host and port right?", key="silent")
        elif nominal and now - self._t0 > cfg.silent_warn \
                and rate < cfg.rate_warn_fraction * nominal:
            self.warn(f"send rate {rate} Hz is below {cfg.rate_warn_fraction:.0%} of "
                      f"{nominal:.0f} Hz: is the mocap dropping frames?", key="rate")
        if lats and np.median(lats) > cfg.latency_warn_ms:
            self.warn(f"round-trip latency {np.median(lats):.1f} ms exceeds "
                      f"{cfg.latency_warn_ms:g} ms", key="latency")


def percentiles(values: list[float]) -> dict:
    """p50, p99, max and n of ``values`` (empty: {})."""
    if not values:
        return {}
    a = np.asarray(values)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max()), "n": int(a.size)}


def send_jitter(sends: list[float]) -> dict:
    """Deviation (ms) of send intervals from their median: how regularly poses went out."""
    if len(sends) < 3:
        return {}
    d = np.diff(np.asarray(sends))
    dev = np.abs(d - np.median(d)) * 1000.0
    out = percentiles(list(dev))
    out["period_ms"] = float(np.median(d) * 1000.0)
    return out
