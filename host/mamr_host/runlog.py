"""Run logs: one run, the same columns for simulated and real runs, in files the lab's tools read.

CSV (the default), version 2: three files side by side, each readable by any CSV tool as is::

    park1.csv          t,x,y,theta,ctrl_mode,brake1,brake2,drive,F,seq,...   <- header on line 1
                       0.01,-0.2,0.6,0,ALIGN,0,1,4,0.31,1,...                <- one row per sample
    park1.meta.json    {"mamr-run-log": 2, "start_time_unix_ns": ..., "columns": {"t": {"unit":
                       "s", "type": "float"}, ...}, "firmware": ..., "command": ..., ...}
    park1.events.csv   t,level,event                                         <- START, link lost,
                       0.02,info,START (ACK)                                    mode changes, ...

Why not the ``# key: value`` header of version 1: PlotJuggler takes line 1 as the column names
and has no way to skip comment lines (it refused to add one, PlotJuggler issues #734, #850),
``pandas.read_csv`` needs ``comment="#"`` (which then also cuts any cell holding a ``#``), and
spreadsheets show the lines as data. With the header on line 1 every tool opens the file as is;
the metadata (a JSON document, which nests) sits next to it, and events, which have no pose,
sit in their own file so that no sample row has blank cells for them: integer columns stay
integer (``brake1``, ``seq``, ... read as int64 in pandas; a stream row whose pose got no
telemetry is the one case with blanks, flagged ``telemetry`` = 0, see :data:`COLUMN_INFO`). Time never goes backwards in
either file: sample rows are in send order, and an event is never stamped before the event
before it. The state column is ``ctrl_mode`` in files (``mode`` would shadow
``DataFrame.mode`` in pandas); :func:`read_run_log` returns it as ``mode``. Version-1 logs
(``#`` header, events inline, ``mode``) are still read, and ``mamr-host log convert`` upgrades
them.

Units and types of every column are in the metadata's ``columns`` (from :data:`COLUMN_INFO`),
for simulated and streamed runs alike: t s from the start of the run, x y m, theta deg, drive N,
F the fuzzy output in its own units; ``start_time_unix_ns`` is the wall clock at t = 0.

Every line is flushed to the OS as it is written, so a crash or a kill loses at most the line
being written; the reader ignores a truncated last line.

MCAP (``.mcap``; needs the ``mcap`` package, extra ``mamr[mcap]``), for Foxglove and
PlotJuggler, timestamps on the wall clock (``start_time_unix_ns`` + t):

* ``/mamr/pose`` ``foxglove.PoseInFrame`` (frame ``world``) and ``/tf`` ``foxglove.FrameTransform``
  (``world`` -> ``mamr``): the robot in Foxglove's 3D panel;
* ``/mamr/run`` ``mamr.RunRow``: every column of a row (this module's JSON schema, typed);
* ``/mamr/event`` ``foxglove.Log``: the events, with a level;
* a metadata record ``mamr``: the metadata, each value JSON-encoded.

The format is the file's extension, always (a ``fmt`` that contradicts it is refused). MCAP is
written in chunks with the index and summary at the end: the header, schemas, channels and
metadata are flushed at once, then a chunk at least every ``MCAP_FLUSH_S`` s and at every event.
A run killed mid-way (SIGKILL, power) leaves no summary; :func:`read_run_log` then reads the file
front to back and recovers every flushed chunk, reporting what it did in ``meta["recovered"]``.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from .errors import UserError
from .wire import CORE_COUNTERS

#: In-memory names of the fixed columns (what :func:`read_run_log` returns, in this order).
BASE_COLUMNS = ("t", "x", "y", "theta", "mode", "brake1", "brake2", "drive", "F")
#: Names that differ in files: ``mode`` would shadow ``pandas.DataFrame.mode``.
FILE_NAMES = {"mode": "ctrl_mode"}
#: Columns renamed since: read from older logs under their new name.
RENAMED = {"lut_f_raw": "law_out_raw"}  # TELEMETRY's law output before the control-law seam
_MEMORY_NAMES = {**{v: k for k, v in FILE_NAMES.items()}, **RENAMED}
#: Columns read back as text even when every cell is blank (all others are numbers).
TEXT_COLUMNS = ("mode", "event", "reason")
LOG_VERSION = 2
FORMATS = ("csv", "mcap")
EVENT_COLUMNS = ("t", "level", "event")
LEVELS = ("debug", "info", "warning", "error")
_FSYNC_EVERY = 1.0  # s between fsyncs: per-line flush guards crashes, fsync power loss
#: s between MCAP chunk flushes: the most a killed MCAP run can lose.
MCAP_FLUSH_S = 0.25

#: (type, unit, meaning) of every column a mamr tool writes; other columns are float, no unit.
#: Integer columns are blank only where a stream row's pose got no telemetry (invalid pose, or
#: ``reason`` = ``no telemetry``); the stream's ``telemetry`` column says which rows those are
#: (0/1, never blank). ``mamr_host.api.log_frame`` reads them as pandas ``Int64``.
COLUMN_INFO = {
    "t": ("float", "s", "time from the start of the run (host clock; send time of the pose)"),
    "x": ("float", "m", "x of the robot's centre G, world frame"),
    "y": ("float", "m", "y of G, world frame"),
    "theta": ("float", "deg", "heading, CCW from world x"),
    "mode": ("str", "", "firmware mode (MODE enum name)"),
    "brake1": ("int", "0/1", "brake 1 (left, +y_r) commanded on"),
    "brake2": ("int", "0/1", "brake 2 (right, -y_r) commanded on"),
    "drive": ("float", "N", "drive force command"),
    "F": ("float", "1", "fuzzy output, output units of the spec"),
    "seq": ("int", "", "POSE frame sequence number"),
    "valid": ("int", "0/1", "the pose was valid"),
    "telemetry": ("int", "0/1", "the row holds the TELEMETRY that answered its pose; 0: no "
                  "control step ran (invalid pose) or its telemetry never came, and the "
                  "telemetry cells are blank"),
    "full_telemetry": ("int", "0/1", "the TELEMETRY was the full one, its counters, faults, "
                       "halt_reason and attempts sent with this step; 0: a TELEMETRY_COMPACT, "
                       "whose counters are those of the last full one (blank where telemetry is "
                       "0)"),
    "reason": ("str", "", "why a pose was invalid or has no telemetry"),
    "t_capture": ("float", "s", "capture time on the source's clock"),
    "t_host_send": ("float", "s", "host monotonic clock at send"),
    "t_host_recv": ("float", "s", "host monotonic clock at telemetry receipt"),
    "latency_ms": ("float", "ms", "POSE sent -> TELEMETRY received"),
    "e_x": ("float", "m", "goal-frame error x"),
    "e_y": ("float", "m", "goal-frame error y"),
    "e_theta": ("float", "deg", "goal-frame heading error"),
    "de_theta": ("float", "deg/s", "filtered heading-error rate"),
    "law_out_raw": ("int", "raw", "control law output as sent: the fuzzy F as the table's "
                    "integer, or the SMC surface in BAM (older logs: lut_f_raw)"),
    "compute_us": ("int", "us", "control step time on the board"),
    **{k: ("int", "count", f"board counter {k}") for k in CORE_COUNTERS},
}


def file_name(column: str) -> str:
    return FILE_NAMES.get(column, column)


def memory_name(column: str) -> str:
    return _MEMORY_NAMES.get(column, column)


def sidecars(path: str | Path) -> tuple[Path, Path]:
    """(metadata JSON, events CSV) of a CSV log: ``NAME.meta.json``, ``NAME.events.csv``."""
    p = Path(path)
    return p.with_name(p.stem + ".meta.json"), p.with_name(p.stem + ".events.csv")


def columns_info(columns) -> dict:
    """The metadata's ``columns``: file name -> {"type", "unit", "meaning"}."""
    out = {}
    for c in columns:
        typ, unit, meaning = COLUMN_INFO.get(c, ("float", "", ""))
        out[file_name(c)] = {"type": typ, "unit": unit, "meaning": meaning}
    return out


