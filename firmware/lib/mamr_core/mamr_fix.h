/* Integer helpers of the control path: saturation, binary-angle sine, Q14 products.
 *
 * Everything here is integer-only and bit-identical on the AVR and on the host (both are gcc:
 * arithmetic right shift of negative values, two's-complement narrowing). */
#ifndef MAMR_FIX_H
#define MAMR_FIX_H

#include <stdint.h>

#define MAMR_Q14_ONE 16384 /* 1.0 in Q14 */

/* A layout fact the code relies on, checked by the compiler: C11's _Static_assert where the
 * compiler speaks C11 (the AVR build), a negative array size otherwise (the C99 host builds).
 * ``name`` is a C identifier that says what must hold. File scope only. */
#if defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L
#define MAMR_STATIC_ASSERT(cond, name) _Static_assert(cond, #name)
#else
#define MAMR_STATIC_ASSERT(cond, name) typedef char mamr_static_assert_##name[(cond) ? 1 : -1]
#endif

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

/* Make gcc forget what it knows about a 16-bit value (an empty asm that "changes" it; no code).
 * avr-gcc otherwise folds (int16_t)(a >> 16) or (uint16_t)a back into 32-bit arithmetic and
 * multiplies with the 32x32 routine (~70 cycles) instead of 16x16 (~35). */
#if defined(__GNUC__)
#define MAMR_OPAQUE16(x) __asm__("" : "+r"(x))
#else
#define MAMR_OPAQUE16(x) ((void)0)
#endif
/* The same for a pointer: where it points is no longer known (two pointers into one struct are
 * then kept in two register pairs, not indexed from one). */
#define MAMR_OPAQUE_PTR(p) MAMR_OPAQUE16(p)

/* Keep a function out of line (flash is the UNO's scarcest resource; or a PIL timing point). */
#if defined(__GNUC__)
#define MAMR_NOINLINE __attribute__((noinline))
#else
#define MAMR_NOINLINE
#endif

/* floor(v / 2^14) for any v, from whole bytes: (v >> 16) * 4 plus bits 14-15. avr-gcc loops
 * fourteen times over four bytes for v >> 14 (~85 cycles); this takes ~10. */
static inline int32_t mamr_asr14(int32_t v)
{
    return (v >> 16) * 4 + (uint8_t)((uint8_t)((uint32_t)v >> 8) >> 6);
}

/* a * c / 2^14 rounded down, for |a| < 2^30 and |c| <= 2^14, without a 64-bit product: with
 * a = ah * 2^16 + al (ah = a >> 16 signed, al the unsigned low half), a * c / 2^14 is exactly
 * 4 * ah * c + (al * c) / 2^14. Both products are 16x16 (the AVR's hardware multiply, not the
 * 32x32 routine) and no sum overflows: |4 ah c| <= 2^30, |al c| < 2^30. */
static inline int32_t mamr_mul_q14(int32_t a, int16_t c)
{
    int16_t ah = (int16_t)(a >> 16);
    uint16_t al = (uint16_t)a;
    MAMR_OPAQUE16(ah);
    MAMR_OPAQUE16(al);
    return (int32_t)ah * c * 4 + mamr_asr14((int32_t)al * c);
}

/* mamr_mul_q14 for values that are mostly small (the speed loop's path over one pose
 * interval): one 16x16 product when |a| < 2^15, the same value (ah is 0 or -1 there, and
 * 4 ah c + (al c) / 2^14 = a c / 2^14 floored either way). The goal rotation's metres keep
 * the plain form: the test would cost them. */
static inline int32_t mamr_mul_q14_small(int32_t a, int16_t c)
{
    int16_t a16 = (int16_t)a;
    if ((int32_t)a16 == a) {
        MAMR_OPAQUE16(a16);
        return mamr_asr14((int32_t)a16 * c);
    }
    return mamr_mul_q14(a, c);
}

/* v / 1000 as C truncates it, for any v > INT32_MIN. Magnitudes below 2^24 (16 m in um) skip
 * the AVR's ~600-cycle software division: one 16x16 multiply estimates the quotient from
 * below by less than 2 (2^16 * 256 / 1000 = 16777.216), and the remainder, exact in 16 bits
 * because it is below 2000, corrects it (tests/pil/test_pil_cycle_budget.py checks every
 * magnitude); larger ones divide. */
static inline int32_t mamr_div1000(int32_t v)
{
    uint32_t a = (uint32_t)mamr_abs32(v);
    if (a >= ((uint32_t)1 << 24)) {
        return v / 1000;
    }
    uint16_t a8 = (uint16_t)(a >> 8);
    MAMR_OPAQUE16(a8);
    uint16_t q = (uint16_t)(((uint32_t)a8 * 16777u) >> 16);
    uint16_t r = (uint16_t)((uint16_t)a - (uint16_t)(q * 1000u));
    while (r >= 1000u) {
        q++;
        r = (uint16_t)(r - 1000u);
    }
    return v < 0 ? -(int32_t)q : (int32_t)q;
}

