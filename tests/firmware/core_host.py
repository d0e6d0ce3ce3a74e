"""The firmware tests' host end of a host-built core: frames in and out, its own clock."""

from __future__ import annotations

from mamr_host import protocol as proto
from mamr_host.sil.hostcore import HostCore
from mamr_host.wire import FrameSender


class CoreHost:
    """The host end of a :class:`HostCore`'s serial line, with its own clock and seq counter."""

    def __init__(self, core: HostCore):
        self.core = core
        self.now_us = 1_000_000
        self.sender = FrameSender(first=1)
        self.reader = proto.FrameReader()

    def send(self, name: str, **fields) -> list[proto.Frame]:
        """Send one frame and return every frame the core answers with."""
        self.core.rx(self.sender.frame(name, **fields), self.now_us)
        return self.drain()

    def drain(self) -> list[proto.Frame]:
        return self.reader.feed(self.core.tx())

    def pose(self, x_um: int, y_um: int, yaw_bam: int, dt_us: int = 10_000, valid: int = 1,
             t_us: int | None = None) -> list[proto.Frame]:
        """Advance the clock by dt_us and send a POSE captured now."""
        self.now_us += dt_us
        t = self.now_us if t_us is None else t_us
        return self.send("POSE", t_us=t & 0xFFFFFFFF, x_um=x_um, y_um=y_um,
                         yaw_bam=yaw_bam & 0xFFFF, valid=valid)

    def set_param(self, name: str, value: int) -> proto.Frame:
        (reply,) = self.send("SET_PARAM", param_id=proto.param_by_name(name).id, value=value)
        return reply


def mode(name: str) -> int:
    """Numeric MODE value by name."""
    return proto.enum_value("MODE", name)
