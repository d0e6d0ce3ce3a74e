/* Frame codec: COBS framing with 0x00 delimiters and a CRC-16 over id, seq and body.
 *
 * The receiver decodes COBS on the fly into one bounded payload buffer, so a frame costs no
 * more RAM than its decoded size; the encoder lays the payload and its CRC into the caller's
 * buffer and COBS-encodes it there in place. Layout and constants: mamr_protocol.h (generated). */
#ifndef MAMR_FRAME_H
#define MAMR_FRAME_H

#include <stdint.h>

#include "mamr_protocol.h"

/* What one received byte completed. */
enum {
    MAMR_FRAME_NONE = 0,    /* frame still in progress (or an empty frame was skipped) */
    MAMR_FRAME_OK,          /* a whole, CRC-valid payload is in rx->buf[0..len) */
    MAMR_FRAME_ERR_COBS,    /* bad COBS: truncated block before the delimiter */
    MAMR_FRAME_ERR_SHORT,   /* fewer bytes than header + CRC */
    MAMR_FRAME_ERR_LONG,    /* more bytes than MAMR_FRAME_MAX_PAYLOAD: dropped */
    MAMR_FRAME_ERR_CRC      /* CRC mismatch */
};

/* Streaming receiver state; zero-initialised by mamr_frame_rx_reset. */
typedef struct {
    uint8_t buf[MAMR_FRAME_MAX_PAYLOAD]; /* decoded payload: id, seq, body, CRC */
    uint8_t len;      /* decoded bytes in buf */
    uint8_t code;     /* code byte of the current COBS block (0 = none yet) */
    uint8_t left;     /* data bytes still expected in the current block */
    uint8_t overflow; /* 1 = frame too long: discard until the delimiter */
    uint16_t crc;     /* CRC register over buf[0..len-2): kept up as bytes arrive, two behind,
                       * so at the delimiter it covers exactly the bytes before the CRC */
} mamr_frame_rx_t;

/* CRC-16/CCITT-FALSE of one more byte. */
uint16_t mamr_crc16_update(uint16_t crc, uint8_t byte);

/* CRC-16/CCITT-FALSE of a buffer (init MAMR_CRC16_INIT). */
uint16_t mamr_crc16(const uint8_t *data, uint16_t n);

/* Forget any partial frame. */
void mamr_frame_rx_reset(mamr_frame_rx_t *rx);

/* Feed one byte from the link; returns a MAMR_FRAME_* event. After MAMR_FRAME_OK the payload
 * stays valid until the next byte is fed. */
uint8_t mamr_frame_rx_byte(mamr_frame_rx_t *rx, uint8_t byte);

/* Where mamr_frame_encode puts the body in out: a body already there is not copied. */
#define MAMR_FRAME_BODY_AT (1u + MAMR_FRAME_HEADER_LEN)

/* Encode one frame (COBS + trailing delimiter) into out. Returns the bytes written, or 0 if cap
 * is too small or the body exceeds MAMR_FRAME_MAX_BODY. body may be out + MAMR_FRAME_BODY_AT;
 * otherwise it must not overlap out. */
uint16_t mamr_frame_encode(uint8_t *out, uint16_t cap, uint8_t id, uint16_t seq,
                           const uint8_t *body, uint8_t body_len);

#endif /* MAMR_FRAME_H */
