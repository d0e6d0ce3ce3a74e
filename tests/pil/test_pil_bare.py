"""PIL harness against a bare avr-libc firmware (fixtures/bare_echo.c): UART, pins, lockstep.

At 250000 baud (UBRR0 = 7, U2X0) one 8N1 frame is 10 bits x 64 cycles = 640 cycles: RX and TX
stamps are exact multiples of it, which is what the timing assertions check.
"""

from __future__ import annotations

from itertools import pairwise

import pytest
from mamr_host.pil import PilBoard, PilError, frame_end_to_pin_latency

FRAME = 640            # cycles per UART frame at 250 kbaud, 8N1, 16 MHz
BOOT = 1_000           # cycles: the fixture has configured UART and pins well before this


def booted(elf) -> PilBoard:
    board = PilBoard(elf)
    board.run_until(BOOT)
    return board


def test_boot_pins_are_deterministic_and_early(bare_elf):
    runs = []
    for _ in range(2):
        with PilBoard(bare_elf) as board:
            board.run_until(BOOT)
            runs.append(board.pin_events())
    assert runs[0] == runs[1]
    by_pin = {}
    for ev in runs[0]:
        by_pin.setdefault(ev.pin, []).append(ev)
    # DDRB makes B0 and B5 outputs at 0 (same instruction), then PB5 goes high after UART init.
    assert [e.level for e in by_pin["B5"]] == [0, 1]
    assert [e.level for e in by_pin["B0"]] == [0]
    assert by_pin["B0"][0].cycle == by_pin["B5"][0].cycle
    assert 0 < by_pin["B5"][0].cycle < by_pin["B5"][1].cycle < 200
    assert set(by_pin) == {"B0", "B5"}


def test_uart_echo_round_trip_at_baud_rate(bare_elf):
    with booted(bare_elf) as board:
        start = board.cycle
        board.write(b"hello")
        board.run_cycles(8 * FRAME)
        assert board.read() == b"hello"
        rx = board.history.uart_rx
        # back-to-back RX: byte k is complete exactly (k + 1) frames after the write
        assert [b.cycle - start for b in rx] == [FRAME * (k + 1) for k in range(5)]
        tx = board.history.uart_tx
        # the echo starts a few instructions after RX and takes one frame on the wire
        first_echo = tx[0].cycle - rx[0].cycle
        assert FRAME < first_echo < FRAME + 64
        assert all(b.cycle - a.cycle >= FRAME for a, b in pairwise(tx))


def test_read_drains_and_stamps_are_monotonic(bare_elf):
    with booted(bare_elf) as board:
        board.write(b"ab")
        board.run_cycles(4 * FRAME)
        stamped = board.read_stamped()
        assert [b.value for b in stamped] == list(b"ab")
        assert board.read() == b""
        assert stamped[0].cycle < stamped[1].cycle <= board.cycle


def test_lockstep_steps_never_see_future_and_match_one_long_run(bare_elf):
    payload = b"xyz\x00w\x00"
    with booted(bare_elf) as board:
        board.write(payload)
        board.run_cycles(12 * FRAME)
        reference = (board.history.uart_tx, board.history.uart_rx, board.history.pins)
    with booted(bare_elf) as board:
        board.write(payload)
        end = board.cycle + 12 * FRAME
        previous = board.cycle
        lists = (board.history.uart_tx, board.history.uart_rx, board.history.pins)
        seen = [len(events) for events in lists]  # boot events came before
        while board.cycle < end:
            target = min(board.cycle + 97, end)  # odd step: not aligned to anything
            result = board.run_until(target)
            assert 0 <= result.cycle - target <= 4  # at most one instruction past the target
            for i, events in enumerate(lists):
                assert all(previous <= e.cycle <= result.cycle for e in events[seen[i]:])
                seen[i] = len(events)
            previous = result.cycle
        stepped = (board.history.uart_tx, board.history.uart_rx, board.history.pins)
    # lockstep granularity does not change what the firmware does, to the cycle
    assert stepped == reference


def test_stop_on_pin_returns_at_the_event(bare_elf):
    with booted(bare_elf) as board:
        board.write(b"k\x00")
        result = board.run_until(board.cycle + 100 * FRAME, stop_on="pin")
        assert result.reason == "event"
        ev = board.pin_events()[-1]
        assert (ev.pin, ev.level) == ("B0", 1)
        assert 0 <= result.cycle - ev.cycle <= 4
        assert board.pin_level("B0") == 1


def test_frame_end_to_pin_latency_is_small_and_deterministic(bare_elf):
    latencies = []
    for _ in range(2):
        with booted(bare_elf) as board:
            board.write(b"pose\x00pose\x00")
            board.run_cycles(14 * FRAME)
            lat = frame_end_to_pin_latency(board.history.uart_rx, board.history.pins,
                                           end_byte=0x00, watch=["B0"])
            latencies.append([x.cycles for x in lat])
    assert latencies[0] == latencies[1]
    assert len(latencies[0]) == 2
    # polled loop: RXC seen, UDR read, compare, PINB write -- a handful of instructions
    assert all(0 < c < 40 for c in latencies[0])


