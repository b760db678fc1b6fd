/*
 * raycast.c - the ray loop and pvr_render_brick.
 *
 * cast_ray (point sampling) and cast_ray_pi (pre-integrated segments) take
 * the shading mode as a compile-time constant of thin wrappers, so each
 * mode gets its own specialised loop: none interpolates 1 channel, gouraud
 * 2 (value, shade), phong 4 (value, gradient) per sample.
 *
 * Sample positions are computed from the sample index (t = t_entry +
 * (k + 1/2) dt), never accumulated, so no position drifts along long rays,
 * and a brick's samples are exactly those of the global lattice that fall in
 * its owned region (see render.h).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#include "renderi.h"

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
        if (pd[a] > 0) tb = ((cell[a] + 1) * PVRI_MC - po[a]) / pd[a];
        else if (pd[a] < 0) tb = (cell[a] * PVRI_MC - po[a]) / pd[a];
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
            pvri_trilerp(c->vol, 1, base, c->sy, c->sz, fx, fy, fz, &u);
            if (u != u) continue; /* a non-finite voxel nearby: transparent */
            tf_lookup(c, u, rgba);
        } else if (mode == PVR_SHADE_GOURAUD) {
            float r[2];
            pvri_trilerp(c->vol, 2, base, c->sy, c->sz, fx, fy, fz, r);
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
            pvri_trilerp(c->vol, 4, base, c->sy, c->sz, fx, fy, fz, r);
            u = r[0];
            if (u != u) continue;
            tf_lookup(c, u, rgba);
            if (rgba[3] <= 0) continue;
            gx = r[1]; gy = r[2]; gz = r[3];
            if (!(gx == gx && gy == gy && gz == gz)) gx = gy = gz = 0;
            d = pvri_shade_diffuse(gx, gy, gz, c->L, &nx, &ny, &nz);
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
    pvri_trilerp(c->vol, n, (ptrdiff_t)(ci[0] - b->slo[0]) + c->sy * (ci[1] - b->slo[1]) + c->sz * (ci[2] - b->slo[2]), c->sy,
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
    c.tab = pvri_tf_bake(tf, b->range, rp->tf_table_size, 1.0 / rp->rate);
    if (!c.tab) return pvr_err_set(err, PVR_ENOMEM, "render: cannot allocate the TF table");
    c.tabmax = (float)(rp->tf_table_size - 1);
    if (rp->skip_empty && pvri_brick_classify(b, c.tab, rp->tf_table_size)) {
        free((void *)c.tab);
        return pvr_err_set(err, PVR_ENOMEM, "render: cannot classify macrocells");
    }

    switch (rp->shading) {
    case PVR_SHADE_NONE:
        c.vol = b->val;
        cast = cast_none;
        break;
    case PVR_SHADE_GOURAUD:
        if (pvri_brick_build_shade2(b, c.L, rp->ambient, rp->diffuse, rp->skip_empty, &nshaded))
            s = PVR_ENOMEM;
        c.vol = b->shade2;
        cast = cast_gouraud;
        break;
    default:
        if (pvri_brick_build_grad4(b)) s = PVR_ENOMEM;
        c.vol = b->grad4;
        cast = cast_phong;
        break;
    }
    if (!s && rp->preintegrate) {
        s = pvri_brick_build_preint(b, c.tab, rp->tf_table_size, rp->preint_size);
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
