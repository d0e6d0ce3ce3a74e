/* mamr_crc_port.h - the port seam of the frame CRC (CRC-16/CCITT-FALSE, poly 0x1021).
 *
 * On the AVR: a split 256-entry table in flash (the register's new high and low byte for each
 * value of "old high byte XOR data byte", 512 B, aligned to 256 so one register indexes it) and
 * a short assembly loop over a buffer, about 17 cycles a byte (the portable fold below costs
 * about 30 there). Everywhere else, and on the AVR with MAMR_CRC_PORTABLE: the portable C
 * fold, which needs no table. The frame encoder's CRC pass also finds the zeros COBS replaces
 * (mamr_crc16_table_cobs): one loop over the payload instead of two. The table is computed by the compiler from the same fold (the
 * macros below), so there are no hand-written numbers to drift; tests/pil/test_pil_cycle_budget.py
 * runs both on the simulated AVR against each other (every register value, many buffers) and
 * the host's against the bitwise definition for every register and byte.
 */
#ifndef MAMR_CRC_PORT_H
#define MAMR_CRC_PORT_H

#include <stdint.h>

/* One byte of the CRC, all eight shifts folded into one step: with x the byte XOR the
 * register's high byte, and x ^= x >> 4, the eight bitwise steps reduce to
 * crc' = (crc << 8) ^ (x << 12) ^ (x << 5) ^ x, computed a byte at a time (8-bit shifts are
 * single AVR instructions, 16-bit ones by 5 a loop). */
#define MAMR_CRC_FOLD(x0) ((uint8_t)((x0) ^ ((x0) >> 4)))
#define MAMR_CRC_NEW_HI(x0) ((uint8_t)((uint8_t)(MAMR_CRC_FOLD(x0) << 4) ^ (uint8_t)(MAMR_CRC_FOLD(x0) >> 3)))
#define MAMR_CRC_NEW_LO(x0) ((uint8_t)((uint8_t)(MAMR_CRC_FOLD(x0) << 5) ^ MAMR_CRC_FOLD(x0)))

static inline uint16_t mamr_crc16_fold(uint16_t crc, uint8_t byte)
{
    uint8_t x0 = (uint8_t)((uint8_t)(crc >> 8) ^ byte);
    uint8_t hi = (uint8_t)((uint8_t)crc ^ MAMR_CRC_NEW_HI(x0));
    return (uint16_t)(((uint16_t)hi << 8) | MAMR_CRC_NEW_LO(x0));
}

#if defined(__AVR__) && !defined(MAMR_CRC_PORTABLE)
#define MAMR_CRC_TABLE 1
#include <avr/pgmspace.h>

#define MAMR_CRC_R4(F, x) F(x), F((x) + 1), F((x) + 2), F((x) + 3)
#define MAMR_CRC_R16(F, x) MAMR_CRC_R4(F, x), MAMR_CRC_R4(F, (x) + 4), MAMR_CRC_R4(F, (x) + 8), MAMR_CRC_R4(F, (x) + 12)
#define MAMR_CRC_R64(F, x) MAMR_CRC_R16(F, x), MAMR_CRC_R16(F, (x) + 16), MAMR_CRC_R16(F, (x) + 32), MAMR_CRC_R16(F, (x) + 48)
#define MAMR_CRC_R256(F) MAMR_CRC_R64(F, 0), MAMR_CRC_R64(F, 64), MAMR_CRC_R64(F, 128), MAMR_CRC_R64(F, 192)

/* [0..255] the new high byte's table part, [256..511] the new low byte, for x0 = 0..255. */
static const uint8_t mamr_crc16_table[512] __attribute__((aligned(256))) PROGMEM = {
    MAMR_CRC_R256(MAMR_CRC_NEW_HI), MAMR_CRC_R256(MAMR_CRC_NEW_LO)};

/* The table step of the assembly loops below, once ZL holds x0 (the register's high byte XOR
 * the data byte) and ZH the table's page: crc = (lo ^ hi_table[x0]) << 8 | lo_table[x0]. */
