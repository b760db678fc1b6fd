/*
 * test_balance.c - p-invariance of jittered sampling and of the cost-
 * balanced bricks, through the whole frame loop on loop threads.
 *
 * Truth: the one-process render (no transport) of the same frames; every
 * frame at p ranks must equal it within 1e-5 with early termination off
 * (the p-invariance claim). Jitter at p = 1, 3, 8; balanced bricks at
 * p = 2, 3, 8 (and with jitter at 5) over a TF change and back: the
 * bricks move on the first frame and on each TF change (voxels moved, the
 * boxes no longer the equal-cell ones), stay when only the camera moves,
 * and the image never changes; refined by measured times at p = 4 (the
 * bricks then depend on timing; the image still must not).
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "inproc.h"

#define BW 30
#define BH 26
#define NF 4

typedef struct bal_run {
    int p, balance;
    const pvr_volume *vol;
    pvr_camera cam[NF];
    const pvr_tf *tf[NF];
    pvr_render_params rp;
    /* out */
    pvr_status st[IP_MAXP];
    char err[IP_MAXP][PVR_ERR_MAX + 16];
    float *out[NF];
    int rebalanced[NF];
    unsigned long long moved[NF];
    int box[NF][IP_MAXP][6];
    pvr_loop_job *job;
} bal_run;

static void bal_rank(int rank, void *arg)
{
    bal_run *b = arg;
    pvr_err err = {{0}};
    pvr_transport *t;
    pvr_ctx *ctx = NULL;
    pvr_image *out = NULL;
    pvr_status s;
    int k;
    b->st[rank] = PVR_ECANCELED;
    if (!(t = ip_open(b->job, rank, 20000, &err))) {
        snprintf(b->err[rank], sizeof b->err[rank], "open: %s", err.msg);
        return;
    }
    s = pvr_ctx_create(t, "binary-swap", &ctx, &err);
    if (!s) {
        pvr_ctx_set_threads(ctx, 1);
        pvr_ctx_set_balance(ctx, (pvr_balance)b->balance);
        s = pvr_ctx_distribute(ctx, rank == 0 ? b->vol : NULL, NULL, &err);
    }
    if (!s && rank == 0) s = pvr_image_create(BW, BH, &out);
    for (k = 0; k < NF && !s; k++) {
        pvr_frame_stats st;
        int lo[3], hi[3];
        s = pvr_ctx_frame(ctx, rank == 0 ? &b->cam[k] : NULL, rank == 0 ? b->tf[k] : NULL, rank == 0 ? &b->rp : NULL,
                          out, &st, &err);
        if (s) break;
        pvr_ctx_brick_box(ctx, lo, hi);
        memcpy(b->box[k][rank], lo, sizeof lo);
        memcpy(b->box[k][rank] + 3, hi, sizeof hi);
        if (rank == 0) {
            memcpy(b->out[k], pvr_image_cpixels(out), (size_t)BW * BH * 4 * sizeof(float));
            b->rebalanced[k] = st.rebalanced;
            b->moved[k] = (unsigned long long)st.voxels_moved;
        }
    }
    b->st[rank] = s;
    if (s) snprintf(b->err[rank], sizeof b->err[rank], "%s", err.msg);
    pvr_image_destroy(out);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(t);
}

/* Values fall off with the distance from one corner, so a TF that keeps
 * only high values leaves that corner's macrocells alone non-empty. */
static pvr_volume *corner_volume(void)
{
    const int d[3] = {37, 29, 33};
    const double sp[3] = {1.0, 1.1, 0.9};
    pvr_volume *v;
    pvr_err e;
    int i, j, k;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, d, sp, NULL, &v, &e), PVR_OK);
    for (k = 0; k < d[2]; k++)
        for (j = 0; j < d[1]; j++)
            for (i = 0; i < d[0]; i++) {
                double x = i / 36.0, y = j / 28.0, z = k / 32.0, r = sqrt(x * x + y * y + z * z) / sqrt(3.0);
                ((float *)pvr_volume_data(v))[i + d[0] * (j + d[1] * k)] =
                    (float)((1 - r) * (0.8 + 0.2 * cos(9 * x) * cos(7 * y + 2 * z)));
            }
    pvr_volume_touch(v);
    return v;
}

static pvr_tf *ramp_tf(double x0, double a)
{
    pvr_tf *tf;
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 0, 0.2, 0.4, 1.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 1, 1.0, 0.8, 0.3), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0, 0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, x0, 0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 1, a), PVR_OK);
    return tf;
}

struct bal_param {
    int p, balance, jitter;
};

ParameterizedTestParameters(balance, frames_equal_one_process)
{
    static struct bal_param params[] = {{1, 0, 1}, {3, 0, 1}, {8, 0, 1}, {2, 1, 0}, {3, 1, 0}, {8, 1, 0}, {5, 1, 1}, {4, 2, 1}};
    return cr_make_param_array(struct bal_param, params, sizeof params / sizeof params[0]);
}

