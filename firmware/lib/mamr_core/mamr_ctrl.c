/* Parking controller (see mamr_ctrl.h). */
#include "mamr_ctrl.h"

#include "mamr_fix.h"

#define MAMR_US_PER_MS ((uint32_t)1000u) /* uint32_t on every target: same results */

/* 0: the speed loop computes its reference path every step instead of through the memo (the
 * same numbers: tests/firmware/test_speed_memo.py builds both and compares them). */
#ifndef MAMR_CTRL_SPEED_MEMO
#define MAMR_CTRL_SPEED_MEMO 1
#endif

/* A parameter in ms as us, wrapping like the plain uint32_t product. Parameters up to 65535 ms
 * take the AVR's 16x16 multiply instead of the 32x32 routine (this runs for every received
 * byte). Out of line: three inlined copies cost ~130 bytes of flash. */
static MAMR_NOINLINE uint32_t ms_to_us(int32_t ms)
{
    uint32_t m = (uint32_t)ms;
    if (m <= 0xFFFFu) {
        uint16_t m16 = (uint16_t)m;
        MAMR_OPAQUE16(m16);
        return (uint32_t)m16 * (uint16_t)1000u;
    }
    return m * MAMR_US_PER_MS;
}

void mamr_ctrl_init(mamr_ctrl_t *c, mamr_ctrl_memo_t *memo)
{
    *c = (mamr_ctrl_t){0};
    *memo = (mamr_ctrl_memo_t){0};
    c->memo = memo;
    c->mode = MAMR_MODE_IDLE;
}

/* Forget pose history, so the next pose neither fails the monotonic check nor yields a rate
 * across a gap. */
static void forget_history(mamr_ctrl_t *c)
{
    c->have_pose = 0;
    mamr_est_reset(&c->est);
    c->converged = 0;
    mamr_law_reset(&c->law);
    c->anchor_valid = 0;
}

/* (Re-)enter ALIGN: its drive direction is chosen from the next pose. */
static void enter_align(mamr_ctrl_t *c)
{
    c->mode = MAMR_MODE_ALIGN;
    c->dir = 0;
    c->converged = 0;
    c->anchor_valid = 0;
}

void mamr_ctrl_start(mamr_ctrl_t *c, uint32_t now_us)
{
    forget_history(c);
    enter_align(c);
    c->halt_reason = MAMR_HALT_REASON_NONE;
    c->attempts = 0;
    c->last_rx_us = now_us;
    c->speed_lag_um = 0;
    c->memo->later.pending = 0; /* the last run's interval is not integrated into the new lag */
    /* Nothing moves until the first valid pose has run a step. */
    c->drive_mN = 0;
    c->brake1 = 0;
    c->brake2 = 0;
}

/* Drive off, both brakes on: the robot stops against its brakes. */
static void outputs_halt(mamr_ctrl_t *c)
{
    c->drive_mN = 0;
    c->brake1 = 1;
    c->brake2 = 1;
}

/* The terminal mode: halted, saying why. */
static void halt(mamr_ctrl_t *c, uint8_t reason)
{
    c->mode = MAMR_MODE_HALTED;
    c->halt_reason = reason;
    outputs_halt(c);
}

void mamr_ctrl_stop(mamr_ctrl_t *c)
{
    c->mode = MAMR_MODE_STOPPED;
    c->halt_reason = MAMR_HALT_REASON_NONE;
    outputs_halt(c);
}

void mamr_ctrl_excite(mamr_ctrl_t *c, uint32_t now_us)
{
    if (c->mode != MAMR_MODE_EXCITE) {
        forget_history(c); /* as START: a restarted pose stream is welcome */
        c->mode = MAMR_MODE_EXCITE;
        c->halt_reason = MAMR_HALT_REASON_NONE;
        c->last_rx_us = now_us; /* a stream of EXCITE frames alone never keeps it from SAFE */
    }
}

uint32_t mamr_ctrl_timeout_us(const mamr_params_t *p)
{
    return ms_to_us(p->v[MAMR_PARAM_TIMEOUT_MS]);
}

uint8_t mamr_ctrl_stream_late(const mamr_ctrl_t *c, const mamr_params_t *p, uint32_t now_us)
{
    return (uint32_t)(now_us - c->last_rx_us) > mamr_ctrl_timeout_us(p);
}

void mamr_ctrl_poll(mamr_ctrl_t *c, const mamr_params_t *p, uint32_t now_us)
{
    if (mamr_ctrl_driving(c) && mamr_ctrl_stream_late(c, p, now_us)) {
        c->mode = MAMR_MODE_SAFE;
        outputs_halt(c);
        c->halt_reason = MAMR_HALT_REASON_NONE;
    }
}

