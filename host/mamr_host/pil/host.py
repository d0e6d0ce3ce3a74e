"""Protocol frames over a :class:`PilBoard`'s UART0, in lockstep with simulated time.

What a PIL engine needs around the board: encode and send host frames (``mamr_host.protocol``),
advance simulated time, decode what the firmware answered, and keep a mirror of the PCA9685 so
the drive command can be read at any step.
"""

from __future__ import annotations

from .. import protocol
from ..wire import FrameSender
from .board import PilBoard
from .pca9685 import Pca9685Mirror


class PilHost:
    """The host end of a PIL board's UART0: frames out, simulated time stepped, frames back."""

    def __init__(self, board: PilBoard, *, pca9685_addr: int = 0x60) -> None:
        self.board = board
        self.reader = protocol.FrameReader()
        self.mirror = Pca9685Mirror(pca9685_addr)
        self.sender = FrameSender()

    def send(self, name: str, wait_us: float = 0.0, **fields) -> list[protocol.Frame]:
        """Queue frame ``name`` (next sequence number) on UART0, then :meth:`step` ``wait_us``."""
        self.board.write(self.sender.frame(name, **fields))
        return self.step(wait_us)

    def step(self, us: float) -> list[protocol.Frame]:
        """Advance simulated time by ``us``; return the frames the firmware completed meanwhile."""
        self.board.advance_to_us(self.board.time_us + us)
        return self.collect()

    def collect(self) -> list[protocol.Frame]:
        """Frames completed so far (and bring the PCA9685 mirror up to date)."""
        self.mirror.apply(self.board.i2c_events())
        return self.reader.feed(self.board.read())
