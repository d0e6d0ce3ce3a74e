"""Generic UDP pose input, for labs that bridge from ROS, MATLAB or their own tracker.

Bind address and format come from the source URL: ``udp://[HOST]:PORT[?format=json|binary|auto]
[&body=NAME][&up=y][&rate=HZ]`` (default host 0.0.0.0, format auto: a datagram starting with
``{`` is JSON, one starting with ``MAMR`` is binary). One datagram carries one pose.

JSON (UTF-8, one object per datagram)
    planar, already on the floor plane:  ``{"t": 12.34, "x": 1.20, "y": 0.55, "theta": 30.0}``
    3-D, as a mocap system reports it:   ``{"t": 12.34, "p": [x, y, z], "q": [w, x, y, z]}``
    Units: t s (sender clock, must increase; omitted = host receive time), x y p m, theta deg.
    Optional: ``"valid": false`` (tracking lost), ``"frame": N`` (increasing frame number),
    ``"body": "name"`` (ignored unless it matches ``body=`` of the URL, when that is set).

Binary (little-endian, no padding)
    ====== ==== ========== ===============================================================
    offset size type       field
    ====== ==== ========== ===============================================================
    0      4    char[4]    magic ``MAMR``
    4      1    u8         layout: 1 = planar, 2 = 3-D
    5      1    u8         flags: bit 0 = valid (tracked)
    6      2    u16        reserved, 0
    8      4    u32        frame number (increasing)
    12     8    f64        t, s (sender clock)
    20     24   f64 x3     layout 1: x m, y m, theta rad | layout 2: x, y, z m
    44     32   f64 x4     layout 2 only: quaternion w, x, y, z
    ====== ==== ========== ===============================================================
    Layout 1 is 44 bytes, layout 2 is 76. :func:`encode_binary` / :func:`encode_json` build them.

Planar poses go through the calibration's origin, body yaw and reference point; 3-D ones also
through its axis convention. A datagram that does not parse is counted, logged once per kind,
and becomes an invalid pose (never skipped silently: the robot must see the gap).
"""

from __future__ import annotations

import json
import logging
import math
import socket
import struct
import time

from ..errors import UserError
from .calibration import Calibration
from .base import Pose, PoseSource

log = logging.getLogger(__name__)

MAGIC = b"MAMR"
_HEAD = struct.Struct("<4sBBHId")  # magic, layout, flags, reserved, frame, t
_PLANAR = struct.Struct("<3d")
_SPATIAL = struct.Struct("<3d4d")
FORMATS = ("auto", "json", "binary")


def encode_binary(t: float, x: float, y: float, theta: float, frame: int,
                  valid: bool = True) -> bytes:
    """Layout-1 datagram: planar pose (m, m, rad) at sender time t (s)."""
    return _HEAD.pack(MAGIC, 1, int(valid), 0, frame, t) + _PLANAR.pack(x, y, theta)


def encode_binary_3d(t: float, p: tuple, q_wxyz: tuple, frame: int, valid: bool = True) -> bytes:
    """Layout-2 datagram: position (m) and unit quaternion (w, x, y, z)."""
    return _HEAD.pack(MAGIC, 2, int(valid), 0, frame, t) + _SPATIAL.pack(*p, *q_wxyz)


def encode_json(**fields) -> bytes:
    """A JSON datagram from the documented keys (t, x, y, theta or p, q; valid, frame, body)."""
    return json.dumps(fields).encode()


class DatagramError(ValueError):
    """A datagram that is not one of the documented formats; the message says what is wrong."""


def _num(d: dict, key: str) -> float:
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DatagramError(f"JSON key {key!r}: expected a number, found {v!r}")
    try:
        v = float(v)
    except OverflowError:  # an integer literal beyond the float range
        raise DatagramError(f"JSON key {key!r}: expected a finite number, found a huge one") \
            from None
    if not math.isfinite(v):
        raise DatagramError(f"JSON key {key!r}: expected a finite number, found {v!r}")
    return v


def _heading(rad: float) -> float:
    """A heading before calibration wraps it: 1e308 deg must not come out as a valid angle."""
    if not abs(rad) <= 64 * math.pi:
        raise DatagramError(f"heading {rad!r} rad: expected a finite angle of a few turns")
    return rad


def _frame(d: dict) -> int | None:
    if "frame" not in d:
        return None
    v = d["frame"]
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**63:
        raise DatagramError(f"JSON key 'frame': expected an integer >= 0, found {v!r}")
    return v


def _valid(d: dict) -> bool:
    v = d.get("valid", True)
    if not isinstance(v, bool):  # "false" is a non-empty string: truthy, must not count as tracked
        raise DatagramError(f"JSON key 'valid': expected true or false, found {v!r}")
    return v


def _numbers(v, n: int, key: str) -> tuple:
    if not (isinstance(v, list) and len(v) == n):
        raise DatagramError("3-D JSON needs p: [x, y, z] and q: [w, x, y, z]")
    return tuple(_num({key: e}, key) for e in v)


