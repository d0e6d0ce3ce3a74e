/* mamr firmware core: message dispatch, reply queue and transmit path (see mamr_core.h). */
#include "mamr_core.h"

#include "mamr_fix.h" /* MAMR_NOINLINE */
#include "mamr_lut.h" /* mamr_lut_spec_hash() for INFO */

#if MAMR_PROTOCOL_ABI != 1
#error "mamr_protocol.h has another shape: regenerate it with python -m mamr_codegen.protocol"
#endif

/* The EEPROM image is magic, layout, one int32 per parameter in id order, CRC. */
MAMR_STATIC_ASSERT(sizeof(mamr_params_t) == 4u * MAMR_PARAM_COUNT, params_are_one_int32_per_id);
MAMR_STATIC_ASSERT(MAMR_EEPROM_IMAGE_LEN == 4u + sizeof(mamr_params_t) + 2u,
                   eeprom_image_is_head_params_crc);
/* tx_len and tx_pos count bytes of tx_buf in a uint8_t. */
MAMR_STATIC_ASSERT(sizeof(((mamr_core_t *)0)->tx_buf) <= 255u, tx_buf_is_counted_in_a_byte);
/* Every reply the core sends fits one frame. */
MAMR_STATIC_ASSERT(MAMR_MSG_TELEMETRY_LEN <= MAMR_FRAME_MAX_BODY, telemetry_fits_a_frame);
MAMR_STATIC_ASSERT(MAMR_MSG_INFO_LEN <= MAMR_FRAME_MAX_BODY, info_fits_a_frame);
MAMR_STATIC_ASSERT(MAMR_MSG_PARAM_LEN <= MAMR_FRAME_MAX_BODY, param_fits_a_frame);
/* TELEMETRY_COMPACT is the full body cut where the rarely changing fields begin. */
MAMR_STATIC_ASSERT(MAMR_MSG_TELEMETRY_COMPACT_LEN == MAMR_TELEMETRY_CRC_ERRORS_OFS,
                   compact_telemetry_is_the_full_ones_head);
MAMR_STATIC_ASSERT(MAMR_TELEMETRY_FULL_EVERY >= 1 && MAMR_TELEMETRY_FULL_EVERY <= 255,
                   full_telemetry_interval_is_counted_in_a_byte);

/* Decoded length of a whole POSE frame: id, seq, body, CRC (the one on_pose takes). */
#define POSE_FRAME_LEN (MAMR_FRAME_HEADER_LEN + MAMR_MSG_POSE_LEN + MAMR_FRAME_CRC_LEN)

size_t mamr_core_sizeof(void)
{
    return sizeof(mamr_core_t);
}

void mamr_core_init(mamr_core_t *self, const uint8_t *eeprom_image, uint16_t len)
{
    *self = (mamr_core_t){0};
#if MAMR_CORE_WORK_AHEAD
    self->ctrl = &self->ctrl_buf[0];
#endif
    mamr_ctrl_init(self->ctrl, &self->ctrl_memo);
    mamr_frame_rx_reset(&self->rx);
    self->eeprom_status = mamr_params_load(&self->params, eeprom_image, len);
    mamr_ctrl_refresh_goal(self->ctrl, &self->params);
}

/* The TELEMETRY tail's values (mamr_protocol.h: what the compact one leaves out; tx_overruns
 * aside) change only where the tail is marked: the two helpers below, mamr_core_set_board (the
 * UART counters) and queue_telemetry (the step's halt reason and attempts). An unmarked tail is
 * the one last compared, so telemetry_kind need not pack and compare it again. Marking more
 * often than needed costs a compare, never a byte: the compare decides. */
static void count_error(mamr_core_t *self, uint16_t *counter, uint16_t by)
{
    *counter = (uint16_t)(*counter + by);
    self->tel_tail_dirty = 1;
}

static void set_faults(mamr_core_t *self, uint8_t faults)
{
    if (faults != self->faults) {
        self->faults = faults;
        self->tel_tail_dirty = 1;
    }
}

/* Queue an answer; when the queue is full the answer is lost and counted. */
static void reply(mamr_core_t *self, uint8_t msg, const uint8_t *req, uint8_t arg)
{
    if (self->reply_count >= MAMR_CORE_REPLY_SLOTS) {
        self->counters.tx_overruns++;
        return;
    }
    uint8_t at = (uint8_t)((self->reply_head + self->reply_count) % MAMR_CORE_REPLY_SLOTS);
    self->replies[at].msg = msg;
    self->replies[at].req_id = req[0];
    self->replies[at].req_seq = mamr_get_u16le(req + 1);
    self->replies[at].arg = arg;
    self->reply_count++;
}

static void nak(mamr_core_t *self, const uint8_t *req, uint8_t reason)
{
    reply(self, MAMR_MSG_NAK, req, reason);
}

/* ACK when reason is 0, else NAK with it. */
static void answer(mamr_core_t *self, const uint8_t *req, uint8_t reason)
{
    reply(self, reason ? MAMR_MSG_NAK : MAMR_MSG_ACK, req, reason);
}

/* Snapshot what a control step produced for the next TELEMETRY: its head, the part the
 * compact one carries, and the step's halt reason and attempts (the rest of the tail, the
 * counters, is read when the reply is encoded, as it always was). */
