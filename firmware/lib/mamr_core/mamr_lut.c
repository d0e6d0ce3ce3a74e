/* mamr_lut.c - warped-grid trilinear interpolation over the generated table.
 *
 * Bit-identical to mamr_codegen.lut.Lut.eval_raw (tests compare the two on random inputs).
 * Each input is mapped to a Q8 grid coordinate by its axis' piecewise-linear warp (uniform
 * bins, one 8x8 multiply: no search, no division), then seven interpolations with Q8
 * fractions, each a handful of 8x8 multiplies. Every right shift is applied to an unsigned
 * value, so nothing depends on how a compiler shifts negative numbers.
 */
#define MAMR_LUT_DEFINE_TABLE
#include "mamr_lut.h"

#include "mamr_fix.h" /* MAMR_NOINLINE */
#include "mamr_lut_table.h"
#include "mamr_lut_port.h"
#include "mamr_pgm.h"

#if !defined(MAMR_LUT_ABI_VERSION) || MAMR_LUT_ABI_VERSION != 3
#error "mamr_lut_table.h does not match mamr_lut.c (ABI 3): regenerate it with mamr-codegen build"
#endif

/* The entries are the grid (only its e_y >= 0 planes when MAMR_LUT_HALF), one entry of
 * MAMR_LUT_ENTRY_BITS per node. */
MAMR_STATIC_ASSERT(sizeof mamr_lut_entries == (unsigned long)MAMR_LUT_N_E_THETA *
                                                  MAMR_LUT_N_E_Y_STORED * MAMR_LUT_N_DE_THETA *
                                                  (MAMR_LUT_ENTRY_BITS / 8),
                   lut_entries_are_the_stored_grid);
#if MAMR_LUT_HALF
/* The half is exact only for an odd lookup on an e_y axis with its centre on a node. */
MAMR_STATIC_ASSERT(MAMR_LUT_ODD && MAMR_LUT_E_Y_ODD && (MAMR_LUT_N_E_Y & 1) &&
                       MAMR_LUT_N_E_Y_STORED == MAMR_LUT_N_E_Y / 2 + 1 &&
                       MAMR_LUT_E_Y_CENTER == 256u * (MAMR_LUT_N_E_Y / 2),
                   lut_half_needs_an_odd_lookup);
#else
MAMR_STATIC_ASSERT(MAMR_LUT_N_E_Y_STORED == MAMR_LUT_N_E_Y, lut_whole_table_has_every_plane);
#endif

/* The warp and the interpolations only pay off inlined: their arguments are per-axis constants
 * (shifts, bounds), which then become single instructions. */
#if defined(__GNUC__)
#define MAMR_LUT_INLINE static inline __attribute__((always_inline))
#else
#define MAMR_LUT_INLINE static inline
#endif

/* d scaled so that its high byte is the bin index (d >> s) and its low byte the position
 * inside the bin on 0..255: one shift for both, for a bin of 2^s raw units. Both shift counts
 * stay non-negative whichever branch is taken; the bin index fits a byte, so nothing is lost
 * off the top. */
#define MAMR_LUT_BIN8(d, s) \
    ((s) >= 8 ? (uint16_t)((d) >> ((s) >= 8 ? (s) - 8 : 0)) : (uint16_t)((d) << ((s) < 8 ? 8 - (s) : 0)))


/* Q8 grid coordinate of x on one axis: clamp to the universe, then the warp
 * knot[b] + ((knot[b+1] - knot[b]) * off8) >> 8 on d = |x| (odd axes: u = center +- that,
 * so u(-x) = 256 (n - 1) - u(x) exactly) or on d = x - lo. The compiler keeps every knot step
 * <= 255 and u < 256 (n - 1). */
