/* Binary-angle sine without tables or floats (see mamr_fix.h). */
#include "mamr_fix.h"

/* Odd polynomial sin(pi/2 * z) ~ z*(A1 + z^2*(A3 + z^2*(A5 + z^2*A7))) on z in [-1, 1], fitted by
 * least squares with p(1) = 1 exactly, coefficients in Q14. */
#define MAMR_SIN_A1 25736
#define MAMR_SIN_A3 (-10582)
#define MAMR_SIN_A5 1301
#define MAMR_SIN_A7 (-71)

/* One Horner step in Q14: c + acc * z2 / 2^14. Operands fit int16 (|acc| < 2^15, 0 <= z2 <=
 * 2^14), so the product is a cheap 16x16->32 multiply on the AVR. */
static int16_t horner_q14(int16_t c, int16_t acc, int16_t z2)
{
    return (int16_t)(c + (((int32_t)acc * z2) >> 14));
}

int16_t mamr_sin_q14(uint16_t bam)
{
    /* Fold the half turn [-pi, pi) onto [-pi/2, pi/2] where the polynomial holds:
     * sin(pi - x) = sin(x). In BAM a quarter turn is 16384, i.e. z = 1.0 in Q14. */
    int16_t z = (int16_t)bam;
    if (z > 16384) {
        z = (int16_t)(32768L - z);
    } else if (z < -16384) {
        z = (int16_t)(-32768L - z);
    }
    int16_t z2 = (int16_t)(((int32_t)z * z) >> 14);
    int16_t acc = horner_q14(MAMR_SIN_A5, MAMR_SIN_A7, z2);
    acc = horner_q14(MAMR_SIN_A3, acc, z2);
    acc = horner_q14(MAMR_SIN_A1, acc, z2);
    return (int16_t)mamr_clamp32(((int32_t)acc * z) >> 14, -MAMR_Q14_ONE, MAMR_Q14_ONE);
}
