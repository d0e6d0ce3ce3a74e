// mamr UNO firmware: the HAL loop around the portable core.
//
// Serial bytes go into the core with the time they arrived; the core's encoded replies go back
// out as fast as the UART buffer takes them; the core's actuator commands drive the brakes and
// the motor. All control logic is in firmware/lib/mamr_core; this file moves bytes, time and
// pin states, and reports what only the board can see (a motor driver that stopped answering,
// a stuck I2C bus, lost serial bytes, why the MCU was reset) for the core to latch and act on.
// See docs/hardware.md for wiring, docs/protocol.md for the link, docs/safety.md for the faults.
#include <Arduino.h>
#include <avr/eeprom.h>
#include <avr/wdt.h>

#include "mamr_core.h"
#include "mamr_hal.h"
#include "mamr_twi.h"
#include "mamr_uart.h"

static mamr_core_t g_core; // the one core instance (the core itself has no globals)
static mamr_board_t g_board; // what the HAL reports to the core every loop
static uint32_t g_drive_retry_ms; // last attempt to bring a failed motor driver back (all off)
static const uint16_t DRIVE_RETRY_MS = 20;

// ---------------------------------------------------------------- reset cause

// MCUSR as found at reset. Read before the C runtime and the Arduino core start (.init3), and
// cleared at once: after a watchdog reset WDRF keeps the watchdog running at its 16 ms minimum,
// which would reset the board again before setup() ran. Optiboot clears MCUSR itself before it
// starts the sketch (versions 6 and later hand it over in r2: MAMR_BOOT_MCUSR_IN_R2=1), so on a
// stock UNO the cause may read 0, "unknown" (docs/hardware.md).
uint8_t g_reset_flags __attribute__((section(".noinit")));

extern "C" void mamr_boot_capture(void) __attribute__((naked, used, section(".init3")));
void mamr_boot_capture(void)
{
    g_reset_flags = MCUSR;
#if MAMR_BOOT_MCUSR_IN_R2
    if (!g_reset_flags) {
        __asm__ __volatile__("sts g_reset_flags, r2");
    }
#endif
    MCUSR = 0;
    wdt_disable();
    // Paint the free RAM (end of .noinit to just below the empty stack) with MAMR_STACK_PAINT,
    // so the stack's deepest reach stays readable: PIL reports it as the lowest address that
    // lost the pattern (mamr_host.pil.stack_high_water). ~1,300 bytes, ~0.3 ms at boot. The
    // stack is empty here (.init2 just set SP), and the loop keeps to registers.
    extern uint8_t __heap_start;
    for (uint8_t *p = &__heap_start; p < (uint8_t *)(RAMEND - 16); p++) {
        *p = MAMR_STACK_PAINT;
    }
}

// Two guards against a loop that stops coming round (docs/safety.md B5, docs/hardware.md):
// - The watchdog, in plain system-reset mode (WDE, no WDIE), fed once per complete loop pass:
//   120 ms without a pass resets the MCU, whatever the CPU is doing, interrupts on or off. Its
//   "interrupt, then reset" mode is not used: the switch to the reset happens only when WDT_vect
//   runs, so a hang with interrupts off (in an ISR, a cli section) left it pending for ever, no
//   reset ever came, and the PCA9685 kept driving.
// - The early stop, a heartbeat checked by Timer1 (free in this sketch: Timer0 is millis() and the
//   brake PWM, Timer2 the H-bridge PWM) every 10 ms: when the loop has not come round for 50-60
//   ms, it puts the outputs in the halted state (pins only: the loop may be stuck anywhere, even
//   mid-I2C) and leaves a mark in RAM that survives the reset. That needs interrupts on; with
//   them off, the reset is the stop.
// The mark is how a hang is recognised at boot where the bootloader cleared MCUSR (stock
// Optiboot): a hang with interrupts off leaves none, and there only the reset itself says so.
static const uint16_t WDT_MARK = 0xD06A;
uint16_t g_wdt_mark __attribute__((section(".noinit")));
static volatile bool g_wdt_fired; // the early stop ran (latched as RESET if the loop comes back)
static volatile uint8_t g_stall_ticks; // Timer1 ticks since the loop last came round
static const uint8_t STALL_TICKS = 6; // 50-60 ms: well past a slow pass (~4 ms: a stuck bus)

