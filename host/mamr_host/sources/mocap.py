"""Commercial motion capture through the ``motioncapture`` package (extra ``mamr[mocap]``).

One adapter for every system libmotioncapture supports: Vicon, OptiTrack (NatNet), Qualisys,
VRPN, NOKOV, FZMotion, MotionAnalysis, and its ``mock`` backend (for tests and demos). The
source URL names the system and host, and the rigid body to follow::

    vicon://192.168.1.10?body=mamr
    optitrack://10.0.0.2?body=mamr&up=y
    qualisys://192.168.0.5?body=mamr
    vrpn://localhost?body=mamr
    mock://?body=robot&rigid_bodies=robot(0,0.6,0,1,0,0,0)

Extra query keys are handed to ``motioncapture.connect`` as its configuration (strings).
``waitForNextFrame`` blocks with no timeout, so a reader thread owns the connection and puts
frames into a one-slot mailbox; ``read`` never returns a frame twice. libmotioncapture does not
expose the system's frame timestamp in Python, so the capture time is the host's receive time.
A body missing from a frame, or reported with NaN (how several SDKs flag occlusion), becomes an
invalid pose with the reason "lost tracking".
"""

from __future__ import annotations

import logging
import math
import threading
import time

from ..errors import UserError
from ..frames import Calibration
from .base import Pose, PoseSource

log = logging.getLogger(__name__)

#: URL schemes that select this adapter (the motioncapture type names).
MOCAP_TYPES = ("vicon", "optitrack", "optitrack_closed", "qualisys", "vrpn", "nokov",
               "fzmotion", "motionanalysis", "mock")


def import_motioncapture():
    try:
        import motioncapture
    except ImportError:
        raise UserError("the mocap source needs the motioncapture package: "
                        "pip install 'mamr[mocap]'") from None
    return motioncapture


def body_pose(body, cal: Calibration) -> tuple[float, float, float]:
    """World pose of G from one motioncapture RigidBody (position m, rotation quaternion)."""
    p, q = body.position, body.rotation
    return cal.from_mocap((p[0], p[1], p[2]), (q.w, q.x, q.y, q.z))


class MocapSource(PoseSource):
    """Follows one rigid body of a motioncapture connection."""

    def __init__(self, kind: str, host: str, body: str, cal: Calibration | None = None,
                 config: dict | None = None, rate: float | None = None) -> None:
        if kind not in MOCAP_TYPES:
            raise UserError(f"mocap system {kind!r}: expected one of {', '.join(MOCAP_TYPES)}")
        if not body:
            raise UserError(f"{kind} source: name the rigid body to follow, e.g. "
                            f"{kind}://HOST?body=mamr")
        self.kind, self.host, self.body = kind, host, body
        self.cal = cal or Calibration()
        self.config = dict(config or {})
        if host:
            self.config.setdefault("hostname", host)
        self.nominal_rate = rate
        self._mc = None
        self._thread: threading.Thread | None = None
        self._cond = threading.Condition()
        self._latest: Pose | None = None
        self._error: str = ""
        self._stop = threading.Event()
        self._frame = 0

    connect_timeout = 10.0  # s: SDKs block in connect() for ever on an unreachable host

    def open(self) -> None:
        mc = import_motioncapture()
        done: dict = {}

        def connect():
            try:
                done["mc"] = mc.connect(self.kind, {k: str(v) for k, v in self.config.items()})
            except RuntimeError as exc:
                done["error"] = str(exc)

        th = threading.Thread(target=connect, name="mocap-connect", daemon=True)
        th.start()
        th.join(self.connect_timeout)
        where = f"{self.kind} at {self.host or '(default host)'}"
        if th.is_alive():
            raise UserError(f"{where}: no answer within {self.connect_timeout:g} s (wrong host, "
                            f"firewall, or the mocap software is not streaming)")
        if "error" in done:
            raise UserError(f"{where}: cannot connect ({done['error']})")
        self._mc = done["mc"]
        self._thread = threading.Thread(target=self._run, name="mocap-reader", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        # The only thread that touches the connection: libmotioncapture is not thread-safe.
        while not self._stop.is_set():
            try:
                self._mc.waitForNextFrame()
                bodies = self._mc.rigidBodies
            except RuntimeError as exc:
                with self._cond:
                    self._error = f"{self.kind}: connection lost ({exc})"
                    self._cond.notify_all()
                return
            pose = self._pose(bodies, time.monotonic())
            with self._cond:
                self._latest = pose
                self._cond.notify_all()

    def _pose(self, bodies, t: float) -> Pose:
        self._frame += 1
        body = bodies.get(self.body)
        if body is None:
            seen = ", ".join(sorted(bodies)) or "none"
            return Pose(t, math.nan, math.nan, math.nan, False,
                        f"lost tracking: body {self.body!r} not in frame (bodies: {seen})",
                        self._frame)
        x, y, yaw = body_pose(body, self.cal)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            return Pose(t, x, y, yaw, False, "lost tracking: NaN pose (occluded)", self._frame)
        return Pose(t, x, y, yaw, True, "", self._frame)

    def read(self, timeout: float) -> Pose | None:
        with self._cond:
            if self._latest is None and not self._error:
                self._cond.wait(timeout)
            if self._error:
                raise UserError(self._error)
            pose, self._latest = self._latest, None
            return pose

    def close(self) -> None:
        self._stop.set()
        # The reader leaves waitForNextFrame with the next frame; the connection must outlive
        # it (destroying it under the reader aborts the process), so it is dropped only after.
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            if self._thread.is_alive():
                log.warning("%s: no frame for 2 s while closing; leaving the reader thread",
                            self.kind)
                return
            self._thread = None
        self._mc = None

    def describe(self) -> dict:
        return {"kind": "mocap", "system": self.kind, "host": self.host, "body": self.body,
                "calibration": self.cal.to_dict()}
