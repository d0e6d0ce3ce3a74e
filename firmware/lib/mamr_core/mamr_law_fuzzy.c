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

void mamr_law_step(mamr_law_t *s, const mamr_params_t *p, const mamr_law_in_t *in,
                   mamr_law_out_t *out)
{
    int16_t e_th, de_th;
    if (mamr_law_mirror(s, DIR, in, &e_th, &de_th)) {
        s->r[SIDE] = 0;
    }
    int16_t e_y_mm = mamr_sat16(mamr_div1000(in->e_y_um));
    out->u_raw = mamr_lut_eval(e_th, e_y_mm, de_th);
    s->r[SIDE] = mamr_ctrl_algorithm1((int8_t)s->r[SIDE], out->u_raw,
                                      p->v[MAMR_PARAM_BRAKE_ON_RAW],
                                      p->v[MAMR_PARAM_BRAKE_OFF_RAW]);
    out->brake = (int8_t)s->r[SIDE];
    out->drive_mN = in->drive_mN;
}

#endif /* MAMR_LAW == MAMR_LAW_FUZZY */
