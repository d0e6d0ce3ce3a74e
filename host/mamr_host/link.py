"""Byte transports to a board, behind one small interface chosen by URL.

======================  =====================================================================
``/dev/ttyACM0``, COM3  a real UNO over USB serial (pyserial). Opening the port pulses DTR,
                        which resets a genuine UNO into its bootloader for ~1.5 s; the board
                        client handles that by asking for INFO until the firmware answers.
``pty:/dev/pts/7``      a pseudo-terminal, e.g. ``mamr-host virtual-board``: no reset, no baud
                        (any path under /dev/pts is treated the same way)
``sil:``                the SIL firmware core in this process, on the wall clock: no pty, no
                        thread, no reset (see :mod:`mamr_host.virtual_board`)
======================  =====================================================================

The stream, the board client and the logger see only :class:`ByteLink`: ``write``, ``read``,
``close``. A vanished device (cable pulled, pty closed) raises :class:`LinkLost` from either call;
reopening the same URL is how the stream reconnects.
"""

from __future__ import annotations

import errno
import os
import threading
import time
from abc import ABC, abstractmethod

import serial

from .errors import UserError
from .protocol import DEFAULT_BAUD


class LinkLost(UserError):
    """The device went away (unplugged, pty closed); reopening the URL may bring it back."""


class ByteLink(ABC):
    """A byte pipe to one board (the transport the URL chose; frames are the client's job)."""

    url: str = ""
    #: True when opening the link resets the board (a genuine UNO on USB, DTR).
    resets_on_open: bool = False

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send all of ``data``; raises :class:`LinkLost`."""

    @abstractmethod
    def read(self, timeout: float) -> bytes:
        """Bytes received, waiting up to ``timeout`` s for the first one (b"" when none)."""

    def close(self) -> None:
        """Release the device; safe to call twice."""

    def __enter__(self) -> ByteLink:  # noqa: PYI034 - Self needs Python 3.11
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SerialLink(ByteLink):
    """pyserial port (real UNO, or a pty path)."""

    def __init__(self, path: str, baud: int = DEFAULT_BAUD, pty: bool = False,
                 dtr: bool = True) -> None:
        self.url = f"pty:{path}" if pty else path
        self.path = path
        self.resets_on_open = not pty and dtr
        try:
            ser = serial.Serial()
            ser.port, ser.baudrate, ser.timeout, ser.write_timeout = path, baud, 0, 2.0
            # dtr=False before open keeps DTR low where the OS allows it (no reset); Linux
            # raises DTR inside open() regardless unless HUPCL is off, so expect the reset.
            ser.dtr = dtr
            ser.open()
        except serial.SerialException as exc:
            raise UserError(_open_error(path, exc)) from None
        self._ser = ser
        if not pty and dtr:
            _keep_dtr_after_close(ser)

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(f"{self.path}: write failed, device gone? ({exc})") from None

    def _set_timeout(self, timeout: float) -> None:
        # pyserial reprograms the tty (tcsetattr) on every timeout change: only when it changes.
        if self._ser.timeout != timeout:
            try:
                self._ser.timeout = timeout
            except ValueError as exc:
                # A non-standard baud (250000) is set again by an ioctl; on a device that went
                # away in between, pyserial reports its EIO as "Failed to set custom baud rate".
                if isinstance(exc.__context__, OSError):
                    raise exc.__context__ from None
                raise

    def read(self, timeout: float) -> bytes:
        try:
            self._set_timeout(max(0.0, round(timeout, 3)))
            first = self._ser.read(1)
            if not first:
                return b""
            waiting = self._ser.in_waiting
            return first + (self._ser.read(waiting) if waiting else b"")
        except (serial.SerialException, OSError, TypeError) as exc:
            # pyserial reports a hung-up pty / unplugged USB as "readiness to read but returned
            # no data"; TypeError comes from in_waiting on a closed fd in some versions.
            raise LinkLost(f"{self.path}: read failed, device gone? ({exc})") from None

    def close(self) -> None:
        try:
            self._ser.close()
        except (serial.SerialException, OSError):
            pass


def _keep_dtr_after_close(ser) -> None:
    """Clear HUPCL: closing the port then leaves DTR asserted, so the next open raises no DTR
    edge and a UNO is not reset again (only the first open after plugging in resets it). POSIX
    only; where the OS refuses, the board simply resets on each open (the host copes)."""
    try:
        import termios
    except ImportError:  # Windows: pyserial's DTR state is all there is
        return
    try:
        attrs = termios.tcgetattr(ser.fileno())
        if attrs[2] & termios.HUPCL:
            attrs[2] &= ~termios.HUPCL
            termios.tcsetattr(ser.fileno(), termios.TCSANOW, attrs)
    except (OSError, termios.error, AttributeError, ValueError):
        pass


def _open_error(path: str, exc: Exception) -> str:
    err = getattr(exc, "errno", None)
    text = str(exc)
    if err == errno.ENOENT or "No such file" in text or "could not open port" in text \
            and not os.path.exists(path):
        return (f"no such port {path}: is the board plugged in? (list ports: "
                f"python -m serial.tools.list_ports)")
    if err == errno.EACCES or "Permission denied" in text:
        return (f"permission denied on {path}: add yourself to the dialout group "
                f"(sudo usermod -aG dialout $USER, then log in again)")
    if err == errno.EBUSY or "busy" in text.lower():
        return f"{path} is busy: close the Arduino serial monitor or other program using it"
    return f"cannot open {path}: {text}"


class SilLink(ByteLink):
    """The SIL firmware core in-process: writes feed it, reads drain it (wall-clock time)."""

    resets_on_open = False

    def __init__(self, eeprom: bytes | None = None) -> None:
        from .virtual_board import BoardEngine
        self.url = "sil:"
        self.engine = BoardEngine(eeprom=eeprom)
        self._pending = b""
        self._lock = threading.Lock()  # the stream writes and reads from two threads

    def write(self, data: bytes) -> None:
        with self._lock:
            self._pending += self.engine.feed(data)

    def read(self, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                out, self._pending = self._pending + self.engine.poll(), b""
            if out or time.monotonic() >= deadline:
                return out
            time.sleep(min(0.0005, max(0.0, deadline - time.monotonic())))


def open_link(url: str, baud: int = DEFAULT_BAUD, dtr: bool = True) -> ByteLink:
    """The transport for ``url`` (a serial path, ``pty:PATH`` or ``sil:``)."""
    if not url:
        raise UserError("no port given: --port /dev/ttyACM0 (a UNO), pty:PATH "
                        "(mamr-host virtual-board) or sil: (in-process firmware)")
    if url == "sil:" or url == "sil":
        return SilLink()
    if url.startswith("pty:"):
        return SerialLink(url[4:], baud, pty=True)
    return SerialLink(url, baud, pty=url.startswith("/dev/pts/"), dtr=dtr)
