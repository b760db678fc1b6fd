/*
 * pvr/reference.h - the accuracy model: a reference renderer and error
 * metrics (ARCHITECTURE.md, "Accuracy model").
 *
 * The reference renders the same scene model in double precision with a
 * fine step (rate >= 16 samples per voxel), midpoint sampling from where
 * each ray enters the volume, the TF evaluated exactly (no table), exact
 * opacity correction, no early termination (unless stop_T is set), ss x ss
 * rays per pixel on the renderer's pattern or jittered, one process. The scalar field is either the volume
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
    int supersample;   /* ss x ss rays per pixel, 1..64; default 2 */
    pvr_field_fn field;/* NULL: the volume's voxels; else an analytic field in world units */
    int jitter;        /* 0 (default): the renderer's pattern ((s + 0.5) / ss); 1: stratified
                          and jittered, one point per cell at an offset hashed from the pixel,
                          the cell and seed; such a point is never on any renderer pattern
                          (its offsets are odd multiples of 2^-33, a renderer's of 1/(2 ss)) */
    unsigned seed;     /* the jitter's seed */
    double stop_T;     /* a ray stops once its transmittance is below this (0, the default:
                          never); what it leaves out is at most stop_T per channel */
} pvr_reference_params;

void pvr_reference_params_default(pvr_reference_params *p);

/* Renders the reference into out (the camera's size). The TF's value range
 * is the volume's (pvr_volume_range), also for an analytic field.
 * rp->jitter is ignored: the reference samples at its own fine rate (and
 * ref->jitter jitters its rays), it does not imitate the renderer's
 * lattice. Empty
 * space (8^3 cells whose value range the TF maps to opacity 0) is stepped
 * over: it contributes nothing, so the image is the same. */
pvr_status pvr_render_reference(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                                const pvr_render_params *rp, const pvr_reference_params *ref,
                                pvr_image *out, pvr_err *err);

/*
 * A reference that knows its own error. It is refined in two stages, each
 * until two successive refinements differ (RMSE over the pixels rendered,
 * 4 channels, each pixel weighted alike) by less than tol / sqrt(2):
 *   1. samples per voxel: rate0, 2 rate0, 4 rate0 ... (up to max_rate), on
 *      2 x 2 stratified jittered rays per pixel (the same rays for each);
 *   2. the pixel's integral at that rate, by adaptive subdivision: the
 *      pixel is cut into 4 x 4 cells, each with one jittered ray; a cell
 *      whose rays (its 2 x 2 children's, below the pixel) differ, in some
 *      channel, by more than a threshold divided by the cell's area (the
 *      pixel's is 1) is cut into 2 x 2 (keeping its ray for the child it
 *      falls in), down to cells of 1/512 pixel. Level k uses threshold
 *      0.5 / 2^k (k = 0 .. max_levels-1); the levels nest.
 * estimate = sqrt(d_rate^2 + d_rays^2), both last differences: the error
 * of the coarser of each last pair, so an over-estimate of the error of
 * the image returned (the finer). Rays stop at transmittance 0.01 tol.
 * With field set, the truth is the analytic field (no voxel model).
 * No ray shares a position with any the renderer casts (jittered points
 * are odd multiples of 2^-33 pixel apart from a cell corner, the
 * renderer's (s + 0.5) / ss), nor a sample along it (midpoints of a step
 * 2^k finer than the renderer's power-of-two rates).
 */
typedef struct pvr_converge_params {
    double tol;        /* > 0, required */
    pvr_field_fn field;/* as pvr_reference_params.field */
    int rate0;         /* default 8 */
    int max_rate;      /* default 128 */
    int max_levels;    /* subdivision levels tried, 2..16, default 16 */
    pvr_rect rect;     /* pixels of the camera to render; empty (default): all */
    unsigned seed;     /* default 1 */
} pvr_converge_params;

void pvr_converge_params_default(pvr_converge_params *p, double tol);

typedef struct pvr_reference_report {
    double estimate;   /* sqrt(d_rate^2 + d_rays^2) */
    double d_rate;     /* last difference between two rates */
    double d_rays;     /* last difference between two subdivision levels */
    int rate;          /* samples per voxel of the image returned */
    int level;         /* subdivision level of the image returned */
    int rays;          /* finest cells per pixel side reached (4 x 2^depth) */
    double mean_rays;  /* rays cast per pixel, both stages, averaged */
    int converged;     /* both stages met tol before their limits */
} pvr_reference_report;

/* Renders the converged reference of the camera's pixels in cp->rect into
 * out (camera size; the other pixels are cleared). */
pvr_status pvr_render_reference_converged(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                                          const pvr_render_params *rp, const pvr_converge_params *cp,
                                          pvr_image *out, pvr_reference_report *rep, pvr_err *err);

typedef struct pvr_image_error {
    double rmse;     /* over all pixels and the 4 channels */
    double max_abs;
    double psnr;     /* 20 log10(1 / rmse), dB; INFINITY when equal */
} pvr_image_error;

/* Error of img against ref (same size; PVR_EINVAL otherwise). */
pvr_status pvr_image_compare(const pvr_image *img, const pvr_image *ref, pvr_image_error *e);

/* Mean SSIM (Wang et al. 2004: 11 x 11 Gaussian window, sigma 1.5,
 * C1 = 0.01^2, C2 = 0.03^2, values in [0, 1]) over the 4 channels and the
 * windows inside rect (empty: the whole image; a side below 11 shrinks the
 * window to it). 1 for equal images. NAN on a size mismatch. */
