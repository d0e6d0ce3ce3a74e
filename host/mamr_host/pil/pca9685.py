"""What the PCA9685 on the Adafruit Motor Shield V2 outputs, rebuilt from the PIL's bus events.

The harness emulates the chip's registers; this mirror replays its ``W``/``E`` events so the
dynamics model can read the drive command at any step without a round trip. With MODE2.OCH = 0
(the reset value) the chip latches new LED values on the I2C STOP, so writes are staged and
applied at the transaction's end (``E``) -- a half-written channel is never visible.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from .board import I2cEvent

MODE1, MODE2, LED0_ON_L, PRE_SCALE = 0x00, 0x01, 0x06, 0xFE
SLEEP = 0x10        # MODE1: oscillator off, every output off
OCH = 0x08          # MODE2: outputs change on ACK instead of STOP
PRESCALE_MIN = 3    # the chip never takes a smaller prescale (datasheet 7.3.5)
FULL = 0x10         # bit 4 of LEDn_ON_H / LEDn_OFF_H: full on / full off
OSC_HZ = 25_000_000


def reset_registers() -> bytes:
    """Power-on register values (datasheet table 4); the harness starts from the same."""
    regs = bytearray(256)
    regs[MODE1], regs[MODE2] = 0x11, 0x04
    regs[0x02:0x06] = bytes([0xE2, 0xE4, 0xE8, 0xE0])
    for ch in range(16):
        regs[LED0_ON_L + 4 * ch + 3] = FULL
    regs[0xFD] = FULL
    regs[PRE_SCALE] = 0x1E
    return bytes(regs)


@dataclass(frozen=True)
class ShieldMotor:
    """PCA9685 channels of one DC motor port on the Adafruit Motor Shield V2 (TB6612)."""
    pwm: int
    in1: int
    in2: int


# The shield's wiring (M1..M4), as in Adafruit_MotorShield's getMotor().
SHIELD_MOTORS = {1: ShieldMotor(8, 10, 9), 2: ShieldMotor(13, 11, 12),
                 3: ShieldMotor(2, 4, 3), 4: ShieldMotor(7, 5, 6)}


def channel_duty(regs: bytes, ch: int) -> float:
    """Fraction of the PWM period channel ``ch`` is high (full-off wins over full-on)."""
    base = LED0_ON_L + 4 * ch
    on_l, on_h, off_l, off_h = regs[base:base + 4]
    if off_h & FULL:
        return 0.0
    if on_h & FULL:
        return 1.0
    on = on_l | (on_h & 0x0F) << 8
    off = off_l | (off_h & 0x0F) << 8
    return ((off - on) % 4096) / 4096


def motor_command(regs: bytes, motor: int = 1) -> float:
    """Signed drive of a shield motor port in [-1, 1]: + when IN1 is high and IN2 low
    (Adafruit's FORWARD), - for BACKWARD, 0 when released or braked (both equal), and 0 while
    the chip sleeps (its oscillator is off: no output)."""
    if regs[MODE1] & SLEEP:
        return 0.0
    m = SHIELD_MOTORS[motor]
    in1, in2 = channel_duty(regs, m.in1) >= 0.5, channel_duty(regs, m.in2) >= 0.5
    if in1 == in2:
        return 0.0
    return channel_duty(regs, m.pwm) * (1.0 if in1 else -1.0)


def pwm_frequency_hz(regs: bytes) -> float:
    """Output frequency set by PRE_SCALE with the internal 25 MHz oscillator."""
    return OSC_HZ / (4096 * (regs[PRE_SCALE] + 1))


class Pca9685Mirror:
    """Register image of the emulated chip, updated from :meth:`PilBoard.i2c_events`."""

    def __init__(self, addr: int = 0x60, regs: bytes | None = None) -> None:
        self.addr = addr
        self.regs = bytearray(regs if regs is not None else reset_registers())
        self._staged: list[I2cEvent] = []
        self.last_update_cycle: int | None = None

    def apply(self, events: Iterable[I2cEvent]) -> None:
        """Replay bus events in order; LED writes take effect at STOP unless MODE2.OCH is set."""
        for ev in events:
            if ev.addr != self.addr:
                continue
            if ev.kind == "W":
                if self.regs[MODE2] & OCH or ev.reg < LED0_ON_L:
                    self._write(ev)
                else:
                    self._staged.append(ev)
            elif ev.kind == "E":
                for staged in self._staged:
                    self._write(staged)
                self._staged.clear()

    def _write(self, ev: I2cEvent) -> None:
        if ev.reg == PRE_SCALE:
            # as the chip (and the harness): writable only asleep, never below 3
            if not self.regs[MODE1] & SLEEP:
                return
            self.regs[ev.reg] = max(PRESCALE_MIN, ev.value)
        else:
            self.regs[ev.reg] = ev.value
        self.last_update_cycle = ev.cycle

    @property
    def asleep(self) -> bool:
        return bool(self.regs[MODE1] & SLEEP)

    def duty(self, ch: int) -> float:
        return channel_duty(bytes(self.regs), ch)

    def motor(self, motor: int = 1) -> float:
        return motor_command(bytes(self.regs), motor)
