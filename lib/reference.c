/*
 * reference.c - the double-precision reference renderer and image error
 * metrics (see pvr/reference.h).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "pvri.h"
#include "pvr/reference.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static double ref_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void pvr_reference_params_default(pvr_reference_params *p)
{
    if (!p) return;
    p->rate = 16;
    p->supersample = 2;
    p->field = NULL;
    p->jitter = 0;
    p->seed = 0;
    p->stop_T = 0;
}

void pvr_converge_params_default(pvr_converge_params *p, double tol)
{
    if (!p) return;
    memset(p, 0, sizeof *p);
    p->tol = tol;
    p->rate0 = 8;
    p->max_rate = 128;
    p->max_levels = 16;
    p->seed = 1;
}

void pvr_calib_params_default(pvr_calib_params *p)
{
    if (!p) return;
    p->tiles = 8;
    p->tile = 0;
    p->full_max = 128 * 128;
    p->ref_frac = 0.1;
    p->max_ss = 8;
}

typedef struct ref_ctx {
    const pvr_volume *v;
    const pvr_tf *tf;
    const pvr_render_params *rp;
    pvr_field_fn field;
    double range[2], inv;
    double dt, r;          /* step (world) and dt / dt_ref */
    double L[3];
    double vhi[3];         /* index-space box 0..N-1 */
    double *vg;            /* per voxel: normalised value and gradient (4 doubles), the volume model */
    unsigned char *empty;  /* per 8^3 cell (voxels 8i .. 8i+8): 1 when the TF gives every value in it opacity 0 */
    int mc[3];             /* cells per axis */
    double stop_T;         /* stop a ray below this transmittance */
    int rate;
} ref_ctx;

static double ref_voxel(const ref_ctx *c, int i, int j, int k)
{
    double x = pvr_volume_get(c->v, i, j, k);
    return isfinite(x) ? (x - c->range[0]) * c->inv : NAN;
}

/* Value (normalised) and gradient (normalised units per world unit) at
 * index-space point p. */
static void ref_sample(const ref_ctx *c, const double p[3], double *u, double g[3])
{
    const pvr_volume *v = c->v;
    int a;
    if (c->field) {
        double w[3], h[3];
        for (a = 0; a < 3; a++) {
            w[a] = v->origin[a] + p[a] * v->spacing[a];
            h[a] = 1e-4 * v->spacing[a];
        }
        *u = (c->field(w[0], w[1], w[2]) - c->range[0]) * c->inv;
        if (g) {
            g[0] = (c->field(w[0] + h[0], w[1], w[2]) - c->field(w[0] - h[0], w[1], w[2])) * c->inv / (2 * h[0]);
            g[1] = (c->field(w[0], w[1] + h[1], w[2]) - c->field(w[0], w[1] - h[1], w[2])) * c->inv / (2 * h[1]);
            g[2] = (c->field(w[0], w[1], w[2] + h[2]) - c->field(w[0], w[1], w[2] - h[2])) * c->inv / (2 * h[2]);
        }
        return;
    }
    {
        int ci[3], dx, dy, dz;
        double f[3], acc[4] = {0, 0, 0, 0};
        for (a = 0; a < 3; a++) {
            ci[a] = (int)p[a];
            if (ci[a] > v->dims[a] - 2) ci[a] = v->dims[a] - 2;
            f[a] = p[a] - ci[a];
        }
        for (dz = 0; dz < 2; dz++)
            for (dy = 0; dy < 2; dy++)
                for (dx = 0; dx < 2; dx++) {
                    const double *q = c->vg + 4 * ((size_t)(ci[0] + dx) +
                                                   (size_t)v->dims[0] * ((size_t)(ci[1] + dy) + (size_t)v->dims[1] * (size_t)(ci[2] + dz)));
                    double w = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
                    acc[0] += w * q[0];
                    acc[1] += w * q[1];
                    acc[2] += w * q[2];
                    acc[3] += w * q[3];
                }
        *u = acc[0];
        if (g) {
            g[0] = acc[1];
            g[1] = acc[2];
            g[2] = acc[3];
        }
    }
}

/* The volume model in double: normalised values and central-difference
 * gradients (one-sided on faces) per voxel, computed once per call. */
static double *ref_build_vg(const ref_ctx *c)
{
    const pvr_volume *v = c->v;
    size_t n = (size_t)v->dims[0] * (size_t)v->dims[1] * (size_t)v->dims[2];
    double *vg = malloc(n * 4 * sizeof(double));
    int k;
    if (!vg) return NULL;
#pragma omp parallel for schedule(static)
    for (k = 0; k < v->dims[2]; k++) {
        int i, j, a;
        for (j = 0; j < v->dims[1]; j++)
            for (i = 0; i < v->dims[0]; i++) {
                int q[3] = {i, j, k};
                double *o = vg + 4 * ((size_t)i + (size_t)v->dims[0] * ((size_t)j + (size_t)v->dims[1] * (size_t)k));
                o[0] = ref_voxel(c, i, j, k);
                for (a = 0; a < 3; a++) {
                    int lo[3] = {i, j, k}, hi[3] = {i, j, k};
                    if (q[a] > 0) lo[a]--;
                    if (q[a] < v->dims[a] - 1) hi[a]++;
                    o[1 + a] = (ref_voxel(c, hi[0], hi[1], hi[2]) - ref_voxel(c, lo[0], lo[1], lo[2])) /
                               ((hi[a] - lo[a]) * v->spacing[a]);
                }
            }
    }
    return vg;
}

#define REF_MC 8

/* The empty-cell map: cell (I, J, K) holds the samples whose trilinear
 * stencil lies in voxels 8I .. 8I+8 (each axis); it is empty when the TF's
 * largest opacity over those voxels' value range is 0. */
static int ref_build_empty(ref_ctx *c)
{
    const pvr_volume *v = c->v;
    size_t n;
    int a, K;
    for (a = 0; a < 3; a++) c->mc[a] = (v->dims[a] - 2) / REF_MC + 1;
    n = (size_t)c->mc[0] * (size_t)c->mc[1] * (size_t)c->mc[2];
    if (!(c->empty = malloc(n))) return -1;
#pragma omp parallel for schedule(dynamic, 1)
    for (K = 0; K < c->mc[2]; K++) {
        int I, J, i, j, k;
        for (J = 0; J < c->mc[1]; J++)
            for (I = 0; I < c->mc[0]; I++) {
                double lo = INFINITY, hi = -INFINITY, pad;
                int i1 = REF_MC * I + REF_MC, j1 = REF_MC * J + REF_MC, k1 = REF_MC * K + REF_MC;
                if (i1 > v->dims[0] - 1) i1 = v->dims[0] - 1;
                if (j1 > v->dims[1] - 1) j1 = v->dims[1] - 1;
                if (k1 > v->dims[2] - 1) k1 = v->dims[2] - 1;
                for (k = REF_MC * K; k <= k1; k++)
                    for (j = REF_MC * J; j <= j1; j++)
                        for (i = REF_MC * I; i <= i1; i++) {
                            double x = pvr_volume_get(v, i, j, k);
                            if (x < lo) lo = x;
                            if (x > hi) hi = x;
                        }
                /* values re-derived from the normalised model may be an ulp outside */
                pad = 1e-9 * (c->range[1] - c->range[0]);
                c->empty[(size_t)I + (size_t)c->mc[0] * ((size_t)J + (size_t)c->mc[1] * (size_t)K)] =
                    !(lo <= hi) || pvr_tf_max_alpha(c->tf, lo - pad, hi + pad, c->range) <= 0;
            }
    }
    return 0;
}

static void ref_ctx_free(ref_ctx *c)
{
    free(c->vg);
    free(c->empty);
    c->vg = NULL;
    c->empty = NULL;
}

