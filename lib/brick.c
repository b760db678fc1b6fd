/*
 * brick.c - brick storage: a brick's voxels (owned box plus ghosts) and the
 * per-mode caches built from them (see renderi.h for the other parts).
 */
#define _DEFAULT_SOURCE /* madvise */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include "renderi.h"

/* --- bricks --------------------------------------------------------------- */

/* Large voxel arrays are 2 MiB aligned and asked to live on huge pages: a
 * ray steps through z-slices megabytes apart, and with 4 KiB pages nearly
 * every sample missed the TLB. */
void *pvri_brick_malloc(size_t bytes)
{
    void *p = NULL;
    const size_t huge = (size_t)2 << 20;
    if (bytes < huge) return malloc(bytes ? bytes : 1);
    if (posix_memalign(&p, huge, (bytes + huge - 1) / huge * huge)) return NULL;
#ifdef MADV_HUGEPAGE
    madvise(p, (bytes + huge - 1) / huge * huge, MADV_HUGEPAGE);
#endif
    return p;
}

void pvr_brick_stored_box(const int lo[3], const int hi[3], const int gdims[3], int slo[3], int shi[3])
{
    int a;
    if (!lo || !hi || !gdims || !slo || !shi) return;
    for (a = 0; a < 3; a++) {
        slo[a] = lo[a] > 1 ? lo[a] - 2 : 0;
        shi[a] = hi[a] < gdims[a] - 2 ? hi[a] + 2 : gdims[a] - 1;
    }
}

static float brick_norm(double v, double r0, double inv)
{
    if (!isfinite(v)) return NAN; /* policy: non-finite voxels are transparent */
    return (float)((v - r0) * inv);
}

static pvr_status brick_alloc(const int gdims[3], const double spacing[3], const double origin[3],
                              const double range[2], const int lo[3], const int hi[3], pvr_brick **out,
                              pvr_err *err)
{
    pvr_brick *b;
    size_t n = 1;
    int a;
    *out = NULL;
    if (!isfinite(range[0]) || !isfinite(range[1]) || !(range[0] < range[1]))
        return pvr_err_set(err, PVR_EINVAL, "brick: value range [%g, %g] is empty or not finite", range[0],
                           range[1]);
    for (a = 0; a < 3; a++) {
        if (gdims[a] < 2 || lo[a] < 0 || hi[a] > gdims[a] - 1 || lo[a] >= hi[a])
            return pvr_err_set(err, PVR_EINVAL, "brick: owned box %c [%d, %d] not inside 0..%d or empty",
                               "xyz"[a], lo[a], hi[a], gdims[a] - 1);
        if (!(spacing[a] > 0) || !isfinite(spacing[a]) || !isfinite(origin[a]))
            return pvr_err_set(err, PVR_EINVAL, "brick: bad spacing or origin on axis %c", "xyz"[a]);
    }
    b = calloc(1, sizeof *b);
    if (!b) return pvr_err_set(err, PVR_ENOMEM, "brick: out of memory");
    memcpy(b->gdims, gdims, sizeof b->gdims);
    memcpy(b->spacing, spacing, sizeof b->spacing);
    memcpy(b->origin, origin, sizeof b->origin);
    memcpy(b->lo, lo, sizeof b->lo);
    memcpy(b->hi, hi, sizeof b->hi);
    b->range[0] = range[0];
    b->range[1] = range[1];
    pvr_brick_stored_box(lo, hi, gdims, b->slo, b->shi);
    for (a = 0; a < 3; a++) {
        b->sd[a] = b->shi[a] - b->slo[a] + 1;
        if (!pvri_mul_size(n, (size_t)b->sd[a], &n)) {
            free(b);
            return pvr_err_set(err, PVR_EOVERFLOW, "brick: size overflows");
        }
    }
    b->nvox = n;
    if (n > (size_t)-1 / (4 * sizeof(float)) || !(b->val = pvri_brick_malloc(n * sizeof(float)))) {
        free(b);
        return pvr_err_set(err, PVR_ENOMEM, "brick: cannot allocate %zu voxels", n);
    }
    *out = b;
    return PVR_OK;
}

