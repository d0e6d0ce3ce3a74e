/* bench_step.c - AVR benchmark of the whole control step: the firmware core on raw frames.
 *
 * Bare avr-libc program around firmware/lib/mamr_core: bytes arriving on UART0 (250 kbaud,
 * polled) are collected up to each frame's 0x00 delimiter and handed to mamr_core_rx() in one
 * call (for a POSE: COBS decode, CRC, validation, the control step with its LUT lookup), then
 * mamr_core_tx() is drained (it encodes the queued TELEMETRY or ACK: fields, CRC, COBS) and the
 * bytes go back out on UART0. Both calls go through volatile function pointers, so LTO keeps
 * them out of line and the PIL profiler times each one exactly. No interrupts are enabled: a
 * timed call contains nothing but the core's own work (on the UNO the UART and timer
 * interrupts come on top; benchmarks/firmware_pil.py measures that image).
 *
 * The core's clock: Timer1 at clk/64 (4 us per tick), extended to 32 bits by polling for
 * wraps, which the receive loop does far more often than every 262 ms.
 */
#include <avr/io.h>
#include <stdint.h>
#include <string.h>

#include "mamr_core.h"

#define BAUD_UBRR 7 /* 16 MHz / (8 * (7 + 1)) = 250000 baud with U2X0, the link's default */

typedef void (*rx_fn_t)(mamr_core_t *, const uint8_t *, uint16_t, uint32_t);
typedef uint16_t (*tx_fn_t)(mamr_core_t *, uint8_t *, uint16_t);

static rx_fn_t volatile g_rx = mamr_core_rx;
static tx_fn_t volatile g_tx = mamr_core_tx;
static mamr_core_t g_core;
static uint32_t g_ticks_high;
static uint16_t g_ticks_last;

static uint32_t now_us(void)
{
    uint16_t t = TCNT1;
    if (t < g_ticks_last) {
        g_ticks_high += 65536ul;
    }
    g_ticks_last = t;
    return (g_ticks_high + t) * 4ul;
}

static void uart_put(const uint8_t *p, uint16_t n)
{
    while (n--) {
        while (!(UCSR0A & _BV(UDRE0))) {
        }
        UDR0 = *p++;
    }
}

int main(void)
{
    static uint8_t frame[MAMR_FRAME_MAX_ENCODED + 1u];
    uint8_t image[MAMR_EEPROM_IMAGE_LEN];
    uint8_t out[64];
    uint16_t n = 0;

    TCCR1A = 0;
    TCCR1B = _BV(CS11) | _BV(CS10); /* clk/64 */
    UBRR0H = 0;
    UBRR0L = BAUD_UBRR;
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0);
    memset(image, 0xFF, sizeof image); /* a blank EEPROM: the core starts from its defaults */
    mamr_core_init(&g_core, image, sizeof image);
    for (;;) {
        while (!(UCSR0A & _BV(RXC0))) {
            (void)now_us();
        }
        uint8_t b = UDR0;
        if (n < sizeof frame) {
            frame[n++] = b;
        }
        if (b != 0) {
            continue;
        }
        g_rx(&g_core, frame, n, now_us());
        n = 0;
        uint16_t k;
        while ((k = g_tx(&g_core, out, sizeof out)) > 0) {
            uart_put(out, k);
        }
    }
}
