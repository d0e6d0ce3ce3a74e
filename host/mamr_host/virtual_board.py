"""A virtual UNO: the SIL build of the firmware core behind a pseudo-terminal.

``mamr-host virtual-board`` creates a pty pair, prints the path of the terminal end on its first
line (or of a stable symlink, with ``--link``), and serves the firmware on the other end with the
real protocol at the real frame sizes and the board's timing (:class:`UnoSerial`): bytes
written to the pty reach ``mamr_core_rx`` one at a time at the UART's baud rate (10 bits per
byte), the core's answers pass through a TX ring the size of the UNO's and leave at the baud
rate, so a TELEMETRY takes as long on the wire as on the UNO and a burst of requests overruns
the core's reply queue as it does on the board. The core's clock is the host's monotonic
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

    def now_us(self, at: float | None = None) -> int:
        """The core's clock in us at ``at`` (a time of ``clock``; default: now)."""
        t = self._clock() if at is None else at
        return int((t - self._t0) * 1e6) & 0xFFFFFFFF

    def reset(self) -> None:
        """An MCU reset: RAM gone, parameters reloaded from the EEPROM image, clock from 0."""
        self.core.init(self.eeprom)
        self._t0 = self._clock()

    def feed(self, data: bytes, cap: int = 4096, at: float | None = None) -> bytes:
        """Bytes from the host (received at ``at``, default now); returns what the core sends
        back right away (<= ``cap``)."""
        self.bytes_in += len(data)
        self.core.rx(data, self.now_us(at))
        return self._out(cap)

    def poll(self, cap: int = 4096, at: float | None = None) -> bytes:
        """Let time pass (pose timeout -> SAFE); returns what the core wants to send."""
        self.core.poll(self.now_us(at))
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

#: The UNO's UART rings (firmware/src/mamr_uart.cpp: RING 64, one slot kept empty) and the
#: most the loop moves per call (firmware/src/main.cpp: 32-byte buffers in pump_rx/pump_tx).
UART_RING_ROOM = 63
LOOP_CHUNK = 32
#: What the UNO's loop costs, in seconds, as measured on the uno build in simavr
#: (tests/pil/test_pil_serial_timing.py compares bursts with the real image): a pass with nothing to
#: do; an rx call that ran a control step (a POSE) or took another frame; a tx call that encoded
#: a new frame. Without them a burst of requests would be answered faster than the board does.
#: The step's rx call and the TELEMETRY's tx call are benchmarks/RESULTS.md's means over the
#: full parking run, rounded (tests/pil/test_pil_serial_timing.py keeps them within 10 % of it).
#: The step's rx call is the frame end's: the work ahead (the tracker, then the step on a copy of
#: the controller) runs in the calls of earlier bytes, which the model charges nothing, as it
#: charges no received byte. LATER_S is the work a step leaves for after its reply (the speed
#: loop's integration, mamr_core_idle at the pass's end), RESULTS.md's mean too.
LOOP_PASS_S = 43e-6
RX_STEP_S = 88e-6
RX_FRAME_S = 50e-6
TX_FRAME_S = 64e-6
LATER_S = 63e-6