/* Everything but the rate; L is the light direction (the frame's). */
static pvr_status ref_ctx_init(ref_ctx *c, const pvr_volume *v, const pvr_tf *tf, const pvr_render_params *rp,
                               const double L[3], pvr_field_fn field, double stop_T, pvr_err *err)
{
    int a;
    memset(c, 0, sizeof *c);
    c->v = v;
    c->tf = tf;
    c->rp = rp;
    c->field = field;
    c->stop_T = stop_T > 0 ? stop_T : 0;
    pvr_volume_range(v, c->range);
    c->inv = 1.0 / (c->range[1] - c->range[0]);
    for (a = 0; a < 3; a++) {
        c->L[a] = L[a];
        c->vhi[a] = v->dims[a] - 1;
    }
    if (!field && (!(c->vg = ref_build_vg(c)) || ref_build_empty(c))) {
        ref_ctx_free(c);
        return pvr_err_set(err, PVR_ENOMEM, "reference: out of memory");
    }
    return PVR_OK;
}

static pvr_status ref_ctx_rate(ref_ctx *c, int rate, pvr_err *err)
{
    const pvr_volume *v = c->v;
    double minsp = v->spacing[0];
    int a;
    pvr_status s = pvri_check_ray_samples(v->dims, v->spacing, rate, err);
    if (s) return s;
    for (a = 1; a < 3; a++)
        if (v->spacing[a] < minsp) minsp = v->spacing[a];
    c->dt = minsp / rate;
    c->r = 1.0 / rate;
    c->rate = rate;
    return PVR_OK;
}

/* Index-space exit parameter of the ray from cell cell[] (box 8i .. 8i+8). */
static double ref_cell_exit(const double po[3], const double pd[3], const int cell[3])
{
    double te = INFINITY;
    int a;
    for (a = 0; a < 3; a++) {
        double b;
        if (pd[a] > 0) b = (REF_MC * (cell[a] + 1) - po[a]) / pd[a];
        else if (pd[a] < 0) b = (REF_MC * cell[a] - po[a]) / pd[a];
        else continue;
        if (b < te) te = b;
    }
    return te;
}

/* x^e, by squaring for a whole e up to 1024 (the usual shininess) */
static double ref_pow(double x, double e)
{
    double r = 1;
    int n;
    if (!(e == floor(e) && e >= 0 && e <= 1024)) return pow(x, e);
    for (n = (int)e; n; n >>= 1) {
        if (n & 1) r *= x;
        x *= x;
    }
    return r;
}

static void ref_ray(const ref_ctx *c, const double org[3], const double dir[3], double out[4])
{
    const pvr_volume *v = c->v;
    double po[3], pd[3], t0 = -INFINITY, t1 = INFINITY, C[3] = {0, 0, 0}, A = 0, H[3], hn, t;
    long k, n;
    int a, hint[2] = {0, 0};
    out[0] = out[1] = out[2] = out[3] = 0;
    for (a = 0; a < 3; a++) {
        po[a] = (org[a] - v->origin[a]) / v->spacing[a];
        pd[a] = dir[a] / v->spacing[a];
        if (pd[a] == 0) {
            if (po[a] < 0 || po[a] > c->vhi[a]) return;
        } else {
            double ta = -po[a] / pd[a], tb = (c->vhi[a] - po[a]) / pd[a];
            if (ta > tb) { double x = ta; ta = tb; tb = x; }
            if (ta > t0) t0 = ta;
            if (tb < t1) t1 = tb;
        }
    }
    if (t0 < 0) t0 = 0;
    if (!(t0 < t1)) return;
    for (a = 0; a < 3; a++) H[a] = c->L[a] - dir[a];
    hn = sqrt(H[0] * H[0] + H[1] * H[1] + H[2] * H[2]);
    for (a = 0; a < 3; a++) H[a] = hn > 0 ? H[a] / hn : 0;
    n = (long)floor((t1 - t0) / c->dt + 0.5);
    for (k = 0; k < n; k++) {
        double p[3], u, g[3], rgba[4], x, al, s = 1, sp = 0, w;
        int lit = c->rp->shading != PVR_SHADE_NONE;
        t = t0 + (k + 0.5) * c->dt;
        for (a = 0; a < 3; a++) {
            p[a] = po[a] + t * pd[a];
            if (p[a] < 0) p[a] = 0;
            if (p[a] > c->vhi[a]) p[a] = c->vhi[a];
        }
        if (c->empty) {
            int cell[3];
            for (a = 0; a < 3; a++) {
                cell[a] = (int)(p[a] / REF_MC);
                if (cell[a] > c->mc[a] - 1) cell[a] = c->mc[a] - 1;
            }
            if (c->empty[(size_t)cell[0] + (size_t)c->mc[0] * ((size_t)cell[1] + (size_t)c->mc[1] * (size_t)cell[2])]) {
                /* every sample before the exit lies in the cell; one short for rounding */
                double te = ref_cell_exit(po, pd, cell);
                long kl = isfinite(te) ? (long)ceil((te - t0) / c->dt - 0.5) - 2 : n;
                if (kl > k) k = kl;
                continue;
            }
        }
        ref_sample(c, p, &u, lit ? g : NULL);
        if (u != u) continue;
        x = c->range[0] + u * (c->range[1] - c->range[0]);
        pvri_tf_eval_step(c->tf, x, c->range, c->r, hint, rgba);
        al = rgba[3];
        if (!(al > 0)) continue;
        if (lit) {
            double gn = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
            double d = 1;
            if (gn > 1e-10 && isfinite(gn)) {
                double nrm[3] = {g[0] / gn, g[1] / gn, g[2] / gn};
                d = fabs(nrm[0] * c->L[0] + nrm[1] * c->L[1] + nrm[2] * c->L[2]);
                if (c->rp->shading == PVR_SHADE_PHONG)
                    sp = c->rp->specular * ref_pow(fabs(nrm[0] * H[0] + nrm[1] * H[1] + nrm[2] * H[2]), c->rp->shininess);
            }
            s = c->rp->ambient + c->rp->diffuse * d;
        }
        w = (1 - A) * al;
        for (a = 0; a < 3; a++) {
            double col = rgba[a] * s + sp;
            C[a] += w * (col > 1 ? 1 : col);
        }
        A += w;
        if (1 - A < c->stop_T) break;
    }
    out[0] = C[0];
    out[1] = C[1];
    out[2] = C[2];
    out[3] = A;
}

/* --- ray patterns ---------------------------------------------------------- */

static uint32_t ref_mix(uint32_t x)
{
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}

static uint32_t ref_hash4(uint32_t a, uint32_t b, uint32_t c, uint32_t d)
{
    return ref_mix(a ^ ref_mix(b ^ ref_mix(c ^ ref_mix(d + 0x9e3779b9U))));
}

/* (h + 0.5) / 2^32: an odd multiple of 2^-33, never a renderer offset. */
static double ref_u01(uint32_t h) { return ((double)h + 0.5) / 4294967296.0; }

/* Pixel (x, y) of cam with n x n rays: the renderer's pattern, or one
 * jittered point per cell. */
static void ref_pixel(const ref_ctx *c, const pvr_camera *cam, int x, int y, int n, int jitter, uint32_t seed,
                      double out[4])
{
    double acc[4] = {0, 0, 0, 0}, o4[4];
    int sx, sy, ch;
    for (sy = 0; sy < n; sy++)
        for (sx = 0; sx < n; sx++) {
            double org[3], dir[3], ox = 0.5, oy = 0.5;
            if (jitter) {
                uint32_t h = ref_hash4((uint32_t)x, (uint32_t)y, seed, (uint32_t)(sy * n + sx));
                ox = ref_u01(h);
                oy = ref_u01(ref_mix(h ^ 0x5bd1e995U));
            }
            pvr_camera_ray(cam, x + (sx + ox) / n, y + (sy + oy) / n, org, dir);
            ref_ray(c, org, dir, o4);
            for (ch = 0; ch < 4; ch++) acc[ch] += o4[ch];
        }
    for (ch = 0; ch < 4; ch++) out[ch] = acc[ch] / ((double)n * n);
}

