"""The real UNO image as a closed-loop controller: the SIL engine interface on the PIL board.

:class:`PilEngine` answers what :class:`mamr_host.sil.engines.SilEngine` answers (``configure``,
``pose``, ``poll``, ``outputs``, ``current_mode``, ``stop``, ``close``), so the closed loop runs
it unchanged. The differences are physical: frames take their time on the 250 kbaud wire, the
control step takes its cycles, and the outputs are read where the hardware sees them -- the brake
pins (D5/D6 by default) and the drive on the PCA9685 (or the H-bridge PWM).

Time: the board boots and takes its configuration before the host's t = 0, then host time t maps
to board time ``t + offset``. ``pose(t)`` sends the frame at that board time and simulates until
the TELEMETRY frame is back (or ``reply_timeout_us``), so ``outputs()`` already reflects the step,
as SIL's do. ``drive_source="command"`` feeds the model the force the firmware commanded (its
TELEMETRY, zero whenever the motor output is off) and reproduces SIL bit for bit;
``"hardware"`` inverts the drive calibration on the duty the motor driver really gets.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from .. import protocol
from ..dynamics.sensor import PoseSample
from ..errors import UserError
from ..firmware_build import ROOT, build_firmware
from ..firmware_build_ini import read_env
from ..scenarios import Goal
from .board import PilBoard, uno_pin
from .build import default_build_dir
from .link import PilLink
from .pca9685 import SHIELD_MOTORS, channel_duty

LUT_HEADER = Path("firmware/include/mamr_lut_table.h")
# firmware/src/mamr_hal.h defaults, used when platformio.ini does not override them
HAL_DEFAULTS = {"MAMR_PIN_BRAKE1": "5", "MAMR_PIN_BRAKE2": "6", "MAMR_PIN_HB_PWM": "3",
                "MAMR_PIN_HB_DIR": "4", "MAMR_DRIVE_FULL_SCALE_MN": "12000",
                "MAMR_DRIVE_DEADBAND_PERMIL": "80", "MAMR_DRIVE_SIGN": "1",
                "MAMR_SHIELD_MOTOR": "1", "MAMR_SHIELD_ADDR": "0x60", "MAMR_DRIVE_HBRIDGE": "0"}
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

    @classmethod
    def from_platformio(cls, env: str = "uno", project: Path = ROOT) -> "HalConfig":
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
            sign=int(macro("MAMR_DRIVE_SIGN")))

    def force_mN(self, permil: int) -> int:
        """Smallest force whose duty (mamr_hal_drive_permil) is ``permil`` (signed, 1/1000)."""
        mag = abs(permil)
        if mag == 0:
            return 0
        span = 1000 - self.deadband_permil
        # at the dead-band duty itself any force of under one step maps here: take 1 mN
        force = max(1, math.ceil(max(0, mag - self.deadband_permil) * self.full_scale_mN / span))
        return force * (1 if permil > 0 else -1) * self.sign


def lut_out_scale(project: Path = ROOT) -> int:
    """MAMR_LUT_OUT_SCALE as compiled into the image (the generated header)."""
    text = (project / LUT_HEADER).read_text()
    match = re.search(r"#define\s+MAMR_LUT_OUT_SCALE\s+(\d+)", text)
    if not match:
        raise UserError(f"{project / LUT_HEADER}: no MAMR_LUT_OUT_SCALE (regenerate it)")
    return int(match.group(1))


class PilEngine:
    """The firmware ELF in simavr, spoken to in frames, outputs read at the pins and the bus."""

    name = "pil"

    def __init__(self, elf: str | Path | None = None, *, env: str = "uno",
                 boot_us: int = 50_000, reply_timeout_us: int = 9_000,
                 drive_source: str = "command", project: Path = ROOT) -> None:
        if drive_source not in ("command", "hardware"):
            raise UserError(f"PIL drive_source must be 'command' or 'hardware', "
                            f"not {drive_source!r}")
        self.hal = HalConfig.from_platformio(env, project)
        if elf is None:
            elf = build_firmware(env, out_dir=default_build_dir() / "firmware" / env,
                                 project_dir=project).elf
        self.board = PilBoard(elf, pca9685_addr=None if self.hal.hbridge else self.hal.shield_addr)
        self.link = PilLink(self.board, pca9685_addr=self.hal.shield_addr)
        self.reply_timeout_us = reply_timeout_us
        self.drive_source = drive_source
        self.out_scale = lut_out_scale(project)
        self.offset_us = 0.0
        self.mode = "IDLE"
        self.last_drive_mN = 0
        self.link.step(boot_us)  # setup(): safe pins, EEPROM, Serial, motor driver

    # ------------------------------------------------------------------ time and frames
    def _at(self, t: float) -> None:
        """Bring the board to host time ``t`` (never backwards: it may be ahead after a reply)."""
        self.board.advance_to_us(max(self.board.time_us, t * 1e6 + self.offset_us))
        self._absorb(self.link.collect())

    def _exchange(self, name: str, t: float, **fields) -> list[protocol.Frame]:
        """Send a frame at host time ``t``; simulate until a reply frame is back or timeout."""
        self._at(t)
        self.link.send(name, 0.0, **fields)
        deadline = self.board.cycle + self.board.us_to_cycles(self.reply_timeout_us)
        replies: list[protocol.Frame] = []
        while not replies:
            result = self.board.run_until(deadline, stop_on=["frame_end"])
            replies = self.link.collect()
            if result.reason != "event":
                break
        self._absorb(replies)
        return replies

    def _absorb(self, frames: list[protocol.Frame]) -> None:
        for f in frames:
            if f.name == "TELEMETRY":
                self.mode = protocol.enum_name("MODE", f.fields["mode"])
                self.last_drive_mN = f.fields["drive_mN"]

    def _command(self, name: str, t: float, **fields) -> None:
        replies = self._exchange(name, t, **fields)
        kinds = [f.name for f in replies]
        if "NAK" in kinds:
            nak = replies[kinds.index("NAK")]
            reason = protocol.enum_name("NAK_REASON", nak.fields["reason"])
            raise UserError(f"firmware refused {name} {fields}: NAK {reason}")
        if "ACK" not in kinds:
            raise UserError(f"PIL: no answer to {name} within {self.reply_timeout_us} us "
                            f"(firmware state {self.board.state})")

    # ------------------------------------------------------------------ engine interface
    def configure(self, goal: Goal, params: dict[str, int], t: float = 0.0) -> None:
        """Set parameters and goal, then START; host time ``t`` starts after the last ACK."""
        from ..sil.engines import goal_params  # the SIL module owns the physical->wire maps

        for name, value in {**params, **goal_params(goal)}.items():
            self._command("SET_PARAM", t, param_id=protocol.param_by_name(name).id, value=value)
        self._command("START", t)
        self.offset_us = self.board.time_us - t * 1e6

    def stop(self, t: float) -> None:
        self._command("STOP", t)

    def pose(self, t: float, sample: PoseSample):
        """Send a POSE at host time ``t``; the TELEMETRY it produced, or None."""
        from ..sil.engines import pose_fields, telemetry_from_fields

        frames = self._exchange("POSE", t, **pose_fields(sample))
        tel = [f for f in frames if f.name == "TELEMETRY"]
        return telemetry_from_fields(t, tel[-1].fields, self.out_scale) if tel else None

    def poll(self, t: float) -> None:
        self._at(t)

    def outputs(self) -> tuple[int, int, float]:
        """Brake pins and drive force [N] as the hardware has them now."""
        b1, b2 = (1 if self.board.pin_level(p) == 1 else 0 for p in self.hal.brake_pins)
        permil = self.drive_permil()
        if self.drive_source == "hardware":
            return b1, b2, self.hal.force_mN(permil) / 1000.0
        return b1, b2, (self.last_drive_mN if permil else 0) / 1000.0

    def drive_permil(self) -> int:
        """Signed duty of the drive output in 1/1000, decoded from the motor driver."""
        if self.hal.hbridge:
            pwm = self._last_pwm(self.hal.hb_pwm_register)
            timer = {"0": "TCCR0A", "1": "TCCR1A", "2": "TCCR2A"}[self.hal.hb_pwm_register[3]]
            com = 0x20 if self.hal.hb_pwm_register.endswith("B") else 0x80
            connected = self._last_pwm(timer) & com
            mag = math.ceil(pwm * 1000 / 255) if connected else 0
            reverse = self.board.pin_level(self.hal.hb_dir_pin) == 1
            return -mag if reverse else mag
        m = SHIELD_MOTORS[self.hal.shield_motor]
        regs = bytes(self.link.mirror.regs)
        in1, in2 = channel_duty(regs, m.in1) >= 0.5, channel_duty(regs, m.in2) >= 0.5
        if in1 == in2:
            return 0
        mag = math.ceil(channel_duty(regs, m.pwm) * 1000 - 1e-9)
        return mag if in1 else -mag

    def _last_pwm(self, register: str) -> int:
        for ev in reversed(self.board.history.pwm):
            if ev.register == register:
                return ev.value
        return 0

    def current_mode(self) -> str:
        """Mode of the last TELEMETRY (the firmware reports it with every control step)."""
        return self.mode

    def close(self) -> None:
        self.board.close()
