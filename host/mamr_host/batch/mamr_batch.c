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
 * The sensor (mamr_host/dynamics/sensor.py) and the equations of motion
 * (mamr_host/dynamics/{model,friction,actuators}.py) are the Python definitions written out
 * operation for operation in the same order, so every double comes out bit for bit the same;
 * tests/host/test_batch_dynamics.py checks that on every preset and scenario, and
 * tests/host/test_batch_equality.py that whole closed loops equal closed_loop.run row for row.
 * A change to the Python model must be made here too: those tests fail until it is.
 * Build flags forbid contraction into FMA (-ffp-contract=off), which would change roundings. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "numpy/random/bitgen.h" /* numpy's C interface to its bit generators */

#include "mamr_core.h"
#include "mamr_frame.h"
#include "mamr_protocol.h"

#define MB_MAX_EDGES 32  /* brake command edges still in their dead time, per robot */
#define MB_QUEUE 512     /* mocap frames in flight (latency x rate), per robot */
#define MB_MODES 64      /* mode numbers tracked by the summary */
#define MB_TX_CAP 4096   /* bytes drained per rx, as SilEngine (HostCore.tx's cap) */

enum { MB_OK = 0, MB_ERR_EDGES = 1, MB_ERR_QUEUE = 2, MB_ERR_NONFINITE = 4,
       MB_ERR_MODE = 5 };

#define MB_PI 3.14159265358979323846 /* math.pi: the same double */

static const double TIME_EPS = 1e-9;   /* actuators._TIME_EPS */
static const double STUCK_SLIP = 1e-12; /* model._STUCK_SLIP */

/* --- robot parameters and state (all doubles or int64: no padding surprises in ctypes) ---- */

typedef struct {
    double m, ib, alpha, y1, y2, x_drive, cap1, cap2, roller, static_ratio;
    double dc, force_max, damping, stiction; /* dc: 1 = DCMotorDrive, 0 = IdealDrive */
    double delay_on, delay_off, tau_on, tau_off;
    double substep;
} mb_robot_t;

typedef struct {
    double t_eff;
    int64_t i, value;
} mb_edge_t;

typedef struct {
    double x, y, th, u, r, t;
    int64_t stuck[2], command[2], target[2];
    double engagement[2];
    int64_t n_pending;
    mb_edge_t pending[MB_MAX_EDGES];
} mb_state_t;

/* --- actuators.py ----------------------------------------------------------------------- */

static int command_brakes(mb_state_t *s, int64_t b1, int64_t b2, double t, const mb_robot_t *p) {
    int64_t cmd[2] = {b1 ? 1 : 0, b2 ? 1 : 0};
    if (cmd[0] == s->command[0] && cmd[1] == s->command[1]) return MB_OK;
    for (int i = 0; i < 2; i++) {
        if (cmd[i] == s->command[i]) continue;
        double t_eff = t + (cmd[i] ? p->delay_on : p->delay_off);
        int64_t k = 0;
        for (int64_t j = 0; j < s->n_pending; j++) {
            mb_edge_t e = s->pending[j];
            if (e.i != i || e.t_eff < t_eff) s->pending[k++] = e;
        }
        if (k >= MB_MAX_EDGES) return MB_ERR_EDGES;
        s->pending[k].t_eff = t_eff;
        s->pending[k].i = i;
        s->pending[k].value = cmd[i];
        s->n_pending = k + 1;
    }
    s->command[0] = cmd[0];
    s->command[1] = cmd[1];
    return MB_OK;
}

static void relax(double e, double goal, double tau, double span, double *e_out, double *part) {
    if (tau == 0.0 || e == goal) {
        /* e == goal: the Python's terms in decay are multiplied by exactly 0.0, so skipping
         * exp() gives the same doubles (a settled brake, most sub-steps of a run) */
        *e_out = goal;
        *part = goal * span;
        return;
    }
    double decay = exp(-span / tau);
    *e_out = goal + (e - goal) * decay;
    *part = goal * span + (e - goal) * tau * (1.0 - decay);
}