pvr_status pvr_render_reference(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                                const pvr_render_params *rp, const pvr_reference_params *rf, pvr_image *out,
                                pvr_err *err)
{
    ref_ctx c;
    pvr_reference_params def;
    pvr_status s;
    double L[3];
    int y;
    if (!v || !tf || !cam || !rp || !out) return pvr_err_set(err, PVR_EINVAL, "reference: missing argument");
    if (!rf) {
        pvr_reference_params_default(&def);
        rf = &def;
    }
    if (rf->rate < 1 || rf->supersample < 1 || rf->supersample > 64)
        return pvr_err_set(err, PVR_EINVAL, "reference: rate must be >= 1 and supersample 1..64");
    if (out->width != cam->width || out->height != cam->height)
        return pvr_err_set(err, PVR_EINVAL, "reference: image and camera sizes differ");
    pvr_light_dir(rp, cam, L);
    if ((s = ref_ctx_init(&c, v, tf, rp, L, rf->field, rf->stop_T, err))) return s;
    if ((s = ref_ctx_rate(&c, rf->rate, err))) {
        ref_ctx_free(&c);
        return s;
    }
    pvr_image_clear(out);
#pragma omp parallel for schedule(dynamic, 1)
    for (y = 0; y < cam->height; y++) {
        int x, ch;
        for (x = 0; x < cam->width; x++) {
            double o4[4];
            float *px = out->px + 4 * ((size_t)y * (size_t)out->width + (size_t)x);
            ref_pixel(&c, cam, x, y, rf->supersample, rf->jitter, rf->seed, o4);
            for (ch = 0; ch < 4; ch++) px[ch] = (float)o4[ch];
        }
    }
    out->active.x0 = out->active.y0 = 0;
    out->active.x1 = out->width;
    out->active.y1 = out->height;
    ref_ctx_free(&c);
    return PVR_OK;
}

/* --- the converged reference ----------------------------------------------- */

/* A set of pixels to converge: rect r of camera cam, each pixel standing
 * for wpx of the metric (sum over pixels of wpx x mean square = MSE). */
typedef struct ref_tile {
    pvr_camera cam;
    pvr_rect r;
    double wpx;
    double *px; /* 4 per pixel of r, row-major */
} ref_tile;

typedef struct plan_rank {
    int idx;
    double act;
} plan_rank;

typedef struct ref_item {
    int t, x, y;  /* tile, pixel in the tile's camera */
    size_t o;     /* offset of the pixel (x4) in the flat buffers */
} ref_item;

/* Renders the items whose flag is set (all when flags is NULL) into buf. */
static void ref_render_items(const ref_ctx *c, const ref_tile *tl, const ref_item *it, size_t ni,
                             const unsigned char *flags, int n, uint32_t seed, double *buf, double *rays)
{
    long i;
    double nr = 0;
#pragma omp parallel for schedule(dynamic, 16) reduction(+ : nr)
    for (i = 0; i < (long)ni; i++) {
        if (flags && !flags[i]) continue;
        ref_pixel(c, &tl[it[i].t].cam, it[i].x, it[i].y, n, 1, ref_hash4(seed, (uint32_t)it[i].t, 0x1234567U, 0), buf + 4 * it[i].o);
        nr += (double)n * n;
    }
    if (rays) *rays += nr;
}

static double ref_d2(const double *a, const double *b)
{
    double s = 0;
    int ch;
    for (ch = 0; ch < 4; ch++) s += (a[ch] - b[ch]) * (a[ch] - b[ch]);
    return s / 4;
}

/* --- adaptive subdivision of a pixel ----------------------------------------
 * A node is a square cell of the pixel with its children's samples: 4 x 4
 * at the pixel, 2 x 2 below; each child has one jittered point (a child
 * holding its parent's point keeps it, which is still uniform in it). The
 * node's spread is the largest channel range over its children times its
 * area (pixel = 1): the most its children's mean can be off for the pixel.
 * At level k (threshold th[k] = REF_TH0 / 2^k) a node whose spread exceeds
 * th[k] is split (down to REF_DMAX), otherwise it stands for its
 * children's mean.
 * The levels nest (level k's tree is inside level k+1's), so one pass at
 * the finest level gives every coarser estimate too. */
#define REF_TH0 0.5
#define REF_DMAX 7
#define REF_KMAX 16

typedef struct aq_t {
    const ref_ctx *c;
    const pvr_camera *cam;
    int px, py, K, maxd;
    uint32_t seed;
    double th[REF_KMAX];
    double rays;
} aq_t;

static void aq_node(aq_t *q, double x0, double y0, double sz, int depth, uint32_t path, int has, const double kp[2],
                    const double kv[4], double *est)
{
    double cv[16][4], cp[16][2], lo[4], hi[4], spread = 0, sub[REF_KMAX * 4];
    int m = depth == 0 ? 4 : 2, nc = m * m, i, j, ch, k, ks;
    double cs = sz / m;
    int kept = -1;
    if (has) {
        int ci = (int)((kp[0] - x0) / cs), cj = (int)((kp[1] - y0) / cs);
        if (ci > m - 1) ci = m - 1;
        if (cj > m - 1) cj = m - 1;
        if (ci < 0) ci = 0;
        if (cj < 0) cj = 0;
        kept = cj * m + ci;
    }
    if (depth > q->maxd) q->maxd = depth;
    for (j = 0; j < m; j++)
        for (i = 0; i < m; i++) {
            int n = j * m + i;
            if (n == kept) {
                cp[n][0] = kp[0];
                cp[n][1] = kp[1];
                for (ch = 0; ch < 4; ch++) cv[n][ch] = kv[ch];
            } else {
                uint32_t h = ref_hash4((uint32_t)q->px, (uint32_t)q->py, q->seed, path * 17U + (uint32_t)n + 1U);
                double org[3], dir[3];
                cp[n][0] = x0 + (i + ref_u01(h)) * cs;
                cp[n][1] = y0 + (j + ref_u01(ref_mix(h ^ 0x5bd1e995U))) * cs;
                pvr_camera_ray(q->cam, q->px + cp[n][0], q->py + cp[n][1], org, dir);
                ref_ray(q->c, org, dir, cv[n]);
                q->rays += 1;
            }
        }
    for (ch = 0; ch < 4; ch++) {
        lo[ch] = hi[ch] = cv[0][ch];
        for (i = 1; i < nc; i++) {
            if (cv[i][ch] < lo[ch]) lo[ch] = cv[i][ch];
            if (cv[i][ch] > hi[ch]) hi[ch] = cv[i][ch];
        }
        if (hi[ch] - lo[ch] > spread) spread = hi[ch] - lo[ch];
    }
    /* levels below ks keep this node whole: what it can be off by is at
     * most its spread times its share of the pixel */
    spread *= sz * sz;
    for (ks = 0; ks < q->K && !(spread > q->th[ks]); ks++) {}
    if (depth >= REF_DMAX) ks = q->K;
    for (k = 0; k < ks; k++)
        for (ch = 0; ch < 4; ch++) {
            double sm = 0;
            for (i = 0; i < nc; i++) sm += cv[i][ch];
            est[4 * k + ch] = sm / nc;
        }
    if (ks >= q->K) return;
    for (k = ks; k < q->K; k++)
        for (ch = 0; ch < 4; ch++) est[4 * k + ch] = 0;
    for (j = 0; j < m; j++)
        for (i = 0; i < m; i++) {
            int n = j * m + i;
            aq_node(q, x0 + i * cs, y0 + j * cs, cs, depth + 1, path * 17U + (uint32_t)n + 1U, 1, cp[n], cv[n], sub);
            for (k = ks; k < q->K; k++)
                for (ch = 0; ch < 4; ch++) est[4 * k + ch] += sub[4 * k + ch] / nc;
        }
}

/* Converges the tiles (see pvr_render_reference_converged); the result
 * goes into each tile's px. */
