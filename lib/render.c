/*
 * render.c - bricks and the local ray caster.
 *
 * Divided into: bricks (creation from a volume or from received voxels,
 * per-mode caches: gradients for phong, preshaded voxels for gouraud), the
 * TF table, the footprint, and the ray loop.
 *
 * The ray loop is written once (cast_ray) with the shading mode as a
 * compile-time constant of three thin wrappers, so each mode gets its own
 * specialised loop: none interpolates 1 channel, gouraud 2 (value, shade),
 * phong 4 (value, gradient) per sample, as in the paper.
 *
 * Sample positions are computed from the sample index (t = t_entry +
 * (k + 1/2) dt), never accumulated, so no position drifts along long rays,
 * and a brick's samples are exactly those of the global lattice that fall in
 * its owned region (see render.h).
 */
#define _DEFAULT_SOURCE /* madvise */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#include "pvri.h"

struct pvr_brick {
    int gdims[3];
    double spacing[3], origin[3], range[2];
    int lo[3], hi[3];   /* owned box, voxel indices (inclusive) */
    int slo[3], shi[3]; /* stored box, inclusive */
    int sd[3];          /* stored dims */
    size_t nvox;
    float *val;         /* normalised value u = (v - r0) / (r1 - r0); NaN = non-finite voxel */
    float *grad4;       /* phong: (u, gx, gy, gz) per voxel, built once */
    float *shade2;      /* gouraud: (u, shade) per voxel, rebuilt when the light changes */
    float *nrm3;        /* gouraud: unit normal per sampled voxel (0 = none), built once */
    unsigned char *vis; /* gouraud: voxel read by a non-empty macrocell, per classification */
    unsigned vis_gen;   /* what the mask was made for: 2 class_gen + 1, or 0 (all sampled) */
    int vis_valid;
    float *pit;            /* pre-integration table, pit_n^2 x (r,g,b,a) premultiplied */
    int pit_n;
    float *pit_key;        /* the 1-D table (4 x (ntab + 1)) it was built from */
    int pit_keyn;
    double shade_key[7];
    int shade_valid;
    /* empty-space skipping: macrocells of MC^3 cells, aligned globally */
    int mlo[3], mcd[3];    /* first global macrocell index, macrocell counts */
    float *mc_min, *mc_max;
    unsigned char *mc_empty;
    float *class_key;      /* the opacity column the classification was made for */
    int class_n, nonempty;
    unsigned class_gen;    /* bumped by every reclassification */
    int nelo[3], nehi[3];  /* voxel box of the non-empty macrocells (owned part) */
};

#define MC 8
#define PREFETCH_AHEAD 3

/* --- bricks --------------------------------------------------------------- */

/* Large voxel arrays are 2 MiB aligned and asked to live on huge pages: a
 * ray steps through z-slices megabytes apart, and with 4 KiB pages nearly
 * every sample missed the TLB (measured: phong on ML 256^3 went from
 * 10 to ~N Msamples/s per core, see the issue note). */
static void *brick_malloc(size_t bytes)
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