static void queue_telemetry(mamr_core_t *self, uint16_t seq, uint32_t t_us)
{
    const mamr_ctrl_t *c = self->ctrl;
    if (self->telemetry_pending) {
        self->counters.tx_overruns++; /* the previous step's report was never sent */
    }
    mamr_msg_telemetry_compact_t *t = &self->telemetry;
    t->pose_seq = seq;
    t->pose_t_us = t_us;
    t->mode = c->mode;
    t->outputs = (uint8_t)((c->brake1 ? MAMR_OUTPUT_BRAKE1 : 0u) |
                           (c->brake2 ? MAMR_OUTPUT_BRAKE2 : 0u));
    t->drive_mN = c->drive_mN;
    t->e_x_um = c->err.e_x_um;
    t->e_y_um = c->err.e_y_um;
    t->e_theta_bam = c->err.e_theta_bam;
    t->de_theta_bam_s = c->err.de_theta_bam_s;
    t->law_out_raw = c->err.law_out_raw;
    t->compute_us = 0;
    if (c->halt_reason != self->tel_halt_reason || c->attempts != self->tel_attempts) {
        self->tel_halt_reason = c->halt_reason; /* the step's, though they go in the tail */
        self->tel_attempts = c->attempts;
        self->tel_tail_dirty = 1;
    }
    self->telemetry_pending = 1;
}

/* A POSE seq at most this far behind the newest one is a late (reordered) or replayed frame;
 * further back is a sender that restarted its count. */
#define POSE_SEQ_LATE_WINDOW 256u

/* Count skipped POSE seq numbers. Only a forward jump counts (by the numbers it skipped); a late
 * or repeated frame counts none and leaves the newest seq in place, so the frames after it are
 * not counted as a jump again; a restarted sender is followed from its new seq. */
static void track_pose_seq(mamr_core_t *self, uint16_t seq)
{
    if (self->have_pose_seq) {
        uint16_t gap = (uint16_t)(seq - self->last_pose_seq - 1u);
        if (gap < 0x8000u) {
            if (gap) {
                count_error(self, &self->counters.pose_gaps, gap);
            }
        } else if ((uint16_t)(self->last_pose_seq - seq) < POSE_SEQ_LATE_WINDOW) {
            return;
        }
    }
    self->have_pose_seq = 1;
    self->last_pose_seq = seq;
}

/* EXCITE after an accepted step: a new command takes effect at this pose and holds for its
 * duration on the capture clock; when it runs out without a successor the robot stops. */
static void excite_step(mamr_core_t *self, uint32_t t_us)
{
    mamr_excite_t *e = &self->excite;
    mamr_ctrl_t *c = self->ctrl;
    if (e->pending) {
        e->pending = 0;
        e->since_us = t_us;
    } else if ((uint32_t)(t_us - e->since_us) >= e->duration_us) {
        mamr_ctrl_stop(c);
        return;
    }
    c->brake1 = (uint8_t)((e->brakes & MAMR_OUTPUT_BRAKE1) != 0);
    c->brake2 = (uint8_t)((e->brakes & MAMR_OUTPUT_BRAKE2) != 0);
    c->drive_mN = e->drive_mN;
}

/* EXCITE command: armed, within the limits, not while the closed loop drives. */
static MAMR_NOINLINE uint8_t on_excite(mamr_core_t *self, const uint8_t *body, uint32_t now_us)
{
    mamr_msg_excite_t m;
    mamr_msg_excite_unpack(&m, body);
    uint8_t mode = self->ctrl->mode;
    int32_t fmax = self->params.v[MAMR_PARAM_EXCITE_MAX_MN];
    if (self->faults & MAMR_CORE_HALTING_FAULTS) {
        return MAMR_NAK_REASON_FAULT;
    }
    if (mode == MAMR_MODE_ALIGN || mode == MAMR_MODE_APPROACH_X || self->saving ||
        self->eeprom_dirty) {
        return MAMR_NAK_REASON_BUSY;
    }
    if (fmax == 0) {
        return MAMR_NAK_REASON_DISARMED;
    }
    if (m.brakes > (MAMR_OUTPUT_BRAKE1 | MAMR_OUTPUT_BRAKE2) || m.drive_mN > fmax ||
        m.drive_mN < -fmax || m.duration_ms == 0 ||
        m.duration_ms > self->params.v[MAMR_PARAM_EXCITE_MAX_MS]) {
        return MAMR_NAK_REASON_OUT_OF_RANGE;
    }
    self->excite.brakes = m.brakes;
    self->excite.drive_mN = m.drive_mN;
    self->excite.duration_us = (uint32_t)m.duration_ms * 1000u;
    self->excite.pending = 1;
    mamr_ctrl_excite(self->ctrl, now_us);
    return 0;
}

/* The actuator commands of a controller (mamr_core_outputs: the live one). */
static void outputs_of(const mamr_ctrl_t *c, mamr_outputs_t *out)
{
    out->brake1 = c->brake1;
    out->brake2 = c->brake2;
    out->drive_mN = c->drive_mN;
    out->mode = c->mode;
}

