"""The firmware HAL as the hardware sees it: pins and drive calibration, and the drive output
decoded from what the board's motor driver receives.

:class:`HalConfig` reads ``platformio.ini`` (falling back to ``firmware/src/mamr_hal.h``'s
defaults). :class:`DriveObserver` follows a :class:`~mamr_host.pil.board.PilBoard`'s history and
says, at any moment, which signed duty the motor gets: from the PCA9685 registers of the Adafruit
Motor Shield V2 (``[env:uno]``) or from the Timer PWM and DIR pin of the H-bridge build.
:meth:`HalConfig.force_mN` inverts the calibration, so a test can hold the duty on the wire
against the force the firmware reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..firmware_build import ROOT
from ..firmware_build_ini import read_env
from .board import PilBoard, uno_pin
from .pca9685 import SHIELD_MOTORS, Pca9685Mirror, channel_duty

# firmware/src/mamr_hal.h defaults, used when platformio.ini does not override them
HAL_DEFAULTS = {"MAMR_PIN_BRAKE1": "5", "MAMR_PIN_BRAKE2": "6", "MAMR_PIN_HB_PWM": "3",
                "MAMR_PIN_HB_DIR": "4", "MAMR_DRIVE_FULL_SCALE_MN": "12000",
                "MAMR_DRIVE_DEADBAND_PERMIL": "80", "MAMR_DRIVE_SIGN": "1",
                "MAMR_SHIELD_MOTOR": "1", "MAMR_SHIELD_ADDR": "0x60", "MAMR_DRIVE_HBRIDGE": "0",
                "MAMR_PCA_OE": "0"}
PCA_OE_PIN = "D7"  # MAMR_PIN_PCA_OE in firmware/src/mamr_hal.h
# The H-bridge PWM pin's compare register (analogWrite on the UNO's timer pins).
PWM_REGISTER = {3: "OCR2B", 5: "OCR0B", 6: "OCR0A", 9: "OCR1A", 10: "OCR1B", 11: "OCR2A"}


@dataclass(frozen=True)
class HalConfig:
    """The firmware HAL's pins and drive calibration for one platformio.ini environment."""

    brake_pins: tuple[str, str]
    hbridge: bool
    shield_motor: int
    shield_addr: int
    hb_pwm_register: str
    hb_dir_pin: str
    full_scale_mN: int
    deadband_permil: int
    sign: int
    pca_oe_pin: str | None = None  # the OE wire (10 kOhm pull-up): outputs on only when low
    hb_pwm_pin: str = "D3"

    @classmethod
    def from_platformio(cls, env: str = "uno", project: Path = ROOT) -> HalConfig:
        cfg = read_env(project / "platformio.ini", env)

        def macro(name: str) -> str:
            value = cfg.macro(name)
            return HAL_DEFAULTS[name] if value is None else value

        hb_pwm = int(macro("MAMR_PIN_HB_PWM"))
        return cls(
            brake_pins=(uno_pin(int(macro("MAMR_PIN_BRAKE1"))),
                        uno_pin(int(macro("MAMR_PIN_BRAKE2")))),
            hbridge=macro("MAMR_DRIVE_HBRIDGE") not in ("0", ""),
            shield_motor=int(macro("MAMR_SHIELD_MOTOR")),
            shield_addr=int(macro("MAMR_SHIELD_ADDR"), 0),
            hb_pwm_register=PWM_REGISTER.get(hb_pwm, ""),
            hb_dir_pin=uno_pin(int(macro("MAMR_PIN_HB_DIR"))),
            full_scale_mN=int(macro("MAMR_DRIVE_FULL_SCALE_MN")),
            deadband_permil=int(macro("MAMR_DRIVE_DEADBAND_PERMIL")),
            sign=int(macro("MAMR_DRIVE_SIGN")),
            pca_oe_pin=PCA_OE_PIN if macro("MAMR_PCA_OE") not in ("0", "") else None,
            hb_pwm_pin=uno_pin(hb_pwm))

    def force_mN(self, permil: int) -> int:
        """Smallest force whose duty (mamr_hal_drive_permil) is ``permil`` (signed, 1/1000)."""
        mag = abs(permil)
        if mag == 0:
            return 0
        span = 1000 - self.deadband_permil
        # at the dead-band duty itself any force of under one step maps here: take 1 mN
        force = max(1, math.ceil(max(0, mag - self.deadband_permil) * self.full_scale_mN / span))
        return force * (1 if permil > 0 else -1) * self.sign


