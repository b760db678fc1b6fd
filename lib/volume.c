/*
 * volume.c - volumes: creation, geometry, value range, the dispatching
 * opener (pvr_volume_open). Readers live in lib/io, built-ins in builtin.c.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "pvri.h"
#include "io/io.h"

const char *pvr_version(void) { return PVR_VERSION; }

int pvri_mul_size(size_t a, size_t b, size_t *out)
{
    if (a && b > (size_t)-1 / a) return 0;
    *out = a * b;
    return 1;
}

size_t pvr_voxel_size(pvr_voxel_type t)
{
    switch (t) {
    case PVR_UINT8: return 1;
    case PVR_INT16:
    case PVR_UINT16: return 2;
    case PVR_FLOAT32: return 4;
    }
    return 0;
}

const char *pvr_voxel_type_name(pvr_voxel_type t)
{
    switch (t) {
    case PVR_UINT8: return "uint8";
    case PVR_INT16: return "int16";
    case PVR_UINT16: return "uint16";
    case PVR_FLOAT32: return "float32";
    }
    return "unknown"; /* never NULL: callers print it */
}

pvr_status pvr_voxel_type_parse(const char *name, pvr_voxel_type *out)
{
    static const struct { const char *n; pvr_voxel_type t; } names[] = {
        {"uint8", PVR_UINT8},     {"uchar", PVR_UINT8},   {"u8", PVR_UINT8},
        {"unsigned char", PVR_UINT8},
        {"int16", PVR_INT16},     {"short", PVR_INT16},   {"i16", PVR_INT16},
        {"uint16", PVR_UINT16},   {"ushort", PVR_UINT16}, {"u16", PVR_UINT16},
        {"unsigned short", PVR_UINT16},
        {"float32", PVR_FLOAT32}, {"float", PVR_FLOAT32}, {"f32", PVR_FLOAT32},
    };
    size_t i;
    if (!name || !out) return PVR_EINVAL;
    for (i = 0; i < sizeof names / sizeof names[0]; i++)
        if (strcmp(names[i].n, name) == 0) {
            *out = names[i].t;
            return PVR_OK;
        }
    return PVR_EINVAL;
}

pvr_status pvr_volume_create(pvr_voxel_type type, const int dims[3], const double spacing[3],
                             const double origin[3], pvr_volume **out, pvr_err *err)
{
    pvr_volume *v;
    size_t n = 1, bytes;
    int a;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "volume: no output pointer");
    *out = NULL;
    if (!dims) return pvr_err_set(err, PVR_EINVAL, "volume: no dimensions");
    if (pvr_voxel_size(type) == 0)
        return pvr_err_set(err, PVR_EINVAL, "volume: unknown voxel type %d", (int)type);
    for (a = 0; a < 3; a++) {
        if (dims[a] < 2)
            return pvr_err_set(err, PVR_EINVAL, "volume: dimension %c is %d; each must be >= 2",
                               "xyz"[a], dims[a]);
        if (spacing && (!isfinite(spacing[a]) || spacing[a] <= 0))
            return pvr_err_set(err, PVR_EINVAL, "volume: spacing %c is %g; must be finite and > 0",
                               "xyz"[a], spacing[a]);
        if (origin && !isfinite(origin[a]))
            return pvr_err_set(err, PVR_EINVAL, "volume: origin %c is not finite", "xyz"[a]);
        if (!pvri_mul_size(n, (size_t)dims[a], &n))
            return pvr_err_set(err, PVR_EOVERFLOW, "volume: %d x %d x %d voxels overflow size_t",
                               dims[0], dims[1], dims[2]);
    }
    if (!pvri_mul_size(n, pvr_voxel_size(type), &bytes) || bytes > (size_t)PTRDIFF_MAX)
        return pvr_err_set(err, PVR_EOVERFLOW, "volume: %d x %d x %d %s voxels overflow size_t",
                           dims[0], dims[1], dims[2], pvr_voxel_type_name(type));
    v = calloc(1, sizeof *v);
    if (!v) return pvr_err_set(err, PVR_ENOMEM, "volume: out of memory");
    v->data = calloc(1, bytes ? bytes : 1);
    if (!v->data) {
        free(v);
        return pvr_err_set(err, PVR_ENOMEM, "volume: cannot allocate %zu bytes", bytes);
    }
    v->type = type;
    v->bytes = bytes;
    for (a = 0; a < 3; a++) {
        v->dims[a] = dims[a];
        v->spacing[a] = spacing ? spacing[a] : 1.0;
        v->origin[a] = origin ? origin[a] : 0.0;
    }
    *out = v;
    return PVR_OK;
}

