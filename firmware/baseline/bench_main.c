/* bench_main.c - AVR micro-benchmark: the fuzzy table against direct float inference.
 *
 * Bare avr-libc program (no Arduino core, no interrupts, so nothing but the measured code runs
 * while a call is timed). For each input point of mamr_bench_inputs.h it calls, through
 * volatile function pointers so that LTO can neither inline nor fold the calls:
 *   mamr_lut_eval          (firmware/lib/mamr_core/mamr_lut.c, the firmware's lookup)
 *   mamr_fis_eval          (mamr_fis_float.c, evalfis-style float inference)
 *   mamr_fis_eval_tabled   (the same with the output sets precomputed)
 *   mamr_fis_eval_per_term (precomputed sets, rules combined per output term first)
 * and writes the results to UART0 as one 14-byte record (int16 LE, then 3 floats LE),
 * so the host checks each implementation's answer while the PIL profiler counts the cycles of
 * every call. Then it halts (interrupts off + sleep: simavr reports "done").
 *
 * BENCH_LUT / BENCH_FIS / BENCH_FIS_TABLED / BENCH_FIS_PER_TERM (all 1 by default) leave an implementation out, so
 * benchmarks/avr_micro.py can also measure each one's flash and RAM alone.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <stdint.h>
#include <string.h>

#include "mamr_bench_inputs.h"
#include "mamr_fis_float.h"
#include "mamr_lut.h"

#ifndef BENCH_LUT
#define BENCH_LUT 1
#endif
#ifndef BENCH_FIS
#define BENCH_FIS 1
#endif
#ifndef BENCH_FIS_TABLED
#define BENCH_FIS_TABLED 1
#endif
#ifndef BENCH_FIS_PER_TERM
#define BENCH_FIS_PER_TERM 1
#endif

typedef int16_t (*lut_fn_t)(int16_t, int16_t, int16_t);
typedef float (*fis_fn_t)(float, float, float);

#if BENCH_LUT
static lut_fn_t volatile g_lut = mamr_lut_eval;
#endif
#if BENCH_FIS
static fis_fn_t volatile g_fis = mamr_fis_eval;
#endif
#if BENCH_FIS_TABLED
static fis_fn_t volatile g_fis_tabled = mamr_fis_eval_tabled;
#endif
#if BENCH_FIS_PER_TERM
static fis_fn_t volatile g_fis_per_term = mamr_fis_eval_per_term;
#endif

static void uart_init(void)
{
    UBRR0H = 0;
    UBRR0L = 0; /* 2 Mbaud with U2X0: the results leave quickly; no call is timed meanwhile */
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(TXEN0);
}

static void uart_put(const void *data, uint8_t n)
{
    const uint8_t *p = (const uint8_t *)data;
    while (n--) {
        while (!(UCSR0A & _BV(UDRE0))) {
        }
        UDR0 = *p++;
    }
}

int main(void)
{
    uart_init();
    for (uint16_t i = 0; i < BENCH_N; i++) {
        int16_t raw[3];
        memcpy_P(raw, bench_raw[i], sizeof raw);
        /* physical units for the float implementations, converted outside the timed calls */
        float e_theta = (float)raw[0] * BENCH_DEG_PER_BAM;
        float e_y = (float)raw[1] * BENCH_M_PER_MM;
        float de_theta = (float)raw[2] * BENCH_DEG_PER_BAM;
        int16_t lut = 0;
        float fis = 0.0f, fis_tabled = 0.0f, fis_per_term = 0.0f;
#if BENCH_LUT
        lut = g_lut(raw[0], raw[1], raw[2]);
#endif
#if BENCH_FIS
        fis = g_fis(e_theta, e_y, de_theta);
#endif
#if BENCH_FIS_TABLED
        fis_tabled = g_fis_tabled(e_theta, e_y, de_theta);
#endif
#if BENCH_FIS_PER_TERM
        fis_per_term = g_fis_per_term(e_theta, e_y, de_theta);
#endif
        (void)e_theta;
        (void)e_y;
        (void)de_theta;
        uart_put(&lut, 2);
        uart_put(&fis, 4);
        uart_put(&fis_tabled, 4);
        uart_put(&fis_per_term, 4);
    }
    /* Two padding bytes: once the second is accepted, the first is on the wire, so every
     * result byte has left before the CPU halts. */
    uart_put("\n\n", 2);
    while (!(UCSR0A & _BV(UDRE0))) {
    }
    cli();
    set_sleep_mode(SLEEP_MODE_PWR_DOWN);
    sleep_enable();
    sleep_cpu();
    for (;;) {
    }
}
