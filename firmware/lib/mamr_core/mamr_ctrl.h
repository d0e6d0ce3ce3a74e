/* The parking controller: pose validation, goal-frame errors, the heading tracker
 * (mamr_est.h), the turn-command law (mamr_law.h: fuzzy lookup + Algorithm 1), the
 * ALIGN -> APPROACH_X -> PARKED sequence with its drive direction, re-alignment and HALTED
 * end state, the no-progress watchdog and the safety rules. Integer-only; time is passed in
 * by the caller. docs/controller.md explains the design. */
#ifndef MAMR_CTRL_H
#define MAMR_CTRL_H

#include <stdint.h>

#include "mamr_est.h"
#include "mamr_law.h"
#include "mamr_params.h"
#include "mamr_protocol.h"

/* What one control step computed (reported in TELEMETRY). */
typedef struct {
    int32_t e_x_um;         /* x error in the goal frame, x_d' - x' [um] */
    int32_t e_y_um;         /* y error in the goal frame, y_d' - y' [um] */
    int16_t e_theta_bam;    /* beta - yaw, wrapped [BAM] */
    int16_t de_theta_bam_s; /* estimated d(e_theta)/dt = -yaw rate [BAM/s] */
    int16_t law_out_raw;    /* law output (fuzzy F: MAMR_LUT_OUT_SCALE per unit; SMC: BAM) */
} mamr_ctrl_errors_t;

/* Largest drive force the controller commands [mN] (the drive parameters' range). */
#define MAMR_DRIVE_LIMIT_MN 20000

/* The speed loop's reference speed and path over one pose interval, the last ones computed,
 * by every input they are functions of (mamr_ctrl_pose_finish): while the mode's force holds,
 * the speed is the same number, and while the pose rate holds too, the path: two divisions
 * and two products saved, or one of each when only the interval changed. */
typedef struct {
    uint8_t valid;
    int16_t f_mN;         /* |the mode's force| */
    uint32_t dt_us;       /* the interval */
    int32_t dead_mN;      /* vref_dead_mN */
    int32_t vref_per_N;   /* vref_mm_s_per_N */
    int32_t vref_mm_s;    /* the reference speed for f_mN */
    int32_t ahead_um;     /* the reference path over dt_us */
    uint8_t trim_valid;   /* 1 = the three below belong together */
    int32_t trim_lag_um;  /* the lag */
    int32_t trim_gain;    /* speed_gain_mN_per_mm */
    int32_t trim_mN;      /* the correction lag * gain / 1000 */
} mamr_speed_memo_t;

/* The interval the last step closed, which the speed loop integrates later
 * (mamr_ctrl_catch_up): what mamr_ctrl_pose_finish overwrites of it. The rest (the step's
 * force, the tracked heading, the watchdog's anchor, the brakes over the interval) stays in
 * the controller until the next step's head, which catches up first. */
typedef struct {
    uint8_t pending;  /* 1 = not integrated yet */
    uint8_t had_pose; /* the step found a previous pose (else no interval) */
    uint32_t dt_us;   /* capture time since the previous pose [us] */
    int32_t dx_um;    /* the position's change since [um, world] */
    int32_t dy_um;
} mamr_speed_later_t;

/* The controller's memos: results of pure functions kept with the inputs they came from, so
 * they never change what the controller computes, only when. Outside mamr_ctrl_t (which points
 * to them): a copy of the controller (the core's speculative step, mamr_core.c) shares them
 * and stays small. */
typedef struct {
    mamr_speed_memo_t speed;  /* the speed loop's last reference path */
    /* Not a memo: work the live controller's last step left, shared by the core's two
     * controller buffers because at most one has any (the work ahead copies the controller
     * only once it is done, mamr_core.c). */
    mamr_speed_later_t later;
} mamr_ctrl_memo_t;