#define MAMR_CRC_ASM_LOOKUP \
    "lpm %[t], Z\n\t"       \
    "eor %[t], %A[crc]\n\t" \
    "inc %B[z]\n\t"         \
    "lpm %A[crc], Z\n\t"    \
    "dec %B[z]\n\t"         \
    "mov %B[crc], %[t]\n\t"

/* One byte by the table (for callers that feed bytes one at a time). */
static inline uint16_t mamr_crc16_table_update(uint16_t crc, uint8_t byte)
{
    uint8_t x0 = (uint8_t)((uint8_t)(crc >> 8) ^ byte);
    uint8_t hi = (uint8_t)((uint8_t)crc ^ pgm_read_byte(&mamr_crc16_table[x0]));
    return (uint16_t)(((uint16_t)hi << 8) | pgm_read_byte(&mamr_crc16_table[256u + x0]));
}

/* n >= 1 bytes by the table: ZH stays on the table's page, ZL is the index, ZH + 1 the low
 * byte's half. */
static inline uint16_t mamr_crc16_table_run(uint16_t crc, const uint8_t *data, uint8_t n)
{
    uint16_t z = (uint16_t)mamr_crc16_table;
    uint8_t t;
    __asm__ volatile("1:\n\t"
                     "ld %[t], %a[p]+\n\t"
                     "eor %[t], %B[crc]\n\t"
                     "mov %A[z], %[t]\n\t"
                     MAMR_CRC_ASM_LOOKUP
                     "dec %[n]\n\t"
                     "brne 1b\n\t"
                     : [crc] "+r"(crc), [p] "+e"(data), [n] "+r"(n), [t] "=&r"(t), [z] "+z"(z)
                     :
                     : "memory");
    return crc;
}

/* The frame encoder's one pass over n >= 1 payload bytes at p (mamr_frame.c): their CRC
 * (*crc updated), and COBS in place: at each zero byte, the previous code byte at *code gets
 * the distance to it and the zero becomes the next code byte (*code updated; blocks stay below
 * 256 bytes). ~19 cycles a byte, 9 more a zero, against 17 + ~12 for two loops. Z indexes the
 * table as in the run above and, for one store at each zero, the code byte. */
static inline void mamr_crc16_table_cobs(uint16_t *crc, uint8_t *p, uint8_t n, uint8_t **code)
{
    uint16_t z = (uint16_t)mamr_crc16_table;
    uint8_t page = (uint8_t)(z >> 8);
    uint16_t c = *crc;
    uint8_t *at = *code;
    uint8_t b, t;
    __asm__ volatile("1:\n\t"
                     "ld %[b], %a[p]+\n\t"
                     "mov %A[z], %[b]\n\t"
                     "eor %A[z], %B[crc]\n\t"
                     MAMR_CRC_ASM_LOOKUP
                     "tst %[b]\n\t"
                     "breq 2f\n\t"
                     "dec %[n]\n\t"
                     "brne 1b\n\t"
                     "rjmp 3f\n\t"
                     /* a zero at p - 1: *code = p - 1 - code, code = p - 1 */
                     "2:\n\t"
                     "movw %A[z], %A[at]\n\t"
                     "movw %A[at], %A[p]\n\t"
                     "subi %A[at], 1\n\t"
                     "sbci %B[at], 0\n\t"
                     "mov %[t], %A[at]\n\t"
                     "sub %[t], %A[z]\n\t"
                     "st Z, %[t]\n\t"
                     "mov %B[z], %[page]\n\t"
                     "dec %[n]\n\t"
                     "brne 1b\n\t"
                     "3:\n\t"
                     : [crc] "+r"(c), [p] "+x"(p), [n] "+r"(n), [b] "=&r"(b), [t] "=&r"(t),
                       [z] "+z"(z), [at] "+d"(at), [page] "+r"(page) /* an output: not ZH */
                     :
                     : "memory");
    *crc = c;
    *code = at;
}
#else
#define MAMR_CRC_TABLE 0
#endif

#endif /* MAMR_CRC_PORT_H */
