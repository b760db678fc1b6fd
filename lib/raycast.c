/*
 * raycast.c - the scalar ray loop and pvr_render_brick.
 *
 * cast_ray (point sampling) and cast_ray_pi (pre-integrated segments) take
 * the shading mode and the voxel type as compile-time constants of thin
 * wrappers, so each (mode, type) gets its own specialised loop: none
 * interpolates the value, gouraud the value and the preshade, phong the
 * value and, where the sample is not transparent, the central-difference
 * gradient from the voxels around the cell (renderi.h).
 *
 * Sample positions are computed from the sample index (t = t_entry +
 * (k + 1/2) dt), never accumulated, so no position drifts along long rays,
 * and a brick's samples are exactly those of the global lattice that fall in
 * its owned region (see render.h).
 *
 * Point-sampled renders cast each tile's rays in packets where the CPU
 * has SIMD (raycast_simd.c: the same samples and arithmetic, lane by lane);
 * cast_ray is the path without, the reference the packets are tested
 * against, and serves pre-integration.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#include "raycast.h"

/* The sample at index-space p (within the volume box): its cell (clamped
 * to the last cell, N-2), fractions, storage index and gradient factors. */
PVRI_INLINE ptrdiff_t cell_at(const ray_ctx *c, const double p[3], float f[3], int ci[3])
{
    int a;
    for (a = 0; a < 3; a++) {
        ci[a] = (int)p[a];
        if (ci[a] > c->cmax[a]) ci[a] = c->cmax[a];
        f[a] = (float)(p[a] - ci[a]);
    }
    return (ptrdiff_t)(ci[0] - c->plo[0]) + c->sy * (ci[1] - c->plo[1]) + c->sz * (ci[2] - c->plo[2]);
}

PVRI_INLINE void grad_factors(const ray_ctx *c, const int ci[3], float s[3][2])
{
    int a;
    for (a = 0; a < 3; a++) {
        s[a][0] = ci[a] == 0 ? c->gsf[a] : c->gsc[a];
        s[a][1] = ci[a] + 1 == c->last[a] ? c->gsf[a] : c->gsc[a];
    }
}

/* Phong's colour: ambient + diffuse scale the TF colour, specular adds
 * white; clamped to 1. */
PVRI_INLINE void phong(const ray_ctx *c, const float g[3], const float H[3], float rgba[4])
{
    float nx, ny, nz, gx = g[0], gy = g[1], gz = g[2], d, s, sp = 0;
    if (!(gx == gx && gy == gy && gz == gz)) gx = gy = gz = 0;
    d = pvri_shade_diffuse(gx, gy, gz, c->L, &nx, &ny, &nz);
    s = c->ka + c->kd * d;
    if (nx != 0 || ny != 0 || nz != 0) {
        float nh = fabsf(nx * H[0] + ny * H[1] + nz * H[2]);
        sp = c->ks * spec_pow(nh, c->shin, c->shin_int);
    }
    rgba[0] = rgba[0] * s + sp;
    rgba[1] = rgba[1] * s + sp;
    rgba[2] = rgba[2] * s + sp;
    if (rgba[0] > 1) rgba[0] = 1;
    if (rgba[1] > 1) rgba[1] = 1;
    if (rgba[2] > 1) rgba[2] = 1;
}

/*
 * One ray through the brick. mode and type are constants in each caller so
 * the compiler specialises the loop. out = premultiplied (r,g,b,a).
 */