/* Controller state. Zeroed by mamr_ctrl_init; no hidden globals. */
typedef struct {
    /* Actuator commands, valid in every mode. */
    int16_t drive_mN;       /* drive force command [mN], + pushes the robot forward (+x_r) */
    uint8_t brake1;         /* 1 = brake 1 (+y_r side, left) energised */
    uint8_t brake2;         /* 1 = brake 2 (-y_r side, right) energised */
    uint8_t mode;           /* MAMR_MODE_* */
    uint8_t halt_reason;    /* MAMR_HALT_REASON_*: why mode is HALTED */
    uint8_t attempts;       /* re-alignments since START */
    int8_t dir;             /* drive direction of this ALIGN: +1 forward, -1 backward, 0 unset */
    mamr_law_t law;         /* the turn-command law's memory */
    mamr_est_t est;         /* heading tracker */
    mamr_ctrl_memo_t *memo; /* its memos (mamr_ctrl_init) */
    uint8_t have_pose;      /* 1 = last_* below describe an accepted pose */
    uint8_t converged;      /* 1 = y and theta inside their bands since converged_since_us */
    uint32_t converged_since_us; /* capture time of the pose convergence began [us, host clock] */
    uint32_t last_rx_us;    /* HAL time of the last accepted pose, or of START [us] */
    uint32_t last_t_us;     /* capture time of the last accepted pose [us, host clock] */
    int32_t last_x_um;      /* position of the last accepted pose [um, world] */
    int32_t last_y_um;      /* [um, world] */
    uint16_t last_yaw_bam;  /* measured yaw of the last accepted pose [BAM] */
    int16_t yaw_rate_bam_s; /* the yaw damper's rate: the raw poses', low-passed [BAM/s] */
    /* Drive speed loop: how far the robot lags the path it would have covered at the
     * reference speed since START [um, along its heading; clamped by the trim bound]. */
    int32_t speed_lag_um;
    uint32_t speed_free_t_us; /* capture time since which both brakes have been released [us] */
    uint8_t speed_braked;   /* 1 = a brake was on over the interval this step closes */
    int16_t law_drive_mN;   /* this step's drive before the speed loop's trim [mN] */
    /* No-progress watchdog: where the robot was when it last made progress. */
    uint8_t anchor_valid;   /* 0 = the next driving step sets the anchor */
    uint32_t anchor_t_us;   /* capture time of the anchor pose [us] */
    int32_t anchor_x_um;    /* [um, world] */
    int32_t anchor_y_um;    /* [um, world] */
    mamr_ctrl_errors_t err; /* what the last step computed */
    /* cos and sin of the goal heading, recomputed only when it changes (~1,600 cycles). */
    uint8_t trig_valid;     /* 1 = the two values below belong to trig_beta_bam */
    uint16_t trig_beta_bam; /* goal heading beta they were computed for [BAM] */
    int16_t cos_beta_q14;   /* cos(beta) [Q14] */
    int16_t sin_beta_q14;   /* sin(beta) [Q14] */
} mamr_ctrl_t;

/* Reset state: IDLE, outputs off; memo (cleared here) is where its memos live. */
void mamr_ctrl_init(mamr_ctrl_t *c, mamr_ctrl_memo_t *memo);

/* Arm (START): ALIGN with fresh history; the pose timeout starts counting at now_us. */
void mamr_ctrl_start(mamr_ctrl_t *c, uint32_t now_us);

/* STOP: drive off, both brakes on, mode STOPPED. */
void mamr_ctrl_stop(mamr_ctrl_t *c);

/* EXCITE (open loop, the host's commands, set by mamr_core.c at each step): from any mode but
 * ALIGN/APPROACH_X. When it was not in EXCITE already, the pose history is forgotten (as by
 * START) and the pose timeout runs from now_us. Outputs are kept until the next accepted pose. */
void mamr_ctrl_excite(mamr_ctrl_t *c, uint32_t now_us);

/* True while the robot is being driven (ALIGN, APPROACH_X, EXCITE). Inline: the pose timeout
 * asks it for every received byte. */
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline uint8_t mamr_ctrl_driving(const mamr_ctrl_t *c)
{
    uint8_t m = c->mode;
    return m == MAMR_MODE_ALIGN || m == MAMR_MODE_APPROACH_X || m == MAMR_MODE_EXCITE;
}

/* Time passes: SAFE if driving and no valid pose for timeout_ms. */
void mamr_ctrl_poll(mamr_ctrl_t *c, const mamr_params_t *p, uint32_t now_us);

/* True if the last accepted pose (or START) is older than timeout_ms at now_us: what both
 * mamr_ctrl_poll (while driving) and mamr_ctrl_stream_stale (once a pose was accepted) test. */
uint8_t mamr_ctrl_stream_late(const mamr_ctrl_t *c, const mamr_params_t *p, uint32_t now_us);

/* timeout_ms in us: mamr_ctrl_stream_late is (uint32_t)(now_us - c->last_rx_us) > this. */
uint32_t mamr_ctrl_timeout_us(const mamr_params_t *p);

/* True if a pose arriving at now_us finds the stream stale: the last accepted one (or START)
 * older than timeout_ms. mamr_ctrl_pose then forgets the pose history first (a restarted host
 * may send any timestamp); the only way the HAL time enters its result but for last_rx_us. */
uint8_t mamr_ctrl_stream_stale(const mamr_ctrl_t *c, const mamr_params_t *p, uint32_t now_us);

/* One pose, in two calls. mamr_ctrl_pose returns 1 if the pose was accepted and a control
 * step ran, 0 if it was rejected (state kept). On 1 the mode and the brakes are decided (the
 * caller may switch the brakes at once); mamr_ctrl_pose_finish must follow with the same pose
 * before the next one: it adds the speed loop's trim to the drive and keeps the pose as the
 * previous one. Nothing the brakes depend on is left to the second call. */
uint8_t mamr_ctrl_pose(mamr_ctrl_t *c, const mamr_params_t *p, const mamr_msg_pose_t *pose,
                       uint32_t now_us);

void mamr_ctrl_pose_finish(mamr_ctrl_t *c, const mamr_params_t *p, const mamr_msg_pose_t *pose);

