/* mamr_pgm.h - the one read seam for constant tables in flash.
 *
 * On the AVR the tables live in program memory (PROGMEM) and must be read with pgm_read_*:
 * a plain dereference would read RAM at the same address. Everywhere else (host SIL, fuzzers,
 * tests) they are ordinary const arrays. The portable core reads flash tables only through
 * these macros, so the same sources compile for both.
 */
#ifndef MAMR_PGM_H
#define MAMR_PGM_H

#include <stdint.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define MAMR_PGM PROGMEM
#define mamr_pgm_read_i8(p) ((int8_t)pgm_read_byte(p))
#define mamr_pgm_read_i16(p) ((int16_t)pgm_read_word(p))
#define mamr_pgm_read_u32(p) ((uint32_t)pgm_read_dword(p))
#else
#define MAMR_PGM
#define mamr_pgm_read_i8(p) (*(const int8_t *)(p))
#define mamr_pgm_read_i16(p) (*(const int16_t *)(p))
#define mamr_pgm_read_u32(p) (*(const uint32_t *)(p))
#endif

#endif /* MAMR_PGM_H */