/* Python's max(a, b) / min(a, b): the first argument wins ties (matters for -0.0 only). */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

static double clamp01(double v) { return py_min(1.0, py_max(0.0, v)); }

static int edge_before(const mb_edge_t *a, const mb_edge_t *b) {
    if (a->t_eff != b->t_eff) return a->t_eff < b->t_eff;
    if (a->i != b->i) return a->i < b->i;
    return a->value < b->value;
}

static void advance_brakes(mb_state_t *s, double t, double h, const mb_robot_t *p,
                           double mean[2]) {
    /* sorted(state.pending): insertion sort, the lists are a few edges long */
    for (int64_t j = 1; j < s->n_pending; j++) {
        mb_edge_t e = s->pending[j];
        int64_t k = j;
        while (k > 0 && edge_before(&e, &s->pending[k - 1])) {
            s->pending[k] = s->pending[k - 1];
            k--;
        }
        s->pending[k] = e;
    }
    double area[2] = {0.0, 0.0}, now[2] = {t, t};
    int64_t kept = 0;
    for (int64_t j = 0; j < s->n_pending; j++) {
        mb_edge_t e = s->pending[j];
        if (e.t_eff > t + h - TIME_EPS) {
            s->pending[kept++] = e;
            continue;
        }
        int i = (int)e.i;
        double span = py_max(0.0, e.t_eff - now[i]);
        double tau = s->target[i] ? p->tau_on : p->tau_off;
        double part;
        relax(s->engagement[i], (double)s->target[i], tau, span, &s->engagement[i], &part);
        area[i] += part;
        now[i] += span;
        s->target[i] = e.value;
    }
    s->n_pending = kept;
    for (int i = 0; i < 2; i++) {
        double span = t + h - now[i];
        double tau = s->target[i] ? p->tau_on : p->tau_off;
        double part;
        relax(s->engagement[i], (double)s->target[i], tau, span, &s->engagement[i], &part);
        area[i] += part;
    }
    for (int i = 0; i < 2; i++) {
        s->engagement[i] = clamp01(s->engagement[i]);
        mean[i] = clamp01(area[i] / h);
    }
}

/* --- friction.py ------------------------------------------------------------------------ */

typedef struct { double j0, j1, w; } contact_t;

static double objective(double q0, double q1, double qs0, double qs1, const double a[2],
                        const contact_t *c, int n) {
    double du = q0 - qs0, dr = q1 - qs1;
    double value = 0.5 * (a[0] * du * du + a[1] * dr * dr);
    for (int k = 0; k < n; k++) value += c[k].w * fabs(c[k].j0 * q0 + c[k].j1 * q1);
    return value;
}

static double shrink(double v, double t) {
    if (v > t) return v - t;
    if (v < -t) return v + t;
    return 0.0;
}

/* 1 and the minimiser when every contact acts on one coordinate, at most one per coordinate */
static int separable_step(double qs0, double qs1, const double a[2], const contact_t *c, int n,
                          double *o0, double *o1) {
    double sh[2] = {0.0, 0.0};
    int used[2] = {0, 0};
    for (int k = 0; k < n; k++) {
        int axis;
        double j;
        if (c[k].j1 == 0.0 && c[k].j0 != 0.0) {
            axis = 0;
            j = c[k].j0;
        } else if (c[k].j0 == 0.0 && c[k].j1 != 0.0) {
            axis = 1;
            j = c[k].j1;
        } else {
            return 0;
        }
        if (used[axis]) return 0;
        used[axis] = 1;
        sh[axis] = c[k].w * fabs(j) / a[axis];
    }
    *o0 = shrink(qs0, sh[0]);
    *o1 = shrink(qs1, sh[1]);
    return 1;
}

/* _slide over the contacts of `idx` (count m) with the signs in the bits of `signs`, the first
 * contact's sign in the highest bit: itertools.product((-1.0, 1.0), repeat=m) order.
 * d0[k], d1[k] are w*J0/a0 and w*J1/a1 of contact k: Python's s * w * J / a with s = +-1 is
 * exactly +-(w * J / a) (IEEE products and quotients are symmetric in sign), so they are
 * computed once per step instead of once per candidate. */
