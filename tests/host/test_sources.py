"""Pose sources and frames: quaternion yaw, axis conventions, calibration, guard, UDP, mocap,
replay and the sim source."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mamr_host.errors import UserError
from mamr_host.sources.calibration import (
    Calibration,
    circular_mean,
    load_calibration,
    quat_yaw,
    save_calibration,
    solve_origin,
    to_z_up,
    wrap,
)
from mamr_host.sources import Pose, PoseGuard, open_source
from mamr_host.sources.replay import ReplaySource
from mamr_host.sources.udp import encode_binary, encode_binary_3d, encode_json

angles = st.floats(-math.pi + 1e-6, math.pi - 1e-6)


def quat_axis(axis, angle):
    """(w, x, y, z) rotating by ``angle`` about unit ``axis``."""
    s = math.sin(angle / 2)
    return (math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s)


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def angdiff(a, b):
    return abs(wrap(a - b))


@given(angles)
def test_yaw_of_pure_z_rotation(yaw):
    assert angdiff(quat_yaw(*quat_axis((0, 0, 1), yaw)), yaw) < 1e-9


@given(angles, st.floats(-0.3, 0.3), st.floats(-0.3, 0.3))
def test_tilt_does_not_leak_into_heading(yaw, roll, pitch):
    # A marker body tilted by roll/pitch about its own axes keeps the heading of its x axis.
    q = qmul(quat_axis((0, 0, 1), yaw), quat_axis((0, 1, 0), pitch))
    q = qmul(q, quat_axis((1, 0, 0), roll))
    assert angdiff(quat_yaw(*q), yaw) < 1e-9


@given(angles)
def test_y_up_rotation_about_y_is_ccw_yaw(a):
    # Y-up (X right, Y up, Z towards the viewer): turning +a about +Y is +a seen from above.
    assert angdiff(quat_yaw(*quat_axis((0, 1, 0), a), up="y"), a) < 1e-9


def test_y_up_position_mapping_is_a_proper_rotation():
    m = np.array([to_z_up(v, "y") for v in np.eye(3)]).T
    assert np.allclose(m @ m.T, np.eye(3)) and np.isclose(np.linalg.det(m), 1.0)
    assert to_z_up((1.0, 2.0, 3.0), "y") == (1.0, -3.0, 2.0)  # height Y becomes z


def test_degenerate_quaternions_give_nan():
    assert math.isnan(quat_yaw(0, 0, 0, 0))
    assert math.isnan(quat_yaw(math.nan, 0, 0, 1))
    assert math.isnan(quat_yaw(*quat_axis((0, 1, 0), -math.pi / 2)))  # x axis points up


def test_unknown_up_axis_is_named():
    with pytest.raises(UserError, match="up axis.*'x'"):
        to_z_up((0, 0, 0), "x")


@settings(max_examples=60)
@given(st.floats(-5, 5), st.floats(-5, 5), angles, st.floats(-3, 3), st.floats(-3, 3), angles,
       angles, st.floats(-0.2, 0.2), st.floats(-0.2, 0.2))
def test_solve_origin_makes_the_placed_pose_read_known(mx, my, myaw, kx, ky, kyaw, body_yaw,
                                                        rx, ry):
    cal = Calibration(body_yaw=body_yaw, ref_point=(rx, ry))
    cal.origin = solve_origin((mx, my, myaw), (kx, ky, kyaw), cal)
    x, y, yaw = cal.planar(mx, my, myaw)
    assert abs(x - kx) < 1e-9 and abs(y - ky) < 1e-9 and angdiff(yaw, kyaw) < 1e-9


def test_reference_point_moves_with_heading():
    cal = Calibration(ref_point=(0.1, 0.0))
    x, y, yaw = cal.planar(1.0, 1.0, math.pi / 2)  # facing +y: G is 0.1 m further along +y
    assert (round(x, 12), round(y, 12), yaw) == (1.0, 1.1, pytest.approx(math.pi / 2))


def test_calibration_file_roundtrip_and_errors(tmp_path):
    cal = Calibration(up="y", origin=(1.0, -2.0, math.radians(30)), body_yaw=math.radians(-90),
                      ref_point=(0.05, 0.01))
    save_calibration(cal, tmp_path / "c.json")
    back = load_calibration(tmp_path / "c.json")
    assert back.up == "y" and back.origin == pytest.approx(cal.origin)
    assert back.body_yaw == pytest.approx(cal.body_yaw) and back.ref_point == cal.ref_point
    (tmp_path / "bad.json").write_text('{"origin": [0, 0, 0], "offset": 1}')
    with pytest.raises(UserError, match="unknown key.*offset"):
        load_calibration(tmp_path / "bad.json")
    with pytest.raises(UserError, match="not found"):
        load_calibration(tmp_path / "none.json")
    (tmp_path / "bin.json").write_bytes(b"\xd9\x8f\x00\xff")
    with pytest.raises(UserError, match="not a text"):
        load_calibration(tmp_path / "bin.json")


def test_circular_mean_across_pi():
    assert abs(abs(circular_mean([math.pi - 0.01, -math.pi + 0.01])) - math.pi) < 1e-9


# --- the guard ----------------------------------------------------------------------------------

def test_guard_rejects_nan_range_repeats_and_frozen_values():
    g = PoseGuard(bound=10.0)
    assert g.check(Pose(0.00, 1.0, 2.0, 0.1, frame=1)).valid
    assert g.check(Pose(0.01, math.nan, 2.0, 0.1, frame=2)).reason.startswith("NaN")
    assert "out of range" in g.check(Pose(0.02, 11.0, 2.0, 0.1, frame=3)).reason
    assert "repeated frame" in g.check(Pose(0.03, 1.0, 2.0, 0.2, frame=1)).reason
    assert "did not advance" in g.check(Pose(0.00, 1.0, 2.0, 0.3, frame=4)).reason
    # The same values over and over with fresh timestamps: a bridge holding its last value.
    results = [g.check(Pose(0.1 + i * 0.01, 3.0, 3.0, 0.0, frame=10 + i)) for i in range(5)]
    assert [r.valid for r in results] == [True, True, True, False, False]
    assert "frozen" in results[-1].reason
    assert g.check(Pose(1.0, 3.0, 3.0, 0.001, frame=20)).valid  # moving again


def test_guard_allows_exact_repeats_when_the_source_says_so():
    g = PoseGuard(exact_repeats_ok=True)
    assert all(g.check(Pose(i * 0.01, 1.0, 1.0, 0.0)).valid for i in range(10))


def test_guard_keeps_the_source_reason():
    p = PoseGuard().check(Pose(0.0, math.nan, math.nan, math.nan, False, "lost tracking: x"))
    assert not p.valid and p.reason == "lost tracking: x"


# --- UDP ----------------------------------------------------------------------------------------

@pytest.fixture
def udp():
    src = open_source("udp://127.0.0.1:0?format=auto&body=mamr")
    src.open()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield src, (lambda data: tx.sendto(data, ("127.0.0.1", src.port)))
    tx.close()
    src.close()


def test_udp_json_binary_and_3d(udp):
    src, send = udp
    send(encode_json(t=1.0, x=0.5, y=-0.25, theta=90.0, frame=1, body="mamr"))
    p = src.read(1.0)
    assert (p.t, p.x, p.y, p.frame, p.valid) == (1.0, 0.5, -0.25, 1, True)
    assert p.yaw == pytest.approx(math.pi / 2)
    send(encode_binary(2.0, 1.5, 2.5, -0.5, frame=2))
    p = src.read(1.0)
    assert (p.t, p.x, p.y, p.yaw, p.frame) == (2.0, 1.5, 2.5, -0.5, 2)
    send(encode_binary_3d(3.0, (1.0, 2.0, 0.3), quat_axis((0, 0, 1), 0.7), frame=3, valid=False))
    p = src.read(1.0)
    assert not p.valid and "lost tracking" in p.reason and (p.x, p.y) == (1.0, 2.0)


def test_udp_other_bodies_are_ignored_and_garbage_is_an_invalid_pose(udp):
    src, send = udp
    send(encode_json(t=1.0, x=9.0, y=9.0, theta=0.0, body="other"))
    send(b"MAMR\x07garbage")
    p = src.read(1.0)
    assert not p.valid and "binary" in p.reason
    send(b'{"t": 1, "x": 1}')
    p = src.read(1.0)
    assert not p.valid and "lacks key" in p.reason
    assert src.bad_datagrams == 2
    assert src.read(0.05) is None  # nothing left: the "other" body never surfaced


def test_udp_y_up_3d_json(tmp_path):
    src = open_source("udp://127.0.0.1:0?up=y")
    src.open()
    try:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.sendto(encode_json(t=0.5, p=[1.0, 0.2, -3.0], q=list(quat_axis((0, 1, 0), 0.4))),
                  ("127.0.0.1", src.port))
        p = src.read(1.0)
        tx.close()
    finally:
        src.close()
    assert (p.x, p.y) == pytest.approx((1.0, 3.0)) and p.yaw == pytest.approx(0.4)


def test_udp_bind_conflict_is_a_clear_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        src = open_source(f"udp://127.0.0.1:{s.getsockname()[1]}")
        with pytest.raises(UserError, match="cannot bind"):
            src.open()


def test_unknown_sources_and_options_are_named():
    with pytest.raises(UserError, match="unknown pose source 'ftp://x'"):
        open_source("ftp://x")
    with pytest.raises(UserError, match=r"unknown option\(s\) \['colour'\]"):
        open_source("udp://:9999?colour=red")
    with pytest.raises(UserError, match="give a port"):
        open_source("udp://localhost")


# --- motioncapture (its mock backend) -------------------------------------------------------------

def test_motioncapture_mock_backend_yaw_and_lost_body():
    pytest.importorskip("motioncapture")
    q = quat_axis((0, 0, 1), math.radians(30))
    body = f"robot(1.5,-0.5,0.1,{q[0]},{q[1]},{q[2]},{q[3]})"
    src = open_source(f"mock://?body=robot&rigid_bodies={body}")
    src.open()
    try:
        p = src.read(2.0)
        p2 = src.read(2.0)
    finally:
        src.close()
    assert p.valid and (p.x, p.y) == pytest.approx((1.5, -0.5), abs=1e-6)
    assert math.degrees(p.yaw) == pytest.approx(30.0, abs=1e-4)
    assert p2.frame > p.frame  # a frame is never handed out twice
    lost = open_source(f"mock://?body=mamr&rigid_bodies={body}")
    lost.open()
    try:
        p = lost.read(2.0)
    finally:
        lost.close()
    assert not p.valid and "'mamr' not in frame" in p.reason and "robot" in p.reason


# --- replay -------------------------------------------------------------------------------------

def test_replay_keeps_timing_order_and_invalid_rows(tmp_path):
    f = tmp_path / "track.csv"
    f.write_text("t,x,y,theta,valid\n0.0,0,0.5,0,1\n0.02,0.01,0.5,1,0\n0.04,0.02,0.49,2,1\n")
    src = ReplaySource(f, speed=2.0)
    src.open()
    t0 = time.monotonic()
    got = []
    while not src.finished:
        p = src.read(0.05)
        if p is not None:
            got.append((p, time.monotonic() - t0))
    assert [p.t for p, _ in got] == [0.0, 0.02, 0.04]
    assert [p.valid for p, _ in got] == [True, False, True]
    assert got[2][0].yaw == pytest.approx(math.radians(2))
    assert got[2][1] >= 0.02 - 1e-3  # released no earlier than its (sped-up) recorded time
    assert src.nominal_rate == pytest.approx(100.0)


def test_replay_file_errors(tmp_path):
    (tmp_path / "a.csv").write_text("time,x,y\n1,2,3\n")
    with pytest.raises(UserError, match=r"lacks \['t', 'theta'\]"):
        ReplaySource(tmp_path / "a.csv").open()
    (tmp_path / "b.csv").write_text("t,x,y,theta\n1,0,0,0\n0.5,0,0,0\n")
    with pytest.raises(UserError, match="backwards"):
        ReplaySource(tmp_path / "b.csv").open()
    with pytest.raises(UserError, match="not found"):
        ReplaySource(tmp_path / "none.csv").open()
    (tmp_path / "bin.csv").write_bytes(b"\xd9\x8f\x00\xff binary")
    with pytest.raises(UserError, match=r"bin.csv: not a text \(UTF-8\) CSV"):
        ReplaySource(tmp_path / "bin.csv").open()


# --- sim ------------------------------------------------------------------------------------------

def test_sim_source_follows_the_commanded_actuators():
    free = open_source("sim?c0=0,0.5,0&speed=20")
    turn = open_source("sim?c0=0,0.5,0&speed=20")
    for s in (free, turn):
        s.open()
        s.on_telemetry({"outputs": 0, "drive_mN": 4000}, 0.0)
    turn.on_telemetry({"outputs": 2, "drive_mN": 4000}, 0.0)  # brake 2 (right) held
    for _ in range(50):
        a, b = free.read(1.0), turn.read(1.0)
    assert a.x > 0.01 and abs(a.yaw) < 1e-6  # straight ahead
    assert b.yaw < -0.02  # braking the right wheel turns the robot clockwise
    assert a.t == pytest.approx(0.5)  # 50 frames at 100 Hz of simulated time


def test_sim_source_assumes_safe_when_the_board_falls_silent():
    src = open_source("sim?c0=0,0.5,0&speed=10")
    src.open()
    src.on_telemetry({"outputs": 0, "drive_mN": 4000}, 0.0)
    src.read(1.0)
    assert src.command == (0, 0, 4.0)
    time.sleep(src.telemetry_timeout + 0.05)  # a pulled cable: no telemetry any more
    src.read(1.0)
    assert src.command == (1, 1, 0.0)  # what the firmware does after timeout_ms


def test_calibrate_command_with_the_mock_mocap(tmp_path, capsys):
    pytest.importorskip("motioncapture")
    from mamr_host.cli import main
    q = quat_axis((0, 1, 0), math.radians(40))  # a Y-up system: heading is about +Y
    body = f"mamr(2.0,0.15,-1.0,{q[0]},{q[1]},{q[2]},{q[3]})"
    out = tmp_path / "lab.json"
    rc = main(["calibrate", "--source", f"mock://?body=mamr&rigid_bodies={body}", "--up", "y",
               # 1.5 s: calibrate wants 10 frames, and a loaded machine (CI) slows the mock's
               # stream well below its rate (0.5 s once left it short)
               "--at", "-0.2,0.6,0", "--seconds", "1.5", "--ref-point", "0.05,0",
               "--out", str(out)])
    assert rc == 0 and capsys.readouterr().out.strip() == str(out)
    cal = load_calibration(out)
    x, y, yaw = cal.from_mocap((2.0, 0.15, -1.0), q)
    assert (x, y) == pytest.approx((-0.2, 0.6)) and abs(yaw) < 1e-6  # mock stores float32
    assert cal.notes["frames"] >= 10 and cal.up == "y"
    assert main(["calibrate", "--source", f"mock://?body=other&rigid_bodies={body}",
                 "--seconds", "0.3", "--out", str(tmp_path / "x.json")]) == 2
    assert "only 0 valid frames" in capsys.readouterr().err
