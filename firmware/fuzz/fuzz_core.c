/* Fuzz target for the firmware core, with the safety rules checked as a shadow model.
 *
 * Built two ways:
 *   - with libFuzzer (clang -fsanitize=fuzzer,address,undefined -DMAMR_LIBFUZZER, see
 *     mamr_host.fuzzing): the engine calls LLVMFuzzerTestOneInput with mutated inputs and the
 *     totals are printed at exit;
 *   - standalone with gcc and ASan/UBSan (mamr_host.firmware_build.build_fuzzer): main() either
 *     replays the files named on the command line or generates inputs from a seeded xorshift.
 * Either way every input is checked against the rules of docs/protocol.md and docs/safety.md, and
 * any violation aborts (libFuzzer then saves the input); the sanitizers abort on any
 * out-of-bounds access or undefined behaviour.
 *
 * Input layout (all derived from the fuzzer's bytes, so every mutation is meaningful):
 *   byte 0  flags: bit0 the next MAMR_EEPROM_IMAGE_LEN bytes are the EEPROM image to boot from,
 *                  bit1 feed one frame per mamr_core_rx call and check the full model after each
 *                       (else whole chunks at once, as a HAL with a buffered UART does),
 *                  bit2 start the clock 0.3 s before the uint32 wrap,
 *                  bit3 give the EEPROM image the right magic, layout and CRC (so the fuzzer
 *                       reaches the range checks instead of stopping at the CRC);
 *   then chunks [ctl, dt, bytes...]: ctl bits 0-5 = byte count (0..63), bit6 = the bytes are a
 *   decoded payload (id, seq lo, seq hi, body) that the harness encodes with a valid CRC,
 *   bit7 = the HAL's spare-time call (mamr_core_idle) before the chunk, which must leave the
 *   outputs as they are;
 *   dt < 128 advances the clock dt ms, dt >= 128 advances it (dt - 128) * 25 ms (up to 3.2 s,
 *   past every timeout_ms). mamr_core_poll runs before each chunk.
 *
 * The shadow model (one-frame mode) re-decodes every frame with its own COBS/CRC decoder and
 * predicts what the core must do with it: corrupt frames only count, a frame with a good CRC gets
 * exactly the right ACK/NAK/PARAM/INFO, nothing leaves IDLE/STOPPED before a START, START leaves
 * the outputs off until a POSE is accepted, a POSE is accepted exactly when it is tracked, in
 * range and later than the last one (while the stream is fresh), STOP halts, a driving robot
 * with no accepted pose for more than timeout_ms is SAFE at the next poll, and EXCITE is refused
 * unless armed and within its limits, changes the outputs only at a control step, to exactly the
 * commanded ones, and stops the robot when it runs out. In every mode the outputs fit it: ALIGN
 * and APPROACH_X drive the sequence's force within the speed loop's trim, and further (up to the
 * drive limit) only with a brake on, where the braked pivot's trim may push. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mamr_core.h"

#define FUZZ_FLAG_EEPROM 0x01u
#define FUZZ_FLAG_ONE_FRAME 0x02u
#define FUZZ_FLAG_WRAP 0x04u
#define FUZZ_FLAG_FIX_EEPROM 0x08u
#define FUZZ_CTL_PAYLOAD 0x40u
#define FUZZ_CTL_IDLE 0x80u
#define FUZZ_CTL_LEN_MASK 0x3Fu
#define FUZZ_RAW_MAX 64u /* longest encoded frame the shadow keeps (longer ones are invalid) */

/* Totals over every input, printed at exit so tests and docs/safety.md can quote them. */
static struct {
    unsigned long inputs;
    unsigned long frames_valid;   /* frames with a good CRC fed to the core */
    unsigned long frames_corrupt; /* frames the shadow decoder found invalid */
    unsigned long steps;          /* control steps run */
    unsigned long timeouts;       /* SAFE entered through the pose timeout */
    unsigned long checked;        /* frames checked against the one-frame model */
} totals;

#define FAIL(...)                                                  \
    do {                                                           \
        fprintf(stderr, "fuzz_core: violation: " __VA_ARGS__);     \
        fputc('\n', stderr);                                       \
        abort();                                                   \
    } while (0)

/* --- an independent frame decoder: the oracle for what the core's codec must accept ------- */

