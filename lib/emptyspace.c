/*
 * emptyspace.c - empty-space skipping: per-macrocell value ranges, their
 * classification for a baked TF table, the voxels a non-empty macrocell
 * reads (gouraud preshades only those), and footprints.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "renderi.h"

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
            int g = (b->mlo[ax] + c[ax]) * PVRI_MC;
            v0[ax] = (g > b->lo[ax] ? g : b->lo[ax]) - 1;
            v1[ax] = (g + PVRI_MC < b->hi[ax] ? g + PVRI_MC : b->hi[ax]) + 1;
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

/* 1 when voxel (global g) along axis a is read by a non-empty macrocell:
 * voxel g is interpolated by cells g-1 and g. */
static int voxel_visible(const pvr_brick *b, int gi, int gj, int gk)
{
    int m0[3], m1[3], g[3] = {gi, gj, gk}, a, i, j, k;
    for (a = 0; a < 3; a++) {
        int c0 = g[a] - 1 < b->lo[a] ? b->lo[a] : g[a] - 1, c1 = g[a] > b->hi[a] - 1 ? b->hi[a] - 1 : g[a];
        m0[a] = c0 / PVRI_MC - b->mlo[a];
        m1[a] = c1 / PVRI_MC - b->mlo[a];
    }
    for (k = m0[2]; k <= m1[2]; k++)
        for (j = m0[1]; j <= m1[1]; j++)
            for (i = m0[0]; i <= m1[0]; i++)
                if (!b->mc_empty[i + b->mcd[0] * (j + b->mcd[1] * k)]) return 1;
    return 0;
}

/* Which voxels to preshade: those a sample can read, and with skipping
 * only those a non-empty macrocell reads (per classification). */
pvr_status pvri_brick_build_vis(pvr_brick *b, int only_visible)
{
    unsigned gen = only_visible ? b->class_gen * 2u + 1u : 0u;
    int i, j, k;
    if (b->vis && b->vis_valid && b->vis_gen == gen) return PVR_OK;
    if (!b->vis && !(b->vis = pvri_brick_malloc(b->nvox))) return PVR_ENOMEM;
#pragma omp parallel for schedule(static) private(i, j)
    for (k = 0; k < b->sd[2]; k++)
        for (j = 0; j < b->sd[1]; j++)
            for (i = 0; i < b->sd[0]; i++) {
                size_t idx = (size_t)i + (size_t)b->sd[0] * ((size_t)j + (size_t)b->sd[1] * (size_t)k);
                b->vis[idx] = pvri_brick_sampled(b, i, j, k) &&
                              (!only_visible || voxel_visible(b, b->slo[0] + i, b->slo[1] + j, b->slo[2] + k));
            }
    b->vis_gen = gen;
    b->vis_valid = 1;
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
