"""A real UNO on a serial port (opt-in: MAMR_PORT=/dev/ttyACM0 python -m pytest -m hardware).

Nothing here moves the robot: handshake (with the DTR reset), identity, a parameter round trip
restored afterwards, STOP, and 2 s of IDLE streaming from the sim source.
"""

from __future__ import annotations

import os

import pytest
from mamr_host.board_client import BoardClient
from mamr_host.link import open_link
from mamr_host.runlog import data_rows, read_run_log
from mamr_host.stream import StreamConfig, Streamer

PORT = os.environ.get("MAMR_PORT")
pytestmark = [pytest.mark.hardware,
              pytest.mark.skipif(not PORT, reason="set MAMR_PORT to the UNO's serial port")]


def test_real_board_handshake_params_and_stop():
    with open_link(PORT) as link:
        client = BoardClient(link)
        info = client.handshake(wait=5.0)
        assert info.param_count > 0
        assert not [w for w in client.check_identity() if "protocol" in w]
        before = client.get_param("dwell_ms")["value"]
        client.set_param("dwell_ms", before + 1)
        assert client.get_param("dwell_ms")["value"] == before + 1
        client.set_param("dwell_ms", before)
        client.stop()
        assert client.get_info().mode == "STOPPED"


def test_real_board_idle_stream_logs_every_pose(tmp_path):
    log = tmp_path / "idle.csv"
    r = Streamer(StreamConfig(port=PORT, source="sim", log_path=str(log), duration=2.0,
                              arm=False)).run()
    _meta, rows = read_run_log(log)
    seq = rows["seq"][data_rows(rows)]
    assert r.telemetry > 100 and len(seq) == r.poses_sent
