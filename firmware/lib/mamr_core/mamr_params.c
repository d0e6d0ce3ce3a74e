/* Parameter store and EEPROM image (see mamr_params.h). */
#include "mamr_params.h"

#include "mamr_frame.h"
#include "mamr_lut_table.h" /* MAMR_LUT_BRAKE_ON_RAW / _OFF_RAW and the spec's [params] */
#include "mamr_pgm.h"

#ifndef MAMR_LUT_PARAM_DEFAULT
#error "mamr_lut_table.h predates spec parameter defaults: regenerate it (mamr-codegen build)"
#endif

#define MAMR_EEPROM_VALUES_AT 4u /* after magic and layout digest */

/* Range and default of every parameter, in flash: a plain const table would be copied into the
 * AVR's 2 KB of RAM at startup, so it is read through the mamr_pgm.h seam. A default is the
 * spec's [params] value where it has one, else the protocol's (a constant expression). */
static const int32_t MAMR_PARAM_SPECS[MAMR_PARAM_COUNT][3] MAMR_PGM = {
#define MAMR_PARAM_ROW(pid, def, lo, hi) {(lo), (hi), MAMR_LUT_PARAM_DEFAULT(pid, def)},
    MAMR_PARAM_TABLE(MAMR_PARAM_ROW)
#undef MAMR_PARAM_ROW
};

uint8_t mamr_param_spec(uint8_t id, mamr_param_spec_t *spec)
{
    if (id >= MAMR_PARAM_COUNT) {
        return 0;
    }
    spec->min_value = (int32_t)mamr_pgm_read_u32(&MAMR_PARAM_SPECS[id][0]);
    spec->max_value = (int32_t)mamr_pgm_read_u32(&MAMR_PARAM_SPECS[id][1]);
    spec->default_value = (int32_t)mamr_pgm_read_u32(&MAMR_PARAM_SPECS[id][2]);
    return 1;
}

void mamr_params_defaults(mamr_params_t *p)
{
    mamr_param_spec_t spec;
    for (uint8_t id = 0; id < MAMR_PARAM_COUNT; id++) {
        p->v[id] = mamr_param_spec(id, &spec) ? spec.default_value : 0;
    }
}

uint8_t mamr_params_set(mamr_params_t *p, uint8_t id, int32_t value)
{
    mamr_param_spec_t spec;
    if (!mamr_param_spec(id, &spec)) {
        return MAMR_NAK_REASON_BAD_PARAM_ID;
    }
    if (value < spec.min_value || value > spec.max_value) {
        return MAMR_NAK_REASON_OUT_OF_RANGE;
    }
    p->v[id] = value;
    return 0;
}

/* True when every byte is 0xFF, the state of an erased AVR EEPROM. */
static uint8_t image_blank(const uint8_t *image, uint16_t len)
{
    for (uint16_t i = 0; i < len; i++) {
        if (image[i] != 0xFFu) {
            return 0;
        }
    }
    return 1;
}

/* Classify an image without touching the parameters. */
static uint8_t image_check(const uint8_t *image, uint16_t len)
{
    if (len == 0 || image_blank(image, len < MAMR_EEPROM_IMAGE_LEN ? len : MAMR_EEPROM_IMAGE_LEN)) {
        return MAMR_EEPROM_STATUS_BLANK;
    }
    if (len < MAMR_EEPROM_IMAGE_LEN) {
        return MAMR_EEPROM_STATUS_SHORT;
    }
    if (mamr_get_u16le(image) != MAMR_EEPROM_MAGIC) {
        return MAMR_EEPROM_STATUS_BAD_MAGIC;
    }
    if (mamr_get_u16le(image + 2) != MAMR_EEPROM_LAYOUT) {
        return MAMR_EEPROM_STATUS_BAD_LAYOUT;
    }
    uint16_t n = MAMR_EEPROM_IMAGE_LEN - 2u;
    if (mamr_crc16(image, n) != mamr_get_u16le(image + n)) {
        return MAMR_EEPROM_STATUS_BAD_CRC;
    }
    return MAMR_EEPROM_STATUS_OK;
}

uint8_t mamr_params_load(mamr_params_t *p, const uint8_t *image, uint16_t len)
{
    mamr_params_defaults(p);
    uint8_t status = image ? image_check(image, len) : MAMR_EEPROM_STATUS_BLANK;
    if (status != MAMR_EEPROM_STATUS_OK) {
        return status;
    }
    mamr_params_t loaded;
    for (uint8_t id = 0; id < MAMR_PARAM_COUNT; id++) {
        int32_t v = (int32_t)mamr_get_u32le(image + MAMR_EEPROM_VALUES_AT + 4u * id);
        loaded.v[id] = p->v[id];
        if (mamr_params_set(&loaded, id, v) != 0) {
            return MAMR_EEPROM_STATUS_BAD_RANGE; /* p still holds the defaults */
        }
    }
    *p = loaded;
    return MAMR_EEPROM_STATUS_OK;
}

/* Byte i (< MAMR_EEPROM_IMAGE_LEN - 2) of the image before its CRC: magic, layout digest, then
 * the values, little-endian. */
static uint8_t image_byte(const mamr_params_t *p, uint8_t i)
{
    if (i < MAMR_EEPROM_VALUES_AT) {
        uint16_t head = i < 2u ? MAMR_EEPROM_MAGIC : MAMR_EEPROM_LAYOUT;
        return (uint8_t)(head >> (8u * (i & 1u)));
    }
    uint8_t k = (uint8_t)(i - MAMR_EEPROM_VALUES_AT);
    return (uint8_t)((uint32_t)p->v[k >> 2] >> (8u * (k & 3u)));
}

uint16_t mamr_params_image_crc(const mamr_params_t *p)
{
    uint16_t crc = MAMR_CRC16_INIT;
    for (uint8_t i = 0; i < MAMR_EEPROM_IMAGE_LEN - 2u; i++) {
        crc = mamr_crc16_update(crc, image_byte(p, i));
    }
    return (uint16_t)(crc ^ MAMR_CRC16_XOROUT);
}

uint8_t mamr_params_image_byte(const mamr_params_t *p, uint8_t i, uint16_t crc)
{
    if (i < MAMR_EEPROM_IMAGE_LEN - 2u) {
        return image_byte(p, i);
    }
    return (uint8_t)(crc >> (8u * (uint8_t)(i - (MAMR_EEPROM_IMAGE_LEN - 2u))));
}

uint16_t mamr_params_store(const mamr_params_t *p, uint8_t *out, uint16_t cap)
{
    if (cap < MAMR_EEPROM_IMAGE_LEN) {
        return 0;
    }
    uint16_t crc = mamr_params_image_crc(p);
    for (uint8_t i = 0; i < MAMR_EEPROM_IMAGE_LEN; i++) {
        out[i] = mamr_params_image_byte(p, i, crc);
    }
    return MAMR_EEPROM_IMAGE_LEN;
}
