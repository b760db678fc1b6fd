/*
 * renderi.h - what the parts of the local ray caster share (not installed).
 *
 * The ray caster is split along its parts:
 *   brick.c         brick storage: voxels in the volume's own type, created
 *                   from a volume, from received voxels or row by row; the
 *                   gouraud preshade; pvr_brick_sample;
 *   emptyspace.c    macrocells, their classification for a TF, which voxels
 *                   a non-empty macrocell reads, footprints;
 *   render_params.c render settings, the baked TF table and the
 *                   pre-integration table;
 *   raycast.c       the ray loop and pvr_render_brick (one file, so the
 *                   per-mode, per-type loops inline their helpers).
 *
 * Storage. A brick keeps its voxels in the volume's type (uint8, int16,
 * uint16 as they are; float32 normalised to the TF's scale, u = (v - r0) /
 * (r1 - r0), NaN for a non-finite voxel), x fastest, over its storage box:
 * the stored box (owned box plus 2 ghost voxels, clamped to the volume)
 * grown by one replicated voxel layer where it touches a volume face. So
 * every sample's central-difference stencil (cell corners -1 .. +2 on each
 * axis) lies in memory at constant offsets from the cell's first corner,
 * with no test; at a face the replicated layer makes v[1] - v[-1] equal
 * the one-sided difference v[1] - v[0], and the face's factor 1/h instead
 * of 1/(2h) finishes it. Integer types reach the TF's scale with one
 * multiply-add after interpolation (u = raw * vscale + voff); gradients
 * are interpolated from the corners' central differences, as the old
 * per-voxel gradient array stored them, but computed on the fly.
 *
 * Layout: plain x-fastest on huge pages, not sub-bricks or Morton order.
 * A sample's 32 stencil voxels are 4 runs of 4 and 8 pairs along x at
 * offsets that are the same for every sample, so a packet reads them with
 * one 32/64-bit gather per run or pair and no address arithmetic per
 * voxel (tiled or Morton addressing needs it per corner). Measured on ML
 * 256^3 float32 -> 256^2, phong, cachegrind with a 2 MiB last level (this
 * machine's L2), volume setup subtracted: 0.23 / 0.24 / 0.34 / 0.37 L2
 * misses and 1.2 / 1.4 / 1.6 / 4.5 L1 misses per sample for rays along x,
 * y, z and a diagonal, so rays in any direction stay in cache; sub-bricks with an apron would cost 1.3 - 1.7x the voxels (16^3 -
 * 32^3 with 1 + 2 apron voxels), which gouraud's 2-byte preshade cannot
 * afford within 3.5 bytes per uint8 voxel.
 */
#ifndef PVR_RENDERI_H
#define PVR_RENDERI_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include "pvri.h"

/* Inlined into each caller even when it has many (the per-mode, per-type
 * loops are made by constant arguments of one routine). */
#if defined(__GNUC__)
#define PVRI_INLINE static inline __attribute__((always_inline))
#else
#define PVRI_INLINE static inline
#endif

/* Macrocell edge in cells: macrocells are aligned to multiples of PVRI_MC
 * in global voxel indices. */
#define PVRI_MC 8
/* Bytes allocated past the last storage voxel: the packet code reads 4
 * bytes where it needs 2 (a pair of uint8 voxels). */
#define PVRI_VOX_PAD 16

