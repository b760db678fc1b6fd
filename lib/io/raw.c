/*
 * raw.c - headerless raw volumes: pvr_raw_spec_parse (the CLI's
 * "XxYxZ:TYPE[:SPACING][:le|:be]") and pvr_volume_read_raw.
 *
 * The reader takes only regular files (pvri_io_open_regular: a FIFO or a
 * device is refused unread), checks the claimed geometry (io.h), the file
 * size and the memory available before it allocates; the file must hold
 * exactly the bytes the geometry asks for. Big-endian data is swapped to
 * the host order.
 */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include "io.h"

#define RAW_FIELD_MAX 128

/* Copies spec[0..n) into buf as a C string; 0 when it does not fit. */
static int raw_field(const char *s, size_t n, char *buf)
{
    if (n >= RAW_FIELD_MAX) return 0;
    memcpy(buf, s, n);
    buf[n] = '\0';
    return 1;
}

/* A dimension: decimal digits only (no sign, no blanks). */
static pvr_status raw_parse_dim(const char *s, int axis, size_t *out, pvr_err *err)
{
    const char *p;
    size_t v = 0;
    if (!*s) return pvr_err_set(err, PVR_EINVAL, "raw spec: size of axis %c is empty", "xyz"[axis]);
    for (p = s; *p; p++) {
        if (*p < '0' || *p > '9')
            return pvr_err_set(err, PVR_EINVAL, "raw spec: size of axis %c '%s' is not a positive integer",
                               "xyz"[axis], s);
        if (v > ((size_t)INT_MAX - (size_t)(*p - '0')) / 10)
            return pvr_err_set(err, PVR_EOVERFLOW, "raw spec: size of axis %c '%s' is larger than %d",
                               "xyz"[axis], s, INT_MAX);
        v = v * 10 + (size_t)(*p - '0');
    }
    if (v < 2)
        return pvr_err_set(err, PVR_EINVAL, "raw spec: size of axis %c is %zu; each size must be >= 2",
                           "xyz"[axis], v);
    *out = v;
    return PVR_OK;
}

static pvr_status raw_parse_spacing_one(const char *s, const char *what, double *out, pvr_err *err)
{
    char *end;
    double v;
    if (!*s || *s == ' ' || *s == '\t')
        return pvr_err_set(err, PVR_EINVAL, "raw spec: %s '%s' is not a number", what, s);
    errno = 0;
    v = strtod(s, &end);
    if (end == s || *end)
        return pvr_err_set(err, PVR_EINVAL, "raw spec: %s '%s' is not a number", what, s);
    if (!isfinite(v) || !(v > 0))
        return pvr_err_set(err, PVR_EINVAL, "raw spec: %s '%s' must be finite and > 0", what, s);
    *out = v;
    return PVR_OK;
}

static pvr_status raw_parse_spacing(const char *s, double sp[3], pvr_err *err)
{
    char part[RAW_FIELD_MAX];
    const char *c1 = strchr(s, ','), *c2;
    pvr_status st;
    int a;
    if (!c1) {
        if ((st = raw_parse_spacing_one(s, "spacing", &sp[0], err))) return st;
        sp[1] = sp[2] = sp[0];
        return PVR_OK;
    }
    c2 = strchr(c1 + 1, ',');
    if (!c2 || strchr(c2 + 1, ','))
        return pvr_err_set(err, PVR_EINVAL, "raw spec: spacing '%s' needs 1 or 3 comma-separated values", s);
    for (a = 0; a < 3; a++) {
        const char *b = a == 0 ? s : a == 1 ? c1 + 1 : c2 + 1;
        const char *e = a == 0 ? c1 : a == 1 ? c2 : b + strlen(b);
        static const char *const names[3] = {"spacing x", "spacing y", "spacing z"};
        raw_field(b, (size_t)(e - b), part); /* fits: s itself is a field */
        if ((st = raw_parse_spacing_one(part, names[a], &sp[a], err))) return st;
    }
    return PVR_OK;
}

