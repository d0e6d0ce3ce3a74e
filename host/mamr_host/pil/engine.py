"""The ``pil`` engine: the real AVR image in simavr, spoken to over its UART, in lockstep.

Scenario time t maps to simulated MCU time ``boot + t``: the image first runs ``boot`` seconds
from reset (the Arduino core's init, EEPROM load, Serial.begin), then every pose frame is written
into UART0 at its scenario time and the MCU runs until the TELEMETRY frame's last byte has left
(or a bound passes). The dynamics get the actuators where the hardware sees them: the brakes
from the brake pins, the drive from the motor driver's inputs -- the emulated PCA9685's
registers (asleep or OE high: off) or the H-bridge build's PWM and DIR pins -- so a HAL or
driver bug (a write lost, the wrong channel, a sign, a duty that stays on through a fault)
changes the trajectory. The duty is turned back into a force by inverting the calibration of
platformio.ini; of the forces that give this exact duty, the one the telemetry reports is
taken when it is one of them (the calibration is many-to-one), so a healthy run equals SIL.
"""

from __future__ import annotations

from pathlib import Path

from .. import protocol
from ..dynamics.sensor import PoseSample
from ..errors import UserError
from ..scenarios import Goal
from ..wire import FrameSender, Telemetry, decode_telemetry, goal_params, law_out_scale, \
    sample_pose_fields

BOOT_S = 0.25  # s of MCU time before the scenario starts (Arduino init + Serial.begin)
# s the MCU may take to answer a command; a POSE's TELEMETRY must come sooner: a pose the
# firmware rejects is never answered, and waiting longer than the pose period would run the MCU
# clock ahead of scenario time frame after frame (a 60-byte reply takes 2.4 ms at 250 kbaud).
REPLY_BOUND_S = 0.02
POSE_REPLY_BOUND_S = 0.006
# brake 1, brake 2 of the default build (MAMR_PIN_BRAKE1/2); the engine reads its own from
# platformio.ini (HalConfig) for the environment it runs
BRAKE_PINS = ("D5", "D6")


def default_elf(env: str = "uno", law: str | None = None) -> Path:
    """The offline build's image (built on demand, cached by the build); ``law``: built with
    that control law's flag (``firmware_build.law_env``)."""
    from ..firmware_build import build_firmware

    result = build_firmware(env, law=law)
    return Path(result.elf)


class PilEngine:
    """Drives a :class:`mamr_host.pil.PilBoard` with frames, as ``mamr-host stream`` would."""

    name = "pil"

    def __init__(self, elf: str | Path | None = None, env: str | None = None, spec=None,
                 law: str = "fuzzy") -> None:
        """``spec``: a spec file whose table the image is built with (cached by its digest,
        :func:`~mamr_host.sil.spec_library.firmware_for_spec`); default: the committed table.
        ``law``: the control law of the image (``firmware_build.law_env``: ``uno`` for the
        fuzzy law, ``uno_<law>`` when platformio.ini has it, else ``uno`` built with the law's
        flag), unless ``env`` names an environment."""
        from ..firmware_build import law_env
        from ..sil.spec_library import firmware_for_spec, load_design
        from .board import PilBoard
        from .hal import DriveObserver, HalConfig

        env, add_law = (env, None) if env else law_env(law)

        if spec is not None and elf is None:
            elf = firmware_for_spec(spec, env).elf
        self.board = PilBoard(elf or default_elf(env, add_law))
        self.hal = HalConfig.from_platformio(env)
        self.observer = DriveObserver(self.board, self.hal)
        self.reader = protocol.FrameReader()
        self.sender = FrameSender()
        self.out_scale = law_out_scale(law, None if spec is None else load_design(spec).spec)
        self.brake_pins = self.hal.brake_pins
        self.last: Telemetry | None = None
        self.mode = "IDLE"
        self.telemetry_frames: list[dict] = []  # every TELEMETRY's raw fields, with "t" (s)
        self.board.advance_to_us(BOOT_S * 1e6)
        self.board.read()

    def _at(self, t: float) -> float:
        return (BOOT_S + t) * 1e6

    def _exchange(self, name: str, t: float, want: str, bound_s: float = REPLY_BOUND_S,
                  **fields) -> list[protocol.Frame]:
        """Write one frame at scenario time t, run until a frame of kind ``want`` is back (or
        ``bound_s`` of MCU time has passed)."""
        self.board.advance_to_us(self._at(t))
        self.board.write(self.sender.frame(name, **fields))
        deadline = self.board.cycle + self.board.us_to_cycles(bound_s * 1e6)
        frames: list[protocol.Frame] = []
        while self.board.cycle < deadline:
            self.board.run_until(deadline, stop_on=("frame_end",))
            frames += self.reader.feed(self.board.read())
            if any(f.name in want.split("|") for f in frames):
                break
        return frames

    def _command(self, name: str, t: float, **fields) -> None:
        frames = self._exchange(name, t, "ACK|NAK", **fields)
        for f in frames:
            if f.name == "NAK":
                reason = protocol.enum_name("NAK_REASON", f.fields["reason"])
                raise UserError(f"PIL firmware refused {name} {fields}: NAK {reason}")
        if not any(f.name == "ACK" for f in frames):
            raise UserError(f"PIL firmware did not answer {name} within {REPLY_BOUND_S * 1e3:g} ms "
                            f"(state {self.board.state})")

    def configure(self, goal: Goal, params: dict[str, int], t: float = 0.0) -> None:
        for name, value in {**params, **goal_params(goal)}.items():
            self._command("SET_PARAM", t, param_id=protocol.param_by_name(name).id, value=value)
        self._command("START", t)
        self.mode = "ALIGN"

    def stop(self, t: float) -> None:
        self._command("STOP", t)

    def pose(self, t: float, sample: PoseSample) -> Telemetry | None:
        fields = sample_pose_fields(sample)
        # An invalid pose is never answered: send it and let the next step's clock run on.
        bound = POSE_REPLY_BOUND_S if fields["valid"] else 0.0
        frames = self._exchange("POSE", t, "TELEMETRY", bound, **fields)
        tel = [f for f in frames if f.name == "TELEMETRY"]
        if not tel:
            return None
        self.telemetry_frames.append({**tel[-1].fields, "t": t})
        self.last = decode_telemetry(t, tel[-1].fields, self.out_scale)
        self.mode = self.last.mode
        return self.last

    def poll(self, t: float) -> None:
        self.board.advance_to_us(self._at(t))
        self.reader.feed(self.board.read())

    def brake_pin_levels(self) -> tuple[int, int]:
        return tuple(int(self.board.pin_level(p) or 0) for p in self.brake_pins)  # type: ignore

    def drive_N(self) -> float:
        """The force the motor driver's inputs stand for now [N]."""
        from .hal import firmware_permil

        permil = self.observer.permil()
        reported_mN = round(self.last.drive * 1000) if self.last else 0
        if permil == firmware_permil(self.hal, reported_mN):
            return reported_mN / 1000.0
        return self.hal.force_mN(permil) / 1000.0

    def outputs(self) -> tuple[int, int, float]:
        b1, b2 = self.brake_pin_levels()
        return b1, b2, self.drive_N()

    def current_mode(self) -> str:
        return self.mode

    def close(self) -> None:
        self.board.close()


__all__ = ["PilEngine", "default_elf"]