void pvr_volume_destroy(pvr_volume *v)
{
    if (!v) return;
    free(v->data);
    free(v);
}

/* NULL handles and NULL outputs are harmless: accessors answer 0 / NULL
 * and fill their outputs with zeros. */
pvr_voxel_type pvr_volume_type(const pvr_volume *v) { return v ? v->type : PVR_UINT8; }
void pvr_volume_dims(const pvr_volume *v, int dims[3])
{
    if (!dims) return;
    if (v) memcpy(dims, v->dims, sizeof v->dims);
    else dims[0] = dims[1] = dims[2] = 0;
}
void pvr_volume_spacing(const pvr_volume *v, double s[3])
{
    if (!s) return;
    if (v) memcpy(s, v->spacing, sizeof v->spacing);
    else s[0] = s[1] = s[2] = 0;
}
void pvr_volume_origin(const pvr_volume *v, double o[3])
{
    if (!o) return;
    if (v) memcpy(o, v->origin, sizeof v->origin);
    else o[0] = o[1] = o[2] = 0;
}
void *pvr_volume_data(pvr_volume *v)
{
    if (!v) return NULL;
    v->range_valid = 0;
    return v->data;
}
const void *pvr_volume_cdata(const pvr_volume *v) { return v ? v->data : NULL; }
size_t pvr_volume_bytes(const pvr_volume *v) { return v ? v->bytes : 0; }

static double volume_at(const pvr_volume *v, size_t i)
{
    switch (v->type) {
    case PVR_UINT8: return ((const uint8_t *)v->data)[i];
    case PVR_INT16: return ((const int16_t *)v->data)[i];
    case PVR_UINT16: return ((const uint16_t *)v->data)[i];
    case PVR_FLOAT32: return ((const float *)v->data)[i];
    }
    return 0;
}

double pvr_volume_get(const pvr_volume *v, int i, int j, int k)
{
    /* Outside the grid (or no volume): 0, never a read past the data. */
    if (!v || (unsigned)i >= (unsigned)v->dims[0] || (unsigned)j >= (unsigned)v->dims[1] ||
        (unsigned)k >= (unsigned)v->dims[2])
        return 0.0;
    return volume_at(v, (size_t)i + (size_t)v->dims[0] * ((size_t)j + (size_t)v->dims[1] * (size_t)k));
}

void pvr_volume_touch(pvr_volume *v)
{
    if (v) v->range_valid = 0;
}

pvr_status pvr_volume_set_range(pvr_volume *v, const double r[2])
{
    if (!v || !r || !isfinite(r[0]) || !isfinite(r[1]) || !(r[0] < r[1])) return PVR_EINVAL;
    v->range[0] = r[0];
    v->range[1] = r[1];
    v->range_user = 1;
    v->range_valid = 1;
    return PVR_OK;
}

void pvr_volume_range(const pvr_volume *v_, double range[2])
{
    pvr_volume *v = (pvr_volume *)v_; /* the cache is logically const */
    if (!range) return;
    if (!v) {
        range[0] = range[1] = 0;
        return;
    }
    if (!v->range_valid && !v->range_user) {
        size_t n = v->bytes / pvr_voxel_size(v->type), i;
        double lo = INFINITY, hi = -INFINITY;
        for (i = 0; i < n; i++) {
            double x = volume_at(v, i);
            if (!isfinite(x)) continue;
            if (x < lo) lo = x;
            if (x > hi) hi = x;
        }
        if (!(lo <= hi)) lo = hi = 0; /* no finite voxel at all */
        /* a constant volume: widen by 1, or by a relative step where lo + 1
         * would round back to lo (|lo| >= 2^53; found by tests/fuzz) */
        if (hi <= lo) hi = lo + (fabs(lo) * 1e-6 > 1 ? fabs(lo) * 1e-6 : 1);
        v->range[0] = lo;
        v->range[1] = hi;
        v->range_valid = 1;
    }
    range[0] = v->range[0];
    range[1] = v->range[1];
}