// flatten: the halt is inlined, so the ISR saves only the registers it uses (~30 cycles a
// tick; a call would make it save every call-clobbered one, ~60 more).
ISR(TIMER1_COMPA_vect, __attribute__((flatten)))
{
    if (++g_stall_ticks < STALL_TICKS) {
        return;
    }
    g_stall_ticks = STALL_TICKS; // stays stalled (no wrap) until the loop comes round
    g_wdt_mark = WDT_MARK;
    g_wdt_fired = true;
    mamr_hal_emergency_halt();
}

// Timer1 in CTC mode, /64, TOP 2499: a compare interrupt every 10 ms (replaces the core's
// 8-bit PWM setup of init(); nothing here uses OC1A / OC1B).
static void stall_timer_begin(void)
{
    TCCR1A = 0;
    OCR1A = 2499;
    TCCR1B = _BV(WGM12) | _BV(CS11) | _BV(CS10);
    TIMSK1 = _BV(OCIE1A);
}

// Optiboot 8 leaves EXTRF set when it exits its bootloader (after the reset pin: the button, the
// host's DTR) with a watchdog reset of its own: that WDRF is not ours. Then a mark from the
// early stop says WATCHDOG; never after a power-on (RAM random then).
static uint8_t boot_cause(uint8_t flags)
{
    if (flags & MAMR_RESET_FLAG_EXTERNAL) {
        flags &= (uint8_t)~MAMR_RESET_FLAG_WATCHDOG;
    }
    if (g_wdt_mark == WDT_MARK && !(flags & MAMR_RESET_FLAG_POWER_ON)) {
        flags |= MAMR_RESET_FLAG_WATCHDOG;
    }
    g_wdt_mark = 0;
    return flags;
}

// A watchdog reset means the loop stopped: whatever it was doing, the robot must not go on by
// itself. A brown-out means the supply sagged (stalled motor, flat battery): same. A brown-out
// flag next to the power-on flag is just the supply ramping up.
static bool reset_halts(uint8_t flags)
{
    return (flags & MAMR_RESET_FLAG_WATCHDOG) ||
           ((flags & MAMR_RESET_FLAG_BROWN_OUT) && !(flags & MAMR_RESET_FLAG_POWER_ON));
}

// ---------------------------------------------------------------- core glue

// Load the parameter image from EEPROM and start the core (defaults if blank or corrupt).
static void core_begin(void)
{
    uint8_t image[MAMR_EEPROM_IMAGE_LEN];
    eeprom_read_block(image, (const void *)0, sizeof image);
    mamr_core_init(&g_core, image, sizeof image);
    mamr_core_confirm_saves(&g_core); // SAVE_PARAMS is ACKed once written and read back
}

// The core's entry points and the step report, kept out of line: LTO would inline them into
// loop(), and PIL times a control step as the calls of these symbols (benchmarks/
// control_step_cycles.py). A call and return cost ~10 cycles each.
extern "C" __attribute__((noinline)) void mamr_fw_rx(const uint8_t *bytes, uint8_t n,
                                                     uint32_t now_us)
{
    mamr_core_rx(&g_core, bytes, n, now_us);
}

extern "C" __attribute__((noinline)) uint8_t mamr_fw_tx(const uint8_t **bytes)
{
    uint16_t n = mamr_core_tx_pending(&g_core, bytes);
    return n > 0xFFu ? 0xFFu : (uint8_t)n;
}

// Called once right after each mamr_fw_rx call that ran a control step, with its duration.
extern "C" __attribute__((noinline)) void mamr_fw_step_done(uint32_t dt_us)
{
    mamr_core_set_compute_us(&g_core, dt_us > 0xFFFFu ? 0xFFFFu : (uint16_t)dt_us);
}

// The core's hook, run inside mamr_fw_rx the moment a control step has decided: the brakes
// switch before the TELEMETRY is built and before the rest of the loop runs (pose frame end ->
// brake pin, docs/hardware.md). The drive stays in loop(): a shield write is an I2C transfer
// of ~100 us, too long for the receive path.
static void apply_brakes_now(const mamr_outputs_t *out)
{
    mamr_hal_brakes(out->brake1, out->brake2, millis());
}

// Feed received bytes to the core; time the calls that ran a control step. One frame end per
// loop pass (and at most two chunks), so each step's outputs are applied and its TELEMETRY
// encoded before the next frame runs a step: two steps in one pass would find the first
// reply not yet encoded and drop it, though the link had room. Only when the receive ring is
// filling up (the CPU falls behind the pose rate) does the pass go on to the next frame: then
// a reply is dropped rather than a pose. True if a whole valid frame was handled (its command
// may have changed the outputs).
static const uint8_t RX_BACKLOG = 24; // bytes waiting (of the 64-byte ring): over a POSE frame