struct pvr_brick {
    int gdims[3];
    double spacing[3], origin[3], range[2];
    int lo[3], hi[3];     /* owned box, voxel indices (inclusive) */
    int slo[3], shi[3];   /* stored box, inclusive */
    int plo[3], phi[3];   /* storage box: the stored box plus a replicated layer on volume faces */
    int pd[3];            /* storage dims */
    ptrdiff_t sy, sz;     /* storage strides, voxels */
    size_t nvox;          /* storage voxels */
    pvr_voxel_type type;
    size_t esize;         /* bytes per voxel */
    void *vox;            /* storage voxels (see above) */
    float vscale, voff;   /* u = raw * vscale + voff; 1 and 0 for float32 (stored as u) */
    float gsc[3], gsf[3]; /* gradient factor per axis: vscale / (2 h) inside, vscale / h on a face */
    uint16_t *shade;      /* gouraud: ambient + diffuse per storage voxel, in units of shade_unit */
    float shade_unit;
    double shade_key[7];
    int shade_valid;
    float *pit;           /* pre-integration table, pit_n^2 x (r,g,b,a) premultiplied */
    int pit_n;
    float *pit_key;       /* the 1-D table (4 x (ntab + 1)) it was built from */
    int pit_keyn;
    /* empty-space skipping: macrocells of MC^3 cells, aligned globally */
    int mlo[3], mcd[3];   /* first global macrocell index, macrocell counts */
    float *mc_min, *mc_max; /* normalised value range a cell's samples interpolate */
    unsigned char *mc_empty; /* per cell; PVRI_VOX_PAD bytes of padding after the last */
    float *class_key;     /* the opacity column the classification was made for */
    int class_n, nonempty;
    unsigned class_gen;   /* bumped by every reclassification */
    int nelo[3], nehi[3]; /* voxel box of the non-empty macrocells (owned part) */
};

/* brick.c */
void *pvri_brick_malloc(size_t bytes);
pvr_status pvri_brick_build_shade(pvr_brick *b, const float L[3], double ka, double kd, int only_visible,
                                  uint64_t *shaded);

/* Storage-format boxes, for moving voxels between bricks (lib/balance.c):
 * a new brick of like's volume, type and range owning [lo, hi], its
 * storage unfilled; copies of boxes (inclusive voxel indices, inside the
 * stored boxes involved) in storage format (float32 already normalised),
 * x fastest; then pvri_brick_finish_stored writes the replicated face
 * layers and the macrocells. */
pvr_status pvri_brick_new(const pvr_brick *like, const int lo[3], const int hi[3], pvr_brick **out, pvr_err *err);
size_t pvri_box_voxels(const int lo[3], const int hi[3]);
void pvri_brick_get_box(const pvr_brick *b, const int lo[3], const int hi[3], void *buf);
void pvri_brick_put_box(pvr_brick *b, const int lo[3], const int hi[3], const void *buf);
void pvri_brick_copy_box(const pvr_brick *src, pvr_brick *dst, const int lo[3], const int hi[3]);
pvr_status pvri_brick_finish_stored(pvr_brick *b, pvr_err *err);

/* emptyspace.c */
pvr_status pvri_brick_build_macrocells(pvr_brick *b);
pvr_status pvri_brick_classify(pvr_brick *b, const float *tab, int ntab);
/* Which voxels a non-empty macrocell's samples can read: pvri_visible_row
 * fills rowvis (b->mcd[0] entries) for row (gj, gk): entry i is 1 when a
 * non-empty macrocell of column i reads that row; the row's voxels read
 * are then those of the visible columns' ranges (pvri_macrocell_voxels on
 * axis 0). gj, gk lie in the sampled region, the owned box and one voxel
 * around it. */
void pvri_visible_row(const pvr_brick *b, int gj, int gk, unsigned char *rowvis);
/* The voxels v0 .. v1 on axis a whose values macrocell m (local index) can
 * interpolate: its cells and one voxel around (pre-integrated segment
 * ends); its min/max cover them, and so does the gouraud preshade. */
void pvri_macrocell_voxels(const pvr_brick *b, int a, int m, int *v0, int *v1);
pvr_rect pvri_footprint_of(const pvr_brick *b, const int vlo[3], const int vhi[3], const pvr_camera *cam);

/* render_params.c */
float *pvri_tf_bake(const pvr_tf *tf, const double range[2], int ntab, double r);
pvr_status pvri_brick_build_preint(pvr_brick *b, const float *tab, int ntab, int n);

/* Lambert term of the light: two-sided; a vanishing gradient counts as
 * facing the light (unshaded). Shared by gouraud and phong. */
