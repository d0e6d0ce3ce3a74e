/* Parameter store: the runtime-tunable numbers of the controller, range-checked, with an EEPROM
 * image (magic, layout digest, values, CRC-16) so tuning survives a reset.
 *
 * Ids, units, defaults and ranges come from the protocol definition (MAMR_PARAM_TABLE in the
 * generated mamr_protocol.h), so host and firmware cannot disagree about them. */
#ifndef MAMR_PARAMS_H
#define MAMR_PARAMS_H

#include <stdint.h>

#include "mamr_protocol.h"

/* All parameters, indexed by MAMR_PARAM_* id; units per id in mamr_protocol.h. */
typedef struct {
    int32_t v[MAMR_PARAM_COUNT];
} mamr_params_t;

/* Range and default of one parameter. */
typedef struct {
    int32_t min_value;
    int32_t max_value;
    int32_t default_value;
} mamr_param_spec_t;

/* Spec of parameter id; returns 0 (and leaves *spec alone) for an unknown id. */
uint8_t mamr_param_spec(uint8_t id, mamr_param_spec_t *spec);

/* Every parameter to its compiled default. */
void mamr_params_defaults(mamr_params_t *p);

/* Set one parameter; returns 0 on success or the MAMR_NAK_REASON_* that refused it (then
 * nothing changed). */
uint8_t mamr_params_set(mamr_params_t *p, uint8_t id, int32_t value);

/* Load from an EEPROM image. Returns a MAMR_EEPROM_STATUS_*; on anything but OK every
 * parameter is at its default (a half-loaded table would be worse than none). */
uint8_t mamr_params_load(mamr_params_t *p, const uint8_t *image, uint16_t len);

/* The EEPROM image a byte at a time, without a buffer for it (170 B of the UNO's RAM): its CRC
 * (computed once), then byte i (< MAMR_EEPROM_IMAGE_LEN) of the image with that CRC. The
 * values must not change in between (the core refuses configuration while a save runs). */
uint16_t mamr_params_image_crc(const mamr_params_t *p);
uint8_t mamr_params_image_byte(const mamr_params_t *p, uint8_t i, uint16_t crc);

/* Write the EEPROM image of p into out; returns MAMR_EEPROM_IMAGE_LEN, or 0 if cap is smaller. */
uint16_t mamr_params_store(const mamr_params_t *p, uint8_t *out, uint16_t cap);

#endif /* MAMR_PARAMS_H */
