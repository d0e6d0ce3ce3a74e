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

// Wait for the current bus action to end with status `want` (or `alt`). `prev` is the status
// before it: a TWINT still reading set with that old status means the action has not ended yet
// (real parts clear TWINT on the write; simavr 1.6's TWI model leaves it set, and is the
// processor-in-the-loop target). Any other status is a NACK or bus error: fail at once.
static bool twi_wait(uint8_t want, uint8_t alt, uint8_t prev)
{
    for (uint16_t i = 0; i < TWI_POLLS; i++) {
        if (TWCR & _BV(TWINT)) {
            uint8_t status = TWSR & 0xF8;
            if (status == want || status == alt) {
                return true;
            }
            if (status != prev) {
                return false;
            }
        }
    }
    return false;
}

// Clock one byte out after a `prev` status and check it was acknowledged.
static bool twi_send(uint8_t byte, uint8_t ack_status, uint8_t prev)
{
    TWDR = byte;
    TWCR = _BV(TWINT) | _BV(TWEN);
    return twi_wait(ack_status, ack_status, prev);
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
    uint8_t idle = TWSR & 0xF8;
    TWCR = _BV(TWINT) | _BV(TWSTA) | _BV(TWEN);
    bool ok = twi_wait(TW_START_SENT, TW_REP_START_SENT, idle);
    ok = ok && twi_send((uint8_t)(addr << 1), TW_SLA_W_ACK, TW_START_SENT);
    ok = ok && twi_send(reg, TW_DATA_ACK, TW_SLA_W_ACK);
    for (uint8_t i = 0; ok && i < n; i++) {
        ok = twi_send(data[i], TW_DATA_ACK, TW_DATA_ACK);
    }
    twi_stop(ok);
    return ok;
}
