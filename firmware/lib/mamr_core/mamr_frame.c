/* COBS + CRC-16 frame codec (see mamr_frame.h). */
#include "mamr_frame.h"

uint16_t mamr_crc16_update(uint16_t crc, uint8_t byte)
{
    /* Bitwise form: 8 shifts per byte costs ~100 cycles on the AVR and no table in RAM/flash;
     * frames are at most 53 bytes. */
    crc ^= (uint16_t)((uint16_t)byte << 8);
    for (uint8_t i = 0; i < 8; i++) {
        crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ MAMR_CRC16_POLY) : (uint16_t)(crc << 1);
    }
    return crc;
}

uint16_t mamr_crc16(const uint8_t *data, uint16_t n)
{
    uint16_t crc = MAMR_CRC16_INIT;
    for (uint16_t i = 0; i < n; i++) {
        crc = mamr_crc16_update(crc, data[i]);
    }
    return (uint16_t)(crc ^ MAMR_CRC16_XOROUT);
}

void mamr_frame_rx_reset(mamr_frame_rx_t *rx)
{
    rx->len = 0;
    rx->code = 0;
    rx->left = 0;
    rx->overflow = 0;
}

/* Append one decoded byte, flagging overflow instead of writing past the buffer. */
static void rx_append(mamr_frame_rx_t *rx, uint8_t byte)
{
    if (rx->len >= MAMR_FRAME_MAX_PAYLOAD) {
        rx->overflow = 1;
        return;
    }
    rx->buf[rx->len++] = byte;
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
    return mamr_crc16(rx->buf, n) == want ? MAMR_FRAME_OK : MAMR_FRAME_ERR_CRC;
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

/* Streaming COBS encoder writing into a caller buffer. */
typedef struct {
    uint8_t *out;
    uint16_t cap;
    uint16_t len;      /* bytes written so far (including the pending code slot) */
    uint16_t code_at;  /* where the current block's code byte goes */
    uint8_t code;      /* 1 + data bytes in the current block */
    uint8_t full;      /* 1 = ran out of room */
    uint16_t crc;
} cobs_enc_t;

/* Open a new block: reserve its code byte. */
static void enc_open(cobs_enc_t *e)
{
    e->code_at = e->len;
    e->code = 1;
    if (e->len < e->cap) {
        e->len++;
    } else {
        e->full = 1;
    }
}

/* Close the current block by writing its code byte. */
static void enc_close(cobs_enc_t *e)
{
    if (!e->full) {
        e->out[e->code_at] = e->code;
    }
}

/* Encode one payload byte (and fold it into the CRC unless it is the CRC itself). */
static void enc_put(cobs_enc_t *e, uint8_t byte)
{
    if (byte == 0) {
        enc_close(e);
        enc_open(e);
        return;
    }
    if (e->len < e->cap) {
        e->out[e->len++] = byte;
    } else {
        e->full = 1;
    }
    if (++e->code == 0xFFu) {
        enc_close(e);
        enc_open(e);
    }
}

/* Payload byte covered by the CRC. */
static void enc_put_crc(cobs_enc_t *e, uint8_t byte)
{
    e->crc = mamr_crc16_update(e->crc, byte);
    enc_put(e, byte);
}

uint16_t mamr_frame_encode(uint8_t *out, uint16_t cap, uint8_t id, uint16_t seq,
                           const uint8_t *body, uint8_t body_len)
{
    if (body_len > MAMR_FRAME_MAX_BODY) {
        return 0;
    }
    cobs_enc_t e = {out, cap, 0, 0, 1, 0, MAMR_CRC16_INIT};
    enc_open(&e);
    enc_put_crc(&e, id);
    enc_put_crc(&e, (uint8_t)seq);
    enc_put_crc(&e, (uint8_t)(seq >> 8));
    for (uint8_t i = 0; i < body_len; i++) {
        enc_put_crc(&e, body[i]);
    }
    uint16_t crc = (uint16_t)(e.crc ^ MAMR_CRC16_XOROUT);
    enc_put(&e, (uint8_t)crc);
    enc_put(&e, (uint8_t)(crc >> 8));
    enc_close(&e);
    if (e.full || e.len >= cap) {
        return 0;
    }
    out[e.len++] = MAMR_FRAME_DELIMITER;
    return e.len;
}
