/*
 * fuzz_nrrd.c - libFuzzer harness for pvr_volume_read_nrrd_opts
 * (lib/io/nrrd.c: Teem parses the header, pvr reads the data): the input is
 * a whole .nrrd file (header + attached data: raw, gzip, hex, ascii), or a
 * detached header. It is written as in.nrrd into a per-process folder that
 * also holds d.raw and d.gz (small data files a detached header may name),
 * and read with that folder as the data root: a "data file:" naming
 * anything outside it (/dev/zero, /etc/..., ../x) must be refused, so the
 * fuzzer cannot wander into the file system; it can still reach every
 * detached path (LIST, templates, line/byte skip) inside it.
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>
#include "pvr/pvr.h"

static char fz_dir[64], fz_in[96];

static void fz_file(const char *name, const void *data, size_t n, int gz)
{
    char p[128];
    snprintf(p, sizeof p, "%s/%s", fz_dir, name);
    if (gz) {
        gzFile g = gzopen(p, "wb");
        if (!g || gzwrite(g, data, (unsigned)n) != (int)n || gzclose(g) != Z_OK) abort();
    } else {
        FILE *f = fopen(p, "wb");
        if (!f || fwrite(data, 1, n, f) != n || fclose(f) != 0) abort();
    }
}

/* The folder goes when the fuzzer exits (it is left after a crash). */
static void fz_cleanup(void)
{
    static const char *const names[] = {"in.nrrd", "d.raw", "d.gz"};
    char p[128];
    size_t i;
    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        snprintf(p, sizeof p, "%s/%s", fz_dir, names[i]);
        unlink(p);
    }
    rmdir(fz_dir);
}

static void fz_init(void)
{
    unsigned char d[96];
    size_t i;
    snprintf(fz_dir, sizeof fz_dir, "/tmp/pvr-fuzz-nrrd-%ld", (long)getpid());
    (void)mkdir(fz_dir, 0700);
    snprintf(fz_in, sizeof fz_in, "%s/in.nrrd", fz_dir);
    for (i = 0; i < sizeof d; i++) d[i] = (unsigned char)(i * 37 + 11);
    fz_file("d.raw", d, 64, 0); /* 4x4x4 uint8, 2x2x2 float, ... */
    fz_file("d.gz", d, 64, 1);
    atexit(fz_cleanup);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    pvr_volume *v = NULL;
    pvr_read_opts o;
    pvr_err err;
    FILE *f;
    if (!fz_dir[0]) fz_init();
    f = fopen(fz_in, "wb");
    if (!f) abort();
    if (size && fwrite(data, 1, size, f) != size) abort();
    fclose(f);
    memset(&err, 0, sizeof err);
    memset(&o, 0, sizeof o);
    o.data_root = fz_dir;
    if (pvr_volume_read_nrrd_opts(fz_in, &o, &v, &err) == PVR_OK) {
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
    return 0;
}