pvr_status pvr_brick_create(const pvr_volume *v, const int lo[3], const int hi[3], const double range_in[2],
                            pvr_brick **out, pvr_err *err)
{
    double range[2], inv;
    pvr_brick *b;
    pvr_status s;
    int i, j, k;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "brick: no output pointer");
    *out = NULL;
    if (!v || !lo || !hi) return pvr_err_set(err, PVR_EINVAL, "brick: no volume or box");
    if (range_in) { range[0] = range_in[0]; range[1] = range_in[1]; }
    else pvr_volume_range(v, range);
    if ((s = brick_alloc(v->dims, v->spacing, v->origin, range, lo, hi, &b, err))) return s;
    inv = 1.0 / (range[1] - range[0]);
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < b->sd[2]; k++)
        for (j = 0; j < b->sd[1]; j++)
            for (i = 0; i < b->sd[0]; i++)
                b->val[(size_t)i + (size_t)b->sd[0] * ((size_t)j + (size_t)b->sd[1] * (size_t)k)] =
                    brick_norm(pvr_volume_get(v, b->slo[0] + i, b->slo[1] + j, b->slo[2] + k), range[0], inv);
    if (pvri_brick_build_macrocells(b)) {
        pvr_brick_destroy(b);
        return pvr_err_set(err, PVR_ENOMEM, "brick: cannot allocate macrocells");
    }
    *out = b;
    return PVR_OK;
}

pvr_status pvr_brick_create_from(const int gdims[3], const double spacing[3], const double origin[3],
                                 const double range[2], const int lo[3], const int hi[3], const float *data,
                                 pvr_brick **out, pvr_err *err)
{
    pvr_brick *b;
    pvr_status s;
    double inv;
    size_t n;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "brick: no output pointer");
    *out = NULL;
    if (!gdims || !spacing || !origin || !range || !lo || !hi || !data)
        return pvr_err_set(err, PVR_EINVAL, "brick: missing argument");
    if ((s = brick_alloc(gdims, spacing, origin, range, lo, hi, &b, err))) return s;
    inv = 1.0 / (range[1] - range[0]);
    for (n = 0; n < b->nvox; n++) b->val[n] = brick_norm((double)data[n], range[0], inv);
    if (pvri_brick_build_macrocells(b)) {
        pvr_brick_destroy(b);
        return pvr_err_set(err, PVR_ENOMEM, "brick: cannot allocate macrocells");
    }
    *out = b;
    return PVR_OK;
}

void pvr_brick_destroy(pvr_brick *b)
{
    if (!b) return;
    free(b->val);
    free(b->grad4);
    free(b->shade2);
    free(b->nrm3);
    free(b->pit);
    free(b->pit_key);
    free(b->vis);
    free(b->mc_min);
    free(b->mc_max);
    free(b->mc_empty);
    free(b->class_key);
    free(b);
}

/* NULL bricks: boxes come back zeroed, the footprint empty. */
void pvr_brick_owned(const pvr_brick *b, int lo[3], int hi[3])
{
    if (!lo || !hi) return;
    if (!b) {
        memset(lo, 0, 3 * sizeof(int));
        memset(hi, 0, 3 * sizeof(int));
        return;
    }
    memcpy(lo, b->lo, sizeof b->lo);
    memcpy(hi, b->hi, sizeof b->hi);
}

void pvr_brick_world_box(const pvr_brick *b, double lo[3], double hi[3])
{
    int a;
    if (!lo || !hi) return;
    for (a = 0; a < 3; a++) {
        if (!b) {
            lo[a] = hi[a] = 0;
            continue;
        }
        lo[a] = b->origin[a] + b->lo[a] * b->spacing[a];
        hi[a] = b->origin[a] + b->hi[a] * b->spacing[a];
    }
}