static void slide(double qs0, double qs1, const double *d0, const double *d1, const int *idx,
                  int m, unsigned signs, double *o0, double *o1) {
    double u = qs0, r = qs1;
    for (int k = 0; k < m; k++) {
        int c = idx[k];
        if ((signs >> (m - 1 - k)) & 1u) {
            u -= d0[c];
            r -= d1[c];
        } else {
            u -= -d0[c];
            r -= -d1[c];
        }
    }
    *o0 = u;
    *o1 = r;
}

static void enumerate_step(double qs0, double qs1, const double a[2], const contact_t *c, int n,
                           double *o0, double *o1) {
    double d0[4], d1[4], denom[4];
    for (int k = 0; k < n; k++) {
        d0[k] = c[k].w * c[k].j0 / a[0];
        d1[k] = c[k].w * c[k].j1 / a[1];
        denom[k] = c[k].j0 * c[k].j0 / a[0] + c[k].j1 * c[k].j1 / a[1];
    }
    double b0 = 0.0, b1 = 0.0;
    double best = objective(b0, b1, qs0, qs1, a, c, n);
    int all[4] = {0, 1, 2, 3};
    for (unsigned signs = 0; signs < (1u << n); signs++) {
        double q0, q1;
        slide(qs0, qs1, d0, d1, all, n, signs, &q0, &q1);
        double v = objective(q0, q1, qs0, qs1, a, c, n);
        if (v < best) {
            b0 = q0;
            b1 = q1;
            best = v;
        }
    }
    for (int k = 0; k < n; k++) {
        int others[4], m = 0;
        for (int j = 0; j < n; j++)
            if (j != k) others[m++] = j;
        for (unsigned signs = 0; signs < (1u << m); signs++) {
            double s0, s1;
            slide(qs0, qs1, d0, d1, others, m, signs, &s0, &s1);
            /* _stick: project onto the zero-slip line of contact k */
            double slip = c[k].j0 * s0 + c[k].j1 * s1;
            double kk = slip / denom[k];
            double q0 = s0 - kk * c[k].j0 / a[0], q1 = s1 - kk * c[k].j1 / a[1];
            double v = objective(q0, q1, qs0, qs1, a, c, n);
            if (v < best) {
                b0 = q0;
                b1 = q1;
                best = v;
            }
        }
    }
    *o0 = b0;
    *o1 = b1;
}

static void implicit_coulomb_step(double qs0, double qs1, const double a[2],
                                  const contact_t *contacts, double *o0, double *o1) {
    contact_t live[4];
    int n = 0;
    for (int k = 0; k < 4; k++)
        if (contacts[k].w > 0.0) live[n++] = contacts[k];
    if (n == 0 || (qs0 == 0.0 && qs1 == 0.0)) {
        /* no contact: q_star itself; at rest with nothing pushing: exactly 0 */
        *o0 = n == 0 ? qs0 : 0.0;
        *o1 = n == 0 ? qs1 : 0.0;
        return;
    }
    if (separable_step(qs0, qs1, a, live, n, o0, o1)) return;
    enumerate_step(qs0, qs1, a, live, n, o0, o1);
}

/* --- model.py --------------------------------------------------------------------------- */

static void contacts_for(const mb_robot_t *p, double h, const double caps[2], double stiction,
                         double roller, const int64_t boost[2], contact_t out[4]) {
    double k1 = boost[0] ? p->static_ratio : 1.0;
    double k2 = boost[1] ? p->static_ratio : 1.0;
    out[0] = (contact_t){1.0, -p->y1, h * caps[0] * k1};
    out[1] = (contact_t){1.0, -p->y2, h * caps[1] * k2};
    out[2] = (contact_t){1.0, 0.0, h * stiction};
    out[3] = (contact_t){0.0, p->x_drive - p->alpha, h * roller};
}

