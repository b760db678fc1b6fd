/*
 * fuzz_raw.c - libFuzzer harness for the raw reader and its spec parser
 * (lib/io/raw.c): pvr_raw_spec_parse on the input's first line, then, when
 * the spec parses, pvr_volume_read_raw on the rest written to a temporary
 * file. Specs asking for more than 2^24 bytes are parsed but not read (the
 * reader checks the file size first, which is what they would test, and a
 * small file against a huge spec is exercised anyway below that bound).
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "pvr/pvr.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static char path[64];
    const uint8_t *nl = memchr(data, '\n', size);
    size_t slen = nl ? (size_t)(nl - data) : size;
    char *spec = malloc(slen + 1);
    int dims[3];
    pvr_voxel_type type;
    double sp[3];
    pvr_endian en;
    pvr_err err;
    pvr_status s;
    if (!spec) return 0;
    memcpy(spec, data, slen);
    spec[slen] = 0;
    memset(&err, 0, sizeof err);
    s = pvr_raw_spec_parse(spec, dims, &type, sp, &en, &err);
    free(spec);
    if (s) {
        if (!err.msg[0]) abort();
        return 0;
    }
    if (dims[0] < 1 || dims[1] < 1 || dims[2] < 1 || !pvr_voxel_size(type)) abort();
    if (nl && (double)dims[0] * dims[1] * dims[2] * (double)pvr_voxel_size(type) <= (double)(1 << 24)) {
        pvr_volume *v = NULL;
        FILE *f;
        size_t n = size - slen - 1;
        if (!path[0]) snprintf(path, sizeof path, "/tmp/pvr-fuzz-raw-%ld.raw", (long)getpid());
        if (!(f = fopen(path, "wb"))) abort();
        if (n && fwrite(nl + 1, 1, n, f) != n) abort();
        fclose(f);
        s = pvr_volume_read_raw(path, dims, type, en, sp, &v, &err);
        if (s == PVR_OK) {
            double r[2];
            if (pvr_volume_bytes(v) != n) abort(); /* exactly the bytes the geometry asks for */
            pvr_volume_range(v, r);
            /* the value range is never empty (seed regress-range-*: a huge constant) */
            if (!(r[0] < r[1])) abort();
        } else if (v || !err.msg[0]) {
            abort();
        }
        pvr_volume_destroy(v);
        unlink(path);
    }
    return 0;
}