PVRI_INLINE void cast_ray(const ray_ctx *c, const int mode, const int type, const double org[3],
                            const double dir[3], double jit, float out[4], uint64_t *nsamp, uint64_t *nterm,
                            uint64_t *nskip)
{
    double po[3], pd[3], te, p[3];
    float C0 = 0, C1 = 0, C2 = 0, A = 0, H[3] = {0, 0, 0};
    long k0, k1, k;
    out[0] = out[1] = out[2] = out[3] = 0;
    if (!ray_span(c, org, dir, jit, po, pd, &te, &k0, &k1)) return;
    if (mode == PVR_SHADE_PHONG) ray_halfway(c, dir, H);
    for (k = k0; k <= k1; k++) {
        int ci[3];
        float f[3], u, rgba[4], a_;
        ptrdiff_t base;
        sample_pos(po, pd, te, c->dt, k, p);
        base = cell_at(c, p, f, ci);
        if (c->mc_empty) {
            int mi = (ci[0] >> 3) - c->mlo[0], mj = (ci[1] >> 3) - c->mlo[1], mk = (ci[2] >> 3) - c->mlo[2];
            if (c->mc_empty[mi + c->mcd[0] * (mj + c->mcd[1] * mk)]) {
                (*nskip)++;
                if (!skip_cell(c, po, pd, te, ci[0], ci[1], ci[2], &k, k1)) break;
                continue;
            }
        }
        (*nsamp)++;
        u = pvri_value(c->vox, type, base, c->sy, c->sz, c->vscale, c->voff, f[0], f[1], f[2]);
        if (u != u) continue; /* a non-finite voxel nearby: transparent */
        tf_lookup(c, u, rgba);
        if (rgba[3] <= 0) continue;
        if (mode == PVR_SHADE_GOURAUD) {
            float s = pvri_shade_at(c->shade, base, c->sy, c->sz, f[0], f[1], f[2]) * c->shade_unit;
            rgba[0] *= s; rgba[1] *= s; rgba[2] *= s;
            /* ambient + diffuse may exceed 1: clamp as phong does */
            if (rgba[0] > 1) rgba[0] = 1;
            if (rgba[1] > 1) rgba[1] = 1;
            if (rgba[2] > 1) rgba[2] = 1;
        } else if (mode == PVR_SHADE_PHONG) {
            float g[3], s[3][2];
            grad_factors(c, ci, s);
            pvri_gradient(c->vox, type, base, c->sy, c->sz, f[0], f[1], f[2], (const float(*)[2])s, g);
            phong(c, g, H, rgba);
        }
        a_ = rgba[3];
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

/* The channels of the volume at index-space point q (any point of the
 * volume box within a voxel of the owned box), clamped as the sample loop
 * clamps: out[0] = u; gouraud out[1] = shade; phong out[1..3] = gradient.
 * The cell is kept where its stencil is stored. */
PVRI_INLINE void interp_at(const ray_ctx *c, const int mode, const int type, const double q[3], float *out)
{
    const pvr_brick *b = c->b;
    double p[3];
    int ci[3], a;
    float f[3];
    ptrdiff_t base;
    for (a = 0; a < 3; a++) {
        p[a] = q[a] < 0 ? 0 : q[a] > c->vhi[a] ? c->vhi[a] : q[a];
        ci[a] = (int)p[a];
        if (ci[a] > c->cmax[a]) ci[a] = c->cmax[a];
        if (ci[a] > b->phi[a] - 2) ci[a] = b->phi[a] - 2;
        if (ci[a] < b->plo[a] + 1) ci[a] = b->plo[a] + 1;
        f[a] = (float)(p[a] - ci[a]);
    }
    base = (ptrdiff_t)(ci[0] - c->plo[0]) + c->sy * (ci[1] - c->plo[1]) + c->sz * (ci[2] - c->plo[2]);
    out[0] = pvri_value(c->vox, type, base, c->sy, c->sz, c->vscale, c->voff, f[0], f[1], f[2]);
    if (mode == PVR_SHADE_GOURAUD) {
        out[1] = pvri_shade_at(c->shade, base, c->sy, c->sz, f[0], f[1], f[2]) * c->shade_unit;
    } else if (mode == PVR_SHADE_PHONG) {
        float s[3][2];
        grad_factors(c, ci, s);
        pvri_gradient(c->vox, type, base, c->sy, c->sz, f[0], f[1], f[2], (const float(*)[2])s, out + 1);
    }
}

/* Bilinear lookup of the segment table at (front, back). */
PVRI_INLINE void preint_lookup(const ray_ctx *c, float uf, float ub, float out[4])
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
PVRI_INLINE void cast_ray_pi(const ray_ctx *c, const int mode, const int type, const double org[3],
                               const double dir[3], double jit, float out[4], uint64_t *nsamp, uint64_t *nterm,
                               uint64_t *nskip)
{
    const int nch = mode == PVR_SHADE_NONE ? 1 : mode == PVR_SHADE_GOURAUD ? 2 : 4;
    double po[3], pd[3], te, p[3];
    float C0 = 0, C1 = 0, C2 = 0, A = 0, H[3] = {0, 0, 0}, fr[4], bk[4];
    long k0, k1, k;
    int a, have_front = 0;
    out[0] = out[1] = out[2] = out[3] = 0;
    if (!ray_span(c, org, dir, jit, po, pd, &te, &k0, &k1)) return;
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
            interp_at(c, mode, type, e, fr);
        }
        {
            double t = te + (double)(k + 1) * c->dt;
            for (a = 0; a < 3; a++) e[a] = po[a] + t * pd[a];
            interp_at(c, mode, type, e, bk);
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
                s = c->ka + c->kd * pvri_shade_diffuse(gx, gy, gz, c->L, &nx, &ny, &nz);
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

typedef void (*cast_fn)(const ray_ctx *, const double[3], const double[3], double, float[4], uint64_t *, uint64_t *,
                        uint64_t *);

#define CASTERS(TY, NAME)                                                                                             \
    static void cast_none_##NAME(const ray_ctx *c, const double o[3], const double d[3], double j, float out[4], uint64_t *n,   \
                                 uint64_t *t, uint64_t *s)                                                            \
    {                                                                                                                 \
        cast_ray(c, PVR_SHADE_NONE, TY, o, d, j, out, n, t, s);                                                          \
    }                                                                                                                 \
    static void cast_gouraud_##NAME(const ray_ctx *c, const double o[3], const double d[3], double j, float out[4],             \
                                    uint64_t *n, uint64_t *t, uint64_t *s)                                            \
    {                                                                                                                 \
        cast_ray(c, PVR_SHADE_GOURAUD, TY, o, d, j, out, n, t, s);                                                       \
    }                                                                                                                 \
    static void cast_phong_##NAME(const ray_ctx *c, const double o[3], const double d[3], double j, float out[4], uint64_t *n,  \
                                  uint64_t *t, uint64_t *s)                                                           \
    {                                                                                                                 \
        cast_ray(c, PVR_SHADE_PHONG, TY, o, d, j, out, n, t, s);                                                         \
    }                                                                                                                 \
    static void castpi_none_##NAME(const ray_ctx *c, const double o[3], const double d[3], double j, float out[4], uint64_t *n, \
                                   uint64_t *t, uint64_t *s)                                                          \
    {                                                                                                                 \
        cast_ray_pi(c, PVR_SHADE_NONE, TY, o, d, j, out, n, t, s);                                                       \
    }                                                                                                                 \
    static void castpi_gouraud_##NAME(const ray_ctx *c, const double o[3], const double d[3], double j, float out[4],           \
                                      uint64_t *n, uint64_t *t, uint64_t *s)                                          \
    {                                                                                                                 \
        cast_ray_pi(c, PVR_SHADE_GOURAUD, TY, o, d, j, out, n, t, s);                                                    \
    }                                                                                                                 \
    static void castpi_phong_##NAME(const ray_ctx *c, const double o[3], const double d[3], double j, float out[4],             \
                                    uint64_t *n, uint64_t *t, uint64_t *s)                                            \
    {                                                                                                                 \
        cast_ray_pi(c, PVR_SHADE_PHONG, TY, o, d, j, out, n, t, s);                                                      \
    }