static void stuck_flags(const mb_robot_t *p, double u, double r, const double caps[2],
                        int64_t out[2]) {
    out[0] = caps[0] > 0.0 && fabs(u - p->y1 * r) <= STUCK_SLIP;
    out[1] = caps[1] > 0.0 && fabs(u - p->y2 * r) <= STUCK_SLIP;
}

static void velocity_substep(const mb_robot_t *p, double *u_io, double *r_io, double h,
                             double force, double damping, double stiction, const double caps[2],
                             double roller, int64_t stuck[2]) {
    double u = *u_io, r = *r_io;
    double ib = p->ib;
    double kappa = h * p->m * p->alpha * r;
    double a = kappa / (2.0 * p->m);
    double b = kappa / (2.0 * ib);
    double det = 1.0 + a * b;
    double u1 = ((1.0 - a * b) * u - 2.0 * a * r) / det;
    double r1 = ((1.0 - a * b) * r + 2.0 * b * u) / det;
    double mass[2] = {p->m + h * damping, ib};
    double qs0 = (p->m * u1 + h * force) / mass[0], qs1 = r1;
    int64_t boost[2] = {0, 0};
    if (p->static_ratio != 1.0) {
        boost[0] = stuck[0];
        boost[1] = stuck[1];
    }
    contact_t c[4];
    contacts_for(p, h, caps, stiction, roller, boost, c);
    double qu, qr;
    implicit_coulomb_step(qs0, qs1, mass, c, &qu, &qr);
    int64_t now[2];
    stuck_flags(p, qu, qr, caps, now);
    if ((boost[0] && !now[0]) || (boost[1] && !now[1])) {
        boost[0] = boost[0] && now[0];
        boost[1] = boost[1] && now[1];
        contacts_for(p, h, caps, stiction, roller, boost, c);
        implicit_coulomb_step(qs0, qs1, mass, c, &qu, &qr);
        stuck_flags(p, qu, qr, caps, now);
    }
    *u_io = qu;
    *r_io = qr;
    stuck[0] = now[0];
    stuck[1] = now[1];
}

static void se2_increment(double theta, double u, double w, double r, double h, double *dx,
                          double *dy) {
    double phi = r * h, s, c;
    if (fabs(phi) < 1e-6) {
        s = h * (1.0 - phi * phi / 6.0);
        c = h * (phi / 2.0 - pow(phi, 3.0) / 24.0);
    } else {
        s = sin(phi) / r;
        c = (1.0 - cos(phi)) / r;
    }
    double bx = s * u - c * w, by = c * u + s * w;
    double ct = cos(theta), st = sin(theta);
    *dx = ct * bx - st * by;
    *dy = st * bx + ct * by;
}

/* Robot.step: the state after dt s with the commands held. */
int mb_step(const mb_robot_t *p, mb_state_t *s, int64_t brake1, int64_t brake2, double F_d,
            double dt) {
    int64_t n = (int64_t)ceil(dt / p->substep - 1e-9);
    if (n < 1) n = 1;
    double h = dt / (double)n;
    double t0 = s->t;
    int err = command_brakes(s, brake1, brake2, t0, p);
    if (err) return err;
    double force = F_d, damping = 0.0, stiction = 0.0;
    if (p->dc != 0.0) {
        force = py_max(-p->force_max, py_min(p->force_max, F_d));
        damping = p->damping;
        stiction = p->stiction;
    }
    double x = s->x, y = s->y, th = s->th, u = s->u, r = s->r;
    for (int64_t k = 0; k < n; k++) {
        double mean[2];
        advance_brakes(s, t0 + (double)k * h, h, p, mean);
        double caps[2] = {mean[0] * p->cap1, mean[1] * p->cap2};
        velocity_substep(p, &u, &r, h, force, damping, stiction, caps, p->roller, s->stuck);
        double dx, dy;
        se2_increment(th, u, -p->alpha * r, r, h, &dx, &dy);
        x = x + dx;
        y = y + dy;
        th = th + r * h;
    }
    if (!(isfinite(x) && isfinite(y) && isfinite(th) && isfinite(u) && isfinite(r)))
        return MB_ERR_NONFINITE;
    s->x = x;
    s->y = y;
    s->th = th;
    s->u = u;
    s->r = r;
    s->t = t0 + dt;
    return MB_OK;
}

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
    double goal_x, goal_y, cb, sb; /* goal frame, cos/sin of beta computed by the caller */
    int64_t mode_align, mode_parked;
    /* rows (optional, n + 1 each; tests compare them with closed_loop.run's) */
    double *row_x, *row_y, *row_th, *row_drive;
    int64_t *row_mode, *row_b1, *row_b2;
    /* state */
    mb_state_t state;
    mb_sensor_t sensor;
    int64_t prev_b1, prev_b2, align_seen;
    double prev_x, prev_y, side;
    /* results */
    int64_t error, k_align, k_park, brake_switches, final_mode;
    double max_abs_e_y, overshoot, path_length;
    int64_t mode_count[MB_MODES];
    int64_t mode_order[MB_MODES];
    int64_t n_modes;
} mb_exp_t;