/* A step has decided: the HAL's hook switches the brakes now, before the reply is built. */
static void act(const mamr_core_t *self, const mamr_ctrl_t *c)
{
    if (self->on_outputs) {
        mamr_outputs_t out;
        outputs_of(c, &out);
        self->on_outputs(&out);
    }
}

#if MAMR_CORE_WORK_AHEAD
/* The controller buffer that is not the live one: where a step runs ahead. */
static mamr_ctrl_t *spec_ctrl(mamr_core_t *self)
{
    return self->ctrl == &self->ctrl_buf[0] ? &self->ctrl_buf[1] : &self->ctrl_buf[0];
}
#endif

/* mamr_ctrl_pose for this frame: the step run ahead when pose_end_in took it, else run now
 * on the body unpacked into *scratch. The brakes switch the moment the step is decided: before
 * the pose is unpacked. Returns the pose the step ran on (the run-ahead's own, not copied:
 * pose_yaw_in and pose_body_in unpacked it as the body arrived) and sets *accepted. */
static const mamr_msg_pose_t *pose_step(mamr_core_t *self, const uint8_t *body,
                                        mamr_msg_pose_t *scratch, uint32_t now_us,
                                        uint8_t *accepted)
{
#if MAMR_CORE_WORK_AHEAD
    uint8_t state = self->spec.state;
    self->spec.state = MAMR_CORE_SPEC_NONE;
    if (state == MAMR_CORE_SPEC_TAKEN) {
        *accepted = 1;
        return &self->spec.pose;
    }
    if (state == MAMR_CORE_SPEC_TAKEN_REFUSED) {
        *accepted = 0; /* the head refused it: x and y were not unpacked */
        mamr_msg_pose_unpack(scratch, body);
        return scratch;
    }
#endif
    mamr_msg_pose_unpack(scratch, body);
    *accepted = mamr_ctrl_pose(self->ctrl, &self->params, scratch, now_us);
    if (*accepted) {
        if (self->ctrl->mode == MAMR_MODE_EXCITE) {
            excite_step(self, scratch->t_us);
        }
        act(self, self->ctrl);
    }
    return scratch;
}

/* POSE: the brake decision first and the brakes switched by the hook; everything that does
 * not feed the brakes (the speed loop's trim, the seq bookkeeping, TELEMETRY) after it. */
static MAMR_NOINLINE void on_pose(mamr_core_t *self, const uint8_t *req, const uint8_t *body,
                                  uint32_t now_us)
{
    mamr_msg_pose_t scratch;
    uint8_t accepted;
    const mamr_msg_pose_t *pose = pose_step(self, body, &scratch, now_us, &accepted);
    if (accepted) {
        mamr_ctrl_pose_finish(self->ctrl, &self->params, pose);
    }
    uint16_t seq = mamr_get_u16le(req + 1);
    track_pose_seq(self, seq);
    if (!accepted) {
        count_error(self, &self->counters.pose_rejects, 1);
        return;
    }
    self->steps++;
    queue_telemetry(self, seq, pose->t_us);
}

/* GOAL: the four goal parameters at once, all or nothing. */
static uint8_t apply_goal(mamr_core_t *self, const uint8_t *body)
{
    mamr_msg_goal_t g;
    mamr_msg_goal_unpack(&g, body);
    mamr_params_t next = self->params;
    uint8_t r = mamr_params_set(&next, MAMR_PARAM_GOAL_X_UM, g.x_um);
    if (!r) r = mamr_params_set(&next, MAMR_PARAM_GOAL_Y_UM, g.y_um);
    if (!r) r = mamr_params_set(&next, MAMR_PARAM_GOAL_BETA_BAM, g.beta_bam);
    if (!r) r = mamr_params_set(&next, MAMR_PARAM_FREE_X, g.free_x);
    if (!r) self->params = next;
    return r;
}

/* Commands that change configuration; refused while driving so tuning never jolts the robot,
 * and while a save is being written so the image on its way to EEPROM stays the one asked for. */
static void on_config(mamr_core_t *self, const uint8_t *req, uint8_t id, const uint8_t *body)
{
    if (mamr_ctrl_driving(self->ctrl)) {
        nak(self, req, MAMR_NAK_REASON_BUSY);
        return;
    }
    if (self->saving || self->eeprom_dirty) {
        nak(self, req, MAMR_NAK_REASON_BUSY);
        return;
    }
    uint8_t r = 0;
    if (id == MAMR_MSG_GOAL) {
        r = apply_goal(self, body);
    } else if (id == MAMR_MSG_SET_PARAM) {
        mamr_msg_set_param_t s;
        mamr_msg_set_param_unpack(&s, body);
        r = mamr_params_set(&self->params, s.param_id, s.value);
    } else if (id == MAMR_MSG_SAVE_PARAMS) {
        self->eeprom_dirty = 1;
        if (self->confirm_saves) {
            self->saving = 1; /* answered by mamr_core_eeprom_saved once written and verified */
            self->save_req[0] = req[0];
            self->save_req[1] = req[1];
            self->save_req[2] = req[2];
            return;
        }
    } else {
        mamr_params_defaults(&self->params);
    }
    mamr_ctrl_refresh_goal(self->ctrl, &self->params);
    answer(self, req, r);
}

