/* Fuzz target for the firmware core.
 *
 * Built two ways:
 *   - with libFuzzer (clang -fsanitize=fuzzer,address,undefined -DMAMR_LIBFUZZER ...): the
 *     engine calls LLVMFuzzerTestOneInput with mutated inputs;
 *   - standalone with gcc and ASan/UBSan (what the tests do, see
 *     mamr_host.firmware_build.build_fuzzer): main() generates inputs from a seeded xorshift,
 *     half of them raw bytes, half valid frames of every host message with random bodies, so the
 *     control step also sees extreme poses, goals and parameters.
 * Either way every call checks the safety invariants and aborts on a violation; the sanitizers
 * abort on any out-of-bounds access or signed overflow. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mamr_core.h"

/* Abort unless the outputs are ones the HAL can apply and IDLE never moves anything. */
static void check_outputs(const mamr_core_t *core)
{
    mamr_outputs_t out;
    mamr_core_outputs(core, &out);
    if (out.brake1 > 1 || out.brake2 > 1 || out.mode > MAMR_MODE_PARKED) {
        fprintf(stderr, "fuzz: impossible outputs %u %u mode %u\n", out.brake1, out.brake2,
                out.mode);
        abort();
    }
    if (out.mode == MAMR_MODE_IDLE && (out.brake1 || out.brake2 || out.drive_mN)) {
        fprintf(stderr, "fuzz: something moves in IDLE\n");
        abort();
    }
    if ((out.mode == MAMR_MODE_SAFE || out.mode == MAMR_MODE_STOPPED) &&
        (!out.brake1 || !out.brake2 || out.drive_mN)) {
        fprintf(stderr, "fuzz: SAFE/STOPPED without halt outputs\n");
        abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static unsigned long total_steps; /* control steps run, to show the fuzzer reaches them */

/* Input layout: byte 0 = flags (bit0: first MAMR_EEPROM_IMAGE_LEN bytes are the EEPROM image),
 * then chunks of [len, dt_ms, bytes...] fed to mamr_core_rx. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    mamr_core_t core;
    size_t at = 1;
    uint32_t now = 0;
    uint8_t out[64];
    if (size == 0) {
        return 0;
    }
    if ((data[0] & 1u) && size >= 1u + MAMR_EEPROM_IMAGE_LEN) {
        mamr_core_init(&core, data + 1, MAMR_EEPROM_IMAGE_LEN);
        at += MAMR_EEPROM_IMAGE_LEN;
    } else {
        mamr_core_init(&core, NULL, 0);
    }
    check_outputs(&core);
    while (at + 2 <= size) {
        size_t len = data[at];
        now += (uint32_t)data[at + 1] * 1000u;
        at += 2;
        if (len > size - at) {
            len = size - at;
        }
        mamr_core_rx(&core, data + at, (uint16_t)len, now);
        at += len;
        mamr_core_poll(&core, now + 500u);
        while (mamr_core_tx(&core, out, sizeof out)) {
        }
        if (mamr_core_eeprom_dirty(&core)) {
            uint8_t image[MAMR_EEPROM_IMAGE_LEN];
            mamr_core_eeprom_image(&core, image, sizeof image);
        }
        check_outputs(&core);
    }
    total_steps += mamr_core_steps(&core);
    return 0;
}

#ifndef MAMR_LIBFUZZER

static uint32_t rng_state = 2463534242u;

static uint32_t rng(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

/* Append one valid frame of a random host message with a random body; returns its length. */
static size_t random_frame(uint8_t *buf, size_t cap)
{
    static const uint8_t ids[] = {MAMR_MSG_POSE, MAMR_MSG_POSE, MAMR_MSG_POSE, MAMR_MSG_GOAL,
                                  MAMR_MSG_START, MAMR_MSG_START, MAMR_MSG_STOP, MAMR_MSG_SET_PARAM,
                                  MAMR_MSG_GET_PARAM, MAMR_MSG_INFO_REQ, MAMR_MSG_SAVE_PARAMS,
                                  MAMR_MSG_LOAD_DEFAULTS};
    static const uint8_t lens[] = {MAMR_MSG_POSE_LEN, MAMR_MSG_POSE_LEN, MAMR_MSG_POSE_LEN,
                                   MAMR_MSG_GOAL_LEN, 0, 0, 0, MAMR_MSG_SET_PARAM_LEN,
                                   MAMR_MSG_GET_PARAM_LEN, 0, 0, 0};
    uint8_t body[MAMR_FRAME_MAX_BODY];
    size_t k = rng() % sizeof ids;
    for (uint8_t i = 0; i < lens[k]; i++) {
        body[i] = (uint8_t)rng();
    }
    if (ids[k] == MAMR_MSG_POSE && (rng() & 3u)) {
        /* Mostly plausible poses (tracked, in range, later than the last), so steps run with
         * values anywhere in the accepted range, including its extremes. */
        static uint32_t t_us;
        mamr_msg_pose_t pose;
        t_us += rng() % 50000u;
        pose.t_us = t_us;
        pose.x_um = (int32_t)(rng() % 200000001u) - 100000000;
        pose.y_um = (rng() & 1u) ? (int32_t)(rng() % 2000001u) - 1000000
                                 : (int32_t)(rng() % 200000001u) - 100000000;
        pose.yaw_bam = (uint16_t)rng();
        pose.valid = 1;
        mamr_msg_pose_pack(&pose, body);
    }
    if (ids[k] == MAMR_MSG_SET_PARAM) {
        /* Mostly accepted values, often a bound: the controller must survive any legal mix. */
        mamr_msg_set_param_t set = {(uint8_t)(rng() % (MAMR_PARAM_COUNT + 2u)), (int32_t)rng()};
        mamr_param_spec_t spec;
        if ((rng() & 3u) && mamr_param_spec(set.param_id, &spec)) {
            uint32_t span = (uint32_t)(spec.max_value - spec.min_value);
            uint32_t pick = rng() % 4u;
            set.value = pick == 0 ? spec.min_value : pick == 1 ? spec.max_value
                      : spec.min_value + (int32_t)(span ? rng() % span : 0u);
        }
        mamr_msg_set_param_pack(&set, body);
    }
    return mamr_frame_encode(buf, (uint16_t)cap, ids[k], (uint16_t)rng(), body, lens[k]);
}

int main(int argc, char **argv)
{
    long iterations = argc > 1 ? atol(argv[1]) : 10000;
    static uint8_t input[4096];
    for (long it = 0; it < iterations; it++) {
        size_t n = 0;
        input[n++] = (uint8_t)rng();
        if (input[0] & 1u) {
            for (size_t i = 0; i < MAMR_EEPROM_IMAGE_LEN; i++) {
                input[n++] = (uint8_t)rng();
            }
        }
        int chunks = (int)(rng() % 64u);
        for (int c = 0; c < chunks && n + 2 + 80 < sizeof input; c++) {
            size_t len_at = n;
            input[n++] = 0;
            input[n++] = (uint8_t)(rng() % 40u); /* ms until this chunk */
            size_t start = n;
            if (rng() % 8u) {
                n += random_frame(input + n, 80);
            } else {
                size_t len = rng() % 60u;
                for (size_t i = 0; i < len; i++) {
                    input[n++] = (uint8_t)rng();
                }
            }
            input[len_at] = (uint8_t)(n - start);
        }
        LLVMFuzzerTestOneInput(input, n);
    }
    printf("fuzz_core: %ld inputs, %lu control steps, no violation\n", iterations, total_steps);
    return 0;
}

#endif