MAMR_LUT_INLINE uint16_t mamr_lut_u(int16_t x, int16_t lo, int16_t hi, uint8_t odd, uint16_t center,
                                    uint8_t shift, const uint16_t *knots, uint8_t below)
{
    uint16_t d;
    if (odd) { /* lo == -hi: clamp |x| (|-32768| = 32768 as uint16_t) */
        d = x < 0 ? (uint16_t)(0u - (uint16_t)x) : (uint16_t)x;
        if (d > (uint16_t)hi) {
            d = (uint16_t)hi;
        }
    } else {
        if (x < lo) {
            x = lo;
        }
        if (x > hi) {
            x = hi;
        }
        d = (uint16_t)((uint16_t)x - (uint16_t)lo);
    }
    uint16_t v = MAMR_LUT_BIN8(d, shift);
    uint32_t k = mamr_pgm_read_knot(&knots[(uint8_t)(v >> 8)]); /* knot[b], knot[b + 1] */
    uint16_t k0 = (uint16_t)k;
    uint8_t step = (uint8_t)((uint8_t)(k >> 16) - (uint8_t)k0);
    uint16_t w = (uint16_t)(k0 + (uint16_t)(mamr_mul_u8u8(step, (uint8_t)v) >> 8));
    if (!odd) {
        return w;
    }
    /* below: u on the centre's lower side, x < 0 for u(x) itself. The caller may pass another
     * side: x > 0 gives u(-x) without negating x (which would overflow at -32768). At x = 0 the
     * side does not matter, since W(0) = 0. */
    return below ? (uint16_t)(center - w) : (uint16_t)(center + w);
}

