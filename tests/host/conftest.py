"""Fixtures shared by the host tests."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest
from mamr_host.runlog import read_run_log
from mamr_host.sources.udp import encode_json
from mamr_host.stream import StreamConfig, Streamer
from mamr_host.virtual_board import VirtualBoard


@pytest.fixture
def vb(tmp_path):
    """A virtual board (firmware core + dynamics) on a pty linked at tmp_path/board, served
    from a thread of this process."""
    board = VirtualBoard(link=tmp_path / "board")
    board.start_thread()
    yield board
    board.close()


class UdpBridge:
    """A free local UDP port, and a mocap bridge that feeds it while a stream runs."""

    def __init__(self) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            self.port = probe.getsockname()[1]

    @property
    def url(self) -> str:
        return f"udp://127.0.0.1:{self.port}?rate=100"

    def stream(self, cfg: StreamConfig, frames: list[dict], delay: float):
        """Run the stream of ``cfg`` while a thread sends ``frames`` (encode_json's keywords)
        10 ms apart, the first ``delay`` s after the stream started logging (its source is
        open by then: frames sent before would be lost, and a cold start, which builds the
        SIL core library, takes seconds); (StreamResult, the log's rows)."""
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        log = Path(cfg.log_path)

        def bridge() -> None:
            deadline = time.monotonic() + 60.0
            while not log.exists() and time.monotonic() < deadline:
                time.sleep(0.005)
            time.sleep(delay)
            for f in frames:
                sender.sendto(encode_json(**f), ("127.0.0.1", self.port))
                time.sleep(0.01)

        th = threading.Thread(target=bridge)
        th.start()
        try:
            result = Streamer(cfg).run()
        finally:
            th.join()
            sender.close()
        return result, read_run_log(cfg.log_path)[1]


@pytest.fixture
def udp_bridge():
    """A :class:`UdpBridge` on a free port."""
    return UdpBridge()
