"""Run logs: one file per run, the same columns for simulated and real runs.

CSV layout (the default)::

    # mamr-run-log: 1
    # firmware: {"fw_version": "1.0", ...}        <- metadata, one "# key: JSON value" per line
    # command: "mamr-host stream --port ..."
    t,x,y,theta,mode,brake1,brake2,drive,F,seq,valid,...   <- header row
    0.01,-0.2,0.6,0.0,ALIGN,0,1,4.0,0.31,1,1,...

Units of the fixed columns: t s (from the start of the run), x y m, theta deg, mode the
firmware's mode name, brake1 brake2 0/1, drive N, F the fuzzy output in its own units. Extra
columns follow, named by the writer. An event (START sent, link lost, ...) is a row whose
``event`` column holds the text and whose other columns are blank.

Every line is flushed to the OS as it is written, so a crash or a kill loses at most the line
being written; the reader ignores a truncated last line. With ``fmt="mcap"`` (needs the ``mcap``
package, extra ``mamr[mcap]``) rows go to an MCAP file as JSON messages on topic ``/mamr/run``
(events on ``/mamr/event``, metadata as an MCAP metadata record) for Foxglove and PlotJuggler.
MCAP is written in chunks with the index and summary at the end: the header, schemas, channels
and metadata are flushed at once, then a chunk at least every ``MCAP_FLUSH_S`` s and at every
event. A run killed mid-way (SIGKILL, power) leaves no summary; :func:`read_run_log` then reads
the file front to back and recovers every flushed chunk, reporting what it did in
``meta["recovered"]`` (rows after the last flush, at most ``MCAP_FLUSH_S`` s, are lost).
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

BASE_COLUMNS = ("t", "x", "y", "theta", "mode", "brake1", "brake2", "drive", "F")
#: Columns read back as text even when every cell is blank (all others are numbers).
TEXT_COLUMNS = ("mode", "event", "reason")
LOG_VERSION = 1
FORMATS = ("csv", "mcap")
_FSYNC_EVERY = 1.0  # s between fsyncs: per-line flush guards crashes, fsync power loss
#: s between MCAP chunk flushes: the most a killed MCAP run can lose.
MCAP_FLUSH_S = 0.25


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


class RunLogWriter:
    """Writes one run log; use as a context manager so it is closed on any exit."""

    def __init__(self, path: str | Path, metadata: dict, extra_columns: list[str] = (),
                 fmt: str | None = None) -> None:
        self.path = Path(path)
        self.fmt = fmt or ("mcap" if self.path.suffix == ".mcap" else "csv")
        if self.fmt not in FORMATS:
            raise UserError(f"log format: expected one of {', '.join(FORMATS)}, found {fmt!r}")
        extra = [c for c in extra_columns if c not in BASE_COLUMNS]
        if "event" not in extra:
            extra.append("event")
        self.columns = list(BASE_COLUMNS) + extra
        self.metadata = {"mamr-run-log": LOG_VERSION, **metadata}
        self.rows = 0
        self._last_t = 0.0
        self._last_sync = time.monotonic()
        self._closed = False
        try:
            if self.path.parent != Path(""):
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w" if self.fmt == "csv" else "wb",  # noqa: SIM115 - kept open for the run
                            **({"newline": "", "encoding": "utf-8"} if self.fmt == "csv" else {}))
        except OSError as exc:
            raise UserError(f"run log {self.path}: cannot create ({exc.strerror})") from None
        self._failed: UserError | None = None
        try:
            if self.fmt == "csv":
                self._start_csv()
            else:
                self._start_mcap()
        except OSError as exc:
            self._fail(exc)
            self._closed = True
            try:
                self._fh.close()
            except OSError:
                pass  # the unwritable header is still buffered; nothing more to save
            raise self._failed from None

    def _fail(self, exc: OSError) -> UserError:
        """Remember the first write failure (disk full, ...) as the one error to report."""
        if self._failed is None:
            why = "disk full" if exc.errno == errno.ENOSPC else "cannot write"
            self._failed = UserError(f"run log {self.path}: {why} ({exc.strerror or exc}); the "
                                     f"rows written before are intact")
        return self._failed

    # --- CSV ----------------------------------------------------------------------------------
    def _start_csv(self) -> None:
        for key, value in self.metadata.items():
            if "\n" in key or ":" in key:
                raise UserError(f"run log metadata key {key!r} must not contain ':' or newlines")
            self._fh.write(f"# {key}: {json.dumps(value, default=str)}\n")
        self._csv = csv.writer(self._fh, lineterminator="\n")
        self._csv.writerow(self.columns)
        self._fh.flush()

    # --- MCAP ---------------------------------------------------------------------------------
    def _start_mcap(self) -> None:
        try:
            from mcap.writer import Writer
        except ImportError:
            self._fh.close()
            raise UserError("--log-format mcap needs the mcap package: pip install 'mamr[mcap]'") \
                from None
        self._mcap = Writer(self._fh)
        self._mcap.start(profile="", library="mamr")
        props = {c: ({"type": "string"} if c in TEXT_COLUMNS else {"type": "number"})
                 for c in self.columns}
        schema = self._mcap.register_schema(
            name="mamr.RunRow", encoding="jsonschema",
            data=json.dumps({"type": "object", "properties": props}).encode())
        self._chan = self._mcap.register_channel("/mamr/run", "json", schema)
        ev_schema = self._mcap.register_schema(
            name="mamr.Event", encoding="jsonschema",
            data=json.dumps({"type": "object", "properties": {
                "t": {"type": "number"}, "event": {"type": "string"}}}).encode())
        self._ev_chan = self._mcap.register_channel("/mamr/event", "json", ev_schema)
        self._mcap.add_metadata("mamr", {k: json.dumps(v, default=str)
                                         for k, v in self.metadata.items()})
        self._mcap.flush()  # header, schemas and metadata on disk before the first row
        self._last_flush = time.monotonic()

    def _mcap_write(self, channel: int, t: float, obj: dict) -> None:
        ns = max(0, round(t * 1e9))
        self._mcap.add_message(channel, log_time=ns, publish_time=ns,
                               data=json.dumps(obj, default=str).encode(), sequence=self.rows)

    # --- rows ---------------------------------------------------------------------------------
    def write_row(self, row: dict) -> None:
        """One row; keys are column names (unknown keys are an error), missing ones blank."""
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            raise ValueError(f"run log: unknown column(s) {unknown}; columns are {self.columns}")
        if self._failed is not None:  # a failed disk gets no half lines after the first
            raise self._failed
        if row.get("t") is not None:
            self._last_t = float(row["t"])
        try:
            self._write(row)
        except OSError as exc:
            raise self._fail(exc) from None
        self.rows += 1

    def _write(self, row: dict) -> None:
        if self.fmt == "csv":
            self._csv.writerow([_cell(row.get(c)) for c in self.columns])
            self._fh.flush()
            now = time.monotonic()
            if now - self._last_sync > _FSYNC_EVERY:
                os.fsync(self._fh.fileno())
                self._last_sync = now
        else:
            clean = {k: (None if isinstance(v, float) and math.isnan(v) else v)
                     for k, v in row.items()}
            is_event = set(row) <= {"t", "event"}
            self._mcap_write(self._ev_chan if is_event else self._chan, self._last_t, clean)
            now = time.monotonic()
            if is_event or now - self._last_flush >= MCAP_FLUSH_S:
                self._mcap.flush()  # closes the chunk: what a kill can no longer lose
                self._last_flush = now

    def event(self, text: str, t: float | None = None) -> None:
        """An event row (at ``t`` s, default the last row's time)."""
        self.write_row({"t": self._last_t if t is None else t, "event": text})

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self.fmt == "mcap" and self._failed is None:
                self._mcap.finish()
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            self._fail(exc)
        finally:
            try:
                self._fh.close()
            except OSError:
                pass  # the buffered tail could not be written: _failed already says so

    def __enter__(self) -> RunLogWriter:  # noqa: PYI034 - Self needs Python 3.11
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _number_cells(cells: list[str], name: str, where) -> np.ndarray:
    values = []
    for k, c in enumerate(cells):
        try:
            values.append(float(c) if c != "" else math.nan)
        except (TypeError, ValueError):
            raise UserError(f"{where(k)}, column {name}: expected a number, found {c!r}") \
                from None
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
    """(metadata, columns) of a CSV or MCAP run log; columns map names to numpy arrays.

    Numeric columns are float arrays (blank cells are NaN), ``mode`` and ``event`` are object
    arrays of strings. A truncated last line (the writer was killed mid-line) is dropped.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"run log {p} not found")
    if p.suffix == ".mcap":
        return _read_mcap(p)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise UserError(f"run log {p}: cannot read ({exc.strerror})") from None
    meta: dict = {}
    lines = text.split("\n")
    complete = text.endswith("\n")
    body_start = 0
    for i, line in enumerate(lines):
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
    if not numbered:
        raise UserError(f"run log {p}: no header row (expected {','.join(BASE_COLUMNS)},...)")
    header = numbered[0][1]
    if tuple(header[:len(BASE_COLUMNS)]) != BASE_COLUMNS:
        raise UserError(f"run log {p}: header starts {','.join(header[:len(BASE_COLUMNS)])}; "
                        f"expected {','.join(BASE_COLUMNS)}")
    lines_of = [n for n, _r in numbered[1:]]
    return meta, _columns_to_arrays(header, [r for _n, r in numbered[1:]],
                                    where=lambda k: f"run log {p}, line {lines_of[k]}")


def _read_mcap(p: Path) -> tuple[dict, dict[str, np.ndarray]]:
    try:
        from mcap.reader import make_reader
    except ImportError:
        raise UserError("reading an MCAP log needs the mcap package: pip install 'mamr[mcap]'") \
            from None
    meta, dicts, complete = _scan_mcap(p)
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
    records = [[_cell(d.get(c)) for c in columns] for d in dicts]
    return meta, _columns_to_arrays(columns, records,
                                    where=lambda k: f"run log {p}, message {k + 1}")


def _scan_mcap(p: Path) -> tuple[dict, list[dict], bool]:
    """(metadata, row dicts, complete) from a front-to-back read of an MCAP file.

    A linear read needs no summary, so it works on a file whose writer was killed; it stops at
    the first record that is cut off or corrupt. ``complete``: the footer was reached.
    """
    from mcap.records import Chunk, DataEnd, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader, breakup_chunk

    meta: dict = {}
    messages: list = []
    complete = False
    try:
        with open(p, "rb") as fh:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Chunk):
                    messages += [r for r in breakup_chunk(record) if isinstance(r, Message)]
                elif isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Metadata) and record.name == "mamr":
                    meta = {k: _json_or_text(v) for k, v in record.metadata.items()}
                elif isinstance(record, (DataEnd, Footer)):
                    complete = True
    except OSError as exc:
        raise UserError(f"run log {p}: cannot read ({exc.strerror})") from None
    except Exception:  # noqa: BLE001 - cut off or corrupt here (any decoder's error): keep
        pass  # what came before
    dicts = []
    for m in messages:
        try:
            d = json.loads(m.data)
        except (UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(d, dict):
            dicts.append(d)
    return meta, dicts, complete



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


def events(rows: dict[str, np.ndarray]) -> list[tuple[float, str]]:
    """(t, text) of every event row."""
    if "event" not in rows:
        return []
    return [(float(t), e) for t, e in zip(rows["t"], rows["event"]) if e]
