/*
 * render_params.c - render settings (defaults, checks, names), the light,
 * opacity correction, and the tables derived from a TF: the baked 1-D
 * table and the pre-integration table.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "renderi.h"

/* --- parameters ------------------------------------------------------------ */

pvr_status pvri_check_ray_samples(const int gdims[3], const double sp[3], double rate, pvr_err *err)
{
    double diag = 0, minsp = sp[0], n;
    int a;
    for (a = 0; a < 3; a++) {
        double e = (gdims[a] - 1) * sp[a];
        diag += e * e;
        if (sp[a] < minsp) minsp = sp[a];
    }
    diag = sqrt(diag);
    n = diag / (minsp / rate);
    if (!(n <= PVRI_MAX_RAY_SAMPLES))
        return pvr_err_set(err, PVR_EINVAL,
                           "render: a ray through the volume could take %.3g samples (box diagonal %g / step %g, the "
                           "smallest spacing %g over rate %g); at most %d are allowed: the spacing (%g, %g, %g) is "
                           "too uneven or the rate too high",
                           n, diag, minsp / rate, minsp, rate, PVRI_MAX_RAY_SAMPLES, sp[0], sp[1], sp[2]);
    return PVR_OK;
}

const char *pvr_shading_name(pvr_shading s)
{
    switch (s) {
    case PVR_SHADE_NONE: return "none";
    case PVR_SHADE_GOURAUD: return "gouraud";
    case PVR_SHADE_PHONG: return "phong";
    }
    return "unknown";
}

pvr_status pvr_shading_parse(const char *name, pvr_shading *out)
{
    if (!name || !out) return PVR_EINVAL;
    if (strcmp(name, "none") == 0) *out = PVR_SHADE_NONE;
    else if (strcmp(name, "gouraud") == 0) *out = PVR_SHADE_GOURAUD;
    else if (strcmp(name, "phong") == 0) *out = PVR_SHADE_PHONG;
    else return PVR_EINVAL;
    return PVR_OK;
}

void pvr_render_params_default(pvr_render_params *rp)
{
    if (!rp) return;
    memset(rp, 0, sizeof *rp);
    rp->rate = 1.0;
    rp->supersample = 1;
    rp->ert = 0.99;
    rp->shading = PVR_SHADE_PHONG;
    rp->ambient = 0.2;
    rp->diffuse = 0.7;
    rp->specular = 0.3;
    rp->shininess = 32;
    rp->threads = 0;
    rp->tile = 16;
    rp->tf_table_size = 4096;
    rp->skip_empty = 1;
    rp->preintegrate = 0;
    rp->preint_size = 128;
}

pvr_status pvr_render_params_check(const pvr_render_params *rp, pvr_err *err)
{
    if (!rp) return pvr_err_set(err, PVR_EINVAL, "render: no parameters");
    if (!(rp->rate > 0) || !(rp->rate <= 1024))
        return pvr_err_set(err, PVR_EINVAL, "rate %g: samples per voxel must be in (0, 1024]", rp->rate);
    if (rp->supersample < 1 || rp->supersample > 16)
        return pvr_err_set(err, PVR_EINVAL, "supersample %d: must be in 1..16", rp->supersample);
    if (!(rp->ert > 0) || !(rp->ert <= 1e300))
        return pvr_err_set(err, PVR_EINVAL, "ert %g: threshold must be in (0, 1] (1 = off)", rp->ert);
    if ((int)rp->shading < 0 || (int)rp->shading > 2)
        return pvr_err_set(err, PVR_EINVAL, "shading %d: unknown mode", (int)rp->shading);
    if (!(rp->ambient >= 0 && rp->ambient <= 1) || !(rp->diffuse >= 0 && rp->diffuse <= 1) ||
        !(rp->specular >= 0 && rp->specular <= 1) || !(rp->shininess >= 1 && rp->shininess <= 1024))
        return pvr_err_set(err, PVR_EINVAL, "lighting: ambient/diffuse/specular in [0,1], shininess in [1,1024]");
    if (rp->threads < 0 || rp->threads > 1024)
        return pvr_err_set(err, PVR_EINVAL, "threads %d: must be 0 (all) .. 1024", rp->threads);
    if (rp->tile < 1 || rp->tile > 1024) return pvr_err_set(err, PVR_EINVAL, "tile %d: must be 1..1024", rp->tile);
    if (!isfinite(rp->light[0]) || !isfinite(rp->light[1]) || !isfinite(rp->light[2]))
        return pvr_err_set(err, PVR_EINVAL, "light: direction must be finite (0,0,0 = headlight)");
    if (rp->preintegrate && (rp->preint_size < 16 || rp->preint_size > 1024))
        return pvr_err_set(err, PVR_EINVAL, "preint_size %d: must be 16..1024", rp->preint_size);
    if (rp->preintegrate && rp->rate < 0.5)
        return pvr_err_set(err, PVR_EINVAL,
                           "rate %g: pre-integration needs rate >= 0.5 (segment ends must stay within one ghost voxel)",
                           rp->rate);
    if (rp->jitter != 0 && rp->jitter != 1)
        return pvr_err_set(err, PVR_EINVAL, "jitter %d: must be 0 (off) or 1 (on)", rp->jitter);
    if (rp->tf_table_size < 2 || rp->tf_table_size > (1 << 20))
        return pvr_err_set(err, PVR_EINVAL, "tf_table_size %d: must be 2..1048576", rp->tf_table_size);
    return PVR_OK;
}

/* A 32-bit integer mix (xorshift-multiply rounds): every input bit
 * reaches every output bit. */
