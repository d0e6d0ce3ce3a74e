"""The stream's heading check (mamr_host.heading_check): a robot that does not move along the
heading the mocap reports (a wrong body_yaw, sideways rigid-body axes) is found on its straight,
unbraked runs and the stream STOPs it; a right heading, reversing, braked pivots and turns are
not findings. End to end: `mamr-host stream` on the virtual board with the sim source's heading
biased (`heading_bias=`, a mis-calibrated mocap)."""

from __future__ import annotations

import math
import re
import subprocess
import sys

import pytest
from mamr_host.heading_check import HeadingCheck, wrap_deg
from mamr_host.runlog import events, read_run_log

CLI = [sys.executable, "-m", "mamr_host.cli"]


def drive_straight(check, *, heading_deg, motion_deg, drive=4.5, n=200, step=0.005, t0=0.0,
                   x0=0.0, y0=0.0, brakes=(0, 0), noise=None):
    """n rows 10 ms apart of a robot moving ``step`` m a row along ``motion_deg`` while the
    mocap reports ``heading_deg``."""
    found = None
    for k in range(n):
        x = x0 + k * step * math.cos(math.radians(motion_deg))
        y = y0 + k * step * math.sin(math.radians(motion_deg))
        th = heading_deg
        if noise is not None:
            x, y, th = x + noise[k % len(noise)], y - noise[(k + 3) % len(noise)], th + 0.3 * \
                math.copysign(1.0, noise[k % len(noise)])
        found = check.feed(t0 + 0.01 * k, x, y, th, drive, *brakes) or found
    return found


def test_wrap():
    assert [wrap_deg(a) for a in (0, 180, -180, 190, -190, 540, 359.5)] == \
        [0, 180, 180, -170, 170, 180, -0.5]


@pytest.mark.parametrize("heading", [0.0, 37.0, -120.0, 179.0])
def test_a_right_heading_is_no_finding_forward_or_reversing(heading):
    check = HeadingCheck()
    noise = [0.0015, -0.001, 0.0005, -0.002, 0.001]  # mm-level mocap noise
    assert drive_straight(check, heading_deg=heading, motion_deg=heading, noise=noise) is None
    assert drive_straight(check, heading_deg=heading, motion_deg=heading + 180.0, drive=-4.5,
                          x0=1.0, noise=noise) is None  # reversing: moves against its heading
    s = check.summary()
    assert s["segments"] >= 10 and abs(s["worst_deg"]) < 5 and s["finding"] is None


@pytest.mark.parametrize("bias", [90.0, -60.0, 180.0, 40.0])
def test_a_wrong_heading_is_found_with_its_error(bias):
    check = HeadingCheck()
    found = drive_straight(check, heading_deg=10.0 + bias, motion_deg=10.0)
    assert found is not None
    assert abs(wrap_deg(found.offset_deg + bias)) < 1.0  # motion - reported = -bias
    assert found.t < 0.65  # three segments of 10 cm at 0.5 m/s: 0.6 s
    assert f"add {wrap_deg(-bias):+.0f} deg to it" in found.message()
    # and it is said once
    assert drive_straight(check, heading_deg=10.0 + bias, motion_deg=10.0, t0=5.0) is None


def test_small_errors_braked_pivots_and_turns_are_not_findings():
    check = HeadingCheck()
    # 20 deg off: under the tolerance, not a finding (the robot then parks 20 deg off: the
    # check is for gross errors; calibrate measures body_yaw for the small ones)
    assert drive_straight(check, heading_deg=20.0, motion_deg=0.0) is None
    # a braked pivot moves the centre sideways to the heading: never judged
    assert drive_straight(check, heading_deg=0.0, motion_deg=90.0, brakes=(1, 0)) is None
    assert drive_straight(check, heading_deg=0.0, motion_deg=90.0, brakes=(0, 1)) is None
    # not driven (pushed by hand, coasting with the drive off): never judged
    assert drive_straight(check, heading_deg=0.0, motion_deg=90.0, drive=0.0) is None
    # turning faster than max_turn_deg per segment: restarts, never judged
    turning = HeadingCheck()
    for k in range(300):
        turning.feed(0.01 * k, 0.005 * k, 0.0, 90.0 + 0.5 * k, 4.5, 0, 0)
    assert turning.judged == [] and turning.finding is None


def test_one_odd_segment_between_good_ones_is_not_enough():
    """A bump or a push: one stretch off, then right again, repeatedly, is never a finding."""
    # (segments of 10 cm: 20 rows of 5.1 mm each)
    check = HeadingCheck()
    x = y = t = 0.0
    check.feed(t, x, y, 0.0, 4.5, 0, 0)  # where the first segment starts
    for motion in (0.0, 80.0, 0.0, 80.0, 0.0, 80.0):
        for _ in range(20):  # one segment of 10.2 cm
            x += 0.0051 * math.cos(math.radians(motion))
            y += 0.0051 * math.sin(math.radians(motion))
            t += 0.01
            assert check.feed(t, x, y, 0.0, 4.5, 0, 0) is None
    assert sum(abs(a) > 25 for a in check.judged) == 3 and check.finding is None


