"""``mamr-host stream``: poses to the board, telemetry back, everything into the run log.

One loop in the main thread reads the pose source, guards every frame (:class:`PoseGuard`),
sends it as a POSE frame, and writes one log row per pose sent, in send order, joined with the
TELEMETRY that echoes its seq (or blank telemetry when none can come: invalid poses run no
control step; a telemetry lost on the wire is given up after ``telemetry_timeout``). A reader
thread owns the link's receive side only to timestamp frames the moment they arrive, so the
round-trip latency is not inflated by the loop waiting for the next mocap frame.

Never a stale pose: when the source delivers no new frame for ``stale_timeout`` s, an *invalid*
POSE goes out (the firmware skips the step and, after its own ``timeout_ms``, goes SAFE).

Faults: a vanished link (cable pulled) is reopened every ``reconnect_interval`` s; after the
handshake the goal is sent again and, unless ``rearm`` is False, START. Ctrl-C or SIGTERM end the
loop between frames; the run then always ends the same way: STOP sent (and its ACK awaited),
pending rows written, the log closed.
"""

from __future__ import annotations

import logging
import math
import queue
import sys
import threading
import time
from dataclasses import dataclass, field

from . import protocol as P
from .board_client import BoardClient, BoardError
from .errors import UserError
from .sources.calibration import Calibration
from .heading_check import HeadingCheck
from .link import ByteLink, LinkLost, open_link
from .runlog import RunLogWriter
from .sources import Pose, PoseGuard, PoseSource, open_source
from .stream_parts import CaptureClock, LinkHealth, RowJoiner, StartArming, percentiles, \
    send_jitter
from .wire import LAW_OUT_FIELD, TELEMETRY_COUNTERS, FrameSender, decode_telemetry, \
    law_out_scale, pose_fields, sample_pose_fields

log = logging.getLogger(__name__)

#: Extra run-log columns written by the stream, after the fixed ones (see runlog.BASE_COLUMNS).
STREAM_COLUMNS = [
    "seq", "valid", "telemetry", "full_telemetry", "reason", "t_capture", "t_host_send",
    "t_host_recv", "latency_ms", "e_x", "e_y", "e_theta", "de_theta", LAW_OUT_FIELD, "compute_us",
    *TELEMETRY_COUNTERS[:6], "event", *TELEMETRY_COUNTERS[6:],
]


@dataclass
class StreamConfig:
    """Everything one run needs; the CLI fills it from its options."""

    port: str
    source: str | PoseSource
    log_path: str
    goal: tuple[float, float, float] | None = None  # (m, m, deg); None = the board's stored goal
    params: tuple[tuple[str, int], ...] = ()  # SET_PARAM on every connection, before the goal
    free_x: bool = False
    duration: float | None = None  # s; None = until the source ends or Ctrl-C
    rate: float | None = None  # Hz; None = send each source frame as it arrives
    arm: bool = True  # send START after the handshake
    rearm: bool = True  # after a reconnect, START again
    stop_after_parked: float | None = None  # s in PARKED after which the run ends
    calibration: Calibration | None = None
    log_format: str | None = None
    baud: int = P.DEFAULT_BAUD
    spec: str | None = None  # local fuzzy spec to compare the board's hash with
    stale_timeout: float | None = None  # s; default: stale_periods frame periods, >= stale_min
    stale_periods: float = 3.0  # frame periods without a frame before the pose is stale
    stale_min: float = 0.05  # s: the shortest default stale_timeout
    stale_unknown_rate: float = 0.1  # s: the default stale_timeout of a source of unknown rate
    allow_identical: bool = False  # accept bit-identical consecutive frames (quantising systems)
    telemetry_timeout: float = 0.25  # s to wait for a pose's telemetry before logging it bare
    reconnect_interval: float = 0.5  # s
    reconnect_timeout: float | None = None  # s; None = keep trying until the run ends
    latency_warn_ms: float = 20.0
    rate_warn_fraction: float = 0.8  # warn when the send rate drops below this x nominal
    status_interval: float = 0.5  # s between status lines
    start_retry: float = 0.3  # s without an answer before START is sent again
    start_tries: int = 5  # START sends before the run gives up
    warn_repeat: float = 5.0  # s: one warning of a kind per this long
    silent_warn: float = 2.0  # s without a valid pose from the source before it is said
    rate_window: float = 1.0  # s over which the status line's rate and latency are taken
    final_wait: float = 0.2  # s to collect telemetry still in flight before STOP
    read_slice: float = 0.002  # s the loop waits on the source at a time
    link_slice: float = 0.05  # s the reader thread waits on the link at a time
    final_slice: float = 0.02  # s each wait for in-flight telemetry at the end
    backlog_max: int = 100000  # frames discarded at most after an outage
    command_line: str = ""
    metadata: dict = field(default_factory=dict)  # extra metadata for the log header
    on_row: object = None  # callable(row dict) after each row is logged (--plot-live's feed)
    # Does the robot move along its reported heading (mamr_host.heading_check)? "stop": STOP
    # the run when it does not; "warn": say so and drive on; "off".
    heading_check: str = "stop"