#define MAMR_LUT_U(AXIS, x, center, below)                                                       \
    mamr_lut_u((x), MAMR_LUT_##AXIS##_MIN, MAMR_LUT_##AXIS##_MAX, MAMR_LUT_##AXIS##_ODD, (center), \
               MAMR_LUT_##AXIS##_SHIFT, MAMR_LUT_##AXIS##_KNOTS, (below))

/* (256 a + (b - a) f) / 256 rounded half away from zero, which is odd under
 * (a, b, f) -> (-b, -a, 256 - f): mirrored lookups come out exactly opposite. With
 * m = |b - a| < 2^16 the product m f splits into two 8x8 multiplies; S = 256 t + r with t the
 * floor part, and r decides the rounding (r == 128 rounds away from zero, i.e. by S's sign).
 * The result lies in [min(a, b), max(a, b)], so t +- 1 never overflows. */
MAMR_LUT_INLINE int16_t mamr_lut_lerp(int16_t a, int16_t b, uint8_t f)
{
    if (b >= a) {
        uint16_t m = (uint16_t)((uint16_t)b - (uint16_t)a);
        uint16_t low = mamr_mul_u8u8((uint8_t)m, f);
        uint16_t q = (uint16_t)(mamr_mul_u8u8((uint8_t)(m >> 8), f) + (low >> 8));
        uint8_t r = (uint8_t)low;
        int16_t t = (int16_t)((uint16_t)a + q);
        return (r > 128u || (r == 128u && t >= 0)) ? (int16_t)(t + 1) : t;
    }
    uint16_t m = (uint16_t)((uint16_t)a - (uint16_t)b);
    uint16_t low = mamr_mul_u8u8((uint8_t)m, f);
    uint16_t q = (uint16_t)(mamr_mul_u8u8((uint8_t)(m >> 8), f) + (low >> 8));
    uint8_t r = (uint8_t)low;
    int16_t t = (int16_t)((uint16_t)a - q);
    return (r > 128u || (r == 128u && t <= 0)) ? (int16_t)(t - 1) : t;
}

/* Interpolate along de_theta between the entries at p and p + 1. For int8 entries the result
 * 256 a + (b - a) f is exact (no rounding: the entries' low byte is zero), so it is computed
 * directly, modulo 2^16 (the true value fits int16_t): with d = b - a in [-254, 254] and
 * d = (d & 0xFF) - 256 [b < a], it is 256 (a - f [b < a]) + (d & 0xFF) f, one byte product. */
MAMR_LUT_INLINE int16_t mamr_lut_edge(const mamr_lut_entry_t *p, uint8_t f)
{
#if MAMR_LUT_ENTRY_BITS == 8
    uint16_t ab = mamr_pgm_read_pair(p);
    int8_t a = (int8_t)(uint8_t)ab;
    int8_t b = (int8_t)(uint8_t)(ab >> 8);
    uint8_t high = (uint8_t)a;
    if (b < a) {
        high = (uint8_t)(high - f);
    }
    uint16_t low = mamr_mul_u8u8((uint8_t)((uint8_t)b - (uint8_t)a), f);
    return (int16_t)(low + (uint16_t)((uint16_t)high << 8));
#else
    return mamr_lut_lerp(MAMR_LUT_READ_ENTRY(p), MAMR_LUT_READ_ENTRY(p + 1), f);
#endif
}

/* Out of line even under LTO, so PIL times the whole lookup as one call (~10 cycles of call
 * and return; benchmarks/control_step_cycles.py).
 *
 * MAMR_LUT_HALF: an input with e_y < 0 is looked up as its mirror -x (e_theta's and de_theta's
 * sides flipped, e_y's W(|e_y|) taken on the stored half) and the answer negated. That is the
 * whole table's answer bit for bit: its lookup is exactly odd (mamr_lut_lerp's rounding, odd
 * warps, an antisymmetric table), and -x's cells all lie in the stored planes. */
MAMR_NOINLINE int16_t mamr_lut_eval(int16_t e_theta_bam, int16_t e_y_mm, int16_t de_theta_bam_s)
{
#if MAMR_LUT_HALF
    uint8_t flip = e_y_mm < 0;
    /* The stored half starts at e_y's centre node: its coordinate there is W(|e_y|). The other
     * two look up -x when flipped: below their centre when x > 0, i.e. (x < 0) != flip; at
     * x = 0 either side is the centre. One sign test of x ^ e_y. */
    uint16_t uj = MAMR_LUT_U(E_Y, e_y_mm, 0u, 0);
    uint16_t ui = MAMR_LUT_U(E_THETA, e_theta_bam, MAMR_LUT_E_THETA_CENTER,
                             (int16_t)(e_theta_bam ^ e_y_mm) < 0);
    uint16_t uk = MAMR_LUT_U(DE_THETA, de_theta_bam_s, MAMR_LUT_DE_THETA_CENTER,
                             (int16_t)(de_theta_bam_s ^ e_y_mm) < 0);
#else
    const uint8_t flip = 0;
    uint16_t uj = MAMR_LUT_U(E_Y, e_y_mm, MAMR_LUT_E_Y_CENTER, e_y_mm < 0);
    uint16_t ui = MAMR_LUT_U(E_THETA, e_theta_bam, MAMR_LUT_E_THETA_CENTER, e_theta_bam < 0);
    uint16_t uk = MAMR_LUT_U(DE_THETA, de_theta_bam_s, MAMR_LUT_DE_THETA_CENTER,
                             de_theta_bam_s < 0);
#endif
    uint8_t fi = (uint8_t)ui, fj = (uint8_t)uj, fk = (uint8_t)uk;
    /* (ci * N1 + cj) * N2 + ck < 2^16 (the header checks the table size): byte products; the
     * row ci * N1 + cj fits a byte when N0 * N1 <= 256 (the half table of 18 x 9), saving one. */
    uint16_t row = (uint16_t)(mamr_mul_u8u8((uint8_t)(ui >> 8), MAMR_LUT_N_E_Y_STORED) +
                              (uint16_t)(uj >> 8));
    uint16_t row_high =
        MAMR_LUT_N_E_THETA * MAMR_LUT_N_E_Y_STORED <= 256
            ? 0u
            : (uint16_t)(mamr_mul_u8u8((uint8_t)(row >> 8), MAMR_LUT_N_DE_THETA) << 8);
    uint16_t index = (uint16_t)(mamr_mul_u8u8((uint8_t)row, MAMR_LUT_N_DE_THETA) + row_high +
                                (uint16_t)(uk >> 8));
    const mamr_lut_entry_t *p = &mamr_lut_entries[index];
    const mamr_lut_entry_t *q = p + MAMR_LUT_N_E_Y_STORED * MAMR_LUT_N_DE_THETA; /* plane i + 1 */
    int16_t c0 = mamr_lut_lerp(mamr_lut_edge(p, fk), mamr_lut_edge(p + MAMR_LUT_N_DE_THETA, fk), fj);
    int16_t c1 = mamr_lut_lerp(mamr_lut_edge(q, fk), mamr_lut_edge(q + MAMR_LUT_N_DE_THETA, fk), fj);
    int16_t f = mamr_lut_lerp(c0, c1, fi);
    /* |f| <= 2^15 - 1: the odd lookup's range is symmetric, so the negation fits. */
    return flip ? (int16_t)-f : f;
}

uint32_t mamr_lut_spec_hash(void)
{
    return MAMR_LUT_SPEC_HASH;
}