def is_run_log_header(header) -> bool:
    """Whether a CSV header row is a run log's (version 1 or 2)."""
    names = tuple(memory_name(h) for h in header[:len(BASE_COLUMNS)])
    return names == BASE_COLUMNS


def event_level(text: str) -> str:
    """The level an event's text implies (what Foxglove's log panel filters on)."""
    low = text.lower()
    if low.startswith("warning") or "not acknowledged" in low or "refused" in low:
        return "warning"
    if low.startswith(("error", "link lost", "gave up")) or "fault" in low:
        return "error"
    return "info"


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else format(v, ".12g")
    if isinstance(v, (np.floating, np.integer)):
        return _cell(v.item())
    return str(v)


def _typed(column: str, v):
    """A value as its column's type (an integral float in an int column becomes an int), so
    that integer columns are written as integers whatever produced them."""
    if v is None:
        return None
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    typ = COLUMN_INFO.get(column, ("float",))[0]
    if typ == "int" and isinstance(v, (float, bool)):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return int(v) if float(v).is_integer() else v
    return v


class RunLogWriter:
    """Writes one run log; use as a context manager so it is closed on any exit.

    ``start_unix_ns``: wall clock at t = 0 (default: now; ``log convert`` passes the source
    log's). ``fmt``: must agree with the file's extension when given.
    """

    def __init__(self, path: str | Path, metadata: dict, extra_columns: list[str] = (),
                 fmt: str | None = None, start_unix_ns: int | None = None) -> None:
        self.path = Path(path)
        by_suffix = "mcap" if self.path.suffix.lower() == ".mcap" else "csv"
        if fmt is not None and fmt not in FORMATS:
            raise UserError(f"log format: expected one of {', '.join(FORMATS)}, found {fmt!r}")
        if fmt is not None and fmt != by_suffix:
            raise UserError(f"run log {self.path}: the format is the extension: {fmt} needs "
                            f"a .{fmt} file, found {self.path.suffix or 'no extension'!r}")
        self.fmt = by_suffix
        extra = [c for c in extra_columns if c not in BASE_COLUMNS and c != "event"]
        self.columns = list(BASE_COLUMNS) + extra
        self.start_unix_ns = int(time.time_ns() if start_unix_ns is None else start_unix_ns)
        own = ("mamr-run-log", "start_time_unix_ns", "start_time_utc", "columns")
        start_s, start_ms = divmod(self.start_unix_ns // 1_000_000, 1000)
        self.metadata = {"mamr-run-log": LOG_VERSION,
                         **{k: v for k, v in metadata.items() if k not in own},
                         "start_time_unix_ns": self.start_unix_ns,
                         "start_time_utc": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(start_s))
                         + f".{start_ms:03d}Z",
                         "columns": columns_info(self.columns)}
        self.rows = 0
        self._last_t = 0.0
        self._last_event_t = -math.inf
        self._last_sync = time.monotonic()
        self._closed = False
        self._failed: UserError | None = None
        if self.fmt == "mcap":
            try:
                from mcap.writer import Writer  # noqa: F401 - checked before any file exists
            except ImportError:
                raise UserError(f"run log {self.path}: MCAP needs the mcap package: pip install "
                                f"'mamr[mcap]' (or log to a .csv)") from None
        self._files: list = []
        try:
            if self.path.parent != Path(""):
                self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.fmt == "csv":
                self._fh = self._open(self.path)
                self._ev = self._open(sidecars(self.path)[1])
            else:
                self._fh = open(self.path, "wb")  # noqa: SIM115 - kept open for the run
                self._files.append(self._fh)
        except OSError as exc:
            self._close_files()
            raise UserError(f"run log {self.path}: cannot create ({exc.strerror})") from None
        try:
            if self.fmt == "csv":
                self._start_csv()
            else:
                self._start_mcap()
        except OSError as exc:
            self._fail(exc)
            self._closed = True
            self._close_files()
            raise self._failed from None

    @property
    def failed(self) -> UserError | None:
        """The first write failure (disk full, ...), or None while every write has succeeded."""
        return self._failed

    def _open(self, path: Path):
        fh = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115 - kept open for the run
        self._files.append(fh)
        return fh

    def _close_files(self) -> None:
        for fh in self._files:
            try:
                fh.close()
            except OSError:
                pass  # the unwritable tail is still buffered; _failed says so

    def _fail(self, exc: OSError) -> UserError:
        """Remember the first write failure (disk full, ...) as the one error to report."""
        if self._failed is None:
            why = "disk full" if exc.errno == errno.ENOSPC else "cannot write"
            self._failed = UserError(f"run log {self.path}: {why} ({exc.strerror or exc}); the "
                                     f"rows written before are intact")
        return self._failed

    # --- CSV ----------------------------------------------------------------------------------
    def _start_csv(self) -> None:
        meta_path = sidecars(self.path)[0]
        text = json.dumps(self.metadata, indent=1, default=str) + "\n"
        tmp = meta_path.with_name(meta_path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, meta_path)  # whole or absent, never half a JSON document
        self._csv = csv.writer(self._fh, lineterminator="\n")
        self._csv.writerow([file_name(c) for c in self.columns])
        self._fh.flush()
        self._ev_csv = csv.writer(self._ev, lineterminator="\n")
        self._ev_csv.writerow(EVENT_COLUMNS)
        self._ev.flush()

    # --- MCAP ---------------------------------------------------------------------------------
    def _start_mcap(self) -> None:
        from mcap.writer import Writer

        from . import mcap_schemas as S

        self._mcap = Writer(self._fh)
        self._mcap.start(profile="", library="mamr")
        reg = self._mcap.register_schema
        row_schema = reg(name="mamr.RunRow", encoding="jsonschema",
                         data=json.dumps(S.run_row_schema(self.columns)).encode())
        pose_schema = reg(name="foxglove.PoseInFrame", encoding="jsonschema",
                          data=json.dumps(S.POSE_IN_FRAME).encode())
        tf_schema = reg(name="foxglove.FrameTransform", encoding="jsonschema",
                        data=json.dumps(S.FRAME_TRANSFORM).encode())
        log_schema = reg(name="foxglove.Log", encoding="jsonschema",
                         data=json.dumps(S.LOG).encode())
        chan = self._mcap.register_channel
        self._chan = chan("/mamr/run", "json", row_schema)
        self._pose_chan = chan("/mamr/pose", "json", pose_schema)
        self._tf_chan = chan("/tf", "json", tf_schema)
        self._ev_chan = chan("/mamr/event", "json", log_schema)
        self._seq = 0
        self._mcap.add_metadata("mamr", {k: json.dumps(v, default=str)
                                         for k, v in self.metadata.items()})
        self._mcap.flush()  # header, schemas and metadata on disk before the first row
        self._last_flush = time.monotonic()

    def _ns(self, t: float) -> int:
        return self.start_unix_ns + max(0, round(t * 1e9))

    def _mcap_write(self, channel: int, ns: int, obj: dict) -> None:
        self._mcap.add_message(channel, log_time=ns, publish_time=ns,
                               data=json.dumps(obj, default=str).encode(), sequence=self._seq)
        self._seq += 1

    def _mcap_row(self, row: dict) -> None:
        from . import mcap_schemas as S

        t = row.get("t")
        ns = self._ns(self._last_t if t is None else float(t))
        clean = {file_name(k): (None if isinstance(v, float) and math.isnan(v) else v)
                 for k, v in row.items()}
        self._mcap_write(self._chan, ns, clean)
        pose = S.pose_of(row, ns)
        if pose is not None:
            self._mcap_write(self._pose_chan, ns, pose[0])
            self._mcap_write(self._tf_chan, ns, pose[1])

    # --- rows ---------------------------------------------------------------------------------
    def write_row(self, row: dict) -> None:
        """One sample row; keys are column names (unknown keys are an error), missing ones
        blank. A row holding only ``t`` and ``event`` is an event (as :meth:`event`)."""
        if "event" in row:
            if set(row) - {"t", "event"}:
                raise ValueError("run log: an event row holds only t and event")
            self.event(str(row["event"]), row.get("t"))
            return
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            raise ValueError(f"run log: unknown column(s) {unknown}; columns are {self.columns}")
        if self._failed is not None:  # a failed disk gets no half lines after the first
            raise self._failed
        row = {k: _typed(k, v) for k, v in row.items()}
        try:
            if self.fmt == "csv":
                self._csv.writerow([_cell(row.get(c)) for c in self.columns])
                self._flush(self._fh)
            else:
                self._mcap_row(row)
                self._mcap_flush(False)
        except OSError as exc:
            raise self._fail(exc) from None
        if row.get("t") is not None:
            self._last_t = float(row["t"])
        self.rows += 1

    def _flush(self, fh) -> None:
        fh.flush()
        now = time.monotonic()
        if now - self._last_sync > _FSYNC_EVERY:
            os.fsync(fh.fileno())
            self._last_sync = now

    def _mcap_flush(self, now_: bool) -> None:
        now = time.monotonic()
        if now_ or now - self._last_flush >= MCAP_FLUSH_S:
            self._mcap.flush()  # closes the chunk: what a kill can no longer lose
            self._last_flush = now

    def event(self, text: str, t: float | None = None, level: str | None = None) -> None:
        """An event at ``t`` s (default: the last row's time), never before the previous event
        (events come from several clocks: a receive time, a send time)."""
        if self._failed is not None:
            raise self._failed
        level = level or event_level(text)
        if level not in LEVELS:
            raise ValueError(f"run log: event level must be one of {LEVELS}, found {level!r}")
        t = self._last_t if t is None or not math.isfinite(float(t)) else float(t)
        t = max(t, self._last_event_t)
        self._last_event_t = t
        try:
            if self.fmt == "csv":
                self._ev_csv.writerow([_cell(t), level, text])
                self._flush(self._ev)
            else:
                from . import mcap_schemas as S

                ns = self._ns(t)
                self._mcap_write(self._ev_chan, ns, S.log_message(ns, level, text))
                self._mcap_flush(True)
        except OSError as exc:
            raise self._fail(exc) from None

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self.fmt == "mcap" and self._failed is None:
                self._mcap.finish()
            for fh in self._files:
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            self._fail(exc)
        finally:
            self._close_files()

    def __enter__(self) -> RunLogWriter:  # noqa: PYI034 - Self needs Python 3.11
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- reading ------------------------------------------------------------------------------------

