/*
 * renderi.h - what the parts of the local ray caster share (not installed).
 *
 * The ray caster is split along its parts:
 *   brick.c         brick storage: creation from a volume or from received
 *                   voxels, the per-mode caches (gradients for phong,
 *                   preshaded voxels for gouraud), pvr_brick_sample;
 *   emptyspace.c    macrocells, their classification for a TF, which voxels
 *                   a non-empty macrocell reads, footprints;
 *   render_params.c render settings, the baked TF table and the
 *                   pre-integration table;
 *   raycast.c       the ray loop and pvr_render_brick (one file, so the
 *                   per-mode loops inline their helpers).
 */
#ifndef PVR_RENDERI_H
#define PVR_RENDERI_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include "pvri.h"

/* Macrocell edge in cells: macrocells are aligned to multiples of PVRI_MC
 * in global voxel indices. */
#define PVRI_MC 8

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

/* brick.c */
void *pvri_brick_malloc(size_t bytes);
int pvri_brick_sampled(const pvr_brick *b, int i, int j, int k);
pvr_status pvri_brick_build_grad4(pvr_brick *b);
pvr_status pvri_brick_build_shade2(pvr_brick *b, const float L[3], double ka, double kd, int only_visible,
                                   uint64_t *shaded);

/* emptyspace.c */
pvr_status pvri_brick_build_macrocells(pvr_brick *b);
pvr_status pvri_brick_classify(pvr_brick *b, const float *tab, int ntab);
pvr_status pvri_brick_build_vis(pvr_brick *b, int only_visible);
pvr_rect pvri_footprint_of(const pvr_brick *b, const int vlo[3], const int vhi[3], const pvr_camera *cam);

/* render_params.c */
float *pvri_tf_bake(const pvr_tf *tf, const double range[2], int ntab, double r);
pvr_status pvri_brick_build_preint(pvr_brick *b, const float *tab, int ntab, int n);

/* Lambert term of the headlight: two-sided; a vanishing gradient counts as
 * facing the light (unshaded). Shared by gouraud and phong. */
static inline float pvri_shade_diffuse(float gx, float gy, float gz, const float L[3], float *nx, float *ny, float *nz)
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

/* Trilinear interpolation of n interleaved channels at local cell base
 * with fractions (fx, fy, fz); sy, sz are voxel strides. One routine for
 * the ray loop and pvr_brick_sample, so tests check what rendering uses. */
static inline void pvri_trilerp(const float *vol, const int n, ptrdiff_t base, ptrdiff_t sy, ptrdiff_t sz, float fx,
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

#endif