static pvr_status ref_converge(ref_ctx *c, ref_tile *tl, int nt, double tol, int rate0, int max_rate, int max_k,
                               unsigned seed, pvr_reference_report *rep, pvr_err *err)
{
    size_t ni = 0, i;
    ref_item *it;
    double *A = NULL, *B = NULL, *wp = NULL, *E = NULL, d_rate = INFINITY, d_rays = INFINITY, rays = 0,
           tc = tol / sqrt(2.0);
    int t, r, k, K, conv_rate = 0, conv_rays = 0, maxd = 0, kbest = -1;
    pvr_status s = PVR_OK;
    if (max_k > REF_KMAX) max_k = REF_KMAX;
    for (t = 0; t < nt; t++) ni += (size_t)(tl[t].r.x1 - tl[t].r.x0) * (size_t)(tl[t].r.y1 - tl[t].r.y0);
    it = malloc((ni ? ni : 1) * sizeof *it);
    A = malloc((ni ? ni : 1) * 4 * sizeof *A);
    B = malloc((ni ? ni : 1) * 4 * sizeof *B);
    wp = malloc((ni ? ni : 1) * sizeof *wp);
    E = malloc((ni ? ni : 1) * 4 * REF_KMAX * sizeof *E);
    if (!it || !A || !B || !wp || !E) {
        s = pvr_err_set(err, PVR_ENOMEM, "reference: out of memory");
        goto out;
    }
    ni = 0;
    for (t = 0; t < nt; t++) {
        int x, y;
        for (y = tl[t].r.y0; y < tl[t].r.y1; y++)
            for (x = tl[t].r.x0; x < tl[t].r.x1; x++) {
                it[ni].t = t;
                it[ni].x = x;
                it[ni].y = y;
                it[ni].o = ni;
                wp[ni] = tl[t].wpx;
                ni++;
            }
    }
    /* 1. the rate, on 2 x 2 jittered rays (the same for every rate) */
    r = rate0;
    if ((s = ref_ctx_rate(c, r, err))) goto out;
    ref_render_items(c, tl, it, ni, NULL, 2, seed * 977U, A, &rays);
    for (;;) {
        double d2 = 0;
        double *x;
        if ((s = ref_ctx_rate(c, 2 * r, err))) goto out;
        ref_render_items(c, tl, it, ni, NULL, 2, seed * 977U, B, &rays);
        for (i = 0; i < ni; i++) d2 += wp[i] * ref_d2(A + 4 * i, B + 4 * i);
        d_rate = sqrt(d2);
        r *= 2;
        x = A; A = B; B = x;
        if (d_rate < tc) { conv_rate = 1; break; }
        if (2 * r > max_rate) break;
    }
    /* 2. the pixel integral at that rate: deeper levels until two
     * successive ones differ by less than tc */
    for (K = max_k < 8 ? max_k : 8;; K = K + 4 < max_k ? K + 4 : max_k) {
        long ii;
        double rr = 0;
        int md = 0;
#pragma omp parallel for schedule(dynamic, 8) reduction(+ : rr) reduction(max : md)
        for (ii = 0; ii < (long)ni; ii++) {
            aq_t q;
            const ref_item *p = &it[ii];
            memset(&q, 0, sizeof q);
            q.c = c;
            q.cam = &tl[p->t].cam;
            q.px = p->x;
            q.py = p->y;
            q.K = K;
            q.seed = ref_hash4(seed, (uint32_t)p->t, 0xabcdefU, 3U);
            for (k = 0; k < K; k++) q.th[k] = REF_TH0 / (double)(1L << k);
            aq_node(&q, 0, 0, 1, 0, 0, 0, NULL, NULL, E + 4 * REF_KMAX * (size_t)ii);
            rr += q.rays;
            if (q.maxd > md) md = q.maxd;
        }
        rays += rr;
        if (md > maxd) maxd = md;
        for (k = 1; k < K; k++) {
            double d2 = 0;
            for (i = 0; i < ni; i++) d2 += wp[i] * ref_d2(E + 4 * (REF_KMAX * i + (size_t)k - 1), E + 4 * (REF_KMAX * i + (size_t)k));
            d_rays = sqrt(d2);
            if (d_rays < tc) {
                conv_rays = 1;
                kbest = k;
                break;
            }
        }
        if (conv_rays || K >= max_k) break;
    }
    if (kbest < 0) kbest = K - 1;
    for (i = 0; i < ni; i++)
        memcpy(tl[it[i].t].px + 4 * (size_t)((it[i].y - tl[it[i].t].r.y0) * (tl[it[i].t].r.x1 - tl[it[i].t].r.x0) +
                                             (it[i].x - tl[it[i].t].r.x0)),
               E + 4 * (REF_KMAX * i + (size_t)kbest), 4 * sizeof *E);
    if (rep) {
        rep->d_rate = d_rate;
        rep->d_rays = d_rays;
        rep->estimate = sqrt(d_rate * d_rate + d_rays * d_rays);
        rep->rate = r;
        rep->rays = 4 << maxd;
        rep->level = kbest;
        rep->mean_rays = ni ? rays / (double)ni : 0;
        rep->converged = conv_rate && conv_rays;
    }
out:
    free(it);
    free(A);
    free(B);
    free(wp);
    free(E);
    return s;
}

static pvr_status ref_check_converge(const pvr_converge_params *cp, pvr_err *err)
{
    if (!(cp->tol > 0) || !isfinite(cp->tol)) return pvr_err_set(err, PVR_EINVAL, "reference: tol must be > 0");
    if (cp->rate0 < 1 || cp->max_rate < 2 * cp->rate0)
        return pvr_err_set(err, PVR_EINVAL, "reference: rate0 %d must be >= 1 and max_rate %d >= 2 rate0", cp->rate0,
                           cp->max_rate);
    if (cp->max_levels < 2 || cp->max_levels > 16)
        return pvr_err_set(err, PVR_EINVAL, "reference: max_levels %d must be in 2..16", cp->max_levels);
    return PVR_OK;
}

pvr_status pvr_render_reference_converged(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                                          const pvr_render_params *rp, const pvr_converge_params *cp,
                                          pvr_image *out, pvr_reference_report *rep, pvr_err *err)
{
    ref_ctx c;
    ref_tile t;
    pvr_status s;
    pvr_rect full;
    double L[3];
    long np;
    int x, y;
    if (!v || !tf || !cam || !rp || !cp || !out) return pvr_err_set(err, PVR_EINVAL, "reference: missing argument");
    if ((s = ref_check_converge(cp, err))) return s;
    if (out->width != cam->width || out->height != cam->height)
        return pvr_err_set(err, PVR_EINVAL, "reference: image and camera sizes differ");
    full.x0 = full.y0 = 0;
    full.x1 = cam->width;
    full.y1 = cam->height;
    t.cam = *cam;
    t.r = pvr_rect_empty(cp->rect) ? full : pvr_rect_intersect(cp->rect, full);
    np = (long)(t.r.x1 - t.r.x0) * (t.r.y1 - t.r.y0);
    t.wpx = np > 0 ? 1.0 / (double)np : 0;
    if (!(t.px = malloc((size_t)(np > 0 ? np : 1) * 4 * sizeof *t.px)))
        return pvr_err_set(err, PVR_ENOMEM, "reference: out of memory");
    pvr_light_dir(rp, cam, L);
    if ((s = ref_ctx_init(&c, v, tf, rp, L, cp->field, 0.01 * cp->tol, err))) {
        free(t.px);
        return s;
    }
    s = ref_converge(&c, &t, np > 0 ? 1 : 0, cp->tol, cp->rate0, cp->max_rate, cp->max_levels, cp->seed, rep, err);
    if (!s) {
        pvr_image_clear(out);
        for (y = t.r.y0; y < t.r.y1; y++)
            for (x = t.r.x0; x < t.r.x1; x++) {
                const double *q = t.px + 4 * ((size_t)(y - t.r.y0) * (size_t)(t.r.x1 - t.r.x0) + (size_t)(x - t.r.x0));
                float *px = out->px + 4 * ((size_t)y * (size_t)out->width + (size_t)x);
                int ch;
                for (ch = 0; ch < 4; ch++) px[ch] = (float)q[ch];
            }
        out->active = t.r;
    }
    ref_ctx_free(&c);
    free(t.px);
    return s;
}

