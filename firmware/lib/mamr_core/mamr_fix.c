/* Binary-angle sine without tables or floats (see mamr_fix.h). */
#include "mamr_fix.h"

/* Odd polynomial sin(pi/2 * z) ~ z*(A1 + z^2*(A3 + z^2*(A5 + z^2*A7))) on z in [-1, 1], fitted by
 * least squares with p(1) = 1 exactly, coefficients in Q14. */
#define MAMR_SIN_A1 25736
#define MAMR_SIN_A3 (-10582)
#define MAMR_SIN_A5 1301
#define MAMR_SIN_A7 (-71)

int16_t mamr_sin_q14(uint16_t bam)
{
    /* Fold the half turn [-pi, pi) onto [-pi/2, pi/2] where the polynomial holds:
     * sin(pi - x) = sin(x). In BAM a quarter turn is 16384, i.e. z = 1.0 in Q14. */
    int32_t z = (int16_t)bam;
    if (z > 16384) {
        z = 32768 - z;
    } else if (z < -16384) {
        z = -32768 - z;
    }
    int32_t z2 = (z * z) >> 14;
    int32_t acc = MAMR_SIN_A7;
    acc = MAMR_SIN_A5 + ((acc * z2) >> 14);
    acc = MAMR_SIN_A3 + ((acc * z2) >> 14);
    acc = MAMR_SIN_A1 + ((acc * z2) >> 14);
    return (int16_t)mamr_clamp32((acc * z) >> 14, -MAMR_Q14_ONE, MAMR_Q14_ONE);
}
