// PCA9685 16-channel PWM driver (datasheet register map), written here so the firmware needs
// no library download, over the small polled TWI master of mamr_twi.cpp.
#include "mamr_pca9685.h"

#include <Arduino.h>

#include "mamr_twi.h"

static const uint8_t REG_MODE1 = 0x00;
static const uint8_t REG_LED0_ON_L = 0x06;
static const uint8_t REG_PRESCALE = 0xFE;
static const uint8_t MODE1_SLEEP = 0x10;
static const uint8_t MODE1_AI = 0x20;      // register auto-increment
static const uint8_t MODE1_RESTART = 0x80;
static const uint32_t OSC_HZ = 25000000UL; // internal oscillator
static const uint16_t FULL = 4096;         // bit 12 of ON/OFF = full on / full off

// Write n bytes starting at register reg.
static bool write_regs(uint8_t addr, uint8_t reg, const uint8_t *data, uint8_t n)
{
    return mamr_twi_write(addr, reg, data, n);
}

static bool write_reg(uint8_t addr, uint8_t reg, uint8_t value)
{
    return write_regs(addr, reg, &value, 1);
}

bool mamr_pca9685_begin(uint8_t addr, uint16_t freq_hz)
{
    // prescale = round(osc / (4096 * f)) - 1, integer-only; the chip clamps it to >= 3.
    uint32_t div = 4096UL * freq_hz;
    uint8_t prescale = (uint8_t)((OSC_HZ + div / 2) / div - 1);
    // Asleep first: the outputs stop at once, whatever duty the chip kept through an MCU reset
    // (it is powered from the UNO's 5 V), and PRE_SCALE is writable only asleep.
    bool ok = write_reg(addr, REG_MODE1, MODE1_SLEEP | MODE1_AI);
    ok = ok && write_reg(addr, REG_PRESCALE, prescale);
    for (uint8_t ch = 0; ok && ch < 16; ch++) {
        ok = mamr_pca9685_duty(addr, ch, 0); // every channel off before the chip wakes
    }
    ok = ok && write_reg(addr, REG_MODE1, MODE1_AI);    // wake
    delay(1);                                           // oscillator needs 500 us
    ok = ok && write_reg(addr, REG_MODE1, MODE1_RESTART | MODE1_AI);
    return ok;
}

bool mamr_pca9685_duty(uint8_t addr, uint8_t ch, uint16_t duty)
{
    uint16_t on = 0, off = 0;
    if (duty >= FULL) {
        on = FULL;             // full on
    } else if (duty == 0) {
        off = FULL;            // full off
    } else {
        off = duty;            // on at count 0, off at count duty
    }
    uint8_t regs[4] = {(uint8_t)on, (uint8_t)(on >> 8), (uint8_t)off, (uint8_t)(off >> 8)};
    return write_regs(addr, (uint8_t)(REG_LED0_ON_L + 4 * ch), regs, 4);
}

bool mamr_pca9685_check(uint8_t addr)
{
    return write_reg(addr, REG_MODE1, MODE1_AI); // the value it holds since begin: awake, AI
}