int8_t mamr_ctrl_algorithm1(int8_t prev, int16_t f_raw, int32_t on_raw, int32_t off_raw)
{
    int32_t off = off_raw < on_raw ? off_raw : on_raw;
    if (f_raw >= on_raw) {
        return 1;
    }
    if (f_raw <= -on_raw) {
        return -1;
    }
    if (prev > 0 && f_raw > off) {
        return 1;
    }
    if (prev < 0 && f_raw < -off) {
        return -1;
    }
    return 0;
}

int16_t mamr_ctrl_approach_drive(int32_t e_x_um, const mamr_params_t *p)
{
    /* mm keeps kp * e within int32: |e| <= 1e5 mm, kp <= 2e4 mN/m -> 2e9 < 2^31. */
    int32_t e_mm = mamr_clamp32(mamr_div1000(e_x_um), -100000, 100000);
    int32_t f = mamr_div1000(e_mm * p->v[MAMR_PARAM_KP_X_MN_PER_M]);
    int32_t fmax = p->v[MAMR_PARAM_DRIVE_MAX_MN];
    int32_t fmin = p->v[MAMR_PARAM_DRIVE_MIN_MN];
    if (fmin > fmax) {
        fmin = fmax; /* the saturation wins over the dead-zone offset */
    }
    if (e_x_um > 0 && f < fmin) {
        f = fmin;
    } else if (e_x_um < 0 && f > -fmin) {
        f = -fmin;
    }
    return mamr_sat16(mamr_clamp32(f, -fmax, fmax));
}

/* |lag| bound of the speed loop [um]: speed_gain (<= 1000 mN/mm) times it fits int32. */
#define MAMR_SPEED_LAG_MAX_UM INT32_C(2000000)

int16_t mamr_ctrl_sin_rough_q14(uint16_t bam)
{
    /* sin x ~ 4 x (pi - |x|) / pi^2 on (-pi, pi]: with x = z pi / 32768 that is
     * z (32768 - |z|) / 2^14 in Q14 (|error| < 0.056). |z| (32768 - |z|) <= 2^28: int32. */
    int16_t z = (int16_t)bam;
    uint16_t rest = (uint16_t)(32768u - (uint16_t)(z < 0 ? -(int32_t)z : z));
    return (int16_t)mamr_asr14((int32_t)z * (int32_t)rest);
}

/* The reference speed [mm/s] for the mode's force |f| (f > 0): |f| <= 32768 mN times
 * <= 200 mm/s/N fits int32. */
static int32_t speed_vref_mm_s(int32_t f, const mamr_params_t *p)
{
    int32_t above = f - p->v[MAMR_PARAM_VREF_DEAD_MN];
    return above > 0 ? mamr_div1000(above * p->v[MAMR_PARAM_VREF_MM_S_PER_N]) : 0;
}

/* The reference path [um] over dt_us at vref (dt_us <= the tracker's longest gap): vref <=
 * 6554 mm/s times dt <= 5e5 us < 2^32, and vref is at most 4000 mm/s with the forces'
 * parameter ranges (then < 2^31). */
static int32_t speed_path_um(int32_t vref_mm_s, uint32_t dt_us)
{
    return mamr_div1000((int32_t)((uint32_t)vref_mm_s * dt_us));
}

/* The reference path over dt_us for |f|, through the memo (NULL: none): the same number
 * either way. Two levels: the speed by the force and its parameters, the path by the
 * interval too, so a stream whose intervals jitter by a microsecond (a 120 Hz capture's
 * 8,333/8,334 us) pays one product and division a step, not two. */
static int32_t speed_ahead_memo(mamr_speed_memo_t *m, int32_t f, const mamr_params_t *p,
                                uint32_t dt_us)
{
    if (m == 0 || !MAMR_CTRL_SPEED_MEMO) {
        return speed_path_um(speed_vref_mm_s(f, p), dt_us);
    }
    if (!m->valid || m->f_mN != (int16_t)f || m->dead_mN != p->v[MAMR_PARAM_VREF_DEAD_MN] ||
        m->vref_per_N != p->v[MAMR_PARAM_VREF_MM_S_PER_N]) {
        m->valid = 1;
        m->f_mN = (int16_t)f; /* |f_mN| <= 32768: -32768 for 32768 keeps the key distinct */
        m->dead_mN = p->v[MAMR_PARAM_VREF_DEAD_MN];
        m->vref_per_N = p->v[MAMR_PARAM_VREF_MM_S_PER_N];
        m->vref_mm_s = speed_vref_mm_s(f, p);
        m->dt_us = dt_us;
        m->ahead_um = speed_path_um(m->vref_mm_s, dt_us);
    } else if (m->dt_us != dt_us) {
        m->dt_us = dt_us;
        m->ahead_um = speed_path_um(m->vref_mm_s, dt_us);
    }
    return m->ahead_um;
}

