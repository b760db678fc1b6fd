/*
 * pvr/render.h - the local ray caster: bricks, render settings, counters.
 *
 * A brick is the part of a volume one process renders: an owned box of the
 * global sample domain plus ghost voxels (2 on each side, clamped to the
 * volume) so that trilinear samples and central-difference gradients inside
 * the owned box, and half a step beyond it (pre-integrated segment ends),
 * equal those of the whole volume. The whole volume is the
 * one-brick case.
 *
 * Empty space: each brick keeps the min and max value of every macrocell
 * (8^3 cells, aligned to multiples of 8 in global voxel indices). When the
 * transfer function changes, a macrocell is classified empty when every TF
 * table entry its value range can reach (one entry of slack on each side)
 * has zero opacity; such a cell can contribute nothing, so rays step over
 * it without sampling and the image is unchanged (invariant 5).
 *
 * Sample lattice (ARCHITECTURE.md invariant 3): along a ray entering the
 * whole volume's box at t_entry, sample k lies at t_entry + (k + 0.5) * dt.
 * A brick takes exactly the samples whose index-space position p lies in
 * its owned region: lo <= p < hi on each axis, where hi is closed (p <= hi)
 * on the volume's last voxel plane. So any set of bricks that tiles the
 * volume takes every sample exactly once, and compositing the brick images
 * front to back reproduces the one-brick image up to float rounding.
 *
 * Ownership: bricks are created and destroyed by the caller.
 * Thread safety: pvr_render_brick uses OpenMP threads internally; one brick
 * must not be rendered by two calls at once (it keeps per-frame caches).
 */
#ifndef PVR_RENDER_H
#define PVR_RENDER_H

#include <stdint.h>
#include "status.h"
#include "volume.h"
#include "tf.h"
#include "camera.h"
#include "image.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum pvr_shading {
    PVR_SHADE_NONE = 0,    /* colour and opacity from the TF only */
    PVR_SHADE_GOURAUD = 1, /* preshaded voxels: (value, shade) interpolated; no specular */
    PVR_SHADE_PHONG = 2    /* (value, gradient) interpolated; Blinn-Phong per sample */
} pvr_shading;

const char *pvr_shading_name(pvr_shading s);
pvr_status pvr_shading_parse(const char *name, pvr_shading *out);

typedef struct pvr_render_params {
    double rate;          /* samples per voxel (of the smallest spacing), > 0; default 1 */
    int supersample;      /* k: k x k rays per pixel, >= 1; default 1 */
    double ert;           /* stop a ray once its opacity reaches this; >= 1 = off; default 0.99 */
    pvr_shading shading;  /* default PVR_SHADE_PHONG */
    double ambient, diffuse, specular, shininess; /* 0.2, 0.7, 0.3, 32 */
    int threads;          /* OpenMP threads, 0 = all cores */
    int tile;             /* tile edge in pixels, default 16 */
    int tf_table_size;    /* TF table entries, default 4096 */
    int skip_empty;       /* 1 (default): skip macrocells the TF makes transparent,
                             shrink footprints to non-empty cells, and render
                             nothing for an empty brick; 0: plain path */
    int preintegrate;     /* 1: pre-integrated TF (Engel et al. 2001), see below; default 0 */
    int preint_size;      /* entries per axis of the pre-integration table, default 128 */
    double light[3];      /* direction toward a light fixed in the world; (0,0,0), the
                             default, is a headlight (toward the eye). With a fixed light
                             gouraud preshades once, not per view. */
    int jitter;           /* 1: each ray's sample k lies at t_entry + (k + j) dt, anywhere in
                             its step, j = pvr_jitter_offset of its pixel and supersample (the
                             same in every brick, so images stay p-invariant): the rings of
                             coarse steps become fine noise; 0 (default): midpoints, j = 1/2 */
} pvr_render_params;

/*
 * The lattice offset of a jittered ray: a fixed hash of pixel (x, y) and
 * supersample index s (sy * k + sx for k x k supersampling), in [0, 1)
 * (multiples of 2^-24). With jitter, sample k of the ray lies at
 * t_entry + (k + pvr_jitter_offset(x, y, s)) * dt (a pre-integrated
 * segment spans half a step either side of it); it depends on nothing
 * else (not the rank, brick, thread or SIMD path).
 */
