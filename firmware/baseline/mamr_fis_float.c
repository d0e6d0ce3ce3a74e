/* mamr_fis_float.c - direct Mamdani inference in float, the baseline mamr's table is measured
 * against (see mamr_fis_float.h). Written the straightforward way on purpose: data-driven over
 * the spec's terms and rules like MATLAB's evalfis or a generic fuzzy library, float everywhere
 * (on avr-gcc float and double are both IEEE single precision, done in software).
 */
#include "mamr_fis_float.h"

#include <math.h>
#include <stdint.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define FIS_PGM PROGMEM
#define fis_read_float(p) pgm_read_float(p)
#else
#define FIS_PGM
#define fis_read_float(p) (*(p))
#endif

/* Membership function kinds; the generated header uses these names. */
enum { FIS_TRIMF, FIS_TRAPMF, FIS_GAUSSMF, FIS_SIGMF, FIS_SMF, FIS_ZMF };

typedef struct {
    uint8_t kind;
    float p[4];
} fis_mf_t;

typedef struct {
    float lo, hi;
    uint8_t n_terms;
    fis_mf_t terms[3];
} fis_var_t;

/* term[i] < 0: input i is not in the rule; bit i of negated: "input i IS NOT term". */
typedef struct {
    int8_t term[3];
    uint8_t negated;
    uint8_t is_or;
    uint8_t consequent;
    float weight;
} fis_rule_t;

#define MAMR_FIS_DEFINE_TABLES
#include "mamr_fis_spec.h"

#if !defined(MAMR_FIS_SPEC_ABI) || MAMR_FIS_SPEC_ABI != 1
#error "mamr_fis_spec.h does not match mamr_fis_float.c: re-emit it with benchmarks/fis_header.py"
#endif

/* One membership degree; the formulas are MATLAB's (and mamr_codegen.membership's). */
static float fis_mf(const fis_mf_t *mf, float x)
{
    const float *p = mf->p;
    switch (mf->kind) {
    case FIS_TRIMF: {
        if (x == p[1]) {
            return 1.0f;
        }
        if (x > p[0] && x < p[1]) {
            return (x - p[0]) / (p[1] - p[0]);
        }
        if (x > p[1] && x < p[2]) {
            return (p[2] - x) / (p[2] - p[1]);
        }
        return 0.0f;
    }
    case FIS_TRAPMF: {
        float rise = x >= p[1] ? 1.0f : 0.0f;
        float fall = x <= p[2] ? 1.0f : 0.0f;
        if (p[0] != p[1] && x >= p[0] && x < p[1]) {
            rise = (x - p[0]) / (p[1] - p[0]);
        }
        if (p[2] != p[3] && x > p[2] && x <= p[3]) {
            fall = (p[3] - x) / (p[3] - p[2]);
        }
        return rise < fall ? rise : fall;
    }
    case FIS_GAUSSMF: {
        float d = x - p[1];
        return expf(-(d * d) / (2.0f * p[0] * p[0]));
    }
    case FIS_SIGMF:
        return 1.0f / (1.0f + expf(-p[0] * (x - p[1])));
    case FIS_SMF:
    case FIS_ZMF: {
        float a = p[0], b = p[1], s;
        if (a >= b) {
            s = x >= 0.5f * (a + b) ? 1.0f : 0.0f;
        } else if (x <= a) {
            s = 0.0f;
        } else if (x >= b) {
            s = 1.0f;
        } else if (x <= 0.5f * (a + b)) {
            float t = (x - a) / (b - a);
            s = 2.0f * t * t;
        } else {
            float t = (b - x) / (b - a);
            s = 1.0f - 2.0f * t * t;
        }
        if (mf->kind == FIS_SMF) {
            return s;
        }
        /* zmf is smf mirrored: 1 up to a, 0 from b on */
        if (a >= b) {
            return x <= 0.5f * (a + b) ? 1.0f : 0.0f;
        }
        return x <= a ? 1.0f : (x >= b ? 0.0f : 1.0f - s);
    }
    default:
        return 0.0f;
    }
}