/* The speed loop's correction lag * gain / 1000 [mN], through the memo (NULL: none): the
 * integration computes it for the lag it keeps, and the next step's command takes the same
 * (and a hold keeps the lag, so the product too). */
static MAMR_NOINLINE int32_t speed_trim_miss(mamr_speed_memo_t *m, int32_t lag, int32_t gain)
{
    m->trim_valid = 1;
    m->trim_lag_um = lag;
    m->trim_gain = gain;
    m->trim_mN = mamr_div1000(lag * gain);
    return m->trim_mN;
}

static inline int32_t speed_trim_memo(mamr_speed_memo_t *m, int32_t lag, int32_t gain)
{
    if (m == 0 || !MAMR_CTRL_SPEED_MEMO) {
        return mamr_div1000(lag * gain);
    }
    if (!m->trim_valid || m->trim_lag_um != lag || m->trim_gain != gain) {
        return speed_trim_miss(m, lag, gain);
    }
    return m->trim_mN;
}

/* The speed loop's integration over one pose interval: lag += the reference path for |f_mN|
 * over dt_us (dt_us > MAMR_EST_MAX_GAP_US: hold) minus the path moved along the tracked heading
 * (cos_h, sin_h: its rough cosine and sine, mamr_ctrl_sin_rough_q14) in the drive's direction,
 * unless the correction is at its bound and the lag would grow (anti-windup). Nothing while
 * the loop is off (gain 0) or the mode has no force. */
static void speed_integrate(int32_t *lag_um, const mamr_params_t *p, int16_t f_mN,
                            int32_t dx_um, int32_t dy_um, uint32_t dt_us, int16_t cos_h,
                            int16_t sin_h, mamr_speed_memo_t *memo)
{
    int32_t gain = p->v[MAMR_PARAM_SPEED_GAIN_MN_PER_MM];
    if (gain == 0 || f_mN == 0 || dt_us > MAMR_EST_MAX_GAP_US) {
        return;
    }
    int32_t lag = *lag_um;
    int32_t ahead = speed_ahead_memo(memo, mamr_abs32(f_mN), p, dt_us);
    int32_t moved = mamr_mul_q14_small(dx_um, cos_h) + mamr_mul_q14_small(dy_um, sin_h);
    if (f_mN < 0) {
        moved = -moved;
    }
    int32_t next = mamr_clamp32(lag + ahead - moved, -MAMR_SPEED_LAG_MAX_UM,
                                MAMR_SPEED_LAG_MAX_UM);
    /* The memo keeps the accepted lag's correction for the output that follows. */
    if (mamr_abs32(speed_trim_memo(memo, next, gain)) <= p->v[MAMR_PARAM_SPEED_TRIM_MAX_MN] ||
        mamr_abs32(next) < mamr_abs32(lag)) {
        *lag_um = next;
    }
}

/* The force to command: the mode's force f_mN (its sign is the direction) plus the lag's
 * correction, bounded by speed_trim_max_mN; |F| <= MAMR_DRIVE_LIMIT_MN, same sign as f_mN. */
static int16_t speed_output(int32_t lag_um, const mamr_params_t *p, int16_t f_mN,
                            mamr_speed_memo_t *memo)
{
    int32_t gain = p->v[MAMR_PARAM_SPEED_GAIN_MN_PER_MM];
    if (gain == 0 || f_mN == 0) {
        return f_mN;
    }
    int32_t tmax = p->v[MAMR_PARAM_SPEED_TRIM_MAX_MN];
    int32_t out = mamr_abs32(f_mN) + mamr_clamp32(speed_trim_memo(memo, lag_um, gain), -tmax, tmax);
    out = mamr_clamp32(out, 0, MAMR_DRIVE_LIMIT_MN);
    return (int16_t)(f_mN < 0 ? -out : out);
}

int16_t mamr_ctrl_speed_loop(int32_t *lag_um, const mamr_params_t *p, int16_t f_mN,
                             int32_t dx_um, int32_t dy_um, uint32_t dt_us, uint16_t heading_bam)
{
    speed_integrate(lag_um, p, f_mN, dx_um, dy_um, dt_us,
                    mamr_ctrl_sin_rough_q14((uint16_t)(heading_bam + 16384u)),
                    mamr_ctrl_sin_rough_q14(heading_bam), 0);
    return speed_output(*lag_um, p, f_mN, 0);
}

/* The paper's frame change: rotate the world by -beta about the goal so that parking at
 * heading beta becomes parking along the x' axis with theta_d' = 0. */