def _number_cells(cells: list[str], name: str, where) -> np.ndarray:
    values = []
    for k, c in enumerate(cells):
        try:
            values.append(float(c) if c != "" else math.nan)
        except (TypeError, ValueError):
            raise UserError(f"{where(k)}, column {file_name(name)}: expected a number, found "
                            f"{c!r}") from None
    return np.array(values, dtype=float)


def _columns_to_arrays(columns: list[str], records: list[list[str]],
                       where=lambda k: f"row {k + 1}") -> dict[str, np.ndarray]:
    """Columns as arrays; a non-number in a fixed numeric column is a UserError naming the
    row (``where(k)``), the column and the cell. Extra columns may hold text."""
    out: dict[str, np.ndarray] = {}
    for i, name in enumerate(columns):
        cells = [r[i] if i < len(r) else "" for r in records]
        if name in BASE_COLUMNS and name not in TEXT_COLUMNS:
            out[name] = _number_cells(cells, name, where)
            continue
        try:
            out[name] = np.array([float(c) if c != "" else math.nan for c in cells], dtype=float)
        except (TypeError, ValueError):
            out[name] = np.array(cells, dtype=object)
    for name in TEXT_COLUMNS:
        if name in out and out[name].dtype != object:
            out[name] = np.array(["" if math.isnan(v) else str(v) for v in out[name]],
                                 dtype=object)
    return out


