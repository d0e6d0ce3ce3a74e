"""``PilBoard``: the real firmware image on a simulated ATmega328P, driven in lockstep.

The board is a child process (the harness built by :mod:`mamr_host.pil.build`) that simulates
the MCU only while told to: ``run_until(cycle)`` executes up to that cycle and returns every
event that happened on the way, stamped with its CPU cycle. Simulated time is
``cycle / freq_hz``; nothing here depends on wall time, so runs are deterministic.

Typical lockstep use (what ``mamr-host sim --engine pil`` does each model step)::

    with PilBoard("build/firmware/firmware.elf") as board:
        board.write(pose_frame)              # queued on UART0 RX at 250 kbaud
        board.advance_to_us(t_us)            # simulate the MCU up to the model time
        telemetry = board.read()             # UART0 TX bytes completed by then
        for ev in board.pin_events(): ...    # brake pin changes, stamped in cycles
        for w in board.i2c_writes(): ...     # PCA9685 register writes (drive command)
"""

from __future__ import annotations

import logging
import math
import os
import subprocess
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from ..errors import UserError
from .build import build_harness

log = logging.getLogger(__name__)

F_CPU_HZ = 16_000_000
PROTOCOL_VERSION = "1"
# Event kind names accepted by ``stop_on`` -> the harness's one-letter event kinds.
STOP_KINDS = {"uart": "U", "rx": "R", "pin": "P", "i2c": "I", "pwm": "W", "call": "F",
              "frame_end": "D"}  # frame_end: a TX byte 0x00, the delimiter of a COBS frame


class PilError(UserError):
    """The harness refused a request or died; the message carries its own explanation."""


def uno_pin(pin: int | str) -> str:
    """The ATmega328P port pin behind an Arduino UNO pin: 7 -> "D7", 8 -> "B0", "A0" -> "C0"."""
    if isinstance(pin, str) and pin.upper().startswith("A") and pin[1:].isdigit():
        n = int(pin[1:])
        if 0 <= n <= 5:
            return f"C{n}"
    elif isinstance(pin, int) or (isinstance(pin, str) and pin.isdigit()):
        n = int(pin)
        if 0 <= n <= 7:
            return f"D{n}"
        if 8 <= n <= 13:
            return f"B{n - 8}"
        if 14 <= n <= 19:
            return f"C{n - 14}"
    raise PilError(f"PIL: {pin!r} is not an Arduino UNO pin (0-19 or A0-A5)")


@dataclass(frozen=True)
class UartByte:
    """A UART0 byte: TX stamped when its stop bit left the MCU, RX when the MCU received it."""
    cycle: int
    value: int


@dataclass(frozen=True)
class LostByte:
    """A host byte the MCU never got: ``overrun`` (firmware too slow) or ``rx_off``."""
    cycle: int
    value: int
    reason: str


@dataclass(frozen=True)
class PinEvent:
    """A GPIO level change; ``level`` is 0/1 for an output, ``None`` for an input (Hi-Z)."""
    cycle: int
    port: str
    bit: int
    level: int | None

    @property
    def pin(self) -> str:
        """The pin's name, e.g. ``"D7"`` (Arduino pin 7)."""
        return f"{self.port}{self.bit}"


@dataclass(frozen=True)
class I2cEvent:
    """A bus event at the emulated PCA9685 (``W`` write, ``R`` read, ``E`` stop) or ``N``: an
    address nobody acknowledged (``reg``/``value`` are -1 where they do not apply)."""
    cycle: int
    addr: int
    kind: str
    reg: int = -1
    value: int = -1


@dataclass(frozen=True)
class I2cWrite:
    """One register write decoded from the bus: ``addr`` 7-bit, ``reg`` the PCA9685 register."""
    cycle: int
    addr: int
    reg: int
    value: int


@dataclass(frozen=True)
class PwmEvent:
    """A PWM register (``OCR0A`` .. ``OCR2B``, ``TCCRnA``) changed; stamped at the poll that
    saw it, so up to ``pwm_poll_cycles`` late."""
    cycle: int
    register: str
    value: int


