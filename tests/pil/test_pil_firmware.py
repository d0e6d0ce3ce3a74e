"""The real UNO firmware image (offline build of firmware/) on the PIL harness.

Checks the hardware edge the SIL cannot see: safe pins from reset, the PCA9685 start-up and
drive writes on I2C, brake pins that follow the telemetry's brake bits, the H-bridge build's PWM,
and the pose-frame end byte -> brake pin latency, deterministic to the cycle.
Pin map: firmware/src/mamr_hal.h defaults (brake 1 on D5, brake 2 on D6, H-bridge PWM D3, DIR D4).
"""

from __future__ import annotations

import pytest
from mamr_host import protocol
from mamr_host.dynamics.sensor import PoseSample
from mamr_host.pil import PilBoard, PilHost, frame_end_to_pin_latency, uno_pin
from mamr_host.scenarios import Goal
from mamr_host.wire import goal_params
from mamr_host.wire import sample_pose_fields as pose_fields

BRAKE1, BRAKE2 = uno_pin(5), uno_pin(6)
HB_PWM_REG, HB_DIR = "OCR2B", uno_pin(4)     # D3 is OC2B
BOOT_US = 50_000
PERIOD_US = 10_000                            # 100 Hz mocap


class Link(PilHost):
    """The test's host: goal, START and poses at the mocap period."""

    def send(self, name: str, wait_us: int = 2_000, **fields) -> list:
        return super().send(name, wait_us, **fields)

    def start(self, goal: Goal) -> None:
        for name, value in goal_params(goal).items():
            acks = self.send("SET_PARAM", param_id=protocol.param_by_name(name).id, value=value)
            assert [f.name for f in acks] == ["ACK"], (name, acks)
        assert [f.name for f in self.send("START")] == ["ACK"]

    def pose(self, x: float, y: float, theta: float) -> list:
        t = self.board.time_us / 1e6
        sample = PoseSample(t=t, x=x, y=y, theta=theta, valid=True, t_arrival=t)
        return [f for f in self.send("POSE", PERIOD_US, **pose_fields(sample))
                if f.name == "TELEMETRY"]


def booted(elf) -> Link:
    board = PilBoard(elf)
    board.advance_to_us(BOOT_US)
    return Link(board)


def test_reset_leaves_every_actuator_off(firmware_elfs):
    link = booted(firmware_elfs["uno"])
    with link.board as board:
        link.step(0)
        assert board.pin_level(BRAKE1) == 0 and board.pin_level(BRAKE2) == 0
        # the brake pins are driven low from the first microseconds, before the UART is up
        first = {e.pin: e for e in board.history.pins if e.pin in (BRAKE1, BRAKE2)}
        assert all(e.level == 0 and e.cycle < 16_000 for e in first.values())
        assert link.mirror.motor(1) == 0.0
        assert link.mirror.regs[0x00] & 0x20                 # PCA9685 up, auto-increment on
        link.step(500_000)                                   # no START: nothing moves
        assert board.pin_level(BRAKE1) == 0 and board.pin_level(BRAKE2) == 0
        assert link.mirror.motor(1) == 0.0


def run_align(elf, n_poses: int = 30) -> tuple[Link, list]:
    link = booted(elf)
    link.start(Goal(x=1.0, y=0.0))
    telemetry = []
    for _ in range(n_poses):
        telemetry += link.pose(0.0, 0.05, 0.2)               # off the line, rotated: ALIGN
    return link, telemetry


def test_brake_pins_and_drive_follow_the_telemetry(firmware_elfs):
    link, telemetry = run_align(firmware_elfs["uno"])
    with link.board as board:
        assert len(telemetry) == 30
        last = telemetry[-1].fields
        assert protocol.enum_name("MODE", last["mode"]) == "ALIGN"
        bits = last["outputs"]
        assert (board.pin_level(BRAKE1), board.pin_level(BRAKE2)) == (bits & 1, bits >> 1 & 1)
        assert bits != 0                                     # this pose needs a brake
        # the drive command, as the shield's PCA9685 will output it (M1)
        full_scale_mN, deadband = 12_000, 80
        permil = deadband + (1000 - deadband) * abs(last["drive_mN"]) // full_scale_mN
        expected = (permil * 4096 // 1000) / 4096
        assert link.mirror.motor(1) == pytest.approx(expected if last["drive_mN"] > 0
                                                     else -expected)


def test_pose_to_brake_latency_is_deterministic(firmware_elfs):
    results = []
    for _ in range(2):
        link, _ = run_align(firmware_elfs["uno"], n_poses=3)
        with link.board as board:
            lat = frame_end_to_pin_latency(board.history.uart_rx, board.history.pins,
                                           watch=[BRAKE1, BRAKE2])
            results.append([x.cycles for x in lat])
    assert results[0] == results[1]
    engaged = [c for c in results[0] if c is not None]
    assert len(engaged) >= 1
    # a pose frame's end byte to the brake pin: bounded by one pose period (10 ms)
    assert all(0 < c < PERIOD_US * 16 for c in engaged)


def test_hbridge_build_drives_pwm_and_direction(firmware_elfs):
    link, telemetry = run_align(firmware_elfs["uno_hbridge"])
    with link.board as board:
        last = telemetry[-1].fields
        assert last["drive_mN"] != 0
        pwm = {e.register: e.value for e in board.history.pwm}
        permil = 80 + 920 * abs(last["drive_mN"]) // 12_000
        assert pwm[HB_PWM_REG] == permil * 255 // 1000
        assert pwm["TCCR2A"] & 0b0010_0000                   # COM2B1: OC2B (D3) drives
        assert board.pin_level(HB_DIR) == (1 if last["drive_mN"] < 0 else 0)
        assert link.mirror.motor(1) == 0.0 and board.history.i2c == []


def test_lut_functions_can_be_profiled_by_prefix(firmware_elfs):
    # A prefix pattern matches LTO-renamed symbols (name.lto_priv.N) as well as plain ones; the
    # lookup has no out-of-line helpers any more (its warps and interpolations are inlined), so
    # the pattern here matches mamr_lut_eval: one call per pose.
    link = booted(firmware_elfs["uno"])
    with link.board as board:
        board.profile("mamr_lut_ev*")
        link.start(Goal(x=1.0, y=0.0))
        link.pose(0.0, 0.05, 0.2)
        calls = board.calls()
    assert {c.name for c in calls} == {"mamr_lut_ev*"}
    assert len(calls) == 1
    assert all(0 < c.cycles < 1_000 for c in calls)
