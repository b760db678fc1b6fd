/*
 * emptyspace.c - empty-space skipping: per-macrocell value ranges, their
 * classification for a baked TF table, the voxels a non-empty macrocell
 * can read (gouraud preshades only those), and footprints.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "renderi.h"

/* The voxel range [v0, v1] on axis a whose values macrocell m's samples
 * can interpolate: its cells, grown by one voxel so that pre-integrated
 * segments, whose ends lie up to one voxel outside the cell (rate >= 0.5),
 * are covered too. Clamped to the stored box by the callers that read. */
void pvri_macrocell_voxels(const pvr_brick *b, int a, int m, int *v0, int *v1)
{
    int g = (b->mlo[a] + m) * PVRI_MC;
    *v0 = (g > b->lo[a] ? g : b->lo[a]) - 1;
    *v1 = (g + PVRI_MC < b->hi[a] ? g + PVRI_MC : b->hi[a]) + 1;
}

/* Value range of the voxels [v0, v1] of the storage, normalised. Integer
 * types: the raw range, normalised like a float32 voxel would be (the
 * normalisation is monotone, so this is the range of normalised values). */
static inline void mc_range(const pvr_brick *b, const int type, const int v0[3], const int v1[3], float *lo, float *hi)
{
    float mn = INFINITY, mx = -INFINITY;
    int i, j, k;
    for (k = v0[2]; k <= v1[2]; k++)
        for (j = v0[1]; j <= v1[1]; j++) {
            ptrdiff_t idx = pvri_vidx(b, v0[0], j, k);
            for (i = v0[0]; i <= v1[0]; i++, idx++) {
                float v = pvri_vox(b->vox, type, idx);
                if (v < mn) mn = v;
                if (v > mx) mx = v;
            }
        }
    if (type != PVR_FLOAT32 && mn <= mx) {
        double inv = 1.0 / (b->range[1] - b->range[0]);
        mn = (float)(((double)mn - b->range[0]) * inv);
        mx = (float)(((double)mx - b->range[0]) * inv);
    }
    *lo = mn;
    *hi = mx;
}

pvr_status pvri_brick_build_macrocells(pvr_brick *b)
{
    int a, m;
    size_t n;
    for (a = 0; a < 3; a++) { /* cells lo .. hi-1 are sampled (p = N-1 uses cell N-2) */
        b->mlo[a] = b->lo[a] / PVRI_MC;
        b->mcd[a] = (b->hi[a] - 1) / PVRI_MC - b->mlo[a] + 1;
    }
    n = (size_t)b->mcd[0] * (size_t)b->mcd[1] * (size_t)b->mcd[2];
    b->mc_min = malloc(n * sizeof(float));
    b->mc_max = malloc(n * sizeof(float));
    b->mc_empty = calloc(n + PVRI_VOX_PAD, 1);
    if (!b->mc_min || !b->mc_max || !b->mc_empty) return PVR_ENOMEM;
#pragma omp parallel for schedule(static)
    for (m = 0; m < (int)n; m++) {
        int c[3] = {m % b->mcd[0], (m / b->mcd[0]) % b->mcd[1], m / (b->mcd[0] * b->mcd[1])}, v0[3], v1[3], ax;
        for (ax = 0; ax < 3; ax++) {
            pvri_macrocell_voxels(b, ax, c[ax], &v0[ax], &v1[ax]);
            if (v0[ax] < b->slo[ax]) v0[ax] = b->slo[ax];
            if (v1[ax] > b->shi[ax]) v1[ax] = b->shi[ax];
        }
        switch (b->type) {
        case PVR_UINT8: mc_range(b, PVR_UINT8, v0, v1, &b->mc_min[m], &b->mc_max[m]); break;
        case PVR_INT16: mc_range(b, PVR_INT16, v0, v1, &b->mc_min[m], &b->mc_max[m]); break;
        case PVR_UINT16: mc_range(b, PVR_UINT16, v0, v1, &b->mc_min[m], &b->mc_max[m]); break;
        default: mc_range(b, PVR_FLOAT32, v0, v1, &b->mc_min[m], &b->mc_max[m]); break;
        }
    }
    return PVR_OK;
}