/* --- metrics ----------------------------------------------------------------- */

pvr_status pvr_image_compare(const pvr_image *img, const pvr_image *ref, pvr_image_error *e)
{
    size_t n, i;
    double s2 = 0, mx = 0;
    if (!img || !ref || !e || img->width != ref->width || img->height != ref->height) return PVR_EINVAL;
    n = (size_t)img->width * (size_t)img->height * 4;
    for (i = 0; i < n; i++) {
        double d = (double)img->px[i] - (double)ref->px[i];
        s2 += d * d;
        if (!(fabs(d) <= mx)) mx = fabs(d);
    }
    e->rmse = sqrt(s2 / (double)n);
    e->max_abs = mx;
    e->psnr = e->rmse > 0 ? 20.0 * log10(1.0 / e->rmse) : INFINITY;
    return PVR_OK;
}

/* Mean SSIM of two w x h 4-channel images (strides in floats/doubles per
 * row), over the channels and every window position inside. */
static double ref_ssim(const float *a, size_t sa, const double *b, size_t sb, int w, int h)
{
    double g[11], sum = 0, tot = 0;
    int win = 11, rw, i, x, y, ch;
    const double C1 = 0.01 * 0.01, C2 = 0.03 * 0.03;
    if (w < win) win = w;
    if (h < win) win = h;
    if (win < 1) return NAN;
    rw = win / 2;
    {
        double gs = 0;
        for (i = 0; i < win; i++) gs += (g[i] = exp(-(double)((i - rw) * (i - rw)) / (2 * 1.5 * 1.5)));
        for (i = 0; i < win; i++) g[i] /= gs;
    }
    for (y = 0; y + win <= h; y++)
        for (x = 0; x + win <= w; x++)
            for (ch = 0; ch < 4; ch++) {
                double ma = 0, mb = 0, aa = 0, bb = 0, ab = 0, va, vb, cab;
                int u, v;
                for (v = 0; v < win; v++)
                    for (u = 0; u < win; u++) {
                        double wt = g[u] * g[v], p = a[(size_t)(y + v) * sa + 4 * (size_t)(x + u) + (size_t)ch],
                               q = b[(size_t)(y + v) * sb + 4 * (size_t)(x + u) + (size_t)ch];
                        ma += wt * p;
                        mb += wt * q;
                        aa += wt * p * p;
                        bb += wt * q * q;
                        ab += wt * p * q;
                    }
                va = aa - ma * ma;
                vb = bb - mb * mb;
                cab = ab - ma * mb;
                sum += ((2 * ma * mb + C1) * (2 * cab + C2)) / ((ma * ma + mb * mb + C1) * (va + vb + C2));
                tot += 1;
            }
    return tot > 0 ? sum / tot : NAN;
}

double pvr_image_ssim(const pvr_image *img, const pvr_image *ref, pvr_rect rect)
{
    pvr_rect full;
    double *b, r;
    size_t i, n;
    int w, h, y;
    if (!img || !ref || img->width != ref->width || img->height != ref->height) return NAN;
    full.x0 = full.y0 = 0;
    full.x1 = img->width;
    full.y1 = img->height;
    rect = pvr_rect_empty(rect) ? full : pvr_rect_intersect(rect, full);
    w = rect.x1 - rect.x0;
    h = rect.y1 - rect.y0;
    if (w < 1 || h < 1) return NAN;
    n = (size_t)w * (size_t)h * 4;
    if (!(b = malloc(n * sizeof *b))) return NAN;
    for (y = 0; y < h; y++)
        for (i = 0; i < (size_t)w * 4; i++)
            b[(size_t)y * (size_t)w * 4 + i] = ref->px[((size_t)(y + rect.y0) * (size_t)ref->width + (size_t)rect.x0) * 4 + i];
    r = ref_ssim(img->px + ((size_t)rect.y0 * (size_t)img->width + (size_t)rect.x0) * 4, (size_t)img->width * 4, b,
                 (size_t)w * 4, w, h);
    free(b);
    return r;
}

/* --- tiles ------------------------------------------------------------------- */

typedef struct plan_tile {
    pvr_rect r;  /* pixels of the frame */
    double w;    /* share of the frame's pixels it stands for */
} plan_tile;


static int plan_cmp(const void *a, const void *b)
{
    const plan_rank *x = a, *y = b;
    if (x->act != y->act) return x->act > y->act ? -1 : 1;
    return x->idx - y->idx;
}

/*
 * The calibration's and the verification's first step: a frame of at most
 * cp->full_max pixels is one tile, the whole frame (pt[0], returns 0);
 * otherwise returns the tile edge to plan with (cp->tile, or 16 below 256
 * pixels on a side, else 32).
 */
static int plan_whole_or_tile(const pvr_camera *cam, const pvr_calib_params *cp, plan_tile *pt)
{
    if ((long)cam->width * cam->height <= cp->full_max) {
        pt[0].r.x0 = pt[0].r.y0 = 0;
        pt[0].r.x1 = cam->width;
        pt[0].r.y1 = cam->height;
        pt[0].w = 1;
        return 0;
    }
    return cp->tile ? cp->tile : (cam->width < 256 || cam->height < 256) ? 16 : 32;
}

/*
 * Tiles of a W x H frame, rated on pv (the frame or a preview of it, any
 * size): content tiles sorted by activity and cut into K strata; from each
 * the most active (top) or a hashed one. Returns the number of tiles
 * written to out (at most K), -1 when out of memory; *cov the share of the
 * frame's pixels they stand for.
 */
static int plan_tiles(const pvr_image *pv, int W, int H, int T, int K, int top, plan_tile *out, double *cov)
{
    int nx = (W + T - 1) / T, ny = (H + T - 1) / T, i, j, nc = 0, n = 0, s;
    plan_rank *rk = malloc((size_t)nx * (size_t)ny * sizeof *rk);
    double N = (double)W * H;
    *cov = 0;
    if (!rk) return -1;
    for (j = 0; j < ny; j++)
        for (i = 0; i < nx; i++) {
            int x0 = i * T, y0 = j * T, x1 = x0 + T < W ? x0 + T : W, y1 = y0 + T < H ? y0 + T : H;
            int px0 = (int)floor((double)x0 * pv->width / W), px1 = (int)ceil((double)x1 * pv->width / W);
            int py0 = (int)floor((double)y0 * pv->height / H), py1 = (int)ceil((double)y1 * pv->height / H);
            double amax = 0, act = 0;
            int x, y, ch;
            /* content: any opacity within one preview pixel */
            for (y = py0 - 1; y <= py1; y++)
                for (x = px0 - 1; x <= px1; x++) {
                    if (x < 0 || y < 0 || x >= pv->width || y >= pv->height) continue;
                    if (pv->px[4 * ((size_t)y * (size_t)pv->width + (size_t)x) + 3] > amax)
                        amax = pv->px[4 * ((size_t)y * (size_t)pv->width + (size_t)x) + 3];
                }
            if (!(amax > 0)) continue;
            /* activity: colour and opacity differences, and opacity */
            for (y = py0; y < py1 && y < pv->height; y++)
                for (x = px0; x < px1 && x < pv->width; x++) {
                    const float *p = pv->px + 4 * ((size_t)y * (size_t)pv->width + (size_t)x);
                    act += 0.05 * p[3];
                    for (ch = 0; ch < 4; ch++) {
                        if (x + 1 < pv->width) act += fabs((double)p[4 + ch] - p[ch]);
                        if (y + 1 < pv->height) act += fabs((double)p[4 * (size_t)pv->width + (size_t)ch] - p[ch]);
                    }
                }
            rk[nc].idx = j * nx + i;
            rk[nc].act = act;
            nc++;
        }
    qsort(rk, (size_t)nc, sizeof *rk, plan_cmp);
    for (s = 0; s < (nc < K ? nc : K); s++) {
        int a = nc <= K ? s : (int)((long)s * nc / K), b = nc <= K ? s + 1 : (int)((long)(s + 1) * nc / K), pick, q;
        double px = 0;
        pick = top ? a : a + (int)(ref_hash4(0xc0ffeeU, (uint32_t)s, (uint32_t)nc, 7U) % (uint32_t)(b - a));
        for (q = a; q < b; q++) {
            int ti = rk[q].idx % nx, tj = rk[q].idx / nx;
            int x1 = (ti + 1) * T < W ? (ti + 1) * T : W, y1 = (tj + 1) * T < H ? (tj + 1) * T : H;
            px += (double)(x1 - ti * T) * (y1 - tj * T);
        }
        {
            int ti = rk[pick].idx % nx, tj = rk[pick].idx / nx;
            out[n].r.x0 = ti * T;
            out[n].r.y0 = tj * T;
            out[n].r.x1 = (ti + 1) * T < W ? (ti + 1) * T : W;
            out[n].r.y1 = (tj + 1) * T < H ? (tj + 1) * T : H;
        }
        out[n].w = px / N;
        *cov += out[n].w;
        n++;
    }
    free(rk);
    return n;
}

