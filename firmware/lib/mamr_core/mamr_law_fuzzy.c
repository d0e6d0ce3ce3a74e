/* The paper's law behind the seam (mamr_law.h): the fuzzy lookup table in the forward mirror of
 * the motion, then Algorithm 1 (threshold band with hysteresis). The drive is the sequence's. */
#include "mamr_law.h"

#if MAMR_LAW == MAMR_LAW_FUZZY

#include "mamr_ctrl.h"
#include "mamr_fix.h"
#include "mamr_lut.h"

enum { SIDE, DIR }; /* registers: Algorithm 1 memory (+1, 0, -1); its drive direction */

void mamr_law_reset(mamr_law_t *s)
{
    s->r[SIDE] = 0;
    s->r[DIR] = 1;
}

/* The yaw damper: a counter-pulse where Algorithm 1 brakes neither wheel. A robot whose rollers
 * barely damp its turns keeps the rate a brake pulse gave it across the brake-free band (the
 * tracker's known input believes that rate gone), so the pulse at the other edge has to undo it:
 * a +-5-8 deg limit cycle with a brake on most of the time. While the raw poses' rate carries
 * e_theta back against the side F lies on (the turn the last pulse started) faster than
 * yaw_damp_bam_s, brake the wheel that stops it (sign(de_theta) in the forward mirror). Not on
 * F's own side: there the band's edge brakes anyway, and a damper there, late by the capture's
 * latency and the solenoids, fed a fast limit cycle of its own (docs/controller.md). */
static int8_t yaw_damp(const mamr_params_t *p, const mamr_law_in_t *in, int16_t f)
{
    int32_t on = p->v[MAMR_PARAM_YAW_DAMP_BAM_S];
    int32_t de = -(int32_t)in->yaw_rate_bam_s; /* d(e_theta)/dt = -yaw rate */
    if (in->dir < 0) {
        de = -de;
    }
    if (on == 0 || mamr_abs32(de) < on || !((f > 0 && de < 0) || (f < 0 && de > 0))) {
        return 0;
    }
    return (int8_t)(de > 0 ? 1 : -1);
}

/* Far from the goal line the table's approach angle (~22 deg) would cost |e_y| / tan 22 deg
 * of travel along the goal axis: shift the heading error the table sees by up to steer_max
 * (towards the line, in the forward mirror), so the robot holds a steeper approach until
 * |e_y| comes down to steer_from. */
static int16_t mamr_law_steer(const mamr_params_t *p, int32_t e_y_um, int16_t e_th)
{
    int32_t beyond = mamr_abs32(e_y_um) - p->v[MAMR_PARAM_STEER_FROM_UM];
    if (beyond <= 0) {
        return e_th;
    }
    /* mm clamped to 50 m, times <= 20000 BAM/m: < 2^31. */
    int32_t mm = mamr_div1000(beyond);
    int32_t shift = mamr_div1000((mm < 50000 ? mm : 50000) * p->v[MAMR_PARAM_STEER_BAM_PER_M]);
    if (shift > p->v[MAMR_PARAM_STEER_MAX_BAM]) {
        shift = p->v[MAMR_PARAM_STEER_MAX_BAM];
    }
    return mamr_sat16((int32_t)e_th + (e_y_um < 0 ? -shift : shift));
}

void mamr_law_step(mamr_law_t *s, const mamr_params_t *p, const mamr_law_in_t *in,
                   mamr_law_out_t *out)
{
    int16_t e_th, de_th;
    if (mamr_law_mirror(s, DIR, in, &e_th, &de_th)) {
        s->r[SIDE] = 0;
    }
    int16_t e_y_mm = mamr_sat16(mamr_div1000(in->e_y_um));
    e_th = mamr_law_steer(p, in->e_y_um, e_th);
    out->u_raw = mamr_lut_eval(e_th, e_y_mm, de_th);
    s->r[SIDE] = mamr_ctrl_algorithm1((int8_t)s->r[SIDE], out->u_raw,
                                      p->v[MAMR_PARAM_BRAKE_ON_RAW],
                                      p->v[MAMR_PARAM_BRAKE_OFF_RAW]);
    out->brake = (int8_t)(s->r[SIDE] != 0 ? s->r[SIDE] : yaw_damp(p, in, out->u_raw));
    out->drive_mN = in->drive_mN;
}

#endif /* MAMR_LAW == MAMR_LAW_FUZZY */
