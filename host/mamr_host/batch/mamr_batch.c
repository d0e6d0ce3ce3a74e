/* Batch closed loops for the host: N firmware cores, N mocap models and N robots stepped
 * together on simulated time (mamr_host.batch.engine drives it through ctypes).
 *
 * Host-only. The firmware is the unchanged core in its own host library (the one SilEngine
 * loads, or a candidate spec's), reached only through its public API by function pointers
 * (mb_core_api_t), exactly as mamr_host.sil.engines.SilEngine drives it: every mocap frame
 * becomes a POSE frame encoded by the core's own encoder, fed to mamr_core_rx at its arrival
 * time, the answer drained with mamr_core_tx, then mamr_core_poll, mamr_core_outputs and
 * mamr_core_mode. This file is compiled without the core, so any core library works with it.
 *
 * The sensor (mamr_host/dynamics/sensor.py, here) and the equations of motion
 * (mamr_batch_dynamics.c) are the Python definitions written out operation for operation in
 * the same order, so every double comes out bit for bit the same;
 * tests/host/test_batch_dynamics.py checks that on every preset, and
 * tests/host/test_batch_equality.py that whole closed loops equal closed_loop.run row for row
 * on every scenario. A change to the Python model must be made here too: those tests fail
 * until it is. Build flags forbid contraction into FMA (-ffp-contract=off). */#include <math.h>
#include <stdint.h>
#include <string.h>

#include "numpy/random/bitgen.h" /* numpy's C interface to its bit generators */

#include "mamr_batch_dynamics.h"
#include "mamr_core.h"
#include "mamr_frame.h"
#include "mamr_protocol.h"

#define MB_QUEUE 512     /* mocap frames in flight (latency x rate), per robot */
#define MB_TX_CAP 4096   /* bytes drained per rx, as SilEngine (HostCore.tx's cap) */
#define MB_PI 3.14159265358979323846 /* math.pi: the same double */

/* Python's max(a, b) / min(a, b): the first argument wins ties (matters for -0.0 only). */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

/* --- sensor.py and the SIL engine's wire conversions ------------------------------------ */

/* numpy's own distributions (numpy/random/lib/libnpyrandom.a, linked in): the functions
 * Generator.random() and Generator.normal() call, so each experiment's Generator gives the
 * stream MocapSensor draws from it. Declared here because distributions.h needs Python.h. */
double random_standard_uniform(bitgen_t *bitgen_state);
double random_normal(bitgen_t *bitgen_state, double loc, double scale);

typedef struct {
    double period, latency, sigma_xy, sigma_theta, p_leave, p_enter;
    bitgen_t *bitgen; /* the experiment's Generator's bit generator; NULL: a noiseless,
                         lossless mocap, whose draws could not change a frame */
} mb_mocap_t;

typedef struct {
    double t, x, y, th, arrival;
    int64_t valid;
} mb_frame_t;

typedef struct {
    int64_t next_frame, have_last, dropping, head, count;
    double last_t, last_pose[3];
    mb_frame_t queue[MB_QUEUE];
} mb_sensor_t;

static double wrap_angle(double a) {
    double w = remainder(a, 2.0 * MB_PI);
    return w == -MB_PI ? MB_PI : w;
}

static int capture(const mb_mocap_t *mp, mb_sensor_t *ss, double tc, const double pose[3]) {
    if (ss->count >= MB_QUEUE) return MB_ERR_QUEUE;
    double n0 = 0.0, n1 = 0.0, n2 = 0.0;
    if (mp->bitgen) {
        /* MocapSensor._capture: rng.random() for the dropout chain, then rng.normal(size=3) */
        double flip = random_standard_uniform(mp->bitgen);
        ss->dropping = ss->dropping ? flip >= mp->p_leave : flip < mp->p_enter;
        n0 = random_normal(mp->bitgen, 0.0, 1.0);
        n1 = random_normal(mp->bitgen, 0.0, 1.0);
        n2 = random_normal(mp->bitgen, 0.0, 1.0);
    }
    mb_frame_t *f = &ss->queue[(ss->head + ss->count) % MB_QUEUE];
    ss->count++;
    f->t = tc;
    f->arrival = tc + mp->latency;
    if (ss->dropping) {
        f->x = f->y = f->th = 0.0;
        f->valid = 0;
        return MB_OK;
    }
    f->x = pose[0] + mp->sigma_xy * n0;
    f->y = pose[1] + mp->sigma_xy * n1;
    f->th = wrap_angle(pose[2] + mp->sigma_theta * n2);
    f->valid = 1;
    return MB_OK;
}

