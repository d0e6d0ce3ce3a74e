"""Link transports over real ptys (os.openpty) and the in-process SIL link."""

from __future__ import annotations

import os
import tty

import pytest
from mamr_host import protocol as P
from mamr_host.errors import UserError
from mamr_host.link import LinkLost, SerialLink, SilLink, open_link


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    yield master, path
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_serial_link_moves_every_byte_both_ways(pty_pair):
    master, path = pty_pair
    link = open_link(f"pty:{path}")
    assert isinstance(link, SerialLink) and not link.resets_on_open
    data = bytes(range(256)) * 4  # 0x00 and every other byte value pass untouched
    link.write(data)
    got = b""
    while len(got) < len(data):
        got += os.read(master, 4096)
    assert got == data
    os.write(master, b"\x00hello\x00")
    got = b""
    while len(got) < 7:
        got += link.read(1.0)
    assert got == b"\x00hello\x00"
    assert link.read(0.01) == b""  # timeout: nothing waiting
    link.close()
    link.close()  # idempotent


def test_a_closed_pty_is_link_lost(pty_pair):
    master, path = pty_pair
    link = open_link(path)  # /dev/pts/N is recognised as a pty without the prefix
    assert not link.resets_on_open
    os.close(master)
    with pytest.raises(LinkLost, match="device gone"):
        for _ in range(50):
            link.read(0.02)
    link.close()


def test_a_device_gone_while_the_timeout_is_set_is_link_lost(pty_pair, monkeypatch):
    # The race CI once hit: the cable goes between pyserial's tcsetattr and its custom-baud
    # ioctl (250000 is not a standard rate), and pyserial wraps that EIO in a ValueError. A
    # pty cannot be made to fail at that one ioctl, so the port's reconfiguration raises as
    # pyserial does there.
    import errno
    _master, path = pty_pair
    link = open_link(f"pty:{path}")

    def custom_baud_fails(*_args, **_kwargs):
        try:
            raise OSError(errno.EIO, "Input/output error")
        except OSError as e:
            raise ValueError(f"Failed to set custom baud rate (250000): {e}")

    monkeypatch.setattr(link._ser, "_reconfigure_port", custom_baud_fails)
    with pytest.raises(LinkLost, match="device gone"):
        link.read(0.037)  # a new timeout: pyserial reconfigures the port
    monkeypatch.undo()
    link.close()


def test_missing_port_is_a_one_line_error(tmp_path):
    with pytest.raises(UserError, match=r"no such port .*ttyNOPE.*plugged in"):
        open_link(str(tmp_path / "ttyNOPE"))
    with pytest.raises(UserError, match="no port given"):
        open_link("")


def test_a_serial_port_with_dtr_expects_the_uno_reset(pty_pair):
    _master, path = pty_pair
    with SerialLink(path) as uno:  # as if it were /dev/ttyACM0: opening pulses DTR
        assert uno.resets_on_open
    with SerialLink(path, dtr=False) as held:  # DTR held low: no reset expected
        assert not held.resets_on_open


def test_sil_link_answers_info_in_process():
    link = open_link("sil:")
    assert isinstance(link, SilLink)
    link.write(P.encode_frame("INFO_REQ", 7))
    reader = P.FrameReader()
    frames = []
    for _ in range(20):
        frames += reader.feed(link.read(0.05))
        if frames:
            break
    assert frames[0].name == "INFO"
    assert frames[0].fields["protocol_hash"] == P.PROTOCOL_HASH