@dataclass
class StreamResult:
    """Summary of a finished run."""

    log_path: str
    poses_sent: int = 0
    valid_sent: int = 0
    telemetry: int = 0
    telemetry_lost: int = 0
    reconnects: int = 0
    final_mode: str = ""
    modes_seen: list = field(default_factory=list)
    latency_ms: dict = field(default_factory=dict)  # p50, p99, max
    send_jitter_ms: dict = field(default_factory=dict)
    stop_acked: bool = False
    ended_by: str = ""
    warnings: list = field(default_factory=list)
    heading_check: dict = field(default_factory=dict)  # HeadingCheck.summary(), and its message


class _Reader(threading.Thread):
    """Receives frames from the link and timestamps them on arrival (host monotonic s)."""

    def __init__(self, link: ByteLink, reader: P.FrameReader, slice_s: float) -> None:
        super().__init__(name="link-reader", daemon=True)
        self.link = link
        self.frames: queue.Queue = queue.Queue()
        # The client's own reassembler: a frame half-read when the thread stops is completed
        # by the client's next read instead of being lost with the thread.
        self.reader = reader
        self._halt = threading.Event()
        self.slice_s = slice_s  # s each read waits

    def run(self) -> None:
        while not self._halt.is_set():
            try:
                data = self.link.read(self.slice_s)
            except LinkLost as exc:
                self.frames.put((time.monotonic(), exc))
                return
            if data:
                now = time.monotonic()
                for fr in self.reader.feed(data):
                    self.frames.put((now, fr))

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=1.0)