class UnoSerial:
    """The UNO's serial path in time: host bytes reach the UART at the baud rate, the firmware's
    loop reads them, runs the core and moves its answers into a 63-byte TX ring only as it has
    room, taking the time the board's loop takes, and the ring drains at the baud rate. So a
    burst of requests is answered as the board answers it: what does not fit into the core's
    reply queue meanwhile is lost and counted in ``tx_overruns``.

    Time is the caller's (seconds on the engine's clock), so the model is deterministic;
    ``byte_time`` 0 means an infinitely fast wire, ``cpu=False`` an infinitely fast MCU.
    """

    def __init__(self, engine: BoardEngine, byte_time: float, now: float,
                 cpu: bool = True) -> None:
        self.engine = engine
        self.byte_time = byte_time
        self.cpu = cpu
        self._rx_wire = bytearray()  # host bytes still being shifted in
        self._rx_ring = bytearray()  # received, not yet read by the loop
        self._tx_ring = bytearray()  # handed to the UART, not yet on the wire
        self._rx_start = now         # when rx_wire[0] starts arriving (the line is free then)
        self._tx_start = now         # when tx_ring[0] starts leaving (the line is free then)
        self._pass_at = now          # when the loop can start its next pass
        self._core_has_more = False  # the core may have bytes the ring had no room for
        self._frame_open = False     # the core's last tx bytes ended inside a frame
        self.now = now

    def clear(self, now: float) -> None:
        """A new cable: nothing in flight."""
        self._rx_wire.clear()
        self._rx_ring.clear()
        self._tx_ring.clear()
        self._rx_start = self._tx_start = self._pass_at = self.now = now

    def _rx_event(self) -> tuple[float, int]:
        """(when, bytes): the next frame end (or the last byte) on the way in. Bytes inside a
        frame reach the core with its end: the core acts on whole frames only."""
        if not self._rx_wire:
            return float("inf"), 0
        end = self._rx_wire.find(0)
        n = end + 1 if end >= 0 else len(self._rx_wire)
        return self._rx_start + n * self.byte_time, n

    def _loop_due(self) -> float:
        """When the loop next has work: bytes to read, or core bytes and room in the ring."""
        room = len(self._tx_ring) < UART_RING_ROOM
        return self._pass_at if self._rx_ring or (self._core_has_more and room) else float("inf")

    def _room_due(self) -> float:
        """When a full ring frees a byte for a core with more to send (else inf)."""
        if self._core_has_more and len(self._tx_ring) >= UART_RING_ROOM:
            return self._tx_start + self.byte_time
        return float("inf")

    def next_event(self) -> float:
        """When the model next changes state (inf: idle; bytes merely leaving do not count)."""
        return min(self._rx_event()[0], self._loop_due(), self._room_due(),
                   self._tx_start + self.byte_time if self._tx_ring else float("inf"))

    def receive(self, data: bytes, now: float) -> None:
        """Bytes the host wrote at ``now``; the first starts on the wire then if the line idles."""
        if not self._rx_wire:
            self._rx_start = max(now, self._rx_start)
        self._rx_wire += data

    def _drain(self, t: float, sent: bytearray) -> None:
        """The bytes of the TX ring that are out on the wire by ``t``."""
        if not self._tx_ring:
            return
        if self.byte_time:
            n = min(len(self._tx_ring), int((t - self._tx_start) / self.byte_time + 1e-6))
            # (the margin: monotonic seconds are large, their differences lose ~1e-11 s)
        else:
            n = len(self._tx_ring)
        if n > 0:
            sent += self._tx_ring[:n]
            del self._tx_ring[:n]
            self._tx_start += n * self.byte_time

    def advance(self, now: float) -> bytes:
        """Run the board up to ``now``; returns the bytes that reached the host meanwhile."""
        sent = bytearray()
        while True:
            (t_rx, n), t_loop, t_room = self._rx_event(), self._loop_due(), self._room_due()
            t = min(t_rx, t_loop, t_room)
            if t > now:
                break
            self._drain(t, sent)
            if t_rx <= t_loop and t_rx <= t_room:
                self._rx_ring += self._rx_wire[:n]
                del self._rx_wire[:n]
                self._rx_start = t_rx
            elif t_loop <= t_room:
                self._loop(t_loop)
        self._drain(now, sent)
        if self._pass_at <= now:
            self._loop(now)  # the loop keeps coming round: the core's timers run
        self.now = max(self.now, now)
        return bytes(sent)

    def _loop(self, t: float) -> None:
        """One pass of the firmware's loop from ``t``: pump_rx (two chunks), poll, pump_tx."""
        t = max(t, self._pass_at)
        cpu = 1.0 if self.cpu else 0.0
        cost = cpu * LOOP_PASS_S
        later = False  # a step ran: its later work follows the pass's tx
        for _ in range(2):
            if not self._rx_ring:
                break
            chunk = bytes(self._rx_ring[:LOOP_CHUNK])
            del self._rx_ring[:LOOP_CHUNK]
            steps = self.engine.core.steps
            self.engine.feed(chunk, cap=0, at=t)
            self._core_has_more = True
            if self.engine.core.steps != steps:
                cost += cpu * RX_STEP_S
                later = True
            elif 0 in chunk:
                cost += cpu * RX_FRAME_S
        room = min(UART_RING_ROOM - len(self._tx_ring), LOOP_CHUNK)
        out = self.engine.poll(cap=room, at=t + cost)
        if out:
            # each frame this call started was encoded by it
            cost += cpu * ((not self._frame_open) + out[:-1].count(0)) * TX_FRAME_S
            self._frame_open = out[-1] != 0
            if not self._tx_ring:  # the UART starts shifting once the last byte is out
                self._tx_start = max(t + cost, self._tx_start)
            self._tx_ring += out
        self._core_has_more = len(out) == room
        if later:
            cost += cpu * LATER_S
        self._pass_at = t + cost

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

    def _to_host(self, buf: bytearray) -> None:
        """Write what reached the host's end of the wire; a full pty keeps the rest for later."""
        if not buf:
            return
        try:
            written = os.write(self._master, bytes(buf))
        except BlockingIOError:
            written = 0
        except OSError:
            written = len(buf)  # host gone mid-frame: the bytes are lost, as on an unplugged cable
        del buf[:written]

    def _watch_opens(self, master: int) -> bool:
        """reset_on_open: reset the core when a host has just opened the port (DTR pulse);
        True when it did."""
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
            return True
        return False

    def serve(self) -> None:
        """Serve until :meth:`stop`: host bytes to the core and the core's bytes back, both at
        the baud rate through :class:`UnoSerial`, time passing in between."""
        clock = self.engine._clock
        wire = UnoSerial(self.engine, self.byte_time, clock())
        to_host = bytearray()
        while not self._stop.is_set():
            with self._lock:
                master = self._master
            if master < 0:
                to_host.clear()
                wire.clear(clock())
                time.sleep(0.01)
                continue
            # wake for the next byte event, else every 2 ms for the core's timers
            wait = min(max(wire.next_event() - clock(), 0.0), 0.002)
            if to_host:
                wait = min(wait, 0.0005)
            try:
                ready, _, _ = select.select([master], [], [], wait)
            except (OSError, ValueError):
                continue  # the pty was closed under us by unplug()
            with self._lock:
                if self._master != master:
                    to_host.clear()
                    wire.clear(clock())
                    continue
                if self.reset_on_open and self._watch_opens(master):
                    to_host.clear()
                    wire.clear(clock())
                if ready:
                    try:
                        data = os.read(master, 4096)
                    except BlockingIOError:
                        data = b""
                    except OSError:
                        data = b""  # EIO: no host has the terminal open right now
                        time.sleep(0.005)
                    if data:
                        wire.receive(data, clock())
                to_host += wire.advance(clock())
                self._to_host(to_host)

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