void pvr_brick_volume_box(const pvr_brick *b, double lo[3], double hi[3])
{
    int a;
    if (!lo || !hi) return;
    for (a = 0; a < 3; a++) {
        if (!b) {
            lo[a] = hi[a] = 0;
            continue;
        }
        lo[a] = b->origin[a];
        hi[a] = b->origin[a] + (b->gdims[a] - 1) * b->spacing[a];
    }
}

/* Central differences in world units, one-sided on the volume's faces.
 * Only voxels of the owned box are ever sampled; others get 0. */
static void brick_gradient(const pvr_brick *b, int i, int j, int k, float g[3])
{
    const int c[3] = {i, j, k};
    const size_t st[3] = {1, (size_t)b->sd[0], (size_t)b->sd[0] * (size_t)b->sd[1]};
    size_t idx = (size_t)i + st[1] * (size_t)j + st[2] * (size_t)k;
    int a;
    for (a = 0; a < 3; a++) {
        int gi = b->slo[a] + c[a];
        double d;
        if (gi == 0) d = ((double)b->val[idx + st[a]] - b->val[idx]) / b->spacing[a];
        else if (gi == b->gdims[a] - 1) d = ((double)b->val[idx] - b->val[idx - st[a]]) / b->spacing[a];
        else d = ((double)b->val[idx + st[a]] - b->val[idx - st[a]]) / (2.0 * b->spacing[a]);
        g[a] = (float)d;
    }
}

/* Voxels whose value, gradient or shade a sample can read: the owned box
 * and one voxel around it (pre-integrated segment ends reach half a step
 * past the box), within the volume. Their central differences need the
 * second ghost voxel. */
int pvri_brick_sampled(const pvr_brick *b, int i, int j, int k)
{
    int gi = b->slo[0] + i, gj = b->slo[1] + j, gk = b->slo[2] + k;
    return gi >= b->lo[0] - 1 && gi <= b->hi[0] + 1 && gj >= b->lo[1] - 1 && gj <= b->hi[1] + 1 &&
           gk >= b->lo[2] - 1 && gk <= b->hi[2] + 1;
}

pvr_status pvri_brick_build_grad4(pvr_brick *b)
{
    int i, j, k;
    if (b->grad4) return PVR_OK;
    b->grad4 = pvri_brick_malloc(b->nvox * 4 * sizeof(float));
    if (!b->grad4) return PVR_ENOMEM;
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < b->sd[2]; k++)
        for (j = 0; j < b->sd[1]; j++)
            for (i = 0; i < b->sd[0]; i++) {
                size_t idx = (size_t)i + (size_t)b->sd[0] * ((size_t)j + (size_t)b->sd[1] * (size_t)k);
                float *o = b->grad4 + 4 * idx, g[3] = {0, 0, 0};
                if (pvri_brick_sampled(b, i, j, k)) brick_gradient(b, i, j, k, g);
                o[0] = b->val[idx];
                o[1] = g[0];
                o[2] = g[1];
                o[3] = g[2];
            }
    return PVR_OK;
}

/* Unit normals of the sampled voxels (zero where the gradient vanishes or
 * is not finite), built once per brick: a view change then costs one dot
 * product per voxel. */
static pvr_status brick_build_normals(pvr_brick *b)
{
    int i, j, k;
    if (b->nrm3) return PVR_OK;
    if (!(b->nrm3 = pvri_brick_malloc(b->nvox * 3 * sizeof(float)))) return PVR_ENOMEM;
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < b->sd[2]; k++)
        for (j = 0; j < b->sd[1]; j++)
            for (i = 0; i < b->sd[0]; i++) {
                size_t idx = (size_t)i + (size_t)b->sd[0] * ((size_t)j + (size_t)b->sd[1] * (size_t)k);
                float g[3] = {0, 0, 0}, *n = b->nrm3 + 3 * idx, nx = 0, ny = 0, nz = 0;
                static const float L0[3] = {0, 0, 0};
                if (pvri_brick_sampled(b, i, j, k)) {
                    brick_gradient(b, i, j, k, g);
                    if (g[0] == g[0] && g[1] == g[1] && g[2] == g[2]) pvri_shade_diffuse(g[0], g[1], g[2], L0, &nx, &ny, &nz);
                }
                n[0] = nx;
                n[1] = ny;
                n[2] = nz;
            }
    return PVR_OK;
}

