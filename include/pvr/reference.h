/*
 * pvr/reference.h - the accuracy model: a reference renderer and error
 * metrics (ARCHITECTURE.md, "Accuracy model").
 *
 * The reference renders the same scene model in double precision with a
 * fine step (rate >= 16 samples per voxel), midpoint sampling from where
 * each ray enters the volume, the TF evaluated exactly (no table), exact
 * opacity correction, no early termination, ss x ss rays per pixel on the
 * renderer's pattern, one process. The scalar field is either the volume
 * (trilinear interpolation, trilinearly interpolated central-difference
 * gradients: the renderer's model) or an analytic function of world
 * position (e.g. pvr_marschner_lobb) sampled along each ray, with its
 * gradient by central differences of width 1e-4 voxels.
 *
 * Shading follows rp->shading with the renderer's lighting model:
 * phong (Blinn-Phong, headlight), none; gouraud is rendered as phong
 * without specular evaluated per sample (what preshading approximates).
 *
 * Thread safety: uses OpenMP threads; reentrant.
 */
#ifndef PVR_REFERENCE_H
#define PVR_REFERENCE_H

#include "status.h"
#include "volume.h"
#include "tf.h"
#include "camera.h"
#include "image.h"
#include "render.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef double (*pvr_field_fn)(double x, double y, double z);

typedef struct pvr_reference_params {
    int rate;          /* samples per voxel (smallest spacing), >= 1; default 16 */
    int supersample;   /* ss x ss rays per pixel, default 2 */
    pvr_field_fn field;/* NULL: the volume's voxels; else an analytic field in world units */
} pvr_reference_params;

void pvr_reference_params_default(pvr_reference_params *p);

/* Renders the reference into out (the camera's size). The TF's value range
 * is the volume's (pvr_volume_range), also for an analytic field. */
pvr_status pvr_render_reference(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                                const pvr_render_params *rp, const pvr_reference_params *ref,
                                pvr_image *out, pvr_err *err);

typedef struct pvr_image_error {
    double rmse;     /* over all pixels and the 4 channels */
    double max_abs;
    double psnr;     /* 20 log10(1 / rmse), dB; INFINITY when equal */
} pvr_image_error;

/* Error of img against ref (same size; PVR_EINVAL otherwise). */
pvr_status pvr_image_compare(const pvr_image *img, const pvr_image *ref, pvr_image_error *e);

/*
 * Error-budget calibration: renders the scene at low resolution (the
 * camera scaled so its longer side is at most max_side pixels) once as the
 * reference (rate 16, 2 x 2 rays, the volume model) and once per candidate
 * setting — rate 0.5, 1, 2, 4, 8 x pre-integration off/on x supersampling
 * 1, 2 x early termination 0.99/off, with base's shading and lighting —
 * timing each (median of 3 after a warm-up), cheapest expected cost first
 * and stopping once the rest cannot be faster than the best found (2x
 * margin on the expected cost), and picks the fastest whose RMSE is at
 * most budget. When none is, the most accurate one is chosen
 * and *met is 0. out receives base with the chosen rate, preintegrate,
 * supersample and ert; *err_out the calibration RMSE, *time_out its time.
 */
pvr_status pvr_choose_settings(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                               const pvr_render_params *base, double budget, int max_side,
                               pvr_render_params *out, double *err_out, double *time_out, int *met,
                               pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