double pvr_image_ssim(const pvr_image *img, const pvr_image *ref, pvr_rect rect);

/*
 * Error-budget calibration at the camera's own resolution.
 *
 * Where: frames of at most full_max pixels are calibrated whole, on the
 * camera itself. Larger frames on `tiles` tiles of `tile` x `tile` pixels:
 * a preview (at most 128 pixels a side, rate 1) rates every tile of the
 * frame by its content (opacity, dilated by a preview pixel) and activity
 * (colour and opacity differences); content tiles are sorted by activity
 * and cut into `tiles` strata of equal count, and each stratum is
 * represented by its most active tile (so the estimate leans high), which
 * stands for all the stratum's pixels. Empty tiles count as error 0. A
 * tile is rendered by a camera aimed at its centre with the frame's pixel
 * density there (orthographic: exactly the frame's pixels) and the frame's
 * light direction. The RMSE estimate is the square root of the weighted
 * mean square error, which is the frame's RMSE when the tiles are the
 * frame.
 *
 * Truth: a converged reference (pvr_render_reference_converged's scheme)
 * to tol = ref_frac x budget, on the same tiles.
 *
 * Candidates: rate 0.25 .. 8 (x2), pre-integration off/on (rate >= 0.5),
 * 1, 2, 3, 4, 6, 8 rays a side, early termination 0.99/off, with base's
 * shading and lighting, jitter off/on (off first: at equal cost the plain
 * lattice is kept; a tile's camera jitters by its own pixels). Cost: the samples they take on the tiles (pre-integrated
 * ones weighted 1.25, plus 4 per ray), scaled to the frame: counted, not
 * timed, so the same inputs give the same choice. Search, per rays-per-
 * pixel in increasing order and per pre-integration choice: a gate without
 * termination at rate 8, or, once a setting meets the budget, at the
 * highest rate expected to cost less than it (expected cost: linear in
 * rate x rays from the cheapest seen); when the gate misses, no cheaper
 * rate can meet the budget (error falls with the rate); else, per
 * termination choice, the lowest rate that meets it, by bisection over the
 * rates whose expected cost is below the best found. Rays per pixel stop
 * when even rate 0.25 there is expected to cost more than the best.
 * On tiles the estimate must be at most 0.85 budget (met means that): the
 * tiles' own sampling error, seen at 10% against other tiles of a frame. The cheapest that meets the budget is chosen;
 * when none does, met = 0 and rp is the most accurate one tried.
 */
typedef struct pvr_calib_params {
    int tiles;        /* number of tiles, default 8 */
    int tile;         /* tile edge in pixels; 0 (default): 32, or 16 when the shorter side < 256 */
    long full_max;    /* frames of at most this many pixels are calibrated whole; default 128 * 128 */
    double ref_frac;  /* reference tolerance as a fraction of the budget, default 0.1 */
    int max_ss;       /* largest candidate rays a side, default 8 (<= 16) */
} pvr_calib_params;

void pvr_calib_params_default(pvr_calib_params *p);

typedef struct pvr_calib_result {
    pvr_render_params rp;  /* the chosen setting (met) or the most accurate tried */
    int met;               /* 1: rp's estimated RMSE <= budget */
    double rmse;           /* rp's estimated RMSE at the frame's resolution */
    double max_abs;        /* rp's largest channel error on the tiles */
    double cost;           /* rp's estimated samples for the frame (the ranking) */
    int tried;             /* candidates rendered */
    int ntiles, tile;      /* tiles used (1 and 0: the whole frame) */
    double coverage;       /* share of the frame's pixels the tiles stand for */
    pvr_reference_report ref; /* the reference's own error */
    double seconds, ref_seconds; /* wall time, total and the reference's (report only) */
} pvr_calib_result;

pvr_status pvr_calibrate(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                         const pvr_render_params *base, double budget, const pvr_calib_params *cp,
                         pvr_calib_result *res, pvr_err *err);

/*
 * Verification of a rendered frame (camera cam, settings rp): tiles of the
 * frame itself, chosen as in pvr_calibrate but from the frame's own pixels
 * and with one tile picked from each stratum by a hash (not the most
 * active), or the whole frame when it has at most full_max pixels; a
 * converged reference of exactly those pixels (tol = ref_frac x budget);
 * the estimated RMSE (as in pvr_calibrate), the largest channel error and
 * the mean SSIM over the tiles. met = rmse <= budget.
 */
typedef struct pvr_verify_result {
    double rmse, max_abs, ssim;
    int met;
    int ntiles, tile;
    double coverage;
    pvr_reference_report ref;
    double seconds;
} pvr_verify_result;

pvr_status pvr_verify_frame(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                            const pvr_render_params *rp, const pvr_image *frame, double budget,
                            const pvr_calib_params *cp, pvr_verify_result *res, pvr_err *err);

/* Kept for source compatibility: pvr_calibrate with the defaults (max_side
 * is ignored: calibration is at the camera's resolution). out receives the
 * chosen setting, *err_out its estimated RMSE, *time_out the calibration's
 * wall time, *met whether it meets the budget. */
pvr_status pvr_choose_settings(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                               const pvr_render_params *base, double budget, int max_side,
                               pvr_render_params *out, double *err_out, double *time_out, int *met,
                               pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