static void goal_errors_rotated(const mamr_params_t *p, int16_t cb, int16_t sb, int32_t x_um,
                                int32_t y_um, mamr_ctrl_errors_t *err)
{
    int32_t dx = x_um - p->v[MAMR_PARAM_GOAL_X_UM]; /* |d| <= 2e8 < 2^30 */
    int32_t dy = y_um - p->v[MAMR_PARAM_GOAL_Y_UM];
    int32_t xg, yg;
    if (sb == 0 && (cb == MAMR_Q14_ONE || cb == -MAMR_Q14_ONE)) {
        /* beta = 0 or half a turn: mamr_mul_q14(a, +-2^14) is exactly +-a and (a, 0) is 0, so
         * the four products reduce to signs (~600 cycles less on the AVR, same result). */
        xg = cb > 0 ? dx : -dx;
        yg = cb > 0 ? dy : -dy;
    } else {
        xg = mamr_mul_q14(dx, cb) + mamr_mul_q14(dy, sb);
        yg = mamr_mul_q14(dy, cb) - mamr_mul_q14(dx, sb);
    }
    err->e_x_um = -xg;
    err->e_y_um = -yg;
}

void mamr_ctrl_goal_errors(const mamr_params_t *p, int32_t x_um, int32_t y_um, uint16_t yaw_bam,
                           mamr_ctrl_errors_t *err)
{
    uint16_t beta = (uint16_t)p->v[MAMR_PARAM_GOAL_BETA_BAM];
    goal_errors_rotated(p, mamr_cos_q14(beta), mamr_sin_q14(beta), x_um, y_um, err);
    err->e_theta_bam = mamr_bam_diff(beta, yaw_bam);
}

void mamr_ctrl_refresh_goal(mamr_ctrl_t *c, const mamr_params_t *p)
{
    uint16_t beta = (uint16_t)p->v[MAMR_PARAM_GOAL_BETA_BAM];
    if (!c->trig_valid || c->trig_beta_bam != beta) {
        c->cos_beta_q14 = mamr_cos_q14(beta);
        c->sin_beta_q14 = mamr_sin_q14(beta);
        c->trig_beta_bam = beta;
        c->trig_valid = 1;
    }
}

/* A position inside the pose limit (the rest of the acceptance is the head's). */
static uint8_t pose_in_range(const mamr_msg_pose_t *pose)
{
    return pose->x_um >= -MAMR_POSE_LIMIT_UM && pose->x_um <= MAMR_POSE_LIMIT_UM &&
           pose->y_um >= -MAMR_POSE_LIMIT_UM && pose->y_um <= MAMR_POSE_LIMIT_UM;
}

/* Track how long y and theta have stayed inside their bands; true once for dwell_ms. Timed on
 * the poses' capture clock, not HAL time: the decision then depends only on the pose stream,
 * so the AVR (micros() jitters by the loop) and the host build decide on the same frame. */
static uint8_t converged_for_dwell(mamr_ctrl_t *c, const mamr_params_t *p, uint32_t pose_t_us)
{
    uint8_t inside = mamr_abs32(c->err.e_y_um) <= p->v[MAMR_PARAM_TOL_Y_UM] &&
                     mamr_abs32(c->err.e_theta_bam) <= p->v[MAMR_PARAM_TOL_THETA_BAM];
    if (!inside) {
        c->converged = 0;
        return 0;
    }
    if (!c->converged) {
        c->converged = 1;
        c->converged_since_us = pose_t_us;
    }
    uint32_t dwell_us = ms_to_us(p->v[MAMR_PARAM_DWELL_MS]);
    return (uint32_t)(pose_t_us - c->converged_since_us) >= dwell_us;
}

int8_t mamr_ctrl_align_dir(int32_t e_x_um, const mamr_params_t *p)
{
    if (p->v[MAMR_PARAM_FREE_X]) {
        return p->v[MAMR_PARAM_ALIGN_DRIVE_MN] < 0 ? -1 : 1; /* the paper's: x is not ours */
    }
    return e_x_um >= 0 ? 1 : -1;
}

/* |e_y| and |e_theta| inside the parking tolerances << shift; |e_x| too when check_x and
 * x is not free. */
static uint8_t inside_park_tol(const mamr_ctrl_t *c, const mamr_params_t *p, uint8_t shift,
                               uint8_t check_x)
{
    return mamr_abs32(c->err.e_y_um) <= (p->v[MAMR_PARAM_PARK_TOL_Y_UM] << shift) &&
           mamr_abs32(c->err.e_theta_bam) <= (p->v[MAMR_PARAM_PARK_TOL_THETA_BAM] << shift) &&
           (!check_x || p->v[MAMR_PARAM_FREE_X] ||
            mamr_abs32(c->err.e_x_um) <= (p->v[MAMR_PARAM_TOL_X_UM] << shift));
}