def read_run_log(path: str | Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(metadata, columns) of a CSV or MCAP run log (either version); columns map in-memory
    names (``mode``, not ``ctrl_mode``) to numpy arrays.

    Numeric columns are float arrays (blank cells are NaN), ``mode`` and ``event`` are object
    arrays of strings. Events are merged in as rows whose ``event`` is not empty (in time
    order, after the samples of the same time): :func:`data_rows` and :func:`events` split
    them. A truncated last line (the writer was killed mid-line) is dropped.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"run log {p} not found")
    if p.suffix.lower() == ".mcap":
        return _read_mcap(p)
    text = _read_text(p)
    meta: dict = {}
    lines = text.split("\n")
    complete = text.endswith("\n")
    body_start = 0
    for i, line in enumerate(lines):  # version 1: "# key: value" lines before the header
        if not line.startswith("#"):
            body_start = i
            break
        key, sep, value = line[1:].partition(":")
        if sep:
            try:
                meta[key.strip()] = json.loads(value.strip())
            except json.JSONDecodeError:
                meta[key.strip()] = value.strip()
    else:
        body_start = len(lines)
    body = lines[body_start:]
    if not complete and body:
        body = body[:-1]  # the writer died inside this line
    numbered = [(body_start + 1 + n, r) for n, r in
                enumerate(csv.reader(io.StringIO("\n".join(body)))) if r]
    expected = ",".join(file_name(c) for c in BASE_COLUMNS)
    if not numbered:
        raise UserError(f"run log {p}: no header row (expected {expected},...)")
    header = numbered[0][1]
    if not is_run_log_header(header):
        raise UserError(f"run log {p}: header starts {','.join(header[:len(BASE_COLUMNS)])}; "
                        f"expected {expected} (or {','.join(BASE_COLUMNS)})")
    header = [memory_name(h) for h in header]
    lines_of = [n for n, _r in numbered[1:]]
    rows = _columns_to_arrays(header, [r for _n, r in numbered[1:]],
                              where=lambda k: f"run log {p}, line {lines_of[k]}")
    meta_path, events_path = sidecars(p)
    if body_start == 0 and meta_path.is_file():
        try:
            meta = json.loads(_read_text(meta_path))
        except json.JSONDecodeError as exc:
            raise UserError(f"run log metadata {meta_path}: not JSON ({exc.msg} at line "
                            f"{exc.lineno})") from None
    if body_start == 0 and events_path.is_file():
        rows = _merge_events(rows, _read_events(events_path))
    return meta, rows


