/* Test driver: the C lookup built for the host. Reads little-endian int16 triples
 * (e_theta_bam, e_y_mm, de_theta_bam_s) from stdin until EOF and writes one int16 F per triple. */
#include <stdint.h>
#include <stdio.h>

#include "mamr_lut.h"

int main(void)
{
    int16_t in[3];
    while (fread(in, sizeof in[0], 3, stdin) == 3) {
        int16_t f = mamr_lut_eval(in[0], in[1], in[2]);
        if (fwrite(&f, sizeof f, 1, stdout) != 1) {
            return 1;
        }
    }
    return 0;
}