def test_rx_overrun_loses_bytes_like_the_hardware(bare_elf):
    with booted(bare_elf) as board:
        board.write(b"S123456")   # 'S' stalls 12.5 frames: 2 bytes fit the RX buffer
        board.run_cycles(30 * FRAME)
        assert board.read() == b"12"
        assert bytes(x.value for x in board.history.lost) == b"3456"
        assert {x.reason for x in board.history.lost} == {"overrun"}
        assert board.info()["rx_lost"] == "4"


def test_rx_interrupt_fires_again_while_a_byte_is_unread(rx_isr_elf):
    # rx_isr_burst.c: 'C' keeps interrupts off for 2.5 frames, so 'a' and 'b' both wait in the
    # two-byte receive buffer. RXC is a level: the ISR must run twice after sei(), with no
    # third byte to push 'b' out (the end byte of a POSE frame once waited for the next frame).
    with booted(rx_isr_elf) as board:
        board.write(b"Cab")
        board.run_cycles(20 * FRAME)
        assert board.read() == b"Cab"
        assert not board.history.lost
        assert board.info()["rx_queued"] == "0"


def test_halt_is_reported_and_time_stops(bare_elf):
    with booted(bare_elf) as board:
        board.write(b"Q")
        result = board.run_cycles(10 * FRAME)
        assert (result.reason, result.state) == ("halted", "done")
        assert board.halted
        again = board.run_cycles(10 * FRAME)
        assert again.cycle == result.cycle


def test_crash_is_reported(bare_elf):
    with booted(bare_elf) as board:
        board.write(b"J")
        result = board.run_cycles(100 * FRAME)
        assert result.state == "crashed"
        assert board.state == "crashed"


def test_peek_reads_io_registers(bare_elf):
    with booted(bare_elf) as board:
        ddrb, portb = board.peek(0x24, 2)
        assert ddrb == 0b0010_0001 and portb & 0b0010_0000
        assert board.peek(0xC4, 1) == bytes([7])   # UBRR0L: 250 kbaud with U2X0
        with pytest.raises(PilError, match="outside data space"):
            board.peek(0x900, 1)


def test_missing_elf_is_a_clear_error(tmp_path, harness):
    with pytest.raises(PilError, match="firmware ELF not found"):
        PilBoard(tmp_path / "nope.elf", harness=harness)


def test_non_avr_file_is_refused(tmp_path, harness):
    text = tmp_path / "firmware.elf"
    text.write_text("not an elf\n")
    with pytest.raises(PilError, match="not an ELF"):
        PilBoard(text, harness=harness)
    with pytest.raises(PilError, match="not an AVR"):
        PilBoard(harness, harness=harness)  # the harness itself: an x86-64 ELF


def test_wrong_mcu_is_refused(bare_elf, harness):
    with pytest.raises(PilError, match="does not know MCU"):
        PilBoard(bare_elf, mcu="atmega9999", harness=harness)


def test_elf_for_another_avr_core_is_refused(tmp_path, harness):
    import subprocess

    from pil_avr_build import FIXTURES
    elf = tmp_path / "mega.elf"
    subprocess.run(["avr-gcc", "-mmcu=atmega2560", "-Os", str(FIXTURES / "busy_loop.c"),
                    "-o", str(elf)], check=True)
    with pytest.raises(PilError, match="avr6"):
        PilBoard(elf, harness=harness)


def test_watchdog_reset_reboots_and_is_reported(wdt_elf):
    with PilBoard(wdt_elf) as board:
        board.run_until(600_000)
        resets = board.history.resets
        assert len(resets) == 2
        # WDTO_15MS: 2048 cycles of the 128 kHz watchdog oscillator = 16 ms = 256000 cycles
        assert all(abs(b - a - 256_000) < 200 for a, b in zip([0, *resets], resets))
        assert board.read() == b"BBB"                  # one banner per boot
        levels = [(e.cycle, e.level) for e in board.pin_events() if e.pin == "B5"]
        # reset returns PB5 to an input (Z) until the new boot drives it again
        assert [lv for _, lv in levels] == [0, 1, None, 0, 1, None, 0, 1]
        assert levels[2][0] == resets[0]
        assert board.info()["resets"] == "2"
        assert board.state == "running"


def test_sleeping_firmware_keeps_time_and_stops_at_the_target(sleep_elf):
    with PilBoard(sleep_elf) as board:
        for k in range(1, 51):
            target = k * 2_003                   # not a multiple of the tick
            result = board.run_until(target)
            assert result.reason == "target" and 0 <= result.cycle - target <= 4
        toggles = [e.cycle for e in board.pin_events() if e.pin == "B2" and e.level is not None]
        assert result.state == "sleeping"
        info = board.info()
    periods = {b - a for a, b in pairwise(toggles[1:])}
    assert periods == {2000}                     # the timer, not the RUN steps, sets the pace
    assert len(toggles) >= 49
    assert int(info["sleep_cycles"]) > 0.9 * result.cycle


