// Polled I2C (TWI) master for the ATmega328P: writes only, bounded waits, no interrupt.
//
// Why not Wire: for the few register writes the motor shield needs, Wire costs ~2 KB of flash
// and ~200 B of RAM (buffers, ISR state) on a 16 KB / 1 KB budget; this costs ~200 B of flash
// and no RAM, and every call returns within a bounded time even with a dead bus.
#ifndef MAMR_TWI_H
#define MAMR_TWI_H

#include <stdint.h>

// Enable the TWI at bus_hz (internal pull-ups on, in addition to the shield's).
void mamr_twi_begin(uint32_t bus_hz);

// One write transaction: START, address+W, reg, n data bytes, STOP. False on NACK or timeout
// (then the peripheral is reset so the next call starts clean).
bool mamr_twi_write(uint8_t addr, uint8_t reg, const uint8_t *data, uint8_t n);

#endif
