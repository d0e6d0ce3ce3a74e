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
The SDK blocks holding Python's GIL (``connect`` on an unreachable host, for ever), so the
connection lives in a worker process (:mod:`.mocap_worker`) that the host can time out and
kill; a reader thread turns its frames into a one-slot mailbox; ``read`` never returns a frame
twice. libmotioncapture does not
expose the system's frame timestamp in Python, so the capture time is the host's receive time.
A body missing from a frame, or reported with NaN (how several SDKs flag occlusion), becomes an
invalid pose with the reason "lost tracking".
"""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

from ..errors import UserError
from .calibration import Calibration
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


def _die_with_parent() -> None:
    """In the worker, before exec: SIGKILL it when the host process dies (Linux), so an SDK
    blocked in connect never outlives a killed ``stream``."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the pipe closing still ends the worker at its next frame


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
        """Start the worker process (:mod:`.mocap_worker`) and wait for it to connect; on no
        answer within :attr:`connect_timeout` s the worker is killed and a UserError says so."""
        import_motioncapture()  # the clear "pip install" error, here rather than in the child
        # Run as a file, not -m: the worker needs no package import, so it starts in ~50 ms.
        cmd = [sys.executable, str(Path(__file__).with_name("mocap_worker.py")), self.kind,
               self.body, json.dumps({k: str(v) for k, v in self.config.items()})]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent)
        self._connected = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mocap-reader", daemon=True)
        self._thread.start()
        where = f"{self.kind} at {self.host or '(default host)'}"
        deadline = time.monotonic() + self.connect_timeout
        try:
            while not self._connected.wait(0.05):  # short waits: Ctrl-C is seen at once
                if self._error:
                    raise UserError(f"{where}: {self._error}")
                if self.cancelled():
                    raise UserError(f"{where}: connecting abandoned (stop requested)")
                if time.monotonic() >= deadline:
                    raise UserError(f"{where}: no answer within {self.connect_timeout:g} s "
                                    f"(wrong host, firewall, or the mocap software is not "
                                    f"streaming)")
        except BaseException:
            self.close()
            raise

    def _run(self) -> None:
        """Reads the worker's lines: the connect notice, then frames, or its error."""
        for line in self._proc.stdout:
            try:
                msg = json.loads(line)
                if not isinstance(msg, dict):
                    raise ValueError(msg)
            except ValueError:
                msg = {"error": f"mocap worker sent {line[:80]!r}"}
            if "error" in msg:
                with self._cond:
                    self._error = str(msg["error"])
                    self._cond.notify_all()
                return
            if msg.get("connected"):
                self._connected.set()
                continue
            pose = self._pose(msg)
            with self._cond:
                self._latest = pose
                self._cond.notify_all()
        with self._cond:
            if not self._stop.is_set() and not self._error:
                self._error = f"{self.kind}: the mocap worker ended (exit {self._proc.poll()})"
            self._cond.notify_all()

    def _pose(self, msg: dict) -> Pose:
        self._frame += 1
        t = msg.get("t")
        t = float(t) if isinstance(t, (int, float)) else time.monotonic()
        if "p" not in msg:
            seen = ", ".join(str(b) for b in msg.get("bodies", ())) or "none"
            return Pose(t, math.nan, math.nan, math.nan, False,
                        f"lost tracking: body {self.body!r} not in frame (bodies: {seen})",
                        self._frame)
        try:
            x, y, yaw = self.cal.from_mocap(tuple(map(float, msg["p"])),
                                            tuple(map(float, msg["q"])))
        except (TypeError, ValueError, KeyError, ArithmeticError):
            x = y = yaw = math.nan
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            return Pose(t, x, y, yaw, False, "lost tracking: NaN pose (occluded)", self._frame)
        return Pose(t, x, y, yaw, True, "", self._frame)

    def read(self, timeout: float) -> Pose | None:
        with self._cond:
            if self._latest is None and not self._error:
                self._cond.wait(timeout)
            if self._error:
                raise UserError(f"{self.kind}: {self._error}")
            pose, self._latest = self._latest, None
            return pose

    def close(self) -> None:
        """Kill the worker (it may be blocked inside the SDK, deaf to anything gentler)."""
        self._stop.set()
        proc = getattr(self, "_proc", None)
        if proc is not None:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=1.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=5.0)
            if proc.stdout is not None:
                proc.stdout.close()
            self._proc = None
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def describe(self) -> dict:
        return {"kind": "mocap", "system": self.kind, "host": self.host, "body": self.body,
                "calibration": self.cal.to_dict()}