CASTERS(PVR_UINT8, u8)
CASTERS(PVR_INT16, i16)
CASTERS(PVR_UINT16, u16)
CASTERS(PVR_FLOAT32, f32)

/* [pre-integration][shading][voxel type] */
static const cast_fn casters[2][3][4] = {
    {{cast_none_u8, cast_none_i16, cast_none_u16, cast_none_f32},
     {cast_gouraud_u8, cast_gouraud_i16, cast_gouraud_u16, cast_gouraud_f32},
     {cast_phong_u8, cast_phong_i16, cast_phong_u16, cast_phong_f32}},
    {{castpi_none_u8, castpi_none_i16, castpi_none_u16, castpi_none_f32},
     {castpi_gouraud_u8, castpi_gouraud_i16, castpi_gouraud_u16, castpi_gouraud_f32},
     {castpi_phong_u8, castpi_phong_i16, castpi_phong_u16, castpi_phong_f32}},
};

const char *pvr_render_simd(void) { return pvri_simd_name(pvri_simd_path()); }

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
    int ntx, nty, ntiles, tile, nthreads, ss, a, ti, path, packets;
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
    c.type = (int)b->type;
    c.vox = b->vox;
    c.sy = b->sy;
    c.sz = b->sz;
    c.vscale = b->vscale;
    c.voff = b->voff;
    for (a = 0; a < 3; a++) {
        c.plo[a] = b->plo[a];
        c.gsc[a] = b->gsc[a];
        c.gsf[a] = b->gsf[a];
        c.last[a] = b->gdims[a] - 1;
        c.vlo[a] = 0;
        c.vhi[a] = b->gdims[a] - 1;
        c.blo[a] = b->lo[a];
        c.bhi[a] = b->hi[a];
        c.closed[a] = b->hi[a] == b->gdims[a] - 1;
        c.cmax[a] = b->gdims[a] - 2;
    }
    c.tab = pvri_tf_bake(tf, b->range, rp->tf_table_size, 1.0 / rp->rate);
    if (!c.tab) return pvr_err_set(err, PVR_ENOMEM, "render: cannot allocate the TF table");
    c.tabmax = (float)(rp->tf_table_size - 1);
    if (rp->skip_empty && pvri_brick_classify(b, c.tab, rp->tf_table_size)) {
        free((void *)c.tab);
        return pvr_err_set(err, PVR_ENOMEM, "render: cannot classify macrocells");
    }
    if (rp->shading == PVR_SHADE_GOURAUD) {
        if (pvri_brick_build_shade(b, c.L, rp->ambient, rp->diffuse, rp->skip_empty, &nshaded)) s = PVR_ENOMEM;
        c.shade = b->shade;
        c.shade_unit = b->shade_unit;
    }
    if (!s && rp->preintegrate) {
        s = pvri_brick_build_preint(b, c.tab, rp->tf_table_size, rp->preint_size);
        c.pit = b->pit;
        c.pin = rp->preint_size;
    }
    if (s) {
        free((void *)c.tab);
        return pvr_err_set(err, PVR_ENOMEM, "render: cannot allocate shading data");
    }
    cast = casters[rp->preintegrate ? 1 : 0][(int)rp->shading][c.type];
    /* point sampling goes in ray packets where the CPU has them (raycast_simd.c) */
    path = pvri_simd_path();
    packets = path != PVRI_SIMD_SCALAR && !rp->preintegrate;
    if (rp->skip_empty) {
        /* with no empty macrocell there is nothing to skip: rays need not look */
        if (b->nonempty < b->mcd[0] * b->mcd[1] * b->mcd[2]) c.mc_empty = b->mc_empty;
        for (a = 0; a < 3; a++) {
            c.mlo[a] = b->mlo[a];
            c.mcd[a] = b->mcd[a];
        }
        /* an empty brick casts nothing; otherwise only rays that can meet
         * a non-empty macrocell */
        if (b->nonempty == 0) fp.x0 = fp.y0 = fp.x1 = fp.y1 = 0;
        else fp = pvri_footprint_of(b, b->nelo, b->nehi, cam);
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
        int x, y, sx, sy, nr = (x1 - x0) * (y1 - y0) * ss * ss, n = 0;
        pvr_rect lit = {x1, y1, x0, y0}; /* pixels this tile made non-zero */
        double *rd = packets ? malloc((size_t)nr * (rp->jitter ? 7 : 6) * sizeof(double)) : NULL;
        float *ro = rd ? malloc((size_t)nr * 4 * sizeof(float)) : NULL;
        if (ro) { /* the tile's rays, pixel by pixel, cast in packets */
            pvri_rays rays;
            double *jit = rp->jitter ? rd + 6 * (size_t)nr : NULL;
            for (y = y0; y < y1; y++)
                for (x = x0; x < x1; x++)
                    for (sy = 0; sy < ss; sy++)
                        for (sx = 0; sx < ss; sx++, n++) {
                            pvr_camera_ray(cam, x + (sx + 0.5) / ss, y + (sy + 0.5) / ss, rd + 3 * (size_t)n,
                                           rd + 3 * ((size_t)nr + (size_t)n));
                            if (jit) jit[n] = pvr_jitter_offset(x, y, sy * ss + sx) - 0.5;
                        }
            rays.org = rd;
            rays.dir = rd + 3 * (size_t)nr;
            rays.jit = jit;
            rays.out = ro;
            rays.n = nr;
            if (!pvri_cast_packets(path, &c, (int)rp->shading, &rays, &nsamp, &nterm, &nskip))
                for (n = 0; n < nr; n++)
                    cast(&c, rays.org + 3 * (size_t)n, rays.dir + 3 * (size_t)n, jit ? jit[n] : 0.0,
                         ro + 4 * (size_t)n, &nsamp, &nterm, &nskip);
            nrays += (uint64_t)nr;
            n = 0;
        }
        for (y = y0; y < y1; y++)
            for (x = x0; x < x1; x++) {
                float acc[4] = {0, 0, 0, 0}, o4[4];
                float *px = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)x);
                for (sy = 0; sy < ss; sy++)
                    for (sx = 0; sx < ss; sx++) {
                        const float *o = o4;
                        if (ro) {
                            o = ro + 4 * (size_t)n++;
                        } else {
                            double org[3], dir[3];
                            pvr_camera_ray(cam, x + (sx + 0.5) / ss, y + (sy + 0.5) / ss, org, dir);
                            cast(&c, org, dir, rp->jitter ? pvr_jitter_offset(x, y, sy * ss + sx) - 0.5 : 0.0, o4,
                                 &nsamp, &nterm, &nskip);
                            nrays++;
                        }
                        acc[0] += o[0]; acc[1] += o[1]; acc[2] += o[2]; acc[3] += o[3];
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
        free(rd);
        free(ro);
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
