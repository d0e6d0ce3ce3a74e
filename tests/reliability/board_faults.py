"""The real UNO image in simavr with a fault injected at the board: what the tests of
test_faults.py ("PIL: board faults") drive. One :class:`BoardRun` is one robot: the image of one
platformio.ini environment on a :class:`PilBoard`, a host link speaking protocol frames, and the
motor driver's inputs decoded where the hardware sees them (:class:`DriveObserver`)."""

from __future__ import annotations

import shutil

import pytest
from mamr_host import protocol
from mamr_host.dynamics.sensor import PoseSample
from mamr_host.pil import PilBoard, PilHost, default_build_dir
from mamr_host.pil.build import SIMAVR_INCLUDE
from mamr_host.pil.hal import DriveObserver, HalConfig, drive_timeline
from mamr_host.scenarios import Goal
from mamr_host.wire import goal_params
from mamr_host.wire import sample_pose_fields as pose_fields

BOOT_US = 50_000
PERIOD_US = 10_000
CYCLES_PER_MS = 16_000
BRAKES = ("D5", "D6")
OE_PIN = "D7"
MODE = {n: v for n, v, _d in protocol.enum("MODE").values}
FAULT = {n: v for n, v, _d in protocol.enum("FAULT").values}
NAK = {n: v for n, v, _d in protocol.enum("NAK_REASON").values}
RESET = {n: v for n, v, _d in protocol.enum("RESET_FLAG").values}


def skip_without_pil() -> None:
    if not shutil.which("avr-gcc") or not (SIMAVR_INCLUDE / "sim_avr.h").is_file():
        pytest.skip("PIL needs avr-gcc and simavr (gcc-avr, avr-libc, libsimavr-dev)")


def build_images(envs=("uno", "uno_oe")) -> dict:
    """The firmware of each environment, built offline into a directory of its own."""
    from mamr_host.firmware_build import build_firmware

    return {env: build_firmware(env, out_dir=default_build_dir() / "faults" / env).elf
            for env in envs}


class BoardRun:
    """One simulated robot: boot, talk, drive, look at pins and the motor driver."""

    def __init__(self, elf, env: str, eeprom: bytes | None = None) -> None:
        self.env = env
        self.board = PilBoard(elf)
        if eeprom is not None:
            self.board.eeprom(eeprom)
        self.link = PilHost(self.board)
        self.hal = HalConfig.from_platformio(env)
        self.drive = DriveObserver(self.board, self.hal)
        self.received: list[tuple[int, protocol.Frame]] = []  # every frame, with its cycle
        self.link.step(BOOT_US)

    def close(self) -> None:
        self.board.close()

    # -- the link
    def send(self, name: str, wait_us: float = 3_000, **fields) -> list[protocol.Frame]:
        frames = self.link.send(name, wait_us, **fields)
        self.received += [(self.board.cycle, f) for f in frames]
        return frames

    def answers_to(self, msg_id: int) -> list[tuple[int, str, int | None]]:
        """(cycle seen, ACK/NAK, reason) of every answer to message id ``msg_id`` so far."""
        return [(c, f.name, f.fields.get("reason")) for c, f in self.received
                if f.name in ("ACK", "NAK") and f.fields["msg_id"] == msg_id]

    def answer(self, name: str, wait_us: float = 3_000, **fields) -> tuple[str, int | None]:
        """ACK/NAK to one command: ("ACK", None) or ("NAK", reason)."""
        frames = [f for f in self.send(name, wait_us, **fields) if f.name in ("ACK", "NAK")]
        assert len(frames) == 1, (name, frames)
        return frames[0].name, frames[0].fields.get("reason")

    def info(self) -> dict:
        frames = [f for f in self.send("INFO_REQ") if f.name == "INFO"]
        assert len(frames) == 1, frames
        return frames[0].fields

    def set_param(self, name: str, value: int) -> None:
        assert self.answer("SET_PARAM", param_id=protocol.param_by_name(name).id,
                           value=value) == ("ACK", None)

    def pose(self, x: float = 0.0, y: float = 0.05, theta: float = 0.2) -> dict | None:
        """One mocap frame now, then a pose period; the TELEMETRY it got (None: none)."""
        t = self.board.time_us / 1e6
        sample = PoseSample(t=t, x=x, y=y, theta=theta, valid=True, t_arrival=t)
        tel = [f for f in self.send("POSE", PERIOD_US, **pose_fields(sample))
               if f.name == "TELEMETRY"]
        return tel[-1].fields if tel else None

    def align(self, n_poses: int = 10) -> dict:
        """START towards a goal 1 m ahead, off the line: ALIGN with the drive on."""
        for name, value in goal_params(Goal(x=1.0, y=0.0)).items():
            self.set_param(name, value)
        assert self.answer("START") == ("ACK", None)
        tel = None
        for _ in range(n_poses):
            tel = self.pose()
        assert tel is not None and tel["mode"] == MODE["ALIGN"]
        assert self.drive.permil() > 0
        return tel

    # -- the hardware
    def brakes(self) -> tuple[int | None, ...]:
        return tuple(self.board.pin_level(p) for p in BRAKES)

    def timeline(self) -> list[tuple[int, int]]:
        return drive_timeline(self.board, self.hal)

    def nacks_since(self, cycle: int) -> list[int]:
        """Cycles at which the firmware addressed the shield and got no acknowledge."""
        return [e.cycle for e in self.board.history.i2c if e.kind == "N" and e.cycle > cycle]

    def channels_off(self) -> bool:
        """Every PCA9685 channel is full-off (what mamr_hal_drive_begin writes)."""
        regs = self.board.pca9685_registers()
        return all(regs[0x06 + 4 * ch + 3] & 0x10 for ch in range(16))
