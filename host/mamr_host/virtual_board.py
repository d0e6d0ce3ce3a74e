"""A virtual UNO: the SIL build of the firmware core behind a pseudo-terminal.

``mamr-host virtual-board`` creates a pty pair, prints the path of the terminal end on its first
line (or of a stable symlink, with ``--link``), and serves the firmware on the other end with the
real protocol at the real frame sizes: bytes written to the pty go to ``mamr_core_rx``, every
byte ``mamr_core_tx`` produces comes back, paced at the UART's baud rate (10 bits per byte) so
a TELEMETRY takes as long on the wire as on the UNO. The core's clock is the host's monotonic
clock in microseconds. ``mamr-host stream --port pty:PATH`` cannot tell it from a board.

With ``reset_on_open`` it behaves like a genuine UNO, whose DTR line resets it whenever a host
opens the port: the core restarts from its EEPROM image (RAM settings gone, mode IDLE) at every
open, detected as the pty's hang-up state ending (the board keeps no terminal fd of its own
then). End-to-end tests use it to prove a workflow survives the reset.

Pulling the cable is simulated by :meth:`VirtualBoard.unplug` (``SIGUSR1`` to the CLI): the pty
closes (the host's reads fail, as with a USB unplug) and a new pair appears after a pause,
behind the same ``--link`` symlink, the way ``/dev/serial/by-id/...`` comes back. The firmware
keeps running through it, as a battery-powered UNO does.

:class:`BoardEngine` is the core plus its clock, without a pty; ``sil:`` links use it in-process.
"""

from __future__ import annotations

import logging
import os
import select
import threading
import time
import tty
from pathlib import Path

from .protocol import DEFAULT_BAUD

log = logging.getLogger(__name__)

#: The ATmega328P's EEPROM: an image file larger than this cannot have come from a board.
EEPROM_BYTES = 1024


class BoardEngine:
    """One firmware core on the wall clock: feed bytes in, take bytes out, read outputs."""

    def __init__(self, eeprom: bytes | None = None, eeprom_path: str | Path | None = None,
                 clock=time.monotonic, library: str | Path | None = None) -> None:
        """``library``: a core library built from another table
        (:func:`mamr_host.sil.spec_library.sil_library_for_spec`); default: the committed one."""
        from .sil.core import FirmwareCore
        from .errors import UserError
        self.eeprom_path = Path(eeprom_path) if eeprom_path else None
        self.eeprom_error = ""  # why the last SAVE could not be written to eeprom_path
        if eeprom is None and self.eeprom_path and self.eeprom_path.exists():
            try:
                eeprom = self.eeprom_path.read_bytes()
            except OSError as exc:
                raise UserError(f"EEPROM image {self.eeprom_path}: cannot read "
                                f"({exc.strerror})") from None
        if eeprom is not None and len(eeprom) > EEPROM_BYTES:
            # The core takes a uint16 length: 64 KiB + n would wrap to n and read as BLANK.
            raise UserError(f"EEPROM image {self.eeprom_path or '(bytes)'}: {len(eeprom)} bytes, "
                            f"expected at most {EEPROM_BYTES} (the UNO's EEPROM)")
        self.core = FirmwareCore(eeprom=eeprom, library=library)
        self.eeprom = eeprom
        self._clock = clock
        self._t0 = clock()
        self.bytes_in = 0
        self.bytes_out = 0

    def now_us(self) -> int:
        return int((self._clock() - self._t0) * 1e6) & 0xFFFFFFFF

    def reset(self) -> None:
        """An MCU reset: RAM gone, parameters reloaded from the EEPROM image, clock from 0."""
        self.core.init(self.eeprom)
        self._t0 = self._clock()

    def feed(self, data: bytes, cap: int = 4096) -> bytes:
        """Bytes from the host; returns what the core sends back right away (<= ``cap``)."""
        self.bytes_in += len(data)
        self.core.rx(data, self.now_us())
        return self._out(cap)

    def poll(self, cap: int = 4096) -> bytes:
        """Let time pass (pose timeout -> SAFE); returns what the core wants to send."""
        self.core.poll(self.now_us())
        return self._out(cap)

    def _out(self, cap: int = 4096) -> bytes:
        image = self.core.take_eeprom()
        if image is not None:
            self.eeprom = image
            if self.eeprom_path:
                try:
                    self.eeprom_path.write_bytes(image)
                    self.eeprom_error = ""
                except OSError as exc:  # the board's EEPROM took it; the file did not
                    self.eeprom_error = f"{self.eeprom_path}: cannot write ({exc.strerror})"
                    log.error("EEPROM image %s", self.eeprom_error)
        if cap <= 0:
            return b""
        out = self.core.tx(cap)
        self.bytes_out += len(out)
        return out

    def outputs(self):
        return self.core.outputs()


