/*
 * stress.h - shared helpers of the numerical-stability stress suite
 * (tests/stress/, issue 6 item 7): volumes from a function, whole and split
 * bricks, two-brick composites in visibility order, image checks, and
 * running a multi-process job under a time bound.
 *
 * Every helper asserts (Criterion) on setup failures, so a test reads as
 * the property it checks.
 */
#ifndef PVR_STRESS_H
#define PVR_STRESS_H

#include <stddef.h>
#include "pvr/pvr.h"

typedef double (*stress_fn)(double x, double y, double z);

/* float32 volume of dims with voxel (i,j,k) = f(i,j,k) (index space). */
pvr_volume *stress_volume(const int dims[3], const double spacing[3], const double origin[3], stress_fn f);
/* Brick owning [lo, hi] of v (range NULL: v's). */
pvr_brick *stress_brick(const pvr_volume *v, const int lo[3], const int hi[3]);
pvr_brick *stress_whole(const pvr_volume *v);

/* A TF with relative points: opacity a0 at 0 .. a1 at 1, colour (r0..r1,
 * g, b) linear. */
pvr_tf *stress_tf_ramp(double a0, double a1, double r0, double r1, double g, double b);

/* Render params: shading, rate, ERT off, skipping as given, one thread
 * (see stress_util.c). */
void stress_params(pvr_render_params *rp, pvr_shading sh, double rate, int skip_empty);

/* Renders b into a new image of the camera's size. */
pvr_image *stress_render(pvr_brick *b, const pvr_tf *tf, const pvr_camera *cam, const pvr_render_params *rp,
                         pvr_counters *cnt);

/*
 * Renders v whole and as two bricks split across axis `axis` at voxel plane
 * `plane` (low brick [0, plane], high brick [plane, N-1] on that axis),
 * composites the halves front to back (low first when low_first, else high
 * first; low_first < 0: the order pvr_decomp_low_first's rule gives: the
 * eye's side (perspective) or the side the view comes from (ortho)), and
 * returns the largest absolute channel difference; *whole_out / *split_out
 * (may be NULL) receive the images (caller destroys).
 */
double stress_split_diff(const pvr_volume *v, int axis, int plane, int low_first, const pvr_tf *tf,
                         const pvr_camera *cam, const pvr_render_params *rp, pvr_image **whole_out,
                         pvr_image **split_out);

/* Number of channels that are NaN, +-Inf, or outside [lo, hi]; the first
 * bad one's index and value go to *where / *what when not NULL. */
size_t stress_bad_channels(const pvr_image *img, double lo, double hi, size_t *where, double *what);
/* Largest channel value of an image. */
double stress_max_channel(const pvr_image *img, int ch);

/* Runs BUILD/<prog> on p ranks through BUILD/bin/pvr-run -t shm with the
 * given extra args (NULL-terminated), bounded by bound_ms; expects exit 0
 * and no /dev/shm segment of the job left behind. Returns the output
 * (malloc'd, caller frees). */
char *stress_run_shm(int p, const char *prog, const char *const *extra, int bound_ms);

#endif
