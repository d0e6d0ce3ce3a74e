"""A run log as the identification sees it: measured poses and the commands in force.

Row k of a run log (``mamr-host stream``, ``mamr-host sim --log``, ``mamr-host experiment``)
holds the pose that was current at time t_k and the brake and drive commands the board applied
from t_k until the next row. A stream log's pose is the capture system's (noisy, captured one
mocap latency before t_k); a ``sim --log`` pose is the model's true pose at t_k (latency 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..runlog import read_run_log, sample_rows


@dataclass(frozen=True)
class LogData:
    """One log, ready to fit: arrays of equal length, t strictly increasing."""

    name: str
    t: np.ndarray  # s
    x: np.ndarray  # m, measured (NaN where the pose is not valid)
    y: np.ndarray  # m
    theta: np.ndarray  # rad, unwrapped over the valid rows
    valid: np.ndarray  # bool: the pose of this row may be compared with the model
    brake1: np.ndarray  # 0/1 command from t_k to t_{k+1}
    brake2: np.ndarray  # 0/1
    drive: np.ndarray  # N, drive command from t_k to t_{k+1}
    meta: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def is_simulated_truth(self) -> bool:
        """True for a ``sim --log`` log, whose poses are the model's, without latency."""
        return str(self.meta.get("source", "")).startswith("sim:")


def _command(name: str, col: np.ndarray | None, n: int, default: float) -> np.ndarray:
    """A command column with blanks (no telemetry for that pose) holding the previous value."""
    if col is None:
        raise UserError(f"run log has no {name} column")
    out = np.asarray(col, dtype=float).copy()
    last = default
    for i in range(n):
        if math.isfinite(out[i]):
            last = out[i]
        else:
            out[i] = last
    return out


def _model_clock(meta: dict, r: dict[str, np.ndarray]) -> np.ndarray:
    """The rows' times: ``t``, except in a stream log whose robot was the model (``mamr-host
    stream`` / ``experiment --port`` with ``--source sim``). That robot lives on the model's
    clock, on which a pose reaches the host exactly ``latency`` after its capture time and the
    board's answer acts from then on; the host's send times add its loop's jitter (a few ms on a
    loaded machine), which no robot had. So there t = t_capture + the source's latency."""
    t = np.asarray(r["t"], dtype=float)
    src = meta.get("source")
    if not (isinstance(src, dict) and src.get("kind") == "sim" and "t_capture" in r):
        return t
    tc = np.asarray(r["t_capture"], dtype=float) + float(src.get("latency_s") or 0.0)
    ok = np.isfinite(t)
    if not (np.all(np.isfinite(tc[ok])) and np.all(np.diff(tc[ok]) > 0)):
        return t  # stale frames stamped on the host's clock: keep the send times
    out = np.full(len(t), math.nan)
    out[ok] = tc[ok]
    return out


def log_from_rows(name: str, meta: dict, rows: dict[str, np.ndarray]) -> LogData:
    """LogData from the columns of a run log (event rows are dropped)."""
    r = sample_rows(rows)
    t = _model_clock(meta, r)
    order = np.flatnonzero(np.isfinite(t))
    if len(order) < 10:
        raise UserError(f"{name}: only {len(order)} sample rows; a fit needs at least 10")
    r = {k: v[order] for k, v in r.items()}
    t = t[order]
    # Rows with the same time stamp (a burst after an outage) keep the last one.
    last = np.append(np.diff(t) > 0, True)
    if np.any(np.diff(t) < 0):
        raise UserError(f"{name}: t goes backwards at row {int(np.argmax(np.diff(t) < 0)) + 1}")
    r = {k: v[last] for k, v in r.items()}
    t = t[last]
    n = len(t)
    x = np.asarray(r["x"], dtype=float)
    y = np.asarray(r["y"], dtype=float)
    th = np.radians(np.asarray(r["theta"], dtype=float))
    valid = np.isfinite(x) & np.isfinite(y) & np.isfinite(th)
    truth = str(meta.get("source", "")).startswith("sim:")
    if "valid" in r and not truth:  # a sim log's valid column is the controller's, not the pose's
        v = np.asarray(r["valid"], dtype=float)
        valid &= np.nan_to_num(v, nan=0.0) != 0
    if valid.sum() < 10:
        raise UserError(f"{name}: only {int(valid.sum())} valid poses; a fit needs at least 10")
    unwrapped = np.full(n, math.nan)
    unwrapped[valid] = np.unwrap(th[valid])
    b1 = _command("brake1", r.get("brake1"), n, 1.0)
    b2 = _command("brake2", r.get("brake2"), n, 1.0)
    drive = _command("drive", r.get("drive"), n, 0.0)
    return LogData(name=name, t=t, x=np.where(valid, x, math.nan),
                   y=np.where(valid, y, math.nan), theta=unwrapped, valid=valid,
                   brake1=(b1 != 0).astype(int), brake2=(b2 != 0).astype(int), drive=drive,
                   meta=meta)


def load_log(path: str | Path) -> LogData:
    """Read a run log (CSV or MCAP) for identification."""
    meta, rows = read_run_log(path)
    for col in ("t", "x", "y", "theta", "brake1", "brake2", "drive"):
        if col not in rows:
            raise UserError(f"run log {path}: no {col} column")
    return log_from_rows(Path(path).name, meta, rows)