/* Preshades (value, ambient + diffuse) per voxel for gouraud: only voxels
 * that a sample can read, and with skipping only those of non-empty
 * macrocells. Rebuilt when the light, the lighting or the classification
 * changes. A vanishing gradient counts as facing the light, as in phong. */
pvr_status pvri_brick_build_shade2(pvr_brick *b, const float L[3], double ka, double kd, int only_visible,
                                     uint64_t *shaded)
{
    double key[7] = {L[0], L[1], L[2], ka, kd, only_visible, only_visible ? (double)b->class_gen : 0};
    const float fka = (float)ka, fkd = (float)kd;
    long n = 0, idx, nv = (long)b->nvox;
    if (b->shade2 && b->shade_valid && memcmp(key, b->shade_key, sizeof key) == 0) return PVR_OK;
    if (brick_build_normals(b) || pvri_brick_build_vis(b, only_visible)) return PVR_ENOMEM;
    if (!b->shade2 && !(b->shade2 = pvri_brick_malloc(b->nvox * 2 * sizeof(float)))) return PVR_ENOMEM;
#pragma omp parallel for schedule(static) reduction(+ : n)
    for (idx = 0; idx < nv; idx++) {
        const float *q = b->nrm3 + 3 * idx;
        float sh = 0;
        if (b->vis[idx]) {
            if (q[0] != 0 || q[1] != 0 || q[2] != 0) sh = fka + fkd * fabsf(q[0] * L[0] + q[1] * L[1] + q[2] * L[2]);
            else sh = fka + fkd;
            n++;
        }
        b->shade2[2 * idx] = b->val[idx];
        b->shade2[2 * idx + 1] = sh;
    }
    memcpy(b->shade_key, key, sizeof key);
    b->shade_valid = 1;
    *shaded += (uint64_t)n;
    return PVR_OK;
}

pvr_status pvr_brick_sample(pvr_brick *b, const double p[3], double *value, double grad[3])
{
    int c[3], a;
    float f[3], r[4];
    ptrdiff_t base;
    if (!b || !p || !value) return PVR_EINVAL;
    for (a = 0; a < 3; a++) {
        int closed = b->hi[a] == b->gdims[a] - 1;
        if (!(p[a] >= b->lo[a]) || (closed ? !(p[a] <= b->hi[a]) : !(p[a] < b->hi[a]))) return PVR_ERANGE;
        c[a] = (int)p[a];
        if (c[a] > b->gdims[a] - 2) c[a] = b->gdims[a] - 2;
        f[a] = (float)(p[a] - c[a]);
    }
    if (pvri_brick_build_grad4(b)) return PVR_ENOMEM;
    base = (ptrdiff_t)(c[0] - b->slo[0]) + (ptrdiff_t)b->sd[0] * (c[1] - b->slo[1]) +
           (ptrdiff_t)b->sd[0] * b->sd[1] * (c[2] - b->slo[2]);
    pvri_trilerp(b->grad4, 4, base, b->sd[0], (ptrdiff_t)b->sd[0] * b->sd[1], f[0], f[1], f[2], r);
    *value = b->range[0] + (double)r[0] * (b->range[1] - b->range[0]);
    if (grad)
        for (a = 0; a < 3; a++) grad[a] = (double)r[1 + a] * (b->range[1] - b->range[0]);
    return PVR_OK;
}