/* One CRC-valid payload: id, seq, body. Out of line, so that the per-byte path of
 * mamr_core_rx stays small (LTO would inline the whole controller into it and make every byte
 * save and restore its registers). */
static MAMR_NOINLINE void dispatch(mamr_core_t *self, const uint8_t *req, uint8_t body_len,
                                   uint32_t now_us)
{
    /* Before any frame changes the parameters or the controller. Not a POSE of the right
     * length: mamr_core_rx hands those to on_pose (one of another length is refused here). */
    mamr_ctrl_catch_up(self->ctrl, &self->params);
    uint8_t id = req[0];
    const uint8_t *body = req + MAMR_FRAME_HEADER_LEN;
    int16_t want = mamr_msg_request_len(id);
    if (want < 0 || want != body_len) {
        count_error(self, &self->counters.unknown_msgs, 1);
        nak(self, req, want < 0 ? (id & 0x80u ? MAMR_NAK_REASON_NOT_FOR_ROBOT
                                              : MAMR_NAK_REASON_UNKNOWN_MSG)
                                : MAMR_NAK_REASON_BAD_LENGTH);
        return;
    }
    switch (id) {
    case MAMR_MSG_START:
        /* The one hook of the board's faults in the control path: a halted board stays so. */
        if (self->faults & MAMR_CORE_HALTING_FAULTS) {
            nak(self, req, MAMR_NAK_REASON_FAULT);
        } else if (self->saving || self->eeprom_dirty) {
            nak(self, req, MAMR_NAK_REASON_BUSY);
        } else {
            mamr_ctrl_start(self->ctrl, now_us);
            answer(self, req, 0);
        }
        break;
    case MAMR_MSG_CLEAR_FAULTS:
        /* Only what is gone clears: a driver that still does not answer stays latched. */
        set_faults(self, self->faults_active);
        answer(self, req, self->faults & MAMR_CORE_HALTING_FAULTS ? MAMR_NAK_REASON_FAULT : 0);
        break;
    case MAMR_MSG_STOP:
        mamr_ctrl_stop(self->ctrl);
        answer(self, req, 0);
        break;
    case MAMR_MSG_EXCITE:
        answer(self, req, on_excite(self, body, now_us));
        break;
    case MAMR_MSG_GET_PARAM:
        if (body[0] < MAMR_PARAM_COUNT) {
            reply(self, MAMR_MSG_PARAM, req, body[0]);
        } else {
            nak(self, req, MAMR_NAK_REASON_BAD_PARAM_ID);
        }
        break;
    case MAMR_MSG_INFO_REQ:
        reply(self, MAMR_MSG_INFO, req, 0);
        self->tel_compact_left = 0; /* a host that just (re)connected gets a full one next */
        break;
    default: /* GOAL, SET_PARAM, SAVE_PARAMS, LOAD_DEFAULTS */
        on_config(self, req, id, body);
        break;
    }
}

/* Work ahead on a POSE while the rest of its frame arrives (MAMR_CORE_WORK_AHEAD, mamr_core.h):
 * protocol 5 sends the capture time, yaw and valid flag first, so x, y, CRC and delimiter (at
 * least eleven byte-times) are still on the wire when the step's head runs on a copy of the
 * controller; the rest follows once the body is in, and the frame's end takes the result. */

#if MAMR_CORE_WORK_AHEAD
/* Decoded length of a POSE frame once its capture time, yaw and valid flag are in. */
#define POSE_YAW_IN_LEN (MAMR_FRAME_HEADER_LEN + MAMR_POSE_VALID_OFS + 1u)
MAMR_STATIC_ASSERT(MAMR_POSE_T_US_OFS + 4u <= MAMR_POSE_VALID_OFS &&
                       MAMR_POSE_YAW_BAM_OFS + 2u <= MAMR_POSE_VALID_OFS &&
                       MAMR_POSE_VALID_OFS + 1u <= MAMR_POSE_X_UM_OFS &&
                       MAMR_POSE_VALID_OFS + 1u <= MAMR_POSE_Y_UM_OFS,
                   pose_time_yaw_and_valid_arrive_before_the_position);

/* A POSE frame's capture time, yaw and valid flag are in: copy the controller and run the
 * step's head on the copy (mamr_ctrl_pose_head: the tracker), with eleven byte-times to spare,
 * and take the stream-timeout test for it (pose_end_in takes the step only if the test reads
 * the same at the frame's end). An invalid pose runs no step: nothing to work on. Not in
 * EXCITE (its step applies the host's command, which frames may change). */
