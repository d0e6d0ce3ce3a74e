/* mamr_lut.c - index search and trilinear interpolation over the generated table.
 *
 * Bit-identical to mamr_codegen.lut.Lut.eval_raw (tests compare the two on random inputs).
 * Every right shift is applied to a non-negative value, so nothing depends on how a compiler
 * shifts negative numbers.
 */
#define MAMR_LUT_DEFINE_TABLE
#include "mamr_lut.h"

#include "mamr_fix.h" /* MAMR_OPAQUE16, MAMR_NOINLINE */
#include "mamr_lut_table.h"
#include "mamr_pgm.h"

#if !defined(MAMR_LUT_ABI_VERSION) || MAMR_LUT_ABI_VERSION != 1
#error "mamr_lut_table.h does not match mamr_lut.c (ABI 1): regenerate it with mamr-codegen build"
#endif

#define MAMR_LUT_FRAC_BITS 15
#define MAMR_LUT_FRAC_ONE ((uint16_t)1 << MAMR_LUT_FRAC_BITS)

/* Position of an input on one axis: cell index and Q15 fraction inside the cell. */
typedef struct {
    uint8_t cell;
    uint16_t frac; /* 0..32768 */
} mamr_lut_pos;

/* p >> 15 for p < 2^31, written so that avr-gcc shifts once left and takes the high word
 * instead of looping fifteen times over four bytes. */
static uint16_t mamr_lut_q15(uint32_t p)
{
    return (uint16_t)((p << 1) >> 16);
}

/* Largest power of two <= m, for m < 256 (0 for m = 0): the first step of the search. */
#define MAMR_LUT_POW2_FLOOR(m)                                                                  \
    ((m) >= 128 ? 128 : (m) >= 64 ? 64 : (m) >= 32 ? 32 : (m) >= 16 ? 16 : (m) >= 8 ? 8       \
     : (m) >= 4 ? 4 : (m) >= 2 ? 2 : (m) >= 1 ? 1 : 0)

/* Saturate x to the axis, find its cell, and the fraction by reciprocal. The cell is the last
 * breakpoint <= x among the first n - 1, found by binary lifting from step = the largest power
 * of two <= n - 2: a fixed number of short iterations (4 for 16 points). */
static mamr_lut_pos mamr_lut_locate(const int16_t *bp, const uint32_t *inv, uint8_t n,
                                    uint8_t step, int16_t x)
{
    mamr_lut_pos pos;
    uint8_t lo = 0;
    int16_t first = mamr_pgm_read_i16(&bp[0]);
    int16_t last = mamr_pgm_read_i16(&bp[n - 1]);

    if (x < first) {
        x = first;
    }
    if (x > last) {
        x = last;
    }
    for (; step != 0; step >>= 1) {
        uint8_t next = (uint8_t)(lo + step);
        if (next <= (uint8_t)(n - 2) && x >= mamr_pgm_read_i16(&bp[next])) {
            lo = next;
        }
    }
    /* d = x - bp[lo] lies in [0, w] for the cell's width w < 2^16: exact in uint16_t. With
     * r = round(2^30 / w) the product d * r <= 2^30 + w / 2 < 2^31, so it splits exactly into
     * two 16x16 products (AVR: hardware multiplies, no 32x32 routine), the high one below 2^16
     * (d * (r >> 16) <= 2^14 + 1/2). */
    uint16_t d = (uint16_t)((uint16_t)x - (uint16_t)mamr_pgm_read_i16(&bp[lo]));
    uint32_t r = mamr_pgm_read_u32(&inv[lo]);
    uint16_t r_lo = (uint16_t)r;
    MAMR_OPAQUE16(r_lo);
    uint32_t p = ((uint32_t)(uint16_t)(d * (uint16_t)(r >> 16)) << 16) + (uint32_t)d * r_lo +
                 ((uint32_t)1 << (MAMR_LUT_FRAC_BITS - 1));
    uint16_t f = mamr_lut_q15(p);
    pos.cell = lo;
    pos.frac = f > MAMR_LUT_FRAC_ONE ? MAMR_LUT_FRAC_ONE : f;
    return pos;
}