@dataclass(frozen=True)
class FunctionCall:
    """One call of a profiled function: entered at ``cycle``, returned ``cycles`` later
    (interrupts taken meanwhile included: that is what the firmware's time budget sees), of
    which ``isr_cycles`` ran interrupt handlers (from their vector to their RETI)."""
    cycle: int
    name: str
    cycles: int
    isr_cycles: int = 0

    @property
    def own_cycles(self) -> int:
        """The call's cycles without the interrupt handlers': what its code costs."""
        return self.cycles - self.isr_cycles


@dataclass(frozen=True)
class RunResult:
    """Why a run returned: ``target`` reached, a stop ``event``, or the firmware ``halted``."""
    cycle: int
    reason: str
    state: str


@dataclass
class History:
    """Everything the board reported since start, for measurements after a run."""
    uart_tx: list[UartByte]
    uart_rx: list[UartByte]
    pins: list[PinEvent]
    i2c: list[I2cEvent]
    pwm: list[PwmEvent]
    lost: list[LostByte]
    resets: list[int]      # cycles at which the MCU was reset (watchdog)
    calls: list[FunctionCall]


class PilBoard:
    """The firmware ELF running in simavr as an ATmega328P at ``freq_hz`` (UNO: 16 MHz).

    ``pca9685_addr``: 7-bit address of the emulated PCA9685 (``None``: no device on the bus).
    ``pwm_poll_cycles``: how often PWM registers are compared (0: never; events are stamped at
    the poll). ``strict_level_int``: keep simavr's cycle-by-cycle polling of a low INT0/INT1
    pin (3x slower whenever PD2/PD3 is low; only for firmware using level-triggered INTx).
    ``harness``/``build_dir``: a prebuilt harness binary, or where to build and cache it.
    """

    def __init__(self, elf_path: str | Path, *, freq_hz: int = F_CPU_HZ,
                 mcu: str = "atmega328p", pca9685_addr: int | None = 0x60,
                 pwm_poll_cycles: int = 256, strict_level_int: bool = False,
                 harness: str | Path | None = None,
                 build_dir: str | Path | None = None) -> None:
        self.elf_path = Path(elf_path)
        if not self.elf_path.is_file():
            raise PilError(f"PIL: firmware ELF not found: {self.elf_path} (build the firmware "
                           "first, e.g. the offline AVR build into build/firmware/)")
        self.freq_hz = int(freq_hz)
        binary = Path(harness) if harness else build_harness(
            Path(build_dir) if build_dir else None)
        cmd = [str(binary), "--mcu", mcu, "--freq", str(self.freq_hz),
               "--pca9685", "off" if pca9685_addr is None else hex(pca9685_addr),
               "--pwm-poll", str(int(pwm_poll_cycles)),
               *(["--strict-level-int"] if strict_level_int else []), str(self.elf_path)]
        # kept open for the harness's lifetime, closed in close()
        self._stderr: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115
        self._proc: subprocess.Popen[bytes] | None = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr)
        self.history = History([], [], [], [], [], [], [], [])
        self._tx_unread: list[UartByte] = []
        self._pins_unread: list[PinEvent] = []
        self._i2c_unread: list[I2cEvent] = []
        self._pwm_unread: list[PwmEvent] = []
        self._calls_unread: list[FunctionCall] = []
        self._levels: dict[str, int | None] = {}
        self._cycle = 0
        self._state = "running"
        self.halt_pc: int | None = None
        self._hello(self._readline())

    # ------------------------------------------------------------------ time
    @property
    def cycle(self) -> int:
        """CPU cycles simulated so far (may pass a run's target by one instruction)."""
        return self._cycle

    @property
    def time_us(self) -> float:
        """Simulated time in microseconds: ``cycle / freq_hz``."""
        return self._cycle * 1e6 / self.freq_hz

    @property
    def state(self) -> str:
        """``running``, ``sleeping``, ``done`` (halted gracefully) or ``crashed``."""
        return self._state

    @property
    def halted(self) -> bool:
        return self._state in ("done", "crashed")

    def us_to_cycles(self, t_us: float) -> int:
        """The first cycle at or after simulated time ``t_us``."""
        return math.ceil(t_us * self.freq_hz / 1e6 - 1e-9)

    # ------------------------------------------------------------------ running
    def run_until(self, cycle: int, *, stop_on: Iterable[str] = ()) -> RunResult:
        """Simulate until ``cycle`` (or just after the first event of a kind in ``stop_on``:
        ``uart``, ``rx``, ``pin``, ``i2c``, ``pwm``, ``call``, ``frame_end``: a TX 0x00).
        No event later than the returned cycle is reported, and a later run never reports one
        earlier than it (except ``call``: stamped at the call's entry, reported at its return).
        """
        if isinstance(stop_on, str):
            stop_on = [stop_on]
        unknown = sorted(set(stop_on) - set(STOP_KINDS))
        if unknown:
            raise PilError(f"PIL: unknown stop_on kind(s) {', '.join(unknown)}; "
                           f"choose from {', '.join(STOP_KINDS)}")
        kinds = "".join(STOP_KINDS[k] for k in stop_on)
        reply = self._command(f"RUN {int(cycle)} {kinds}".rstrip())
        cyc, reason, state = reply.split()
        self._cycle, self._state = int(cyc), state
        return RunResult(int(cyc), reason, state)

    def run_cycles(self, n: int, *, stop_on: Iterable[str] = ()) -> RunResult:
        """Simulate ``n`` more cycles (see :meth:`run_until`)."""
        return self.run_until(self._cycle + int(n), stop_on=stop_on)

    def advance_to_us(self, t_us: float, *, stop_on: Iterable[str] = ()) -> RunResult:
        """Simulate up to simulated time ``t_us`` (microseconds since reset)."""
        return self.run_until(self.us_to_cycles(t_us), stop_on=stop_on)

    # ------------------------------------------------------------------ UART0
    def write(self, data: bytes) -> None:
        """Queue bytes for the MCU's UART0 RX; they arrive back to back at the firmware's baud
        rate, starting now (bytes sent before the firmware enables RX are lost, as on a UNO)."""
        if data:
            self._command(f"RX {bytes(data).hex()}")

    def read(self) -> bytes:
        """UART0 TX bytes completed since the last read (drains :meth:`read_stamped` too)."""
        return bytes(b.value for b in self.read_stamped())

    def read_stamped(self) -> list[UartByte]:
        """As :meth:`read`, with each byte's cycle stamp."""
        out, self._tx_unread = self._tx_unread, []
        return out

    # ------------------------------------------------------------------ pins, I2C, PWM
    def pin_events(self) -> list[PinEvent]:
        """GPIO changes since the last call (ports B, C, D)."""
        out, self._pins_unread = self._pins_unread, []
        return out

    def pin_level(self, pin: str) -> int | None:
        """Current level of e.g. ``"D7"``: 0/1 when an output, ``None`` when an input."""
        return self._levels.get(pin.upper())

    def i2c_events(self) -> list[I2cEvent]:
        """Bus events at the emulated PCA9685 (and unacknowledged addresses) since last call."""
        out, self._i2c_unread = self._i2c_unread, []
        return out

    def i2c_writes(self) -> list[I2cWrite]:
        """PCA9685 register writes since the last call to this or :meth:`i2c_events`."""
        return [I2cWrite(e.cycle, e.addr, e.reg, e.value) for e in self.i2c_events()
                if e.kind == "W"]

    def pwm_events(self) -> list[PwmEvent]:
        """PWM register changes since the last call (the H-bridge build's drive command)."""
        out, self._pwm_unread = self._pwm_unread, []
        return out

    def pca9685_registers(self) -> bytes:
        """The emulated PCA9685's 256 registers now."""
        return bytes.fromhex(self._command("PCA"))

    # ------------------------------------------------------------------ injected faults
    def reset(self, mcusr: int = 0x02) -> None:
        """Reset the MCU now, as the reset pin (``0x02``, EXTRF: the button, the host's DTR) or a
        brown-out (``0x04``) would; MCUSR reads ``mcusr`` at boot. The PCA9685, the EEPROM and
        the host side of the UART are not reset (the shield is powered from the UNO's 5 V)."""
        self._command(f"RESET {int(mcusr):x}")

    def hang(self, interrupts: bool = True) -> None:
        """Make the firmware's main loop stop coming round (a stand-in for a hang bug): the CPU
        jumps to avr-libc's ``__stop_program`` self-loop with interrupts left on, or with
        ``interrupts=False`` off (a hang inside an ISR or a cli section: no interrupt runs)."""
        try:
            addr = int(self._command("SYM __stop_program").split()[0], 16)
        except PilError:
            addr = int(self._command("SYM _exit").split()[0], 16) + 2  # after its cli
        self._command(f"HANG {addr:x}" + ("" if interrupts else " cli"))

    def bus(self, mode: str, clocks: int = 0) -> None:
        """Inject an I2C fault: ``"gone"`` (the PCA9685 stops acknowledging but keeps its
        registers: the wire came off), ``"stuck"`` (a slave holds SDA low until ``clocks`` SCL
        pulses are clocked by hand; 0 = for ever) or ``"ok"``."""
        if mode not in ("ok", "gone", "stuck"):
            raise PilError(f"PIL: bus mode {mode!r}: expected ok, gone or stuck")
        self._command(f"BUS {mode} {int(clocks)}")

    def eeprom(self, load: bytes | None = None) -> bytes:
        """The MCU's EEPROM (1 KB); ``load`` first overwrites it from address 0."""
        return bytes.fromhex(self._command(f"EEPROM {bytes(load or b'').hex()}".rstrip()))

    def eeprom_fail(self, addr: int | None) -> None:
        """Make writes to EEPROM cell ``addr`` not keep their value (a worn cell); None: heal."""
        self._command(f"EEFAIL {-1 if addr is None else int(addr)}")

    # ------------------------------------------------------------------ profiling
    def profile(self, function: str) -> int:
        """Time every later call of firmware function ``function`` (ELF symbol; C++ names
        mangled; ``"mamr_lut_locate*"`` matches LTO's ``mamr_lut_locate.lto_priv.90``); returns
        its flash byte address. Calls land in ``history.calls`` under the name given here."""
        return int(self._command(f"PROFILE {function}"), 16)

    def calls(self) -> list[FunctionCall]:
        """Profiled calls completed since the last call of this method."""
        out, self._calls_unread = self._calls_unread, []
        return out

    # ------------------------------------------------------------------ memory
    def peek(self, addr: int, n: int) -> bytes:
        """``n`` bytes of data space (registers, IO, SRAM) from ``addr``."""
        return bytes.fromhex(self._command(f"PEEK {int(addr):x} {int(n)}"))

    def symbol_address(self, name: str) -> int:
        """Data-space address of a firmware global (from the ELF symbol table)."""
        addr, space = self._command(f"SYM {name}").split()
        if space != "data":
            raise PilError(f"PIL: symbol {name} is in {space}, not in data space")
        return int(addr, 16)

    def read_symbol(self, name: str, n: int) -> bytes:
        """``n`` bytes of the firmware global ``name`` (little-endian on the AVR)."""
        return self.peek(self.symbol_address(name), n)

    def info(self) -> dict[str, str]:
        """Harness counters: cycle, state, pc, sleep_cycles, rx_queued, rx_lost, resets, ..."""
        return dict(item.split("=", 1) for item in self._command("INFO").split())

    def cpu_seconds(self) -> float | None:
        """CPU time the harness process has used so far (Linux ``/proc``; ``None`` elsewhere):
        a fairer speed figure than wall time on a shared machine."""
        if self._proc is None:
            return None
        try:
            stat = Path(f"/proc/{self._proc.pid}/stat").read_text()
        except OSError:
            return None
        fields = stat[stat.rindex(")") + 2:].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Stop the harness (idempotent)."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            if proc.poll() is None and proc.stdin:
                proc.stdin.write(b"QUIT\n")
                proc.stdin.flush()
                proc.stdin.close()
            proc.wait(timeout=5)
        except (BrokenPipeError, OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
        finally:
            if proc.stdout:
                proc.stdout.close()
            self._stderr.close()

    def __enter__(self) -> PilBoard:  # noqa: PYI034 (typing.Self needs Python 3.11)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_proc", None) is not None:
            self.close()

    # ------------------------------------------------------------------ protocol
    def _hello(self, line: str) -> None:
        """Check the harness's greeting; an ``ERR`` here is a load error (ELF, MCU)."""
        if line.startswith("ERR "):
            self.close()
            raise PilError(f"PIL: {line[4:]}")
        words = line.split()
        if words[:2] != ["HELLO", "mamr-pil"] or words[2:3] != [PROTOCOL_VERSION]:
            self.close()
            raise PilError(f"PIL: unexpected harness greeting {line!r}")

    def _readline(self) -> str:
        """One protocol line; EOF means the harness died, report its stderr."""
        assert self._proc is not None and self._proc.stdout is not None
        raw = self._proc.stdout.readline()
        if not raw:
            code = self._proc.wait()
            self._stderr.seek(0)
            tail = self._stderr.read().decode(errors="replace").strip().splitlines()[-5:]
            self._proc = None
            raise PilError(f"PIL: harness exited (status {code}): " + " | ".join(tail))
        return raw.decode("ascii").rstrip("\n")

    def _command(self, line: str) -> str:
        """Send a command, dispatch the events streamed before its reply, return the reply."""
        if self._proc is None or self._proc.stdin is None:
            raise PilError("PIL: the board is closed")
        try:
            self._proc.stdin.write(line.encode("ascii") + b"\n")
            self._proc.stdin.flush()
        except OSError:
            pass  # the harness is gone: reading its end of the pipe reports why
        while True:
            reply = self._readline()
            if reply.startswith("OK"):
                return reply[3:]
            if reply.startswith("ERR "):
                raise PilError(f"PIL: {reply[4:]}")
            self._event(reply)

    def _event(self, line: str) -> None:
        """Decode one event line into the history and the unread queues."""
        kind, cyc, *rest = line.split()
        cycle = int(cyc)
        if kind == "U":
            b = UartByte(cycle, int(rest[0], 16))
            self.history.uart_tx.append(b)
            self._tx_unread.append(b)
        elif kind == "R":
            self.history.uart_rx.append(UartByte(cycle, int(rest[0], 16)))
        elif kind == "X":
            lost = LostByte(cycle, int(rest[0], 16), rest[1])
            self.history.lost.append(lost)
            log.warning("PIL: UART RX byte %02x lost at cycle %d (%s)", lost.value, cycle,
                        lost.reason)
        elif kind == "P":
            level = None if rest[1] == "Z" else int(rest[1])
            ev = PinEvent(cycle, rest[0][0], int(rest[0][1:]), level)
            self._levels[ev.pin] = level
            self.history.pins.append(ev)
            self._pins_unread.append(ev)
        elif kind == "I":
            addr, sub = int(rest[0], 16), rest[1]
            reg, value = (int(rest[2], 16), int(rest[3], 16)) if sub in ("W", "R") else (-1, -1)
            ev = I2cEvent(cycle, addr, sub, reg, value)
            self.history.i2c.append(ev)
            self._i2c_unread.append(ev)
        elif kind == "W":
            ev = PwmEvent(cycle, rest[0], int(rest[1]))
            self.history.pwm.append(ev)
            self._pwm_unread.append(ev)
        elif kind == "F":
            call = FunctionCall(cycle, rest[0], int(rest[1]), int(rest[2]))
            self.history.calls.append(call)
            self._calls_unread.append(call)
        elif kind == "S" and rest[0] == "reset":
            self.history.resets.append(cycle)
            self._state = "running"
            log.info("PIL: MCU reset at cycle %d", cycle)
        elif kind == "S":
            self._state, self.halt_pc = rest[0], int(rest[1], 16)
            log.warning("PIL: firmware %s at cycle %d (pc=0x%x)", rest[0], cycle, self.halt_pc)
        else:
            raise PilError(f"PIL: unknown harness event {line!r}")
