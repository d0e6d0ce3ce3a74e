// Minimal PCA9685 driver over the polled TWI master: just what the Motor Shield V2 needs.
#ifndef MAMR_PCA9685_H
#define MAMR_PCA9685_H

#include <stdint.h>

// Put the chip at I2C address addr to sleep (outputs off), set PWM frequency freq_hz, turn
// every channel off, then wake it. Returns false if any write failed.
bool mamr_pca9685_begin(uint8_t addr, uint16_t freq_hz);

// Channel ch (0..15) duty in 1/4096: 0 = fully off, 4096 = fully on. False on an I2C error.
bool mamr_pca9685_duty(uint8_t addr, uint8_t ch, uint16_t duty);

// One short write of the value MODE1 already holds: false if the chip no longer answers.
bool mamr_pca9685_check(uint8_t addr);

#endif
