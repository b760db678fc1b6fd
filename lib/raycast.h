/*
 * raycast.h - the per-ray parts of the ray loop shared by the scalar loop
 * (raycast.c) and the ray packets (raycast_simd.c), not installed: the
 * context of one render, the sample range a brick owns along a ray, the
 * skip over an empty macrocell, the TF lookup. The packet code calls the
 * same routines per lane (span, skip) or mirrors them operation for
 * operation (positions, interpolation, lookup, shading), so each path
 * takes the same samples and computes the same values.
 */
#ifndef PVR_RAYCAST_H
#define PVR_RAYCAST_H

#include "renderi.h"

/* x^n by squaring for a whole-number exponent (the usual shininess); the
 * general case goes through powf. */
PVRI_INLINE float spec_pow(float x, float n, int ni)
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
    int type;              /* the brick's voxel type */
    const void *vox;       /* its storage */
    ptrdiff_t sy, sz;      /* storage strides in voxels */
    int plo[3];            /* storage box origin (global voxel index) */
    float vscale, voff;    /* u = raw * vscale + voff (not for float32) */
    float gsc[3], gsf[3];  /* gradient factors inside / on a face */
    int last[3];           /* the volume's last voxel index, N-1 */
    const uint16_t *shade; /* gouraud: preshaded voxels */
    float shade_unit;
    double vlo[3], vhi[3]; /* volume box in index space: 0 .. N-1 */
    double blo[3], bhi[3]; /* owned box */
    int closed[3];         /* owned box's upper face is the volume's */
    int cmax[3];           /* largest cell index: N-2 */
    const unsigned char *mc_empty; /* NULL: no empty-space skipping */
    const float *pit;      /* pre-integration table (NULL: off) */
    int pin;               /* its entries per axis */
    int mlo[3], mcd[3];
} ray_ctx;

static inline int ray_owned(const ray_ctx *c, const double p[3])
{
    int a;
    for (a = 0; a < 3; a++) {
        if (!(p[a] >= c->blo[a])) return 0;
        if (c->closed[a] ? !(p[a] <= c->bhi[a]) : !(p[a] < c->bhi[a])) return 0;
    }
    return 1;
}

/* Ray-box slab intersection in index space; returns 0 on a miss. */
static inline int ray_slab(const double po[3], const double pd[3], const double lo[3], const double hi[3], double *t0,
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

PVRI_INLINE void sample_pos(const double po[3], const double pd[3], double te, double dt, long k, double p[3])
{
    double t = te + ((double)k + 0.5) * dt;
    p[0] = po[0] + t * pd[0];
    p[1] = po[1] + t * pd[1];
    p[2] = po[2] + t * pd[2];
}

PVRI_INLINE void tf_lookup(const ray_ctx *c, float u, float out[4])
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
 * k0..k1, the lattice moved along the ray by shift steps (jitter: the
 * ray's pvr_jitter_offset - 1/2, so sample k lies at t_entry + (k + j) dt,
 * inside the k-th step; 0 without, leaving te untouched). A slab on a slightly grown box finds the range, then the exact
 * ownership test trims both ends, so rounding never double-counts a sample.
 * Returns 0 when the brick takes no sample of this ray.
 */
static inline int ray_span(const ray_ctx *c, const double org[3], const double dir[3], double shift, double po[3],
                           double pd[3], double *te_out, long *k0_out, long *k1_out)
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
    if (shift != 0) te += shift * c->dt; /* jitter: the lattice moves along the ray */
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

/* --- ray packets (raycast_simd.c) ------------------------------------------ */

/* The paths a render can take: one ray at a time in C, or packets of 4
 * (SSE2) or 8 (AVX2; AVX512: phong's 8 lanes with AVX-512VL's 32
 * registers, AVX2's loops otherwise) rays. */
enum { PVRI_SIMD_SCALAR = 0, PVRI_SIMD_SSE2 = 1, PVRI_SIMD_AVX2 = 2, PVRI_SIMD_AVX512 = 3 };

/* The path for this process: the best the CPU has (__builtin_cpu_supports),
 * or PVR_SIMD=scalar|sse2|avx2|avx512 from the environment, lowered to what
 * the CPU has. */
int pvri_simd_path(void);
const char *pvri_simd_name(int path);

/* Rays to cast: origins and directions (3 doubles each) in, premultiplied
 * (r, g, b, a) per ray out, in the order given. */
typedef struct pvri_rays {
    const double *org, *dir;
    const double *jit; /* per ray: the lattice shift in steps, pvr_jitter_offset - 1/2 (NULL: none) */
    float *out;
    int n;
} pvri_rays;

/*
 * Casts the rays in packets on path (not scalar) for point sampling in
 * shading mode `mode`, adding to the counters exactly what cast_ray would
 * for each ray: every lane takes the same samples (lattice, ownership,
 * skips, termination) and computes each with the same float operations in
 * the same order, so the pixels equal the scalar ones. Returns 0 when the
 * path cannot serve this brick (the caller then casts the rays one by one):
 * storage of 2^31 bytes or more, whose byte offsets do not fit the 32-bit
 * gather indices.
 */
int pvri_cast_packets(int path, const ray_ctx *c, int mode, const pvri_rays *r, uint64_t *nsamp, uint64_t *nterm,
                      uint64_t *nskip);

/*
 * Preshades n voxels of a row, storage indices idx .. idx + n - 1, all with
 * the same axis factors s (none on an x face), into shade: as
 * pvri_shade_voxel does one by one, 8 at a time with AVX2.
 */
void pvri_shade_run(int path, const void *vox, int type, ptrdiff_t idx, int n, ptrdiff_t sy, ptrdiff_t sz,
                    const float s[3], const float L[3], float ka, float kd, float qs, uint16_t *shade);

#endif