/* MocapSensor.update up to the point of handing frames out (they stay queued). */
static int sensor_update(const mb_mocap_t *mp, mb_sensor_t *ss, double t, const double pose[3]) {
    double pt = ss->have_last ? ss->last_t : t;
    const double *pp = ss->have_last ? ss->last_pose : pose;
    double prev[3] = {pp[0], pp[1], pp[2]};
    while ((double)ss->next_frame * mp->period <= t + 1e-12) {
        double tc = (double)ss->next_frame * mp->period;
        if (tc >= pt - 1e-12) {
            double sfrac = t <= pt ? 0.0 : py_min(1.0, py_max(0.0, (tc - pt) / (t - pt)));
            double at[3];
            for (int i = 0; i < 3; i++) at[i] = prev[i] + sfrac * (pose[i] - prev[i]);
            int err = capture(mp, ss, tc, at);
            if (err) return err;
        }
        ss->next_frame++;
    }
    ss->have_last = 1;
    ss->last_t = t;
    for (int i = 0; i < 3; i++) ss->last_pose[i] = pose[i];
    return MB_OK;
}

static int64_t to_um(double m) { return (int64_t)nearbyint(m * 1e6); }

static void put_le(uint8_t *p, uint32_t v, int n) {
    for (int i = 0; i < n; i++) p[i] = (uint8_t)(v >> (8 * i));
}

/* engines.pose_fields + protocol.encode_frame("POSE", seq, ...): the wire bytes of a frame */
typedef uint16_t (*mb_frame_encode_fn)(uint8_t *out, uint16_t cap, uint8_t id, uint16_t seq,
                                       const uint8_t *body, uint8_t body_len);

uint16_t mb_encode_pose(mb_frame_encode_fn encode, uint8_t *out, uint16_t cap, uint16_t seq,
                        double t, double x, double y, double th, int64_t valid) {
    int ok = valid && isfinite(x) && isfinite(y) && isfinite(th);
    int64_t x_um = 0, y_um = 0, yaw = 0;
    if (ok) {
        x_um = to_um(x);
        y_um = to_um(y);
    }
    if (!(-MAMR_POSE_LIMIT_UM <= x_um && x_um <= MAMR_POSE_LIMIT_UM && -MAMR_POSE_LIMIT_UM <= y_um
          && y_um <= MAMR_POSE_LIMIT_UM)) {
        ok = 0;
        x_um = y_um = 0;
    }
    if (ok) {
        int64_t b = (int64_t)nearbyint(th / (2.0 * MB_PI) * 65536.0) % 65536;
        yaw = b < 0 ? b + 65536 : b;
    }
    uint8_t body[MAMR_MSG_POSE_LEN];
    memset(body, 0, sizeof body);
    put_le(body + MAMR_POSE_T_US_OFS, (uint32_t)(to_um(t) & 0xFFFFFFFF), 4);
    put_le(body + MAMR_POSE_X_UM_OFS, (uint32_t)(int32_t)x_um, 4);
    put_le(body + MAMR_POSE_Y_UM_OFS, (uint32_t)(int32_t)y_um, 4);
    put_le(body + MAMR_POSE_YAW_BAM_OFS, (uint32_t)yaw, 2);
    body[MAMR_POSE_VALID_OFS] = ok ? 1u : 0u;
    return encode(out, cap, MAMR_MSG_POSE, seq, body, MAMR_MSG_POSE_LEN);
}

/* --- one experiment of the batch ------------------------------------------------------- */

/* The core library's public entry points (mamr_core.h, mamr_frame.h), filled in by the caller
 * from the library it loaded. */
typedef struct {
    void (*rx)(mamr_core_t *self, const uint8_t *bytes, uint16_t n, uint32_t now_us);
    void (*poll)(mamr_core_t *self, uint32_t now_us);
    uint16_t (*tx)(mamr_core_t *self, uint8_t *out, uint16_t cap);
    void (*outputs)(const mamr_core_t *self, mamr_outputs_t *out);
    uint8_t (*mode)(const mamr_core_t *self);
    uint16_t (*frame_encode)(uint8_t *out, uint16_t cap, uint8_t id, uint16_t seq,
                             const uint8_t *body, uint8_t body_len);
} mb_core_api_t;