class VirtualBoard:
    """The engine served on a pty pair; :meth:`serve` runs until :meth:`stop`."""

    def __init__(self, link: str | Path | None = None, baud: int = DEFAULT_BAUD,
                 eeprom_path: str | Path | None = None, engine: BoardEngine | None = None,
                 reset_on_open: bool = False) -> None:
        from .errors import UserError
        self.reset_on_open = reset_on_open
        self.resets = 0  # resets caused by a host opening the port
        self._host_open = False
        self.link = Path(link) if link else None
        if self.link is not None and self.link.exists() and not self.link.is_symlink():
            raise UserError(f"--link {self.link} exists and is not a symlink: refusing to "
                            f"replace it")
        self.engine = engine or BoardEngine(eeprom_path=eeprom_path)
        self.byte_time = 10.0 / baud if baud else 0.0  # s per byte on the wire (8N1)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._master = self._slave = -1
        self.tty_path = ""
        self.unplugs = 0
        self._open_pty()

    @property
    def path(self) -> str:
        """What a host opens: the symlink when there is one, else the pty itself."""
        return str(self.link) if self.link else self.tty_path

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        # Raw mode before any host opens it: no echo, no CR/LF mangling, 0x00 passes through.
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.tty_path = os.ttyname(slave)
        if self.reset_on_open:
            # no fd of our own on the terminal end: the master then reports a hang-up whenever
            # no host has it open, so an open is seen as that state ending
            os.close(slave)
            self._slave = -1
            self._host_open = False
        if self.link:
            tmp = self.link.with_name(self.link.name + ".new")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self.tty_path)
            os.replace(tmp, self.link)  # atomic: a host never sees the link missing

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1

    def unplug(self, down_s: float = 0.5) -> None:
        """Simulate a pulled USB cable: pty gone for ``down_s`` s, then a new one."""
        with self._lock:
            self._close_pty()
            self.unplugs += 1
        time.sleep(down_s)
        with self._lock:
            self._open_pty()
        log.info("cable back: %s -> %s", self.path, self.tty_path)

    def _feed_frames(self, data: bytes, out: bytearray) -> None:
        """Hand the core one frame at a time, draining its output after each, as the UNO's
        loop does (it reads the UART byte by byte and sends as it goes), so two POSE frames
        read together do not overwrite each other's TELEMETRY."""
        start = 0
        while start < len(data):
            end = data.find(b"\x00", start)
            end = len(data) if end < 0 else end + 1
            out += self.engine.feed(data[start:end])
            start = end

    def _write_paced(self, buf: bytearray, now: float) -> None:
        """Write what the UART would have shifted out by ``now`` (10 bits per byte)."""
        if self.byte_time:
            budget = int((now - self._tx_clock) / self.byte_time)
            if budget <= 0:
                return
        else:
            budget = len(buf)
        n = min(budget, len(buf))
        try:
            written = os.write(self._master, bytes(buf[:n]))
        except BlockingIOError:
            written = 0
        except OSError:
            written = n  # host gone mid-frame: the bytes are lost, as on an unplugged cable
        del buf[:written]
        # The line idles when there is nothing to send; it cannot bank time for a burst.
        self._tx_clock = now if not buf else self._tx_clock + written * self.byte_time

    def _watch_opens(self, master: int) -> None:
        """reset_on_open: reset the core when a host has just opened the port (DTR pulse)."""
        poller = select.poll()
        poller.register(master, select.POLLIN)
        hung_up = any(ev & select.POLLHUP for _fd, ev in poller.poll(0))
        if hung_up:
            self._host_open = False
        elif not self._host_open:
            self._host_open = True
            self.engine.reset()
            self.resets += 1
            log.info("host opened the port: board reset (%d)", self.resets)

    def serve(self) -> None:
        """Serve until :meth:`stop`: host bytes to the core, core bytes back, time passing."""
        out = bytearray()
        self._tx_clock = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                master = self._master
            if master < 0:
                out.clear()
                time.sleep(0.01)
                continue
            try:
                ready, _, _ = select.select([master], [], [], 0.0005 if out else 0.002)
            except (OSError, ValueError):
                continue  # the pty was closed under us by unplug()
            with self._lock:
                if self._master != master:
                    out.clear()
                    continue
                idle = not out
                if self.reset_on_open:
                    self._watch_opens(master)
                if ready:
                    try:
                        data = os.read(master, 4096)
                    except BlockingIOError:
                        data = b""
                    except OSError:
                        data = b""  # EIO: no host has the terminal open right now
                        time.sleep(0.005)
                    if data:
                        self._feed_frames(data, out)
                out += self.engine.poll()
                if out and idle:
                    self._tx_clock = time.monotonic()  # the UART starts shifting now
                if out:
                    self._write_paced(out, time.monotonic())

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.stop()
        with self._lock:
            self._close_pty()
        if self.link:
            try:
                if self.link.is_symlink():
                    self.link.unlink()
            except OSError:
                pass

    def start_thread(self) -> threading.Thread:
        """Serve in a daemon thread (tests); returns it."""
        th = threading.Thread(target=self.serve, name="virtual-board", daemon=True)
        th.start()
        return th