/* ALIGN has passed the goal's x by more than align_turn_back_um along the goal axis (x not
 * free): it turns back towards the goal. A slow alignment (low roller resistance, a slow pose
 * stream: tens of seconds) then ends near the goal's x, not metres past it for a crawling x
 * approach to bring back. |e_x| < 2^28 (the pose limit): the negation fits int32. */
static uint8_t turned_back(const mamr_ctrl_t *c, const mamr_params_t *p)
{
    int32_t back = p->v[MAMR_PARAM_ALIGN_TURN_BACK_UM];
    int32_t past = c->dir > 0 ? -c->err.e_x_um : c->err.e_x_um;
    return back != 0 && !p->v[MAMR_PARAM_FREE_X] && past > back;
}

/* Mode transitions of the driving sequence (docs/controller.md). */
static void advance_sequence(mamr_ctrl_t *c, const mamr_params_t *p, uint32_t pose_t_us)
{
    switch (c->mode) {
    case MAMR_MODE_ALIGN:
        if (c->dir == 0) {
            c->dir = mamr_ctrl_align_dir(c->err.e_x_um, p);
        } else if (turned_back(c, p)) {
            c->dir = (int8_t)-c->dir;
        }
        if (converged_for_dwell(c, p, pose_t_us)) {
            c->mode = p->v[MAMR_PARAM_FREE_X] ? MAMR_MODE_PARKED : MAMR_MODE_APPROACH_X;
            c->anchor_valid = 0;
        }
        break;
    case MAMR_MODE_APPROACH_X:
        if (mamr_abs32(c->err.e_x_um) > p->v[MAMR_PARAM_TOL_X_UM]) {
            break;
        }
        /* At the goal's x: parked only if y and theta held; otherwise align again. */
        if (inside_park_tol(c, p, 0, 0)) {
            c->mode = MAMR_MODE_PARKED;
        } else if (c->attempts >= p->v[MAMR_PARAM_REALIGN_MAX]) {
            halt(c, MAMR_HALT_REASON_GAVE_UP);
        } else {
            c->attempts++;
            enter_align(c);
            c->dir = mamr_ctrl_align_dir(c->err.e_x_um, p);
        }
        break;
    case MAMR_MODE_PARKED:
        /* Twice the tolerances, so that capture noise never trips it. */
        if (!inside_park_tol(c, p, 1, 1)) {
            halt(c, MAMR_HALT_REASON_LEFT_PARK);
        }
        break;
    default:
        break;
    }
}

/* No-progress watchdog: true once the robot has been driven for stall_ms (capture clock)
 * without its centre moving stall_um (either axis) from where it last made progress. */
static uint8_t stalled(mamr_ctrl_t *c, const mamr_params_t *p, const mamr_msg_pose_t *pose)
{
    if (p->v[MAMR_PARAM_STALL_MS] == 0) {
        return 0;
    }
    int32_t moved = p->v[MAMR_PARAM_STALL_UM];
    if (!c->anchor_valid || mamr_abs32(pose->x_um - c->anchor_x_um) > moved ||
        mamr_abs32(pose->y_um - c->anchor_y_um) > moved) {
        c->anchor_valid = 1;
        c->anchor_t_us = pose->t_us;
        c->anchor_x_um = pose->x_um;
        c->anchor_y_um = pose->y_um;
        return 0;
    }
    return (uint32_t)(pose->t_us - c->anchor_t_us) >= ms_to_us(p->v[MAMR_PARAM_STALL_MS]);
}

/* Drive command of the current mode. */
static int16_t mode_drive(const mamr_ctrl_t *c, const mamr_params_t *p)
{
    if (c->mode == MAMR_MODE_ALIGN) {
        int32_t f = mamr_abs32(p->v[MAMR_PARAM_ALIGN_DRIVE_MN]);
        return (int16_t)(c->dir < 0 ? -f : f);
    }
    return c->mode == MAMR_MODE_APPROACH_X ? mamr_ctrl_approach_drive(c->err.e_x_um, p) : 0;
}

/* Actuator commands for the current mode; brake is the law's decision (+1 brake 1, -1
 * brake 2), already for the direction the drive pushes (no swapping here). */