typedef struct {
    /* inputs */
    mb_robot_t robot;
    mb_mocap_t mocap;
    const mb_core_api_t *api; /* the core library's entry points */
    void *core;          /* mamr_core_t, configured and STARTed by the caller */
    int64_t seq;         /* seq of the next frame to the core */
    int64_t n;           /* control periods: rows 0..n */
    double period;       /* s, = mocap.period (the loop runs at the frame rate) */
    /* rows 0..n, as closed_loop.run records them (the caller computes the summary) */
    double *row_x, *row_y, *row_th, *row_drive; /* m, m, rad, N */
    uint8_t *row_mode, *row_b1, *row_b2;        /* MODE number, 0/1, 0/1 */
    /* state */
    mb_state_t state;
    mb_sensor_t sensor;
    /* results */
    int64_t error;        /* MB_ERR_* of the tick that failed, 0 = none */
    int64_t last_tel_k;   /* row whose POSE brought the last TELEMETRY back, -1 = none */
    int64_t last_tel_len; /* bytes of that frame (encoded, with its delimiter) */
    uint8_t *last_tel;    /* where it is kept (caller's buffer of last_tel_cap bytes: the last
                             TELEMETRY or TELEMETRY_COMPACT in the first half, the last full
                             TELEMETRY, whose tail a compact one stands on, in the second) */
    int64_t last_tel_cap;
    int64_t last_full_len; /* bytes of that full TELEMETRY (0 = none yet) */
} mb_exp_t;

size_t mb_exp_size(void) { return sizeof(mb_exp_t); }
size_t mb_state_size(void) { return sizeof(mb_state_t); }

/* Drain what the core sends, as SilEngine does after every frame it writes, keeping the last
 * TELEMETRY frame whole: frames end with the delimiter, and a frame's id is the byte after its
 * COBS code byte (ids are never 0, so the first COBS block always carries it). */
static void drain(mb_exp_t *e, mamr_core_t *core, int64_t k) {
    uint8_t buf[MB_TX_CAP];
    uint16_t n = e->api->tx(core, buf, MB_TX_CAP);
    const uint8_t *start = buf, *end = buf + n;
    while (start < end) {
        const uint8_t *delim = memchr(start, MAMR_FRAME_DELIMITER, (size_t)(end - start));
        if (!delim) break;
        size_t len = (size_t)(delim + 1 - start);
        size_t half = (size_t)e->last_tel_cap / 2u;
        uint8_t id = len >= 3 ? start[1] : 0u;
        if ((id == MAMR_MSG_TELEMETRY || id == MAMR_MSG_TELEMETRY_COMPACT) && len <= half) {
            memcpy(e->last_tel, start, len);
            e->last_tel_len = (int64_t)len;
            e->last_tel_k = k;
            if (id == MAMR_MSG_TELEMETRY) {
                memcpy(e->last_tel + half, start, len);
                e->last_full_len = (int64_t)len;
            }
        }
        start = delim + 1;
    }
}

/* One control period of one experiment: closed_loop.run's loop body. */
static int tick(mb_exp_t *e, int64_t k) {
    mamr_core_t *core = (mamr_core_t *)e->core;
    const mb_core_api_t *api = e->api;
    mb_state_t *s = &e->state;
    double t = (double)k * e->period;
    uint32_t now_us = (uint32_t)(to_um(t) & 0xFFFFFFFF);
    double pose[3] = {s->x, s->y, s->th};
    int err = sensor_update(&e->mocap, &e->sensor, t, pose);
    if (err) return err;
    mb_sensor_t *ss = &e->sensor;
    while (ss->count > 0 && ss->queue[ss->head].arrival <= t + 1e-12) {
        mb_frame_t *f = &ss->queue[ss->head];
        uint8_t frame[MAMR_FRAME_MAX_ENCODED + 1];
        uint16_t len = mb_encode_pose(api->frame_encode, frame, sizeof frame, (uint16_t)e->seq,
                                      f->t, f->x, f->y, f->th, f->valid);
        e->seq = (e->seq + 1) & 0xFFFF;
        api->rx(core, frame, len, now_us);
        drain(e, core, k);
        ss->head = (ss->head + 1) % MB_QUEUE;
        ss->count--;
    }
    api->poll(core, now_us);
    mamr_outputs_t o;
    api->outputs(core, &o);
    uint8_t mode = api->mode(core);
    double drive = (double)o.drive_mN / 1000.0;
    e->row_x[k] = s->x;
    e->row_y[k] = s->y;
    e->row_th[k] = s->th;
    e->row_drive[k] = drive;
    e->row_mode[k] = mode;
    e->row_b1[k] = o.brake1;
    e->row_b2[k] = o.brake2;
    if (k < e->n) return mb_step(&e->robot, s, o.brake1, o.brake2, drive, e->period);
    return MB_OK;
}

/* Run periods [k0, k1) of every experiment (each stops after its row n); an experiment that
 * fails keeps its error code and stops. Returns how many experiments failed. */
int64_t mb_run(mb_exp_t *exps, int64_t count, int64_t k0, int64_t k1) {
    int64_t failed = 0;
    for (int64_t k = k0; k < k1; k++) {
        for (int64_t i = 0; i < count; i++) {
            mb_exp_t *e = &exps[i];
            if (e->error || k > e->n) continue;
            int err = tick(e, k);
            if (err) e->error = err;
        }
    }
    for (int64_t i = 0; i < count; i++) failed += exps[i].error != 0;
    return failed;
}