/* A camera whose whole image is tile r of cam: aimed at the tile's centre
 * with cam's pixel density there (the pixel's solid angle), so the same
 * part of the scene at the same resolution; orthographic: exactly cam's
 * pixels. */
static pvr_status tile_camera(const pvr_camera *cam, pvr_rect r, pvr_camera *out)
{
    int tw = r.x1 - r.x0, th = r.y1 - r.y0, a;
    double cx = 0.5 * (r.x0 + r.x1), cy = 0.5 * (r.y0 + r.y1), eye[3], foc[3], dist = 0, fov;
    double sx = (2.0 * cx / cam->width - 1.0) * cam->half_w, sy = (1.0 - 2.0 * cy / cam->height) * cam->half_h;
    for (a = 0; a < 3; a++) dist += (cam->focus[a] - cam->eye[a]) * (cam->focus[a] - cam->eye[a]);
    dist = sqrt(dist);
    if (cam->ortho) {
        for (a = 0; a < 3; a++) {
            double d = sx * cam->right[a] + sy * cam->upv[a];
            eye[a] = cam->eye[a] + d;
            foc[a] = cam->focus[a] + d;
        }
        fov = 2 * atan(cam->half_h * th / cam->height / dist) * 180 / M_PI;
    } else {
        double d[3], n = 0, p;
        for (a = 0; a < 3; a++) {
            d[a] = cam->fwd[a] + sx * cam->right[a] + sy * cam->upv[a];
            n += d[a] * d[a];
        }
        n = sqrt(n);
        for (a = 0; a < 3; a++) {
            eye[a] = cam->eye[a];
            foc[a] = cam->eye[a] + d[a] / n * dist;
        }
        p = 2 * cam->half_h / cam->height / pow(1 + sx * sx + sy * sy, 0.75);
        fov = 2 * atan(0.5 * p * th) * 180 / M_PI;
    }
    return pvr_camera_lookat(out, eye, foc, cam->upv, fov, cam->ortho, tw, th);
}

/* --- calibration --------------------------------------------------------------- */

#define CAL_W_PREINT 1.25 /* a pre-integrated sample against a point sample */
#define CAL_W_RAY 4.0     /* a ray's set-up, in samples */
#define CAL_TILE_MARGIN 0.85

static const double cal_rates[] = {0.25, 0.5, 1, 2, 4, 8};
#define CAL_NR 6
static const int cal_ss[] = {1, 2, 3, 4, 6, 8, 12, 16};
#define CAL_NS 8
static const double cal_erts[] = {0.99, 1};
/* Jitter (pvr_render_params.jitter), one more axis of (pre-integration,
 * termination): off first, so at equal cost the plain lattice is kept. A
 * tile's camera hashes its own pixels, a different pattern from the
 * frame's with the same statistics. */
static const int cal_jitter[] = {0, 1};
#define CAL_NJ 2

typedef struct cal_res {
    int done;
    double rmse, max_abs, cost, samples_w, rays;
} cal_res;

typedef struct cal_ctx {
    pvr_brick *b;
    const pvr_tf *tf;
    pvr_render_params base;
    int nt;
    pvr_camera *cams;
    double *w;        /* per tile: share of the frame */
    double **ref;     /* per tile: the reference, 4 doubles a pixel */
    pvr_image **img;
    double frame_px;
    cal_res tab[CAL_NR][2][CAL_NS][2][CAL_NJ];
    int tried;
    double budget;
} cal_ctx;

static void cal_params(const cal_ctx *k, int ir, int ip, int is, int ie, int ij, pvr_render_params *rp)
{
    *rp = k->base;
    rp->rate = cal_rates[ir];
    rp->preintegrate = ip;
    rp->supersample = cal_ss[is];
    rp->ert = cal_erts[ie];
    rp->jitter = cal_jitter[ij];
}

static pvr_status cal_eval(cal_ctx *k, int ir, int ip, int is, int ie, int ij, cal_res **out, pvr_err *err)
{
    cal_res *r = &k->tab[ir][ip][is][ie][ij];
    pvr_render_params rp;
    double mse = 0, mx = 0, sw = 0, rays = 0;
    int t;
    *out = r;
    if (r->done) return PVR_OK;
    cal_params(k, ir, ip, is, ie, ij, &rp);
    for (t = 0; t < k->nt; t++) {
        pvr_counters cn;
        pvr_status s;
        size_t i, n = (size_t)k->cams[t].width * (size_t)k->cams[t].height;
        double s2 = 0, scale = k->w[t] * k->frame_px / (double)n;
        memset(&cn, 0, sizeof cn);
        if ((s = pvr_render_brick(k->b, k->tf, &k->cams[t], &rp, k->img[t], &cn, err))) return s;
        for (i = 0; i < 4 * n; i++) {
            double d = (double)k->img[t]->px[i] - k->ref[t][i];
            s2 += d * d;
            if (!(fabs(d) <= mx)) mx = fabs(d);
        }
        mse += k->w[t] * s2 / (4.0 * (double)n);
        sw += scale * (double)cn.samples * (ip ? CAL_W_PREINT : 1.0);
        rays += scale * (double)cn.rays;
    }
    r->done = 1;
    r->rmse = sqrt(mse);
    r->max_abs = mx;
    r->samples_w = sw;
    r->rays = rays;
    r->cost = sw + CAL_W_RAY * rays;
    k->tried++;
    return PVR_OK;
}