static void set_outputs(mamr_ctrl_t *c, const mamr_params_t *p, int8_t brake)
{
    switch (c->mode) {
    case MAMR_MODE_ALIGN:
    case MAMR_MODE_APPROACH_X:
        c->brake1 = brake > 0;
        c->brake2 = brake < 0;
        break;
    case MAMR_MODE_PARKED:
        c->drive_mN = 0;
        c->brake1 = c->brake2 = (uint8_t)(p->v[MAMR_PARAM_PARKED_BRAKES] != 0);
        break;
    case MAMR_MODE_SAFE:
    case MAMR_MODE_STOPPED:
    case MAMR_MODE_HALTED:
        outputs_halt(c);
        break;
    case MAMR_MODE_EXCITE:
        break; /* the host's commands, applied by mamr_core.c after the step */
    default: /* IDLE: nothing moves before START */
        c->drive_mN = 0;
        c->brake1 = c->brake2 = 0;
        break;
    }
}

/* The interval the speed loop integrates over: the capture interval the last pose closed
 * (later), or UINT32_MAX (hold) after a gap, while a brake was on over it and for
 * speed_settle_ms after (a braked wheel takes the drive's force and slows the robot: the loop is
 * for the motor's losses; pushing harder against a brake would turn the robot faster than the
 * law assumes), unless the robot is stuck: no progress for a quarter of stall_ms (the
 * watchdog's anchor). Run by mamr_ctrl_speed_update: the brakes over the interval are
 * speed_braked, and the pose that closed it is last_t_us. */
static uint32_t speed_dt_us(mamr_ctrl_t *c, const mamr_params_t *p, const mamr_speed_later_t *later)
{
    uint32_t t_us = c->last_t_us;
    if (!later->had_pose) {
        c->speed_free_t_us = t_us;
        return UINT32_MAX;
    }
    if (c->anchor_valid && p->v[MAMR_PARAM_STALL_MS] != 0 &&
        (uint32_t)(t_us - c->anchor_t_us) >= (ms_to_us(p->v[MAMR_PARAM_STALL_MS]) >> 2)) {
        return later->dt_us; /* stuck, braked or not */
    }
    if (c->speed_braked) {
        c->speed_free_t_us = t_us;
        return UINT32_MAX;
    }
    if ((uint32_t)(t_us - c->speed_free_t_us) < ms_to_us(p->v[MAMR_PARAM_SPEED_SETTLE_MS])) {
        return UINT32_MAX;
    }
    return later->dt_us;
}

/* The tracker's known input over the interval this pose closes: the brakes as they were, only
 * while driving (a robot at rest with its brakes off, IDLE, may be pushed by hand). */
static int16_t est_coast_q8(const mamr_ctrl_t *c, const mamr_params_t *p)
{
    return (int16_t)(mamr_ctrl_driving(c) && !c->brake1 && !c->brake2
                         ? p->v[MAMR_PARAM_EST_COAST_Q8] : 256);
}

/* The yaw damper's rate (mamr_law_fuzzy.c): d(yaw)/dt of the raw poses through a first-order
 * low pass, r += (dyaw - r dt) / tau, time in ticks of 256 us (3,906 a second: the interval's
 * upper bytes, no shift) and tau = 512 ticks (0.131 s). Unlike the tracker's rate it assumes
 * nothing about a coasting turn. The differences telescope, so capture noise sigma leaves
 * about sigma / tau in it. 0 after a gap (have_pose = 0). Two 16x16 products (the AVR's MUL). */
#define MAMR_YAW_RATE_TAU_TICKS 512u
static int16_t yaw_rate_next(uint8_t have_pose, int16_t r, uint32_t dt_us, uint16_t yaw_bam,
                             uint16_t last_yaw_bam)
{
    if (!have_pose || dt_us == 0u || dt_us > MAMR_EST_MAX_GAP_US) {
        return 0;
    }
    /* dt <= 0.5 s: under 2^11 ticks; capped at tau (the filter then takes the mean rate). */
    uint16_t ticks = (uint16_t)(dt_us >> 8);
    if (ticks > MAMR_YAW_RATE_TAU_TICKS) {
        ticks = MAMR_YAW_RATE_TAU_TICKS;
    }
    int16_t d = mamr_bam_diff(yaw_bam, last_yaw_bam);
    d = d > 16383 ? 16383 : (d < -16383 ? -16383 : d);
    int16_t per_s = 3906;
    MAMR_OPAQUE16(d);
    MAMR_OPAQUE16(per_s);
    MAMR_OPAQUE16(ticks);
    MAMR_OPAQUE16(r);
    /* |d| * 3906 < 2^26 and |r| * ticks <= 2^15 * 2^9: the sum fits int32. */
    int32_t step = (int32_t)d * per_s - (int32_t)r * (int16_t)ticks;
    return (int16_t)mamr_clamp32((int32_t)r + (step >> 9), -32767, 32767);
}

