"""The virtual board's serial timing (mamr_host.virtual_board.UnoSerial) against the real image.

A burst of requests written at once is answered by the UNO only as fast as its UART and loop
allow; what the core's 4-slot reply queue cannot hold meanwhile is counted in tx_overruns. The
virtual board must lose the same frames: the same bursts go to the uno build in simavr and to
the model, and the answers must agree within one frame (the model's loop costs are averages).
"""

from __future__ import annotations

import pytest
from mamr_host import protocol as P
from mamr_host.pil import PilBoard
from mamr_host.virtual_board import BoardEngine, UnoSerial

BOOT_US = 50_000


def info_burst(n: int) -> bytes:
    return b"".join(P.encode_frame("INFO_REQ", s) for s in range(1, n + 1))


def pose_burst(n: int) -> bytes:
    return b"".join(P.encode_frame("POSE", s, t_us=1000 * s, x_um=0, y_um=0, yaw_bam=0, valid=1)
                    for s in range(1, n + 1))


def overruns_after(frames: list) -> int:
    return [f for f in frames if f.name == "TELEMETRY"][-1].fields["tx_overruns"]


def on_the_image(elf, burst: bytes) -> tuple[int, int]:
    with PilBoard(elf) as board:
        board.advance_to_us(BOOT_US)
        board.read()
        board.write(burst)
        board.advance_to_us(BOOT_US + 200_000)
        answers = len(P.FrameReader().feed(board.read()))
        board.write(P.encode_frame("POSE", 999, t_us=900_000, x_um=0, y_um=0, yaw_bam=0, valid=1))
        board.advance_to_us(BOOT_US + 300_000)
        return answers, overruns_after(P.FrameReader().feed(board.read()))


def on_the_model(burst: bytes) -> tuple[int, int]:
    now = [0.0]
    engine = BoardEngine(clock=lambda: now[0])
    wire = UnoSerial(engine, 10 / P.DEFAULT_BAUD, 0.0)
    wire.receive(burst, 0.0)
    out = b""
    while now[0] < 0.2:  # the host's loop reads every 1.3 ms
        now[0] += 0.0013
        out += wire.advance(now[0])
    return len(P.FrameReader().feed(out)), engine.core.counters()["tx_overruns"]


@pytest.mark.parametrize("burst", [info_burst(10), info_burst(20), pose_burst(8),
                                   pose_burst(14)], ids=["info10", "info20", "pose8", "pose14"])
def test_a_burst_is_answered_as_the_uno_answers_it(firmware_elfs, burst):
    n = burst.count(0)
    board = on_the_image(firmware_elfs["uno"], burst)
    model = on_the_model(burst)
    assert sum(board) == n and sum(model) == n  # every request answered or counted
    assert board[1] > 0                         # the burst does overrun the board
    assert abs(model[0] - board[0]) <= 1, (model, board)
