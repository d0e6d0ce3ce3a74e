"""The JSON schemas of a run log's MCAP channels, and the messages that fill them.

Foxglove's well-known schemas where they exist, so its panels understand the run without
configuration: ``foxglove.PoseInFrame`` and ``foxglove.FrameTransform`` put the robot in the 3D
panel (frames ``world`` -> ``mamr``), ``foxglove.Log`` fills the log panel. The field layouts
are Foxglove's (timestamp as ``{sec, nsec}``, vectors ``{x, y, z}``, quaternions
``{x, y, z, w}``, log levels 1..5); the schema documents here are written for this module. The
telemetry has no well-known schema: ``mamr.RunRow`` types every column of the run log.
"""

from __future__ import annotations

import math

_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0,
                                                      "maximum": 999_999_999}}}
_VEC3 = {"type": "object", "properties": {c: {"type": "number"} for c in "xyz"}}
_QUAT = {"type": "object", "properties": {c: {"type": "number"} for c in "xyzw"}}

POSE_IN_FRAME = {
    "title": "foxglove.PoseInFrame", "description": "A timestamped pose in a named frame",
    "type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}}}

FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform",
    "description": "The transform from a parent frame to a child frame",
    "type": "object", "properties": {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT}}

#: foxglove.Log levels (its LogLevel enum) by this package's level names.
LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4}
LEVEL_NAMES = {v: k for k, v in LEVELS.items()}

LOG = {
    "title": "foxglove.Log", "description": "A log message", "type": "object", "properties": {
        "timestamp": _TIME,
        "level": {"type": "integer", "oneOf": [{"const": 0, "title": "UNKNOWN"}] + [
            {"const": v, "title": k.upper()} for k, v in LEVELS.items()]
            + [{"const": 5, "title": "FATAL"}]},
        "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}}

WORLD, ROBOT = "world", "mamr"


def run_row_schema(columns) -> dict:
    """``mamr.RunRow``: one property per column, typed and with its unit."""
    from .runlog import COLUMN_INFO, file_name

    kinds = {"int": ["integer", "null"], "float": ["number", "null"], "str": ["string", "null"]}
    props = {}
    for c in columns:
        typ, unit, meaning = COLUMN_INFO.get(c, ("float", "", ""))
        props[file_name(c)] = {"type": kinds[typ],
                               "description": f"{meaning} [{unit}]" if unit else meaning}
    return {"title": "mamr.RunRow", "description": "One row of a mamr run log (one pose sent, or "
            "one simulated control period)", "type": "object", "properties": props}


def stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def pose_of(row: dict, ns: int) -> tuple[dict, dict] | None:
    """(PoseInFrame, FrameTransform) of a row with a valid, finite pose; else None."""
    try:
        x, y, th = float(row["x"]), float(row["y"]), math.radians(float(row["theta"]))
    except (KeyError, TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in (x, y, th)) or row.get("valid", 1) in (0, 0.0):
        return None
    q = {"x": 0.0, "y": 0.0, "z": math.sin(th / 2.0), "w": math.cos(th / 2.0)}  # yaw about z
    p = {"x": x, "y": y, "z": 0.0}
    return ({"timestamp": stamp(ns), "frame_id": WORLD, "pose": {"position": p, "orientation": q}},
            {"timestamp": stamp(ns), "parent_frame_id": WORLD, "child_frame_id": ROBOT,
             "translation": p, "rotation": q})


def log_message(ns: int, level: str, text: str) -> dict:
    return {"timestamp": stamp(ns), "level": LEVELS.get(level, 2), "message": text,
            "name": "mamr", "file": "", "line": 0}
