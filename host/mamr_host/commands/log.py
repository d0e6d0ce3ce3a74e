"""``mamr-host log``: what is in a run log, and the same log in the other format."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from mamr_codegen.validate import InputFile

from .. import validate as V
from ..errors import UserError
from ..wire import CORE_COUNTERS

EPILOG = """\
examples:
  mamr-host log info runs/park1.csv             metadata, duration, rate, modes, faults
  mamr-host log info runs/park1.mcap --json     the same as one JSON object
  mamr-host log convert runs/park1.csv runs/park1.mcap   for Foxglove (3D panel, log panel)
  mamr-host log convert runs/park1.mcap back.csv         and back
  mamr-host log convert old.csv new.csv         a version-1 log (# header) to version 2

formats: the extension decides (.csv: header on line 1, NAME.meta.json and NAME.events.csv
beside it; .mcap: Foxglove's schemas). Layout and columns: docs/streaming.md, "Run log".
"""

class _LogFile(InputFile):
    """An existing .csv or .mcap file (read as a run log by the command itself)."""

    kind = "run log"

    def example(self) -> str:
        """A value the check accepts (for tools that fill earlier positionals): an empty log
        made in the temporary folder on first use."""
        import tempfile

        path = Path(tempfile.gettempdir()) / "mamr-example-log.csv"
        if not path.is_file():
            path.write_text("t,x,y,theta,ctrl_mode,brake1,brake2,drive,F\n", encoding="utf-8")
        return str(path)


LOG_FILE = _LogFile(text=False, suffixes=(".csv", ".mcap"))


def register(sub) -> None:
    p = sub.add_parser("log", help="inspect or convert run logs (CSV <-> MCAP)",
                       description="Run logs of `mamr-host stream` and `mamr-host sim --log`: "
                       "summarise one, or write it in the other format.", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    s = p.add_subparsers(dest="log_command", metavar="ACTION")
    p.set_defaults(func=lambda _a: (p.print_help(), 2)[1])
    i = s.add_parser("info", help="metadata, duration, rates, modes and faults of a log",
                     description="Summarise a run log (CSV or MCAP, either version).",
                     epilog="example:\n  mamr-host log info runs/park1.csv",
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    i.add_argument("log", metavar="LOG", type=LOG_FILE, help="run log (.csv or .mcap)")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    i.set_defaults(func=run_info)
    c = s.add_parser("convert", help="rewrite a log as CSV or MCAP (by OUT's extension)",
                     description="Read a run log and write it again, in the format of OUT's "
                     "extension, keeping its metadata, rows, events and wall-clock start.",
                     epilog="examples:\n  mamr-host log convert park1.csv park1.mcap\n"
                     "  mamr-host log convert park1.mcap park1.csv",
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("src", metavar="LOG", type=LOG_FILE, help="run log to read (.csv or .mcap)")
    c.add_argument("out", metavar="OUT", type=V.output_file((".csv", ".mcap"), make_parents=True),
                   help="log to write (.csv or .mcap)")
    c.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    c.set_defaults(func=run_convert)


# --- info -----------------------------------------------------------------------------------

def _mode_spans(t: np.ndarray, modes: np.ndarray) -> list[dict]:
    """[{mode, from, to}] of consecutive runs of one mode (blank cells skipped)."""
    spans: list[dict] = []
    for ti, m in zip(t, modes):
        if not m:
            continue
        if spans and spans[-1]["mode"] == m:
            spans[-1]["to"] = float(ti)
        else:
            if spans:
                spans[-1]["to"] = float(ti)
            spans.append({"mode": str(m), "from": float(ti), "to": float(ti)})
    return spans


def summarise(path: str | Path) -> dict:
    """What ``log info`` prints, as a dict."""
    from ..runlog import event_level, events, read_run_log, sample_rows

    meta, rows = read_run_log(path)
    d = sample_rows(rows)
    t = d["t"][np.isfinite(d["t"])]
    dt = np.diff(t)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    spans = _mode_spans(d["t"], d["mode"])
    time_in: dict[str, float] = {}
    for s in spans:
        time_in[s["mode"]] = round(time_in.get(s["mode"], 0.0) + s["to"] - s["from"], 6)
    evs = events(rows)
    faults: dict = {}
    if "valid" in d:
        faults["invalid_poses"] = int(np.sum(d["valid"] == 0))
    if "reason" in d:
        faults["telemetry_lost"] = int(sum(1 for r in d["reason"] if r == "no telemetry"))
    counters = {}
    for k in CORE_COUNTERS:
        if k in d and np.isfinite(d[k]).any():
            v = d[k][np.isfinite(d[k])]
            if v.max() > v.min():
                counters[k] = int(v.max() - v.min())
    if counters:
        faults["counters_rose"] = counters
    if "SAFE" in time_in:
        faults["safe_entries"] = sum(1 for s in spans if s["mode"] == "SAFE")
    problems = [(round(te, 3), e) for te, e in evs if event_level(e) in ("warning", "error")]
    if problems:
        faults["warnings_and_errors"] = problems
    src = meta.get("source")
    return {
        "log": str(path), "format": "mcap" if Path(path).suffix.lower() == ".mcap" else "csv",
        "version": meta.get("mamr-run-log"), "source": src.get("kind") if isinstance(src, dict)
        else src or meta.get("kind"), "command": meta.get("command"),
        "start_time_utc": meta.get("start_time_utc") or meta.get("start_time"),
        "spec": meta.get("spec") or meta.get("spec_hash"), "rows": len(d["t"]),
        "events": len(evs), "duration_s": round(duration, 6),
        "rate_hz": round((len(t) - 1) / duration, 3) if duration > 0 else None,
        "median_dt_ms": round(float(np.median(dt)) * 1000, 3) if len(dt) else None,
        "max_dt_ms": round(float(dt.max()) * 1000, 3) if len(dt) else None,
        "time_backwards": int(np.sum(dt < 0)), "modes": [s["mode"] for s in spans],
        "time_in_mode_s": time_in, "final_mode": spans[-1]["mode"] if spans else None,
        "faults": faults, **({"recovered": meta["recovered"]} if "recovered" in meta else {}),
    }


def run_info(args) -> int:
    s = summarise(args.log)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['log']}: {s['format']} run log, version {s['version'] or '?'}; source "
          f"{s['source'] or '?'}; started {s['start_time_utc'] or 'unknown'}")
    if s["command"]:
        print(f"  command: {s['command']}")
    if s["spec"]:
        print(f"  spec: {s['spec']}")
    rate = "-" if s["rate_hz"] is None else f"{s['rate_hz']:.1f} Hz"
    print(f"  {s['rows']} rows, {s['events']} events over {s['duration_s']:.2f} s: {rate} "
          f"(median step {s['median_dt_ms']} ms, longest {s['max_dt_ms']} ms)"
          + (f"; time goes back {s['time_backwards']} times" if s["time_backwards"] else ""))
    if s["modes"]:
        print("  modes: " + " -> ".join(s["modes"]) + "   (" + ", ".join(
            f"{m} {v:.2f} s" for m, v in s["time_in_mode_s"].items()) + ")")
    f = s["faults"]
    parts = [f"{k.replace('_', ' ')} {v}" for k, v in f.items()
             if k not in ("warnings_and_errors", "counters_rose")]
    if "counters_rose" in f:
        parts.append("board counters rose: " + ", ".join(
            f"{k} +{v}" for k, v in f["counters_rose"].items()))
    print("  faults: " + ("; ".join(parts) if parts else "none"))
    for te, e in f.get("warnings_and_errors", [])[:10]:
        print(f"    t={te:.3f} s  {e}")
    if "recovered" in s:
        print(f"  {s['recovered']}")
    return 0


# --- convert --------------------------------------------------------------------------------

def _start_ns(meta: dict, src: Path, duration: float) -> int | None:
    """The wall clock at t = 0 of a log: recorded (version 2), its start_time text (version-1
    stream logs), else the file's modification time less the run (the writer's last write)."""
    ns = meta.get("start_time_unix_ns")
    if isinstance(ns, int):
        return ns
    text = meta.get("start_time")
    if isinstance(text, str):
        from datetime import datetime

        try:
            return int(datetime.strptime(text, "%Y-%m-%dT%H:%M:%S%z").timestamp() * 1e9)
        except ValueError:
            pass
    return int((src.stat().st_mtime - duration) * 1e9)


def convert(src: str | Path, out: str | Path) -> int:
    """Write the log ``src`` again as ``out`` (format by extension); returns rows written."""
    from ..runlog import BASE_COLUMNS, RunLogWriter, TEXT_COLUMNS, read_run_log

    src, out = Path(src), Path(out)
    meta, rows = read_run_log(src)
    meta = {k: v for k, v in meta.items() if k != "recovered"}
    n = len(rows["t"])
    finite = rows["t"][np.isfinite(rows["t"])]
    duration = float(finite.max() - finite.min()) if len(finite) else 0.0
    extra = [c for c in rows if c not in BASE_COLUMNS and c != "event"]
    written = 0
    with RunLogWriter(out, meta, extra, start_unix_ns=_start_ns(meta, src, duration)) as w:
        for i in range(n):
            ev = rows["event"][i] if "event" in rows else ""
            if ev:
                w.event(str(ev), float(rows["t"][i]))
                continue
            row = {}
            for c, v in rows.items():
                if c == "event":
                    continue
                cell = v[i]
                if c in TEXT_COLUMNS or v.dtype == object:
                    row[c] = None if cell == "" else cell
                else:
                    row[c] = None if math.isnan(cell) else float(cell)
            w.write_row(row)
            written += 1
    return written


def run_convert(args) -> int:
    src, out = Path(args.src), Path(args.out)
    if src.resolve() == out.resolve():
        raise UserError(f"log convert: OUT {out} is the log being read; name another file")
    if out.exists() and not args.force:
        raise UserError(f"log convert: {out} exists: pass --force to overwrite it")
    n = convert(src, out)
    extra = ""
    if out.suffix.lower() == ".csv":
        from ..runlog import sidecars

        meta_path, events_path = sidecars(out)
        extra = f" (+ {meta_path.name}, {events_path.name})"
    print(f"wrote {out}{extra}: {n} rows")
    return 0
