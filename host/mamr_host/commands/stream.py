"""``mamr-host stream``: run an experiment: mocap poses to the board, telemetry into a run log."""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import time
from pathlib import Path

from .. import validate as V
from ..cliargs import allow_negative_triples
from ..errors import UserError
from ..sources.calibration import load_calibration
from ..live_plot import add_plot_live_option
from ..protocol import DEFAULT_BAUD
from ..scenarios import parse_config
from ..sources import SOURCE_HELP

EPILOG = f"""\
what it does:
  Handshakes with the board (firmware version, protocol and fuzzy-spec hashes: a mismatch is
  refused or warned about by name), sends --goal, then sends every pose of the source as it
  arrives (or at --rate), arms the board (START) right after the first valid one, and logs one
  row per pose with the telemetry that answered it. A lost, repeated, NaN or out-of-range
  frame is sent as an INVALID pose: the firmware skips that step and goes SAFE after its
  timeout; a stale value is never held. A pulled cable is reconnected; Ctrl-C (or SIGTERM)
  sends STOP and closes the log cleanly. Reference: docs/streaming.md.

{SOURCE_HELP}

status line (every 0.5 s, on stderr):
  t, send rate, median round-trip latency (POSE -> its TELEMETRY), mode, brakes, drive force,
  invalid poses sent, poses whose telemetry never came, the board's CRC error count, and
  FAULT <names> when the board has latched a fault (mamr-host info, docs/safety.md).

examples:
  mamr-host stream --port /dev/ttyACM0 --source vicon://192.168.1.10?body=mamr \\
      --goal 2.3,0,0 --calibration lab.json --log runs/park1.csv
  mamr-host stream --port /dev/ttyACM0 --source sim --goal 2.3,0,0 --duration 40   # HIL, no robot
  mamr-host stream --port pty:/tmp/mamr-board --source replay:runs/park1.csv     # virtual board
  mamr-host stream --port sil: --source sim?c0=0,0.63,0 --goal 0,0,0 --free-x --stop-when-parked 1
  mamr-host stream --port /dev/ttyACM0 --source replay:still.csv --param brake_on_raw=32767 \
      --param align_drive_mN=2000 --goal 5,0.1,0      # settings on this connection (UNO resets)
  mamr-host stream --port sil: --source sim --goal 2.3,0,0 --duration 40 --plot-live run.png
                                          # watch it live; the last frame saved to run.png
  mamr-host plot runs/park1.csv                                                  # the figure

exit status: 0 when the run ended as asked and the board acknowledged STOP: PARKED for the
--stop-when-parked time; else the --duration ran out with the board answering; else the source
ended or Ctrl-C. 1 when STOP was not acknowledged (the board may still be armed until its pose
timeout), 2 on bad input, 3 when the run ended otherwise than asked (--stop-when-parked never
reached, the source or Ctrl-C ended it before --duration, or the board never answered a pose).
"""



