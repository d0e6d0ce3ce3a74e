"""Mocap calibration: from what a mocap system reports to the pose the firmware expects (frames).

The firmware wants the planar pose of the robot's reference point (the centre of mass G, the
paper's origin of the local frame x_r, y_r) in the *world frame* in which goals are given:
x, y in m, theta in rad, counter-clockwise from world +x, with z up. Mocap systems differ in
three ways, each handled by one field of :class:`Calibration`:

``up`` (axis convention)
    ``"z"``: the system's Z axis points up (Vicon, Qualisys, NOKOV default), used as is.
    ``"y"``: Y points up (OptiTrack Motive default, many VRPN servers). We map (X, Y, Z) to
    (X, -Z, Y), the proper rotation that takes Y-up to Z-up, to positions *and* to the
    quaternion's vector part, so the floor plane becomes x-y and yaw stays counter-clockwise
    seen from above.

``origin`` (frame offset)
    The world frame's origin and x-axis heading, measured in the mocap frame (after the axis
    mapping): ``(x0, y0, yaw0)``. A point p in the mocap frame is ``Rot(-yaw0) (p - (x0, y0))``
    in the world frame. ``mamr-host calibrate`` measures it by averaging poses of the robot
    placed at a known world pose.

``body_yaw`` and ``ref_point`` (the robot's reference point)
    The rigid body the mocap software tracks rarely has its origin at G or its x axis along
    x_r. ``body_yaw`` (rad) is the robot's x_r heading relative to the body's x axis;
    ``ref_point`` (m, m) is G in the robot's frame relative to the body origin. Both are
    measured once with a ruler; the default (0, 0, 0) means "the body was defined at G with
    x forward".
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..errors import UserError

UP_AXES = ("z", "y")


def wrap(a: float) -> float:
    """Angle in rad wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def to_z_up(v: tuple[float, float, float], up: str) -> tuple[float, float, float]:
    """A vector of the mocap frame expressed in the z-up frame (see the module docstring)."""
    if up == "z":
        return (float(v[0]), float(v[1]), float(v[2]))
    if up == "y":
        return (float(v[0]), -float(v[2]), float(v[1]))
    raise UserError(f"axis convention: expected one of {', '.join(UP_AXES)} (the up axis), "
                    f"found {up!r}")


def quat_yaw(w: float, x: float, y: float, z: float, up: str = "z") -> float:
    """Heading (rad) of the body's x axis projected on the floor plane, from a unit quaternion.

    Tilt of the marker body does not leak into the heading: we rotate the body x axis and
    take the angle of its floor projection. Returns NaN when the quaternion is not finite or
    zero, or the body x axis points (nearly) straight up, since no heading exists then.
    """
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-9:
        return math.nan
    w, x, y, z = w / n, x / n, y / n, z / n
    x, y, z = to_z_up((x, y, z), up)  # the vector part rotates with the basis; w is unchanged
    fx = 1.0 - 2.0 * (y * y + z * z)  # body x axis in the z-up frame: first column of R(q)
    fy = 2.0 * (x * y + w * z)
    if math.hypot(fx, fy) < 0.1:  # axis within ~6 deg of vertical: heading undefined
        return math.nan
    return math.atan2(fy, fx)