/* This pose's rate; 0 while the damper is off, so the default step does not pay for it (the
 * step's cycles count on the pose -> brake path: it runs ahead while the frame's last bytes
 * arrive, mamr_core.c). Switched on, the rate starts from 0. */
static void yaw_rate_step(mamr_ctrl_t *c, const mamr_params_t *p, uint32_t t_us,
                          uint16_t yaw_bam)
{
    c->yaw_rate_bam_s = p->v[MAMR_PARAM_YAW_DAMP_BAM_S] == 0
                            ? 0
                            : yaw_rate_next(c->have_pose, c->yaw_rate_bam_s,
                                            (uint32_t)(t_us - c->last_t_us), yaw_bam,
                                            c->last_yaw_bam);
    c->last_yaw_bam = yaw_bam;
}

uint8_t mamr_ctrl_stream_stale(const mamr_ctrl_t *c, const mamr_params_t *p, uint32_t now_us)
{
    return c->have_pose && mamr_ctrl_stream_late(c, p, now_us);
}

uint8_t mamr_ctrl_pose_head(mamr_ctrl_t *c, const mamr_params_t *p, uint32_t t_us,
                            uint16_t yaw_bam, uint8_t valid, uint8_t stale)
{
    mamr_ctrl_catch_up(c, p); /* the last interval's integration, before this pose's inputs */
    if (stale) {
        c->have_pose = 0; /* stale stream: a restarted host may send any timestamp */
    }
    /* Tracked, and its timestamp increases (unless it is the first after a gap). */
    if (valid != 1 || (c->have_pose && (int32_t)(t_us - c->last_t_us) <= 0)) {
        return 0;
    }
    if (!c->have_pose) {
        mamr_est_reset(&c->est); /* a pose after a gap restarts the tracker */
    }
    mamr_est_update(&c->est, yaw_bam, (uint32_t)(t_us - c->last_t_us),
                    p->v[MAMR_PARAM_EST_ALPHA_Q8], p->v[MAMR_PARAM_EST_BETA_Q16],
                    est_coast_q8(c, p));
    yaw_rate_step(c, p, t_us, yaw_bam);
    c->err.de_theta_bam_s = mamr_sat16(-(int32_t)mamr_est_rate_bam_s(&c->est));
    c->err.e_theta_bam = mamr_bam_diff((uint16_t)p->v[MAMR_PARAM_GOAL_BETA_BAM],
                                       mamr_est_heading_bam(&c->est));
    return 1;
}

/* mamr_ctrl_pose_rest for a position already in range. */
static void pose_rest_in_range(mamr_ctrl_t *c, const mamr_params_t *p,
                               const mamr_msg_pose_t *pose, uint32_t now_us)
{
    mamr_ctrl_refresh_goal(c, p); /* a no-op unless beta changed without a refresh */
    goal_errors_rotated(p, c->cos_beta_q14, c->sin_beta_q14, pose->x_um, pose->y_um, &c->err);
    advance_sequence(c, p, pose->t_us);
    if (mamr_ctrl_driving(c) && stalled(c, p, pose)) {
        halt(c, MAMR_HALT_REASON_NO_PROGRESS);
    }
    c->drive_mN = mode_drive(c, p);
    mamr_law_in_t in = {c->err.e_x_um, c->err.e_y_um, c->err.e_theta_bam,
                        c->err.de_theta_bam_s, c->drive_mN,
                        (int8_t)(c->drive_mN < 0 || (c->drive_mN == 0 && c->dir < 0) ? -1 : 1),
                        (uint8_t)(p->v[MAMR_PARAM_FREE_X] != 0), c->yaw_rate_bam_s};
    mamr_law_out_t out;
    mamr_law_step(&c->law, p, &in, &out);
    c->err.law_out_raw = out.u_raw;
    /* The speed loop (mamr_ctrl_pose_finish) reads the brakes of the interval this pose
     * closes: kept before set_outputs switches them. */
    c->speed_braked = (uint8_t)(c->brake1 || c->brake2);
    c->law_drive_mN = out.drive_mN;
    c->drive_mN = out.drive_mN; /* the speed loop's trim follows in mamr_ctrl_pose_finish */
    set_outputs(c, p, out.brake);
    c->last_rx_us = now_us;
}

uint8_t mamr_ctrl_pose_rest(mamr_ctrl_t *c, const mamr_params_t *p, const mamr_msg_pose_t *pose,
                            uint32_t now_us)
{
    if (!pose_in_range(pose)) {
        return 0;
    }
    pose_rest_in_range(c, p, pose, now_us);
    return 1;
}

