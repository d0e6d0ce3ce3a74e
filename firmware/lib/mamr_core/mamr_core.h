/* mamr firmware core: the whole robot behind four calls, with no hardware and no globals.
 *
 * The sketch (firmware/src), the host SIL library and the fuzzers all drive the same object:
 *   bytes in    mamr_core_rx(self, bytes, n, now_us)   serial bytes; a valid POSE runs one
 *                                                      control step and queues TELEMETRY
 *   time        mamr_core_poll(self, now_us)           pose timeout -> SAFE
 *   bytes out   mamr_core_tx(self, out, cap)           encoded frames to send, drained in pieces
 *   actuators   mamr_core_outputs(self, &out)          brakes and drive command to apply
 * Time is HAL microseconds (uint32_t, wrapping, compared by unsigned difference); the core never
 * reads a clock. Parameters persist through an EEPROM image the HAL loads and stores.
 *
 * The struct is public only so the sketch can allocate it statically; treat it as opaque.
 * ctypes users allocate mamr_core_sizeof() bytes. */
#ifndef MAMR_CORE_H
#define MAMR_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "mamr_ctrl.h"
#include "mamr_frame.h"
#include "mamr_params.h"
#include "mamr_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define MAMR_FW_VERSION 0x0100u /* major * 256 + minor, reported in INFO */
#define MAMR_CORE_REPLY_SLOTS 4u /* queued ACK/NAK/PARAM/INFO answers */

/* TELEMETRY_COMPACT (docs/protocol.md): a step is answered by the full TELEMETRY at least
 * every MAMR_TELEMETRY_FULL_EVERY-th step (1..255; 1 = always full, protocol 4's reply), and
 * whenever the fields the compact one leaves out (tx_overruns aside) differ from the last full
 * one sent; by the compact one otherwise. 10: a host that lost a full one is right again within 10 steps. */
#ifndef MAMR_TELEMETRY_FULL_EVERY
#define MAMR_TELEMETRY_FULL_EVERY 10
#endif
/* Bytes of TELEMETRY the compact one leaves out (counters, faults, halt reason, attempts). */
#define MAMR_TELEMETRY_TAIL_LEN (MAMR_MSG_TELEMETRY_LEN - MAMR_MSG_TELEMETRY_COMPACT_LEN)

/* Actuator commands for the HAL. */
typedef struct {
    uint8_t brake1;   /* 1 = energise brake 1 (+y_r side, the robot's left) */
    uint8_t brake2;   /* 1 = energise brake 2 (-y_r side, the robot's right) */
    int16_t drive_mN; /* drive wheel force [mN]; + pushes forward along +x_r */
    uint8_t mode;     /* MAMR_MODE_* (for the status LED) */
} mamr_outputs_t;

/* A queued answer to a command, encoded when the link has room. */
typedef struct {
    uint8_t msg;     /* MAMR_MSG_ACK, _NAK, _PARAM or _INFO */
    uint8_t req_id;  /* id of the request */
    uint16_t req_seq;/* seq of the request */
    uint8_t arg;     /* NAK reason, or PARAM id */
} mamr_reply_t;

/* Link error counters (uint16, wrapping), reported in the full TELEMETRY (a compact one stands
 * on the last full one: a change but tx_overruns calls for a full one). */
typedef struct {
    uint16_t crc_errors;     /* frames with a bad CRC */
    uint16_t framing_errors; /* bad COBS, too short or too long */
    uint16_t unknown_msgs;   /* unknown id or wrong body length */
    uint16_t pose_rejects;   /* POSE frames refused by validation */
    uint16_t pose_gaps;      /* POSE seq numbers skipped */
    uint16_t tx_overruns;    /* robot frames dropped because the link was busy */
} mamr_counters_t;

/* What the HAL knows about the board around the core, reported in TELEMETRY and INFO. */
typedef struct {
    uint16_t uart_overruns;     /* received bytes lost (UART overrun or RX ring full) */
    uint16_t uart_frame_errors; /* received bytes with a UART framing error */
    uint16_t bus_recoveries;    /* stuck I2C bus clocked free */
    uint8_t reset_flags;        /* MAMR_RESET_FLAG_* found at boot (0 = unknown) */
    uint8_t protection;         /* MAMR_PROTECTION_* of this build */
} mamr_board_t;

