/* mamr_fis_float.h - the comparison baseline: the fuzzy controller evaluated directly, in float.
 *
 * This is what a user would put on the UNO without mamr's table: Mamdani inference straight
 * from the spec's membership functions and rules, centroid defuzzification over the output
 * universe sampled at MAMR_FIS_SAMPLES points (MATLAB's evalfis, 101 points by default).
 * It exists only to be measured against mamr_lut_eval() (benchmarks/avr_micro.py); the
 * firmware never links it.
 *
 * The design comes from mamr_fis_spec.h, emitted from the TOML spec by
 * benchmarks/fis_header.py, so the baseline always evaluates the same controller as the table.
 */
#ifndef MAMR_FIS_FLOAT_H
#define MAMR_FIS_FLOAT_H

#ifdef __cplusplus
extern "C" {
#endif

/* F for inputs in physical units (e_theta deg, e_y m, de_theta deg/s), as evalfis computes it:
 * every call evaluates the output membership functions at every sample point. */
float mamr_fis_eval(float e_theta, float e_y, float de_theta);

/* The same inference with the output sets' degrees at the sample points precomputed into a
 * flash table: what a user who noticed they never change would write. Still one pass of every
 * rule over every sample. */
float mamr_fis_eval_tabled(float e_theta, float e_y, float de_theta);

/* The fastest sampled form: rules sharing a consequent are first combined into one strength
 * per output term (exact for prod implication, or for max aggregation), so each of the samples
 * costs one multiply-add per output term instead of one per rule. */
float mamr_fis_eval_per_term(float e_theta, float e_y, float de_theta);

#ifdef __cplusplus
}
#endif

#endif /* MAMR_FIS_FLOAT_H */
