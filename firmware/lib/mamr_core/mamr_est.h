/* Heading tracker: an alpha-beta filter of heading and heading rate on the capture clock.
 *
 * Differencing two noisy mocap headings 10 ms apart turns 0.2 deg of heading noise into ~28
 * deg/s of rate noise; a low-pass on that difference trades the noise against lag only
 * slowly. The tracker predicts the heading from its rate over the real capture interval,
 * and corrects both by the residual: heading by alpha, rate by beta / dt (the steady-state
 * Kalman filter of a constant-rate model has exactly this form). Integer-only, reentrant. */
#ifndef MAMR_EST_H
#define MAMR_EST_H

#include <stdint.h>

/* Longest capture interval the tracker predicts across; a longer gap restarts it [us]. */
#define MAMR_EST_MAX_GAP_US 500000u

typedef struct {
    uint32_t heading_q16; /* estimated yaw [BAM * 65536]; wraps once per turn */
    int32_t rate_q8;      /* estimated yaw rate [BAM/s * 256] */
    uint8_t primed;       /* 0 = the next measurement restarts the tracker */
} mamr_est_t;

/* Forget everything: the next measurement restarts the tracker at rest. */
void mamr_est_reset(mamr_est_t *e);

/* One measured yaw, dt_us after the previous one on the capture clock (ignored when the
 * tracker is not primed). alpha in 1/256, beta in 1/65536 (0..65535). coast_q8 < 256: both
 * brakes were released over the interval, and the rate is predicted to fall to coast_q8 / 256
 * of itself (a known input: released brakes let the omni rollers stop the turn). */
void mamr_est_update(mamr_est_t *e, uint16_t yaw_bam, uint32_t dt_us, int32_t alpha_q8,
                     int32_t beta_q16, int32_t coast_q8);

/* Estimated yaw, rounded to whole BAM. */
uint16_t mamr_est_heading_bam(const mamr_est_t *e);

/* Estimated yaw rate, truncated to whole BAM/s and saturated to int16. */
int16_t mamr_est_rate_bam_s(const mamr_est_t *e);

#endif /* MAMR_EST_H */