def _read_text(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise UserError(f"run log {p}: cannot read ({exc.strerror})") from None


def _read_events(p: Path) -> list[tuple[float, str, str]]:
    """(t, level, text) of an events sidecar; a torn last line is dropped."""
    text = _read_text(p)
    lines = text.split("\n")
    if not text.endswith("\n"):
        lines = lines[:-1]
    records = [r for r in csv.reader(io.StringIO("\n".join(lines))) if r]
    if not records or tuple(records[0]) != EVENT_COLUMNS:
        raise UserError(f"run log events {p}: expected the header {','.join(EVENT_COLUMNS)}, "
                        f"found {','.join(records[0]) if records else 'nothing'}")
    out = []
    for n, r in enumerate(records[1:], start=2):
        try:
            out.append((float(r[0]), r[1], r[2]))
        except (ValueError, IndexError):
            raise UserError(f"run log events {p}, line {n}: expected t,level,event, found "
                            f"{','.join(r)!r}") from None
    return out


def _merge_events(rows: dict[str, np.ndarray], evs: list[tuple[float, str, str]]
                  ) -> dict[str, np.ndarray]:
    """Sample rows and events in one time order (an event after the samples of its time)."""
    n, m = len(rows["t"]), len(evs)
    if "event" not in rows:
        rows["event"] = np.array([""] * n, dtype=object)
    if not m:
        return rows
    out = {}
    for k, v in rows.items():
        if k == "t":
            add = np.array([e[0] for e in evs], dtype=float)
        elif k == "event":
            add = np.array([e[2] for e in evs], dtype=object)
        elif v.dtype == object:
            add = np.array([""] * m, dtype=object)
        else:
            add = np.full(m, math.nan)
        out[k] = np.concatenate([v, add])
    order = np.lexsort((np.r_[np.zeros(n), np.ones(m)], out["t"]))
    return {k: v[order] for k, v in out.items()}


def _read_mcap(p: Path) -> tuple[dict, dict[str, np.ndarray]]:
    try:
        from mcap.reader import make_reader  # noqa: F401 - the package is needed below
    except ImportError:
        raise UserError("reading an MCAP log needs the mcap package: pip install 'mamr[mcap]'") \
            from None
    meta, dicts, evs, complete = _scan_mcap(p)
    if not complete:
        if not dicts and not meta:
            raise UserError(f"run log {p}: not an MCAP file, or cut off before its first "
                            f"flush (no rows to recover)")
        t_last = next((d.get("t") for d in reversed(dicts) if d.get("t") is not None), None)
        meta["recovered"] = (f"{p} was not closed (run killed?): recovered {len(dicts)} "
                             f"messages up to t = {t_last if t_last is not None else '-'} s; "
                             f"at most the last {MCAP_FLUSH_S:g} s are lost")
    columns = list(BASE_COLUMNS)
    for d in dicts:
        columns += [k for k in d if k not in columns]
    columns = [c for c in columns if c != "event"]
    records = [[_cell(d.get(c)) for c in columns] for d in dicts]
    rows = _columns_to_arrays(columns, records, where=lambda k: f"run log {p}, message {k + 1}")
    return meta, _merge_events(rows, evs)


def _scan_mcap(p: Path):
    """(metadata, row dicts, events, complete) from a front-to-back read of an MCAP file.

    A linear read needs no summary, so it works on a file whose writer was killed; it stops at
    the first record that is cut off or corrupt. ``complete``: the footer was reached. Rows
    come from ``/mamr/run``, events from ``/mamr/event`` (version 1: ``{"t", "event"}``;
    version 2: ``foxglove.Log``, timed by its log time from ``start_time_unix_ns``).
    """
    from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader, breakup_chunk

    meta: dict = {}
    topics: dict[int, str] = {}
    messages: list = []
    complete = False

    def take(record) -> None:
        if isinstance(record, Channel):
            topics[record.id] = record.topic
        elif isinstance(record, Message):
            messages.append(record)

    try:
        with open(p, "rb") as fh:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Chunk):
                    for r in breakup_chunk(record):
                        take(r)
                elif isinstance(record, Metadata) and record.name == "mamr":
                    meta = {k: _json_or_text(v) for k, v in record.metadata.items()}
                elif isinstance(record, (DataEnd, Footer)):
                    complete = True
                else:
                    take(record)
    except OSError as exc:
        raise UserError(f"run log {p}: cannot read ({exc.strerror})") from None
    except Exception:  # noqa: BLE001 - cut off or corrupt here (any decoder's error): keep
        pass  # what came before
    start = meta.get("start_time_unix_ns")
    dicts, evs = [], []
    for m in messages:
        topic = topics.get(m.channel_id, "/mamr/run")
        if topic not in ("/mamr/run", "/mamr/event"):
            continue
        try:
            d = json.loads(m.data)
        except (UnicodeDecodeError, json.JSONDecodeError):
            continue
        if not isinstance(d, dict):
            continue
        if topic == "/mamr/event" or set(d) <= {"t", "event"}:
            if "message" in d:  # foxglove.Log
                t = (m.log_time - start) / 1e9 if isinstance(start, int) else 0.0
                evs.append((t, _level_name(d.get("level")), str(d["message"])))
            elif "event" in d:
                evs.append((float(d.get("t") or 0.0), "info", str(d["event"])))
            continue
        dicts.append({memory_name(k): v for k, v in d.items()})
    return meta, dicts, evs, complete


def _level_name(level) -> str:
    from .mcap_schemas import LEVEL_NAMES

    return LEVEL_NAMES.get(level, "info")


def _json_or_text(v: str):
    try:
        return json.loads(v)
    except json.JSONDecodeError:
        return v


def data_rows(rows: dict[str, np.ndarray]) -> np.ndarray:
    """Boolean mask of the rows that are samples (not event rows)."""
    if "event" not in rows:
        return np.ones(len(rows["t"]), dtype=bool)
    return np.array([e == "" for e in rows["event"]], dtype=bool)


def sample_rows(rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every column of ``rows`` with the event rows left out (the samples)."""
    keep = data_rows(rows)
    return {k: np.asarray(v)[keep] for k, v in rows.items()}


def events(rows: dict[str, np.ndarray]) -> list[tuple[float, str]]:
    """(t, text) of every event row."""
    if "event" not in rows:
        return []
    return [(float(t), e) for t, e in zip(rows["t"], rows["event"]) if e]
