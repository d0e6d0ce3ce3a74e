// Polled I2C (TWI) master for the ATmega328P: writes only, bounded waits, no interrupt, and bus
// recovery for a slave that holds SDA low.
//
// Why not Wire: for the few register writes the motor shield needs, Wire costs ~2 KB of flash
// and ~200 B of RAM (buffers, ISR state); this costs a few hundred bytes of flash and two bytes
// of RAM, and every call returns within a bounded time even with a dead or stuck bus.
#ifndef MAMR_TWI_H
#define MAMR_TWI_H

#include <stdint.h>

// Enable the TWI at bus_hz (internal pull-ups on, in addition to the shield's).
void mamr_twi_begin(uint32_t bus_hz);

// One write transaction: START, address+W, reg, n data bytes, STOP. False on NACK or timeout.
// After a timeout or a bus error the bus is recovered (mamr_twi_recover) before returning.
bool mamr_twi_write(uint8_t addr, uint8_t reg, const uint8_t *data, uint8_t n);

// Free a stuck bus: with the TWI off, clock SCL (up to 9 pulses) until the slave that holds
// SDA low lets go, then send a STOP and re-enable the TWI. Returns true if SDA is high after.
bool mamr_twi_recover(void);

// Recoveries that found SDA held low (wraps).
uint16_t mamr_twi_recoveries(void);

#endif