static pvr_status brick_build_macrocells(pvr_brick *b);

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
    if (n > (size_t)-1 / (4 * sizeof(float)) || !(b->val = brick_malloc(n * sizeof(float)))) {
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
    if (brick_build_macrocells(b)) {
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
    if (brick_build_macrocells(b)) {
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
static int brick_sampled(const pvr_brick *b, int i, int j, int k)
{
    int gi = b->slo[0] + i, gj = b->slo[1] + j, gk = b->slo[2] + k;
    return gi >= b->lo[0] - 1 && gi <= b->hi[0] + 1 && gj >= b->lo[1] - 1 && gj <= b->hi[1] + 1 &&
           gk >= b->lo[2] - 1 && gk <= b->hi[2] + 1;
}

static pvr_status brick_build_macrocells(pvr_brick *b)
{
    int a, m;
    size_t n;
    for (a = 0; a < 3; a++) { /* cells lo .. hi-1 are sampled (p = N-1 uses cell N-2) */
        b->mlo[a] = b->lo[a] / MC;
        b->mcd[a] = (b->hi[a] - 1) / MC - b->mlo[a] + 1;
    }
    n = (size_t)b->mcd[0] * (size_t)b->mcd[1] * (size_t)b->mcd[2];
    b->mc_min = malloc(n * sizeof(float));
    b->mc_max = malloc(n * sizeof(float));
    b->mc_empty = malloc(n);
    if (!b->mc_min || !b->mc_max || !b->mc_empty) return PVR_ENOMEM;
#pragma omp parallel for schedule(static)
    for (m = 0; m < (int)n; m++) {
        int mi = m % b->mcd[0], mj = (m / b->mcd[0]) % b->mcd[1], mk = m / (b->mcd[0] * b->mcd[1]);
        int v0[3], v1[3], c[3] = {mi, mj, mk}, i, j, k, ax;
        float lo = INFINITY, hi = -INFINITY;
        /* voxels the cell's samples interpolate, grown by one voxel (within
         * the stored box) so that pre-integrated segments, whose ends lie up
         * to half a step outside the cell, are covered too */
        for (ax = 0; ax < 3; ax++) {
            int g = (b->mlo[ax] + c[ax]) * MC;
            v0[ax] = (g > b->lo[ax] ? g : b->lo[ax]) - 1;
            v1[ax] = (g + MC < b->hi[ax] ? g + MC : b->hi[ax]) + 1;
            if (v0[ax] < b->slo[ax]) v0[ax] = b->slo[ax];
            if (v1[ax] > b->shi[ax]) v1[ax] = b->shi[ax];
        }
        for (k = v0[2]; k <= v1[2]; k++)
            for (j = v0[1]; j <= v1[1]; j++)
                for (i = v0[0]; i <= v1[0]; i++) {
                    float v = b->val[(size_t)(i - b->slo[0]) +
                                     (size_t)b->sd[0] * ((size_t)(j - b->slo[1]) + (size_t)b->sd[1] * (size_t)(k - b->slo[2]))];
                    if (v < lo) lo = v;
                    if (v > hi) hi = v;
                }
        b->mc_min[m] = lo;
        b->mc_max[m] = hi;
    }
    return PVR_OK;
}

/* Classifies the macrocells for a baked TF table (opacity in column 3),
 * unless the table's opacities are those of the last classification. A
 * prefix count of non-zero entries answers "any opacity in [j0, j1]" in
 * O(1). Returns the number of non-empty macrocells. */
static pvr_status brick_classify(pvr_brick *b, const float *tab, int ntab)
{
    int *cnt, j, m, n = b->mcd[0] * b->mcd[1] * b->mcd[2], a;
    float *key;
    if (b->class_key && b->class_n == ntab) {
        for (j = 0; j < ntab; j++)
            if (b->class_key[j] != tab[4 * j + 3]) break;
        if (j == ntab) return PVR_OK;
    }
    key = realloc(b->class_key, (size_t)ntab * sizeof(float));
    cnt = malloc((size_t)(ntab + 1) * sizeof(int));
    if (!key || !cnt) {
        if (key) b->class_key = key;
        free(cnt);
        return PVR_ENOMEM;
    }
    b->class_key = key;
    b->class_n = ntab;
    b->class_gen++;
    cnt[0] = 0;
    for (j = 0; j < ntab; j++) {
        key[j] = tab[4 * j + 3];
        cnt[j + 1] = cnt[j] + (tab[4 * j + 3] > 0);
    }
    b->nonempty = 0;
    for (a = 0; a < 3; a++) { b->nelo[a] = b->hi[a]; b->nehi[a] = b->lo[a]; }
    for (m = 0; m < n; m++) {
        float lo = b->mc_min[m], hi = b->mc_max[m];
        int j0, j1;
        if (!(lo <= hi)) { /* only NaN voxels */
            b->mc_empty[m] = 1;
            continue;
        }
        /* table positions the cell's samples can reach, one entry of slack
         * for float rounding in interpolation, clamped as the lookup does */
        lo = lo * (float)(ntab - 1);
        hi = hi * (float)(ntab - 1);
        j0 = lo < 1 ? 0 : lo > ntab - 1 ? ntab - 1 : (int)lo - 1;
        j1 = hi < 0 ? 1 : hi > ntab - 2 ? ntab - 1 : (int)hi + 2;
        if (j0 < 0) j0 = 0;
        if (j1 > ntab - 1) j1 = ntab - 1;
        b->mc_empty[m] = cnt[j1 + 1] - cnt[j0] == 0;
        if (!b->mc_empty[m]) {
            int c[3] = {m % b->mcd[0], (m / b->mcd[0]) % b->mcd[1], m / (b->mcd[0] * b->mcd[1])};
            b->nonempty++;
            for (a = 0; a < 3; a++) {
                int g0 = (b->mlo[a] + c[a]) * MC, g1 = g0 + MC;
                if (g0 < b->lo[a]) g0 = b->lo[a];
                if (g1 > b->hi[a]) g1 = b->hi[a];
                if (g0 < b->nelo[a]) b->nelo[a] = g0;
                if (g1 > b->nehi[a]) b->nehi[a] = g1;
            }
        }
    }
    free(cnt);
    return PVR_OK;
}

static pvr_status brick_build_grad4(pvr_brick *b)
{
    int i, j, k;
    if (b->grad4) return PVR_OK;
    b->grad4 = brick_malloc(b->nvox * 4 * sizeof(float));
    if (!b->grad4) return PVR_ENOMEM;
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < b->sd[2]; k++)
        for (j = 0; j < b->sd[1]; j++)
            for (i = 0; i < b->sd[0]; i++) {
                size_t idx = (size_t)i + (size_t)b->sd[0] * ((size_t)j + (size_t)b->sd[1] * (size_t)k);
                float *o = b->grad4 + 4 * idx, g[3] = {0, 0, 0};
                if (brick_sampled(b, i, j, k)) brick_gradient(b, i, j, k, g);
                o[0] = b->val[idx];
                o[1] = g[0];
                o[2] = g[1];
                o[3] = g[2];
            }
    return PVR_OK;
}

/* Lambert term of the headlight: two-sided; a vanishing gradient counts as
 * facing the light (unshaded). Shared by gouraud and phong. */
static float shade_diffuse(float gx, float gy, float gz, const float L[3], float *nx, float *ny, float *nz)
{
    float n2 = gx * gx + gy * gy + gz * gz;
    if (!(n2 > 1e-20f)) {
        *nx = *ny = *nz = 0;
        return 1.0f;
    }
    {
        float inv = 1.0f / sqrtf(n2);
        *nx = gx * inv;
        *ny = gy * inv;
        *nz = gz * inv;
        return fabsf(*nx * L[0] + *ny * L[1] + *nz * L[2]);
    }
}

/* 1 when voxel (global g) along axis a is read by a non-empty macrocell:
 * voxel g is interpolated by cells g-1 and g. */
static int voxel_visible(const pvr_brick *b, int gi, int gj, int gk)
{
    int m0[3], m1[3], g[3] = {gi, gj, gk}, a, i, j, k;
    for (a = 0; a < 3; a++) {
        int c0 = g[a] - 1 < b->lo[a] ? b->lo[a] : g[a] - 1, c1 = g[a] > b->hi[a] - 1 ? b->hi[a] - 1 : g[a];
        m0[a] = c0 / MC - b->mlo[a];
        m1[a] = c1 / MC - b->mlo[a];
    }
    for (k = m0[2]; k <= m1[2]; k++)
        for (j = m0[1]; j <= m1[1]; j++)
            for (i = m0[0]; i <= m1[0]; i++)
                if (!b->mc_empty[i + b->mcd[0] * (j + b->mcd[1] * k)]) return 1;
    return 0;
}

/* Unit normals of the sampled voxels (zero where the gradient vanishes or
 * is not finite), built once per brick: a view change then costs one dot
 * product per voxel. */
static pvr_status brick_build_normals(pvr_brick *b)
{
    int i, j, k;
    if (b->nrm3) return PVR_OK;
    if (!(b->nrm3 = brick_malloc(b->nvox * 3 * sizeof(float)))) return PVR_ENOMEM;
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < b->sd[2]; k++)
        for (j = 0; j < b->sd[1]; j++)
            for (i = 0; i < b->sd[0]; i++) {
                size_t idx = (size_t)i + (size_t)b->sd[0] * ((size_t)j + (size_t)b->sd[1] * (size_t)k);
                float g[3] = {0, 0, 0}, *n = b->nrm3 + 3 * idx, nx = 0, ny = 0, nz = 0;
                static const float L0[3] = {0, 0, 0};
                if (brick_sampled(b, i, j, k)) {
                    brick_gradient(b, i, j, k, g);
                    if (g[0] == g[0] && g[1] == g[1] && g[2] == g[2]) shade_diffuse(g[0], g[1], g[2], L0, &nx, &ny, &nz);
                }
                n[0] = nx;
                n[1] = ny;
                n[2] = nz;
            }
    return PVR_OK;
}

/* Which voxels to preshade: those a sample can read, and with skipping
 * only those a non-empty macrocell reads (per classification). */
static pvr_status brick_build_vis(pvr_brick *b, int only_visible)
{
    unsigned gen = only_visible ? b->class_gen * 2u + 1u : 0u;
    int i, j, k;
    if (b->vis && b->vis_valid && b->vis_gen == gen) return PVR_OK;
    if (!b->vis && !(b->vis = brick_malloc(b->nvox))) return PVR_ENOMEM;
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < b->sd[2]; k++)
        for (j = 0; j < b->sd[1]; j++)
            for (i = 0; i < b->sd[0]; i++) {
                size_t idx = (size_t)i + (size_t)b->sd[0] * ((size_t)j + (size_t)b->sd[1] * (size_t)k);
                b->vis[idx] = brick_sampled(b, i, j, k) &&
                              (!only_visible || voxel_visible(b, b->slo[0] + i, b->slo[1] + j, b->slo[2] + k));
            }
    b->vis_gen = gen;
    b->vis_valid = 1;
    return PVR_OK;
}