/* Optional HAL hook: called with the new actuator commands the moment a control step has
 * decided the brakes, before the speed loop's drive trim, the step's bookkeeping and its
 * TELEMETRY, so the HAL can switch the brakes within microseconds of the POSE frame's end
 * (mamr_core_on_outputs). Its drive_mN is the law's, before the trim: the final drive is what
 * mamr_core_outputs gives after mamr_core_rx returns. */
typedef void (*mamr_core_outputs_fn)(const mamr_outputs_t *out);

/* EXCITE: the host's open-loop command (docs/protocol.md). */
typedef struct {
    uint32_t duration_us;  /* how long the command holds, on the poses' capture clock [us] */
    uint32_t since_us;     /* capture time of the step that applied it [us] */
    int16_t drive_mN;      /* drive force [mN] */
    uint8_t brakes;        /* MAMR_OUTPUT_* bits */
    uint8_t pending;       /* 1 = received, applied by the next accepted pose */
} mamr_excite_t;

/* Work ahead on a POSE while the rest of its frame arrives (mamr_core.c, docs/hardware.md):
 * on a copy of the controller, the step's head once its capture time, yaw and valid flag are
 * in, the rest of the brake decision once its body is in. Worth it where a byte takes
 * longer than the work's share (250 and 500 kBd: the brakes switch sooner); it costs CPU a pose
 * (the copies and checks), so builds whose pose rate the CPU limits may set 0. */
#ifndef MAMR_CORE_WORK_AHEAD
#define MAMR_CORE_WORK_AHEAD 1
#endif

/* A POSE's control step run ahead on a copy of the controller: its head (mamr_ctrl_pose_head)
 * once the capture time, yaw and valid flag are in, the rest the moment the frame's body is in
 * (CRC and delimiter, three byte-times, still on the wire), taken at the frame's end only if
 * what it read is still the same then: the same function of the same values. */
#define MAMR_CORE_SPEC_NONE 0u     /* nothing run ahead for the frame being received */
#define MAMR_CORE_SPEC_HEAD 1u     /* the controller copied and the head run on the copy */
#define MAMR_CORE_SPEC_ACCEPTED 2u /* the rest run: accepted, the copy holds the step's result */
#define MAMR_CORE_SPEC_REFUSED 3u  /* the head refused it (the copy as mamr_ctrl_pose leaves it) */
#define MAMR_CORE_SPEC_TAKEN 4u    /* accepted and taken at the frame's end, before the dispatch */
#define MAMR_CORE_SPEC_TAKEN_REFUSED 5u /* refused, and that taken at the frame's end */
typedef struct {
    uint8_t state;      /* MAMR_CORE_SPEC_*; the copy is the core's other ctrl_buf */
    uint8_t gen;        /* the core's ctrl_gen when the controller was copied */
    uint8_t stale;      /* mamr_ctrl_stream_stale when the copy was made (the step's) */
    uint32_t timeout_us; /* timeout_ms in us, for the frame end's stream-timeout test */
    mamr_msg_pose_t pose; /* the frame's pose, filled as its fields arrive */
} mamr_core_spec_t;

/* Faults that halt the robot and refuse START until CLEAR_FAULTS. */
#define MAMR_CORE_HALTING_FAULTS (MAMR_FAULT_DRIVE | MAMR_FAULT_RESET)