/* The search (see pvr/reference.h); *bi.. the chosen (or most accurate). */
static pvr_status cal_search(cal_ctx *k, int max_ss, int sel[5], int *met, pvr_err *err)
{
    double best = INFINITY, unit = INFINITY, acc = INFINITY;
    int is, ip, ie, ij, have = 0;
    pvr_status s;
    cal_res *r;
    for (is = 0; is < CAL_NS && cal_ss[is] <= max_ss; is++) {
        double ss2 = (double)cal_ss[is] * cal_ss[is];
        int gate[2];
        /* nothing at this many rays (or more) can be cheaper than the best */
        if (have && unit * cal_rates[0] * ss2 >= best) break;
        for (ij = 0; ij < CAL_NJ; ij++) {
            /* the gate of each pre-integration choice: without termination,
             * at the highest rate expected to cost less than the best found
             * (rate 8 before one is found); when it misses, no rate that could
             * be cheaper meets the budget (error falls with the rate) */
            int g[2];
            for (ip = 0; ip < 2; ip++) {
                int lo = ip ? 1 : 0;
                gate[ip] = 0;
                g[ip] = CAL_NR - 1;
                if (have)
                    while (g[ip] >= lo && unit * cal_rates[g[ip]] * ss2 * (ip ? CAL_W_PREINT : 1) >= best) g[ip]--;
                if (g[ip] < lo) continue;
                if ((s = cal_eval(k, g[ip], ip, is, 1, ij, &r, err))) return s;
                gate[ip] = r->rmse <= k->budget;
                if (r->rmse < acc) {
                    acc = r->rmse;
                    if (!have) sel[0] = g[ip], sel[1] = ip, sel[2] = is, sel[3] = 1, sel[4] = ij;
                }
                if (r->cost / (cal_rates[g[ip]] * ss2) < unit) unit = r->cost / (cal_rates[g[ip]] * ss2);
            }
            for (ip = 0; ip < 2; ip++) {
                if (!gate[ip]) continue;
                for (ie = 0; ie < 2; ie++) {
                    cal_res *top;
                    int lo = ip ? 1 : 0, hi = g[ip], m;
                    if ((s = cal_eval(k, hi, ip, is, ie, ij, &top, err))) return s;
                    if (top->rmse > k->budget) continue;
                    /* rates whose expected cost (linear in the rate) is below the best */
                    m = hi;
                    while (m >= lo && top->samples_w * cal_rates[m] / cal_rates[hi] + CAL_W_RAY * top->rays >= best) m--;
                    if (m < lo) continue;
                    if (m < hi) {
                        if ((s = cal_eval(k, m, ip, is, ie, ij, &r, err))) return s;
                        if (r->rmse > k->budget) continue;
                        hi = m;
                    }
                    while (lo < hi) { /* hi meets the budget */
                        int mid = (lo + hi) / 2;
                        if ((s = cal_eval(k, mid, ip, is, ie, ij, &r, err))) return s;
                        if (r->rmse <= k->budget) hi = mid;
                        else lo = mid + 1;
                    }
                    r = &k->tab[hi][ip][is][ie][ij];
                    if (r->cost < best) {
                        best = r->cost;
                        have = 1;
                        sel[0] = hi, sel[1] = ip, sel[2] = is, sel[3] = ie, sel[4] = ij;
                    }
                    if (r->cost / (cal_rates[hi] * ss2) < unit) unit = r->cost / (cal_rates[hi] * ss2);
                }
            }
        }
    }
    /* any setting tried that met the budget more cheaply (bisection steps) */
    {
        int ir;
        for (ir = 0; ir < CAL_NR; ir++)
            for (ip = 0; ip < 2; ip++)
                for (is = 0; is < CAL_NS; is++)
                    for (ie = 0; ie < 2; ie++)
                        for (ij = 0; ij < CAL_NJ; ij++) {
                            r = &k->tab[ir][ip][is][ie][ij];
                            if (!r->done) continue;
                            if (r->rmse <= k->budget && r->cost < best) {
                                best = r->cost;
                                have = 1;
                                sel[0] = ir, sel[1] = ip, sel[2] = is, sel[3] = ie, sel[4] = ij;
                            }
                            if (!have && r->rmse < acc) {
                                acc = r->rmse;
                                sel[0] = ir, sel[1] = ip, sel[2] = is, sel[3] = ie, sel[4] = ij;
                            }
                        }
    }
    *met = have;
    return PVR_OK;
}

pvr_status pvr_calibrate(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam, const pvr_render_params *base,
                         double budget, const pvr_calib_params *cpi, pvr_calib_result *res, pvr_err *err)
{
    pvr_calib_params cp;
    cal_ctx *k = NULL;
    plan_tile *pt = NULL;
    ref_ctx rc;
    ref_tile *rt = NULL;
    pvr_image *pv = NULL;
    pvr_status s;
    double t0 = ref_now(), L[3], cov = 1;
    int lo[3] = {0, 0, 0}, hi[3], nt = 0, t, sel[5] = {CAL_NR - 1, 0, 0, 1, 0}, met = 0, T, rc_ok = 0;
    if (!v || !tf || !cam || !base || !res || !(budget > 0) || !isfinite(budget))
        return pvr_err_set(err, PVR_EINVAL, "calibration: bad arguments (budget must be > 0)");
    if (cpi) cp = *cpi;
    else pvr_calib_params_default(&cp);
    if (cp.tiles < 1 || cp.tile < 0 || !(cp.ref_frac > 0 && cp.ref_frac <= 1) || cp.max_ss < 1 || cp.max_ss > 16)
        return pvr_err_set(err, PVR_EINVAL, "calibration: tiles >= 1, tile >= 0, ref_frac in (0, 1], max_ss 1..16");
    if ((s = pvr_render_params_check(base, err))) return s;
    memset(res, 0, sizeof *res);
    pvr_light_dir(base, cam, L);
    if (!(k = calloc(1, sizeof *k)) || !(pt = calloc((size_t)cp.tiles, sizeof *pt))) {
        s = pvr_err_set(err, PVR_ENOMEM, "calibration: out of memory");
        goto out;
    }
    k->tf = tf;
    k->base = *base;
    k->base.light[0] = L[0]; /* the frame's light, also on tiles aimed elsewhere */
    k->base.light[1] = L[1];
    k->base.light[2] = L[2];
    k->budget = budget; /* tiled frames: CAL_TILE_MARGIN of it, below */
    k->frame_px = (double)cam->width * cam->height;
    hi[0] = v->dims[0] - 1; hi[1] = v->dims[1] - 1; hi[2] = v->dims[2] - 1;
    if ((s = pvr_brick_create(v, lo, hi, NULL, &k->b, err))) goto out;
    T = plan_whole_or_tile(cam, &cp, pt);
    if (!T) {
        nt = 1;
    } else {
        pvr_camera pc = *cam;
        pvr_render_params prp = k->base;
        double sc = 128.0 / (cam->width > cam->height ? cam->width : cam->height);
        if (sc < 1) {
            pc.width = (int)(cam->width * sc + 0.5) > 0 ? (int)(cam->width * sc + 0.5) : 1;
            pc.height = (int)(cam->height * sc + 0.5) > 0 ? (int)(cam->height * sc + 0.5) : 1;
        }
        if ((s = pvr_camera_update_err(&pc, err))) goto out;
        prp.rate = 1;
        prp.supersample = 1;
        prp.preintegrate = 0;
        prp.ert = 0.99;
        if ((s = pvr_image_create(pc.width, pc.height, &pv))) {
            pvr_err_set(err, s, "calibration: out of memory");
            goto out;
        }
        if ((s = pvr_render_brick(k->b, tf, &pc, &prp, pv, NULL, err))) goto out;
        nt = plan_tiles(pv, cam->width, cam->height, T, cp.tiles, 1, pt, &cov);
        if (nt < 0) {
            s = pvr_err_set(err, PVR_ENOMEM, "calibration: out of memory");
            goto out;
        }
        if (nt == 0) { /* nothing visible: any setting is exact; the cheapest */
            res->rp = k->base;
            res->rp.light[0] = base->light[0];
            res->rp.light[1] = base->light[1];
            res->rp.light[2] = base->light[2];
            res->rp.rate = cal_rates[0];
            res->rp.supersample = 1;
            res->rp.preintegrate = 0;
            res->rp.ert = cal_erts[0];
            res->met = 1;
            res->tile = T;
            res->ref.converged = 1;
            res->seconds = ref_now() - t0;
            s = PVR_OK;
            goto out;
        }
    }
    /* a handful of tiles estimates the frame's error with a sampling error
     * of its own (seen: 10% against other tiles of the same frame), so a
     * tiled calibration must meet a margin below the budget */
    if (T) k->budget = CAL_TILE_MARGIN * budget;
    k->nt = nt;
    k->cams = calloc((size_t)nt, sizeof *k->cams);
    k->w = calloc((size_t)nt, sizeof *k->w);
    k->ref = calloc((size_t)nt, sizeof *k->ref);
    k->img = calloc((size_t)nt, sizeof *k->img);
    rt = calloc((size_t)nt, sizeof *rt);
    if (!k->cams || !k->w || !k->ref || !k->img || !rt) {
        s = pvr_err_set(err, PVR_ENOMEM, "calibration: out of memory");
        goto out;
    }
    for (t = 0; t < nt; t++) {
        size_t n;
        if (T == 0) k->cams[t] = *cam;
        else if ((s = tile_camera(cam, pt[t].r, &k->cams[t]))) {
            pvr_err_set(err, s, "calibration: tile camera");
            goto out;
        }
        k->w[t] = pt[t].w;
        n = (size_t)k->cams[t].width * (size_t)k->cams[t].height;
        if (!(k->ref[t] = malloc(4 * n * sizeof **k->ref)) ||
            pvr_image_create(k->cams[t].width, k->cams[t].height, &k->img[t])) {
            s = pvr_err_set(err, PVR_ENOMEM, "calibration: out of memory");
            goto out;
        }
        rt[t].cam = k->cams[t];
        rt[t].r.x0 = rt[t].r.y0 = 0;
        rt[t].r.x1 = k->cams[t].width;
        rt[t].r.y1 = k->cams[t].height;
        rt[t].wpx = pt[t].w / (double)n;
        rt[t].px = k->ref[t];
    }
    {
        double tr = ref_now(), tol = cp.ref_frac * budget;
        if ((s = ref_ctx_init(&rc, v, tf, &k->base, L, NULL, 0.01 * tol, err))) goto out;
        rc_ok = 1;
        if ((s = ref_converge(&rc, rt, nt, tol, 8, 128, 16, 1, &res->ref, err))) goto out;
        res->ref_seconds = ref_now() - tr;
    }
    if ((s = cal_search(k, cp.max_ss, sel, &met, err))) goto out;
    {
        cal_res *r = &k->tab[sel[0]][sel[1]][sel[2]][sel[3]][sel[4]];
        cal_params(k, sel[0], sel[1], sel[2], sel[3], sel[4], &res->rp);
        res->rp.light[0] = base->light[0]; /* the caller's lighting, as given */
        res->rp.light[1] = base->light[1];
        res->rp.light[2] = base->light[2];
        res->met = met;
        res->rmse = r->rmse;
        res->max_abs = r->max_abs;
        res->cost = r->cost;
    }
    res->tried = k->tried;
    res->ntiles = nt;
    res->tile = T;
    res->coverage = cov;
    res->seconds = ref_now() - t0;
    s = PVR_OK;
out:
    if (rc_ok) ref_ctx_free(&rc);
    if (k) {
        for (t = 0; t < nt; t++) {
            if (k->ref) free(k->ref[t]);
            if (k->img) pvr_image_destroy(k->img[t]);
        }
        free(k->cams);
        free(k->w);
        free(k->ref);
        free(k->img);
        pvr_brick_destroy(k->b);
        free(k);
    }
    free(rt);
    free(pt);
    pvr_image_destroy(pv);
    return s;
}