static MAMR_NOINLINE void pose_yaw_in(mamr_core_t *self, uint32_t now_us)
{
    const uint8_t *body = self->rx.buf + MAMR_FRAME_HEADER_LEN;
    if (body[MAMR_POSE_VALID_OFS] != 1u || self->ctrl->mode == MAMR_MODE_EXCITE) {
        return;
    }
    mamr_core_spec_t *s = &self->spec;
    mamr_ctrl_t *c = spec_ctrl(self);
    mamr_ctrl_catch_up(self->ctrl, &self->params); /* once, not on the copy */
    *c = *self->ctrl;
    s->gen = self->ctrl_gen;
    s->stale = mamr_ctrl_stream_stale(c, &self->params, now_us);
    s->timeout_us = mamr_ctrl_timeout_us(&self->params); /* the frame end's test, made ready */
    s->pose.t_us = mamr_get_u32le(body + MAMR_POSE_T_US_OFS);
    s->pose.yaw_bam = mamr_get_u16le(body + MAMR_POSE_YAW_BAM_OFS);
    s->pose.valid = 1u;
    s->state = mamr_ctrl_pose_head(c, &self->params, s->pose.t_us, s->pose.yaw_bam, 1u, s->stale)
                   ? MAMR_CORE_SPEC_HEAD
                   : MAMR_CORE_SPEC_REFUSED;
}

/* Decoded length of a POSE frame once its body is in (the CRC's two bytes to come). */
#define POSE_BODY_IN_LEN (MAMR_FRAME_HEADER_LEN + MAMR_MSG_POSE_LEN)

/* A POSE frame's body is in: run the rest of its step on the copy, if the controller has not
 * changed since it was made. A position out of range, which mamr_ctrl_pose refuses before the
 * head, leaves nothing to take: the step runs at the frame's end. */
static MAMR_NOINLINE void pose_body_in(mamr_core_t *self, uint32_t now_us)
{
    mamr_core_spec_t *s = &self->spec;
    if (s->gen != self->ctrl_gen) {
        s->state = MAMR_CORE_SPEC_NONE;
        return;
    }
    const uint8_t *body = self->rx.buf + MAMR_FRAME_HEADER_LEN;
    s->pose.x_um = (int32_t)mamr_get_u32le(body + MAMR_POSE_X_UM_OFS);
    s->pose.y_um = (int32_t)mamr_get_u32le(body + MAMR_POSE_Y_UM_OFS);
    s->state = mamr_ctrl_pose_rest(spec_ctrl(self), &self->params, &s->pose, now_us)
                   ? MAMR_CORE_SPEC_ACCEPTED
                   : MAMR_CORE_SPEC_NONE;
}

/* A POSE frame ended (CRC good) with its step run ahead: take it, before the time poll and
 * on_pose, if they would have run the same step (the same function of the same values): the
 * frame has a POSE's length (mamr_core_rx hands it to on_pose, whose step would run now),
 * nothing bumped ctrl_gen since the copy, and the stream is not late (then poll_ctrl changes
 * nothing and the stream-timeout test reads 0) while the step was given 0 too (the parameters
 * change only by frames, and none came between). A late stream, rare, is left to the poll and
 * on_pose.
 * Taken, the brakes switch now, the step's HAL time stamp is made now's and the copy becomes
 * the controller (a pointer, no copy back); pose_step only hands over the pose. 1 if taken:
 * the time poll, which would change nothing, is then skipped. */
static MAMR_NOINLINE uint8_t pose_end_in(mamr_core_t *self, uint32_t now_us)
{
    mamr_core_spec_t *s = &self->spec;
    uint8_t state = s->state;
    if ((state != MAMR_CORE_SPEC_ACCEPTED && state != MAMR_CORE_SPEC_REFUSED) || s->stale ||
        s->gen != self->ctrl_gen || self->rx.len != POSE_FRAME_LEN ||
        (uint32_t)(now_us - self->ctrl->last_rx_us) > s->timeout_us) { /* stream_late */
        return 0;
    }
    mamr_ctrl_t *c = spec_ctrl(self);
    if (state == MAMR_CORE_SPEC_ACCEPTED) {
        c->last_rx_us = now_us;
        act(self, c);
        s->state = MAMR_CORE_SPEC_TAKEN;
    } else {
        s->state = MAMR_CORE_SPEC_TAKEN_REFUSED; /* as the refusal left it */
    }
    self->ctrl = c;
    return 1;
}
#endif

/* The HAL's side of time passing (the pose timeout): SAFE if the stream went silent. A change
 * of mode is the only change it makes, and it invalidates a step run ahead. */
static void poll_ctrl(mamr_core_t *self, uint32_t now_us)
{
    uint8_t mode = self->ctrl->mode;
    mamr_ctrl_poll(self->ctrl, &self->params, now_us);
    if (self->ctrl->mode != mode) {
        self->ctrl_gen++;
    }
}