static uint32_t jitter_mix(uint32_t h)
{
    h ^= h >> 16;
    h *= 0x7feb352dU;
    h ^= h >> 15;
    h *= 0x846ca68bU;
    h ^= h >> 16;
    return h;
}

double pvr_jitter_offset(int x, int y, int s)
{
    uint32_t h = jitter_mix((uint32_t)x + 0x9e3779b9U);
    h = jitter_mix(h ^ ((uint32_t)y + 0x85ebca6bU));
    h = jitter_mix(h ^ ((uint32_t)s + 0xc2b2ae35U));
    return (double)(h >> 8) * (1.0 / 16777216.0);
}

void pvr_light_dir(const pvr_render_params *rp, const pvr_camera *cam, double L[3])
{
    double n;
    int a;
    if (!L) return;
    n = rp ? sqrt(rp->light[0] * rp->light[0] + rp->light[1] * rp->light[1] + rp->light[2] * rp->light[2]) : 0;
    for (a = 0; a < 3; a++) L[a] = n > 0 ? rp->light[a] / n : cam ? -cam->fwd[a] : a == 2 ? 1.0 : 0.0;
}

double pvr_opacity_correct(double a, double r)
{
    if (!(a > 0)) return 0.0;
    if (a >= 1) return 1.0;
    return -expm1(r * log1p(-a));
}

/* Bakes the TF into ntab + 1 entries (the last repeats, for interpolation)
 * over u in [0, 1], with opacity corrected for step ratio r. */
float *pvri_tf_bake(const pvr_tf *tf, const double range[2], int ntab, double r)
{
    float *tab = malloc((size_t)(ntab + 1) * 4 * sizeof(float));
    int j;
    if (!tab) return NULL;
    for (j = 0; j < ntab; j++) {
        double rgba[4], x = range[0] + (range[1] - range[0]) * (double)j / (double)(ntab - 1);
        pvr_tf_eval(tf, x, range, rgba);
        tab[4 * j] = (float)rgba[0];
        tab[4 * j + 1] = (float)rgba[1];
        tab[4 * j + 2] = (float)rgba[2];
        tab[4 * j + 3] = (float)pvr_opacity_correct(rgba[3], r);
    }
    memcpy(tab + 4 * ntab, tab + 4 * (ntab - 1), 4 * sizeof(float));
    return tab;
}

/* --- pre-integration ------------------------------------------------------ */

/*
 * The segment table from the baked 1-D table (opacity already corrected for
 * a whole step): entry (i, j) integrates, front to back in M sub-steps, a
 * scalar going linearly from i/(n-1) to j/(n-1). A sub-step's opacity is
 * 1 - (1 - a')^(1/M), from the interpolated log-transmittance, so the
 * table's diagonal equals the 1-D table exactly in the limit.
 */
pvr_status pvri_brick_build_preint(pvr_brick *b, const float *tab, int ntab, int n)
{
    size_t keyn = (size_t)(ntab + 1) * 4;
    double *ext;
    int i;
    if (b->pit && b->pit_n == n && b->pit_keyn == (int)keyn && memcmp(b->pit_key, tab, keyn * sizeof(float)) == 0)
        return PVR_OK;
    free(b->pit);
    free(b->pit_key);
    b->pit = malloc((size_t)n * (size_t)n * 4 * sizeof(float));
    b->pit_key = malloc(keyn * sizeof(float));
    ext = malloc((size_t)(ntab + 1) * sizeof(double));
    if (!b->pit || !b->pit_key || !ext) {
        free(ext);
        free(b->pit);
        b->pit = NULL;
        return PVR_ENOMEM;
    }
    memcpy(b->pit_key, tab, keyn * sizeof(float));
    b->pit_keyn = (int)keyn;
    b->pit_n = n;
    for (i = 0; i <= ntab; i++) ext[i] = tab[4 * i + 3] >= 1 ? -INFINITY : log1p(-(double)tab[4 * i + 3]);
#pragma omp parallel for schedule(dynamic, 4)
    for (i = 0; i < n; i++) {
        int j;
        for (j = 0; j < n; j++) {
            double uf = (double)i / (n - 1), ub = (double)j / (n - 1), C[3] = {0, 0, 0}, A = 0;
            int M = 4 + 2 * abs(i - j), m; /* sub-steps: enough for the value span, at most 32 */
            float *o = b->pit + 4 * ((size_t)i * (size_t)n + (size_t)j);
            if (M > 32) M = 32;
            for (m = 0; m < M; m++) {
                double u = uf + (ub - uf) * (m + 0.5) / M, f = u * (ntab - 1), w, e, as;
                const float *t0;
                int q;
                if (f < 0) f = 0;
                if (f > ntab - 1) f = ntab - 1;
                q = (int)f;
                w = f - q;
                t0 = tab + 4 * q;
                if ((ext[q] == -INFINITY && w < 1) || (ext[q + 1] == -INFINITY && w > 0)) e = -INFINITY;
                else e = ext[q] + w * (ext[q + 1] - ext[q]);
                as = e == -INFINITY ? 1.0 : -expm1(e / M);
                if (as > 0) {
                    double wgt = (1 - A) * as;
                    C[0] += wgt * (t0[0] + w * (t0[4] - t0[0]));
                    C[1] += wgt * (t0[1] + w * (t0[5] - t0[1]));
                    C[2] += wgt * (t0[2] + w * (t0[6] - t0[2]));
                    A += wgt;
                }
            }
            o[0] = (float)C[0];
            o[1] = (float)C[1];
            o[2] = (float)C[2];
            o[3] = (float)A;
        }
    }
    free(ext);
    return PVR_OK;
}
