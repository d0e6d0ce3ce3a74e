// Drive motor: force command -> duty by a linear calibration, then either the Adafruit Motor
// Shield V2 (PCA9685 + TB6612 over I2C, default) or a PWM+DIR H-bridge (MAMR_DRIVE_HBRIDGE).
#include <Arduino.h>

#include "mamr_hal.h"
#include "mamr_pca9685.h"
#include "mamr_pins.h"
#include "mamr_twi.h"

#if !MAMR_DRIVE_HBRIDGE
// PCA9685 channels of each shield port (PWM, IN1, IN2), from the shield's schematic.
static const uint8_t SHIELD_CH[4][3] = {{8, 10, 9}, {13, 11, 12}, {2, 4, 3}, {7, 5, 6}};
// 1.6 kHz: Adafruit's default for the shield, well inside the TB6612's range. It is audible (a
// whine at low duty); the PCA9685 cannot go much above (prescale >= 3: 1.5 kHz .. 6.1 kHz at
// most, with coarse steps), and the motor's inductance smooths the current at this frequency.
static const uint16_t SHIELD_PWM_HZ = 1600;
#endif

static int16_t g_sent_permil = 0x7FFF; // last duty written (0x7FFF: none yet, force a write)
static bool g_drive_ok;                // driver up and its last write succeeded

int16_t mamr_hal_drive_permil(int16_t drive_mN)
{
    // duty = deadband + (1000 - deadband) * |F| / F_full, sign of F; F = 0 -> 0. Integer only.
    int32_t f = (int32_t)drive_mN * MAMR_DRIVE_SIGN;
    if (f == 0) {
        return 0;
    }
    int32_t mag = f < 0 ? -f : f;
    int32_t permil = MAMR_DRIVE_DEADBAND_PERMIL +
                     (1000L - MAMR_DRIVE_DEADBAND_PERMIL) * mag / MAMR_DRIVE_FULL_SCALE_MN;
    if (permil > 1000) {
        permil = 1000;
    }
    return (int16_t)(f < 0 ? -permil : permil);
}

#if MAMR_DRIVE_HBRIDGE

bool mamr_hal_drive_begin(void)
{
    mamr_pins_hbridge(false, 0); // pins are outputs since mamr_hal_safe_pins
    g_sent_permil = 0;
    g_drive_ok = true;
    return true;
}

// Write one duty to the bridge. A reversal first takes the PWM to 0, then flips DIR: the bridge
// never sees the old duty in the new direction.
static bool drive_write(int16_t permil)
{
    int16_t mag = permil < 0 ? -permil : permil;
    bool reverse = permil < 0;
    if (g_sent_permil != 0x7FFF && (g_sent_permil < 0) != reverse) {
        mamr_pins_hbridge(g_sent_permil < 0, 0);
    }
    mamr_pins_hbridge(reverse, (uint8_t)((int32_t)mag * 255 / 1000));
    return true;
}

static bool drive_check(void)
{
    return true; // the bridge is driven by the MCU's own pins
}

#else

bool mamr_hal_drive_begin(void)
{
    mamr_pins_pca_oe(false);
    mamr_twi_begin(400000);
    bool ok = mamr_pca9685_begin(MAMR_SHIELD_ADDR, SHIELD_PWM_HZ);
    g_sent_permil = ok ? 0 : 0x7FFF;
    g_drive_ok = ok;
    mamr_pins_pca_oe(ok); // outputs on only once every channel is known to be off
    return ok;
}

// Write one duty to the shield port. The input going low is written first (like Adafruit's
// library): on a reversal both inputs are low (coast) for a moment, never both high.
static bool drive_write(int16_t permil)
{
    const uint8_t *ch = SHIELD_CH[MAMR_SHIELD_MOTOR - 1];
    int16_t mag = permil < 0 ? -permil : permil;
    uint16_t duty = (uint16_t)((int32_t)mag * 4096 / 1000);
    uint8_t low = permil > 0 ? ch[2] : ch[1];   // the input that must be low
    uint8_t high = permil > 0 ? ch[1] : ch[2];  // the one that is high (unless permil == 0)
    bool ok = mamr_pca9685_duty(MAMR_SHIELD_ADDR, low, 0);
    ok = ok && mamr_pca9685_duty(MAMR_SHIELD_ADDR, high, permil != 0 ? 4096 : 0);
    ok = ok && mamr_pca9685_duty(MAMR_SHIELD_ADDR, ch[0], duty);
    return ok;
}

static bool drive_check(void)
{
    return mamr_pca9685_check(MAMR_SHIELD_ADDR);
}

#endif

bool mamr_hal_drive_ok(void)
{
    return g_drive_ok;
}

static int16_t g_drive_mN;     // last command seen and its duty: the calibration divides,
static int16_t g_drive_permil; // so it runs only when the command changes, not every loop
static uint32_t g_written_ms;  // when the duty was last written

void mamr_hal_drive(int16_t drive_mN, uint32_t now_ms)
{
    if (drive_mN != g_drive_mN) {
        g_drive_mN = drive_mN;
        g_drive_permil = mamr_hal_drive_permil(drive_mN);
    }
    int16_t permil = g_drive_permil;
    if (!g_drive_ok) {
        return;
    }
    // While the command holds, the driver is checked every MAMR_DRIVE_REFRESH_MS by one short
    // write: that is how a driver that stopped answering (wire off, shield unpowered) is noticed
    // with no command change. Short, because the loop serves no serial byte meanwhile.
    bool ok;
    if (permil == g_sent_permil) {
        if ((uint32_t)(now_ms - g_written_ms) < MAMR_DRIVE_REFRESH_MS) {
            return;
        }
        ok = drive_check();
    } else {
        ok = drive_write(permil);
    }
    g_written_ms = now_ms;
    if (ok) {
        g_sent_permil = permil;
        return;
    }
    // The chip may hold any duty now: cut it (OE) and leave it to mamr_hal_drive_begin, which
    // the loop retries until every channel is written off again.
    g_drive_ok = false;
    g_sent_permil = 0x7FFF;
    mamr_pins_pca_oe(false);
}
