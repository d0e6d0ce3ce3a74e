/* The turn-command law: goal-frame errors and the heading-rate estimate in, a brake decision
 * out. Today's law is the paper's: the fuzzy lookup table and Algorithm 1 (threshold band with
 * hysteresis). The sequence (mamr_ctrl.c) only sees this seam, so another law can replace it.
 *
 * Direction. Braking a wheel turns the robot towards it when pushed forward, away from it when
 * pushed backward; and moving backward, a heading error moves y the other way. Both follow
 * from one mirror: with the robot reversing, x -> -x, theta -> -theta maps its motion onto a
 * robot driving forward, with the same left and right wheels. In that mirror e_y keeps its
 * sign and e_theta and its rate change theirs, so a reversing robot looks up
 * F(-e_theta, e_y, -de_theta) and brakes the side F names, unswapped. (For a law that is odd
 * in its three inputs, as the paper's table is, this equals mirroring e_y and swapping the
 * brakes; the derivation needs no symmetry.) docs/controller.md has the derivation. */
#ifndef MAMR_LAW_H
#define MAMR_LAW_H

#include <stdint.h>

#include "mamr_params.h"

/* Law state (reentrant: one per controller). */
typedef struct {
    int8_t side; /* Algorithm 1 memory: +1 brake 1, -1 brake 2, 0 neither */
    int8_t dir;  /* drive direction side was decided for (+1 forward, -1 backward) */
} mamr_law_t;

/* What the law is told in one step. */
typedef struct {
    int32_t e_y_um;         /* goal-frame lateral error [um] */
    int16_t e_theta_bam;    /* goal-frame heading error [BAM] */
    int16_t de_theta_bam_s; /* heading-error rate estimate [BAM/s] */
    int8_t dir;             /* +1 the drive pushes forward, -1 backward */
} mamr_law_in_t;

/* What it decides. */
typedef struct {
    int16_t u_raw; /* law output (the fuzzy F, raw: MAMR_LUT_OUT_SCALE per unit) */
    int8_t brake;  /* +1 brake 1 (left), -1 brake 2 (right), 0 neither */
} mamr_law_out_t;

void mamr_law_reset(mamr_law_t *s);

void mamr_law_step(mamr_law_t *s, const mamr_params_t *p, const mamr_law_in_t *in,
                   mamr_law_out_t *out);

#endif /* MAMR_LAW_H */