pvr_status pvr_raw_spec_parse(const char *spec, int dims[3], pvr_voxel_type *type, double spacing[3],
                              pvr_endian *endian, pvr_err *err)
{
    char f[4][RAW_FIELD_MAX], part[RAW_FIELD_MAX];
    const char *p, *x1, *x2;
    size_t d[3], bytes;
    double sp[3] = {1.0, 1.0, 1.0};
    pvr_voxel_type t;
    pvr_endian en = PVR_LITTLE_ENDIAN;
    pvr_status st;
    int nf = 0, a, have_sp = 0, have_en = 0;

    if (!spec || !dims || !type) return pvr_err_set(err, PVR_EINVAL, "raw spec: NULL argument");
    /* Split on ':' into at most four fields. */
    for (p = spec;;) {
        const char *c = strchr(p, ':');
        size_t n = c ? (size_t)(c - p) : strlen(p);
        if (nf == 4)
            return pvr_err_set(err, PVR_EINVAL,
                               "raw spec '%s': too many ':' fields (want XxYxZ:TYPE[:SPACING][:le|:be])", spec);
        if (!raw_field(p, n, f[nf]))
            return pvr_err_set(err, PVR_EINVAL, "raw spec: field %d is too long", nf + 1);
        if (n == 0)
            return pvr_err_set(err, PVR_EINVAL, "raw spec '%s': field %d is empty", spec, nf + 1);
        nf++;
        if (!c) break;
        p = c + 1;
    }
    if (nf < 2)
        return pvr_err_set(err, PVR_EINVAL, "raw spec '%s': want XxYxZ:TYPE[:SPACING][:le|:be]", spec);

    /* Dimensions "XxYxZ". */
    x1 = strchr(f[0], 'x');
    x2 = x1 ? strchr(x1 + 1, 'x') : NULL;
    if (!x1 || !x2 || strchr(x2 + 1, 'x'))
        return pvr_err_set(err, PVR_EINVAL, "raw spec: dimensions '%s' must be XxYxZ (three sizes)", f[0]);
    for (a = 0; a < 3; a++) {
        const char *b = a == 0 ? f[0] : a == 1 ? x1 + 1 : x2 + 1;
        const char *e = a == 0 ? x1 : a == 1 ? x2 : b + strlen(b);
        raw_field(b, (size_t)(e - b), part);
        if ((st = raw_parse_dim(part, a, &d[a], err))) return st;
    }

    /* Type. */
    if (pvr_voxel_type_parse(f[1], &t) != PVR_OK)
        return pvr_err_set(err, PVR_EINVAL, "raw spec: unknown voxel type '%s' (want uint8, int16, uint16 or float32)",
                           f[1]);

    /* Optional spacing, then optional byte order (which must come last). */
    for (a = 2; a < nf; a++) {
        if (strcmp(f[a], "le") == 0 || strcmp(f[a], "be") == 0) {
            if (have_en || a != nf - 1)
                return pvr_err_set(err, PVR_EINVAL, "raw spec '%s': the byte order (le/be) must be the last field",
                                   spec);
            en = f[a][0] == 'b' ? PVR_BIG_ENDIAN : PVR_LITTLE_ENDIAN;
            have_en = 1;
        } else {
            if (have_sp)
                return pvr_err_set(err, PVR_EINVAL, "raw spec: field '%s' is neither a spacing nor le/be", f[a]);
            if ((st = raw_parse_spacing(f[a], sp, err))) return st;
            have_sp = 1;
        }
    }

    if ((st = pvri_io_check_geometry("raw spec", d, t, PVR_EINVAL, &bytes, err))) return st;
    for (a = 0; a < 3; a++) {
        dims[a] = (int)d[a];
        if (spacing) spacing[a] = sp[a];
    }
    *type = t;
    if (endian) *endian = en;
    return PVR_OK;
}