typedef struct mamr_core {
    mamr_params_t params;     /* RAM parameters (MAMR_PARAM_* ids) */
#if MAMR_CORE_WORK_AHEAD
    mamr_ctrl_t *ctrl;        /* controller state and outputs: one of ctrl_buf */
    /* The controller and a second one where a POSE's step runs ahead on a copy: taken, it
     * becomes the live one (no copy back). */
    mamr_ctrl_t ctrl_buf[2];
#else
    /* controller state and outputs: an array of one, so self->ctrl reads as a pointer (as
     * with the work ahead) at a fixed place (no pointer to load) */
    mamr_ctrl_t ctrl[1];
#endif
    mamr_ctrl_memo_t ctrl_memo; /* the controller's memos (ctrl.memo points here) */
    mamr_frame_rx_t rx;       /* frame being received */
    mamr_counters_t counters; /* link and pose error counters */
    mamr_msg_telemetry_compact_t telemetry; /* last step's report: the head (the tail is
                                             * packed when it is encoded) */
    uint8_t tel_halt_reason;        /* the step's halt_reason and attempts, for the tail */
    uint8_t tel_attempts;
    uint8_t telemetry_pending;      /* 1 = telemetry not yet encoded */
    uint8_t tel_compact_left; /* compact TELEMETRY allowed before the next full one (0 = full) */
    uint8_t tel_tail[MAMR_TELEMETRY_TAIL_LEN]; /* the tail of the last full TELEMETRY sent */
    uint8_t tel_tail_dirty;   /* 1 = a tail value may differ from tel_tail (mamr_core.c) */
    mamr_reply_t replies[MAMR_CORE_REPLY_SLOTS]; /* FIFO of answers */
    uint8_t reply_head;       /* index of the oldest answer */
    uint8_t reply_count;      /* answers queued */
    uint8_t tx_buf[MAMR_FRAME_MAX_ENCODED + 1u]; /* frame being sent (with delimiter) */
    uint8_t tx_len;           /* bytes of tx_buf in use */
    uint8_t tx_pos;           /* bytes of tx_buf already handed to the HAL */
    uint16_t tx_seq;          /* seq of the next robot frame */
    uint16_t last_pose_seq;   /* seq of the previous POSE frame (gap counting) */
    uint8_t have_pose_seq;    /* 1 = last_pose_seq is meaningful */
    uint8_t eeprom_status;    /* MAMR_EEPROM_STATUS_* found by init */
    uint8_t eeprom_dirty;     /* 1 = SAVE_PARAMS asked the HAL to persist the image */
    uint16_t steps;           /* control steps run (wraps) */
    uint16_t frames;          /* CRC-valid frames handled (wraps) */
    /* Board faults (kept here, not in the controller: the HAL reports, the core latches). */
    mamr_board_t board;       /* last report of the HAL */
    uint8_t faults;           /* MAMR_FAULT_* latched until CLEAR_FAULTS */
    uint8_t faults_active;    /* MAMR_FAULT_* whose cause the HAL reports as present now */
    uint8_t confirm_saves;    /* 1 = the HAL confirms saves: SAVE_PARAMS is ACKed after them */
    uint8_t saving;           /* 1 = a confirmed save is in progress (config refused BUSY) */
    uint8_t save_req[3];      /* id and seq of that SAVE_PARAMS, for its ACK or NAK */
    mamr_core_outputs_fn on_outputs; /* HAL hook run right after each control step, or NULL */
    mamr_excite_t excite;     /* the open-loop command of mode EXCITE */
    /* Changes whenever something outside a frame's own handling changes the controller (the
     * HAL's poll and faults), so a step run ahead on an older copy is not taken. */
    uint8_t ctrl_gen;
#if MAMR_CORE_WORK_AHEAD
    mamr_core_spec_t spec;    /* the frame being received: its step run ahead */
#endif
} mamr_core_t;

/* sizeof(mamr_core_t), for callers that allocate it (ctypes). */
size_t mamr_core_sizeof(void);

/* Reset state (IDLE, outputs off) and load parameters from an EEPROM image. A NULL, blank,
 * short or corrupt image gives the defaults; INFO.eeprom_status says which. */
void mamr_core_init(mamr_core_t *self, const uint8_t *eeprom_image, uint16_t len);

/* Bytes received from the serial link at HAL time now_us. */
void mamr_core_rx(mamr_core_t *self, const uint8_t *bytes, uint16_t n, uint32_t now_us);

/* Let time pass: a driving robot with no valid pose for timeout_ms goes SAFE. */
void mamr_core_poll(mamr_core_t *self, uint32_t now_us);

/* Spare time, once the last step's TELEMETRY is on its way: run the work the step left for
 * later (the speed loop's integration of its interval, mamr_ctrl_catch_up). Optional: the
 * next frame runs it first if this did not; when it runs changes no result. */
void mamr_core_idle(mamr_core_t *self);

/* Have fn called with the outputs right after every control step, inside mamr_core_rx, before
 * the step's TELEMETRY is snapshot (NULL: no hook, the host builds' default). The HAL still
 * applies mamr_core_outputs every loop; the hook only applies them sooner. fn must be short
 * (pin writes): it runs inside the receive path. */
void mamr_core_on_outputs(mamr_core_t *self, mamr_core_outputs_fn fn);

/* Copy up to cap encoded bytes to send into out; returns how many (0 = nothing to send). */
uint16_t mamr_core_tx(mamr_core_t *self, uint8_t *out, uint16_t cap);