void mamr_core_rx(mamr_core_t *self, const uint8_t *bytes, uint16_t n, uint32_t now_us)
{
    for (uint16_t i = 0; i < n; i++) {
        uint8_t event = mamr_frame_rx_byte(&self->rx, bytes[i]);
        if (event == MAMR_FRAME_NONE) {
#if MAMR_CORE_WORK_AHEAD
            if (self->rx.buf[0] == MAMR_MSG_POSE) {
                /* once each (a COBS code byte leaves the length as it was) */
                if (self->rx.len == POSE_YAW_IN_LEN && self->spec.state == MAMR_CORE_SPEC_NONE) {
                    pose_yaw_in(self, now_us);
                } else if (self->rx.len == POSE_BODY_IN_LEN &&
                           self->spec.state == MAMR_CORE_SPEC_HEAD) {
                    pose_body_in(self, now_us);
                }
            }
#endif
            continue;
        }
        switch (event) {
        case MAMR_FRAME_OK:
            /* Time first, so a frame that arrives after a silent gap still finds the robot
             * SAFE even if the HAL never polled in between. Once per frame, not per call: a
             * byte that completes nothing changes no state, and the HAL polls every loop. */
#if MAMR_CORE_WORK_AHEAD
            /* A step pose_end_in takes was taken because this poll would change nothing. */
            if (self->rx.buf[0] != MAMR_MSG_POSE || !pose_end_in(self, now_us)) {
                poll_ctrl(self, now_us);
            }
#else
            poll_ctrl(self, now_us);
#endif
            self->frames++;
            if (self->rx.buf[0] == MAMR_MSG_POSE && self->rx.len == POSE_FRAME_LEN) {
                /* the common frame, without the dispatch's entry (its registers: ~80 cycles) */
                mamr_ctrl_catch_up(self->ctrl, &self->params); /* as the dispatch would */
                on_pose(self, self->rx.buf, self->rx.buf + MAMR_FRAME_HEADER_LEN, now_us);
            } else {
                dispatch(self, self->rx.buf,
                         (uint8_t)(self->rx.len - MAMR_FRAME_HEADER_LEN - MAMR_FRAME_CRC_LEN),
                         now_us);
            }
            break;
        case MAMR_FRAME_ERR_CRC:
            count_error(self, &self->counters.crc_errors, 1);
            break;
        case MAMR_FRAME_ERR_COBS:
        case MAMR_FRAME_ERR_SHORT:
        case MAMR_FRAME_ERR_LONG:
            count_error(self, &self->counters.framing_errors, 1);
            break;
        default:
            break;
        }
#if MAMR_CORE_WORK_AHEAD
        /* work ahead is for the frame that just ended only */
        self->spec.state = MAMR_CORE_SPEC_NONE;
#endif
    }
}

void mamr_core_poll(mamr_core_t *self, uint32_t now_us)
{
    poll_ctrl(self, now_us);
}

void mamr_core_idle(mamr_core_t *self)
{
    mamr_ctrl_catch_up(self->ctrl, &self->params);
}

/* Body of a queued answer; returns its message id (the body length follows from it). */
static uint8_t reply_body(const mamr_core_t *self, const mamr_reply_t *r, uint8_t *body,
                          uint8_t *len)
{
    if (r->msg == MAMR_MSG_INFO) {
        const mamr_board_t *b = &self->board;
        mamr_msg_info_t m = {MAMR_FW_VERSION, MAMR_PROTOCOL_VERSION, MAMR_PROTOCOL_HASH,
                             mamr_lut_spec_hash(), self->eeprom_status, self->ctrl->mode,
                             MAMR_PARAM_COUNT, self->faults, b->reset_flags, b->protection,
                             b->bus_recoveries, b->uart_overruns, b->uart_frame_errors,
                             MAMR_LAW};
        mamr_msg_info_pack(&m, body);
        *len = MAMR_MSG_INFO_LEN;
    } else if (r->msg == MAMR_MSG_PARAM) {
        mamr_param_spec_t spec = {0, 0, 0};
        mamr_param_spec(r->arg, &spec);
        mamr_msg_param_t m = {r->arg, self->params.v[r->arg], spec.min_value, spec.max_value,
                              spec.default_value};
        mamr_msg_param_pack(&m, body);
        *len = MAMR_MSG_PARAM_LEN;
    } else if (r->msg == MAMR_MSG_NAK) {
        mamr_msg_nak_t m = {r->req_id, r->req_seq, r->arg};
        mamr_msg_nak_pack(&m, body);
        *len = MAMR_MSG_NAK_LEN;
    } else {
        mamr_msg_ack_t m = {r->req_id, r->req_seq};
        mamr_msg_ack_pack(&m, body);
        *len = MAMR_MSG_ACK_LEN;
    }
    return r->msg;
}

/* Where tx_overruns sits in the tail: a rise of it alone does not call for a full one (it
 * rises when the link is saturated, and full replies would saturate it more); the next full
 * one carries it, at most MAMR_TELEMETRY_FULL_EVERY steps later. */
#define TAIL_TX_OVERRUNS (MAMR_TELEMETRY_TX_OVERRUNS_OFS - MAMR_MSG_TELEMETRY_COMPACT_LEN)
MAMR_STATIC_ASSERT(TAIL_TX_OVERRUNS >= 1u && TAIL_TX_OVERRUNS + 2u < MAMR_TELEMETRY_TAIL_LEN,
                   tx_overruns_sits_inside_the_tail);

/* Copy n >= 1 bytes from to last; nonzero if any differed. The pointers are opaque to the
 * compiler: knowing both inside one struct, it would index them from one register pair and
 * recompute the other's address every byte (13 cycles a byte against 11). */
static uint8_t sync_bytes(uint8_t *last, const uint8_t *from, uint8_t n)
{
    MAMR_OPAQUE_PTR(last);
    MAMR_OPAQUE_PTR(from);
    uint8_t diff = 0;
    do {
        uint8_t b = *from++;
        diff |= (uint8_t)(b ^ *last);
        *last++ = b;
    } while (--n);
    return diff;
}

/* The TELEMETRY tail (what the compact one leaves out) packed at tail, straight from where
 * the values live. */