def parse_json(data: bytes, cal: Calibration, t_recv: float) -> tuple[Pose, str | None]:
    """(pose, body name or None) from one JSON datagram."""
    try:
        d = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatagramError(f"not JSON ({exc})") from None
    except RecursionError:
        raise DatagramError("not JSON (nested too deep)") from None
    if not isinstance(d, dict):
        raise DatagramError("JSON datagram must be an object")
    try:
        t = _num(d, "t") if "t" in d else t_recv
        frame = _frame(d)
        valid = _valid(d)
        if "p" in d or "q" in d:
            p, q = _numbers(d.get("p"), 3, "p"), _numbers(d.get("q"), 4, "q")
            x, y, yaw = cal.from_mocap(p, q)
        else:
            x, y, yaw = cal.planar(_num(d, "x"), _num(d, "y"), _heading(_num(d, "theta") / 180.0 * math.pi))
    except KeyError as exc:
        raise DatagramError(f"JSON datagram lacks key {exc}; expected t, x, y, theta "
                            f"(s, m, m, deg) or t, p, q") from None
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise DatagramError(f"bad JSON value ({exc})") from None
    body = d.get("body")
    pose = Pose(t, x, y, yaw, valid, "" if valid else "lost tracking (sender says invalid)", frame)
    return pose, body if isinstance(body, str) else None


def parse_binary(data: bytes, cal: Calibration) -> Pose:
    if len(data) < _HEAD.size:
        raise DatagramError(f"binary datagram of {len(data)} bytes is shorter than its "
                            f"{_HEAD.size}-byte header")
    magic, layout, flags, _res, frame, t = _HEAD.unpack_from(data)
    if magic != MAGIC:
        raise DatagramError(f"binary datagram magic {magic!r}, expected {MAGIC!r}")
    want = {1: _HEAD.size + _PLANAR.size, 2: _HEAD.size + _SPATIAL.size}.get(layout)
    if want is None:
        raise DatagramError(f"binary layout {layout}: expected 1 (planar) or 2 (3-D)")
    if len(data) != want:
        raise DatagramError(f"binary layout {layout} is {want} bytes, found {len(data)}")
    if not math.isfinite(t):
        raise DatagramError(f"binary t: expected a finite number, found {t!r}")
    try:
        if layout == 1:
            x, y, th = _PLANAR.unpack_from(data, _HEAD.size)
            x, y, yaw = cal.planar(x, y, _heading(th))
        else:
            v = _SPATIAL.unpack_from(data, _HEAD.size)
            x, y, yaw = cal.from_mocap(v[:3], v[3:])
    except (ValueError, ArithmeticError) as exc:
        raise DatagramError(f"bad binary value ({exc})") from None
    valid = bool(flags & 1)
    return Pose(t, x, y, yaw, valid, "" if valid else "lost tracking (sender says invalid)", frame)


class UdpSource(PoseSource):
    """Poses from UDP datagrams on one port."""

    def __init__(self, host: str, port: int, fmt: str = "auto", body: str | None = None,
                 cal: Calibration | None = None, rate: float | None = None) -> None:
        if fmt not in FORMATS:
            raise UserError(f"udp source format: expected one of {', '.join(FORMATS)}, "
                            f"found {fmt!r}")
        if not 0 <= port <= 65535:
            raise UserError(f"udp source port: expected 0..65535, found {port}")
        self.host, self.port, self.fmt, self.body = host or "0.0.0.0", port, fmt, body
        self.cal = cal or Calibration()
        self.nominal_rate = rate
        self.bad_datagrams = 0
        self._sock: socket.socket | None = None
        self._warned: set[str] = set()

    def open(self) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((self.host, self.port))
        except OSError as exc:
            self._sock.close()
            raise UserError(f"udp source: cannot bind {self.host}:{self.port} ({exc.strerror})") \
                from None
        self.port = self._sock.getsockname()[1]  # the real port when 0 was asked for

    def read(self, timeout: float) -> Pose | None:
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._sock.settimeout(left)
            try:
                data = self._sock.recv(2048)
            except (TimeoutError, BlockingIOError):
                return None
            t_recv = time.monotonic()
            try:
                pose = self._parse(data, t_recv)
            except DatagramError as exc:
                self.bad_datagrams += 1
                kind = str(exc).split(" (")[0]
                if kind not in self._warned:
                    self._warned.add(kind)
                    log.warning("udp %s:%d: bad datagram: %s", self.host, self.port, exc)
                return Pose(t_recv, math.nan, math.nan, math.nan, False, f"bad datagram: {exc}")
            if pose is not None:
                return pose

    def _parse(self, data: bytes, t_recv: float) -> Pose | None:
        fmt = self.fmt
        if fmt == "auto":
            fmt = "binary" if data[:4] == MAGIC else "json"
        if fmt == "binary":
            return parse_binary(data, self.cal)
        pose, body = parse_json(data, self.cal, t_recv)
        if self.body is not None and body is not None and body != self.body:
            return None  # another rigid body on the same port
        return pose

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def describe(self) -> dict:
        return {"kind": "udp", "bind": f"{self.host}:{self.port}", "format": self.fmt,
                "body": self.body, "calibration": self.cal.to_dict()}