/* mamr_ctrl_pose's first call in two parts, for a caller that works ahead while a POSE frame
 * arrives (mamr_core.c): mamr_ctrl_pose(c, p, pose, now_us) is, on the same state,
 *   stale = mamr_ctrl_stream_stale(c, p, now_us);
 *   head = mamr_ctrl_pose_head(c, p, pose->t_us, pose->yaw_bam, pose->valid, stale);
 *   head ? mamr_ctrl_pose_rest(c, p, pose, now_us) : 0
 * but for a pose out of range that passes the head: mamr_ctrl_pose refuses it before the
 * head's work (the caller then has to run mamr_ctrl_pose on the state from before the head).
 * The head reads only the pose's capture time, yaw and valid flag (they arrive first): the
 * stream-timeout reset, the time checks and the heading tracker; 0 if the pose is refused on
 * those (the state is then what mamr_ctrl_pose leaves on a refusal). The rest reads the
 * position: 0 if it is out of range, else the step up to the brakes. */
uint8_t mamr_ctrl_pose_head(mamr_ctrl_t *c, const mamr_params_t *p, uint32_t t_us,
                            uint16_t yaw_bam, uint8_t valid, uint8_t stale);
uint8_t mamr_ctrl_pose_rest(mamr_ctrl_t *c, const mamr_params_t *p, const mamr_msg_pose_t *pose,
                            uint32_t now_us);

/* Algorithm 1 with a threshold band: new brake state (+1, 0, -1) from F and the previous
 * state. |F| >= on engages; an engaged side holds while |F| > off (off >= on: no hysteresis). */
int8_t mamr_ctrl_algorithm1(int8_t prev, int16_t f_raw, int32_t on_raw, int32_t off_raw);

/* ALIGN's drive direction from the goal-frame x error: towards the goal along its axis
 * (+1 forward when it lies ahead, e_x >= 0), or the sign of align_drive_mN with free_x. */
int8_t mamr_ctrl_align_dir(int32_t e_x_um, const mamr_params_t *p);

/* The drive speed loop over one interval, as a pure function: lag integrates the reference
 * speed (from |f_mN|, the nominal motor) minus the speed measured along the tracked heading
 * between the poses dx_um, dy_um and dt_us apart (dt_us > MAMR_EST_MAX_GAP_US: hold); returns
 * the mode's force f_mN (its sign is the direction) plus speed_gain * the new lag, same sign as
 * f_mN (or 0), |F| <= MAMR_DRIVE_LIMIT_MN. The controller runs the same two halves the other
 * way round: a step commands with the lag so far and integrates after its reply. */
int16_t mamr_ctrl_speed_loop(int32_t *lag_um, const mamr_params_t *p, int16_t f_mN,
                             int32_t dx_um, int32_t dy_um, uint32_t dt_us, uint16_t heading_bam);

/* The speed loop's integration of the interval the last accepted pose closed (lag += the
 * reference path minus the path moved), which mamr_ctrl_pose_finish leaves pending: the step's
 * command takes the lag as the poses before it left it, so the integration (~1,000 AVR cycles)
 * need not run between a pose and its TELEMETRY. It must run before anything that reads or
 * changes what it reads: the next step (mamr_ctrl_pose_head runs it first) and every frame
 * (a parameter write, START); mamr_core.c runs it in mamr_core_idle (the firmware's loop,
 * after the reply), before each frame is handled and before the work ahead copies the
 * controller. Nothing else between two steps changes its inputs (a timeout's SAFE and a
 * fault's stop only switch the outputs and the mode), so when it runs never changes what it
 * computes. */
void mamr_ctrl_speed_update(mamr_ctrl_t *c, const mamr_params_t *p);
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline void mamr_ctrl_catch_up(mamr_ctrl_t *c, const mamr_params_t *p)
{
    if (c->memo->later.pending) {
        mamr_ctrl_speed_update(c, p);
    }
}

/* Rough sine of a binary angle in Q14 (parabola, |error| < 0.056): the speed loop's
 * projection on the heading, where a few % do not matter and cycles do. */
int16_t mamr_ctrl_sin_rough_q14(uint16_t bam);

/* APPROACH_X drive: kp * e_x saturated to +-max, at least +-min (dead zone) when e_x != 0. */
int16_t mamr_ctrl_approach_drive(int32_t e_x_um, const mamr_params_t *p);

/* The parameters may have changed: recompute what the controller caches from them (cos and
 * sin of the goal heading, ~1,600 cycles on the AVR), so the next control step does not. */
void mamr_ctrl_refresh_goal(mamr_ctrl_t *c, const mamr_params_t *p);

/* Goal-frame errors of a pose (rotation by -beta about the goal). */
void mamr_ctrl_goal_errors(const mamr_params_t *p, int32_t x_um, int32_t y_um, uint16_t yaw_bam,
                           mamr_ctrl_errors_t *err);

#endif /* MAMR_CTRL_H */
