/* Sliding-mode law behind the seam (mamr_law.h); docs/controller.md derives it.
 *
 * Surface, in the forward mirror of the motion (BAM):
 *     s = e_theta + tau * de_theta + sat(k * e_y, +-theta_max)
 * On s = 0 the heading error follows -k e_y (saturated at the steepest approach angle), so
 * e_y decays per metre travelled, whatever the speed. The brakes are the discontinuous input:
 * s >= on brakes the left wheel (turns the robot left, s falls), s <= -on the right; an engaged
 * brake holds until |s| < off (boundary layer with hysteresis against chatter). A brake
 * changes the turn rate, not the heading (a released robot coasts on turning), so without the
 * lead tau * de_theta the brakes would not appear in ds/dt at all: the lead makes s of
 * relative degree one and releases a brake while the turn it started still carries s into
 * the layer.
 *
 * Drive: x is controlled at the same time. Unless x is free, the force is the sequence's
 * capped by the x approach law, max(drive_min, |kp_x e_x|): the robot slows as it nears the
 * goal's x while it still aligns (the reaching condition does not depend on speed). */
#include "mamr_law.h"

#if MAMR_LAW == MAMR_LAW_SMC

#include "mamr_ctrl.h"
#include "mamr_fix.h"

enum { SIDE, DIR }; /* registers: brake memory (+1, 0, -1); its drive direction */

#define EY_LIMIT_MM 50000 /* |e_y| clamp: k <= 21000 BAM/m keeps k * e_y within int32 */

void mamr_law_reset(mamr_law_t *s)
{
    s->r[SIDE] = 0;
    s->r[DIR] = 1;
}

/* s in BAM (int32: e_theta, the lead and the saturated slope term are each within int16). */
static int32_t surface(const mamr_params_t *p, int32_t e_y_um, int16_t e_th, int16_t de_th)
{
    int32_t e_y_mm = mamr_clamp32(mamr_div1000(e_y_um), -EY_LIMIT_MM, EY_LIMIT_MM);
    int32_t th_max = p->v[MAMR_PARAM_SMC_THETA_MAX_BAM];
    int32_t slope = mamr_clamp32(mamr_div1000(e_y_mm * p->v[MAMR_PARAM_SMC_K_BAM_PER_M]),
                                 -th_max, th_max);
    int32_t lead = mamr_div1000((int32_t)de_th * p->v[MAMR_PARAM_SMC_TAU_MS]);
    return (int32_t)e_th + lead + slope;
}

/* The sequence's force capped by the x approach law, same sign (see the header comment). */
static int16_t drive(const mamr_params_t *p, const mamr_law_in_t *in)
{
    if (in->free_x || in->drive_mN == 0) {
        return in->drive_mN;
    }
    int32_t cap = mamr_abs32(mamr_ctrl_approach_drive(in->e_x_um, p));
    int32_t fmin = p->v[MAMR_PARAM_DRIVE_MIN_MN];
    if (fmin > p->v[MAMR_PARAM_DRIVE_MAX_MN]) {
        fmin = p->v[MAMR_PARAM_DRIVE_MAX_MN];
    }
    if (cap < fmin) {
        cap = fmin; /* also at e_x = 0: an ALIGN that starts beside the goal must still move */
    }
    int32_t f = mamr_abs32(in->drive_mN);
    if (f > cap) {
        f = cap;
    }
    return (int16_t)(in->drive_mN < 0 ? -f : f);
}

void mamr_law_step(mamr_law_t *s, const mamr_params_t *p, const mamr_law_in_t *in,
                   mamr_law_out_t *out)
{
    int16_t e_th, de_th;
    if (mamr_law_mirror(s, DIR, in, &e_th, &de_th)) {
        s->r[SIDE] = 0;
    }
    out->u_raw = mamr_sat16(surface(p, in->e_y_um, e_th, de_th));
    s->r[SIDE] = mamr_ctrl_algorithm1((int8_t)s->r[SIDE], out->u_raw,
                                      p->v[MAMR_PARAM_SMC_BAND_ON_BAM],
                                      p->v[MAMR_PARAM_SMC_BAND_OFF_BAM]);
    out->brake = (int8_t)s->r[SIDE];
    out->drive_mN = drive(p, in);
}

#endif /* MAMR_LAW == MAMR_LAW_SMC */