def register(subparsers) -> None:
    p = subparsers.add_parser(
        "stream", help="stream mocap poses to the board and log the run",
        description="Stream poses from a motion-capture source to the MAMR board, log poses and "
        "telemetry, and show a live status line.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    allow_negative_triples(p)
    p.add_argument("--port", required=True, type=V.port(),
                   help="the board: /dev/ttyACM0 (UNO), pty:PATH (virtual-board) or sil: "
                   "(firmware in this process)")
    p.add_argument("--source", required=True, type=V.source_url(), help="pose source URL (see below)")
    p.add_argument("--goal", metavar="X,Y,THETA", type=V.triple("--goal"),
                   help="goal in m, m, deg, as for `mamr-host sim` (default: the board's goal)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   type=V.param_assignment(),
                   help="set a parameter on this connection before the goal and START "
                   "(repeatable; a UNO resets when the port opens, so settings made by an "
                   "earlier command are gone)")
    p.add_argument("--free-x", action="store_true",
                   help="x is free: park once y and theta converge (the paper's FLC run)")
    p.add_argument("--duration", type=V.positive("s", hi=86400), metavar="S", help="end the run after S seconds")
    p.add_argument("--rate", type=V.number(1, 1000, "Hz"), metavar="HZ",
                   help="send at this fixed rate (the newest frame each tick) instead of at the "
                   "source's own rate")
    p.add_argument("--log", metavar="FILE", type=V.output_file((".csv", ".mcap"), make_parents=True),
                   help="run log (default: runs/stream-YYYYmmdd-HHMMSS.csv; .mcap for MCAP)")
    p.add_argument("--log-format", choices=("csv", "mcap"),
                   help="format of the default log name: csv (default) or mcap (Foxglove; needs "
                   "mamr[mcap]); with --log the extension decides, and must agree")
    p.add_argument("--calibration", metavar="FILE", type=V.input_file(),
                   help="frame calibration from `mamr-host calibrate` (mocap and udp sources)")
    p.add_argument("--no-start", action="store_true",
                   help="do not arm: stream poses with the board in IDLE (check the setup: the "
                   "telemetry shows errors and fuzzy output, nothing moves)")
    p.add_argument("--no-rearm", action="store_true",
                   help="after a reconnect, leave the board SAFE instead of sending START again")
    p.add_argument("--stop-when-parked", type=V.number(0, 3600, "s"), metavar="S",
                   help="end the run S seconds after the board reports PARKED")
    p.add_argument("--baud", type=V.board_baud(), default=DEFAULT_BAUD,
                   help=f"serial speed of the board's build (default {DEFAULT_BAUD}; 500000 for "
                        "uno_500k, 1000000 for uno_1m, which carry ~960 and ~1,000+ poses/s with "
                        "every reply: docs/hardware.md, \"Serial speed\")")
    p.add_argument("--spec", type=V.input_file(), help="local fuzzy spec to compare the board's hash with "
                   "(default: the shipped paper.toml)")
    p.add_argument("--stale-ms", type=V.number(1, 60000, "ms"), help="send an invalid pose after this long without "
                   "a new frame (default: 3 frame periods, at least 50 ms)")
    p.add_argument("--allow-identical", action="store_true",
                   help="accept bit-identical consecutive poses (a system that quantises or "
                   "smooths to exact repeats); by default 3+ in a row count as a frozen bridge")
    add_plot_live_option(p, "the run")
    p.add_argument("--heading-check", choices=("stop", "warn", "off"), default="stop",
                   help="compare where the robot moves with the heading the mocap reports "
                   "(straight runs with the brakes off): stop (default) sends STOP when they "
                   "disagree by more than 25 deg three times in a row (a wrong body_yaw or up "
                   "axis), warn only says so, off skips it")
    p.add_argument("--quiet", action="store_true", help="no status line")
    p.add_argument("--force", action="store_true", help="overwrite an existing --log file")
    p.set_defaults(func=run)


def _log_path(args) -> str:
    if args.log:
        return args.log
    suffix = ".mcap" if args.log_format == "mcap" else ".csv"
    base = Path("runs") / time.strftime("stream-%Y%m%d-%H%M%S")
    path, n = base.with_suffix(suffix), 1
    while path.exists():  # two runs in one second: number the second, never overwrite
        n += 1
        path = base.with_name(f"{base.name}-{n}{suffix}")
    V.check_value(V.output_file(make_parents=True), str(path), "run log")
    return str(path)


def run(args) -> int:
    from ..stream import StreamConfig, Streamer

    if args.log and Path(args.log).exists() and not args.force:
        raise UserError(f"--log {args.log} exists: pass --force to overwrite it, or name a new "
                        f"file (the default, runs/stream-DATE-TIME.csv, is always new)")
    if args.log and args.log_format and Path(args.log).suffix.lower() != f".{args.log_format}":
        raise UserError(f"--log-format {args.log_format} and --log {args.log}: the format is "
                        f"the extension; name the log .{args.log_format} (or drop --log-format)")
    goal = parse_config(args.goal, "--goal") if args.goal else None
    if args.free_x and goal is None:
        raise UserError("--free-x needs --goal X,Y,THETA (x is then ignored)")
    for name in ("duration", "rate"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise UserError(f"--{name}: expected a positive number, found {v}")
    cfg = StreamConfig(
        port=args.port, source=args.source, log_path=_log_path(args), goal=goal,
        params=tuple(args.param),
        free_x=args.free_x, duration=args.duration, rate=args.rate, arm=not args.no_start,
        rearm=not args.no_rearm, stop_after_parked=args.stop_when_parked,
        calibration=load_calibration(args.calibration) if args.calibration else None,
        log_format=args.log_format, baud=args.baud, spec=args.spec,
        stale_timeout=args.stale_ms / 1000.0 if args.stale_ms else None,
        allow_identical=args.allow_identical, heading_check=args.heading_check,
        command_line=shlex.join(["mamr-host", *sys.argv[1:]]))
    tty = sys.stderr.isatty()

    def status(line: str) -> None:
        if args.quiet:
            return
        if tty and line.startswith("t "):
            print("\r" + line, end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def warn(line: str) -> None:
        print(("\n" if tty else "") + f"mamr-host: warning: {line}", file=sys.stderr, flush=True)

    from .. import live_plot

    live = live_plot.start(args, f"mamr-host stream: {args.source} -> {args.port}", goal=goal,
                           warn=warn)
    if live is not None:
        cfg.on_row = live.feed
    streamer = Streamer(cfg, status=status, warn=warn)

    def on_signal(signum, _frame):
        # A second Ctrl-C must not skip STOP: the run ends through _finish either way, and
        # every wait there is bounded (STOP's retries, the telemetry drain).
        if streamer.stop_requested:
            print("\nmamr-host: stopping: STOP is being sent", file=sys.stderr, flush=True)
            return
        streamer.stop_requested = signal.Signals(signum).name

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        r = streamer.run()
    except BaseException:
        if live is not None:
            live.close()
        raise
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    lat, jit = r.latency_ms, r.send_jitter_ms
    print(("\n" if tty else "") +
          f"run ended ({r.ended_by}): {r.poses_sent} poses sent ({r.poses_sent - r.valid_sent} "
          f"invalid), {r.telemetry} telemetry, {r.telemetry_lost} without telemetry, "
          f"{r.reconnects} reconnects, final mode {r.final_mode or '-'}, STOP "
          f"{'acknowledged' if r.stop_acked else 'NOT acknowledged'}", file=sys.stderr)
    if lat:
        print(f"latency ms p50 {lat['p50']:.2f} p99 {lat['p99']:.2f} max {lat['max']:.2f}; "
              f"send jitter ms p50 {jit.get('p50', 0):.2f} p99 {jit.get('p99', 0):.2f} "
              f"max {jit.get('max', 0):.2f}", file=sys.stderr)
    print(cfg.log_path)
    live_plot.end(live, args)
    if not r.stop_acked:
        print("mamr-host: error: the board did not acknowledge STOP: check that it is stopped "
              "(it goes SAFE by its pose timeout)", file=sys.stderr)
        return 1
    code, why = exit_status(args, r)
    if code:
        print(f"mamr-host: error: {why}", file=sys.stderr)
    return code


def exit_status(args, r) -> tuple[int, str]:
    """(status, why) of a run whose STOP was acknowledged: 0 when it ended as asked, else 3."""
    if r.ended_by == "heading check":
        return 3, f"stopped by the heading check: {r.heading_check.get('message', '')}"
    if args.stop_when_parked is not None and r.ended_by != "parked":
        return 3, (f"the run ended by {r.ended_by or 'an error'}, not by PARKED for "
                   f"{args.stop_when_parked:g} s as --stop-when-parked asked (final mode "
                   f"{r.final_mode or '-'})")
    if args.stop_when_parked is None and args.duration is not None and r.ended_by != "duration":
        return 3, f"the run ended by {r.ended_by or 'an error'} before --duration {args.duration:g} s"
    if r.telemetry == 0:
        return 3, "the board never answered a pose (no TELEMETRY in the whole run)"
    return 0, ""