/* CRC-16/CCITT-FALSE, written out again so the oracle does not share code with the core. */
static uint16_t shadow_crc(const uint8_t *d, size_t n)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < n; i++) {
        crc ^= (uint16_t)(d[i] << 8);
        for (int b = 0; b < 8; b++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

typedef struct {
    uint8_t raw[FUZZ_RAW_MAX];
    size_t n;           /* encoded bytes collected (may exceed FUZZ_RAW_MAX: then too long) */
} shadow_rx_t;

enum { SHADOW_NONE, SHADOW_CORRUPT, SHADOW_VALID };

/* Decode one COBS frame (without its delimiter) into payload; returns SHADOW_*. */
static int shadow_decode(const shadow_rx_t *s, uint8_t *payload, size_t *len)
{
    if (s->n == 0) {
        return SHADOW_NONE; /* empty frame between two delimiters: skipped */
    }
    if (s->n > MAMR_FRAME_MAX_PAYLOAD + 1u) {
        return SHADOW_CORRUPT; /* decodes to more than the largest payload */
    }
    size_t i = 0, out = 0;
    while (i < s->n) {
        uint8_t code = s->raw[i];
        if (i + code > s->n) {
            return SHADOW_CORRUPT; /* block runs past the delimiter */
        }
        for (size_t k = i + 1; k < i + code; k++) {
            payload[out++] = s->raw[k];
        }
        i += code;
        if (code != 0xFFu && i < s->n) {
            payload[out++] = 0;
        }
    }
    if (out < MAMR_FRAME_HEADER_LEN + MAMR_FRAME_CRC_LEN || out > MAMR_FRAME_MAX_PAYLOAD) {
        return SHADOW_CORRUPT;
    }
    uint16_t want = (uint16_t)(payload[out - 2] | (payload[out - 1] << 8));
    if (shadow_crc(payload, out - 2) != want) {
        return SHADOW_CORRUPT;
    }
    *len = out;
    return SHADOW_VALID;
}

/* Feed one byte; on a delimiter returns the decoded frame's SHADOW_* and resets. */
static int shadow_byte(shadow_rx_t *s, uint8_t byte, uint8_t *payload, size_t *len)
{
    if (byte != 0) {
        if (s->n < FUZZ_RAW_MAX) {
            s->raw[s->n] = byte;
        }
        s->n++;
        return SHADOW_NONE;
    }
    int r = shadow_decode(s, payload, len);
    s->n = 0;
    return r;
}

/* --- the model ----------------------------------------------------------------------------- */

typedef struct {
    mamr_core_t core;
    mamr_core_t reload;      /* boots from every image SAVE_PARAMS asks to persist */
    shadow_rx_t in;          /* shadow of the core's receiver */
    shadow_rx_t out;         /* decoder of what the core sends */
    uint32_t now;            /* HAL clock [us] */
    uint8_t started;         /* a valid START has reached the core */
    uint8_t have_pose;       /* the core's pose history is fresh (model) */
    uint32_t last_t_us;      /* capture time of the last accepted pose [us] */
    uint32_t last_rx_us;     /* HAL time of the last accepted pose or START [us] */
    uint8_t have_tx_seq;
    uint16_t next_tx_seq;    /* robot frames are numbered without gaps */
    /* EXCITE as the model knows it */
    uint8_t ex_pending;      /* an accepted EXCITE waits for the next step */
    uint8_t ex_brakes;
    int16_t ex_drive;
    uint32_t ex_dur_us;
    uint32_t ex_since;       /* capture time of the step that applied it */
    uint8_t replies[8][MAMR_FRAME_MAX_PAYLOAD]; /* frames sent during the last step */
    size_t reply_len[8];
    size_t reply_count;
    /* TELEMETRY_COMPACT as a host reads it: the tail of the last full TELEMETRY */
    uint8_t have_tail;
    uint8_t tel_tail[MAMR_TELEMETRY_TAIL_LEN];
    unsigned compact_run;    /* compact ones since the last full one */
} model_t;

static int32_t param(const model_t *m, uint8_t id)
{
    int32_t v = 0;
    mamr_core_param(&m->core, id, &v);
    return v;
}

/* The most the drive speed loop may add to or take from the sequence's force (0: loop off). */
static int32_t speed_trim(const model_t *m)
{
    return param(m, MAMR_PARAM_SPEED_GAIN_MN_PER_MM) ? param(m, MAMR_PARAM_SPEED_TRIM_MAX_MN) : 0;
}

/* The braked pivot's extra force (pivot_trim in mamr_ctrl.c): only with a brake on and
 * pivot_trim_mN_per_s set, and only ever away from zero, up to the drive limit. How long the robot
 * has been stuck is the core's to judge, so with a brake on the harness bounds the magnitude by
 * the limit alone; with both brakes off it must be the sequence's force (+- the speed loop). */
static int pivot_may_push(const model_t *m, const mamr_outputs_t *o)
{
    return (o->brake1 || o->brake2) && param(m, MAMR_PARAM_PIVOT_TRIM_MN_PER_S) != 0;
}

static int driving_mode(uint8_t mode)
{
    return mode == MAMR_MODE_ALIGN || mode == MAMR_MODE_APPROACH_X || mode == MAMR_MODE_EXCITE;
}

/* Outputs the HAL can apply, and that fit the mode (any frame order, any parameters). */
static void check_outputs(const model_t *m)
{
    mamr_outputs_t o;
    mamr_core_outputs(&m->core, &o);
    if (o.brake1 > 1 || o.brake2 > 1 || o.mode > MAMR_MODE_EXCITE) {
        FAIL("impossible outputs b1=%u b2=%u mode=%u", o.brake1, o.brake2, o.mode);
    }
    int halt = o.brake1 && o.brake2 && o.drive_mN == 0;
    switch (o.mode) {
    case MAMR_MODE_IDLE:
        if (o.brake1 || o.brake2 || o.drive_mN) FAIL("something moves in IDLE");
        break;
    case MAMR_MODE_SAFE:
    case MAMR_MODE_STOPPED:
    case MAMR_MODE_HALTED:
        if (!halt) FAIL("mode %u without drive off and both brakes on", o.mode);
        break;
    case MAMR_MODE_PARKED:
        /* parked_brakes may be retuned while PARKED and applies from the next step, so
         * only the shape is checked here: no drive, both brakes alike. */
        if (o.drive_mN || o.brake1 != o.brake2) FAIL("PARKED drives or brakes one side");
        break;
    case MAMR_MODE_EXCITE:
        /* excite_max_mN cannot change in EXCITE (configuration is refused while driving) */
        if (o.drive_mN > param(m, MAMR_PARAM_EXCITE_MAX_MN) ||
            -o.drive_mN > param(m, MAMR_PARAM_EXCITE_MAX_MN)) {
            FAIL("EXCITE drive %d beyond excite_max_mN", o.drive_mN);
        }
        break;
    case MAMR_MODE_ALIGN: {
        if (o.brake1 && o.brake2) FAIL("ALIGN with both brakes on");
        /* The direction is the controller's (towards the goal along its axis); the magnitude
         * is align_drive_mN plus the speed loop's correction, at most speed_trim_max_mN either
         * way (none with the loop off), plus the braked pivot's push (only up), within the
         * drive limit. */
        int32_t a = param(m, MAMR_PARAM_ALIGN_DRIVE_MN); /* its sign is not the direction */
        int32_t d = o.drive_mN < 0 ? -o.drive_mN : o.drive_mN;
        a = a < 0 ? -a : a;
        int32_t trim = speed_trim(m);
        int32_t hi = pivot_may_push(m, &o) ? MAMR_DRIVE_LIMIT_MN : a + trim;
        if (d != 0 && (d < a - trim || d > hi || d > MAMR_DRIVE_LIMIT_MN)) {
            FAIL("ALIGN drive %d is not +-align_drive_mN (+- speed_trim_max_mN, + the pivot "
                 "trim with a brake on)", o.drive_mN);
        }
        break;
    }
    default: { /* APPROACH_X */
        if (o.brake1 && o.brake2) FAIL("APPROACH_X with both brakes on");
        int32_t d = o.drive_mN < 0 ? -o.drive_mN : o.drive_mN;
        int32_t hi = pivot_may_push(m, &o) ? MAMR_DRIVE_LIMIT_MN
                                           : param(m, MAMR_PARAM_DRIVE_MAX_MN) + speed_trim(m);
        if (d > hi || d > MAMR_DRIVE_LIMIT_MN) {
            FAIL("APPROACH_X drive %d beyond drive_max_mN (+ speed_trim_max_mN, + the pivot "
                 "trim with a brake on)", o.drive_mN);
        }
        break;
    }
    }
    if (!m->started && o.mode != MAMR_MODE_IDLE && o.mode != MAMR_MODE_STOPPED) {
        FAIL("mode %u before any START", o.mode);
    }
}


/* A TELEMETRY_COMPACT becomes the full TELEMETRY it stands for, the left-out tail carried from
 * the last full one (as the host does); a full one is remembered. A compact one before any
 * full one, or more than MAMR_TELEMETRY_FULL_EVERY - 1 in a row, is a violation. */
static void complete_telemetry(model_t *m, uint8_t *payload, size_t *len)
{
    uint8_t *tail = payload + MAMR_FRAME_HEADER_LEN + MAMR_MSG_TELEMETRY_COMPACT_LEN;
    if (payload[0] == MAMR_MSG_TELEMETRY) {
        memcpy(m->tel_tail, tail, MAMR_TELEMETRY_TAIL_LEN);
        m->have_tail = 1;
        m->compact_run = 0;
    } else if (payload[0] == MAMR_MSG_TELEMETRY_COMPACT) {
        if (!m->have_tail) FAIL("TELEMETRY_COMPACT before any full TELEMETRY");
        if (++m->compact_run >= MAMR_TELEMETRY_FULL_EVERY) {
            FAIL("%u TELEMETRY_COMPACT in a row", m->compact_run);
        }
        memcpy(tail, m->tel_tail, MAMR_TELEMETRY_TAIL_LEN);
        payload[0] = MAMR_MSG_TELEMETRY;
        *len = MAMR_FRAME_HEADER_LEN + MAMR_MSG_TELEMETRY_LEN + MAMR_FRAME_CRC_LEN;
    }
}

/* Drain everything the core wants to send; every frame must decode and be numbered in order. */
static void drain_tx(model_t *m)
{
    uint8_t buf[16]; /* small pieces: the HAL's UART buffer is small too */
    uint8_t payload[MAMR_FRAME_MAX_PAYLOAD];
    size_t len;
    uint16_t n;
    m->reply_count = 0;
    while ((n = mamr_core_tx(&m->core, buf, sizeof buf)) != 0) {
        for (uint16_t i = 0; i < n; i++) {
            int r = shadow_byte(&m->out, buf[i], payload, &len);
            if (r == SHADOW_NONE) continue;
            if (r != SHADOW_VALID) FAIL("the core sent a frame that does not decode");
            uint16_t seq = (uint16_t)(payload[1] | (payload[2] << 8));
            if (m->have_tx_seq && seq != m->next_tx_seq) FAIL("robot seq jumped to %u", seq);
            m->have_tx_seq = 1;
            m->next_tx_seq = (uint16_t)(seq + 1u);
            complete_telemetry(m, payload, &len);
            if (m->reply_count < 8) {
                memcpy(m->replies[m->reply_count], payload, len);
                m->reply_len[m->reply_count] = len;
            }
            m->reply_count++;
        }
    }
}

/* The SAVE_PARAMS image must boot another core to exactly these parameters. */
static void check_saved_image(model_t *m)
{
    uint8_t image[MAMR_EEPROM_IMAGE_LEN];
    if (mamr_core_eeprom_image(&m->core, image, sizeof image) != MAMR_EEPROM_IMAGE_LEN) {
        FAIL("no EEPROM image after SAVE_PARAMS");
    }
    mamr_core_init(&m->reload, image, sizeof image);
    if (mamr_core_eeprom_status(&m->reload) != MAMR_EEPROM_STATUS_OK) {
        FAIL("saved image loads with status %u", mamr_core_eeprom_status(&m->reload));
    }
    for (uint8_t id = 0; id < MAMR_PARAM_COUNT; id++) {
        int32_t v = 0;
        mamr_core_param(&m->reload, id, &v);
        if (v != param(m, id)) FAIL("param %u saved as %ld, reloads as %ld", id,
                                    (long)param(m, id), (long)v);
    }
}

/* The single frame sent in answer must be `msg` about request (id, seq). */
static const uint8_t *expect_reply(const model_t *m, uint8_t msg, uint8_t id, uint16_t seq)
{
    if (m->reply_count != 1) FAIL("%zu frames in answer to 0x%02X, want one", m->reply_count, id);
    const uint8_t *p = m->replies[0];
    if (p[0] != msg) FAIL("answer to 0x%02X is 0x%02X, want 0x%02X", id, p[0], msg);
    const uint8_t *b = p + MAMR_FRAME_HEADER_LEN;
    if ((msg == MAMR_MSG_ACK || msg == MAMR_MSG_NAK) &&
        (b[0] != id || (uint16_t)(b[1] | (b[2] << 8)) != seq)) {
        FAIL("ACK/NAK echoes 0x%02X/%u, want 0x%02X/%u", b[0], b[1] | (b[2] << 8), id, seq);
    }
    return b;
}

static void expect_nak(const model_t *m, uint8_t id, uint16_t seq, uint8_t reason)
{
    const uint8_t *b = expect_reply(m, MAMR_MSG_NAK, id, seq);
    if (b[3] != reason) FAIL("NAK of 0x%02X says reason %u, want %u", id, b[3], reason);
}

/* ACK when reason is 0, else NAK with it. */
static void expect_answer(const model_t *m, uint8_t id, uint16_t seq, uint8_t reason)
{
    if (reason) {
        expect_nak(m, id, seq, reason);
    } else {
        expect_reply(m, MAMR_MSG_ACK, id, seq);
    }
}

/* Range check of one parameter value, from the core's table (0 = accepted, else NAK reason). */
static uint8_t model_param_check(uint8_t id, int32_t value)
{
    mamr_param_spec_t spec;
    if (!mamr_param_spec(id, &spec)) return MAMR_NAK_REASON_BAD_PARAM_ID;
    return (value < spec.min_value || value > spec.max_value) ? MAMR_NAK_REASON_OUT_OF_RANGE : 0;
}

typedef struct {
    mamr_outputs_t out;
    mamr_counters_t counters;
    mamr_params_t params;
    uint16_t steps;
} snapshot_t;

static void snap(const model_t *m, snapshot_t *s)
{
    mamr_core_outputs(&m->core, &s->out);
    mamr_core_counters(&m->core, &s->counters);
    for (uint8_t id = 0; id < MAMR_PARAM_COUNT; id++) s->params.v[id] = param(m, id);
    s->steps = mamr_core_steps(&m->core);
}

static int same_outputs(const mamr_outputs_t *a, const mamr_outputs_t *b)
{
    return a->brake1 == b->brake1 && a->brake2 == b->brake2 && a->drive_mN == b->drive_mN &&
           a->mode == b->mode;
}

static int same_params(const snapshot_t *a, const snapshot_t *b)
{
    return memcmp(a->params.v, b->params.v, sizeof a->params.v) == 0;
}

/* A pose the model accepts: tracked, in range, later than the last (while fresh). */
static int model_pose(model_t *m, const uint8_t *body)
{
    mamr_msg_pose_t p;
    mamr_msg_pose_unpack(&p, body);
    uint32_t timeout_us = (uint32_t)param(m, MAMR_PARAM_TIMEOUT_MS) * 1000u;
    if (m->have_pose && (uint32_t)(m->now - m->last_rx_us) > timeout_us) {
        m->have_pose = 0; /* stale: any timestamp is welcome again */
    }
    int in_range = p.x_um >= -MAMR_POSE_LIMIT_UM && p.x_um <= MAMR_POSE_LIMIT_UM &&
                   p.y_um >= -MAMR_POSE_LIMIT_UM && p.y_um <= MAMR_POSE_LIMIT_UM;
    int later = !m->have_pose || (int32_t)(p.t_us - m->last_t_us) > 0;
    if (p.valid != 1 || !in_range || !later) {
        return 0;
    }
    m->have_pose = 1;
    m->last_t_us = p.t_us;
    m->last_rx_us = m->now;
    return 1;
}

/* Modes one accepted control step may move between: the generated table of the protocol's
 * MODE_RULES (the same rules the C controller, the float twin and the tests follow). */
static int step_transition_ok(uint8_t from, uint8_t to)
{
    return to < 16u && ((mamr_mode_step_next(from) >> to) & 1u) != 0u;
}

static void check_pose(model_t *m, const snapshot_t *before, const snapshot_t *after,
                       const uint8_t *payload, uint16_t seq)
{
    int accepted = model_pose(m, payload + MAMR_FRAME_HEADER_LEN);
    uint16_t ran = (uint16_t)(after->steps - before->steps);
    if (ran != (accepted ? 1u : 0u)) FAIL("POSE accepted=%d but %u steps ran", accepted, ran);
    if (!accepted) {
        if (after->counters.pose_rejects != (uint16_t)(before->counters.pose_rejects + 1u)) {
            FAIL("rejected POSE not counted");
        }
        if (m->reply_count || !same_outputs(&before->out, &after->out)) {
            FAIL("rejected POSE changed outputs or was answered");
        }
        return;
    }
    totals.steps++;
    if (!step_transition_ok(before->out.mode, after->out.mode)) {
        FAIL("a step moved mode %u -> %u", before->out.mode, after->out.mode);
    }
    if (before->out.mode == MAMR_MODE_EXCITE && after->out.mode != MAMR_MODE_HALTED) {
        int ran_out = !m->ex_pending && (uint32_t)(m->last_t_us - m->ex_since) >= m->ex_dur_us;
        if (ran_out != (after->out.mode == MAMR_MODE_STOPPED)) {
            FAIL("EXCITE ran out=%d but the step left mode %u", ran_out, after->out.mode);
        }
        if (m->ex_pending) {
            m->ex_pending = 0;
            m->ex_since = m->last_t_us;
        }
        if (!ran_out && (after->out.brake1 != (m->ex_brakes & 1u) ||
                         after->out.brake2 != ((m->ex_brakes >> 1) & 1u) ||
                         after->out.drive_mN != m->ex_drive)) {
            FAIL("EXCITE step applied b1=%u b2=%u F=%d, not the command", after->out.brake1,
                 after->out.brake2, after->out.drive_mN);
        }
    }
    const uint8_t *b = expect_reply(m, MAMR_MSG_TELEMETRY, MAMR_MSG_POSE, seq);
    mamr_msg_telemetry_t t;
    mamr_msg_telemetry_unpack(&t, b);
    uint8_t bits = (uint8_t)((after->out.brake1 ? MAMR_OUTPUT_BRAKE1 : 0u) |
                             (after->out.brake2 ? MAMR_OUTPUT_BRAKE2 : 0u));
    if (t.pose_seq != seq || t.pose_t_us != m->last_t_us || t.mode != after->out.mode ||
        t.outputs != bits || t.drive_mN != after->out.drive_mN) {
        FAIL("TELEMETRY does not report the step that ran");
    }
    if ((t.mode == MAMR_MODE_HALTED) != (t.halt_reason != MAMR_HALT_REASON_NONE)) {
        FAIL("TELEMETRY mode %u with halt reason %u", t.mode, t.halt_reason);
    }
    if (t.crc_errors != after->counters.crc_errors ||
        t.framing_errors != after->counters.framing_errors ||
        t.pose_rejects != after->counters.pose_rejects ||
        t.unknown_msgs != after->counters.unknown_msgs ||
        t.pose_gaps != after->counters.pose_gaps) {
        FAIL("TELEMETRY counters differ from the core's");
    }
}

static void check_config(model_t *m, const snapshot_t *before, const snapshot_t *after,
                         const uint8_t *payload, uint16_t seq)
{
    uint8_t id = payload[0];
    const uint8_t *body = payload + MAMR_FRAME_HEADER_LEN;
    uint8_t reason = 0;
    if (driving_mode(before->out.mode)) {
        reason = MAMR_NAK_REASON_BUSY;
    } else if (id == MAMR_MSG_SET_PARAM) {
        mamr_msg_set_param_t s;
        mamr_msg_set_param_unpack(&s, body);
        reason = model_param_check(s.param_id, s.value);
        if (!reason && param(m, s.param_id) != s.value) FAIL("SET_PARAM ACKed, not applied");
    } else if (id == MAMR_MSG_GOAL) {
        mamr_msg_goal_t g;
        mamr_msg_goal_unpack(&g, body);
        reason = model_param_check(MAMR_PARAM_GOAL_X_UM, g.x_um);
        if (!reason) reason = model_param_check(MAMR_PARAM_GOAL_Y_UM, g.y_um);
        if (!reason) reason = model_param_check(MAMR_PARAM_GOAL_BETA_BAM, g.beta_bam);
        if (!reason) reason = model_param_check(MAMR_PARAM_FREE_X, g.free_x);
        if (!reason && (param(m, MAMR_PARAM_GOAL_X_UM) != g.x_um ||
                        param(m, MAMR_PARAM_GOAL_Y_UM) != g.y_um ||
                        param(m, MAMR_PARAM_GOAL_BETA_BAM) != g.beta_bam ||
                        param(m, MAMR_PARAM_FREE_X) != g.free_x)) {
            FAIL("GOAL ACKed, not applied");
        }
    } else if (id == MAMR_MSG_LOAD_DEFAULTS) {
        mamr_param_spec_t spec;
        for (uint8_t p = 0; p < MAMR_PARAM_COUNT; p++) {
            mamr_param_spec(p, &spec);
            if (param(m, p) != spec.default_value) FAIL("LOAD_DEFAULTS left param %u", p);
        }
    } else if (!mamr_core_eeprom_dirty(&m->core)) {
        FAIL("SAVE_PARAMS ACKed without asking the HAL to persist");
    }
    expect_answer(m, id, seq, reason);
    if (reason && !same_params(before, after)) FAIL("refused 0x%02X changed parameters", id);
    if (!same_outputs(&before->out, &after->out)) FAIL("config frame 0x%02X moved something", id);
    if (id == MAMR_MSG_SAVE_PARAMS && !reason) check_saved_image(m);
}

/* EXCITE: the exact answer; accepted, it changes the mode only, never the outputs (no HAL
 * here, so no fault is latched and no save is pending). */
static void check_excite(model_t *m, const snapshot_t *before, const snapshot_t *after,
                         const uint8_t *payload, uint16_t seq)
{
    mamr_msg_excite_t x;
    mamr_msg_excite_unpack(&x, payload + MAMR_FRAME_HEADER_LEN);
    int32_t fmax = param(m, MAMR_PARAM_EXCITE_MAX_MN);
    uint8_t mode = before->out.mode;
    uint8_t reason = 0;
    if (mode == MAMR_MODE_ALIGN || mode == MAMR_MODE_APPROACH_X) {
        reason = MAMR_NAK_REASON_BUSY;
    } else if (fmax == 0) {
        reason = MAMR_NAK_REASON_DISARMED;
    } else if (x.brakes > 3u || x.drive_mN > fmax || x.drive_mN < -fmax || x.duration_ms == 0 ||
               x.duration_ms > param(m, MAMR_PARAM_EXCITE_MAX_MS)) {
        reason = MAMR_NAK_REASON_OUT_OF_RANGE;
    }
    expect_answer(m, MAMR_MSG_EXCITE, seq, reason);
    if (!same_params(before, after)) FAIL("EXCITE changed parameters");
    if (reason) {
        if (!same_outputs(&before->out, &after->out)) FAIL("a refused EXCITE changed state");
        return;
    }
    if (after->out.mode != MAMR_MODE_EXCITE || after->out.brake1 != before->out.brake1 ||
        after->out.brake2 != before->out.brake2 || after->out.drive_mN != before->out.drive_mN) {
        FAIL("EXCITE must enter EXCITE and move nothing before the next step");
    }
    if (mode != MAMR_MODE_EXCITE) {
        m->have_pose = 0;       /* history forgotten, as by START */
        m->last_rx_us = m->now; /* the pose timeout runs from here */
    }
    m->started = 1;
    m->ex_pending = 1;
    m->ex_brakes = x.brakes;
    m->ex_drive = x.drive_mN;
    m->ex_dur_us = (uint32_t)x.duration_ms * 1000u;
}

/* One CRC-valid frame reached the core: predict its effect and answer exactly. */
static void check_valid_frame(model_t *m, const snapshot_t *before, const snapshot_t *after,
                              const uint8_t *payload, size_t len)
{
    uint8_t id = payload[0];
    uint16_t seq = (uint16_t)(payload[1] | (payload[2] << 8));
    int16_t want = mamr_msg_request_len(id);
    size_t body_len = len - MAMR_FRAME_HEADER_LEN - MAMR_FRAME_CRC_LEN;
    if (after->counters.crc_errors != before->counters.crc_errors ||
        after->counters.framing_errors != before->counters.framing_errors) {
        FAIL("a good frame was counted as corrupt");
    }
    if (want < 0 || (size_t)want != body_len) {
        expect_nak(m, id, seq, want >= 0 ? MAMR_NAK_REASON_BAD_LENGTH
                               : (id & 0x80u) ? MAMR_NAK_REASON_NOT_FOR_ROBOT
                                              : MAMR_NAK_REASON_UNKNOWN_MSG);
        if (!same_outputs(&before->out, &after->out) || !same_params(before, after)) {
            FAIL("a refused frame changed state");
        }
        return;
    }
    switch (id) {
    case MAMR_MSG_POSE:
        check_pose(m, before, after, payload, seq);
        return;
    case MAMR_MSG_START:
        expect_reply(m, MAMR_MSG_ACK, id, seq);
        if (after->out.mode != MAMR_MODE_ALIGN || after->out.drive_mN || after->out.brake1 ||
            after->out.brake2) {
            FAIL("START must arm ALIGN with nothing moving until a pose");
        }
        m->started = 1;
        m->have_pose = 0;
        m->last_rx_us = m->now;
        return;
    case MAMR_MSG_STOP:
        expect_reply(m, MAMR_MSG_ACK, id, seq);
        if (after->out.mode != MAMR_MODE_STOPPED) FAIL("STOP did not stop");
        return;
    case MAMR_MSG_EXCITE:
        check_excite(m, before, after, payload, seq);
        return;
    case MAMR_MSG_GET_PARAM: {
        uint8_t pid = payload[MAMR_FRAME_HEADER_LEN];
        if (pid >= MAMR_PARAM_COUNT) {
            expect_nak(m, id, seq, MAMR_NAK_REASON_BAD_PARAM_ID);
        } else {
            mamr_msg_param_t p;
            mamr_msg_param_unpack(&p, expect_reply(m, MAMR_MSG_PARAM, id, seq));
            if (p.param_id != pid || p.value != param(m, pid)) FAIL("PARAM answers wrongly");
        }
        break;
    }
    case MAMR_MSG_CLEAR_FAULTS:
        /* no HAL here, so no fault is ever latched: always ACKed, nothing changes */
        expect_reply(m, MAMR_MSG_ACK, id, seq);
        if (!same_outputs(&before->out, &after->out) || !same_params(before, after)) {
            FAIL("CLEAR_FAULTS changed state");
        }
        return;
    case MAMR_MSG_INFO_REQ: {
        mamr_msg_info_t info;
        mamr_msg_info_unpack(&info, expect_reply(m, MAMR_MSG_INFO, id, seq));
        if (info.mode != after->out.mode || info.param_count != MAMR_PARAM_COUNT ||
            info.eeprom_status != mamr_core_eeprom_status(&m->core)) {
            FAIL("INFO reports the wrong state");
        }
        break;
    }
    default:
        check_config(m, before, after, payload, seq);
        return;
    }
    if (!same_outputs(&before->out, &after->out) || !same_params(before, after)) {
        FAIL("query 0x%02X changed state", id);
    }
}

/* Time passes: SAFE exactly when driving with no accepted pose for more than timeout_ms. */
static void poll_checked(model_t *m, int modelled)
{
    mamr_outputs_t before, after;
    mamr_core_outputs(&m->core, &before);
    uint32_t timeout_us = (uint32_t)param(m, MAMR_PARAM_TIMEOUT_MS) * 1000u;
    int expired = driving_mode(before.mode) && (uint32_t)(m->now - m->last_rx_us) > timeout_us;
    mamr_core_poll(&m->core, m->now);
    mamr_core_outputs(&m->core, &after);
    if (!modelled) {
        return; /* whole-chunk mode does not track pose times */
    }
    if (expired) {
        if (after.mode != MAMR_MODE_SAFE) FAIL("no SAFE %lu us after the last pose",
                                               (unsigned long)(m->now - m->last_rx_us));
        totals.timeouts++;
    } else if (!same_outputs(&before, &after)) {
        FAIL("poll changed mode %u -> %u before the timeout", before.mode, after.mode);
    }
}

/* Feed bytes one frame at a time, checking the model after each. */
static void feed_one_frame_each(model_t *m, const uint8_t *bytes, size_t n)
{
    uint8_t payload[MAMR_FRAME_MAX_PAYLOAD];
    size_t len = 0;
    size_t start = 0;
    for (size_t i = 0; i < n; i++) {
        int r = shadow_byte(&m->in, bytes[i], payload, &len);
        if (bytes[i] != 0 && i + 1 < n) continue;
        snapshot_t before, after;
        snap(m, &before);
        mamr_core_rx(&m->core, bytes + start, (uint16_t)(i + 1 - start), m->now);
        start = i + 1;
        snap(m, &after);
        drain_tx(m);
        totals.checked++;
        if (r == SHADOW_VALID) {
            totals.frames_valid++;
            check_valid_frame(m, &before, &after, payload, len);
        } else {
            uint16_t errs = (uint16_t)(after.counters.crc_errors + after.counters.framing_errors -
                                       before.counters.crc_errors -
                                       before.counters.framing_errors);
            if (errs != (r == SHADOW_CORRUPT ? 1u : 0u)) {
                FAIL("corrupt frame counted %u times (shadow says %d)", errs, r);
            }
            if (r == SHADOW_CORRUPT) totals.frames_corrupt++;
            if (m->reply_count || !same_outputs(&before.out, &after.out) ||
                !same_params(&before, &after) || before.steps != after.steps) {
                FAIL("a corrupt or partial frame was acted on");
            }
        }
        check_outputs(m);
    }
}

/* Feed a whole chunk at once (the HAL's buffered path); the shadow only tracks START. */
static void feed_chunk(model_t *m, const uint8_t *bytes, size_t n)
{
    uint8_t payload[MAMR_FRAME_MAX_PAYLOAD];
    size_t len;
    for (size_t i = 0; i < n; i++) {
        int r = shadow_byte(&m->in, bytes[i], payload, &len);
        if (r == SHADOW_VALID) {
            totals.frames_valid++;
            if (payload[0] == MAMR_MSG_START && len == MAMR_FRAME_HEADER_LEN + MAMR_FRAME_CRC_LEN) {
                m->started = 1;
            }
            if (payload[0] == MAMR_MSG_EXCITE &&
                len == MAMR_FRAME_HEADER_LEN + MAMR_MSG_EXCITE_LEN + MAMR_FRAME_CRC_LEN) {
                m->started = 1; /* may be refused: only relaxes the before-START check */
            }
        } else if (r == SHADOW_CORRUPT) {
            totals.frames_corrupt++;
        }
    }
    uint16_t steps = mamr_core_steps(&m->core);
    mamr_core_rx(&m->core, bytes, (uint16_t)n, m->now);
    totals.steps += (uint16_t)(mamr_core_steps(&m->core) - steps);
    m->now += 500u; /* the HAL polls after each read; its clock never runs backwards */
    mamr_core_poll(&m->core, m->now);
    drain_tx(m);
    if (mamr_core_eeprom_dirty(&m->core)) check_saved_image(m);
    check_outputs(m);
}

/* Boot: the image decides the parameters, and a bad image gives exactly the defaults. */
static void boot(model_t *m, const uint8_t *image, uint8_t fix)
{
    uint8_t fixed[MAMR_EEPROM_IMAGE_LEN];
    int all_in_range = 1;
    if (image && fix) {
        memcpy(fixed, image, sizeof fixed);
        mamr_put_u16le(fixed, MAMR_EEPROM_MAGIC);
        mamr_put_u16le(fixed + 2, MAMR_EEPROM_LAYOUT);
        mamr_put_u16le(fixed + sizeof fixed - 2, shadow_crc(fixed, sizeof fixed - 2));
        image = fixed;
    }
    mamr_core_init(&m->core, image, image ? MAMR_EEPROM_IMAGE_LEN : 0);
    uint8_t status = mamr_core_eeprom_status(&m->core);
    for (uint8_t id = 0; id < MAMR_PARAM_COUNT; id++) {
        mamr_param_spec_t spec;
        mamr_param_spec(id, &spec);
        int32_t want = spec.default_value;
        if (image) {
            int32_t stored = (int32_t)mamr_get_u32le(image + 4 + 4u * id);
            all_in_range &= stored >= spec.min_value && stored <= spec.max_value;
            if (status == MAMR_EEPROM_STATUS_OK) want = stored;
        }
        if (param(m, id) != want) FAIL("after boot (status %u) param %u is %ld, want %ld",
                                       status, id, (long)param(m, id), (long)want);
    }
    if (image && fix && status != (all_in_range ? MAMR_EEPROM_STATUS_OK
                                                : MAMR_EEPROM_STATUS_BAD_RANGE)) {
        FAIL("well-formed image gives status %u", status);
    }
    if (!image && status != MAMR_EEPROM_STATUS_BLANK) FAIL("no image but status %u", status);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static model_t m; /* large: keep it off the stack; every field is reset below */
    if (size == 0) {
        return 0;
    }
    totals.inputs++;
    memset(&m, 0, sizeof m);
    uint8_t flags = data[0];
    size_t at = 1;
    const uint8_t *image = NULL;
    if ((flags & FUZZ_FLAG_EEPROM) && size >= 1u + MAMR_EEPROM_IMAGE_LEN) {
        image = data + 1;
        at += MAMR_EEPROM_IMAGE_LEN;
    }
    boot(&m, image, flags & FUZZ_FLAG_FIX_EEPROM);
    m.now = (flags & FUZZ_FLAG_WRAP) ? 0xFFFFFFFFu - 300000u : 0u;
    check_outputs(&m);
    while (at + 2 <= size) {
        uint8_t ctl = data[at];
        uint8_t dt = data[at + 1];
        at += 2;
        size_t len = ctl & FUZZ_CTL_LEN_MASK;
        if (len > size - at) len = size - at;
        m.now += dt < 128u ? (uint32_t)dt * 1000u : (uint32_t)(dt - 128u) * 25000u;
        poll_checked(&m, flags & FUZZ_FLAG_ONE_FRAME);
        check_outputs(&m);
        if (ctl & FUZZ_CTL_IDLE) {
            mamr_outputs_t before, after;
            mamr_core_outputs(&m.core, &before);
            mamr_core_idle(&m.core);
            mamr_core_outputs(&m.core, &after);
            if (!same_outputs(&before, &after)) FAIL("the idle call changed the outputs");
        }
        uint8_t frame[MAMR_FRAME_MAX_ENCODED + 1u];
        const uint8_t *bytes = data + at;
        size_t n = len;
        if (ctl & FUZZ_CTL_PAYLOAD) {
            uint8_t head[MAMR_FRAME_HEADER_LEN] = {0, 0, 0};
            memcpy(head, data + at, len < sizeof head ? len : sizeof head);
            size_t body = len > MAMR_FRAME_HEADER_LEN ? len - MAMR_FRAME_HEADER_LEN : 0;
            if (body > MAMR_FRAME_MAX_BODY) body = MAMR_FRAME_MAX_BODY;
            n = mamr_frame_encode(frame, sizeof frame, head[0],
                                  (uint16_t)(head[1] | (head[2] << 8)),
                                  body ? data + at + MAMR_FRAME_HEADER_LEN : head, (uint8_t)body);
            if (n == 0) FAIL("encoder refused a %zu-byte body", body);
            bytes = frame;
        }
        at += len;
        if (flags & FUZZ_FLAG_ONE_FRAME) {
            feed_one_frame_each(&m, bytes, n);
        } else {
            feed_chunk(&m, bytes, n);
        }
    }
    return 0;
}

static void print_totals(void)
{
    fprintf(stderr,
            "fuzz_core totals: inputs %lu, frames %lu valid %lu corrupt, %lu control steps, "
            "%lu timeouts, %lu frames model-checked, no violation\n",
            totals.inputs, totals.frames_valid, totals.frames_corrupt, totals.steps,
            totals.timeouts, totals.checked);
}

#ifdef MAMR_LIBFUZZER

int LLVMFuzzerInitialize(int *argc, char ***argv);

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    atexit(print_totals); /* libFuzzer leaves through exit() at -max_total_time */
    return 0;
}

#else

static uint32_t rng_state = 2463534242u;

static uint32_t rng(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

/* Write one decoded payload of a random host message (body mostly plausible); returns length. */
static size_t random_payload(uint8_t *p, uint32_t *t_us)
{
    static const uint8_t ids[] = {MAMR_MSG_POSE, MAMR_MSG_POSE, MAMR_MSG_POSE, MAMR_MSG_POSE,
                                  MAMR_MSG_GOAL, MAMR_MSG_START, MAMR_MSG_START, MAMR_MSG_STOP,
                                  MAMR_MSG_SET_PARAM, MAMR_MSG_GET_PARAM, MAMR_MSG_INFO_REQ,
                                  MAMR_MSG_SAVE_PARAMS, MAMR_MSG_LOAD_DEFAULTS, 0x81u, 0x42u,
                                  MAMR_MSG_EXCITE, MAMR_MSG_EXCITE,
                                  MAMR_MSG_SET_PARAM /* arms EXCITE now and then */};
    uint8_t id = ids[rng() % sizeof ids];
    int16_t len = mamr_msg_request_len(id);
    size_t body = len < 0 ? rng() % 8u : (size_t)len;
    if (rng() % 32u == 0) body = rng() % 20u; /* now and then a wrong length */
    p[0] = id;
    mamr_put_u16le(p + 1, (uint16_t)rng());
    for (size_t i = 0; i < body; i++) p[3 + i] = (uint8_t)rng();
    if (id == MAMR_MSG_POSE && body == MAMR_MSG_POSE_LEN && (rng() & 3u)) {
        /* Mostly tracked, in range, later than the last: steps run with values anywhere in the
         * accepted range; now and then a repeat or a step back in time. */
        mamr_msg_pose_t pose;
        *t_us += (rng() % 8u == 0) ? (uint32_t)-(int32_t)(rng() % 30000u) : rng() % 50000u;
        pose.t_us = *t_us;
        pose.x_um = (rng() & 1u) ? (int32_t)(rng() % 6000001u) - 3000000
                                 : (int32_t)(rng() % 200000001u) - 100000000;
        pose.y_um = (rng() & 1u) ? (int32_t)(rng() % 2000001u) - 1000000
                                 : (int32_t)(rng() % 200000001u) - 100000000;
        pose.yaw_bam = (uint16_t)rng();
        pose.valid = (rng() % 16u) ? 1 : (uint8_t)rng();
        mamr_msg_pose_pack(&pose, p + 3);
    }
    if (id == MAMR_MSG_EXCITE && body == MAMR_MSG_EXCITE_LEN && (rng() & 3u)) {
        /* Mostly inside the default limits once armed, now and then beyond them. */
        mamr_msg_excite_t x = {(uint8_t)(rng() % 5u), (int16_t)((int32_t)(rng() % 12001u) - 6000),
                               (uint16_t)((rng() & 7u) ? rng() % 800u : rng())};
        mamr_msg_excite_pack(&x, p + 3);
    }
    if (id == MAMR_MSG_SET_PARAM && body == MAMR_MSG_SET_PARAM_LEN) {
        /* Mostly accepted values, often a bound: the controller must survive any legal mix. */
        mamr_msg_set_param_t set = {(uint8_t)(rng() % (MAMR_PARAM_COUNT + 2u)), (int32_t)rng()};
        mamr_param_spec_t spec;
        if ((rng() & 3u) && mamr_param_spec(set.param_id, &spec)) {
            uint32_t span = (uint32_t)(spec.max_value - spec.min_value);
            uint32_t pick = rng() % 4u;
            set.value = pick == 0 ? spec.min_value : pick == 1 ? spec.max_value
                      : spec.min_value + (int32_t)(span ? rng() % span : 0u);
        }
        mamr_msg_set_param_pack(&set, p + 3);
    }
    return 3 + body;
}

/* One generated input in the layout above. */
static size_t random_input(uint8_t *input, size_t cap)
{
    size_t n = 0;
    uint32_t t_us = rng();
    input[n++] = (uint8_t)rng();
    if (input[0] & FUZZ_FLAG_EEPROM) {
        for (size_t i = 0; i < MAMR_EEPROM_IMAGE_LEN; i++) input[n++] = (uint8_t)rng();
    }
    int chunks = (int)(rng() % 64u);
    for (int c = 0; c < chunks && n + 2 + 64 < cap; c++) {
        size_t ctl_at = n++;
        uint32_t r = rng() % 64u;
        input[n++] = (uint8_t)(r == 0 ? 128u + rng() % 20u : rng() % 40u); /* ms to this chunk */
        if (rng() % 8u) {
            size_t len = random_payload(input + n, &t_us);
            input[ctl_at] = (uint8_t)(FUZZ_CTL_PAYLOAD | len);
            n += len;
        } else {
            size_t len = rng() % 64u;
            for (size_t i = 0; i < len; i++) input[n++] = (uint8_t)((rng() & 1u) ? 0 : rng());
            input[ctl_at] = (uint8_t)len;
        }
        if (rng() % 2u) {
            input[ctl_at] |= FUZZ_CTL_IDLE;
        }
    }
    return n;
}

/* Read a whole file (a corpus entry or a crash to replay); returns its length or -1. */
static long read_file(const char *path, uint8_t *buf, size_t cap)
{
    FILE *f = fopen(path, "rb");
    if (!f) return -1;
    size_t n = fread(buf, 1, cap, f);
    fclose(f);
    return (long)n;
}

int main(int argc, char **argv)
{
    static uint8_t input[8192];
    char *end = NULL;
    long iterations = argc > 1 ? strtol(argv[1], &end, 10) : 10000;
    if (argc > 1 && *end != '\0') {
        /* File arguments: replay them, as a libFuzzer binary would. */
        for (int i = 1; i < argc; i++) {
            long n = read_file(argv[i], input, sizeof input);
            if (n < 0) {
                fprintf(stderr, "fuzz_core: cannot read %s\n", argv[i]);
                return 2;
            }
            LLVMFuzzerTestOneInput(input, (size_t)n);
        }
    } else {
        for (long it = 0; it < iterations; it++) {
            LLVMFuzzerTestOneInput(input, random_input(input, sizeof input));
        }
    }
    print_totals();
    printf("fuzz_core: %lu inputs, %lu control steps, no violation\n", totals.inputs,
           totals.steps);
    return 0;
}

#endif
