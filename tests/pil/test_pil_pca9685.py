"""PCA9685 mirror and Motor Shield V2 decoding: synthetic events, then the sketch's real bus."""

from mamr_host.pil import I2cEvent, Pca9685Mirror, PilBoard, channel_duty, motor_command
from mamr_host.pil.pca9685 import pwm_frequency_hz, reset_registers


def led_write(cycle, ch, on, off, addr=0x60):
    base = 0x06 + 4 * ch
    vals = [on & 0xFF, on >> 8, off & 0xFF, off >> 8]
    return [I2cEvent(cycle + i, addr, "W", base + i, v) for i, v in enumerate(vals)]


def stop(cycle, addr=0x60):
    return I2cEvent(cycle, addr, "E")


def test_reset_state_is_all_off_at_200_hz():
    regs = reset_registers()
    assert all(channel_duty(regs, ch) == 0.0 for ch in range(16))
    assert 196.8 < pwm_frequency_hz(regs) < 196.9     # 25 MHz / (4096 * 31): "200 Hz"


def test_led_values_latch_on_stop_unless_och():
    mirror = Pca9685Mirror()
    mirror.apply(led_write(10, 8, 0, 2048))
    assert mirror.duty(8) == 0.0                       # staged until the STOP
    mirror.apply([stop(20)])
    assert mirror.duty(8) == 0.5 and mirror.last_update_cycle == 13
    mirror.apply([I2cEvent(30, 0x60, "W", 0x01, 0x0C), stop(31)])   # MODE2: OCH
    mirror.apply(led_write(40, 8, 0, 1024))
    assert mirror.duty(8) == 0.25                      # applied on each ACK now


def test_other_addresses_are_ignored():
    mirror = Pca9685Mirror(addr=0x60)
    mirror.apply([*led_write(0, 8, 0, 4095, addr=0x61), stop(9, addr=0x61)])
    assert mirror.duty(8) == 0.0


def test_wrapping_on_off_and_full_flags():
    regs = bytearray(reset_registers())
    regs[0x06:0x0A] = bytes([0x00, 0x0F, 0x00, 0x01])  # on = 3840, off = 256: wraps
    assert channel_duty(bytes(regs), 0) == 512 / 4096
    regs[0x07] |= 0x10                                 # full on ...
    regs[0x09] &= ~0x10
    assert channel_duty(bytes(regs), 0) == 1.0
    regs[0x09] |= 0x10                                 # ... but full off wins
    assert channel_duty(bytes(regs), 0) == 0.0


def test_shield_motor_direction_and_speed():
    mirror = Pca9685Mirror()
    full_on, full_off = (4096, 0), (0, 4096)
    mirror.apply([I2cEvent(0, 0x60, "W", 0x00, 0x20)])  # wake: a sleeping chip drives nothing
    # M1: PWM ch 8, IN1 ch 10, IN2 ch 9 -- Adafruit run(FORWARD): IN2 low, IN1 high
    events = [*led_write(0, 9, *full_off), *led_write(4, 10, *full_on),
              *led_write(8, 8, 0, 1024), stop(12)]
    mirror.apply(events)
    assert mirror.motor(1) == 0.25
    mirror.apply([*led_write(20, 10, *full_off), *led_write(24, 9, *full_on), stop(28)])
    assert mirror.motor(1) == -0.25
    mirror.apply([*led_write(30, 9, *full_off), stop(34)])
    assert mirror.motor(1) == 0.0 and motor_command(bytes(mirror.regs), 2) == 0.0


def test_mirror_matches_the_emulated_chip_after_the_sketch(sketch_elf):
    with PilBoard(sketch_elf) as board:
        board.run_until(400_000)
        mirror = Pca9685Mirror()
        mirror.apply(board.i2c_events())
        chip = board.pca9685_registers()
    assert bytes(mirror.regs) == chip
    assert mirror.duty(8) == 0.5                       # the sketch's LED8: off = 0x0800
    assert mirror.motor(1) == 0.0                      # IN1/IN2 still off: released


def test_chip_and_mirror_honour_sleep_and_the_prescale_rules(pca_rules_elf):
    """PRE_SCALE written while awake is ignored, below 3 is clamped, and a sleeping chip drives
    no output, in the harness's chip and in the mirror alike (datasheet 7.3.1, 7.3.5)."""
    with PilBoard(pca_rules_elf) as board:
        board.run_until(1_600_000)
        events = board.i2c_events()
        chip = board.pca9685_registers()
        uart = board.read_stamped()
    assert [b.value for b in uart if b.value in b"AZ"] == list(b"AZ")
    awake_until = next(b.cycle for b in uart if b.value == ord("A"))
    before = Pca9685Mirror()
    before.apply([e for e in events if e.cycle < awake_until])
    assert before.regs[0xFE] == 0x1E                   # the write while awake did nothing
    assert before.motor(1) == 0.5 and not before.asleep
    mirror = Pca9685Mirror()
    mirror.apply(events)
    assert bytes(mirror.regs) == chip
    assert chip[0xFE] == 3                             # 0x01 asked, 3 taken
    assert mirror.asleep and mirror.duty(8) == 0.5 and mirror.motor(1) == 0.0