/* Fuzzify the three inputs and fire every rule: w[r] = AND/OR of its degrees times weight. */
static void fis_strengths(const float in[3], float w[MAMR_FIS_N_RULES])
{
    float mu[3][3];
    for (uint8_t i = 0; i < 3; i++) {
        const fis_var_t *v = &mamr_fis_inputs[i];
        float x = in[i] < v->lo ? v->lo : (in[i] > v->hi ? v->hi : in[i]);
        for (uint8_t t = 0; t < v->n_terms; t++) {
            mu[i][t] = fis_mf(&v->terms[t], x);
        }
    }
    for (uint8_t r = 0; r < MAMR_FIS_N_RULES; r++) {
        const fis_rule_t *rule = &mamr_fis_rules[r];
        float s = -1.0f; /* no antecedent yet */
        for (uint8_t i = 0; i < 3; i++) {
            if (rule->term[i] < 0) {
                continue;
            }
            float d = mu[i][(uint8_t)rule->term[i]];
            if (rule->negated & (1u << i)) {
                d = 1.0f - d;
            }
            if (s < 0.0f) {
                s = d;
            } else if (rule->is_or) {
                s = MAMR_FIS_OR_MAX ? (d > s ? d : s) : s + d - s * d;
            } else {
                s = MAMR_FIS_AND_PROD ? s * d : (d < s ? d : s);
            }
        }
        w[r] = s * rule->weight;
    }
}

/* Implication of one rule's strength on its output set's degree, then aggregation. */
static float fis_accumulate(float agg, float strength, float degree)
{
    float v = MAMR_FIS_IMP_PROD ? strength * degree : (strength < degree ? strength : degree);
    return MAMR_FIS_AGG_SUM ? agg + v : (v > agg ? v : agg);
}

static float fis_centroid(float num, float den)
{
    return den > 0.0f ? num / den : MAMR_FIS_NO_RULE_FIRED;
}

float mamr_fis_eval(float e_theta, float e_y, float de_theta)
{
    const float in[3] = {e_theta, e_y, de_theta};
    float w[MAMR_FIS_N_RULES];
    float num = 0.0f, den = 0.0f;
    fis_strengths(in, w);
    for (uint8_t k = 0; k < MAMR_FIS_SAMPLES; k++) {
        float y = MAMR_FIS_OUT_LO + (float)k * MAMR_FIS_OUT_STEP;
        float out[MAMR_FIS_N_OUT_TERMS];
        float agg = 0.0f;
        for (uint8_t t = 0; t < MAMR_FIS_N_OUT_TERMS; t++) {
            out[t] = fis_mf(&mamr_fis_out_terms[t], y);
        }
        for (uint8_t r = 0; r < MAMR_FIS_N_RULES; r++) {
            agg = fis_accumulate(agg, w[r], out[mamr_fis_rules[r].consequent]);
        }
        num += y * agg;
        den += agg;
    }
    return fis_centroid(num, den);
}

float mamr_fis_eval_tabled(float e_theta, float e_y, float de_theta)
{
    const float in[3] = {e_theta, e_y, de_theta};
    float w[MAMR_FIS_N_RULES];
    float num = 0.0f, den = 0.0f;
    fis_strengths(in, w);
    for (uint8_t k = 0; k < MAMR_FIS_SAMPLES; k++) {
        float agg = 0.0f;
        for (uint8_t r = 0; r < MAMR_FIS_N_RULES; r++) {
            uint8_t t = mamr_fis_rules[r].consequent;
            agg = fis_accumulate(agg, w[r], fis_read_float(&mamr_fis_out_table[t][k]));
        }
        num += fis_read_float(&mamr_fis_out_y[k]) * agg;
        den += agg;
    }
    return fis_centroid(num, den);
}

float mamr_fis_eval_per_term(float e_theta, float e_y, float de_theta)
{
    const float in[3] = {e_theta, e_y, de_theta};
    float w[MAMR_FIS_N_RULES];
    float term_w[MAMR_FIS_N_OUT_TERMS] = {0.0f};
    float num = 0.0f, den = 0.0f;
    fis_strengths(in, w);
#if MAMR_FIS_IMP_PROD || !MAMR_FIS_AGG_SUM
    /* Scaling (prod) then summing, or clipping then taking the max, lets the rules that share
     * a consequent collapse into one strength per output term first (sum or max of them):
     * the per-sample work no longer depends on the number of rules. */
    for (uint8_t r = 0; r < MAMR_FIS_N_RULES; r++) {
        uint8_t t = mamr_fis_rules[r].consequent;
        term_w[t] = MAMR_FIS_AGG_SUM ? term_w[t] + w[r] : (w[r] > term_w[t] ? w[r] : term_w[t]);
    }
    for (uint8_t k = 0; k < MAMR_FIS_SAMPLES; k++) {
        float agg = 0.0f;
        for (uint8_t t = 0; t < MAMR_FIS_N_OUT_TERMS; t++) {
            agg = fis_accumulate(agg, term_w[t], fis_read_float(&mamr_fis_out_table[t][k]));
        }
        num += fis_read_float(&mamr_fis_out_y[k]) * agg;
        den += agg;
    }
    return fis_centroid(num, den);
#else
    /* min implication with sum aggregation does not collapse: fall back to every rule */
    (void)term_w;
    (void)num;
    (void)den;
    return mamr_fis_eval_tabled(e_theta, e_y, de_theta);
#endif
}
