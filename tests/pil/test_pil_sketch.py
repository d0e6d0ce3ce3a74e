"""PIL harness against an Arduino-core sketch (fixtures/sketch_wire.cpp): Serial at 250 kbaud,
Wire to a PCA9685 at 0x60 (decoded by the harness's emulated device), analogWrite, digitalWrite.
"""

from __future__ import annotations

from itertools import pairwise

import pytest
from mamr_host.pil import I2cWrite, PilBoard, frame_end_to_pin_latency

FRAME = 640
READY_BY = 400_000   # cycles (25 ms): setup() finishes well before (I2C at 100 kHz, 20 bytes)


@pytest.fixture
def ready_board(sketch_elf):
    board = PilBoard(sketch_elf)
    board.run_until(READY_BY)
    yield board
    board.close()


def test_setup_banner_reports_pca_readback_and_nack(ready_board):
    text = ready_board.read().decode("ascii")
    assert text.endswith("READY\r\n")
    # MODE1 read back through the emulated device; Wire's status 2 for the absent 0x41:
    # "received NACK on transmit of address", as on the hardware
    assert text.splitlines()[0] == "M20 N2"


def test_pca9685_register_writes_are_decoded(ready_board):
    writes = ready_board.i2c_writes()
    assert [(w.addr, w.reg, w.value) for w in writes] == [
        (0x60, 0x00, 0x20),                                    # MODE1: auto-increment
        (0x60, 0x26, 0x00), (0x60, 0x27, 0x00),                # LED8_ON  = 0
        (0x60, 0x28, 0x00), (0x60, 0x29, 0x08),                # LED8_OFF = 0x0800
    ]
    assert all(isinstance(w, I2cWrite) for w in writes)
    cycles = [w.cycle for w in writes]
    assert cycles == sorted(cycles) and len(set(cycles)) == len(cycles)
    # consecutive bytes of one transaction: 9 SCL periods at 100 kHz (TWBR = 72: 160 cycles
    # each, the harness's correction of simavr's 1 us/bit) plus the Wire ISR's own work
    scl = 16 + 2 * 72
    assert all(9 * scl <= b - a < 9 * scl + 200 for a, b in pairwise(cycles[1:]))
    regs = ready_board.pca9685_registers()
    assert regs[0x00] == 0x20 and regs[0x26:0x2A] == bytes([0, 0, 0, 0x08])
    assert regs[0xFE] == 0x1E                                  # PRE_SCALE untouched: reset value


def test_i2c_transactions_reads_and_nacks_are_reported(sketch_elf):
    with PilBoard(sketch_elf) as board:
        board.run_until(READY_BY)
        events = board.i2c_events()
    kinds = [(e.addr, e.kind) for e in events]
    assert kinds.count((0x60, "E")) == 3                      # two writes, one write+read
    reads = [(e.reg, e.value) for e in events if e.kind == "R"]
    assert reads == [(0x00, 0x20)]
    assert (0x41, "N") in kinds


def test_pca9685_disabled_nacks_everything(sketch_elf):
    with PilBoard(sketch_elf, pca9685_addr=None) as board:
        board.run_until(READY_BY)
        events = board.i2c_events()
        assert {(e.addr, e.kind) for e in events} == {(0x60, "N"), (0x41, "N")}
        assert board.read().decode().startswith("MFFFFFFFF N")  # requestFrom got nothing: -1


def test_analog_write_shows_in_pwm_registers(ready_board):
    pwm = {e.register: e.value for e in ready_board.pwm_events()}
    assert pwm["OCR1A"] == 77
    assert pwm["TCCR1A"] & 0b1000_0000                         # COM1A1: OC1A (pin 9) driven


def test_serial_echo_and_brake_pin_through_the_arduino_core(ready_board):
    ready_board.read()
    ready_board.pin_events()
    ready_board.write(b"pose\x00")
    ready_board.run_cycles(10 * FRAME)
    assert ready_board.read() == b"pose"
    changes = [e for e in ready_board.pin_events() if e.pin == "D7"]
    assert [e.level for e in changes] == [1]
    lat = frame_end_to_pin_latency(ready_board.history.uart_rx, ready_board.history.pins,
                                   watch=["D7"])
    # RX ISR into the ring buffer, loop() polls it, digitalWrite: hundreds of cycles, not more
    assert lat[-1].cycles is not None and 0 < lat[-1].cycles < 2_000


def test_more_than_the_64_byte_rx_buffer_arrives_intact(ready_board):
    ready_board.read()
    data = bytes(range(1, 201))                                 # 200 bytes, no 0x00
    ready_board.write(data)
    ready_board.run_cycles(210 * FRAME)
    assert ready_board.read() == data
    assert ready_board.history.lost == []


def test_blocking_wire_writes_cost_their_bus_time(sketch_elf):
    results = []
    for _ in range(2):
        with PilBoard(sketch_elf) as board:
            board.profile("_ZL9pca_writehPKhh")        # static pca_write(reg, data, n)
            board.run_until(READY_BY)
            results.append([c.cycles for c in board.calls()])
    assert results[0] == results[1]                   # deterministic to the cycle
    one, four = results[0]
    scl = 16 + 2 * 72
    # address + register + n data bytes, 9 SCL periods each, plus the Wire library's work
    assert 3 * 9 * scl < one < 3 * 9 * scl + 1500
    assert 6 * 9 * scl < four < 6 * 9 * scl + 1500


def test_uno_pin_names_match_the_sketch_pins(ready_board):
    from mamr_host.pil import uno_pin
    assert ready_board.pin_level(uno_pin(7)) == 0     # BRAKE_PIN, an output, low
    assert uno_pin(9) == "B1" and uno_pin("A3") == "C3"