size_t mb_exp_size(void) { return sizeof(mb_exp_t); }
size_t mb_state_size(void) { return sizeof(mb_state_t); }

static void drain(const mb_core_api_t *api, mamr_core_t *core) {
    uint8_t buf[MB_TX_CAP];
    (void)api->tx(core, buf, MB_TX_CAP);
}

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
        drain(api, core);
        ss->head = (ss->head + 1) % MB_QUEUE;
        ss->count--;
    }
    api->poll(core, now_us);
    mamr_outputs_t o;
    api->outputs(core, &o);
    int64_t mode = api->mode(core);
    if (mode < 0 || mode >= MB_MODES) return MB_ERR_MODE;
    double drive = (double)o.drive_mN / 1000.0;
    /* the row: the summary's figures and the features, accumulated in time order */
    if (e->row_x) {
        e->row_x[k] = s->x;
        e->row_y[k] = s->y;
        e->row_th[k] = s->th;
        e->row_drive[k] = drive;
        e->row_mode[k] = mode;
        e->row_b1[k] = o.brake1;
        e->row_b2[k] = o.brake2;
    }
    double dx = s->x - e->goal_x, dy = s->y - e->goal_y;
    double e_x = -(dx * e->cb + dy * e->sb), e_y = -(dy * e->cb - dx * e->sb);
    if (k == 0) {
        e->side = e_x >= 0.0 ? 1.0 : -1.0;
        e->max_abs_e_y = fabs(e_y);
        e->overshoot = -e->side * e_x;
    } else {
        e->max_abs_e_y = fmax(e->max_abs_e_y, fabs(e_y));
        e->overshoot = fmax(e->overshoot, -e->side * e_x);
        e->path_length += hypot(s->x - e->prev_x, s->y - e->prev_y);
        e->brake_switches += (o.brake1 != e->prev_b1) + (o.brake2 != e->prev_b2);
    }
    e->prev_x = s->x;
    e->prev_y = s->y;
    e->prev_b1 = o.brake1;
    e->prev_b2 = o.brake2;
    if (e->k_align < 0 && e->align_seen && mode != e->mode_align) e->k_align = k;
    if (mode == e->mode_align) e->align_seen = 1;
    if (e->k_park < 0 && mode == e->mode_parked) e->k_park = k;
    int64_t j = 0;
    while (j < e->n_modes && e->mode_order[j] != mode) j++;
    if (j == e->n_modes) e->mode_order[e->n_modes++] = mode;
    if (k < e->n) e->mode_count[mode]++;
    e->final_mode = mode;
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
            if (k == 0) {
                e->k_align = e->k_park = -1;
                e->sensor.next_frame = 0;
            }
            int err = tick(e, k);
            if (err) e->error = err;
        }
    }
    for (int64_t i = 0; i < count; i++) failed += exps[i].error != 0;
    return failed;
}
