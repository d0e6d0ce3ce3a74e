/* COBS + CRC-16 frame codec (see mamr_frame.h). */
#include "mamr_frame.h"

#include "mamr_crc_port.h"

/* The in-place COBS encoder below relies on no block reaching 254 data bytes. */
typedef char mamr_frame_payload_below_254[MAMR_FRAME_MAX_PAYLOAD < 254u ? 1 : -1];

/* The CRC's port seam: a flash table and an assembly loop on the AVR, the portable fold
 * elsewhere (mamr_crc_port.h); the same results on every target. */
static inline uint16_t crc16_step(uint16_t crc, uint8_t byte)
{
#if MAMR_CRC_TABLE
    return mamr_crc16_table_update(crc, byte);
#else
    return mamr_crc16_fold(crc, byte);
#endif
}

/* The encoder's pass over n >= 1 payload bytes at p: their CRC into *crc, and COBS in place:
 * each zero byte becomes a code byte and the one before it (*code) gets the distance. */
static inline void crc16_cobs(uint16_t *crc, uint8_t *p, uint8_t n, uint8_t **code)
{
#if MAMR_CRC_TABLE
    mamr_crc16_table_cobs(crc, p, n, code);
#else
    uint16_t c = *crc;
    uint8_t *at = *code;
    do {
        uint8_t b = *p++;
        c = mamr_crc16_fold(c, b);
        if (b == 0) {
            *at = (uint8_t)(p - 1 - at);
            at = p - 1;
        }
    } while (--n);
    *crc = c;
    *code = at;
#endif
}

uint16_t mamr_crc16_update(uint16_t crc, uint8_t byte)
{
    return crc16_step(crc, byte);
}

uint16_t mamr_crc16(const uint8_t *data, uint16_t n)
{
    uint16_t crc = MAMR_CRC16_INIT;
#if MAMR_CRC_TABLE
    while (n != 0) {
        uint8_t chunk = n > 255u ? 255u : (uint8_t)n;
        crc = mamr_crc16_table_run(crc, data, chunk);
        data += chunk;
        n = (uint16_t)(n - chunk);
    }
#else
    for (uint16_t i = 0; i < n; i++) {
        crc = mamr_crc16_fold(crc, data[i]);
    }
#endif
    return (uint16_t)(crc ^ MAMR_CRC16_XOROUT);
}

void mamr_frame_rx_reset(mamr_frame_rx_t *rx)
{
    rx->len = 0;
    rx->code = 0;
    rx->left = 0;
    rx->overflow = 0;
    rx->crc = MAMR_CRC16_INIT;
}

/* Append one decoded byte, flagging overflow instead of writing past the buffer. The byte two
 * places back cannot be part of the CRC field any more: it enters the CRC now, so the frame's
 * end costs no CRC pass (the last two bytes, the CRC itself, never enter the register). */
static void rx_append(mamr_frame_rx_t *rx, uint8_t byte)
{
    uint8_t len = rx->len;
    if (len >= MAMR_FRAME_MAX_PAYLOAD) {
        rx->overflow = 1;
        return;
    }
    if (len >= MAMR_FRAME_CRC_LEN) {
        rx->crc = crc16_step(rx->crc, rx->buf[len - MAMR_FRAME_CRC_LEN]);
    }
    rx->buf[len] = byte;
    rx->len = (uint8_t)(len + 1u);
}

/* The delimiter arrived: classify what was collected. */
static uint8_t rx_finish(mamr_frame_rx_t *rx)
{
    if (rx->overflow) {
        return MAMR_FRAME_ERR_LONG;
    }
    if (rx->left != 0) {
        return MAMR_FRAME_ERR_COBS;
    }
    if (rx->len < MAMR_FRAME_HEADER_LEN + MAMR_FRAME_CRC_LEN) {
        return MAMR_FRAME_ERR_SHORT;
    }
    uint8_t n = (uint8_t)(rx->len - MAMR_FRAME_CRC_LEN);
    uint16_t want = mamr_get_u16le(rx->buf + n);
    return (uint16_t)(rx->crc ^ MAMR_CRC16_XOROUT) == want ? MAMR_FRAME_OK : MAMR_FRAME_ERR_CRC;
}

uint8_t mamr_frame_rx_byte(mamr_frame_rx_t *rx, uint8_t byte)
{
    if (byte == MAMR_FRAME_DELIMITER) {
        uint8_t event = MAMR_FRAME_NONE; /* two delimiters in a row: empty frame, skipped */
        if (rx->code != 0 || rx->overflow) {
            event = rx_finish(rx);
        }
        uint8_t len = rx->len;
        mamr_frame_rx_reset(rx);
        if (event == MAMR_FRAME_OK) {
            rx->len = len; /* the payload stays readable until the next byte */
        }
        return event;
    }
    if (rx->overflow) {
        return MAMR_FRAME_NONE;
    }
    if (rx->code == 0) {
        rx->len = 0; /* first byte of a new frame */
        rx->crc = MAMR_CRC16_INIT;
    }
    if (rx->left == 0) {
        /* A code byte opens the next block; the block before it ended in an implied zero
         * unless it was a full 254-byte run (code 0xFF). */
        if (rx->code != 0 && rx->code != 0xFFu) {
            rx_append(rx, 0);
        }
        rx->code = byte;
        rx->left = (uint8_t)(byte - 1u);
    } else {
        rx_append(rx, byte);
        rx->left--;
    }
    return MAMR_FRAME_NONE;
}

uint16_t mamr_frame_encode(uint8_t *out, uint16_t cap, uint8_t id, uint16_t seq,
                           const uint8_t *body, uint8_t body_len)
{
    /* Payload (id, seq, body, CRC) is n bytes; the frame adds one COBS code byte in front and
     * the delimiter behind. */
    uint8_t n = (uint8_t)(MAMR_FRAME_HEADER_LEN + body_len + MAMR_FRAME_CRC_LEN);
    if (body_len > MAMR_FRAME_MAX_BODY || cap < (uint16_t)(n + 2u)) {
        return 0;
    }
    uint8_t *payload = out + 1;
    payload[0] = id;
    mamr_put_u16le(payload + 1, seq);
    if (body != out + MAMR_FRAME_BODY_AT) {
        for (uint8_t i = 0; i < body_len; i++) {
            payload[MAMR_FRAME_HEADER_LEN + i] = body[i];
        }
    }
    /* CRC and COBS in place in one pass over the covered bytes: every zero (and out[0])
     * becomes the distance to the next zero or to the end. Blocks stay below 254 bytes, so no
     * 0xFF split is ever needed. */
    uint8_t covered = (uint8_t)(n - MAMR_FRAME_CRC_LEN);
    uint8_t *code = out;
    uint16_t crc = MAMR_CRC16_INIT;
    crc16_cobs(&crc, payload, covered, &code);
    uint8_t *at = payload + covered;
    mamr_put_u16le(at, (uint16_t)(crc ^ MAMR_CRC16_XOROUT));
    for (uint8_t i = 0; i < MAMR_FRAME_CRC_LEN; i++, at++) {
        if (*at == 0) {
            *code = (uint8_t)(at - code);
            code = at;
        }
    }
    uint8_t code_at = (uint8_t)(code - out);
    out[code_at] = (uint8_t)(n + 1u - code_at);
    out[n + 1u] = MAMR_FRAME_DELIMITER;
    return (uint16_t)(n + 2u);
}