double pvr_jitter_offset(int x, int y, int s);

/* The unit direction toward the light for a camera (headlight or fixed). */
void pvr_light_dir(const pvr_render_params *rp, const pvr_camera *cam, double L[3]);

/*
 * Pre-integration. Sample k then stands for the segment between the lattice
 * points t_entry + k dt and t_entry + (k+1) dt (its midpoint is the usual
 * sample, so ownership and p-invariance are unchanged). The scalar is taken
 * as linear along the segment between its two end values, and a 2-D table
 * over (front value, back value) holds the segment's colour and opacity,
 * integrated with attenuation inside the segment (up to 32 sub-steps per
 * entry), so coarse steps keep the accuracy of fine ones for the
 * classification. Shading is evaluated once per segment from the average
 * of its ends (gouraud: the preshaded values; phong: the gradients) and
 * scales the segment's emission; phong adds its specular term weighted by
 * the segment's opacity. For shading none the model is exact up to the
 * linear-scalar assumption. The segment ends stay within one ghost voxel
 * of the owned box only for rate >= 0.5, which pvr_render_params_check
 * enforces.
 */

/* Fills the defaults listed above. */
void pvr_render_params_default(pvr_render_params *rp);
/* PVR_EINVAL naming the bad field (rate <= 0, ...) via err. */
pvr_status pvr_render_params_check(const pvr_render_params *rp, pvr_err *err);

typedef struct pvr_counters {
    uint64_t rays;            /* rays cast (primary rays, supersamples included) */
    uint64_t samples;         /* samples taken (TF lookups) */
    uint64_t rays_terminated; /* rays stopped by early termination */
    uint64_t pixels_active;   /* pixels in the footprint rectangle */
    uint64_t cells_skipped;   /* macrocells a ray crossed without sampling (empty) */
    uint64_t voxels_shaded;   /* voxels preshaded (gouraud) */
} pvr_counters;

typedef struct pvr_brick pvr_brick;

/*
 * Makes the brick owning the index box [lo, hi] of volume v (lo < hi,
 * 0 <= lo, hi <= dims-1, integers, on each axis), copying the owned voxels
 * plus the ghosts out of v. The brick keeps them in v's voxel type (float32
 * normalised to the range); v may be destroyed afterwards. range is the
 * global value range (NULL: v's).
 */
pvr_status pvr_brick_create(const pvr_volume *v, const int lo[3], const int hi[3],
                            const double range[2], pvr_brick **out, pvr_err *err);

/*
 * Makes a brick from voxels received from elsewhere (the distributed case):
 * gdims/spacing/origin/range describe the whole volume; lo/hi the owned box;
 * slo/shi the stored box (inclusive voxel indices, ghosts included, which
 * must equal pvr_brick_stored_box(lo, hi, gdims)); data holds the stored
 * box's voxels as float32 in data units, x fastest. The data is copied and
 * the brick is a float32 one.
 */
pvr_status pvr_brick_create_from(const int gdims[3], const double spacing[3],
                                 const double origin[3], const double range[2],
                                 const int lo[3], const int hi[3],
                                 const float *data, pvr_brick **out, pvr_err *err);
/* The same for voxels of any type (host byte order): the brick keeps that
 * type, at its size per voxel. */
pvr_status pvr_brick_create_from_typed(const int gdims[3], const double spacing[3],
                                       const double origin[3], const double range[2],
                                       const int lo[3], const int hi[3], pvr_voxel_type type,
                                       const void *data, pvr_brick **out, pvr_err *err);
/*
 * The same, the stored box read row by row into the brick's own memory (no
 * second copy of the data): fill(user, y, z, dst) writes the row of the
 * stored box at global y, z (x from slo[0] to shi[0], type's voxels, host
 * byte order) to dst and returns PVR_OK, or an error that aborts the
 * creation. Rows come in order, z outer, y inner, each exactly once, so a
 * reader may pread them from a file in sequence.
 */