PVRI_INLINE float pvri_shade_diffuse(float gx, float gy, float gz, const float L[3], float *nx, float *ny, float *nz)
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

/* --- scalar sampling: one routine for the ray loops, pvr_brick_sample and
 * the reference the packet code is tested against ------------------------- */

/* Storage voxel idx as float: the raw value (integer types) or u. */
PVRI_INLINE float pvri_vox(const void *vox, const int type, ptrdiff_t idx)
{
    switch (type) {
    case PVR_UINT8: return (float)((const uint8_t *)vox)[idx];
    case PVR_INT16: return (float)((const int16_t *)vox)[idx];
    case PVR_UINT16: return (float)((const uint16_t *)vox)[idx];
    default: return ((const float *)vox)[idx];
    }
}

PVRI_INLINE float pvri_lerp(float a, float b, float f) { return a + f * (b - a); }

/* Storage index of voxel (i, j, k) (global indices). */
PVRI_INLINE ptrdiff_t pvri_vidx(const pvr_brick *b, int i, int j, int k)
{
    return (ptrdiff_t)(i - b->plo[0]) + b->sy * (ptrdiff_t)(j - b->plo[1]) + b->sz * (ptrdiff_t)(k - b->plo[2]);
}

/* The normalised value u at fractions (fx, fy, fz) of the cell whose first
 * corner is storage voxel base: x, then y, then z. */
PVRI_INLINE float pvri_value(const void *vox, const int type, ptrdiff_t base, ptrdiff_t sy, ptrdiff_t sz, float vscale,
                               float voff, float fx, float fy, float fz)
{
    float c00 = pvri_lerp(pvri_vox(vox, type, base), pvri_vox(vox, type, base + 1), fx);
    float c10 = pvri_lerp(pvri_vox(vox, type, base + sy), pvri_vox(vox, type, base + sy + 1), fx);
    float c01 = pvri_lerp(pvri_vox(vox, type, base + sz), pvri_vox(vox, type, base + sz + 1), fx);
    float c11 = pvri_lerp(pvri_vox(vox, type, base + sy + sz), pvri_vox(vox, type, base + sy + sz + 1), fx);
    float r = pvri_lerp(pvri_lerp(c00, c10, fy), pvri_lerp(c01, c11, fy), fz);
    return type == PVR_FLOAT32 ? r : r * vscale + voff;
}

/*
 * The interpolated central-difference gradient (u per world unit) at the
 * same point. s[a][c] is the factor of corner c (0: the cell's first
 * corner, 1: the next) on axis a: gsc inside the volume, gsf on a face.
 * Per axis the differences are interpolated over the other two axes first,
 * scaled, then interpolated along the axis itself (2 products per axis, not
 * 8), so a face's one-sided factor applies to its corner only.
 */
