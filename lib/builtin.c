/*
 * builtin.c - the built-in volumes: the embedded CT head and two
 * procedural signals with closed forms (Marschner-Lobb, spherical shells).
 */
#include <math.h>
#include <string.h>
#include "pvri.h"

extern const unsigned char pvri_head_data[];
extern const unsigned long pvri_head_data_len;

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

pvr_status pvr_volume_builtin_head(pvr_volume **out, pvr_err *err)
{
    static const int dims[3] = {64, 64, 93};
    static const double spacing[3] = {3.2, 3.2, 1.5};
    pvr_volume *v;
    pvr_status s;
    size_t i, n = 64u * 64u * 93u;
    int16_t *d;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "builtin:head: no output pointer");
    *out = NULL;
    if (pvri_head_data_len != n * 2)
        return pvr_err_set(err, PVR_EFORMAT, "builtin:head: embedded data has %lu bytes, want %zu",
                           pvri_head_data_len, n * 2);
    if ((s = pvr_volume_create(PVR_INT16, dims, spacing, NULL, &v, err))) return s;
    d = pvr_volume_data(v);
    for (i = 0; i < n; i++) /* little-endian in the file, whatever the host */
        d[i] = (int16_t)(uint16_t)(pvri_head_data[2 * i] | (pvri_head_data[2 * i + 1] << 8));
    *out = v;
    return PVR_OK;
}

double pvr_marschner_lobb(double x, double y, double z)
{
    const double fm = 6.0, alpha = 0.25;
    double r = sqrt(x * x + y * y);
    double rho = cos(2.0 * M_PI * fm * cos(M_PI * r / 2.0));
    return (1.0 - sin(M_PI * z / 2.0) + alpha * (1.0 + rho)) / (2.0 * (1.0 + alpha));
}

double pvr_shells(double x, double y, double z)
{
    double r = sqrt(x * x + y * y + z * z);
    if (r > 1.0) return 0.0;
    return 0.5 + 0.5 * cos(2.0 * M_PI * 4.0 * r);
}

/* Quantizes a value of a function whose analytic range is [0,1] to a
 * voxel type's full range: uint8 round(v*255), uint16 round(v*65535), int16
 * round(v*65535) - 32768 (so [0,1] -> [-32768, 32767], one step apart from
 * uint16 everywhere). v is clamped to [0,1] first. */
static void builtin_store(void *d, size_t at, pvr_voxel_type type, double v)
{
    if (type == PVR_FLOAT32) { /* unchanged: the value itself, unclamped */
        ((float *)d)[at] = (float)v;
        return;
    }
    v = v < 0 ? 0 : v > 1 ? 1 : v;
    switch (type) {
    case PVR_UINT8: ((uint8_t *)d)[at] = (uint8_t)round(v * 255.0); break;
    case PVR_UINT16: ((uint16_t *)d)[at] = (uint16_t)round(v * 65535.0); break;
    case PVR_INT16: ((int16_t *)d)[at] = (int16_t)((long)round(v * 65535.0) - 32768L); break;
    case PVR_FLOAT32: break;
    }
}

static pvr_status builtin_sample(int n, pvr_voxel_type type, double (*f)(double, double, double),
                                 const char *what, pvr_volume **out, pvr_err *err)
{
    int dims[3] = {n, n, n};
    double h, spacing[3], origin[3] = {-1, -1, -1};
    pvr_volume *v;
    pvr_status s;
    void *d;
    int i, j, k;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "%s: no output pointer", what);
    *out = NULL;
    if (n < 2 || n > 4096) return pvr_err_set(err, PVR_EINVAL, "%s: N = %d must be in 2..4096", what, n);
    if (!pvr_voxel_size(type)) return pvr_err_set(err, PVR_EINVAL, "%s: unknown voxel type %d", what, (int)type);
    h = 2.0 / (n - 1);
    spacing[0] = spacing[1] = spacing[2] = h;
    if ((s = pvr_volume_create(type, dims, spacing, origin, &v, err))) return s;
    d = pvr_volume_data(v);
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < n; k++)
        for (j = 0; j < n; j++)
            for (i = 0; i < n; i++)
                builtin_store(d, (size_t)i + (size_t)n * ((size_t)j + (size_t)n * (size_t)k), type,
                              f(-1 + i * h, -1 + j * h, -1 + k * h));
    *out = v;
    return PVR_OK;
}

pvr_status pvr_volume_marschner_lobb(int n, pvr_volume **out, pvr_err *err)
{
    return builtin_sample(n, PVR_FLOAT32, pvr_marschner_lobb, "builtin:ml", out, err);
}

pvr_status pvr_volume_shells(int n, pvr_volume **out, pvr_err *err)
{
    return builtin_sample(n, PVR_FLOAT32, pvr_shells, "builtin:shells", out, err);
}

/* builtin:ml:N:TYPE and builtin:shells:N:TYPE (which = 'm' or 's'), for
 * pvr_volume_open in volume.c, which declares it (the only caller). */
pvr_status pvri_volume_builtin_typed(char which, int n, pvr_voxel_type type, pvr_volume **out, pvr_err *err);
pvr_status pvri_volume_builtin_typed(char which, int n, pvr_voxel_type type, pvr_volume **out, pvr_err *err)
{
    if (which == 's') return builtin_sample(n, type, pvr_shells, "builtin:shells", out, err);
    return builtin_sample(n, type, pvr_marschner_lobb, "builtin:ml", out, err);
}
