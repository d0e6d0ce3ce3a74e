// The UNO pins the robot uses, written through the ATmega328P's registers.
//
// Why not digitalWrite/analogWrite: they look the port up in flash tables on every call and
// cost ~600 B of a 24 KB flash budget; the pin map is fixed by the timers anyway (the brake hold
// PWM needs OC0A/OC0B, the H-bridge PWM OC2B). Timer0 (976 Hz fast PWM, also millis()) and
// Timer2 (490 Hz phase-correct PWM) are configured by the Arduino core's init().
#ifndef MAMR_PINS_H
#define MAMR_PINS_H

#include <Arduino.h>

#include "mamr_hal.h"

#if MAMR_PIN_BRAKE1 != 5 || MAMR_PIN_BRAKE2 != 6 || MAMR_PIN_LED != 13 || \
    MAMR_PIN_HB_PWM != 3 || MAMR_PIN_HB_DIR != 4 || MAMR_PIN_PCA_OE != 7
#error "mamr_pins.h implements the pin map of docs/hardware.md only (D5, D6, D13, D3, D4, D7)"
#endif

// PCA9685 OE on D7 (OE build): high = every PCA9685 output off. From reset until this runs the
// pin floats and the 10 kOhm pull-up holds it high, so the drive is off while the MCU is not in
// control; PORT is set before DDR, so making it an output never glitches it low.
static inline void mamr_pins_pca_oe(bool enable_outputs)
{
#if MAMR_PCA_OE
    if (enable_outputs) {
        PORTD &= (uint8_t)~_BV(PD7);
    } else {
        PORTD |= (uint8_t)_BV(PD7);
    }
    DDRD |= (uint8_t)_BV(PD7);
#else
    (void)enable_outputs;
#endif
}

// Make the robot's pins outputs, all low (OE: high, the shield's outputs disabled).
static inline void mamr_pins_init(void)
{
    mamr_pins_pca_oe(false);
    PORTD &= (uint8_t)~(_BV(PD3) | _BV(PD4) | _BV(PD5) | _BV(PD6));
    DDRD |= (uint8_t)(_BV(PD3) | _BV(PD4) | _BV(PD5) | _BV(PD6));
    PORTB &= (uint8_t)~_BV(PB5);
    DDRB |= (uint8_t)_BV(PB5);
}

// Brake i (0 = D5/OC0B, 1 = D6/OC0A): duty 0 = off, 255 = fully on, else Timer0 PWM.
static inline void mamr_pins_brake(uint8_t i, uint8_t duty)
{
    uint8_t bit = i ? _BV(PD6) : _BV(PD5);
    uint8_t com = i ? _BV(COM0A1) : _BV(COM0B1);
    if (duty == 0 || duty == 255) {
        TCCR0A &= (uint8_t)~com; // back to a plain port pin
        if (duty) {
            PORTD |= bit;
        } else {
            PORTD &= (uint8_t)~bit;
        }
        return;
    }
    if (i) {
        OCR0A = duty;
    } else {
        OCR0B = duty;
    }
    TCCR0A |= com;
}

// Both brakes at once, for those in `changed` (bit 0 = brake 1, bit 1 = brake 2): fully on where
// `on` has the bit, off where not; the others keep their pin and PWM. One write of each
// register, so a decision that swaps the brakes switches both in the same cycles.
static inline void mamr_pins_brakes_full(uint8_t changed, uint8_t on)
{
    static_assert(PD5 == 5 && PD6 == 6 && COM0B1 == 5 && COM0A1 == 7,
                  "brake i's port bit is 5 + i, its COM bit 5 (brake 1) or 7 (brake 2)");
    uint8_t com = (uint8_t)(((changed & 1u) << 5) | ((changed & 2u) << 6));
    uint8_t bits = (uint8_t)((changed & 3u) << 5);
    TCCR0A &= (uint8_t)~com; // back to plain port pins
    PORTD = (uint8_t)((PORTD & (uint8_t)~bits) | ((uint8_t)(on << 5) & bits));
}

// H-bridge: direction on D4 (HIGH = reverse), PWM duty 0..255 on D3 (OC2B).
static inline void mamr_pins_hbridge(bool reverse, uint8_t duty)
{
    if (reverse) {
        PORTD |= (uint8_t)_BV(PD4);
    } else {
        PORTD &= (uint8_t)~_BV(PD4);
    }
    if (duty == 0 || duty == 255) {
        TCCR2A &= (uint8_t)~_BV(COM2B1);
        if (duty) {
            PORTD |= (uint8_t)_BV(PD3);
        } else {
            PORTD &= (uint8_t)~_BV(PD3);
        }
        return;
    }
    OCR2B = duty;
    TCCR2A |= (uint8_t)_BV(COM2B1);
}

// Status LED on D13.
static inline void mamr_pins_led(bool on)
{
    if (on) {
        PORTB |= (uint8_t)_BV(PB5);
    } else {
        PORTB &= (uint8_t)~_BV(PB5);
    }
}

#endif