/* floor(x / d) for (x >> 16) < d (the quotient fits 16 bits): a 16-step long division in 16-bit
 * registers instead of the AVR's 32-step, 32-bit routine (~600 cycles). Classic shift-subtract
 * with remainder and dividend in one register: the high half is the remainder, the dividend's
 * bits leave the low half as the quotient's bits enter. */
#if defined(__AVR__) && !defined(MAMR_FIX_PORTABLE)
#define MAMR_FIX_PORT_AVR 1 /* the port seam: assembly on the AVR, the C below elsewhere */
#else
#define MAMR_FIX_PORT_AVR 0
#endif
static inline uint16_t mamr_udiv16_step(uint32_t x, uint16_t d)
{
#if MAMR_FIX_PORT_AVR
    /* The same 16 steps, ~14 cycles each (avr-gcc's C takes ~27): shift the pair left, and
     * where the remainder reaches d (or a bit left it), subtract d and set the quotient bit.
     * tests/pil/test_pil_cycle_budget.py runs both forms against each other on the AVR. */
    uint8_t n = 16;
    __asm__("1:\n\t"
            "lsl %A[x]\n\t"
            "rol %B[x]\n\t"
            "rol %C[x]\n\t"
            "rol %D[x]\n\t"
            "brcs 2f\n\t"
            "cp %C[x], %A[d]\n\t"
            "cpc %D[x], %B[d]\n\t"
            "brcs 3f\n\t"
            "2:\n\t"
            "sub %C[x], %A[d]\n\t"
            "sbc %D[x], %B[d]\n\t"
            "inc %A[x]\n\t"
            "3:\n\t"
            "dec %[n]\n\t"
            "brne 1b"
            : [x] "+r"(x), [n] "+d"(n)
            : [d] "r"(d));
    return (uint16_t)x;
#else
    for (uint8_t i = 0; i < 16; i++) {
        uint8_t carry = (uint8_t)(x >> 31); /* remainder * 2 < 2 d < 2^17 */
        x <<= 1;
        if (carry || (uint16_t)(x >> 16) >= d) {
            x -= (uint32_t)d << 16;
            x |= 1u;
        }
    }
    return (uint16_t)x;
#endif
}

/* n / d truncated toward zero, saturated to int16_t, for n > INT32_MIN and 0 < d < 2^31. For
 * d < 2^16 (the heading rate's pose interval, ~10,000 us) a quotient that fits int16_t has at
 * most 16 bits, and the remainder stays below d: a 16-step long division in 16-bit registers
 * replaces the AVR's 32-step, 32-bit routine (~600 cycles). Other d divide plainly. */
static inline int16_t mamr_div_sat16(int32_t n, uint32_t d)
{
    if (d > 0xFFFFu) {
        return mamr_sat16(n / (int32_t)d);
    }
    uint32_t a = (uint32_t)mamr_abs32(n);
    uint16_t dd = (uint16_t)d;
    if ((uint16_t)(a >> 16) >= dd) {
        return n < 0 ? INT16_MIN : INT16_MAX; /* quotient >= 2^16 */
    }
    uint16_t q = mamr_udiv16_step(a, dd);
    if (n < 0) {
        return q >= 32768u ? INT16_MIN : (int16_t)-(int16_t)q;
    }
    return q > 32767u ? INT16_MAX : (int16_t)q;
}

/* The heading tracker's rate gain, b * r * 15625 / (d * 2^18) truncated toward zero, with its
 * magnitude capped at MAMR_GAIN_Q18_CAP (the caller clamps the rate far below it, so the cap
 * changes nothing there), in 32-bit arithmetic: for 0 <= b < 2^16, 1 <= d < 2^16 and
 * b * |r| < ~2^33 (the usual case: any residual up to ~45 deg at the default gain). Returns 0
 * (and leaves *q alone) outside that range: the caller then takes the 64-bit division (~800
 * cycles for __divdi3 alone, ~1,300 with its products). Exact: with A = b |r| = Ah 2^16 + Al,
 * floor(A 15625 / 2^18) = floor((Ah 15625 + floor(Al 15625 / 2^16)) / 4), and floor(floor(x /
 * 2^18) / d) = floor(x / (2^18 d)); tests/pil/test_pil_cycle_budget.py checks it against the
 * 64-bit form. */
