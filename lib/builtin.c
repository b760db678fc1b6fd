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

static pvr_status builtin_sample(int n, double (*f)(double, double, double), const char *what,
                                 pvr_volume **out, pvr_err *err)
{
    int dims[3] = {n, n, n};
    double h, spacing[3], origin[3] = {-1, -1, -1};
    pvr_volume *v;
    pvr_status s;
    float *d;
    int i, j, k;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "%s: no output pointer", what);
    *out = NULL;
    if (n < 2 || n > 4096) return pvr_err_set(err, PVR_EINVAL, "%s: N = %d must be in 2..4096", what, n);
    h = 2.0 / (n - 1);
    spacing[0] = spacing[1] = spacing[2] = h;
    if ((s = pvr_volume_create(PVR_FLOAT32, dims, spacing, origin, &v, err))) return s;
    d = pvr_volume_data(v);
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < n; k++)
        for (j = 0; j < n; j++)
            for (i = 0; i < n; i++)
                d[(size_t)i + (size_t)n * ((size_t)j + (size_t)n * (size_t)k)] =
                    (float)f(-1 + i * h, -1 + j * h, -1 + k * h);
    *out = v;
    return PVR_OK;
}

pvr_status pvr_volume_marschner_lobb(int n, pvr_volume **out, pvr_err *err)
{
    return builtin_sample(n, pvr_marschner_lobb, "builtin:ml", out, err);
}

pvr_status pvr_volume_shells(int n, pvr_volume **out, pvr_err *err)
{
    return builtin_sample(n, pvr_shells, "builtin:shells", out, err);
}