typedef pvr_status (*pvr_brick_row_fn)(void *user, int y, int z, void *dst);
pvr_status pvr_brick_create_from_rows(const int gdims[3], const double spacing[3],
                                      const double origin[3], const double range[2],
                                      const int lo[3], const int hi[3], pvr_voxel_type type,
                                      pvr_brick_row_fn fill, void *user, pvr_brick **out,
                                      pvr_err *err);
/* The stored box (inclusive voxel indices) for an owned box: lo-2 .. hi+2
 * clamped to the volume. */
void pvr_brick_stored_box(const int lo[3], const int hi[3], const int gdims[3],
                          int slo[3], int shi[3]);
void pvr_brick_destroy(pvr_brick *b);
void pvr_brick_owned(const pvr_brick *b, int lo[3], int hi[3]);
/* The voxel type the brick stores (PVR_FLOAT32 for NULL). */
pvr_voxel_type pvr_brick_type(const pvr_brick *b);
/* Bytes the brick holds now: its voxels, the gouraud preshade once built,
 * macrocells and tables (0 for NULL). */
size_t pvr_brick_bytes(const pvr_brick *b);
/* World-space box of the whole volume and of the brick's owned region. */
void pvr_brick_world_box(const pvr_brick *b, double lo[3], double hi[3]);
void pvr_brick_volume_box(const pvr_brick *b, double lo[3], double hi[3]);

/*
 * The brick's footprint: the pixel rectangle that holds every pixel whose
 * ray (any supersample) meets the owned box. Conservative by one pixel.
 */
pvr_rect pvr_brick_footprint(const pvr_brick *b, const pvr_camera *cam);

/*
 * Ray casts the brick into img (cleared first, same size as the camera),
 * inside its footprint; img's active rectangle is set to the footprint.
 * Counters are added to *cnt when cnt is not NULL.
 */
pvr_status pvr_render_brick(pvr_brick *b, const pvr_tf *tf, const pvr_camera *cam,
                            const pvr_render_params *rp, pvr_image *img,
                            pvr_counters *cnt, pvr_err *err);

/*
 * The brick's cost for empty-space skipping, per macrocell, for a k-d split
 * that balances work rather than voxels. Macrocells are 8^3 cells aligned
 * to multiples of 8 in global voxel indices; the brick's grid starts at
 * macrocell mlo and holds mcd of them per axis (those with cells in its
 * owned box). pvr_brick_nonempty_cells classifies them for tf with rp's
 * table size and rate exactly as pvr_render_brick does (the classification
 * is cached and shared with it), writes 1 per non-empty macrocell to
 * nonempty (mcd[0] * mcd[1] * mcd[2] bytes, x fastest; may be NULL) and
 * their number to *count (may be NULL). A non-empty macrocell is one some
 * ray may take samples in; an empty one costs a ray a skip.
 */
void pvr_brick_macrocell_grid(const pvr_brick *b, int mlo[3], int mcd[3]);
pvr_status pvr_brick_nonempty_cells(pvr_brick *b, const pvr_tf *tf, const pvr_render_params *rp,
                                    unsigned char *nonempty, uint64_t *count, pvr_err *err);

/*
 * Samples the brick at index-space position p (inside its owned region,
 * else PVR_ERANGE) exactly as the ray caster does: the value trilinearly
 * interpolated (in data units) and, when grad is not NULL, the trilinearly
 * interpolated central-difference gradient (data units per world unit).
 */
pvr_status pvr_brick_sample(pvr_brick *b, const double p[3], double *value, double grad[3]);

/* The instruction set pvr_render_brick casts point-sampled rays with, in
 * packets: "avx512" (8 rays, AVX-512VL's 32 registers), "avx2" (8 rays),
 * "sse2" (4) or "scalar" (one at a time; also pre-integration, always).
 * The best the CPU has, or a lower one named by the environment variable
 * PVR_SIMD=scalar|sse2|avx2|avx512; every path gives the same image and
 * counters. */
const char *pvr_render_simd(void);

/* Opacity correction a' = 1 - (1 - a)^r for step ratio r = dt/dt_ref,
 * computed as -expm1(r * log1p(-a)): accurate for tiny a and r, exact at
 * a = 0 and a = 1. */
double pvr_opacity_correct(double a, double r);

#ifdef __cplusplus
}
#endif
#endif
