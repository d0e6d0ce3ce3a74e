// Drive motor: force command -> duty by a linear calibration, then either the Adafruit Motor
// Shield V2 (PCA9685 + TB6612 over I2C, default) or a PWM+DIR H-bridge (MAMR_DRIVE_HBRIDGE).
#include <Arduino.h>

#include "mamr_hal.h"
#include "mamr_pca9685.h"
#include "mamr_pins.h"
#include "mamr_twi.h"

#if !defined(MAMR_DRIVE_HBRIDGE) || !MAMR_DRIVE_HBRIDGE
// PCA9685 channels of each shield port (PWM, IN1, IN2), from the shield's schematic.
static const uint8_t SHIELD_CH[4][3] = {{8, 10, 9}, {13, 11, 12}, {2, 4, 3}, {7, 5, 6}};
static const uint16_t SHIELD_PWM_HZ = 1600; // above hearing-annoying range, TB6612 copes
#endif

static int16_t g_sent_permil = 0x7FFF; // last duty written (0x7FFF: none yet, force a write)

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

#if defined(MAMR_DRIVE_HBRIDGE) && MAMR_DRIVE_HBRIDGE

bool mamr_hal_drive_begin(void)
{
    mamr_pins_hbridge(false, 0); // pins are outputs since mamr_hal_safe_pins
    g_sent_permil = 0;
    return true;
}

// Write one duty to the bridge: direction pin, then PWM magnitude.
static bool drive_write(int16_t permil)
{
    int16_t mag = permil < 0 ? -permil : permil;
    mamr_pins_hbridge(permil < 0, (uint8_t)((int32_t)mag * 255 / 1000));
    return true;
}

#else

bool mamr_hal_drive_begin(void)
{
    mamr_twi_begin(400000);
    bool ok = mamr_pca9685_begin(MAMR_SHIELD_ADDR, SHIELD_PWM_HZ);
    g_sent_permil = ok ? 0 : 0x7FFF;
    return ok;
}

// Write one duty to the shield port: release first so the H-bridge never shorts mid-change.
static bool drive_write(int16_t permil)
{
    const uint8_t *ch = SHIELD_CH[(MAMR_SHIELD_MOTOR - 1) & 3];
    int16_t mag = permil < 0 ? -permil : permil;
    uint16_t duty = (uint16_t)((int32_t)mag * 4096 / 1000);
    bool ok = mamr_pca9685_duty(MAMR_SHIELD_ADDR, ch[0], duty);
    ok = ok && mamr_pca9685_duty(MAMR_SHIELD_ADDR, ch[1], permil > 0 ? 4096 : 0);
    ok = ok && mamr_pca9685_duty(MAMR_SHIELD_ADDR, ch[2], permil < 0 ? 4096 : 0);
    return ok;
}

#endif

static int16_t g_drive_mN;     // last command seen and its duty: the calibration divides,
static int16_t g_drive_permil; // so it runs only when the command changes, not every loop

void mamr_hal_drive(int16_t drive_mN)
{
    if (drive_mN != g_drive_mN) {
        g_drive_mN = drive_mN;
        g_drive_permil = mamr_hal_drive_permil(drive_mN);
    }
    int16_t permil = g_drive_permil;
    if (permil != g_sent_permil && drive_write(permil)) {
        g_sent_permil = permil; // on an I2C error the write is retried next loop
    }
}