def firmware_permil(hal: HalConfig, drive_mN: int) -> int:
    """``mamr_hal_drive_permil()`` (firmware/src/mamr_hal_drive.cpp) in Python: the signed duty
    in 1/1000 the HAL commands for a force [mN]."""
    f = drive_mN * hal.sign
    if f == 0:
        return 0
    mag = min(1000, hal.deadband_permil + (1000 - hal.deadband_permil) * abs(f)
              // hal.full_scale_mN)
    return mag if f > 0 else -mag


class DriveObserver:
    """The drive output of a PIL board, decoded incrementally from its event history."""

    def __init__(self, board: PilBoard, hal: HalConfig) -> None:
        self.board, self.hal = board, hal
        self.mirror = Pca9685Mirror(hal.shield_addr)
        self._i2c_seen = 0
        self._pwm: dict[str, int] = {}
        self._pwm_seen = 0

    def _update(self) -> None:
        h = self.board.history
        self.mirror.apply(h.i2c[self._i2c_seen:])
        self._i2c_seen = len(h.i2c)
        for ev in h.pwm[self._pwm_seen:]:
            self._pwm[ev.register] = ev.value
        self._pwm_seen = len(h.pwm)

    def permil(self) -> int:
        """Signed duty in 1/1000 the motor gets now (H-bridge: 8-bit PWM, so +-4 permil)."""
        self._update()
        if self.hal.hbridge:
            reg = self.hal.hb_pwm_register
            timer = f"TCCR{reg[3]}A"
            com = 0x20 if reg.endswith("B") else 0x80       # COMnB1 / COMnA1: pin driven
            pwm_pin = self.hal.hb_pwm_pin
            if not self._pwm.get(timer, 0) & com:
                # a plain port pin: 255 (and 0) are written as a level, not as a PWM duty
                return 0 if self.board.pin_level(pwm_pin) != 1 else (
                    -1000 if self.board.pin_level(self.hal.hb_dir_pin) == 1 else 1000)
            mag = math.ceil(self._pwm.get(reg, 0) * 1000 / 255)
            return -mag if self.board.pin_level(self.hal.hb_dir_pin) == 1 else mag
        if not self.outputs_enabled():
            return 0
        m = SHIELD_MOTORS[self.hal.shield_motor]
        regs = bytes(self.mirror.regs)
        in1, in2 = channel_duty(regs, m.in1) >= 0.5, channel_duty(regs, m.in2) >= 0.5
        if in1 == in2:
            return 0
        mag = math.ceil(channel_duty(regs, m.pwm) * 1000 - 1e-9)
        return mag if in1 else -mag

    def outputs_enabled(self) -> bool:
        """The PCA9685 drives its outputs: awake, and (OE build) OE pulled low by the MCU. A
        floating OE pin (reset, input) reads high through the pull-up: outputs off."""
        self._update()
        if self.mirror.asleep:
            return False
        return self.hal.pca_oe_pin is None or self.board.pin_level(self.hal.pca_oe_pin) == 0

    def force_N(self) -> float:
        """The force the duty on the wire stands for (the calibration inverted) [N]."""
        return self.hal.force_mN(self.permil()) / 1000.0

    def brakes(self) -> tuple[int, int]:
        """Brake pin levels (1 = energised; the PWM hold phase keeps the pin's PORT bit high)."""
        return tuple(1 if self.board.pin_level(p) == 1 else 0  # type: ignore[return-value]
                     for p in self.hal.brake_pins)


def drive_timeline(board: PilBoard, hal: HalConfig) -> list[tuple[int, int]]:
    """Every change of the duty the motor got over the board's whole history, as (cycle,
    signed permil), replayed in cycle order from the bus and pin events: what the wheel saw
    between two looks, e.g. during a reset or a fault."""
    h = board.history
    events = sorted([(e.cycle, 0, e) for e in h.i2c] + [(e.cycle, 1, e) for e in h.pins] +
                    [(e.cycle, 2, e) for e in h.pwm], key=lambda x: (x[0], x[1]))

    class _Replay:  # the subset of PilBoard a DriveObserver reads, frozen at one moment
        def __init__(self) -> None:
            self.history = type(h)([], [], [], [], [], [], [], [])
            self.levels: dict[str, int | None] = {}

        def pin_level(self, pin: str) -> int | None:
            return self.levels.get(pin)

    replay = _Replay()
    observer = DriveObserver(replay, hal)  # type: ignore[arg-type]
    out: list[tuple[int, int]] = [(0, 0)]
    for cycle, kind, ev in events:
        if kind == 0:
            replay.history.i2c.append(ev)
        elif kind == 1:
            replay.levels[ev.pin] = ev.level
        else:
            replay.history.pwm.append(ev)
        permil = observer.permil()
        if permil != out[-1][1]:
            out.append((cycle, permil))
    return out


def duty_between(timeline: list[tuple[int, int]], start: int, end: int) -> set[int]:
    """The duties a :func:`drive_timeline` shows in the cycle window [start, end] (the one in
    force at ``start``, after every event stamped at that cycle, and every later change)."""
    at_start = [p for c, p in timeline if c <= start]
    return {p for c, p in timeline if start < c <= end} | set(at_start[-1:])