static void pack_telemetry_tail(const mamr_core_t *self, uint8_t *tail)
{
    const mamr_counters_t *k = &self->counters;
    uint8_t *b = tail - MAMR_MSG_TELEMETRY_COMPACT_LEN; /* the offsets are the full body's */
    mamr_put_u16le(b + MAMR_TELEMETRY_CRC_ERRORS_OFS, k->crc_errors);
    mamr_put_u16le(b + MAMR_TELEMETRY_FRAMING_ERRORS_OFS, k->framing_errors);
    mamr_put_u16le(b + MAMR_TELEMETRY_UNKNOWN_MSGS_OFS, k->unknown_msgs);
    mamr_put_u16le(b + MAMR_TELEMETRY_POSE_REJECTS_OFS, k->pose_rejects);
    mamr_put_u16le(b + MAMR_TELEMETRY_POSE_GAPS_OFS, k->pose_gaps);
    mamr_put_u16le(b + MAMR_TELEMETRY_TX_OVERRUNS_OFS, k->tx_overruns);
    b[MAMR_TELEMETRY_FAULTS_OFS] = self->faults;
    mamr_put_u16le(b + MAMR_TELEMETRY_UART_OVERRUNS_OFS, self->board.uart_overruns);
    mamr_put_u16le(b + MAMR_TELEMETRY_UART_FRAME_ERRORS_OFS, self->board.uart_frame_errors);
    b[MAMR_TELEMETRY_HALT_REASON_OFS] = self->tel_halt_reason;
    b[MAMR_TELEMETRY_ATTEMPTS_OFS] = self->tel_attempts;
}

/* Full or compact TELEMETRY for a body whose head is packed and whose tail (what the compact
 * one leaves out) goes at tail: the compact one when the host already has this tail
 * (tx_overruns aside) and the full one is not due; else the full one, its tail packed. A tail
 * not marked since it was last compared is the host's (the compare is then skipped); a
 * compared one is remembered either way: it differs only in tx_overruns when the compact one
 * goes, which is never compared. */
static uint8_t telemetry_kind(mamr_core_t *self, uint8_t *tail)
{
    if (!self->tel_tail_dirty && self->tel_compact_left) {
        self->tel_compact_left--;
        return MAMR_MSG_TELEMETRY_COMPACT;
    }
    pack_telemetry_tail(self, tail);
    self->tel_tail_dirty = 0;
    uint8_t *last = self->tel_tail;
    uint8_t diff = sync_bytes(last, tail, TAIL_TX_OVERRUNS);
    last[TAIL_TX_OVERRUNS] = tail[TAIL_TX_OVERRUNS];
    last[TAIL_TX_OVERRUNS + 1u] = tail[TAIL_TX_OVERRUNS + 1u];
    diff |= sync_bytes(last + TAIL_TX_OVERRUNS + 2u, tail + TAIL_TX_OVERRUNS + 2u,
                       (uint8_t)(MAMR_TELEMETRY_TAIL_LEN - TAIL_TX_OVERRUNS - 2u));
    if (!diff && self->tel_compact_left) {
        self->tel_compact_left--;
        return MAMR_MSG_TELEMETRY_COMPACT;
    }
    self->tel_compact_left = (uint8_t)(MAMR_TELEMETRY_FULL_EVERY - 1);
    return MAMR_MSG_TELEMETRY;
}

/* Encode the next frame to send into tx_buf: answers first, then telemetry. */
static void load_next_frame(mamr_core_t *self)
{
    /* Packed straight into the frame buffer where the encoder wants the body, so it is not
     * copied there (mamr_frame_encode leaves a body already in place alone). */
    uint8_t *body = self->tx_buf + MAMR_FRAME_BODY_AT;
    uint8_t len = 0;
    uint8_t id;
    if (self->reply_count) {
        id = reply_body(self, &self->replies[self->reply_head], body, &len);
        self->reply_head = (uint8_t)((self->reply_head + 1u) % MAMR_CORE_REPLY_SLOTS);
        self->reply_count--;
    } else if (self->telemetry_pending) {
        mamr_msg_telemetry_compact_pack(&self->telemetry, body);
        id = telemetry_kind(self, body + MAMR_MSG_TELEMETRY_COMPACT_LEN);
        len = id == MAMR_MSG_TELEMETRY ? MAMR_MSG_TELEMETRY_LEN : MAMR_MSG_TELEMETRY_COMPACT_LEN;
        self->telemetry_pending = 0;
    } else {
        return;
    }
    self->tx_len = (uint8_t)mamr_frame_encode(self->tx_buf, sizeof self->tx_buf, id,
                                              self->tx_seq++, body, len);
    self->tx_pos = 0;
}

uint16_t mamr_core_tx_pending(mamr_core_t *self, const uint8_t **bytes)
{
    if (self->tx_pos >= self->tx_len) {
        self->tx_len = 0;
        self->tx_pos = 0;
        if (!self->reply_count && !self->telemetry_pending) {
            return 0; /* the common case, every HAL loop: skip the encoder's call */
        }
        load_next_frame(self);
    }
    *bytes = self->tx_buf + self->tx_pos;
    return (uint16_t)(self->tx_len - self->tx_pos);
}

