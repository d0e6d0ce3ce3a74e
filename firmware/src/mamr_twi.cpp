// Polled TWI master (ATmega328P datasheet, "2-wire Serial Interface", master transmitter).
#include "mamr_twi.h"

#include <Arduino.h>

static const uint8_t TW_START_SENT = 0x08;
static const uint8_t TW_REP_START_SENT = 0x10;
static const uint8_t TW_SLA_W_ACK = 0x18;
static const uint8_t TW_DATA_ACK = 0x28;
// ~3 ms at 16 MHz (a few cycles per poll): far longer than a byte at 400 kHz (22.5 us), short
// enough that a dead bus costs one missed control period, not a hung robot.
static const uint16_t TWI_POLLS = 8000;

void mamr_twi_begin(uint32_t bus_hz)
{
    PORTC |= (uint8_t)(_BV(PC4) | _BV(PC5)); // SDA, SCL pull-ups
    TWSR = 0;                                // prescaler 1
    TWBR = (uint8_t)((F_CPU / bus_hz - 16) / 2);
    TWCR = _BV(TWEN);
}

// Wait for the current bus action (TWINT) and check it ended with status `want` or `alt`.
static bool twi_wait(uint8_t want, uint8_t alt)
{
    for (uint16_t i = 0; i < TWI_POLLS; i++) {
        if (TWCR & _BV(TWINT)) {
            uint8_t status = TWSR & 0xF8;
            return status == want || status == alt;
        }
    }
    return false;
}

// Clock one byte out and check it was acknowledged.
static bool twi_send(uint8_t byte, uint8_t ack_status)
{
    TWDR = byte;
    TWCR = _BV(TWINT) | _BV(TWEN); // writing TWINT = 1 clears it and starts the transfer
    return twi_wait(ack_status, ack_status);
}

// Release the bus; after an error also reset the peripheral.
static void twi_stop(bool ok)
{
    TWCR = _BV(TWINT) | _BV(TWSTO) | _BV(TWEN);
    for (uint16_t i = 0; i < TWI_POLLS && (TWCR & _BV(TWSTO)); i++) {
    }
    if (!ok) {
        TWCR = 0;
        TWCR = _BV(TWEN);
    }
}

bool mamr_twi_write(uint8_t addr, uint8_t reg, const uint8_t *data, uint8_t n)
{
    TWCR = _BV(TWINT) | _BV(TWSTA) | _BV(TWEN);
    bool ok = twi_wait(TW_START_SENT, TW_REP_START_SENT);
    ok = ok && twi_send((uint8_t)(addr << 1), TW_SLA_W_ACK);
    ok = ok && twi_send(reg, TW_DATA_ACK);
    for (uint8_t i = 0; ok && i < n; i++) {
        ok = twi_send(data[i], TW_DATA_ACK);
    }
    twi_stop(ok);
    return ok;
}