pvr_status pvr_volume_read_raw(const char *path, const int dims[3], pvr_voxel_type type, pvr_endian endian,
                               const double spacing[3], pvr_volume **out, pvr_err *err)
{
    size_t d[3], bytes, got;
    pvr_volume *v = NULL;
    struct stat sb;
    pvr_status st;
    FILE *f;
    int a;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "raw: no output pointer");
    *out = NULL;
    if (!path || !dims) return pvr_err_set(err, PVR_EINVAL, "raw: NULL path or dimensions");
    if (endian != PVR_LITTLE_ENDIAN && endian != PVR_BIG_ENDIAN)
        return pvr_err_set(err, PVR_EINVAL, "%s: unknown byte order %d", path, (int)endian);
    if (pvr_voxel_size(type) == 0) return pvr_err_set(err, PVR_EINVAL, "%s: unknown voxel type %d", path, (int)type);
    for (a = 0; a < 3; a++) {
        if (dims[a] < 2)
            return pvr_err_set(err, PVR_EINVAL, "%s: size of axis %c is %d; each size must be >= 2", path,
                               "xyz"[a], dims[a]);
        if (spacing && (!isfinite(spacing[a]) || !(spacing[a] > 0)))
            return pvr_err_set(err, PVR_EINVAL, "%s: spacing %c is %g; must be finite and > 0", path, "xyz"[a],
                               spacing[a]);
        d[a] = (size_t)dims[a];
    }
    if ((st = pvri_io_check_geometry(path, d, type, PVR_EINVAL, &bytes, err))) return st;

    /* A FIFO or a device (/dev/zero) would block or never end: only a
     * regular file, checked on the open descriptor. */
    if ((st = pvri_io_open_regular(path, path, &f, &sb, err))) return st;
    /* Compare sizes before allocating anything. */
    {
        unsigned long long fs = (unsigned long long)sb.st_size;
        if (fs < (unsigned long long)bytes) {
            st = pvr_err_set(err, PVR_ETRUNCATED, "%s: file has %llu bytes; %dx%dx%d %s needs %zu", path, fs,
                             dims[0], dims[1], dims[2], pvr_voxel_type_name(type), bytes);
            goto fail;
        }
        if (fs > (unsigned long long)bytes) {
            st = pvr_err_set(err, PVR_EFORMAT, "%s: file has %llu bytes; %dx%dx%d %s needs exactly %zu", path,
                             fs, dims[0], dims[1], dims[2], pvr_voxel_type_name(type), bytes);
            goto fail;
        }
    }
    if ((st = pvri_io_check_memory(path, bytes, 0, err))) goto fail;
    if ((st = pvr_volume_create(type, dims, spacing, NULL, &v, err))) goto fail;
    got = fread(pvr_volume_data(v), 1, bytes, f);
    if (got < bytes) {
        if (ferror(f))
            st = pvr_err_set(err, PVR_EIO, "%s: read error after %zu of %zu bytes", path, got, bytes);
        else
            st = pvr_err_set(err, PVR_ETRUNCATED, "%s: data ends after %zu of %zu bytes", path, got, bytes);
        goto fail;
    }
    if (fgetc(f) != EOF) {
        st = pvr_err_set(err, PVR_EFORMAT, "%s: file is longer than the %zu bytes %dx%dx%d %s needs", path, bytes,
                         dims[0], dims[1], dims[2], pvr_voxel_type_name(type));
        goto fail;
    }
    fclose(f);
    f = NULL;
    if ((endian == PVR_BIG_ENDIAN) == pvri_io_host_little())
        pvri_io_swap(pvr_volume_data(v), bytes / pvr_voxel_size(type), pvr_voxel_size(type));
    pvr_volume_touch(v);
    *out = v;
    return PVR_OK;
fail:
    if (f) fclose(f);
    pvr_volume_destroy(v);
    return st;
}
