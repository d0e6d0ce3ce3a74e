"""Replay a recorded track (a run log, or any CSV with ``t,x,y,theta`` columns) in real time.

URL: ``replay:PATH[?speed=1.0]`` or just a path ending in ``.csv`` / ``.mcap``. Poses are taken
as world-frame poses of G (what a run log records), so no calibration is applied. Units: t s,
x y m, theta deg; an optional ``valid`` column (0/1) marks lost frames, which replay as invalid
poses. Event rows of a run log are skipped. Frames are released at their recorded spacing
divided by ``speed``; the source is ``finished`` after the last one, which ends the stream.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..runlog import data_rows, is_run_log_header, read_run_log
from .base import Pose, PoseSource, WallPacer


def load_track(path: str | Path) -> dict[str, np.ndarray]:
    """Columns t (s), x, y (m), yaw (rad), valid (bool) of a run log or plain pose CSV."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"replay file {p} not found")
    try:
        return _load_track(p)
    except UnicodeDecodeError as exc:
        raise UserError(f"replay file {p}: not a text (UTF-8) CSV (byte "
                        f"0x{exc.object[exc.start]:02X} at offset {exc.start})") from None
    except (IsADirectoryError, PermissionError) as exc:
        raise UserError(f"replay file {p}: cannot read ({exc.strerror})") from None


def _load_track(p: Path) -> dict[str, np.ndarray]:
    with open(p, newline="", encoding="utf-8") as fh:
        first = next((line for line in fh if not line.startswith("#")), "")
    header = next(csv.reader([first]), [])
    if is_run_log_header(header) or p.suffix == ".mcap":
        _meta, rows = read_run_log(p)
        keep = data_rows(rows) & np.isfinite(rows["t"])
        rows = {k: v[keep] for k, v in rows.items()}
    else:
        missing = [c for c in ("t", "x", "y", "theta") if c not in header]
        if missing:
            raise UserError(f"replay file {p}: header lacks {missing}; expected t,x,y,theta "
                            f"(s, m, m, deg) and optionally valid")
        rows = {c: [] for c in header}
        with open(p, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(line for line in fh if not line.startswith("#"))
            for n, rec in enumerate(reader, start=2):
                try:
                    for c in header:
                        rows[c].append(float(rec[c]) if rec[c] not in ("", None) else math.nan)
                except ValueError:
                    raise UserError(f"replay file {p}, data line {n}: not a number in "
                                    f"{rec}") from None
        rows = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
        bad = np.flatnonzero(~np.isfinite(rows["t"]))
        if len(bad):  # a pose with no time cannot be replayed at its timing
            raise UserError(f"replay file {p}, data line {bad[0] + 2}: t must be a finite "
                            f"number (s), found {rows['t'][bad[0]]!r}")
    valid = rows["valid"] if "valid" in rows else np.ones(len(rows["t"]))
    track = {"t": rows["t"].astype(float), "x": rows["x"].astype(float),
             "y": rows["y"].astype(float), "yaw": np.radians(rows["theta"].astype(float)),
             "valid": np.nan_to_num(valid.astype(float), nan=1.0) != 0}
    if len(track["t"]) == 0:
        raise UserError(f"replay file {p}: no poses")
    if np.any(np.diff(track["t"]) < 0):
        raise UserError(f"replay file {p}: t goes backwards (rows must be in time order)")
    return track


class ReplaySource(PoseSource):
    """Plays a track back at its recorded timing."""

    exact_repeats_ok = True  # a quantised log can legitimately hold identical rows

    def __init__(self, path: str | Path, speed: float = 1.0) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise UserError(f"replay speed: expected a positive number, found {speed}")
        self.path, self.speed = Path(path), speed
        self._track: dict | None = None
        self._i = 0
        self._pace = WallPacer()

    def open(self) -> None:
        self._track = load_track(self.path)
        dt = np.diff(self._track["t"])
        dt = dt[dt > 0]
        self.nominal_rate = float(self.speed / np.median(dt)) if len(dt) else None
        self._pace = WallPacer()  # starts with the first pose taken

    def read(self, timeout: float) -> Pose | None:
        tr = self._track
        if self._i >= len(tr["t"]):
            self.finished = True
            time.sleep(min(timeout, 0.01))
            return None
        if self._pace.wait((tr["t"][self._i] - tr["t"][0]) / self.speed, timeout) is None:
            return None
        i = self._i
        self._i += 1
        valid = bool(tr["valid"][i])
        return Pose(float(tr["t"][i]), float(tr["x"][i]), float(tr["y"][i]), float(tr["yaw"][i]),
                    valid, "" if valid else "lost tracking (recorded)", None)

    def describe(self) -> dict:
        n = 0 if self._track is None else len(self._track["t"])
        return {"kind": "replay", "path": str(self.path), "speed": self.speed, "poses": n}