#define MAMR_GAIN_Q18_CAP (INT32_C(1) << 25)
static inline uint8_t mamr_gain_q18(int32_t b, int32_t r, uint32_t d, int32_t *q)
{
    if (b < 0 || b > 0xFFFF || d == 0u || d > 0xFFFFu) {
        return 0;
    }
    uint32_t mag = r < 0 ? 0u - (uint32_t)r : (uint32_t)r;
    uint16_t b16 = (uint16_t)b, rh = (uint16_t)(mag >> 16), rl = (uint16_t)mag;
    MAMR_OPAQUE16(b16);
    MAMR_OPAQUE16(rh);
    MAMR_OPAQUE16(rl);
    uint32_t ph = (uint32_t)b16 * rh, pl = (uint32_t)b16 * rl; /* A = ph 2^16 + pl */
    if (ph >= (UINT32_C(1) << 17)) {
        return 0;
    }
    uint32_t ah = ph + (pl >> 16); /* < 2^17 + 2^16: ah * 15625 < 2^32 */
    uint16_t al = (uint16_t)pl;
    MAMR_OPAQUE16(al);
    uint32_t z = (ah * UINT32_C(15625) + (((uint32_t)al * (uint16_t)15625u) >> 16)) >> 2;
    uint16_t d16 = (uint16_t)d, zh = (uint16_t)(z >> 16);
    uint32_t quo;
    if (zh < d16) {
        quo = mamr_udiv16_step(z, d16);
    } else { /* a quotient of 17+ bits: its high half first (rare: tiny dt or a big jump) */
        uint16_t qh = (uint16_t)(zh / d16), rem = (uint16_t)(zh % d16);
        quo = ((uint32_t)qh << 16) | mamr_udiv16_step(((uint32_t)rem << 16) | (uint16_t)z, d16);
    }
    int32_t v = quo > (uint32_t)MAMR_GAIN_Q18_CAP ? MAMR_GAIN_Q18_CAP : (int32_t)quo;
    *q = r < 0 ? -v : v;
    return 1;
}

/* The same rate gain where mamr_gain_q18 declines, still without 64-bit arithmetic (libgcc's
 * 64-bit multiply and divide cost ~640 B of flash): its magnitude
 * min(floor(b |r| 15625 / (d 2^18)), MAMR_GAIN_Q18_CAP) for 0 <= b <= 0xFFFF, any r and
 * 1 <= d < 2^31, signed as r. N = (b 15625) |r| < 2^30 2^31 is formed exactly in two 32-bit
 * words from four 16x16 products; then a shift-subtract division of floor(N / 2^18) (bits 60..18
 * of N, 43 steps) by d, remainder < d < 2^31. The quotient only grows as bits are appended, so
 * it is capped the moment it reaches the cap. Rare (big residuals, gaps over 65 ms): ~1,200
 * cycles. tests/pil/test_pil_cycle_budget.py checks it against the 64-bit form. */
static inline int32_t mamr_gain_q18_wide(uint16_t b, int32_t r, uint32_t d)
{
    uint32_t m = r < 0 ? 0u - (uint32_t)r : (uint32_t)r;
    uint32_t bb = (uint32_t)b * (uint16_t)15625u; /* < 2^30 */
    uint16_t bh = (uint16_t)(bb >> 16), bl = (uint16_t)bb;
    uint16_t mh = (uint16_t)(m >> 16), ml = (uint16_t)m;
    uint32_t ll = (uint32_t)bl * ml;
    uint32_t mid = (uint32_t)bl * mh + (uint32_t)bh * ml; /* < 2^31 + 2^30 */
    uint32_t lo = ll + (mid << 16);
    uint32_t hi = (uint32_t)bh * mh + (mid >> 16) + (lo < ll ? 1u : 0u); /* N = hi 2^32 + lo */
    hi = (hi << 3) | (lo >> 29); /* N < 2^61: bit 60 to the top */
    lo <<= 3;
    uint32_t rem = 0, q = 0;
    for (uint8_t i = 0; i < 43; i++) {
        rem = (rem << 1) | (hi >> 31);
        hi = (hi << 1) | (lo >> 31);
        lo <<= 1;
        q <<= 1;
        if (rem >= d) {
            rem -= d;
            q |= 1u;
        }
        if (q >= (uint32_t)MAMR_GAIN_Q18_CAP) {
            q = (uint32_t)MAMR_GAIN_Q18_CAP;
            break;
        }
    }
    return r < 0 ? -(int32_t)q : (int32_t)q;
}

/* sin of a binary angle (65536 per turn) in Q14, |error| < 2.5e-4. */
int16_t mamr_sin_q14(uint16_t bam);

/* cos of a binary angle in Q14 (sine shifted by a quarter turn). */
static inline int16_t mamr_cos_q14(uint16_t bam)
{
    return mamr_sin_q14((uint16_t)(bam + 16384u));
}

#endif /* MAMR_FIX_H */