static bool pump_rx(void)
{
    uint8_t buf[32];
    uint8_t n;
    uint16_t frames = mamr_core_frames(&g_core);
    for (uint8_t chunk = 0; chunk < 2 && (n = mamr_uart_read(buf, sizeof buf, MAMR_FRAME_DELIMITER)) > 0;
         chunk++) {
        uint16_t steps = mamr_core_steps(&g_core);
        uint32_t t0 = micros();
        mamr_fw_rx(buf, n, t0);
        if (mamr_core_steps(&g_core) != steps) {
            mamr_fw_step_done(micros() - t0); // the clock read only when a step ran
        }
        if (buf[n - 1] == MAMR_FRAME_DELIMITER && mamr_uart_rx_waiting() < RX_BACKLOG) {
            break; // a frame ended: its outputs and reply first
        }
    }
    return mamr_core_frames(&g_core) != frames;
}

// Hand the core's pending bytes to the UART ring without ever blocking on a full one: straight
// from the core's frame buffer (no intermediate copy), as many as the ring has room for.
static void pump_tx(void)
{
    uint8_t room = mamr_uart_tx_room();
    if (!room) {
        return;
    }
    const uint8_t *bytes;
    uint8_t n = mamr_fw_tx(&bytes);
    if (n) {
        n = n < room ? n : room;
        mamr_uart_write(bytes, n);
        mamr_core_tx_sent(&g_core, n);
    }
}

// ---------------------------------------------------------------- EEPROM, without stalling

// A cell takes 3.4 ms to write: the image is written one changed byte per loop pass, each
// started when the previous one is done, so poses keep being served (a blank EEPROM: ~250 ms).
// The core refuses configuration and START meanwhile. Then every byte is read back and the
// core answers the SAVE_PARAMS: ACK, or NAK EEPROM if a cell did not keep its value.
// The image is not copied into a buffer: its bytes are read from the core as they are written
// (170 B of RAM saved; the core refuses configuration until the save is confirmed, so the
// values stay as taken). Once per image its CRC, then ~40 cycles a byte.
static uint16_t g_save_crc; // the image's CRC, from mamr_core_eeprom_take
static uint8_t g_save_pos;
static bool g_saving;

static uint8_t image_byte(uint8_t i)
{
    return mamr_core_eeprom_byte(&g_core, i, g_save_crc);
}

static void persist_params(void)
{
    if (!g_saving) {
        if (!mamr_core_eeprom_take(&g_core, &g_save_crc)) {
            return;
        }
        g_saving = true;
        g_save_pos = 0;
    }
    if (!eeprom_is_ready()) {
        return; // the previous byte is still being written
    }
    while (g_save_pos < MAMR_EEPROM_IMAGE_LEN) {
        uint8_t i = g_save_pos++;
        uint8_t b = image_byte(i);
        if (eeprom_read_byte((const uint8_t *)(uintptr_t)i) != b) {
            eeprom_write_byte((uint8_t *)(uintptr_t)i, b); // starts, returns
            return;
        }
    }
    uint8_t ok = 1;
    for (uint8_t i = 0; i < MAMR_EEPROM_IMAGE_LEN; i++) {
        ok &= eeprom_read_byte((const uint8_t *)(uintptr_t)i) == image_byte(i);
    }
    g_saving = false;
    mamr_core_eeprom_saved(&g_core, ok);
}

// ---------------------------------------------------------------- faults

// Fault conditions present now; the core latches each and halts on the halting ones.
static uint8_t board_faults(void)
{
    uint8_t active = mamr_hal_drive_ok() ? 0 : MAMR_FAULT_DRIVE;
    uint16_t overruns = mamr_uart_rx_overruns(), frame_errors = mamr_uart_rx_frame_errors();
    if (overruns != g_board.uart_overruns || frame_errors != g_board.uart_frame_errors) {
        active |= MAMR_FAULT_UART;
    }
    g_board.uart_overruns = overruns;
    g_board.uart_frame_errors = frame_errors;
#if !MAMR_DRIVE_HBRIDGE
    uint16_t recoveries = mamr_twi_recoveries();
    if (recoveries != g_board.bus_recoveries) {
        active |= MAMR_FAULT_BUS;
    }
    g_board.bus_recoveries = recoveries;
#endif
    return active;
}