/* Classifies the macrocells for a baked TF table (opacity in column 3),
 * unless the table's opacities are those of the last classification. A
 * prefix count of non-zero entries answers "any opacity in [j0, j1]" in
 * O(1). Sets mc_empty, nonempty (their number) and the box nelo..nehi. */
pvr_status pvri_brick_classify(pvr_brick *b, const float *tab, int ntab)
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
                int g0 = (b->mlo[a] + c[a]) * PVRI_MC, g1 = g0 + PVRI_MC;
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

/* The macrocells m0 .. m1 (local indices) whose voxel ranges (pvri_macrocell_voxels)
 * hold voxel g on axis a: those whose samples can read it. g must lie in
 * the sampled region, lo - 1 .. hi + 1. */
static void visible_axis(const pvr_brick *b, int a, int g, int *m0, int *m1)
{
    int q = g / PVRI_MC - b->mlo[a], m, v0, v1, lo = q - 1 < 0 ? 0 : q - 1, hi = q + 1 > b->mcd[a] - 1 ? b->mcd[a] - 1 : q + 1;
    *m0 = hi;
    *m1 = lo;
    for (m = lo; m <= hi; m++) {
        pvri_macrocell_voxels(b, a, m, &v0, &v1);
        if (v0 <= g && g <= v1) {
            if (m < *m0) *m0 = m;
            if (m > *m1) *m1 = m;
        }
    }
}

void pvri_visible_row(const pvr_brick *b, int gj, int gk, unsigned char *rowvis)
{
    int j0, j1, k0, k1, i, j, k;
    visible_axis(b, 1, gj, &j0, &j1);
    visible_axis(b, 2, gk, &k0, &k1);
    for (i = 0; i < b->mcd[0]; i++) {
        unsigned char v = 0;
        for (k = k0; k <= k1 && !v; k++)
            for (j = j0; j <= j1 && !v; j++) v = !b->mc_empty[i + b->mcd[0] * (j + b->mcd[1] * k)];
        rowvis[i] = v;
    }
}

/* --- the cost of a brick, per macrocell ----------------------------------- */

void pvr_brick_macrocell_grid(const pvr_brick *b, int mlo[3], int mcd[3])
{
    if (!mlo || !mcd) return;
    if (!b) {
        memset(mlo, 0, 3 * sizeof(int));
        memset(mcd, 0, 3 * sizeof(int));
        return;
    }
    memcpy(mlo, b->mlo, sizeof b->mlo);
    memcpy(mcd, b->mcd, sizeof b->mcd);
}

pvr_status pvr_brick_nonempty_cells(pvr_brick *b, const pvr_tf *tf, const pvr_render_params *rp,
                                    unsigned char *nonempty, uint64_t *count, pvr_err *err)
{
    float *tab;
    pvr_status s;
    size_t n, m;
    if (!b || !tf || !rp) return pvr_err_set(err, PVR_EINVAL, "macrocells: missing argument");
    if ((s = pvr_render_params_check(rp, err))) return s;
    if (!(tab = pvri_tf_bake(tf, b->range, rp->tf_table_size, 1.0 / rp->rate)))
        return pvr_err_set(err, PVR_ENOMEM, "macrocells: cannot allocate the TF table");
    s = pvri_brick_classify(b, tab, rp->tf_table_size);
    free(tab);
    if (s) return pvr_err_set(err, s, "macrocells: cannot classify");
    n = (size_t)b->mcd[0] * (size_t)b->mcd[1] * (size_t)b->mcd[2];
    if (nonempty)
        for (m = 0; m < n; m++) nonempty[m] = !b->mc_empty[m];
    if (count) *count = (uint64_t)b->nonempty;
    return PVR_OK;
}

/* --- footprint ------------------------------------------------------------- */

/* Pixel rectangle holding the projection of the voxel box [vlo, vhi]. */
pvr_rect pvri_footprint_of(const pvr_brick *b, const int vlo[3], const int vhi[3], const pvr_camera *cam)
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
    return pvri_footprint_of(b, b->lo, b->hi, cam);
}