def _stream(port, log, *extra, timeout=90.0):
    return subprocess.run([*CLI, "stream", "--port", port, "--goal", "3,0,0", "--log", str(log),
                           "--quiet", *extra], capture_output=True, text=True, timeout=timeout,
                          check=False)


@pytest.fixture
def port(vb):
    return f"pty:{vb.path}"


def test_stream_stops_a_robot_whose_heading_is_off(port, tmp_path):
    log = tmp_path / "off.csv"
    # It stands at -60 deg and the mocap says 0: it believes itself aligned with the goal
    # line and drives off along -60 deg with its brakes released, as a robot whose body_yaw is
    # 60 deg off does.
    out = _stream(port, log, "--source", "sim?c0=0,0,-60&heading_bias=60", "--duration", "40")
    assert out.returncode == 3, out.stderr
    assert "stopped by the heading check" in out.stderr and "body_yaw" in out.stderr
    meta, rows = read_run_log(log)
    texts = [e for _t, e in events(rows)]
    found = [e for e in texts if e.startswith("heading check:")]
    assert len(found) == 1, texts
    fix = float(re.search(r"add ([-+]\d+) deg to it", found[0]).group(1))
    assert abs(fix + 60) <= 8, found[0]  # the bias, give or take the rollers' slip
    assert "STOP (ACK)" in texts and "end: heading check" in texts
    t_found = [t for t, e in events(rows) if e.startswith("heading check:")][0]
    print(f"found at {t_found:.1f} s")
    assert t_found < 30.0  # three straight runs of 10 cm at ALIGN's ~0.1 m/s, between brake pulses


def test_warn_drives_on(port, tmp_path):
    out = _stream(port, tmp_path / "warn.csv", "--source", "sim?c0=0,0,-60&heading_bias=60",
                  "--duration", "15", "--heading-check", "warn")
    assert out.returncode == 0, out.stderr
    assert "warning: the robot moves at -6" in out.stderr  # -60 give or take the slip
    assert "run ended (duration)" in out.stderr


class _Log:
    def __init__(self):
        self.texts = []

    def event(self, text, t=None):
        self.texts.append(text)


@pytest.mark.parametrize("mode, said, stops", [("stop", 1, True), ("warn", 1, False),
                                               ("off", 0, False)])
def test_the_streams_modes(mode, said, stops, tmp_path):
    """What the stream does with a finding, per --heading-check (rows of a robot driving along
    y while its heading reads 0)."""
    from mamr_host.stream import StreamConfig, Streamer

    warned = []
    s = Streamer(StreamConfig(port="pty:none", source="sim", log_path=str(tmp_path / "x.csv"),
                              heading_check=mode), warn=warned.append)
    log = _Log()
    for k in range(100):
        s._check_heading(log, {"t": 0.01 * k, "x": 0.0, "y": 0.005 * k, "theta": 0.0,
                               "drive": 4.5, "brake1": 0, "brake2": 0})
    assert len(log.texts) == len(warned) == said
    assert (s.stop_requested == "heading check") == stops
    assert bool(s.result.heading_check.get("message")) == bool(said)


def test_a_right_heading_parks_without_a_finding(port, tmp_path):
    log = tmp_path / "ok.csv"
    out = _stream(port, log, "--source", "sim?c0=0,0.3,0&speed=4&noise=0.0005&noise_deg=0.2",
                  "--free-x", "--stop-when-parked", "0.6", "--duration", "30")
    assert out.returncode == 0, out.stderr
    meta, rows = read_run_log(log)
    assert not [e for _t, e in events(rows) if e.startswith("heading check")]


def test_a_reversed_heading_averages_to_180_not_0():
    """Misalignments either side of +-180 (a rigid body defined backwards, in noise) are one
    direction: the finding says 180, not their arithmetic median near 0."""
    check = HeadingCheck()
    x = t = 0.0
    found = None
    check.feed(t, x, 0.0, 181.0, 4.5, 0, 0)
    for heading in (181.0, 178.0, 178.0):  # moving along +x: motion - heading +179, -179.5, -178
        for _ in range(20):  # 20 rows of 5.1 mm: one segment each
            x += 0.0051
            t += 0.01
            found = check.feed(t, x, 0.0, heading, 4.5, 0, 0) or found
    assert found is not None and [round(a) for a in found.segments] == [179, -180, -178]
    assert abs(wrap_deg(found.offset_deg - 180.0)) < 1.0
    assert "add +180 deg to it" in found.message()
