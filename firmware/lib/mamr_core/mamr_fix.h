/* Integer helpers of the control path: saturation, binary-angle sine, Q14 products.
 *
 * Everything here is integer-only and bit-identical on the AVR and on the host (both are gcc:
 * arithmetic right shift of negative values, two's-complement narrowing). */
#ifndef MAMR_FIX_H
#define MAMR_FIX_H

#include <stdint.h>

#define MAMR_Q14_ONE 16384 /* 1.0 in Q14 */

/* Clamp a 32-bit value into int16_t. */
static inline int16_t mamr_sat16(int32_t v)
{
    return (int16_t)(v > 32767 ? 32767 : (v < -32768 ? -32768 : v));
}

/* Clamp v into [lo, hi]. */
static inline int32_t mamr_clamp32(int32_t v, int32_t lo, int32_t hi)
{
    return v > hi ? hi : (v < lo ? lo : v);
}

/* |v| for v > INT32_MIN (callers keep their values inside the pose limit). */
static inline int32_t mamr_abs32(int32_t v)
{
    return v < 0 ? -v : v;
}

/* Wrapped difference of two binary angles, in [-32768, 32767] (a - b). */
static inline int16_t mamr_bam_diff(uint16_t a, uint16_t b)
{
    return (int16_t)(uint16_t)(a - b);
}

/* a * c / 2^14 for |a| < 2^30 and |c| <= 2^14, without a 64-bit product: split a into a high
 * part (a >> 14, exact multiple) and a low remainder (a & 0x3FFF, always >= 0). */
static inline int32_t mamr_mul_q14(int32_t a, int16_t c)
{
    return (a >> 14) * (int32_t)c + (((a & 0x3FFF) * (int32_t)c) >> 14);
}

/* sin of a binary angle (65536 per turn) in Q14, |error| < 2.5e-4. */
int16_t mamr_sin_q14(uint16_t bam);

/* cos of a binary angle in Q14 (sine shifted by a quarter turn). */
static inline int16_t mamr_cos_q14(uint16_t bam)
{
    return mamr_sin_q14((uint16_t)(bam + 16384u));
}

#endif /* MAMR_FIX_H */
