// Polled TWI master (ATmega328P datasheet, "2-wire Serial Interface", master transmitter), with
// the I2C specification's bus clear (UM10204, 3.1.16: nine SCL pulses, then STOP).
#include "mamr_twi.h"

#include <Arduino.h>

static const uint8_t TW_START_SENT = 0x08;
static const uint8_t TW_REP_START_SENT = 0x10;
static const uint8_t TW_SLA_W_ACK = 0x18;
static const uint8_t TW_SLA_W_NACK = 0x20;
static const uint8_t TW_DATA_ACK = 0x28;
static const uint8_t TW_DATA_NACK = 0x30;
// ~3 ms at 16 MHz (a few cycles per poll): far longer than a byte at 400 kHz (22.5 us), short
// enough that a dead bus costs one missed control period, not a hung robot.
static const uint16_t TWI_POLLS = 8000;

static uint8_t g_twbr;          // bit-rate register, restored after a recovery
static uint16_t g_recoveries;

void mamr_twi_begin(uint32_t bus_hz)
{
    PORTC |= (uint8_t)(_BV(PC4) | _BV(PC5)); // SDA, SCL pull-ups
    TWSR = 0;                                // prescaler 1
    g_twbr = (uint8_t)((F_CPU / bus_hz - 16) / 2);
    TWBR = g_twbr;
    TWCR = _BV(TWEN);
}

// Open-drain by hand: a line is pulled low as an output at 0, released as an input with the
// pull-up (never driven high, so a slave holding it low is never shorted).
static void line_low(uint8_t bit)
{
    PORTC &= (uint8_t)~bit;
    DDRC |= bit;
}

static void line_release(uint8_t bit)
{
    DDRC &= (uint8_t)~bit;
    PORTC |= bit;
}

bool mamr_twi_recover(void)
{
    TWCR = 0; // the pins go back to the port
    line_release(_BV(PC4));
    line_release(_BV(PC5));
    delayMicroseconds(5);
    if (!(PINC & _BV(PC4))) {
        g_recoveries++;
        // a slave is mid-byte: clock it out, at most 9 pulses (8 bits and the ACK)
        for (uint8_t i = 0; i < 9 && !(PINC & _BV(PC4)); i++) {
            line_low(_BV(PC5));
            delayMicroseconds(5);
            line_release(_BV(PC5));
            delayMicroseconds(5);
        }
    }
    // STOP: SDA rises while SCL is high, so every slave resets its bus state
    line_low(_BV(PC4));
    delayMicroseconds(5);
    line_release(_BV(PC5));
    delayMicroseconds(5);
    line_release(_BV(PC4));
    delayMicroseconds(5);
    bool free = (PINC & _BV(PC4)) != 0;
    TWSR = 0;
    TWBR = g_twbr;
    TWCR = _BV(TWEN);
    return free;
}

uint16_t mamr_twi_recoveries(void)
{
    return g_recoveries;
}

// Result of one bus action: done with an expected status, refused (NACK), or stuck.
enum { TWI_OK, TWI_NACK, TWI_STUCK };

// Wait for the current bus action (TWINT) and classify its status.
static uint8_t twi_wait(uint8_t want, uint8_t alt, uint8_t nack)
{
    for (uint16_t i = 0; i < TWI_POLLS; i++) {
        if (TWCR & _BV(TWINT)) {
            uint8_t status = TWSR & 0xF8;
            if (status == want || status == alt) {
                return TWI_OK;
            }
            return status == nack ? TWI_NACK : TWI_STUCK; // 0x00 bus error, 0x38 arbitration
        }
    }
    return TWI_STUCK;
}

// Clock one byte out and check it was acknowledged.
static uint8_t twi_send(uint8_t byte, uint8_t ack_status, uint8_t nack_status)
{
    TWDR = byte;
    TWCR = _BV(TWINT) | _BV(TWEN); // writing TWINT = 1 clears it and starts the transfer
    return twi_wait(ack_status, ack_status, nack_status);
}

// Release the bus; after an error reset the peripheral, after a stuck bus also clear it.
static void twi_stop(uint8_t result)
{
    TWCR = _BV(TWINT) | _BV(TWSTO) | _BV(TWEN);
    for (uint16_t i = 0; i < TWI_POLLS && (TWCR & _BV(TWSTO)); i++) {
    }
    if (result == TWI_STUCK) {
        mamr_twi_recover();
    } else if (result != TWI_OK) {
        TWCR = 0;
        TWCR = _BV(TWEN);
    }
}

bool mamr_twi_write(uint8_t addr, uint8_t reg, const uint8_t *data, uint8_t n)
{
    TWCR = _BV(TWINT) | _BV(TWSTA) | _BV(TWEN);
    uint8_t r = twi_wait(TW_START_SENT, TW_REP_START_SENT, 0xFF);
    if (r == TWI_OK) {
        r = twi_send((uint8_t)(addr << 1), TW_SLA_W_ACK, TW_SLA_W_NACK);
    }
    if (r == TWI_OK) {
        r = twi_send(reg, TW_DATA_ACK, TW_DATA_NACK);
    }
    for (uint8_t i = 0; r == TWI_OK && i < n; i++) {
        r = twi_send(data[i], TW_DATA_ACK, TW_DATA_NACK);
    }
    twi_stop(r);
    return r == TWI_OK;
}
