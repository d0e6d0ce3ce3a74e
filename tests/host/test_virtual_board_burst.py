"""The virtual board answers a burst of requests as the UNO does: at the baud rate, through the
core's 4-slot reply queue and a 63-byte TX ring, the rest counted in tx_overruns (not queued
without limit). tests/pil/test_pil_serial_timing.py holds the model against the real image."""

from __future__ import annotations

import time

from mamr_host import protocol as P
from mamr_host.link import open_link
from mamr_host.virtual_board import BoardEngine, UnoSerial, VirtualBoard


def read_frames(link, until, seconds=2.0) -> list:
    reader, frames = P.FrameReader(), []
    deadline = time.monotonic() + seconds
    while not until(frames) and time.monotonic() < deadline:
        frames += reader.feed(link.read(0.05))
    return frames


def test_ten_info_requests_in_one_write_overrun_like_the_board(tmp_path):
    board = VirtualBoard(link=tmp_path / "board")
    board.start_thread()
    try:
        with open_link(f"pty:{board.path}") as link:
            link.write(b"".join(P.encode_frame("INFO_REQ", s) for s in range(1, 11)))
            answers = read_frames(link, lambda f: False, seconds=0.5)
            link.write(P.encode_frame("POSE", 50, t_us=10_000, x_um=0, y_um=0, yaw_bam=0,
                                      valid=1))
            tele = read_frames(link, lambda f: any(x.name == "TELEMETRY" for x in f))
    finally:
        board.close()
    assert {f.name for f in answers} == {"INFO"}
    overruns = [f for f in tele if f.name == "TELEMETRY"][0].fields["tx_overruns"]
    assert 4 <= len(answers) < 10 and overruns == 10 - len(answers)


def test_wire_time_paces_both_directions():
    now = [0.0]
    engine = BoardEngine(clock=lambda: now[0])
    byte = 10 / P.DEFAULT_BAUD
    wire = UnoSerial(engine, byte, 0.0, cpu=False)
    pose = P.encode_frame("POSE", 1, t_us=1000, x_um=0, y_um=0, yaw_bam=0, valid=1)
    wire.receive(pose, 0.0)
    assert wire.advance(len(pose) * byte * 0.999) == b"" and engine.core.steps == 0  # in flight
    assert wire.advance(len(pose) * byte * 1.001) == b"" and engine.core.steps == 1  # arrived
    out = wire.advance((len(pose) + 3.5) * byte)
    assert len(out) == 3                                   # then one byte per byte time back
    now[0] = 1.0
    out += wire.advance(1.0)
    (t,) = P.FrameReader().feed(out)
    assert t.name == "TELEMETRY" and t.fields["pose_seq"] == 1


def test_poses_at_the_mocap_rate_never_overrun():
    now = [0.0]
    engine = BoardEngine(clock=lambda: now[0])
    wire = UnoSerial(engine, 10 / P.DEFAULT_BAUD, 0.0)
    out = b""
    for k in range(1, 201):  # 2 s at 100 Hz, read by the host every 1 ms
        wire.receive(P.encode_frame("POSE", k, t_us=10_000 * k, x_um=0, y_um=0, yaw_bam=0,
                                    valid=1), now[0])
        for _ in range(10):
            now[0] += 0.001
            out += wire.advance(now[0])
    frames = P.FrameReader().feed(out)
    assert len(frames) == 200 and frames[-1].fields["tx_overruns"] == 0