void mamr_core_tx_sent(mamr_core_t *self, uint16_t n)
{
    uint16_t left = (uint16_t)(self->tx_len - self->tx_pos);
    self->tx_pos = (uint8_t)(self->tx_pos + (n < left ? n : left));
}

uint16_t mamr_core_tx(mamr_core_t *self, uint8_t *out, uint16_t cap)
{
    uint16_t n = 0;
    while (n < cap) {
        const uint8_t *from;
        uint16_t run = mamr_core_tx_pending(self, &from);
        if (run == 0) {
            break;
        }
        /* Copy what fits in one tight loop instead of re-checking the frame state per byte. */
        if (run > (uint16_t)(cap - n)) {
            run = (uint16_t)(cap - n);
        }
        for (uint16_t i = 0; i < run; i++) {
            out[n + i] = from[i];
        }
        n = (uint16_t)(n + run);
        mamr_core_tx_sent(self, run);
    }
    return n;
}

void mamr_core_on_outputs(mamr_core_t *self, mamr_core_outputs_fn fn)
{
    self->on_outputs = fn;
}

void mamr_core_outputs(const mamr_core_t *self, mamr_outputs_t *out)
{
    outputs_of(self->ctrl, out);
}

void mamr_core_set_compute_us(mamr_core_t *self, uint16_t us)
{
    if (self->telemetry_pending) {
        self->telemetry.compute_us = us;
    }
}

uint16_t mamr_core_steps(const mamr_core_t *self)
{
    return self->steps;
}

uint16_t mamr_core_frames(const mamr_core_t *self)
{
    return self->frames;
}

uint8_t mamr_core_step_waiting(const mamr_core_t *self)
{
#if MAMR_CORE_WORK_AHEAD
    /* From its first byte: the head runs at the valid flag, and a pass of work held up just
     * before it pushes the body's last byte (and the brakes) back as much. A step worked ahead
     * always waits inside its frame (the frame's end or error ends it). */
    return self->rx.code != 0 && self->rx.len != 0 && self->rx.buf[0] == MAMR_MSG_POSE;
#else
    (void)self;
    return 0;
#endif
}

uint8_t mamr_core_eeprom_dirty(const mamr_core_t *self)
{
    return self->eeprom_dirty;
}

uint16_t mamr_core_eeprom_image(mamr_core_t *self, uint8_t *out, uint16_t cap)
{
    uint16_t n = mamr_params_store(&self->params, out, cap);
    if (n) {
        self->eeprom_dirty = 0;
    }
    return n;
}

uint8_t mamr_core_eeprom_take(mamr_core_t *self, uint16_t *crc)
{
    if (!self->eeprom_dirty) {
        return 0;
    }
    self->eeprom_dirty = 0;
    *crc = mamr_params_image_crc(&self->params);
    return 1;
}

uint8_t mamr_core_eeprom_byte(const mamr_core_t *self, uint8_t i, uint16_t crc)
{
    return mamr_params_image_byte(&self->params, i, crc);
}

void mamr_core_faults(mamr_core_t *self, uint8_t active)
{
    self->faults_active = active;
    set_faults(self, (uint8_t)(self->faults | active));
    mamr_ctrl_t *c = self->ctrl;
    if ((self->faults & MAMR_CORE_HALTING_FAULTS) && c->mode != MAMR_MODE_SAFE &&
        c->mode != MAMR_MODE_STOPPED) {
        mamr_ctrl_stop(c); /* drive off, both brakes on */
        c->mode = MAMR_MODE_SAFE;
        self->ctrl_gen++; /* a step run ahead on the controller before this is not taken */
    }
}

void mamr_core_set_board(mamr_core_t *self, const mamr_board_t *board)
{
    if (board->uart_overruns != self->board.uart_overruns ||
        board->uart_frame_errors != self->board.uart_frame_errors) {
        self->tel_tail_dirty = 1; /* the two of its fields in the tail */
    }
    self->board = *board;
}

void mamr_core_confirm_saves(mamr_core_t *self)
{
    self->confirm_saves = 1;
}

void mamr_core_eeprom_saved(mamr_core_t *self, uint8_t ok)
{
    if (!self->saving) {
        return;
    }
    self->saving = 0;
    set_faults(self, ok ? (uint8_t)(self->faults & ~MAMR_FAULT_EEPROM)
                        : (uint8_t)(self->faults | MAMR_FAULT_EEPROM));
    answer(self, self->save_req, ok ? 0 : MAMR_NAK_REASON_EEPROM);
}

uint8_t mamr_core_fault_flags(const mamr_core_t *self)
{
    return self->faults;
}

uint8_t mamr_core_mode(const mamr_core_t *self)
{
    return self->ctrl->mode;
}

uint8_t mamr_core_eeprom_status(const mamr_core_t *self)
{
    return self->eeprom_status;
}

void mamr_core_counters(const mamr_core_t *self, mamr_counters_t *out)
{
    *out = self->counters;
}

uint8_t mamr_core_param(const mamr_core_t *self, uint8_t id, int32_t *value)
{
    if (id >= MAMR_PARAM_COUNT) {
        return 0;
    }
    *value = self->params.v[id];
    return 1;
}