/* a + (b - a) * frac / 2^15, rounded half away from zero so that lookups mirror exactly.
 * |b - a| < 2^16 and frac <= 2^15, so the magnitude's product (+ 1/2) is below 2^31 and one
 * unsigned 16x16 multiply; the step never leaves [a, b], so the sum fits int16_t. */
static int16_t mamr_lut_lerp(int16_t a, int16_t b, uint16_t frac)
{
    uint32_t half = (uint32_t)1 << (MAMR_LUT_FRAC_BITS - 1);
    if (b >= a) {
        uint16_t m = (uint16_t)((uint16_t)b - (uint16_t)a);
        return (int16_t)((uint16_t)a + mamr_lut_q15((uint32_t)m * frac + half));
    }
    uint16_t m = (uint16_t)((uint16_t)a - (uint16_t)b);
    return (int16_t)((uint16_t)a - mamr_lut_q15((uint32_t)m * frac + half));
}

/* Table entry at p, scaled to int16 precision. */
static int16_t mamr_lut_entry(const mamr_lut_entry_t *p)
{
    return (int16_t)(MAMR_LUT_READ_ENTRY(p) * (1 << MAMR_LUT_PRE_SHIFT));
}

/* Interpolate along de_theta between the entries at p and p + 1 (cells k and k + 1). */
static int16_t mamr_lut_edge(const mamr_lut_entry_t *p, uint16_t frac)
{
    return mamr_lut_lerp(mamr_lut_entry(p), mamr_lut_entry(p + 1), frac);
}

/* Out of line even under LTO, so PIL times the whole lookup as one call (~10 cycles of call
 * and return; benchmarks/control_step_cycles.py). */
MAMR_NOINLINE int16_t mamr_lut_eval(int16_t e_theta_bam, int16_t e_y_mm, int16_t de_theta_bam_s)
{
    mamr_lut_pos pi = mamr_lut_locate(mamr_lut_bp_e_theta, mamr_lut_inv_e_theta, MAMR_LUT_N_E_THETA,
                                      MAMR_LUT_POW2_FLOOR(MAMR_LUT_N_E_THETA - 2), e_theta_bam);
    mamr_lut_pos pj = mamr_lut_locate(mamr_lut_bp_e_y, mamr_lut_inv_e_y, MAMR_LUT_N_E_Y,
                                      MAMR_LUT_POW2_FLOOR(MAMR_LUT_N_E_Y - 2), e_y_mm);
    mamr_lut_pos pk = mamr_lut_locate(mamr_lut_bp_de_theta, mamr_lut_inv_de_theta,
                                      MAMR_LUT_N_DE_THETA,
                                      MAMR_LUT_POW2_FLOOR(MAMR_LUT_N_DE_THETA - 2), de_theta_bam_s);
    const mamr_lut_entry_t *p =
        &mamr_lut_entries[((uint16_t)pi.cell * MAMR_LUT_N_E_Y + pj.cell) * MAMR_LUT_N_DE_THETA + pk.cell];
    const mamr_lut_entry_t *q = p + MAMR_LUT_N_E_Y * MAMR_LUT_N_DE_THETA; /* plane i + 1 */
    int16_t c0 = mamr_lut_lerp(mamr_lut_edge(p, pk.frac),
                               mamr_lut_edge(p + MAMR_LUT_N_DE_THETA, pk.frac), pj.frac);
    int16_t c1 = mamr_lut_lerp(mamr_lut_edge(q, pk.frac),
                               mamr_lut_edge(q + MAMR_LUT_N_DE_THETA, pk.frac), pj.frac);
    return mamr_lut_lerp(c0, c1, pi.frac);
}

uint32_t mamr_lut_spec_hash(void)
{
    return MAMR_LUT_SPEC_HASH;
}