void setup()
{
    mamr_hal_safe_pins(); // outputs off from reset (OE build: OE high), before anything else
    wdt_enable(WDTO_120MS); // reset mode: a setup() that hangs (a bus wait) resets too
    core_begin();
    mamr_core_on_outputs(&g_core, apply_brakes_now);
    g_board.reset_flags = boot_cause(g_reset_flags & 0x0F);
    g_board.protection = MAMR_HAL_PROTECTION;
    if (reset_halts(g_board.reset_flags)) {
        mamr_core_faults(&g_core, MAMR_FAULT_RESET); // boot halted: SAFE, brakes on
    }
    mamr_uart_begin(MAMR_UART_BAUD); // platformio.ini; the host's --baud must match
    mamr_hal_drive_begin(); // a driver that does not answer is a DRIVE fault from the start
    wdt_reset();
    stall_timer_begin();
}

// Everything but moving bytes and EEPROM cells: the pose timeout, faults, outputs, LED. Run once
// per millisecond tick and after every frame, not on every pass: at 1 MBd a byte arrives every
// 160 cycles, and a full pass costs ~600, so passes that only move bytes keep the loop short
// (less CPU per received byte, less wait before a frame's end byte is read). Every rule here
// works in milliseconds (timeout, pull-in, LED slots, drive refresh).
static uint8_t g_house_ms; // low byte of millis() at the last housekeeping pass

static void housekeeping(uint32_t now_ms)
{
    uint32_t now_us = micros();
    mamr_core_poll(&g_core, now_us);
    mamr_core_faults(&g_core, board_faults() | (g_wdt_fired ? MAMR_FAULT_RESET : 0));
    mamr_core_set_board(&g_core, &g_board);
    mamr_outputs_t out;
    mamr_core_outputs(&g_core, &out);
    mamr_hal_brakes(out.brake1, out.brake2, now_ms);
    if (mamr_hal_drive_ok()) {
        mamr_hal_drive(out.drive_mN, now_ms); // a failed write disables the driver (OE) at once
    } else if (now_ms - g_drive_retry_ms >= DRIVE_RETRY_MS) {
        g_drive_retry_ms = now_ms; // keep trying to write every channel off again
        mamr_hal_drive_begin();
    }
    mamr_hal_led(out.mode, mamr_core_fault_flags(&g_core) & MAMR_CORE_HALTING_FAULTS, now_ms);
}

void loop()
{
    // A halting fault found since the last housekeeping (a drive write failed, the watchdog
    // fired) is latched before any byte reaches the core: no control step runs, and no
    // TELEMETRY is snapshot, on a board that cannot act (SAFE first, as every pass did before
    // housekeeping went to once per millisecond).
    if (!mamr_hal_drive_ok() || g_wdt_fired) {
        mamr_core_faults(&g_core, board_faults() | (g_wdt_fired ? MAMR_FAULT_RESET : 0));
    }
    bool frame = pump_rx();
    uint32_t now_ms = millis();
    // Not while a POSE frame comes in (from its first byte to its end: its step is worked
    // ahead): the housekeeping (a write to the shield among it) would hold the rx calls of the
    // step's head, of the body's last byte or of the end, and the brakes (docs/hardware.md).
    // Put off by one millisecond at most, so a frame that never ends cannot keep the pose
    // timeout from being polled.
    uint8_t since = (uint8_t)((uint8_t)now_ms - g_house_ms);
    if (frame || (since != 0 && (since > 1 || !mamr_core_step_waiting(&g_core)))) {
        g_house_ms = (uint8_t)now_ms;
        housekeeping(now_ms);
    }
    pump_tx();
    // The core's spare-time work (the speed loop's integration a step leaves for later; PIL
    // times it as mamr_ctrl_speed_update): after pump_tx, so the reply is not held for it.
    mamr_core_idle(&g_core);
    persist_params(); // every pass: the next EEPROM cell starts the moment the last is done
    // Fed only here, once per complete pass: a loop that hangs or stops coming round (a bug, a
    // stack overflow, a peripheral wait gone wrong, interrupts on or off) is stopped within
    // 60 ms (interrupts on) and resets the MCU within 120 ms; the board then boots halted with
    // reset_flags saying WATCHDOG (where the cause can be read: docs/hardware.md).
    wdt_reset();
    g_stall_ticks = 0;
}