pvr_status pvr_verify_frame(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam, const pvr_render_params *rp,
                            const pvr_image *frame, double budget, const pvr_calib_params *cpi, pvr_verify_result *res,
                            pvr_err *err)
{
    pvr_calib_params cp;
    plan_tile *pt = NULL;
    ref_tile *rt = NULL;
    ref_ctx rc;
    pvr_status s;
    double t0 = ref_now(), L[3], cov = 1, mse = 0, mx = 0, ss = 0, sw = 0;
    int nt, t, T, rc_ok = 0;
    if (!v || !tf || !cam || !rp || !frame || !res || !(budget > 0) || !isfinite(budget))
        return pvr_err_set(err, PVR_EINVAL, "verify: bad arguments (budget must be > 0)");
    if (frame->width != cam->width || frame->height != cam->height)
        return pvr_err_set(err, PVR_EINVAL, "verify: frame and camera sizes differ");
    if (cpi) cp = *cpi;
    else pvr_calib_params_default(&cp);
    if (cp.tiles < 1 || cp.tile < 0 || !(cp.ref_frac > 0 && cp.ref_frac <= 1))
        return pvr_err_set(err, PVR_EINVAL, "verify: tiles >= 1, tile >= 0, ref_frac in (0, 1]");
    memset(res, 0, sizeof *res);
    if (!(pt = calloc((size_t)cp.tiles, sizeof *pt))) return pvr_err_set(err, PVR_ENOMEM, "verify: out of memory");
    T = plan_whole_or_tile(cam, &cp, pt);
    if (!T) {
        nt = 1;
    } else {
        nt = plan_tiles(frame, cam->width, cam->height, T, cp.tiles, 0, pt, &cov);
        if (nt < 0) {
            free(pt);
            return pvr_err_set(err, PVR_ENOMEM, "verify: out of memory");
        }
    }
    if (!(rt = calloc((size_t)(nt > 0 ? nt : 1), sizeof *rt))) {
        s = pvr_err_set(err, PVR_ENOMEM, "verify: out of memory");
        goto out;
    }
    for (t = 0; t < nt; t++) {
        size_t n = (size_t)(pt[t].r.x1 - pt[t].r.x0) * (size_t)(pt[t].r.y1 - pt[t].r.y0);
        rt[t].cam = *cam;
        rt[t].r = pt[t].r;
        rt[t].wpx = pt[t].w / (double)n;
        if (!(rt[t].px = malloc(4 * n * sizeof *rt[t].px))) {
            s = pvr_err_set(err, PVR_ENOMEM, "verify: out of memory");
            goto out;
        }
    }
    pvr_light_dir(rp, cam, L);
    if ((s = ref_ctx_init(&rc, v, tf, rp, L, NULL, 0.01 * cp.ref_frac * budget, err))) goto out;
    rc_ok = 1;
    if (nt > 0 && (s = ref_converge(&rc, rt, nt, cp.ref_frac * budget, 8, 128, 16, 2, &res->ref, err))) goto out;
    if (nt == 0) res->ref.converged = 1;
    for (t = 0; t < nt; t++) {
        int tw = pt[t].r.x1 - pt[t].r.x0, th = pt[t].r.y1 - pt[t].r.y0, x, y, ch;
        double s2 = 0;
        for (y = 0; y < th; y++)
            for (x = 0; x < tw; x++)
                for (ch = 0; ch < 4; ch++) {
                    double d = (double)frame->px[4 * ((size_t)(y + pt[t].r.y0) * (size_t)frame->width + (size_t)(x + pt[t].r.x0)) + (size_t)ch] -
                               rt[t].px[4 * ((size_t)y * (size_t)tw + (size_t)x) + (size_t)ch];
                    s2 += d * d;
                    if (!(fabs(d) <= mx)) mx = fabs(d);
                }
        mse += pt[t].w * s2 / (4.0 * tw * th);
        ss += pt[t].w * ref_ssim(frame->px + 4 * ((size_t)pt[t].r.y0 * (size_t)frame->width + (size_t)pt[t].r.x0),
                                 4 * (size_t)frame->width, rt[t].px, 4 * (size_t)tw, tw, th);
        sw += pt[t].w;
    }
    res->rmse = sqrt(mse);
    res->max_abs = mx;
    res->ssim = sw > 0 ? ss / sw : 1;
    res->met = res->rmse <= budget;
    res->ntiles = nt;
    res->tile = T;
    res->coverage = cov;
    res->seconds = ref_now() - t0;
    s = PVR_OK;
out:
    if (rc_ok) ref_ctx_free(&rc);
    if (rt)
        for (t = 0; t < nt; t++) free(rt[t].px);
    free(rt);
    free(pt);
    return s;
}

pvr_status pvr_choose_settings(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                               const pvr_render_params *base, double budget, int max_side, pvr_render_params *out,
                               double *err_out, double *time_out, int *met, pvr_err *err)
{
    pvr_calib_result r;
    pvr_status s;
    (void)max_side;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "calibration: no output");
    if ((s = pvr_calibrate(v, tf, cam, base, budget, NULL, &r, err))) return s;
    *out = r.rp;
    if (err_out) *err_out = r.rmse;
    if (time_out) *time_out = r.seconds;
    if (met) *met = r.met;
    return PVR_OK;
}
