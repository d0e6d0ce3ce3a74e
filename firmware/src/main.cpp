// mamr UNO firmware: the HAL loop around the portable core.
//
// Serial bytes go into the core with the time they arrived; the core's encoded replies go back
// out as fast as the UART buffer takes them; the core's actuator commands drive the brakes and
// the motor. All control logic is in firmware/lib/mamr_core; this file only moves bytes, time
// and pin states. See docs/hardware.md for wiring and docs/protocol.md for the link.
#include <Arduino.h>
#include <EEPROM.h>

#include "mamr_core.h"
#include "mamr_hal.h"
#include "mamr_uart.h"

static mamr_core_t g_core; // the one core instance (the core itself has no globals)
static bool g_drive_fault;
static uint32_t g_drive_retry_ms; // last attempt to bring a missing motor driver up

// Load the parameter image from EEPROM and start the core (defaults if blank or corrupt).
static void core_begin(void)
{
    uint8_t image[MAMR_EEPROM_IMAGE_LEN];
    for (uint16_t i = 0; i < sizeof image; i++) {
        image[i] = EEPROM.read((int)i);
    }
    mamr_core_init(&g_core, image, sizeof image);
}

// The core's entry points and the step report, kept out of line: LTO would inline them into
// loop(), and PIL times a control step as the calls of these symbols (benchmarks/
// control_step_cycles.py). A call and return cost ~10 cycles each.
extern "C" __attribute__((noinline)) void mamr_fw_rx(const uint8_t *bytes, uint8_t n,
                                                     uint32_t now_us)
{
    mamr_core_rx(&g_core, bytes, n, now_us);
}

extern "C" __attribute__((noinline)) uint8_t mamr_fw_tx(uint8_t *out, uint8_t cap)
{
    return (uint8_t)mamr_core_tx(&g_core, out, cap);
}

// Called once right after each mamr_fw_rx call that ran a control step, with its duration.
extern "C" __attribute__((noinline)) void mamr_fw_step_done(uint32_t dt_us)
{
    mamr_core_set_compute_us(&g_core, dt_us > 0xFFFFu ? 0xFFFFu : (uint16_t)dt_us);
}

// Feed received bytes to the core; time the calls that ran a control step. At most two
// chunks per loop, so a busy link never delays applying the outputs.
static void pump_rx(void)
{
    uint8_t buf[32];
    uint8_t n;
    for (uint8_t chunk = 0; chunk < 2 && (n = mamr_uart_read(buf, sizeof buf)) > 0; chunk++) {
        uint16_t steps = mamr_core_steps(&g_core);
        uint32_t t0 = micros();
        mamr_fw_rx(buf, n, t0);
        uint32_t dt = micros() - t0;
        if (mamr_core_steps(&g_core) != steps) {
            mamr_fw_step_done(dt);
        }
    }
}

// Hand the core's pending bytes to the UART ring without ever blocking on a full one.
static void pump_tx(void)
{
    uint8_t buf[32];
    uint8_t room = mamr_uart_tx_room();
    uint8_t n = mamr_fw_tx(buf, room < sizeof buf ? room : sizeof buf);
    if (n) {
        mamr_uart_write(buf, n);
    }
}

// After SAVE_PARAMS, write the image (update() skips unchanged bytes to spare the cells).
static void persist_params(void)
{
    if (!mamr_core_eeprom_dirty(&g_core)) {
        return;
    }
    uint8_t image[MAMR_EEPROM_IMAGE_LEN];
    uint16_t n = mamr_core_eeprom_image(&g_core, image, sizeof image);
    for (uint16_t i = 0; i < n; i++) {
        EEPROM.update((int)i, image[i]);
    }
}

void setup()
{
    mamr_hal_safe_pins(); // outputs off from reset, before anything that could fail
    core_begin();
    mamr_uart_begin(MAMR_PROTOCOL_DEFAULT_BAUD);
    g_drive_fault = !mamr_hal_drive_begin();
}

void loop()
{
    pump_rx();
    mamr_core_poll(&g_core, micros());
    mamr_outputs_t out;
    mamr_core_outputs(&g_core, &out);
    uint32_t now_ms = millis();
    mamr_hal_brakes(out.brake1, out.brake2, now_ms);
    if (g_drive_fault && out.drive_mN == 0 && now_ms - g_drive_retry_ms >= 1000u) {
        g_drive_retry_ms = now_ms; // shield powered late or bus recovered: try once a second
        g_drive_fault = !mamr_hal_drive_begin();
    }
    mamr_hal_drive(out.drive_mN);
    mamr_hal_led(out.mode, g_drive_fault, now_ms);
    pump_tx();
    persist_params();
}
