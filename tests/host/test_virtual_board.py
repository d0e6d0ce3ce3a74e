"""The virtual board: real frames on a pty, a pulled cable, a firmware that runs through it."""

from __future__ import annotations

import os
import threading
import time

import pytest
from mamr_host import protocol as P
from mamr_host.board_client import BoardClient
from mamr_host.link import LinkLost, open_link
from mamr_host.virtual_board import VirtualBoard


@pytest.fixture
def vb(tmp_path):
    board = VirtualBoard(link=tmp_path / "mamr-board")
    board.start_thread()
    yield board
    board.close()


def test_prints_a_path_that_is_a_pty_and_speaks_real_frames(vb):
    assert os.path.islink(vb.path) and os.readlink(vb.path) == vb.tty_path
    with open_link(f"pty:{vb.path}") as link:
        link.write(P.encode_frame("POSE", 1, t_us=1000, x_um=-200_000, y_um=600_000,
                                  yaw_bam=0, valid=1))
        raw = b""
        while raw.count(b"\x00") < 1:
            raw += link.read(1.0)
    frame = P.decode_frame(raw[:raw.index(b"\x00") + 1])
    assert frame.name == "TELEMETRY" and frame.fields["pose_seq"] == 1
    assert len(P.cobs_decode(raw[:raw.index(b"\x00")])) == 3 + frame.message.body_len + 2
    assert frame.fields["e_y_um"] == -600_000  # goal y 0 minus pose y 0.6 m


def test_two_poses_in_one_read_get_two_telemetries(vb):
    with open_link(f"pty:{vb.path}") as link:
        burst = b"".join(P.encode_frame("POSE", s, t_us=1000 * s, x_um=0, y_um=0, yaw_bam=0,
                                        valid=1) for s in (1, 2, 3))
        link.write(burst)
        reader, frames = P.FrameReader(), []
        deadline = time.monotonic() + 2
        while len(frames) < 3 and time.monotonic() < deadline:
            frames += reader.feed(link.read(0.1))
    assert [f.fields["pose_seq"] for f in frames] == [1, 2, 3]
    assert frames[-1].fields["tx_overruns"] == 0


def test_pulled_cable_fails_reads_and_comes_back_on_the_same_link(vb):
    link = open_link(f"pty:{vb.path}")
    client = BoardClient(link)
    client.handshake()
    client.set_param("drive_min_mN", 1234)
    unplug = threading.Thread(target=vb.unplug, args=(0.3,))
    unplug.start()
    with pytest.raises(LinkLost):
        for _ in range(100):
            link.read(0.02)
    link.close()
    unplug.join()
    assert vb.unplugs == 1 and os.readlink(vb.path) == vb.tty_path  # maybe a new number
    with open_link(f"pty:{vb.path}") as again:
        c2 = BoardClient(again)
        c2.handshake()
        assert c2.get_param("drive_min_mN")["value"] == 1234  # the firmware kept running
