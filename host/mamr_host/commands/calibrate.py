"""``mamr-host calibrate``: measure the world frame (origin, heading) from the mocap source."""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

from .. import validate as V
from ..cliargs import allow_negative_triples
from ..errors import UserError
from ..sources.calibration import Calibration, circular_mean, save_calibration, solve_origin
from ..scenarios import parse_config

EPILOG = """\
how to calibrate:
  1. In the mocap software, define the robot's rigid body (any origin and axes).
  2. Measure, once, where the robot's centre G is from that body origin (--ref-point, m, in
     the robot's frame: x forward, y left) and the robot's heading relative to the body's x
     axis (--body-yaw, deg). Defaults 0: the body was defined at G with x forward.
  3. Put the robot, at rest, at a known pose of the world frame you want (default: its
     origin, heading along +x; e.g. the start mark on the floor) and run this command. It
     averages --seconds of frames and writes the origin that makes that pose read --at.
  4. Check: `mamr-host stream ... --calibration FILE --no-start` shows the pose in the log.

  Y-up systems (OptiTrack Motive's default, many VRPN servers): --up y. The mapping and all
  conventions are documented in mamr_host.sources.calibration
  (python -m pydoc mamr_host.sources.calibration).

examples:
  mamr-host calibrate --source vicon://192.168.1.10?body=mamr --out lab.json
  mamr-host calibrate --source optitrack://10.0.0.2?body=mamr --up y --at -0.2,0.6,0 --out lab.json
  mamr-host calibrate --source udp://:9870 --ref-point 0.05,0 --body-yaw 90 --out lab.json
"""



def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="measure the mocap -> world frame offset (origin calibration)",
        description="Average the robot's mocap pose while it sits at a known world pose and "
        "write the frame calibration that `stream --calibration` applies.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    allow_negative_triples(p)
    p.add_argument("--source", required=True, type=V.source_url(), help="mocap or udp source URL (as for stream)")
    p.add_argument("--out", required=True, metavar="FILE", type=V.output_file(make_parents=True),
                   help="calibration JSON to write")
    p.add_argument("--at", default="0,0,0", metavar="X,Y,THETA", type=V.triple("--at"),
                   help="world pose (m, m, deg) where the robot stands (default 0,0,0)")
    p.add_argument("--seconds", type=V.positive("s", hi=600), default=2.0, help="averaging time (default 2 s)")
    p.add_argument("--up", choices=("z", "y"), default="z", help="the mocap's up axis")
    p.add_argument("--body-yaw", type=V.number(-360, 360, "deg"), default=0.0, metavar="DEG",
                   help="robot heading relative to the tracked body's x axis (deg)")
    p.add_argument("--ref-point", default="0,0", metavar="DX,DY", type=V.pair("--ref-point", limit=10),
                   help="robot centre G from the body origin, robot frame (m, default 0,0)")
    p.add_argument("--max-spread-mm", type=V.positive("mm", hi=1000), default=5.0,
                   help="refuse when positions scatter more than this (robot moving?)")
    p.set_defaults(func=run)


def _pair(text: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise UserError(f"{what}: expected two numbers dx,dy (m), found {text!r}") from None
    return (a, b)


def measure(source, seconds: float) -> tuple[list, int]:
    """Valid poses seen in ``seconds`` s, and how many frames were invalid."""
    poses, bad = [], 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        p = source.read(0.1)
        if p is None:
            continue
        if p.valid and all(math.isfinite(v) for v in (p.x, p.y, p.theta)):
            poses.append(p)
        else:
            bad += 1
    return poses, bad


def run(args) -> int:
    from ..sources import open_source
    known = parse_config(args.at, "--at")
    known_rad = (known[0], known[1], math.radians(known[2]))
    ref = _pair(args.ref_point, "--ref-point")
    target = Calibration(up=args.up, body_yaw=math.radians(args.body_yaw), ref_point=ref)
    # Measure the raw body pose: axis mapping only, no origin, no body offsets.
    raw = Calibration(up=args.up)
    src = open_source(args.source, raw)
    print(f"measuring {args.seconds:g} s from {args.source}: keep the robot still at "
          f"{args.at}", file=sys.stderr)
    src.open()
    try:
        poses, bad = measure(src, args.seconds)
    finally:
        src.close()
    if len(poses) < 10:
        raise UserError(f"calibrate: only {len(poses)} valid frames in {args.seconds:g} s "
                        f"({bad} invalid): is the body tracked and named right?")
    xs, ys = [p.x for p in poses], [p.y for p in poses]
    yaw = circular_mean([p.theta for p in poses])
    spread_mm = 1000.0 * max(statistics.pstdev(xs), statistics.pstdev(ys))
    if spread_mm > args.max_spread_mm:
        raise UserError(f"calibrate: positions scatter {spread_mm:.1f} mm (> "
                        f"{args.max_spread_mm:g} mm): the robot moved, or tracking is noisy")
    measured = (statistics.fmean(xs), statistics.fmean(ys), yaw)
    target.origin = solve_origin(measured, known_rad, target)
    target.notes = {"source": args.source, "frames": len(poses), "invalid_frames": bad,
                    "spread_mm": round(spread_mm, 3), "placed_at": list(known),
                    "measured_body_pose": [measured[0], measured[1], math.degrees(yaw)],
                    "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    save_calibration(target, args.out)
    x0, y0, yaw0 = target.origin
    print(f"world origin at ({x0:.4f}, {y0:.4f}) m, x axis at {math.degrees(yaw0):.2f} deg in "
          f"the mocap frame; {len(poses)} frames, spread {spread_mm:.2f} mm", file=sys.stderr)
    print(args.out)
    return 0
