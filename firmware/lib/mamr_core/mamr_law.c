/* Fuzzy table + Algorithm 1 behind the law seam (see mamr_law.h). */
#include "mamr_law.h"

#include "mamr_ctrl.h"
#include "mamr_fix.h"
#include "mamr_lut.h"

void mamr_law_reset(mamr_law_t *s)
{
    s->side = 0;
    s->dir = 1;
}

void mamr_law_step(mamr_law_t *s, const mamr_params_t *p, const mamr_law_in_t *in,
                   mamr_law_out_t *out)
{
    int8_t dir = in->dir < 0 ? -1 : 1;
    if (dir != s->dir) {
        s->side = 0; /* the hysteresis memory belongs to the other mirror */
        s->dir = dir;
    }
    int16_t e_th = in->e_theta_bam;
    int16_t de_th = in->de_theta_bam_s;
    if (dir < 0) {
        e_th = mamr_sat16(-(int32_t)e_th);
        de_th = mamr_sat16(-(int32_t)de_th);
    }
    int16_t e_y_mm = mamr_sat16(mamr_div1000(in->e_y_um));
    out->u_raw = mamr_lut_eval(e_th, e_y_mm, de_th);
    s->side = mamr_ctrl_algorithm1(s->side, out->u_raw, p->v[MAMR_PARAM_BRAKE_ON_RAW],
                                   p->v[MAMR_PARAM_BRAKE_OFF_RAW]);
    out->brake = s->side;
}