ParameterizedTest(struct bal_param *bp, balance, frames_equal_one_process, .timeout = 120)
{
    pvr_volume *vol = corner_volume();
    pvr_tf *tfa = ramp_tf(0.35, 0.6), *tfb = ramp_tf(0.75, 0.9);
    bal_run *b = calloc(1, sizeof *b);
    double lo[3] = {0, 0, 0}, hi[3] = {36, 28 * 1.1, 32 * 0.9};
    int k, r, a, dims[3] = {37, 29, 33};
    pvr_decomp *cells;
    pvr_err e;
    char rep[2048];
    b->p = bp->p;
    b->balance = bp->balance;
    b->vol = vol;
    b->tf[0] = tfa;
    b->tf[1] = tfb;
    b->tf[2] = tfa;
    b->tf[3] = tfa;
    cr_assert_eq(pvr_camera_orbit(&b->cam[0], lo, hi, 30, 20, 1.0, 30, 0, BW, BH), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&b->cam[1], lo, hi, 200, -35, 1.2, 30, 1, BW, BH), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&b->cam[2], lo, hi, 120, 50, 1.1, 30, 0, BW, BH), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&b->cam[3], lo, hi, -60, 10, 1.3, 30, 0, BW, BH), PVR_OK);
    pvr_render_params_default(&b->rp);
    b->rp.ert = 1.0; /* off: the image does not depend on p */
    b->rp.rate = 0.8;
    b->rp.jitter = bp->jitter;
    b->rp.threads = 1;
    for (k = 0; k < NF; k++) b->out[k] = malloc((size_t)BW * BH * 4 * sizeof(float));
    cr_assert_eq(pvr_loop_job_create(bp->p, 0, &b->job), PVR_OK);
    cr_assert(ip_run_threads(bp->p, bal_rank, b, 60000), "a rank did not finish");
    pvr_loop_job_release(b->job);
    rep[0] = 0;
    for (r = 0; r < bp->p; r++) {
        size_t n = strlen(rep);
        snprintf(rep + n, sizeof rep - n, "\n  rank %d: %s %s", r, pvr_status_name(b->st[r]), b->err[r]);
    }
    for (r = 0; r < bp->p; r++) cr_assert_eq(b->st[r], PVR_OK, "p=%d:%s", bp->p, rep);
    cr_assert_eq(pvr_decomp_create(dims, bp->p, &cells, &e), PVR_OK);
    for (k = 0; k < NF; k++) {
        pvr_ctx *ctx;
        pvr_image *img;
        double d = 0;
        size_t i;
        cr_assert_eq(pvr_ctx_create(NULL, "serial", &ctx, &e), PVR_OK);
        pvr_ctx_set_threads(ctx, 1);
        cr_assert_eq(pvr_ctx_distribute(ctx, vol, NULL, &e), PVR_OK, "%s", e.msg);
        cr_assert_eq(pvr_image_create(BW, BH, &img), PVR_OK);
        cr_assert_eq(pvr_ctx_frame(ctx, &b->cam[k], b->tf[k], &b->rp, img, NULL, &e), PVR_OK, "%s", e.msg);
        for (i = 0; i < (size_t)BW * BH * 4; i++) {
            double x = fabs((double)b->out[k][i] - pvr_image_cpixels(img)[i]);
            if (!(x <= d)) d = x;
        }
        cr_expect(d <= 1e-5, "p=%d balance %d jitter %d frame %d: %g from the one-process image", bp->p, bp->balance,
                  bp->jitter, k, d);
        pvr_image_destroy(img);
        pvr_ctx_destroy(ctx);
        if (bp->balance == 1) {
            int differ = 0;
            /* frames 0-2 each bring a new TF (A, B, A); frame 3 only a new camera */
            cr_expect_eq(b->rebalanced[k], k < 3, "p=%d frame %d: rebalanced %d", bp->p, k, b->rebalanced[k]);
            if (k < 3) cr_expect(b->moved[k] > 0, "p=%d frame %d: no voxel moved", bp->p, k);
            else cr_expect_eq(b->moved[k], 0, "p=%d frame %d: voxels moved without a TF change", bp->p, k);
            for (r = 0; r < bp->p; r++) {
                int clo[3], chi[3];
                pvr_decomp_brick(cells, r, clo, chi);
                for (a = 0; a < 3; a++)
                    if (clo[a] != b->box[k][r][a] || chi[a] != b->box[k][r][3 + a]) differ = 1;
            }
            cr_expect(differ, "p=%d frame %d: the bricks are still the equal-cell ones", bp->p, k);
        } else if (bp->balance == 0) {
            cr_expect_eq(b->rebalanced[k], 0);
        }
    }
    pvr_decomp_destroy(cells);
    for (k = 0; k < NF; k++) free(b->out[k]);
    free(b);
    pvr_tf_destroy(tfa);
    pvr_tf_destroy(tfb);
    pvr_volume_destroy(vol);
}

/* Jitter on must change the image (else the tests above prove nothing
 * about it), and jitter off must leave it as the midpoint lattice gives. */
Test(balance, jitter_changes_the_image)
{
    pvr_volume *vol = corner_volume();
    pvr_tf *tf = ramp_tf(0.35, 0.6);
    pvr_camera cam;
    pvr_render_params rp;
    pvr_image *img[2];
    pvr_err e;
    double lo[3] = {0, 0, 0}, hi[3] = {36, 28 * 1.1, 32 * 0.9};
    int k;
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 30, 20, 1.0, 30, 0, BW, BH), PVR_OK);
    pvr_render_params_default(&rp);
    rp.ert = 1;
    rp.rate = 0.8;
    for (k = 0; k < 2; k++) {
        pvr_ctx *ctx;
        rp.jitter = k;
        cr_assert_eq(pvr_ctx_create(NULL, "serial", &ctx, &e), PVR_OK);
        cr_assert_eq(pvr_ctx_distribute(ctx, vol, NULL, &e), PVR_OK, "%s", e.msg);
        cr_assert_eq(pvr_image_create(BW, BH, &img[k]), PVR_OK);
        cr_assert_eq(pvr_ctx_frame(ctx, &cam, tf, &rp, img[k], NULL, &e), PVR_OK, "%s", e.msg);
        pvr_ctx_destroy(ctx);
    }
    cr_expect(pvr_image_max_abs_diff(img[0], img[1]) > 1e-3, "jitter changed the image by only %g",
              pvr_image_max_abs_diff(img[0], img[1]));
    pvr_image_destroy(img[0]);
    pvr_image_destroy(img[1]);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(vol);
}
