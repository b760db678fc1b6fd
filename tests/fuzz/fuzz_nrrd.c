/*
 * fuzz_nrrd.c - libFuzzer harness for pvr_volume_read_nrrd (lib/io/nrrd.c,
 * through Teem): the input is a whole .nrrd file (header + attached data,
 * raw or gzip). It is written to a per-process temporary file and read.
 *
 * Out of scope: detached data ("data file:" / "datafile:" fields), which
 * let a header name any path on the machine (/dev/zero, /dev/stdin); such
 * inputs are skipped so the fuzzer cannot wander into the file system.
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "pvr/pvr.h"

static int fz_has(const uint8_t *d, size_t n, const char *w)
{
    size_t m = strlen(w), i, j;
    for (i = 0; i + m <= n; i++) {
        for (j = 0; j < m; j++) {
            int c = d[i + j];
            if (c >= 'A' && c <= 'Z') c += 'a' - 'A';
            if (c != w[j]) break;
        }
        if (j == m) return 1;
    }
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static char path[64];
    pvr_volume *v = NULL;
    pvr_err err;
    FILE *f;
    if (fz_has(data, size, "data file") || fz_has(data, size, "datafile")) return -1;
    if (!path[0]) snprintf(path, sizeof path, "/tmp/pvr-fuzz-nrrd-%ld.nrrd", (long)getpid());
    f = fopen(path, "wb");
    if (!f) abort();
    if (size && fwrite(data, 1, size, f) != size) abort();
    fclose(f);
    memset(&err, 0, sizeof err);
    if (pvr_volume_read_nrrd(path, &v, &err) == PVR_OK) {
        int d[3];
        double r[2];
        pvr_volume_dims(v, d);
        if (d[0] < 2 || d[1] < 2 || d[2] < 2) abort(); /* the reader promised a volume */
        if (pvr_volume_bytes(v) != (size_t)d[0] * (size_t)d[1] * (size_t)d[2] * pvr_voxel_size(pvr_volume_type(v)))
            abort();
        pvr_volume_range(v, r);
        /* the value range is never empty (seed regress-range-*: a huge constant) */
        if (!(r[0] < r[1])) abort();
    } else {
        if (v) abort();                      /* *out cleared on failure */
        if (!err.msg[0]) abort();            /* every failure says why */
        if (!memchr(err.msg, 0, sizeof err.msg)) abort();
    }
    pvr_volume_destroy(v);
    unlink(path);
    return 0;
}
