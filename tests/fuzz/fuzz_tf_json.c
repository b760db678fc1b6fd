/*
 * fuzz_tf_json.c - libFuzzer harness for the ParaView transfer-function
 * JSON importer, pvr_tf_parse_paraview (lib/io/tf_json.c, through cJSON).
 * The input is passed with its length and no terminating NUL (the parser
 * must not read past len). A TF that parses is evaluated across and
 * beyond its domain: every result must be finite and within [0, 1].
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    /* an exact-size copy, so ASan sees any read past len */
    char *buf = malloc(size ? size : 1);
    pvr_tf *tf = NULL;
    pvr_err err;
    if (!buf) return 0;
    if (size) memcpy(buf, data, size);
    memset(&err, 0, sizeof err);
    if (pvr_tf_parse_paraview(buf, size, &tf, &err) == PVR_OK) {
        static const double xs[] = {-1e30, -1, 0, 0.25, 0.5, 1, 100, 1e30};
        const double range[2] = {0, 1};
        size_t i;
        if (!tf) abort();
        for (i = 0; i < sizeof xs / sizeof xs[0]; i++) {
            double rgba[4];
            int k;
            pvr_tf_eval(tf, xs[i], range, rgba);
            for (k = 0; k < 4; k++)
                if (!(rgba[k] >= 0 && rgba[k] <= 1)) abort();
        }
        {
            double a = pvr_tf_max_alpha(tf, -1e30, 1e30, range);
            if (!(a >= 0 && a <= 1)) abort();
        }
    } else {
        if (tf || !err.msg[0]) abort();
    }
    pvr_tf_destroy(tf);
    free(buf);
    return 0;
}