uint8_t mamr_ctrl_pose(mamr_ctrl_t *c, const mamr_params_t *p, const mamr_msg_pose_t *pose,
                       uint32_t now_us)
{
    uint8_t stale = mamr_ctrl_stream_stale(c, p, now_us);
    if (!pose_in_range(pose)) {
        if (stale) {
            c->have_pose = 0; /* as on every refusal */
        }
        return 0;
    }
    if (!mamr_ctrl_pose_head(c, p, pose->t_us, pose->yaw_bam, pose->valid, stale)) {
        return 0;
    }
    pose_rest_in_range(c, p, pose, now_us);
    return 1;
}

/* Above this heading rate [BAM/s] (2 deg/s) the robot is turning: a slow pivot, not stuck. */
#define MAMR_PIVOT_TURNING_BAM_S INT32_C(364)

/* The braked pivot's extra force: while a brake is on, the robot is not turning and it has made
 * no progress (the watchdog's anchor) for more than half of stall_ms, pivot_trim_mN_per_s per s
 * beyond that; nothing once it moves or turns or the brakes release (never held into free
 * driving, unlike the speed loop's lag). Half of stall_ms leaves the stucks the speed loop
 * frees alone. */
static int16_t pivot_trim(const mamr_ctrl_t *c, const mamr_params_t *p, int16_t f, uint32_t t_us)
{
    int32_t rate = p->v[MAMR_PARAM_PIVOT_TRIM_MN_PER_S];
    if (rate == 0 || f == 0 || !c->anchor_valid || !(c->brake1 || c->brake2)) {
        return f; /* the common case, before the ms -> us conversion */
    }
    uint32_t from_us = ms_to_us(p->v[MAMR_PARAM_STALL_MS]) >> 1;
    uint32_t stuck_us = (uint32_t)(t_us - c->anchor_t_us);
    if (from_us == 0 || stuck_us <= from_us ||
        mamr_abs32(c->err.de_theta_bam_s) > MAMR_PIVOT_TURNING_BAM_S) {
        return f;
    }
    /* ms beyond the half: under stall_ms / 2 <= 30000 (the watchdog halts at stall_ms, before
     * this runs), so times rate <= 20000 fits int32. */
    int32_t ms = mamr_div1000((int32_t)(stuck_us - from_us));
    int32_t out = mamr_clamp32(mamr_abs32(f) + mamr_div1000(ms * rate), 0, MAMR_DRIVE_LIMIT_MN);
    return (int16_t)(f < 0 ? -out : out);
}

/* Out of line: inlined into the core's dispatch (LTO), with its registers all taken, it cost
 * ~75 cycles more a pose and ~400 bytes more flash (benchmarks/control_step_cycles.py). */
MAMR_NOINLINE void mamr_ctrl_pose_finish(mamr_ctrl_t *c, const mamr_params_t *p,
                                         const mamr_msg_pose_t *pose)
{
    /* Same sign as the sequence's (mamr_law.h); the speed loop keeps it. It runs (and
     * integrates) in every mode, as the step always did; its force is the command only where
     * set_outputs left the law's drive standing (the driving modes but EXCITE, whose command
     * is the host's). The command takes the lag as the poses before this one left it; this
     * interval's integration waits for mamr_ctrl_catch_up (mamr_ctrl.h). */
    int16_t f = speed_output(c->speed_lag_um, p, c->law_drive_mN, &c->memo->speed);
    if (c->mode == MAMR_MODE_ALIGN || c->mode == MAMR_MODE_APPROACH_X) {
        c->drive_mN = pivot_trim(c, p, f, pose->t_us);
    }
    mamr_speed_later_t *later = &c->memo->later;
    later->pending = 1;
    later->had_pose = c->have_pose;
    later->dt_us = (uint32_t)(pose->t_us - c->last_t_us);
    later->dx_um = pose->x_um - c->last_x_um;
    later->dy_um = pose->y_um - c->last_y_um;
    c->have_pose = 1;
    c->last_t_us = pose->t_us;
    c->last_x_um = pose->x_um;
    c->last_y_um = pose->y_um;
}

MAMR_NOINLINE void mamr_ctrl_speed_update(mamr_ctrl_t *c, const mamr_params_t *p)
{
    mamr_speed_later_t *later = &c->memo->later;
    later->pending = 0;
    /* The rough sine (a few % of the speed) keeps the ~800-cycle polynomial away. */
    uint16_t heading = mamr_est_heading_bam(&c->est);
    speed_integrate(&c->speed_lag_um, p, c->law_drive_mN, later->dx_um, later->dy_um,
                    speed_dt_us(c, p, later),
                    mamr_ctrl_sin_rough_q14((uint16_t)(heading + 16384u)),
                    mamr_ctrl_sin_rough_q14(heading), &c->memo->speed);
}