@dataclass
class Calibration:
    """Everything that maps a mocap pose to the world-frame pose of the robot's point G."""

    up: str = "z"  # the mocap system's up axis: "z" or "y"
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (m, m, rad) world frame in mocap frame
    body_yaw: float = 0.0  # rad, robot x_r relative to the tracked body's x axis
    ref_point: tuple[float, float] = (0.0, 0.0)  # m, G in the robot frame from the body origin
    notes: dict = field(default_factory=dict)  # how it was measured (source, samples, spread)

    def __post_init__(self) -> None:
        if self.up not in UP_AXES:
            raise UserError(f"calibration up: expected one of {', '.join(UP_AXES)}, "
                            f"found {self.up!r}")
        self.origin = tuple(float(v) for v in self.origin)
        self.ref_point = tuple(float(v) for v in self.ref_point)
        if len(self.origin) != 3 or len(self.ref_point) != 2:
            raise UserError("calibration: origin must be (x0, y0, yaw0) and ref_point (dx, dy)")
        values = (*self.origin, self.body_yaw, *self.ref_point)
        if not all(math.isfinite(v) for v in values):
            raise UserError(f"calibration: values must be finite, found {values}")

    def planar(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """World pose of G from the body's planar pose in the (z-up) mocap frame."""
        heading = yaw + self.body_yaw
        c, s = math.cos(heading), math.sin(heading)
        gx = x + c * self.ref_point[0] - s * self.ref_point[1]
        gy = y + s * self.ref_point[0] + c * self.ref_point[1]
        x0, y0, yaw0 = self.origin
        c0, s0 = math.cos(yaw0), math.sin(yaw0)
        dx, dy = gx - x0, gy - y0
        return (c0 * dx + s0 * dy, -s0 * dx + c0 * dy, wrap(heading - yaw0))

    def from_mocap(self, position: tuple[float, float, float],
                   quat_wxyz: tuple[float, float, float, float]) -> tuple[float, float, float]:
        """World pose of G from a mocap position (m) and unit quaternion (w, x, y, z)."""
        px, py, _pz = to_z_up(position, self.up)
        return self.planar(px, py, quat_yaw(*quat_wxyz, up=self.up))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["origin"] = [self.origin[0], self.origin[1], math.degrees(self.origin[2])]
        d["body_yaw"] = math.degrees(self.body_yaw)
        d["units"] = "origin: [m, m, deg]; body_yaw: deg; ref_point: [m, m]"
        return d

    @classmethod
    def from_dict(cls, d: dict, what: str = "calibration") -> Calibration:
        known = {"up", "origin", "body_yaw", "ref_point", "notes", "units"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise UserError(f"{what}: unknown key(s) {unknown}; expected {sorted(known - {'units'})}")
        try:
            origin = [float(v) for v in d.get("origin", (0.0, 0.0, 0.0))]
            return cls(up=str(d.get("up", "z")),
                       origin=(origin[0], origin[1], math.radians(origin[2])),
                       body_yaw=math.radians(float(d.get("body_yaw", 0.0))),
                       ref_point=tuple(float(v) for v in d.get("ref_point", (0.0, 0.0))),
                       notes=dict(d.get("notes", {})))
        except (TypeError, ValueError, IndexError) as exc:
            raise UserError(f"{what}: bad value ({exc}); expected origin [x m, y m, yaw deg], "
                            f"body_yaw deg, ref_point [dx m, dy m]") from None


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration JSON file written by ``mamr-host calibrate``."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise UserError(f"calibration file {p} not found (create it with `mamr-host calibrate`)") \
            from None
    except json.JSONDecodeError as exc:
        raise UserError(f"calibration file {p}: not JSON ({exc})") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"calibration file {p}: not a text (UTF-8) JSON file (byte "
                        f"0x{exc.object[exc.start]:02X} at offset {exc.start})") from None
    except OSError as exc:
        raise UserError(f"calibration file {p}: cannot read ({exc.strerror})") from None
    if not isinstance(data, dict):
        raise UserError(f"calibration file {p}: expected a JSON object")
    return Calibration.from_dict(data, what=f"calibration file {p}")


def save_calibration(cal: Calibration, path: str | Path) -> None:
    Path(path).write_text(json.dumps(cal.to_dict(), indent=2) + "\n")


def solve_origin(measured: tuple[float, float, float], known: tuple[float, float, float],
                 cal: Calibration) -> tuple[float, float, float]:
    """Origin (x0, y0, yaw0) that makes a robot measured at ``measured`` read ``known``.

    ``measured`` is the body's planar pose in the z-up mocap frame (m, m, rad), ``known`` the
    world pose (m, m, rad) where the robot was placed; ``body_yaw`` and ``ref_point`` of ``cal``
    are applied first, so they must be set before calibrating the origin.
    """
    g = Calibration(up=cal.up, body_yaw=cal.body_yaw, ref_point=cal.ref_point)
    gx, gy, gyaw = g.planar(*measured)
    yaw0 = wrap(gyaw - known[2])
    c0, s0 = math.cos(yaw0), math.sin(yaw0)
    # G = origin + Rot(yaw0) * known_xy  =>  origin = G - Rot(yaw0) * known_xy
    return (gx - (c0 * known[0] - s0 * known[1]), gy - (s0 * known[0] + c0 * known[1]), yaw0)


def circular_mean(angles: list[float]) -> float:
    """Mean of angles (rad) on the circle, so samples around +-pi average to pi, not 0."""
    return math.atan2(sum(math.sin(a) for a in angles), sum(math.cos(a) for a in angles))