def test_profiled_function_cycles_are_exact(bare_elf):
    with booted(bare_elf) as board:
        board.profile("stall")
        board.write(b"SS")
        result = board.run_cycles(40 * FRAME, stop_on=["call"])
        assert result.reason == "event"
        first = board.calls()
        board.run_cycles(40 * FRAME)
        calls = first + board.calls()
    assert [c.name for c in calls] == ["stall", "stall"]
    # _delay_loop_2(2000) is 4 cycles per turn; the rest is the ldi/call-free body and ret
    assert all(8000 <= c.cycles <= 8012 for c in calls)
    assert calls[0].cycles == calls[1].cycles


def test_profiled_calls_count_the_interrupt_handlers_apart(isr_call_elf):
    # isr_in_call.c: work() is 20,000 cycles of its own; a timer handler of ~200 cycles cuts in
    # every 1,000 cycles. The call's cycles hold the handlers'; its own cycles do not.
    with PilBoard(isr_call_elf) as board:
        board.profile("work")
        result = board.run_until(200_000)
        calls = board.calls()
        pins = board.pin_events()
    assert result.reason == "halted" or result.state == "done", result
    assert [c.name for c in calls] == ["work"] * 3
    for call in calls:
        handlers = [e for e in pins if e.pin == "B2" and e.level is not None
                    and call.cycle <= e.cycle < call.cycle + call.cycles]
        assert 18 <= len(handlers) <= 26                 # ~24 of them fell inside the call
        # 200 cycles of spinning plus the handler's saves, restores and RETI (~33) each
        assert 200 * len(handlers) <= call.isr_cycles <= 250 * len(handlers)
        # the CPU's ~5 cycles of taking each interrupt stay with the call (pil_io.c)
        assert 20_000 <= call.own_cycles <= 20_012 + 8 * len(handlers)
        assert call.cycles == call.own_cycles + call.isr_cycles


def test_profiling_an_unknown_function_is_refused(bare_elf):
    with booted(bare_elf) as board:
        with pytest.raises(PilError, match="no function uart_get"):
            board.profile("uart_get")                  # inlined away by -Os
        with pytest.raises(PilError, match="unknown stop_on"):
            board.run_cycles(10, stop_on=["bogus"])


def test_pin_released_from_pwm_while_its_waveform_is_low_is_seen(pwm_release_elf):
    # simavr raises the pin's IRQ with the timer's waveform, and drops a raise that repeats the
    # last value: the harness must still see the PORT write that drives the pin low.
    with PilBoard(pwm_release_elf) as board:
        board.run_until(100_000)
        d6 = [(e.cycle, e.level) for e in board.pin_events() if e.pin == "D6"]
        pwm = [(e.register, e.value) for e in board.pwm_events()]
    assert [lv for _, lv in d6] == [0, 1, 0]
    assert 50_000 < d6[-1][0] < 70_000
    assert ("TCCR0A", 0b1000_0011) in pwm and ("OCR0A", 110) in pwm   # the hold phase
    assert board.pin_level("D6") == 0


def test_polled_twi_master_sees_the_datasheet_status_codes(twi_polled_elf):
    # ATmega328P table 22-2: START 0x08, SLA+W ACK 0x18 / NACK 0x20, data ACK 0x28.
    # (simavr 1.6 alone reports SLA+W as 0x28 and leaves TWINT set after writing it to one.)
    with PilBoard(twi_polled_elf) as board:
        board.run_until(200_000)
        report = board.read()
        writes = [(w.addr, w.reg, w.value) for w in board.i2c_writes()]
    assert report == b"T\x08\x18\x28\x28E" + b"T\x08\x20E"
    assert writes == [(0x60, 0x00, 0x20)]       # register pointer 0x00, then MODE1 = 0x20


def test_strict_level_interrupt_polling_changes_nothing_observable(bare_elf):
    events = []
    for strict in (False, True):
        with PilBoard(bare_elf, strict_level_int=strict) as board:
            board.run_until(BOOT)
            board.write(b"ab\x00")
            board.run_cycles(6 * FRAME)
            events.append((board.history.uart_tx, board.history.pins, board.cycle))
    assert events[0] == events[1]


def test_a_dead_harness_is_a_clear_error_not_a_hang(bare_elf):
    board = booted(bare_elf)
    board._proc.kill()                                  # simulate a crash of the harness
    with pytest.raises(PilError, match="harness exited"):
        board.run_cycles(FRAME)
    with pytest.raises(PilError, match="closed"):
        board.run_cycles(FRAME)
    board.close()                                       # idempotent after the failure


def test_unknown_command_is_refused_by_the_harness(bare_elf):
    with booted(bare_elf) as board:
        with pytest.raises(PilError, match="unknown or malformed command"):
            board._command("FLY 1")
        assert board.run_cycles(10).reason == "target"  # the session goes on