PVRI_INLINE void pvri_gradient(const void *vox, const int type, ptrdiff_t base, ptrdiff_t sy, ptrdiff_t sz,
                                 float fx, float fy, float fz, const float s[3][2], float g[3])
{
#define PVRI_V(o) pvri_vox(vox, type, base + (o))
    float e[2];
    int c;
    for (c = 0; c < 2; c++) { /* x: at corner x = c */
        ptrdiff_t o = c;
        float d00 = PVRI_V(o + 1) - PVRI_V(o - 1), d10 = PVRI_V(o + sy + 1) - PVRI_V(o + sy - 1);
        float d01 = PVRI_V(o + sz + 1) - PVRI_V(o + sz - 1), d11 = PVRI_V(o + sy + sz + 1) - PVRI_V(o + sy + sz - 1);
        e[c] = s[0][c] * pvri_lerp(pvri_lerp(d00, d10, fy), pvri_lerp(d01, d11, fy), fz);
    }
    g[0] = pvri_lerp(e[0], e[1], fx);
    for (c = 0; c < 2; c++) { /* y */
        ptrdiff_t o = c * sy;
        float d00 = PVRI_V(o + sy) - PVRI_V(o - sy), d10 = PVRI_V(o + 1 + sy) - PVRI_V(o + 1 - sy);
        float d01 = PVRI_V(o + sz + sy) - PVRI_V(o + sz - sy), d11 = PVRI_V(o + 1 + sz + sy) - PVRI_V(o + 1 + sz - sy);
        e[c] = s[1][c] * pvri_lerp(pvri_lerp(d00, d10, fx), pvri_lerp(d01, d11, fx), fz);
    }
    g[1] = pvri_lerp(e[0], e[1], fy);
    for (c = 0; c < 2; c++) { /* z */
        ptrdiff_t o = c * sz;
        float d00 = PVRI_V(o + sz) - PVRI_V(o - sz), d10 = PVRI_V(o + 1 + sz) - PVRI_V(o + 1 - sz);
        float d01 = PVRI_V(o + sy + sz) - PVRI_V(o + sy - sz), d11 = PVRI_V(o + 1 + sy + sz) - PVRI_V(o + 1 + sy - sz);
        e[c] = s[2][c] * pvri_lerp(pvri_lerp(d00, d10, fx), pvri_lerp(d01, d11, fx), fy);
    }
    g[2] = pvri_lerp(e[0], e[1], fz);
#undef PVRI_V
}

/* The gradient factors of cell c (global index of its first corner) on axis
 * a: corner c and c + 1, one-sided on the volume's faces. */
static inline void pvri_grad_factors(const pvr_brick *b, int a, int c, float s[2])
{
    s[0] = c == 0 ? b->gsf[a] : b->gsc[a];
    s[1] = c + 1 == b->gdims[a] - 1 ? b->gsf[a] : b->gsc[a];
}

/* Gouraud's preshade of one voxel: ambient + diffuse from its central-
 * difference gradient (s: the axis factors, one-sided on faces through the
 * replicated layer), normalised, a vanishing or non-finite gradient
 * counting as facing the light; quantised to shade units (qs per unit of
 * shade, rounded, at most 65535). */
PVRI_INLINE uint16_t pvri_shade_voxel(const void *vox, const int type, ptrdiff_t idx, ptrdiff_t sy, ptrdiff_t sz,
                                        const float s[3], const float L[3], float ka, float kd, float qs)
{
    float g[3], nx, ny, nz, sh;
    g[0] = (pvri_vox(vox, type, idx + 1) - pvri_vox(vox, type, idx - 1)) * s[0];
    g[1] = (pvri_vox(vox, type, idx + sy) - pvri_vox(vox, type, idx - sy)) * s[1];
    g[2] = (pvri_vox(vox, type, idx + sz) - pvri_vox(vox, type, idx - sz)) * s[2];
    if (!(g[0] == g[0] && g[1] == g[1] && g[2] == g[2])) g[0] = g[1] = g[2] = 0;
    sh = (ka + kd * pvri_shade_diffuse(g[0], g[1], g[2], L, &nx, &ny, &nz)) * qs + 0.5f;
    return sh < 65535.0f ? (uint16_t)sh : (uint16_t)65535;
}

/* The preshaded value at the same point (gouraud), in shade units. */
PVRI_INLINE float pvri_shade_at(const uint16_t *sh, ptrdiff_t base, ptrdiff_t sy, ptrdiff_t sz, float fx, float fy,
                                  float fz)
{
    float c00 = pvri_lerp((float)sh[base], (float)sh[base + 1], fx);
    float c10 = pvri_lerp((float)sh[base + sy], (float)sh[base + sy + 1], fx);
    float c01 = pvri_lerp((float)sh[base + sz], (float)sh[base + sz + 1], fx);
    float c11 = pvri_lerp((float)sh[base + sy + sz], (float)sh[base + sy + sz + 1], fx);
    return pvri_lerp(pvri_lerp(c00, c10, fy), pvri_lerp(c01, c11, fy), fz);
}

#endif
