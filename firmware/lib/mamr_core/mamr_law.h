/* The control-law seam: goal-frame errors and the heading-rate estimate in, a brake decision
 * (and, for laws that use it, a drive force) out. The sequence, modes and safety rules
 * (mamr_ctrl.c) only see this seam.
 *
 * Choosing a law. Exactly one law is compiled in, at build time: -DMAMR_LAW=MAMR_LAW_<NAME>
 * (default MAMR_LAW_FUZZY), the same flag for the host SIL library (firmware_build) and the AVR
 * image (platformio.ini, [env:uno_smc]); INFO.law_id reports it. Each law is one file,
 * mamr_law_<name>.c, that compiles to nothing unless it is the chosen one and then defines
 * mamr_law_reset and mamr_law_step below; its id is one line of the LAW enum in
 * codegen/mamr_codegen/protocol.py (the registry). docs/controller.md shows how to add one.
 *
 * State. A law keeps its memory in mamr_law_t, a few named registers the controller owns (one
 * per controller: reentrant, no globals) and never reads; each law names the registers it uses.
 *
 * Direction. Braking a wheel turns the robot towards it when pushed forward, away from it when
 * pushed backward; and moving backward, a heading error moves y the other way. Both follow
 * from one mirror: with the robot reversing, x -> -x, theta -> -theta maps its motion onto a
 * robot driving forward, with the same left and right wheels. In that mirror e_y keeps its
 * sign and e_theta and its rate change theirs, and the brake a law names is the one to apply,
 * unswapped (docs/controller.md has the derivation). mamr_law_mirror does this for every law. */
#ifndef MAMR_LAW_H
#define MAMR_LAW_H

#include <stdint.h>

#include "mamr_params.h"
#include "mamr_protocol.h"

#ifndef MAMR_LAW
#define MAMR_LAW MAMR_LAW_FUZZY
#endif

#define MAMR_LAW_REGS 4 /* registers of law memory; raise it if a law needs more */

/* Law memory (reentrant: one per controller). */
typedef struct {
    int16_t r[MAMR_LAW_REGS];
} mamr_law_t;

/* What the law is told in one step. */
typedef struct {
    int32_t e_x_um;         /* goal-frame x error [um] */
    int32_t e_y_um;         /* goal-frame lateral error [um] */
    int16_t e_theta_bam;    /* goal-frame heading error [BAM] */
    int16_t de_theta_bam_s; /* heading-error rate estimate [BAM/s] */
    int16_t drive_mN;       /* the sequence's drive command for this step [mN] */
    int8_t dir;             /* +1 the drive pushes forward, -1 backward */
    uint8_t free_x;         /* 1 = x is not the controller's (free_x goal) */
    int16_t yaw_rate_bam_s; /* yaw rate of the raw poses, not the tracker's (no known input):
                             * d(yaw)/dt low-passed over 0.131 s; 0 while the fuzzy law's yaw
                             * damper is off [BAM/s] */
} mamr_law_in_t;

/* What it decides. */
typedef struct {
    int16_t u_raw;    /* law output, reported in TELEMETRY (fuzzy: F raw; smc: s in BAM) */
    int8_t brake;     /* +1 brake 1 (left), -1 brake 2 (right), 0 neither */
    int16_t drive_mN; /* drive command [mN]: the sequence's, or the law's with the same sign
                       * (a law scales the force; the sequence owns the direction). The drive
                       * speed loop (mamr_ctrl_speed_loop) then reads it as a request for the
                       * nominal motor's speed at that force and trims the force to get it */
} mamr_law_out_t;

void mamr_law_reset(mamr_law_t *s);

void mamr_law_step(mamr_law_t *s, const mamr_params_t *p, const mamr_law_in_t *in,
                   mamr_law_out_t *out);

/* Shared by the laws: the forward mirror of the motion (e_theta, de_theta negated when
 * reversing). Returns 1 if the direction changed since the last call, after which a law
 * should forget its switching memory (it belongs to the other mirror); dir_reg is the
 * register that remembers the direction. */
uint8_t mamr_law_mirror(mamr_law_t *s, uint8_t dir_reg, const mamr_law_in_t *in,
                        int16_t *e_th, int16_t *de_th);

#endif /* MAMR_LAW_H */