/* The same without the copy (the UNO's HAL: straight from the core's frame buffer into the UART
 * ring): the unsent bytes of the current frame, encoding the next one first if it is done;
 * returns their count (0 = nothing to send) and points *bytes at them. They stay valid until
 * mamr_core_tx_sent or the next call; mamr_core_tx_sent(n) marks the first n as handed over. */
uint16_t mamr_core_tx_pending(mamr_core_t *self, const uint8_t **bytes);
void mamr_core_tx_sent(mamr_core_t *self, uint16_t n);

/* Current actuator commands. */
void mamr_core_outputs(const mamr_core_t *self, mamr_outputs_t *out);

/* Control-step compute time measured by the HAL; lands in the TELEMETRY not yet sent. */
void mamr_core_set_compute_us(mamr_core_t *self, uint16_t us);

/* Control steps run so far (wraps): the HAL compares it around mamr_core_rx to know whether
 * that call ran a step worth timing. */
uint16_t mamr_core_steps(const mamr_core_t *self);

/* CRC-valid frames handled so far (wraps): the HAL compares it around mamr_core_rx to know
 * whether a command may have changed the outputs. */
uint16_t mamr_core_frames(const mamr_core_t *self);

/* 1 while a POSE frame is coming in and its step is worked ahead, from the frame's first byte
 * to its end: the HAL may hold back work that would delay the rx calls of the body's last byte
 * and of the end (and so the brakes). Always 0 without MAMR_CORE_WORK_AHEAD. */
uint8_t mamr_core_step_waiting(const mamr_core_t *self);

/* 1 after SAVE_PARAMS until the HAL has taken the image. */
uint8_t mamr_core_eeprom_dirty(const mamr_core_t *self);

/* Write the EEPROM image (MAMR_EEPROM_IMAGE_LEN bytes) into out and clear the dirty flag;
 * returns the length, or 0 if cap is too small. */
uint16_t mamr_core_eeprom_image(mamr_core_t *self, uint8_t *out, uint16_t cap);

/* The same without a buffer (the UNO's RAM has no 170 B to spare): after SAVE_PARAMS, take
 * the save (clears the dirty flag, *crc = the image's CRC; 0 if there is none), then read the
 * image a byte at a time. Exact only while the save is confirmed (mamr_core_confirm_saves):
 * configuration is refused until mamr_core_eeprom_saved, so the values stay as taken. */
uint8_t mamr_core_eeprom_take(mamr_core_t *self, uint16_t *crc);
uint8_t mamr_core_eeprom_byte(const mamr_core_t *self, uint8_t i, uint16_t crc);

/* Fault conditions the HAL sees now (MAMR_FAULT_* bits), called every loop: each latches until
 * CLEAR_FAULTS; a halting one (MAMR_CORE_HALTING_FAULTS) puts the robot in SAFE, drive off and
 * brakes on, and START is refused (NAK FAULT) while it is latched. */
void mamr_core_faults(mamr_core_t *self, uint8_t active);

/* The HAL's counters and boot facts for TELEMETRY and INFO. */
void mamr_core_set_board(mamr_core_t *self, const mamr_board_t *board);

/* The HAL writes EEPROM asynchronously and verifies it: from now on SAVE_PARAMS is answered
 * only by mamr_core_eeprom_saved (config commands and START are NAK BUSY meanwhile). Without
 * this call (host builds, fuzzers) SAVE_PARAMS is ACKed at once, as the image is taken. */
void mamr_core_confirm_saves(mamr_core_t *self);

/* The HAL finished writing the image taken after SAVE_PARAMS: ok = 1 if it read back equal.
 * Queues the ACK (or NAK EEPROM, latching MAMR_FAULT_EEPROM). */
void mamr_core_eeprom_saved(mamr_core_t *self, uint8_t ok);

/* Latched faults (MAMR_FAULT_* bits). */
uint8_t mamr_core_fault_flags(const mamr_core_t *self);

/* Plain accessors for SIL and tests. */
uint8_t mamr_core_mode(const mamr_core_t *self);
uint8_t mamr_core_eeprom_status(const mamr_core_t *self);
void mamr_core_counters(const mamr_core_t *self, mamr_counters_t *out);
/* Parameter value by id; returns 0 for an unknown id. */
uint8_t mamr_core_param(const mamr_core_t *self, uint8_t id, int32_t *value);

#ifdef __cplusplus
}
#endif

#endif /* MAMR_CORE_H */
