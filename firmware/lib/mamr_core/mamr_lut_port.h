/* mamr_lut_port.h - the port seam of the lookup: byte multiplies and paired flash reads.
 *
 * The ATmega328P multiplies two bytes in 2 cycles (MUL, MULSU), but avr-gcc widens operands it
 * cannot prove to be bytes and then spends three multiplies and a register pair on a product;
 * and it re-addresses flash for every byte it reads. On the AVR these helpers are the
 * instructions themselves (inline assembly: MUL, MULSU, LPM Z+ over consecutive bytes); on
 * every other target (host SIL, fuzzers, tests) they are plain portable C (flash read through
 * mamr_pgm.h, so the C also runs on the AVR). Both give the same
 * results for every operand (tests/pil/test_pil_cycle_budget.py runs all byte pairs through
 * both on the simulated AVR), and MAMR_LUT_PORTABLE forces the C on the AVR too.
 */
#ifndef MAMR_LUT_PORT_H
#define MAMR_LUT_PORT_H

#include <stdint.h>

#include "mamr_pgm.h"

#if defined(__AVR__) && defined(__AVR_HAVE_MUL__) && !defined(MAMR_LUT_PORTABLE)
#define MAMR_LUT_PORT_AVR 1
#else
#define MAMR_LUT_PORT_AVR 0
#endif

/* a * b, both unsigned bytes. */
static inline uint16_t mamr_mul_u8u8(uint8_t a, uint8_t b)
{
#if MAMR_LUT_PORT_AVR
    uint16_t p;
    /* r0:r1 hold the product; r1 is avr-gcc's zero register and must be cleared again. */
    __asm__("mul %1, %2\n\tmovw %0, r0\n\tclr __zero_reg__" : "=r"(p) : "r"(a), "r"(b));
    return p;
#else
    return (uint16_t)((uint16_t)a * b);
#endif
}

/* a * b, a signed and b unsigned byte. */
static inline int16_t mamr_mul_s8u8(int8_t a, uint8_t b)
{
#if MAMR_LUT_PORT_AVR
    int16_t p;
    /* MULSU only takes r16..r23 ("a"). */
    __asm__("mulsu %1, %2\n\tmovw %0, r0\n\tclr __zero_reg__" : "=r"(p) : "a"(a), "a"(b));
    return p;
#else
    return (int16_t)((int16_t)a * b);
#endif
}

/* Two consecutive flash bytes: p[0] in the low byte, p[1] in the high byte. */
static inline uint16_t mamr_pgm_read_pair(const int8_t *p)
{
#if MAMR_LUT_PORT_AVR
    return (uint16_t)pgm_read_word(p);
#else
    return (uint16_t)((uint8_t)mamr_pgm_read_i8(p) | (uint16_t)((uint16_t)(uint8_t)mamr_pgm_read_i8(p + 1) << 8));
#endif
}

/* A warp's knot p[0] and the low byte of p[1] (all the step needs): p[0] in bits 0..15,
 * p[1] & 0xFF in bits 16..23. */
static inline uint32_t mamr_pgm_read_knot(const uint16_t *p)
{
#if MAMR_LUT_PORT_AVR
    uint32_t v;
    __asm__("lpm %A0, Z+\n\tlpm %B0, Z+\n\tlpm %C0, Z\n\tclr %D0" : "=r"(v), "+z"(p));
    return v;
#else
    return (uint32_t)(uint16_t)mamr_pgm_read_i16(p) |
           ((uint32_t)((uint16_t)mamr_pgm_read_i16(p + 1) & 0xFFu) << 16);
#endif
}

#endif /* MAMR_LUT_PORT_H */