static int ends_with(const char *s, const char *suf)
{
    size_t n = strlen(s), m = strlen(suf);
    return n >= m && strcmp(s + n - m, suf) == 0;
}

/* Defined in builtin.c: builtin:ml / builtin:shells ('m' / 's') as TYPE. */
pvr_status pvri_volume_builtin_typed(char which, int n, pvr_voxel_type type, pvr_volume **out, pvr_err *err);

/* "N" or "N:TYPE" after "builtin:ml:" / "builtin:shells:"; TYPE defaults to float32. */
static pvr_status parse_n(const char *s, const char *what, int *n, pvr_voxel_type *type, pvr_err *err)
{
    char *end;
    long v = strtol(s, &end, 10);
    *type = PVR_FLOAT32;
    if (end == s || (*end && *end != ':') || v < 2 || v > 4096) {
        int len = (int)strcspn(s, ":");
        return pvr_err_set(err, PVR_EINVAL, "%s: size '%.*s' must be an integer in 2..4096", what, len, s);
    }
    if (*end == ':' && pvr_voxel_type_parse(end + 1, type))
        return pvr_err_set(err, PVR_EINVAL, "%s: voxel type '%s' must be uint8, int16, uint16 or float32", what,
                           end + 1);
    *n = (int)v;
    return PVR_OK;
}

/* The memory check for a built-in of n^3 voxels of type t. */
static pvr_status builtin_fits(const char *spec, int n, pvr_voxel_type t, const pvr_read_opts *opts, pvr_err *err)
{
    size_t bytes = (size_t)n * (size_t)n * (size_t)n * pvr_voxel_size(t);
    return pvri_io_check_memory(spec, bytes, opts ? opts->max_bytes : 0, err);
}

pvr_status pvr_volume_open_opts(const char *spec, const pvr_read_opts *opts, pvr_volume **out, pvr_err *err)
{
    int n;
    pvr_voxel_type t;
    pvr_status s;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "volume: no output pointer");
    *out = NULL;
    if (!spec || !*spec) return pvr_err_set(err, PVR_EINVAL, "volume: empty name");
    if (strcmp(spec, "builtin:head") == 0) return pvr_volume_builtin_head(out, err);
    if (strncmp(spec, "builtin:ml:", 11) == 0) {
        if ((s = parse_n(spec + 11, "builtin:ml", &n, &t, err)) || (s = builtin_fits(spec, n, t, opts, err)))
            return s;
        return pvri_volume_builtin_typed('m', n, t, out, err);
    }
    if (strncmp(spec, "builtin:shells:", 15) == 0) {
        if ((s = parse_n(spec + 15, "builtin:shells", &n, &t, err)) || (s = builtin_fits(spec, n, t, opts, err)))
            return s;
        return pvri_volume_builtin_typed('s', n, t, out, err);
    }
    if (strncmp(spec, "builtin:", 8) == 0)
        return pvr_err_set(err, PVR_EINVAL,
                           "unknown built-in volume '%s' (have builtin:head, builtin:ml:N[:TYPE], "
                           "builtin:shells:N[:TYPE])",
                           spec);
    if (ends_with(spec, ".nrrd") || ends_with(spec, ".nhdr") || ends_with(spec, ".NRRD") ||
        ends_with(spec, ".NHDR"))
        return pvr_volume_read_nrrd_opts(spec, opts, out, err);
    return pvr_err_set(err, PVR_EFORMAT,
                       "%s: not a .nrrd/.nhdr file (use --raw XxYxZ:TYPE for raw data)", spec);
}

pvr_status pvr_volume_open(const char *spec, pvr_volume **out, pvr_err *err)
{
    return pvr_volume_open_opts(spec, NULL, out, err);
}