/* Preshades (value, ambient + diffuse) per voxel for gouraud: only voxels
 * that a sample can read, and with skipping only those of non-empty
 * macrocells. Rebuilt when the light, the lighting or the classification
 * changes. A vanishing gradient counts as facing the light, as in phong. */
static pvr_status brick_build_shade2(pvr_brick *b, const float L[3], double ka, double kd, int only_visible,
                                     uint64_t *shaded)
{
    double key[7] = {L[0], L[1], L[2], ka, kd, only_visible, only_visible ? (double)b->class_gen : 0};
    const float fka = (float)ka, fkd = (float)kd;
    long n = 0, idx, nv = (long)b->nvox;
    if (b->shade2 && b->shade_valid && memcmp(key, b->shade_key, sizeof key) == 0) return PVR_OK;
    if (brick_build_normals(b) || brick_build_vis(b, only_visible)) return PVR_ENOMEM;
    if (!b->shade2 && !(b->shade2 = brick_malloc(b->nvox * 2 * sizeof(float)))) return PVR_ENOMEM;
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
    if (rp->tf_table_size < 2 || rp->tf_table_size > (1 << 20))
        return pvr_err_set(err, PVR_EINVAL, "tf_table_size %d: must be 2..1048576", rp->tf_table_size);
    return PVR_OK;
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

/* --- pre-integration ------------------------------------------------------ */

/*
 * The segment table from the baked 1-D table (opacity already corrected for
 * a whole step): entry (i, j) integrates, front to back in M sub-steps, a
 * scalar going linearly from i/(n-1) to j/(n-1). A sub-step's opacity is
 * 1 - (1 - a')^(1/M), from the interpolated log-transmittance, so the
 * table's diagonal equals the 1-D table exactly in the limit.
 */
static pvr_status brick_build_preint(pvr_brick *b, const float *tab, int ntab, int n)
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

/* --- footprint ------------------------------------------------------------- */

/* Pixel rectangle holding the projection of the voxel box [vlo, vhi]. */
static pvr_rect footprint_of(const pvr_brick *b, const int vlo[3], const int vhi[3], const pvr_camera *cam)
{
    pvr_rect full = {0, 0, cam->width, cam->height}, r;
    double mnx = INFINITY, mny = INFINITY, mxx = -INFINITY, mxy = -INFINITY;
    int c, a;
    for (c = 0; c < 8; c++) {
        double p[3], px, py;
        for (a = 0; a < 3; a++) p[a] = b->origin[a] + ((c >> a) & 1 ? vhi[a] : vlo[a]) * b->spacing[a];
        if (!pvr_camera_project(cam, p, &px, &py)) return full; /* a corner behind the eye */
        if (px < mnx) mnx = px;
        if (px > mxx) mxx = px;
        if (py < mny) mny = py;
        if (py > mxy) mxy = py;
    }
    if (!(mnx > -1e9 && mxx < 1e9 && mny > -1e9 && mxy < 1e9)) return full;
    r.x0 = (int)floor(mnx) - 1;
    r.y0 = (int)floor(mny) - 1;
    r.x1 = (int)ceil(mxx) + 1;
    r.y1 = (int)ceil(mxy) + 1;
    return pvr_rect_intersect(r, full);
}

pvr_rect pvr_brick_footprint(const pvr_brick *b, const pvr_camera *cam)
{
    if (!b || !cam) {
        pvr_rect none = {0, 0, 0, 0};
        return none;
    }
    return footprint_of(b, b->lo, b->hi, cam);
}

/* Trilinear interpolation of n interleaved channels at local cell base
 * with fractions (fx, fy, fz); sy, sz are voxel strides. One routine for
 * the ray loop and pvr_brick_sample, so tests check what rendering uses. */
static inline void trilerp(const float *vol, const int n, ptrdiff_t base, ptrdiff_t sy, ptrdiff_t sz, float fx,
                           float fy, float fz, float *out)
{
    const float *v = vol + n * base;
    int ch;
    sy *= n;
    sz *= n;
    for (ch = 0; ch < n; ch++) {
        float c00 = v[ch] + fx * (v[n + ch] - v[ch]);
        float c10 = v[sy + ch] + fx * (v[sy + n + ch] - v[sy + ch]);
        float c01 = v[sz + ch] + fx * (v[sz + n + ch] - v[sz + ch]);
        float c11 = v[sy + sz + ch] + fx * (v[sy + sz + n + ch] - v[sy + sz + ch]);
        float c0 = c00 + fy * (c10 - c00), c1 = c01 + fy * (c11 - c01);
        out[ch] = c0 + fz * (c1 - c0);
    }
}

/* x^n by squaring for a whole-number exponent (the usual shininess); the
 * general case goes through powf. */
static inline float spec_pow(float x, float n, int ni)
{
    float r = 1.0f;
    if (ni <= 0) return powf(x, n);
    while (ni) {
        if (ni & 1) r *= x;
        x *= x;
        ni >>= 1;
    }
    return r;
}

/* --- the ray loop ---------------------------------------------------------- */

typedef struct ray_ctx {
    const pvr_brick *b;
    const float *tab; /* (r, g, b, a') x (ntab + 1), opacity-corrected */
    float tabmax;     /* ntab - 1 */
    double dt, ert;
    float ka, kd, ks, shin;
    int shin_int;      /* shininess as a whole number, 0 when it is not one */
    float L[3];
    const float *vol; /* val, shade2 or grad4 by mode */
    ptrdiff_t sy, sz; /* strides in voxels */
    double vlo[3], vhi[3]; /* volume box in index space: 0 .. N-1 */
    double blo[3], bhi[3]; /* owned box */
    int closed[3];         /* owned box's upper face is the volume's */
    int cmax[3];           /* largest cell index: N-2 */
    const unsigned char *mc_empty; /* NULL: no empty-space skipping */
    const float *pit;      /* pre-integration table (NULL: off) */
    int pin;               /* its entries per axis */
    int mlo[3], mcd[3];
} ray_ctx;

static int ray_owned(const ray_ctx *c, const double p[3])
{
    int a;
    for (a = 0; a < 3; a++) {
        if (!(p[a] >= c->blo[a])) return 0;
        if (c->closed[a] ? !(p[a] <= c->bhi[a]) : !(p[a] < c->bhi[a])) return 0;
    }
    return 1;
}

/* Ray-box slab intersection in index space; returns 0 on a miss. */
static int ray_slab(const double po[3], const double pd[3], const double lo[3], const double hi[3], double *t0,
                    double *t1)
{
    double a0 = -INFINITY, a1 = INFINITY;
    int a;
    for (a = 0; a < 3; a++) {
        if (pd[a] == 0.0) {
            if (po[a] < lo[a] || po[a] > hi[a]) return 0;
        } else {
            double ta = (lo[a] - po[a]) / pd[a], tb = (hi[a] - po[a]) / pd[a];
            if (ta > tb) { double t = ta; ta = tb; tb = t; }
            if (ta > a0) a0 = ta;
            if (tb < a1) a1 = tb;
        }
    }
    *t0 = a0;
    *t1 = a1;
    return a0 <= a1;
}

static inline void sample_pos(const double po[3], const double pd[3], double te, double dt, long k, double p[3])
{
    double t = te + ((double)k + 0.5) * dt;
    p[0] = po[0] + t * pd[0];
    p[1] = po[1] + t * pd[1];
    p[2] = po[2] + t * pd[2];
}

static inline void tf_lookup(const ray_ctx *c, float u, float out[4])
{
    float f = u * c->tabmax;
    int j;
    float w;
    const float *e;
    if (!(f > 0)) f = 0;
    if (f > c->tabmax) f = c->tabmax;
    j = (int)f;
    w = f - (float)j;
    e = c->tab + 4 * j;
    out[0] = e[0] + w * (e[4] - e[0]);
    out[1] = e[1] + w * (e[5] - e[1]);
    out[2] = e[2] + w * (e[6] - e[2]);
    out[3] = e[3] + w * (e[7] - e[3]);
}

/*
 * The samples of the global lattice this brick owns along a ray: index-space
 * origin and direction, where the ray enters the whole volume (t_entry; an
 * eye inside the volume starts the ray at the eye), and the sample range
 * k0..k1. A slab on a slightly grown box finds the range, then the exact
 * ownership test trims both ends, so rounding never double-counts a sample.
 * Returns 0 when the brick takes no sample of this ray.
 */
static inline int ray_span(const ray_ctx *c, const double org[3], const double dir[3], double po[3], double pd[3],
                           double *te_out, long *k0_out, long *k1_out)
{
    const pvr_brick *b = c->b;
    double t0, t1, te, tb0, tb1, p[3], blo[3], bhi[3];
    long k0, k1;
    int a;
    for (a = 0; a < 3; a++) {
        po[a] = (org[a] - b->origin[a]) / b->spacing[a];
        pd[a] = dir[a] / b->spacing[a];
    }
    if (!ray_slab(po, pd, c->vlo, c->vhi, &t0, &t1)) return 0;
    te = t0 > 0 ? t0 : 0;
    if (t1 < te) return 0;
    for (a = 0; a < 3; a++) {
        double g = 1e-7 * (1.0 + b->gdims[a]);
        blo[a] = c->blo[a] - g;
        bhi[a] = c->bhi[a] + g;
    }
    if (!ray_slab(po, pd, blo, bhi, &tb0, &tb1)) return 0;
    {
        double f0 = ceil((tb0 - te) / c->dt - 0.5), f1 = floor((tb1 - te) / c->dt - 0.5);
        if (f1 < 0) return 0;
        if (f0 < 0) f0 = 0;
        if (f0 > 4e18 || f1 > 4e18) return 0;
        k0 = (long)f0;
        k1 = (long)f1;
    }
    while (k0 > 0 && (sample_pos(po, pd, te, c->dt, k0 - 1, p), ray_owned(c, p))) k0--;
    while (k0 <= k1 && (sample_pos(po, pd, te, c->dt, k0, p), !ray_owned(c, p))) k0++;
    while (k1 >= k0 && (sample_pos(po, pd, te, c->dt, k1, p), !ray_owned(c, p))) k1--;
    while ((sample_pos(po, pd, te, c->dt, k1 + 1, p), ray_owned(c, p))) k1++;
    if (k1 < k0) return 0;
    *te_out = te;
    *k0_out = k0;
    *k1_out = k1;
    return 1;
}

/* Blinn halfway vector: the light and the eye along the ray. */
static inline void ray_halfway(const ray_ctx *c, const double dir[3], float H[3])
{
    double h[3], n;
    int a;
    for (a = 0; a < 3; a++) h[a] = c->L[a] - dir[a];
    n = sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
    for (a = 0; a < 3; a++) H[a] = n > 0 ? (float)(h[a] / n) : 0.0f;
}

/*
 * The sample at k lies in an empty macrocell (cell i0, j0, l0): moves k to
 * the last sample before the ray leaves that macrocell, one short for
 * rounding, so every sample skipped lies inside the cell, whose opacity is
 * zero. The caller's loop then steps to k + 1. Returns 0 when the ray's
 * owned samples end inside the cell (stop the ray).
 */
static inline int skip_cell(const ray_ctx *c, const double po[3], const double pd[3], double te, int i0, int j0,
                            int l0, long *k, long k1)
{
    const int cell[3] = {i0 >> 3, j0 >> 3, l0 >> 3};
    double tx = INFINITY, f;
    int a;
    for (a = 0; a < 3; a++) {
        double tb = INFINITY;
        if (pd[a] > 0) tb = ((cell[a] + 1) * MC - po[a]) / pd[a];
        else if (pd[a] < 0) tb = (cell[a] * MC - po[a]) / pd[a];
        if (tb < tx) tx = tb;
    }
    f = ceil((tx - te) / c->dt - 0.5) - 2;
    if (f >= (double)k1) return 0;
    if (f > (double)*k) *k = (long)f;
    return 1;
}

/*
 * One ray through the brick. mode is a constant in each caller so the
 * compiler specialises the loop. out = premultiplied (r,g,b,a).
 */
static inline void cast_ray(const ray_ctx *c, const int mode, const double org[3], const double dir[3],
                            float out[4], uint64_t *nsamp, uint64_t *nterm, uint64_t *nskip)
{
    const pvr_brick *b = c->b;
    double po[3], pd[3], te, p[3];
    float C0 = 0, C1 = 0, C2 = 0, A = 0, H[3] = {0, 0, 0};
    long k0, k1, k;
    out[0] = out[1] = out[2] = out[3] = 0;
    if (!ray_span(c, org, dir, po, pd, &te, &k0, &k1)) return;
    if (mode == PVR_SHADE_PHONG) ray_halfway(c, dir, H);
    for (k = k0; k <= k1; k++) {
        int i0, j0, l0;
        float fx, fy, fz, gx, gy, gz, u, rgba[4], s, a_;
        ptrdiff_t base;
        sample_pos(po, pd, te, c->dt, k, p);
        i0 = (int)p[0]; j0 = (int)p[1]; l0 = (int)p[2];
        if (i0 > c->cmax[0]) i0 = c->cmax[0];
        if (j0 > c->cmax[1]) j0 = c->cmax[1];
        if (l0 > c->cmax[2]) l0 = c->cmax[2];
        fx = (float)(p[0] - i0); fy = (float)(p[1] - j0); fz = (float)(p[2] - l0);
        if (c->mc_empty) {
            int mi = (i0 >> 3) - c->mlo[0], mj = (j0 >> 3) - c->mlo[1], mk = (l0 >> 3) - c->mlo[2];
            if (c->mc_empty[mi + c->mcd[0] * (mj + c->mcd[1] * mk)]) {
                (*nskip)++;
                if (!skip_cell(c, po, pd, te, i0, j0, l0, &k, k1)) break;
                continue;
            }
        }
        (*nsamp)++;
        base = (ptrdiff_t)(i0 - b->slo[0]) + c->sy * (j0 - b->slo[1]) + c->sz * (l0 - b->slo[2]);
        if (mode == PVR_SHADE_NONE) {
            trilerp(c->vol, 1, base, c->sy, c->sz, fx, fy, fz, &u);
            if (u != u) continue; /* a non-finite voxel nearby: transparent */
            tf_lookup(c, u, rgba);
        } else if (mode == PVR_SHADE_GOURAUD) {
            float r[2];
            trilerp(c->vol, 2, base, c->sy, c->sz, fx, fy, fz, r);
            u = r[0];
            if (u != u) continue;
            tf_lookup(c, u, rgba);
            if (rgba[3] <= 0) continue;
            s = r[1];
            rgba[0] *= s; rgba[1] *= s; rgba[2] *= s;
            /* ambient + diffuse may exceed 1: clamp as phong does */
            if (rgba[0] > 1) rgba[0] = 1;
            if (rgba[1] > 1) rgba[1] = 1;
            if (rgba[2] > 1) rgba[2] = 1;
        } else {
            float r[4], nx, ny, nz, d, sp;
            trilerp(c->vol, 4, base, c->sy, c->sz, fx, fy, fz, r);
            u = r[0];
            if (u != u) continue;
            tf_lookup(c, u, rgba);
            if (rgba[3] <= 0) continue;
            gx = r[1]; gy = r[2]; gz = r[3];
            if (!(gx == gx && gy == gy && gz == gz)) gx = gy = gz = 0;
            d = shade_diffuse(gx, gy, gz, c->L, &nx, &ny, &nz);
            s = c->ka + c->kd * d;
            sp = 0;
            if (nx != 0 || ny != 0 || nz != 0) {
                float nh = fabsf(nx * H[0] + ny * H[1] + nz * H[2]);
                sp = c->ks * spec_pow(nh, c->shin, c->shin_int);
            }
            rgba[0] = rgba[0] * s + sp; rgba[1] = rgba[1] * s + sp; rgba[2] = rgba[2] * s + sp;
            if (rgba[0] > 1) rgba[0] = 1;
            if (rgba[1] > 1) rgba[1] = 1;
            if (rgba[2] > 1) rgba[2] = 1;
        }
        a_ = rgba[3];
        if (a_ <= 0) continue;
        {
            float w = (1.0f - A) * a_;
            C0 += w * rgba[0];
            C1 += w * rgba[1];
            C2 += w * rgba[2];
            A += w;
        }
        if (A >= c->ert) {
            (*nterm)++;
            break;
        }
    }
    out[0] = C0;
    out[1] = C1;
    out[2] = C2;
    out[3] = A;
}

/* The n channels of the volume at index-space point q (any point of the
 * volume box within the stored box), clamped as the sample loop clamps. */
static inline void interp_at(const ray_ctx *c, const int n, const double q[3], float *out)
{
    const pvr_brick *b = c->b;
    double p[3];
    int ci[3], a;
    float f[3];
    for (a = 0; a < 3; a++) {
        p[a] = q[a] < 0 ? 0 : q[a] > c->vhi[a] ? c->vhi[a] : q[a];
        ci[a] = (int)p[a];
        if (ci[a] > c->cmax[a]) ci[a] = c->cmax[a];
        if (ci[a] > b->shi[a] - 1) ci[a] = b->shi[a] - 1;
        if (ci[a] < b->slo[a]) ci[a] = b->slo[a];
        f[a] = (float)(p[a] - ci[a]);
    }
    trilerp(c->vol, n, (ptrdiff_t)(ci[0] - b->slo[0]) + c->sy * (ci[1] - b->slo[1]) + c->sz * (ci[2] - b->slo[2]), c->sy,
            c->sz, f[0], f[1], f[2], out);
}

/* Bilinear lookup of the segment table at (front, back). */
static inline void preint_lookup(const ray_ctx *c, float uf, float ub, float out[4])
{
    const float mx = (float)(c->pin - 1);
    float x = uf * mx, y = ub * mx, wx, wy;
    int i, j, ch;
    const float *e00, *e01, *e10, *e11;
    if (!(x > 0)) x = 0;
    if (x > mx) x = mx;
    if (!(y > 0)) y = 0;
    if (y > mx) y = mx;
    i = (int)x;
    j = (int)y;
    if (i > c->pin - 2) i = c->pin - 2;
    if (j > c->pin - 2) j = c->pin - 2;
    wx = x - (float)i;
    wy = y - (float)j;
    e00 = c->pit + 4 * ((size_t)i * (size_t)c->pin + (size_t)j);
    e01 = e00 + 4;
    e10 = e00 + 4 * (size_t)c->pin;
    e11 = e10 + 4;
    for (ch = 0; ch < 4; ch++) {
        float a0 = e00[ch] + wy * (e01[ch] - e00[ch]), a1 = e10[ch] + wy * (e11[ch] - e10[ch]);
        out[ch] = a0 + wx * (a1 - a0);
    }
}

/*
 * One ray with pre-integration: the samples k0..k1 are the same as in
 * cast_ray (midpoints), each now the segment between lattice points k and
 * k + 1; adjacent segments share their end point, so one interpolation per
 * segment.
 */
static inline void cast_ray_pi(const ray_ctx *c, const int mode, const double org[3], const double dir[3],
                               float out[4], uint64_t *nsamp, uint64_t *nterm, uint64_t *nskip)
{
    const int nch = mode == PVR_SHADE_NONE ? 1 : mode == PVR_SHADE_GOURAUD ? 2 : 4;
    double po[3], pd[3], te, p[3];
    float C0 = 0, C1 = 0, C2 = 0, A = 0, H[3] = {0, 0, 0}, fr[4], bk[4];
    long k0, k1, k;
    int a, have_front = 0;
    out[0] = out[1] = out[2] = out[3] = 0;
    if (!ray_span(c, org, dir, po, pd, &te, &k0, &k1)) return;
    if (mode == PVR_SHADE_PHONG) ray_halfway(c, dir, H);
    for (k = k0; k <= k1; k++) {
        float seg[4], s = 1.0f, sp = 0.0f;
        double e[3];
        int ch;
        if (c->mc_empty) {
            int i0, j0, l0, mi, mj, mk;
            sample_pos(po, pd, te, c->dt, k, p);
            i0 = (int)p[0]; j0 = (int)p[1]; l0 = (int)p[2];
            if (i0 > c->cmax[0]) i0 = c->cmax[0];
            if (j0 > c->cmax[1]) j0 = c->cmax[1];
            if (l0 > c->cmax[2]) l0 = c->cmax[2];
            mi = (i0 >> 3) - c->mlo[0]; mj = (j0 >> 3) - c->mlo[1]; mk = (l0 >> 3) - c->mlo[2];
            if (c->mc_empty[mi + c->mcd[0] * (mj + c->mcd[1] * mk)]) {
                (*nskip)++;
                have_front = 0;
                if (!skip_cell(c, po, pd, te, i0, j0, l0, &k, k1)) break;
                continue;
            }
        }
        (*nsamp)++;
        if (!have_front) {
            double t = te + (double)k * c->dt;
            for (a = 0; a < 3; a++) e[a] = po[a] + t * pd[a];
            interp_at(c, nch, e, fr);
        }
        {
            double t = te + (double)(k + 1) * c->dt;
            for (a = 0; a < 3; a++) e[a] = po[a] + t * pd[a];
            interp_at(c, nch, e, bk);
        }
        have_front = 1;
        if (fr[0] != fr[0] || bk[0] != bk[0]) { /* a non-finite voxel nearby: transparent */
            for (ch = 0; ch < nch; ch++) fr[ch] = bk[ch];
            continue;
        }
        preint_lookup(c, fr[0], bk[0], seg);
        if (seg[3] > 0) {
            if (mode == PVR_SHADE_GOURAUD) {
                s = 0.5f * (fr[1] + bk[1]);
            } else if (mode == PVR_SHADE_PHONG) {
                float gx = 0.5f * (fr[1] + bk[1]), gy = 0.5f * (fr[2] + bk[2]), gz = 0.5f * (fr[3] + bk[3]), nx, ny, nz;
                if (!(gx == gx && gy == gy && gz == gz)) gx = gy = gz = 0;
                s = c->ka + c->kd * shade_diffuse(gx, gy, gz, c->L, &nx, &ny, &nz);
                if (nx != 0 || ny != 0 || nz != 0)
                    sp = c->ks * spec_pow(fabsf(nx * H[0] + ny * H[1] + nz * H[2]), c->shin, c->shin_int);
            }
            {
                float w = 1.0f - A, r = seg[0] * s + sp * seg[3], g = seg[1] * s + sp * seg[3], bb = seg[2] * s + sp * seg[3];
                if (r > seg[3]) r = seg[3]; /* a premultiplied colour never exceeds its opacity */
                if (g > seg[3]) g = seg[3];
                if (bb > seg[3]) bb = seg[3];
                C0 += w * r;
                C1 += w * g;
                C2 += w * bb;
                A += w * seg[3];
            }
            if (A >= c->ert) {
                (*nterm)++;
                break;
            }
        }
        for (ch = 0; ch < nch; ch++) fr[ch] = bk[ch];
    }
    out[0] = C0;
    out[1] = C1;
    out[2] = C2;
    out[3] = A;
}

static void castpi_none(const ray_ctx *c, const double o[3], const double d[3], float out[4], uint64_t *n, uint64_t *t,
                        uint64_t *s)
{
    cast_ray_pi(c, PVR_SHADE_NONE, o, d, out, n, t, s);
}
static void castpi_gouraud(const ray_ctx *c, const double o[3], const double d[3], float out[4], uint64_t *n,
                           uint64_t *t, uint64_t *s)
{
    cast_ray_pi(c, PVR_SHADE_GOURAUD, o, d, out, n, t, s);
}
static void castpi_phong(const ray_ctx *c, const double o[3], const double d[3], float out[4], uint64_t *n,
                         uint64_t *t, uint64_t *s)
{
    cast_ray_pi(c, PVR_SHADE_PHONG, o, d, out, n, t, s);
}

typedef void (*cast_fn)(const ray_ctx *, const double[3], const double[3], float[4], uint64_t *, uint64_t *,
                        uint64_t *);
static void cast_none(const ray_ctx *c, const double o[3], const double d[3], float out[4], uint64_t *n, uint64_t *t,
                      uint64_t *s)
{
    cast_ray(c, PVR_SHADE_NONE, o, d, out, n, t, s);
}
static void cast_gouraud(const ray_ctx *c, const double o[3], const double d[3], float out[4], uint64_t *n,
                         uint64_t *t, uint64_t *s)
{
    cast_ray(c, PVR_SHADE_GOURAUD, o, d, out, n, t, s);
}
static void cast_phong(const ray_ctx *c, const double o[3], const double d[3], float out[4], uint64_t *n,
                       uint64_t *t, uint64_t *s)
{
    cast_ray(c, PVR_SHADE_PHONG, o, d, out, n, t, s);
}

/* Bakes the TF into ntab + 1 entries (the last repeats, for interpolation)
 * over u in [0, 1], with opacity corrected for step ratio r. */
static float *tf_bake(const pvr_tf *tf, const double range[2], int ntab, double r)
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

pvr_status pvr_render_brick(pvr_brick *b, const pvr_tf *tf, const pvr_camera *cam, const pvr_render_params *rp,
                            pvr_image *img, pvr_counters *cnt, pvr_err *err)
{
    cast_fn cast;
    ray_ctx c;
    pvr_rect fp;
    pvr_status s;
    double minsp;
    uint64_t nrays = 0, nsamp = 0, nterm = 0, nshaded = 0, nskip = 0;
    pvr_rect tight = {0, 0, 0, 0};
    int ntx, nty, ntiles, tile, nthreads, ss, a, ti;
    if (!b || !tf || !cam || !rp || !img) return pvr_err_set(err, PVR_EINVAL, "render: missing argument");
    if ((s = pvr_render_params_check(rp, err))) return s;
    if (img->width != cam->width || img->height != cam->height)
        return pvr_err_set(err, PVR_EINVAL, "render: image is %dx%d but the camera is %dx%d", img->width,
                           img->height, cam->width, cam->height);
    if ((s = pvri_check_ray_samples(b->gdims, b->spacing, rp->rate, err))) return s;
    pvr_image_clear(img);
    memset(&c, 0, sizeof c);
    c.b = b;
    minsp = b->spacing[0];
    for (a = 1; a < 3; a++)
        if (b->spacing[a] < minsp) minsp = b->spacing[a];
    c.dt = minsp / rp->rate;
    c.ert = rp->ert >= 1 ? INFINITY : rp->ert;
    c.ka = (float)rp->ambient;
    c.kd = (float)rp->diffuse;
    c.ks = (float)rp->specular;
    c.shin = (float)rp->shininess;
    c.shin_int = rp->shininess == floor(rp->shininess) && rp->shininess <= 1024 ? (int)rp->shininess : 0;
    {
        double L[3];
        pvr_light_dir(rp, cam, L);
        for (a = 0; a < 3; a++) c.L[a] = (float)L[a];
    }
    c.sy = b->sd[0];
    c.sz = (ptrdiff_t)b->sd[0] * b->sd[1];
    for (a = 0; a < 3; a++) {
        c.vlo[a] = 0;
        c.vhi[a] = b->gdims[a] - 1;
        c.blo[a] = b->lo[a];
        c.bhi[a] = b->hi[a];
        c.closed[a] = b->hi[a] == b->gdims[a] - 1;
        c.cmax[a] = b->gdims[a] - 2;
    }
    c.tab = tf_bake(tf, b->range, rp->tf_table_size, 1.0 / rp->rate);
    if (!c.tab) return pvr_err_set(err, PVR_ENOMEM, "render: cannot allocate the TF table");
    c.tabmax = (float)(rp->tf_table_size - 1);
    if (rp->skip_empty && brick_classify(b, c.tab, rp->tf_table_size)) {
        free((void *)c.tab);
        return pvr_err_set(err, PVR_ENOMEM, "render: cannot classify macrocells");
    }

    switch (rp->shading) {
    case PVR_SHADE_NONE:
        c.vol = b->val;
        cast = cast_none;
        break;
    case PVR_SHADE_GOURAUD:
        if (brick_build_shade2(b, c.L, rp->ambient, rp->diffuse, rp->skip_empty, &nshaded))
            s = PVR_ENOMEM;
        c.vol = b->shade2;
        cast = cast_gouraud;
        break;
    default:
        if (brick_build_grad4(b)) s = PVR_ENOMEM;
        c.vol = b->grad4;
        cast = cast_phong;
        break;
    }
    if (!s && rp->preintegrate) {
        s = brick_build_preint(b, c.tab, rp->tf_table_size, rp->preint_size);
        c.pit = b->pit;
        c.pin = rp->preint_size;
        cast = rp->shading == PVR_SHADE_NONE ? castpi_none : rp->shading == PVR_SHADE_GOURAUD ? castpi_gouraud : castpi_phong;
    }
    if (s) {
        free((void *)c.tab);
        return pvr_err_set(err, PVR_ENOMEM, "render: cannot allocate shading data");
    }
    if (rp->skip_empty) {
        c.mc_empty = b->mc_empty;
        for (a = 0; a < 3; a++) {
            c.mlo[a] = b->mlo[a];
            c.mcd[a] = b->mcd[a];
        }
        /* an empty brick casts nothing; otherwise only rays that can meet
         * a non-empty macrocell */
        if (b->nonempty == 0) fp.x0 = fp.y0 = fp.x1 = fp.y1 = 0;
        else fp = footprint_of(b, b->nelo, b->nehi, cam);
    } else {
        fp = pvr_brick_footprint(b, cam);
    }
    tile = rp->tile;
    ss = rp->supersample;
    ntx = (fp.x1 - fp.x0 + tile - 1) / tile;
    nty = (fp.y1 - fp.y0 + tile - 1) / tile;
    ntiles = pvr_rect_empty(fp) ? 0 : ntx * nty;
#ifdef _OPENMP
    nthreads = rp->threads > 0 ? rp->threads : omp_get_max_threads();
#else
    nthreads = 1;
#endif
    (void)nthreads;
#pragma omp parallel for schedule(dynamic, 1) num_threads(nthreads) reduction(+ : nrays, nsamp, nterm, nskip)
    for (ti = 0; ti < ntiles; ti++) {
        int x0 = fp.x0 + (ti % ntx) * tile, y0 = fp.y0 + (ti / ntx) * tile;
        int x1 = x0 + tile < fp.x1 ? x0 + tile : fp.x1, y1 = y0 + tile < fp.y1 ? y0 + tile : fp.y1;
        int x, y, sx, sy;
        pvr_rect lit = {x1, y1, x0, y0}; /* pixels this tile made non-zero */
        for (y = y0; y < y1; y++)
            for (x = x0; x < x1; x++) {
                float acc[4] = {0, 0, 0, 0}, o4[4];
                float *px = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)x);
                for (sy = 0; sy < ss; sy++)
                    for (sx = 0; sx < ss; sx++) {
                        double org[3], dir[3];
                        pvr_camera_ray(cam, x + (sx + 0.5) / ss, y + (sy + 0.5) / ss, org, dir);
                        cast(&c, org, dir, o4, &nsamp, &nterm, &nskip);
                        acc[0] += o4[0]; acc[1] += o4[1]; acc[2] += o4[2]; acc[3] += o4[3];
                        nrays++;
                    }
                if (ss > 1) {
                    float inv = 1.0f / (float)(ss * ss);
                    acc[0] *= inv; acc[1] *= inv; acc[2] *= inv; acc[3] *= inv;
                }
                px[0] = acc[0]; px[1] = acc[1]; px[2] = acc[2]; px[3] = acc[3];
                if (acc[0] != 0 || acc[1] != 0 || acc[2] != 0 || acc[3] != 0) {
                    if (x < lit.x0) lit.x0 = x;
                    if (x + 1 > lit.x1) lit.x1 = x + 1;
                    if (y < lit.y0) lit.y0 = y;
                    if (y + 1 > lit.y1) lit.y1 = y + 1;
                }
            }
        if (!pvr_rect_empty(lit)) {
#pragma omp critical(pvr_render_tight)
            tight = pvr_rect_union(tight, lit);
        }
    }
    /* The active rectangle: the pixels rays actually made non-zero (with
     * skipping), or the whole footprint (plain path). */
    img->active = rp->skip_empty ? tight : fp;
    free((void *)c.tab);
    if (cnt) {
        cnt->rays += nrays;
        cnt->samples += nsamp;
        cnt->rays_terminated += nterm;
        cnt->pixels_active += pvr_rect_empty(fp) ? 0 : (uint64_t)(fp.x1 - fp.x0) * (uint64_t)(fp.y1 - fp.y0);
        cnt->voxels_shaded += nshaded;
        cnt->cells_skipped += nskip;
    }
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
    if (brick_build_grad4(b)) return PVR_ENOMEM;
    base = (ptrdiff_t)(c[0] - b->slo[0]) + (ptrdiff_t)b->sd[0] * (c[1] - b->slo[1]) +
           (ptrdiff_t)b->sd[0] * b->sd[1] * (c[2] - b->slo[2]);
    trilerp(b->grad4, 4, base, b->sd[0], (ptrdiff_t)b->sd[0] * b->sd[1], f[0], f[1], f[2], r);
    *value = b->range[0] + (double)r[0] * (b->range[1] - b->range[0]);
    if (grad)
        for (a = 0; a < 3; a++) grad[a] = (double)r[1 + a] * (b->range[1] - b->range[0]);
    return PVR_OK;
}
