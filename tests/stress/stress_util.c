/*
 * stress_util.c - helpers of the stress suite (stress.h).
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "stress.h"
#include "support/launch.h"
#ifdef _OPENMP
#include <omp.h>
#endif

/* The suite renders on one thread: the numbers do not depend on the thread
 * count (each pixel is one thread's work), and on a loaded 2-core machine
 * OpenMP's spinning barriers made the many small renders ~10x slower. */
static void stress_one_thread(void)
{
#ifdef _OPENMP
    omp_set_num_threads(1);
#endif
}

pvr_volume *stress_volume(const int dims[3], const double spacing[3], const double origin[3], stress_fn f)
{
    pvr_volume *v = NULL;
    pvr_err e = {{0}};
    float *d;
    int i, j, k;
    stress_one_thread();
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, spacing, origin, &v, &e), PVR_OK, "%s", e.msg);
    d = pvr_volume_data(v);
    for (k = 0; k < dims[2]; k++)
        for (j = 0; j < dims[1]; j++)
            for (i = 0; i < dims[0]; i++)
                d[(size_t)i + (size_t)dims[0] * ((size_t)j + (size_t)dims[1] * (size_t)k)] = (float)f(i, j, k);
    pvr_volume_touch(v);
    return v;
}

pvr_brick *stress_brick(const pvr_volume *v, const int lo[3], const int hi[3])
{
    pvr_brick *b = NULL;
    pvr_err e = {{0}};
    stress_one_thread();
    cr_assert_eq(pvr_brick_create(v, lo, hi, NULL, &b, &e), PVR_OK, "%s", e.msg);
    return b;
}

pvr_brick *stress_whole(const pvr_volume *v)
{
    int d[3], lo[3] = {0, 0, 0}, hi[3];
    pvr_volume_dims(v, d);
    hi[0] = d[0] - 1;
    hi[1] = d[1] - 1;
    hi[2] = d[2] - 1;
    return stress_brick(v, lo, hi);
}

pvr_tf *stress_tf_ramp(double a0, double a1, double r0, double r1, double g, double b)
{
    pvr_tf *tf = NULL;
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0, a0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 1, a1), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 0, r0, g, b), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 1, r1, g, b), PVR_OK);
    return tf;
}

void stress_params(pvr_render_params *rp, pvr_shading sh, double rate, int skip_empty)
{
    stress_one_thread();
    pvr_render_params_default(rp);
    rp->threads = 1;
    rp->shading = sh;
    rp->rate = rate;
    rp->ert = 1; /* off: every sample counts */
    rp->skip_empty = skip_empty;
}

pvr_image *stress_render(pvr_brick *b, const pvr_tf *tf, const pvr_camera *cam, const pvr_render_params *rp,
                         pvr_counters *cnt)
{
    pvr_image *img = NULL;
    pvr_err e = {{0}};
    cr_assert_eq(pvr_image_create(cam->width, cam->height, &img), PVR_OK);
    cr_assert_eq(pvr_render_brick(b, tf, cam, rp, img, cnt, &e), PVR_OK, "%s", e.msg);
    return img;
}

double stress_split_diff(const pvr_volume *v, int axis, int plane, int low_first, const pvr_tf *tf,
                         const pvr_camera *cam, const pvr_render_params *rp, pvr_image **whole_out,
                         pvr_image **split_out)
{
    int d[3], lo[3] = {0, 0, 0}, hi[3], lo2[3], hi2[3];
    pvr_brick *bw, *bl, *bh;
    pvr_image *iw, *il, *ih;
    double diff;
    pvr_volume_dims(v, d);
    hi[0] = d[0] - 1;
    hi[1] = d[1] - 1;
    hi[2] = d[2] - 1;
    memcpy(lo2, lo, sizeof lo2);
    memcpy(hi2, hi, sizeof hi2);
    bw = stress_brick(v, lo, hi);
    hi2[axis] = plane;
    bl = stress_brick(v, lo, hi2);
    lo2[axis] = plane;
    bh = stress_brick(v, lo2, hi);
    iw = stress_render(bw, tf, cam, rp, NULL);
    il = stress_render(bl, tf, cam, rp, NULL);
    ih = stress_render(bh, tf, cam, rp, NULL);
    if (low_first < 0) { /* pvr_decomp_low_first's rule */
        double sp[3], org[3], w;
        pvr_volume_spacing(v, sp);
        pvr_volume_origin(v, org);
        w = org[axis] + plane * sp[axis];
        low_first = cam->ortho ? cam->fwd[axis] >= 0 : cam->eye[axis] <= w;
    }
    if (low_first) { /* ih = il over ih */
        cr_assert_eq(pvr_image_over(ih, il), PVR_OK);
        pvr_image_destroy(il);
        il = ih;
    } else {
        cr_assert_eq(pvr_image_over(il, ih), PVR_OK);
        pvr_image_destroy(ih);
    }
    diff = pvr_image_max_abs_diff(iw, il);
    if (whole_out) *whole_out = iw; else pvr_image_destroy(iw);
    if (split_out) *split_out = il; else pvr_image_destroy(il);
    pvr_brick_destroy(bw);
    pvr_brick_destroy(bl);
    pvr_brick_destroy(bh);
    return diff;
}

size_t stress_bad_channels(const pvr_image *img, double lo, double hi, size_t *where, double *what)
{
    const float *px = pvr_image_cpixels(img);
    size_t n = (size_t)pvr_image_width(img) * (size_t)pvr_image_height(img) * 4, i, bad = 0;
    for (i = 0; i < n; i++) {
        double x = px[i];
        if (!isfinite(x) || x < lo || x > hi) {
            if (!bad) {
                if (where) *where = i;
                if (what) *what = x;
            }
            bad++;
        }
    }
    return bad;
}

double stress_max_channel(const pvr_image *img, int ch)
{
    const float *px = pvr_image_cpixels(img);
    size_t n = (size_t)pvr_image_width(img) * (size_t)pvr_image_height(img), i;
    double m = 0;
    for (i = 0; i < n; i++)
        if (px[4 * i + ch] > m) m = px[4 * i + ch];
    return m;
}

char *stress_run_shm(int p, const char *prog, const char *const *extra, int bound_ms)
{
    char prefix[160], *out;
    pvrt_result r;
    cr_assert_eq(pvrt_run_job("shm", p, prog, extra, bound_ms, &r), 0, "cannot start pvr-run");
    cr_expect(!r.timed_out, "p=%d %s timed out after %d ms:\n%s", p, prog, bound_ms, r.out);
    cr_expect_eq(r.exit_code, 0, "p=%d %s exited %d:\n%s", p, prog, r.exit_code, r.out);
    /* this job's segments only (other jobs may run beside a test run) */
    if (pvrt_job_shm_prefix(r.out, "job ", prefix, sizeof prefix))
        cr_expect_eq(pvrt_shm_count(prefix, NULL, 0), 0, "a /dev/shm segment (%s*) was left behind", prefix);
    else
        cr_expect(0, "p=%d %s printed no job id", p, prog);
    out = r.out;
    r.out = NULL;
    pvrt_result_free(&r);
    return out ? out : calloc(1, 1);
}
