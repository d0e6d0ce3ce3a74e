/* mamr_lut.c - index search and trilinear interpolation over the generated table.
 *
 * Bit-identical to mamr_codegen.lut.Lut.eval_raw (tests compare the two on random inputs).
 * Every right shift is applied to a non-negative value, so nothing depends on how a compiler
 * shifts negative numbers.
 */
#define MAMR_LUT_DEFINE_TABLE
#include "mamr_lut.h"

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

/* Saturate x to the axis, find its cell by binary search, and the fraction by reciprocal. */
static mamr_lut_pos mamr_lut_locate(const int16_t *bp, const uint32_t *inv, uint8_t n, int16_t x)
{
    mamr_lut_pos pos;
    uint8_t lo = 0;
    uint8_t hi = (uint8_t)(n - 1);
    int16_t first = mamr_pgm_read_i16(&bp[0]);
    int16_t last = mamr_pgm_read_i16(&bp[n - 1]);
    uint32_t d;
    uint32_t f;

    if (x < first) {
        x = first;
    }
    if (x > last) {
        x = last;
    }
    while ((uint8_t)(hi - lo) > 1) {
        uint8_t mid = (uint8_t)((lo + hi) >> 1);
        if (x >= mamr_pgm_read_i16(&bp[mid])) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    d = (uint32_t)((int32_t)x - (int32_t)mamr_pgm_read_i16(&bp[lo]));
    f = (d * mamr_pgm_read_u32(&inv[lo]) + ((uint32_t)1 << (MAMR_LUT_FRAC_BITS - 1))) >> MAMR_LUT_FRAC_BITS;
    pos.cell = lo;
    pos.frac = (uint16_t)(f > MAMR_LUT_FRAC_ONE ? MAMR_LUT_FRAC_ONE : f);
    return pos;
}

/* a + (b - a) * frac / 2^15, rounded half away from zero so that lookups mirror exactly. */
static int16_t mamr_lut_lerp(int16_t a, int16_t b, uint16_t frac)
{
    int32_t p = ((int32_t)b - (int32_t)a) * (int32_t)frac;
    int32_t half = (int32_t)1 << (MAMR_LUT_FRAC_BITS - 1);
    int32_t step = p >= 0 ? (p + half) >> MAMR_LUT_FRAC_BITS : -((-p + half) >> MAMR_LUT_FRAC_BITS);
    return (int16_t)(a + step);
}

/* Table entry (i, j, k) at int16 precision. */
static int16_t mamr_lut_entry(uint8_t i, uint8_t j, uint8_t k)
{
    uint16_t index = (uint16_t)(((uint16_t)i * MAMR_LUT_N_E_Y + j) * MAMR_LUT_N_DE_THETA + k);
    return (int16_t)(MAMR_LUT_READ_ENTRY(&mamr_lut_entries[index]) * (1 << MAMR_LUT_PRE_SHIFT));
}

/* Interpolate along de_theta between entries (i, j, k) and (i, j, k + 1). */
static int16_t mamr_lut_edge(uint8_t i, uint8_t j, mamr_lut_pos k)
{
    return mamr_lut_lerp(mamr_lut_entry(i, j, k.cell), mamr_lut_entry(i, j, (uint8_t)(k.cell + 1)), k.frac);
}

int16_t mamr_lut_eval(int16_t e_theta_bam, int16_t e_y_mm, int16_t de_theta_bam_s)
{
    mamr_lut_pos pi = mamr_lut_locate(mamr_lut_bp_e_theta, mamr_lut_inv_e_theta, MAMR_LUT_N_E_THETA, e_theta_bam);
    mamr_lut_pos pj = mamr_lut_locate(mamr_lut_bp_e_y, mamr_lut_inv_e_y, MAMR_LUT_N_E_Y, e_y_mm);
    mamr_lut_pos pk = mamr_lut_locate(mamr_lut_bp_de_theta, mamr_lut_inv_de_theta, MAMR_LUT_N_DE_THETA, de_theta_bam_s);
    uint8_t i = pi.cell;
    uint8_t j = pj.cell;
    int16_t c0 = mamr_lut_lerp(mamr_lut_edge(i, j, pk), mamr_lut_edge(i, (uint8_t)(j + 1), pk), pj.frac);
    int16_t c1 = mamr_lut_lerp(mamr_lut_edge((uint8_t)(i + 1), j, pk), mamr_lut_edge((uint8_t)(i + 1), (uint8_t)(j + 1), pk), pj.frac);
    return mamr_lut_lerp(c0, c1, pi.frac);
}

uint32_t mamr_lut_spec_hash(void)
{
    return MAMR_LUT_SPEC_HASH;
}
