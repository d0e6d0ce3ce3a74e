"""Pose sources for ``mamr-host stream --source`` and ``mamr-host calibrate``, chosen by URL.

==========================================  ==================================================
``vicon://HOST?body=NAME`` (also optitrack,   a commercial system through ``motioncapture``
qualisys, vrpn, nokov, fzmotion, mock, ...)   (:mod:`.mocap`; extra ``mamr[mocap]``)
``udp://[HOST]:PORT[?format=json|binary]``    datagrams from a bridge (:mod:`.udp`)
``replay:PATH[?speed=1]`` or ``PATH.csv``     a recorded run log or pose CSV (:mod:`.replay`)
``sim[:PRESET][?c0=x,y,theta&...]``           the dynamics model driven by telemetry (:mod:`.sim`)
==========================================  ==================================================

Common query keys: ``up=z|y`` (axis convention), ``rate=HZ`` (nominal rate, when the system does
not say). ``--calibration FILE`` (see :mod:`mamr_host.sources.calibration`) applies to mocap and
UDP sources.
"""

from __future__ import annotations

import math
from urllib.parse import parse_qsl, urlsplit

from ..errors import UserError
from .calibration import Calibration
from .base import Pose, PoseGuard, PoseSource

__all__ = ["SOURCE_HELP", "Pose", "PoseGuard", "PoseSource", "open_source"]

SOURCE_HELP = """pose sources (--source):
  vicon://HOST?body=NAME        Vicon, through the motioncapture package (pip install 'mamr[mocap]');
                                also optitrack://, qualisys://, vrpn://, nokov://, fzmotion://,
                                motionanalysis://, mock:// (add &up=y for Y-up systems;
                                &timeout=S: connect timeout, default 10 s)
  udp://[HOST]:PORT[?format=json|binary]
                                datagrams from your own bridge (formats: docs in mamr_host.sources.udp)
  replay:LOG.csv[?speed=1]      replay a run log or a t,x,y,theta CSV at its recorded timing
  sim[:PRESET][?c0=x,y,theta&noise=M&noise_deg=D&rate=HZ&heading_bias=DEG]
                                the dynamics model as a virtual robot, driven by the board's telemetry;
                                PRESET a built-in name or a preset file (sim:lab.toml);
                                heading_bias: a mis-calibrated heading (the heading check's test)"""


def _float(q: dict, key: str, default: float | None) -> float | None:
    if key not in q:
        return default
    text = q.pop(key)
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise UserError(f"source option {key}: expected a finite number, found {text!r}")
    return v


def _triple(text: str, what: str) -> tuple[float, float, float]:
    from ..scenarios import parse_config

    return parse_config(text, what)


def open_source(spec: str, cal: Calibration | None = None) -> PoseSource:
    """A (not yet opened) source from its URL; unknown kinds name the valid ones."""
    from .mocap import MOCAP_TYPES, MocapSource
    cal = cal or Calibration()
    split = urlsplit(spec)
    scheme = split.scheme.lower()
    if scheme in ("replay",) or (not scheme and spec.endswith((".csv", ".mcap"))):
        from .replay import ReplaySource
        path, _, query = (spec[len("replay:"):] if scheme else spec).partition("?")
        q = dict(parse_qsl(query))
        src = ReplaySource(path, speed=_float(q, "speed", 1.0))
    elif spec == "sim" or spec.startswith(("sim:", "sim?")):
        from .sim import SimSource
        rest, _, query = spec[len("sim"):].lstrip(":").partition("?")
        q = dict(parse_qsl(query))
        c0 = _triple(q.pop("c0"), "sim source c0") if "c0" in q else None
        src = SimSource(preset=rest or q.pop("preset", None), c0=c0,
                        rate=_float(q, "rate", 100.0), noise_m=_float(q, "noise", 0.0),
                        noise_deg=_float(q, "noise_deg", 0.0), latency=_float(q, "latency", 0.0),
                        dropout=_float(q, "dropout", 0.0), seed=int(_float(q, "seed", 0)),
                        scenario=q.pop("scenario", None), speed=_float(q, "speed", 1.0),
                        heading_bias_deg=_float(q, "heading_bias", 0.0))
    elif scheme == "udp":
        from .udp import UdpSource
        q = dict(parse_qsl(split.query))
        try:
            port = split.port
        except ValueError:
            port = None
        if port is None:
            raise UserError(f"udp source {spec!r}: give a port, e.g. udp://0.0.0.0:9870")
        cal = _with_up(cal, q)
        src = UdpSource(split.hostname or "0.0.0.0", port, q.pop("format", "auto"),
                        q.pop("body", None), cal, _float(q, "rate", None))
    elif scheme in MOCAP_TYPES:
        q = dict(parse_qsl(split.query))
        cal = _with_up(cal, q)
        body = q.pop("body", "")
        rate = _float(q, "rate", None)
        timeout = _float(q, "timeout", MocapSource.connect_timeout)
        if not (math.isfinite(timeout) and 0 < timeout <= 600):
            raise UserError(f"{scheme} source timeout: expected 0 < timeout <= 600 s, found "
                            f"{timeout:g}")
        src = MocapSource(scheme, split.netloc, body, cal, config=q, rate=rate)
        src.connect_timeout = timeout
        q = {}
    else:
        raise UserError(f"unknown pose source {spec!r}; expected one of: vicon://HOST?body=NAME "
                        f"(or {', '.join(t for t in MOCAP_TYPES if t != 'vicon')}), "
                        f"udp://HOST:PORT, replay:FILE.csv, sim")
    leftover = sorted(k for k in q if k not in ("up",))
    if leftover:
        raise UserError(f"source {spec!r}: unknown option(s) {leftover}")
    return src


def _with_up(cal: Calibration, q: dict) -> Calibration:
    if "up" not in q:
        return cal
    return Calibration(up=q.pop("up"), origin=cal.origin, body_yaw=cal.body_yaw,
                       ref_point=cal.ref_point, notes=cal.notes)
