/* What every law shares (see mamr_law.h); the laws are mamr_law_<name>.c. */
#include "mamr_law.h"

#include "mamr_fix.h"

uint8_t mamr_law_mirror(mamr_law_t *s, uint8_t dir_reg, const mamr_law_in_t *in,
                        int16_t *e_th, int16_t *de_th)
{
    int8_t dir = in->dir < 0 ? -1 : 1;
    uint8_t changed = s->r[dir_reg] != dir;
    s->r[dir_reg] = dir;
    *e_th = in->e_theta_bam;
    *de_th = in->de_theta_bam_s;
    if (dir < 0) {
        *e_th = mamr_sat16(-(int32_t)*e_th);
        *de_th = mamr_sat16(-(int32_t)*de_th);
    }
    return changed;
}