class Streamer:
    """Runs one stream; ``status`` and ``warn`` receive one-line strings for the user."""

    def __init__(self, cfg: StreamConfig, status=None, warn=None, link_factory=None) -> None:
        self.cfg = cfg
        self.status = status or (lambda line: None)
        self.warn = warn or (lambda line: log.warning("%s", line))
        self.link_factory = link_factory or (lambda: open_link(cfg.port, cfg.baud))
        self.stop_requested = ""  # set (to the reason) from a signal handler to end the run
        self.result = StreamResult(cfg.log_path)
        self.out_scale = law_out_scale()  # of the board's law, once its INFO is read
        self._pose_seqs = FrameSender(first=1)  # POSE seqs: contiguous, so gaps mean loss
        self.rows = RowJoiner()  # pose rows joined with their telemetry, in send order
        self.start = StartArming(cfg.start_retry, cfg.start_tries)
        self.health = LinkHealth(cfg, self.status, self.warn, self.result.warnings)
        self.clock = CaptureClock()  # capture times -> POSE t_us (replaced for each run)
        self.heading = HeadingCheck()
        self._mode = ""
        self._parked_since: float | None = None

    # --- setup --------------------------------------------------------------------------------
    def _connect(self) -> tuple[ByteLink, BoardClient]:
        link = self.link_factory()
        client = BoardClient(link)
        try:
            info = client.handshake()
            for w in client.check_identity(self.cfg.spec):
                self.health.warn(w, key="identity")
            # on this connection: a UNO that reset when the port opened has lost its RAM
            for name, value in self.cfg.params:
                client.set_param(name, value)
            if self.cfg.goal is not None:
                x, y, beta_deg = self.cfg.goal
                client.goal(x, y, beta_deg, self.cfg.free_x)
        except BaseException:
            link.close()
            raise
        self.out_scale = law_out_scale(info.law)  # the committed table's, for a fuzzy board
        how = (f"board reset on open (DTR), answered after {info.answer_after_s:.1f} s"
               if info.reset_seen else f"answered in {info.answer_after_s * 1000:.0f} ms, no reset")
        self.status(f"board on {link.url}: firmware {info.fw_version}, mode {info.mode}, "
                    f"EEPROM {info.eeprom_status}; {how}")
        return link, client

    def _params(self, client: BoardClient) -> dict:
        out = {}
        for p in P.definition.PARAMS:
            try:
                out[p.name] = client.get_param(p.name)["value"]
            except BoardError as exc:
                out[p.name] = f"unreadable: {exc}"
        return out

    def _metadata(self, client: BoardClient, source: PoseSource) -> dict:
        from . import __version__
        info = client.info
        goal = self.cfg.goal
        return {
            "kind": "stream",
            "command": self.cfg.command_line,
            "start_time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "host_version": __version__,
            "port": self.cfg.port,
            "firmware": info.as_dict() if info else None,
            "spec_hash": f"0x{info.lut_spec_hash:08X}" if info else None,
            "protocol_hash": f"0x{P.PROTOCOL_HASH:08X}",
            "parameters": self._params(client),
            "goal": None if goal is None else {"x": goal[0], "y": goal[1], "beta_deg": goal[2],
                                                "free_x": self.cfg.free_x},
            "source": source.describe(),
            "rate_hz": self.cfg.rate or source.nominal_rate,
            "F_scale": self.out_scale,
            "units": "t s (host, from start); x y m; theta deg; drive N; e_x e_y m; e_theta deg; "
                     "de_theta deg/s; latency_ms ms; t_capture source clock s; t_host_* host s",
            **self.cfg.metadata,
        }

    # --- the run ------------------------------------------------------------------------------
    def run(self) -> StreamResult:
        cfg = self.cfg
        source = cfg.source if isinstance(cfg.source, PoseSource) \
            else open_source(cfg.source, cfg.calibration)
        link, client = self._connect()
        writer = None
        self._cur = (link, client, None)  # the live link, client and reader (reconnects swap it)
        try:
            self.status(f"opening source {cfg.source if isinstance(cfg.source, str) else ''}"
                        f" ({source.describe().get('kind')})")
            source.cancelled = lambda: bool(self.stop_requested)
            source.open()
            try:
                meta = self._metadata(client, source)
            except LinkLost as exc:
                # Before the log exists there is no run to resume: nothing was armed, so end
                # with an error that says so rather than reconnecting into a half-started run.
                raise LinkLost(f"link lost while reading the board's parameters at startup "
                               f"({exc}); nothing was armed and no log was written: check the "
                               f"cable and run again") from exc
            writer = RunLogWriter(cfg.log_path, meta, STREAM_COLUMNS, fmt=cfg.log_format)
            self.status(f"logging to {cfg.log_path}; source {source.describe().get('kind')}")
            self.writer = writer
            self.t0 = time.monotonic()
            self.health.log_to(writer.event, self.t0)
            # START goes out right after the first valid POSE, not before: the firmware's pose
            # timeout runs from START, and a mocap that takes longer than timeout_ms to deliver
            # its first frame would otherwise leave the robot SAFE before it ever moved.
            self.start.owe("START (ACK)" if cfg.arm else None)
            reader = _Reader(link, client.reader, self.cfg.link_slice)
            reader.start()
            self._cur = (link, client, reader)
            self._loop(source, link, client, reader, writer)
        finally:
            link, client, reader = self._cur
            if reader is not None:
                reader.stop()
                self._drain_stopped(reader)
            self._finish(link, client, writer, source)
        return self.result

    def _loop(self, source, link, client, reader, writer) -> None:
        cfg = self.cfg
        nominal = cfg.rate or source.nominal_rate
        stale = cfg.stale_timeout or (max(cfg.stale_periods / nominal, cfg.stale_min)
                                      if nominal else cfg.stale_unknown_rate)
        period = 1.0 / cfg.rate if cfg.rate else None
        guard = PoseGuard(exact_repeats_ok=source.exact_repeats_ok or cfg.allow_identical)
        self.clock = CaptureClock()
        next_tick = time.monotonic() + (period or 0.0)
        last_sent = time.monotonic()
        last_status = 0.0
        last_fresh = time.monotonic()  # when the source last delivered a frame (fixed rate)
        latest: Pose | None = None
        while True:
            now = time.monotonic()
            if self.stop_requested:
                self.result.ended_by = self.stop_requested
                return
            if cfg.duration is not None and now - self.t0 >= cfg.duration:
                self.result.ended_by = "duration"
                return
            if source.finished:
                self.result.ended_by = "source finished"
                return
            if cfg.stop_after_parked is not None and self._parked_since is not None \
                    and now - self._parked_since >= cfg.stop_after_parked:
                self.result.ended_by = "parked"
                return
            try:
                self._drain(reader, source, writer)
                if now - last_status >= cfg.status_interval:
                    last_status = now
                    self.health.status_line(self._mode, self.result, self.rows, nominal)
                if period is None:
                    pose = source.read(min(cfg.read_slice, max(0.0, last_sent + stale - now)))
                    if pose is None:
                        if time.monotonic() - last_sent < stale:
                            continue
                        pose = self._stale_pose(f"stale: no frame for {stale * 1000:.0f} ms")
                else:
                    p = source.read(max(0.0, min(cfg.read_slice, next_tick - now)))
                    if p is not None:
                        latest, last_fresh = p, time.monotonic()
                    if time.monotonic() < next_tick:
                        continue
                    next_tick += period
                    if next_tick < time.monotonic():  # fell behind: do not burst to catch up
                        next_tick = time.monotonic() + period
                    if latest is None and time.monotonic() - last_fresh < stale:
                        continue  # a tick between two frames: send nothing rather than repeat
                    pose = latest or self._stale_pose(
                        f"stale: no frame for {stale * 1000:.0f} ms")
                    latest = None
                self._send(client, guard, pose, writer)
                last_sent = time.monotonic()
                self._flush_rows(writer, force_before=last_sent - cfg.telemetry_timeout)
            except LinkLost as exc:
                link, client, reader = self._reconnect(exc, link, client, reader, writer)
                if link is None:
                    return
                skipped = self._skip_backlog(source, cfg.backlog_max)
                if skipped:
                    writer.event(f"skipped {skipped} frames that arrived while the link was down")
                latest = None
                last_sent = last_fresh = time.monotonic()
                next_tick = last_sent + (period or 0.0)

    @staticmethod
    def _skip_backlog(source: PoseSource, most: int) -> int:
        """Discard frames queued during an outage: the robot must get the present, not a burst
        of the past."""
        n = 0
        while n < most and source.read(0.0) is not None:
            n += 1
        return n

    # --- poses out ----------------------------------------------------------------------------
    def _stale_pose(self, reason: str) -> Pose:
        return Pose(time.monotonic(), math.nan, math.nan, math.nan, False, reason)

    def _send(self, client: BoardClient, guard: PoseGuard, pose: Pose, writer) -> None:
        restarts = guard.restarts
        pose = guard.check(pose)
        if guard.restarts != restarts:
            writer.event(f"source clock went back to {pose.t:.3f} s and kept advancing there "
                         f"(bridge restarted?): timestamps re-anchored")
        seq = self._pose_seqs.take()
        fields = sample_pose_fields(pose, self.clock.stamp(pose.t, pose.valid)) \
            if pose.valid else None
        if fields is not None and not fields["valid"]:  # beyond the protocol's POSE_LIMIT_UM
            pose = pose.invalid("out of range: beyond the protocol's pose limit")
        self.health.source_pose(pose.valid, pose.reason)
        if not pose.valid:
            fields = pose_fields(int((time.monotonic() - self.t0) * 1e6), 0.0, 0.0, 0.0, False)
        t_send = time.monotonic()
        try:
            client.send("POSE", seq=seq, **fields)
        except LinkLost:
            # Its seq is spent: log the pose as unsent so the log still has every seq in order.
            self.rows.sent(seq, {"t": t_send - self.t0, "x": pose.x, "y": pose.y, "seq": seq,
                                 "valid": 0, "t_capture": pose.t,
                                 "reason": "not sent: link lost"}, False, t_send)
            raise
        self.result.poses_sent += 1
        self.result.valid_sent += int(pose.valid)
        row = {"t": t_send - self.t0, "x": pose.x, "y": pose.y,
               "theta": math.degrees(pose.theta) if math.isfinite(pose.theta) else math.nan,
               "seq": seq, "valid": int(pose.valid), "reason": pose.reason,
               "t_capture": pose.t, "t_host_send": t_send}
        self.rows.sent(seq, row, pose.valid, t_send)
        self.health.sent(t_send, (pose.x, pose.y, row["theta"]) if pose.valid else None)
        if pose.valid:
            self.start.send(client, time.monotonic())  # its ACK is matched in _drain

    # --- telemetry in -------------------------------------------------------------------------
    def _drain(self, reader: _Reader, source: PoseSource, writer) -> None:
        while True:
            try:
                t_recv, item = reader.frames.get_nowait()
            except queue.Empty:
                return
            if isinstance(item, LinkLost):
                raise item
            if item.name in ("ACK", "NAK"):
                self._on_answer(item, t_recv)
                continue
            if item.name != "TELEMETRY":
                continue
            source.on_telemetry(item.fields, t_recv)
            self._telemetry(item.fields, t_recv, item.compact)
        # rows are flushed by the caller in send order

    def _telemetry(self, f: dict, t_recv: float, compact: bool) -> None:
        """One TELEMETRY frame (``compact``: it came as TELEMETRY_COMPACT, its counters carried
        forward by the reader): mode, counters and status, and its pose's row."""
        self._on_telemetry(f, t_recv)
        full = int(not compact)
        self.rows.telemetry(f, t_recv, lambda fields, t, lat: {
            **self._telemetry_cells(fields, t, lat), "full_telemetry": full})
        self.result.telemetry = self.rows.joined

    def _on_answer(self, fr, t_recv: float) -> None:
        """ACK/NAK of the START the arming sent (others are late retries)."""
        got = self.start.answer(fr)
        if got is None:
            return
        kind, text = got
        if kind == "ack":
            self.writer.event(text, t_recv - self.t0)
        else:
            self.health.warn(f"START refused by the board: {text}", key="start")

    def _on_telemetry(self, f: dict, t_recv: float) -> None:
        tel = decode_telemetry(t_recv, f, self.out_scale)
        mode = tel.mode
        if mode != self._mode:
            if self._mode:
                self.writer.event(f"mode {self._mode} -> {mode}", t_recv - self.t0)
            self._mode = mode
            if mode not in self.result.modes_seen:
                self.result.modes_seen.append(mode)
        self._parked_since = (self._parked_since or t_recv) if mode == "PARKED" else None
        self.health.telemetry(tel, f["outputs"])

    def _telemetry_cells(self, f: dict, t_recv: float, lat: float) -> dict:
        tel = decode_telemetry(t_recv, f, self.out_scale)
        return {"mode": tel.mode, "brake1": tel.brake1, "brake2": tel.brake2,
                "drive": tel.drive, "F": tel.F, "t_host_recv": t_recv, "latency_ms": lat,
                "e_x": tel.e_x, "e_y": tel.e_y, "e_theta": tel.e_theta,
                "de_theta": tel.de_theta, LAW_OUT_FIELD: tel.law_out_raw,
                "compute_us": tel.compute_us, **tel.counters}

    def _flush_rows(self, writer, force_before: float) -> None:
        """Write pending rows from the oldest while each is complete or timed out."""
        def write(row: dict) -> None:
            row["telemetry"] = int("mode" in row)  # blank telemetry cells otherwise
            writer.write_row(row)
            if row["telemetry"]:
                self._check_heading(writer, row)
            if self.cfg.on_row is not None:
                self.cfg.on_row(row)

        self.rows.flush(write, force_before)
        self.result.telemetry_lost = self.rows.lost

    def _check_heading(self, writer, row: dict) -> None:
        """An answered row into the heading check; its finding is said, logged, and (by
        default) ends the run, which then sends STOP."""
        if self.cfg.heading_check == "off":
            return
        found = self.heading.feed(row["t"], row["x"], row["y"], row["theta"], row["drive"],
                                  row["brake1"], row["brake2"])
        if found is None:
            return
        text = found.message()
        self.result.heading_check["message"] = text
        writer.event(f"heading check: {text}", found.t)
        if self.cfg.heading_check == "stop":
            self.warn(f"{text}; stopping (--heading-check warn drives on)")
            self.stop_requested = self.stop_requested or "heading check"
        else:
            self.warn(text)

    # --- faults -------------------------------------------------------------------------------
    def _reconnect(self, exc, link, client, reader, writer):
        cfg = self.cfg
        t_lost = time.monotonic()
        reader.stop()
        link.close()
        self._cur = (None, None, None)
        self._flush_rows(writer, force_before=float("inf"))
        writer.event(f"link lost: {exc}", t_lost - self.t0)
        self.warn(f"link lost ({exc}); reconnecting every {cfg.reconnect_interval:g} s "
                  f"(Ctrl-C to end the run)")
        while not self.stop_requested:
            if cfg.duration is not None and time.monotonic() - self.t0 >= cfg.duration:
                break
            if cfg.reconnect_timeout is not None \
                    and time.monotonic() - t_lost > cfg.reconnect_timeout:
                writer.event("gave up reconnecting")
                raise UserError(f"link lost and not back within {cfg.reconnect_timeout:g} s: "
                                f"{exc}")
            time.sleep(cfg.reconnect_interval)
            try:
                link, client = self._connect()
            except (UserError, OSError) as err:
                log.debug("reconnect failed: %s", err)
                continue
            self.result.reconnects += 1
            self._mode = ""
            back = time.monotonic()
            writer.event(f"link back after {back - t_lost:.1f} s (board mode "
                         f"{client.info.mode})", back - self.t0)
            if cfg.arm and cfg.rearm:
                self.start.owe("START (ACK) after reconnect")
            self.status(f"link back after {back - t_lost:.1f} s")
            reader = _Reader(link, client.reader, self.cfg.link_slice)
            reader.start()
            self._cur = (link, client, reader)
            return link, client, reader
        self.result.ended_by = self.stop_requested or "duration"
        self._cur = (None, None, None)
        return None, None, None

    def _finish(self, link, client, writer, source) -> None:
        if link is not None and client is not None:
            # Collect the telemetry still in flight, then STOP: the robot never drives on.
            end = time.monotonic() + self.cfg.final_wait
            while self.rows.waiting and time.monotonic() < end:
                try:
                    for fr in client.receive(self.cfg.final_slice):
                        if fr.name == "TELEMETRY":
                            self._telemetry(fr.fields, time.monotonic(), fr.compact)
                except LinkLost:
                    break
            self._poll_mode(client, writer)
            try:
                client.stop()
                self.result.stop_acked = True
            except (UserError, OSError) as exc:
                self.warn(f"STOP not confirmed: {exc}")
        log_error = None
        if writer is not None:
            try:
                self._flush_rows(writer, force_before=float("inf"))
                writer.event("STOP (ACK)" if self.result.stop_acked else "STOP not acknowledged")
                writer.event(f"end: {self.result.ended_by or 'error'}")
            except UserError as exc:  # the log's disk failed: the robot is stopped regardless
                log_error = exc
            finally:
                writer.close()
        try:
            source.close()
        finally:
            if link is not None:
                link.close()
        self.result.final_mode = self._mode
        self.result.heading_check.update(self.heading.summary())
        self.result.latency_ms = percentiles(self.rows.latencies)
        self.result.send_jitter_ms = send_jitter(self.health.sends)
        failed = writer.failed if writer is not None else None
        if (log_error or failed) is not None and sys.exc_info()[1] is None:
            raise log_error or failed

    def _poll_mode(self, client: BoardClient, writer) -> None:
        """Ask the board its mode before STOP: invalid poses get no telemetry, so a board that
        went SAFE during a dropout would otherwise be reported in its last telemetered mode."""
        try:
            mode = client.get_info().mode
        except (UserError, OSError):
            return  # no answer: STOP follows regardless, and says whether it was heard
        if mode != self._mode:
            if writer is not None and self._mode:
                try:
                    writer.event(f"mode {self._mode} -> {mode} (polled at the end)")
                except UserError:
                    pass  # the disk failed: reported by _finish
            self._mode = mode
            if mode not in self.result.modes_seen:
                self.result.modes_seen.append(mode)

    def _drain_stopped(self, reader: _Reader) -> None:
        """Telemetry the reader queued before it stopped (the loop ended between drains)."""
        while True:
            try:
                t_recv, item = reader.frames.get_nowait()
            except queue.Empty:
                return
            if not isinstance(item, LinkLost) and item.name == "TELEMETRY":
                self._telemetry(item.fields, t_recv, item.compact)

