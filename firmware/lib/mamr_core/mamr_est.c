/* Heading tracker (see mamr_est.h). */
#include "mamr_est.h"

#include "mamr_fix.h"

/* The rate is kept inside int16 BAM/s (180 deg/s: ten times what the robot turns). */
#define MAMR_EST_RATE_MAX_Q8 (INT32_C(32767) * 256)

void mamr_est_reset(mamr_est_t *e)
{
    *e = (mamr_est_t){0};
}

/* r_q8 * dt / 256 in BAM * 65536, i.e. the heading change over dt at rate r: dt_q16s is dt
 * in 2^-16 s. Split into whole and fractional BAM/s so each product fits int32 (|r| < 2^23,
 * dt_q16s < 2^15 for dt < 0.5 s). */
static int32_t predicted_turn_q16(int32_t r_q8, uint32_t dt_q16s)
{
    /* 16x16 products (|rate| <= MAMR_EST_RATE_MAX_Q8 puts whole in int16; dt <= 0.5 s puts
     * dt_q16s <= 32768), so avr-gcc multiplies 16 bits, not 32 (the same values). */
    int16_t whole = (int16_t)(r_q8 >> 8); /* floor, so the fraction below is non-negative */
    uint16_t dt = (uint16_t)dt_q16s, frac = (uint16_t)((uint32_t)r_q8 & 0xFFu);
    MAMR_OPAQUE16(whole);
    MAMR_OPAQUE16(dt);
    MAMR_OPAQUE16(frac);
    return (int32_t)whole * dt + (int32_t)(((uint32_t)frac * dt) >> 8);
}

/* Out of line: one copy for the step's head, however its callers are inlined. */
MAMR_NOINLINE void mamr_est_update(mamr_est_t *e, uint16_t yaw_bam, uint32_t dt_us,
                                   int32_t alpha_q8, int32_t beta_q16, int32_t coast_q8)
{
    uint32_t measured_q16 = (uint32_t)yaw_bam << 16;
    if (!e->primed || dt_us == 0u || dt_us > MAMR_EST_MAX_GAP_US) {
        e->heading_q16 = measured_q16;
        e->rate_q8 = 0;
        e->primed = 1;
        return;
    }
    /* dt in 2^-16 s: 4295 / 65536 = 0.0655365 per us (65536 / 1e6 to 1e-5); no overflow
     * for dt <= 5e5 us. */
    if (coast_q8 < 256) {
        /* |rate| < 2^23 and coast < 2^8: the product fits int32; floor division by 256. */
        e->rate_q8 = (e->rate_q8 * coast_q8) >> 8;
    }
    uint32_t dt_q16s = (dt_us * 4295u) >> 16;
    uint32_t predicted = e->heading_q16 + (uint32_t)predicted_turn_q16(e->rate_q8, dt_q16s);
    int32_t residual_q16 = (int32_t)(measured_q16 - predicted); /* wrapped: +-half a turn */
    /* |residual >> 8| <= 2^23 and alpha <= 255: the product stays below 2^31. */
    e->heading_q16 = predicted + (uint32_t)((residual_q16 >> 8) * alpha_q8);
    /* rate += beta * residual / dt: in BAM/s * 256 that is
     * beta_q16 * residual_q16 * 256e6 / (2^32 * dt_us) = ... * 15625 / (2^18 * dt_us).
     * Usually by mamr_gain_q18 (~1,000 cycles less on the AVR than a 64-bit division); for
     * gaps over 65 ms or residuals beyond its range by mamr_gain_q18_wide: both exact, both
     * capped at 2^25, where the clamp below saturates anyway (|rate| <= 2^23). beta is
     * 0..16384 by its parameter range (mamr_params_set); the clamp keeps the contract. */
    int32_t gain;
    if (!mamr_gain_q18(beta_q16, residual_q16, dt_us, &gain)) {
        uint16_t b = (uint16_t)mamr_clamp32(beta_q16, 0, 0xFFFF);
        gain = mamr_gain_q18_wide(b, residual_q16, dt_us);
    }
    e->rate_q8 = mamr_clamp32(e->rate_q8 + gain, -MAMR_EST_RATE_MAX_Q8, MAMR_EST_RATE_MAX_Q8);
}

int16_t mamr_est_rate_bam_s(const mamr_est_t *e)
{
    int32_t r = e->rate_q8;
    /* r / 256 as C truncates it (a shift floors negative values). */
    return mamr_sat16(r < 0 ? -(-r >> 8) : r >> 8);
}

uint16_t mamr_est_heading_bam(const mamr_est_t *e)
{
    return (uint16_t)((e->heading_q16 + 0x8000u) >> 16);
}
