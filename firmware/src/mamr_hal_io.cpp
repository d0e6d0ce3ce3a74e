// Brakes (TIP120 low-side switches with flyback diodes) and the status LED.
#include <Arduino.h>

#include "mamr_hal.h"
#include "mamr_pins.h"

static uint8_t g_brake_on;           // bit i: brake i + 1 applied (the pins' last state)
static uint8_t g_brake_held;         // bit i: brake i + 1 already dropped to the hold duty
static uint32_t g_brake_since_ms[2]; // when it last switched (engaged, for the pull-in)

void mamr_hal_safe_pins(void)
{
    mamr_pins_init();
    g_brake_on = 0;
}

void mamr_hal_emergency_halt(void)
{
    mamr_pins_pca_oe(false);
#if MAMR_DRIVE_HBRIDGE
    mamr_pins_hbridge(false, 0);
#endif
    mamr_pins_brakes_full(3u, 3u);
    g_brake_on = 3u; // what the pins are now: on, at full current
    g_brake_held = 3u;
}

// Full current to pull a plunger in, then a lower PWM that still holds it, so the solenoid does
// not overheat during long ALIGN phases. The pins of the brakes that engage or release switch
// first, both in one write, and the bookkeeping follows: this runs in the control step's hook,
// between a pose frame's end and the brake pin (docs/hardware.md).
void mamr_hal_brakes(uint8_t brake1, uint8_t brake2, uint32_t now_ms)
{
    uint8_t on = (uint8_t)((brake1 ? 1u : 0u) | (brake2 ? 2u : 0u));
    uint8_t changed = (uint8_t)(on ^ g_brake_on);
    if (changed) {
        mamr_pins_brakes_full(changed, on);
        g_brake_on = on;
        g_brake_held &= (uint8_t)~changed;
        if (changed & 1u) {
            g_brake_since_ms[0] = now_ms;
        }
        if (changed & 2u) {
            g_brake_since_ms[1] = now_ms;
        }
    }
    uint8_t pulling = (uint8_t)(on & ~g_brake_held); // on at full current
    for (uint8_t i = 0; MAMR_BRAKE_HOLD_DUTY < 255 && pulling && i < 2; i++) {
        if (((pulling >> i) & 1u) &&
            (uint32_t)(now_ms - g_brake_since_ms[i]) >= MAMR_BRAKE_PULLIN_MS) {
            g_brake_held |= (uint8_t)(1u << i);
            mamr_pins_brake(i, MAMR_BRAKE_HOLD_DUTY);
        }
    }
}

// LED patterns: 8 slots of 125 ms per second, bit i = LED on in slot i (docs/hardware.md).
static uint8_t led_pattern(uint8_t mode, bool fault)
{
    if (fault) {
        return 0x15; // three short flashes: a halting fault (driver not answering, reset cause)
    }
    switch (mode) {
    case MAMR_MODE_IDLE: return 0x01;       // heartbeat
    case MAMR_MODE_SAFE: return 0x05;       // double flash
    case MAMR_MODE_STOPPED: return 0x0F;    // 1 Hz blink
    case MAMR_MODE_ALIGN: return 0x55;      // 4 Hz blink
    case MAMR_MODE_APPROACH_X: return 0x33; // 2 Hz blink
    case MAMR_MODE_PARKED: return 0xFF;     // steady
    default: return 0x00;
    }
}

// The pattern's slot, (now_ms / 125) % 8, kept by counting slots instead: the loop calls this
// every pass, and a 32-bit division costs ~600 cycles there (it delays every received byte).
static uint32_t g_led_slot_ms; // start of the current 125 ms slot
static uint8_t g_led_slot;     // its index, 0..7

void mamr_hal_led(uint8_t mode, bool fault, uint32_t now_ms)
{
    while ((uint32_t)(now_ms - g_led_slot_ms) >= 125u) {
        g_led_slot_ms += 125u;
        g_led_slot = (uint8_t)((g_led_slot + 1u) & 7u);
    }
    mamr_pins_led((led_pattern(mode, fault) >> g_led_slot) & 1u);
}
