/*
 * test_protocol.c - the frame protocol between ranks of a context, on the
 * loop transport (ranks as threads of this process).
 *
 *   mismatched_camera     rank 2 passes a camera with another eye: rank 2
 *                         and rank 0 fail the frame naming rank 2 and
 *                         camera.eye[1], rank 1 (which passed NULL) does
 *                         not; rank 0's image is the image of a frame where
 *                         no rank disagrees
 *   mismatched_tf         a rank passing another TF point: named "tf points"
 *   abort                 pvr_ctx_abort on rank 0 cancels the others'
 *                         distribute, then their frame; refused off rank 0
 *   call_mismatch         rank 0 in frame, rank 1 in distribute: rank 1 says so
 *   needs_caps            a strategy on a transport without the capability it
 *                         needs is PVR_ENOTSUP naming it
 *   names_from_tables     the strategy and backend name lists
 */
#include <criterion/criterion.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pvr/pvr.h"
#include "pvr/loop.h"
#include "pvr/transport_plugin.h"

#define P 3
#define W 48
#define H 40

typedef enum { SCRIPT_FRAME, SCRIPT_ABORT_DIST, SCRIPT_ABORT_FRAME, SCRIPT_CALL_MISMATCH } script_kind;

typedef struct job_run {
    pvr_loop_job *job;
    pvr_volume *vol; /* rank 0's */
    script_kind kind;
    int odd_rank;      /* the rank that passes its own (different) arguments, -1 none */
    int odd_tf;        /* 1: it differs in the TF, 0: in the camera */
    int agree_rank;    /* a rank passing the same arguments as rank 0 (-1 none) */
    pvr_status st[P];  /* the call the test is about */
    pvr_status st2[P]; /* the frame after an aborted distribute */
    char msg[P][PVR_ERR_MAX + 32];
    float *img;        /* rank 0's frame, W x H RGBA */
} job_run;

typedef struct rank_arg {
    job_run *run;
    int rank;
} rank_arg;

static void make_args(const pvr_ctx *ctx, int odd, int odd_tf, pvr_camera *cam, pvr_tf **tf,
                      pvr_render_params *rp)
{
    double lo[3], hi[3];
    pvr_ctx_volume_box(ctx, lo, hi);
    pvr_camera_orbit(cam, lo, hi, 30, 20, 1, 30, 0, W, H);
    if (odd && !odd_tf) {
        double eye[3] = {cam->eye[0], cam->eye[1] + 1.5, cam->eye[2]};
        pvr_camera_lookat(cam, eye, cam->focus, cam->up, cam->fov_deg, 0, W, H);
    }
    pvr_tf_preset("opaque", tf);
    if (odd && odd_tf) pvr_tf_add_alpha(*tf, 0.5, 0.123);
    pvr_render_params_default(rp);
}

static void *rank_main(void *p)
{
    rank_arg *a = p;
    job_run *run = a->run;
    int r = a->rank;
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_ctx *ctx = NULL;
    pvr_err err;
    pvr_image *out = NULL;
    pvr_camera cam;
    pvr_tf *tf = NULL;
    pvr_render_params rp;
    pvr_status s;
    memset(&err, 0, sizeof err);
    pvr_transport_config_default(&cfg);
    cfg.rank = r;
    cfg.size = P;
    cfg.loop_job = run->job;
    cfg.timeout_ms = 60000;
    if ((s = pvr_transport_open("loop", &cfg, &t, &err)) || (s = pvr_ctx_create(t, NULL, &ctx, &err))) {
        run->st[r] = s;
        snprintf(run->msg[r], sizeof run->msg[r], "setup: %s", err.msg);
        goto done;
    }
    if (run->kind == SCRIPT_ABORT_DIST) {
        s = r == 0 ? pvr_ctx_abort(ctx, &err) : pvr_ctx_distribute(ctx, NULL, NULL, &err);
        run->st[r] = s;
        snprintf(run->msg[r], sizeof run->msg[r], "%s", err.msg);
        /* a rank other than 0 may not abort */
        if (r == 1) run->st2[r] = pvr_ctx_abort(ctx, &err);
        goto done;
    }
    if ((s = pvr_ctx_distribute(ctx, r == 0 ? run->vol : NULL, NULL, &err))) {
        run->st[r] = s;
        snprintf(run->msg[r], sizeof run->msg[r], "distribute: %s", err.msg);
        goto done;
    }
    if (run->kind == SCRIPT_CALL_MISMATCH && r == 1) { /* distributes again while rank 0 renders */
        run->st[r] = pvr_ctx_distribute(ctx, NULL, NULL, &err);
        snprintf(run->msg[r], sizeof run->msg[r], "%s", err.msg);
        goto done; /* closing: rank 0 sees the peer lost */
    }
    if (run->kind == SCRIPT_ABORT_FRAME) {
        s = r == 0 ? pvr_ctx_abort(ctx, &err) : pvr_ctx_frame(ctx, NULL, NULL, NULL, NULL, NULL, &err);
        run->st[r] = s;
        snprintf(run->msg[r], sizeof run->msg[r], "%s", err.msg);
        goto done;
    }
    if (r == 0 || r == run->odd_rank || r == run->agree_rank) {
        make_args(ctx, r == run->odd_rank, run->odd_tf, &cam, &tf, &rp);
    }
    if (r == 0) pvr_image_create(W, H, &out);
    if (r == 0 || r == run->odd_rank || r == run->agree_rank)
        s = pvr_ctx_frame(ctx, &cam, tf, &rp, out, NULL, &err);
    else
        s = pvr_ctx_frame(ctx, NULL, NULL, NULL, NULL, NULL, &err);
    run->st[r] = s;
    snprintf(run->msg[r], sizeof run->msg[r], "%s", err.msg);
    if (r == 0 && out) {
        run->img = malloc((size_t)W * H * 4 * sizeof(float));
        if (run->img) memcpy(run->img, pvr_image_cpixels(out), (size_t)W * H * 4 * sizeof(float));
    }
done:
    pvr_tf_destroy(tf);
    pvr_image_destroy(out);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(t);
    return NULL;
}

static void run_job(job_run *run)
{
    pthread_t th[P];
    rank_arg args[P];
    pvr_err err;
    for (int r = 0; r < P; r++) run->st[r] = run->st2[r] = -1;
    cr_assert_eq(pvr_volume_open("builtin:ml:24", &run->vol, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_loop_job_create(P, 0, &run->job), PVR_OK);
    for (int r = 0; r < P; r++) {
        args[r].run = run;
        args[r].rank = r;
        cr_assert_eq(pthread_create(&th[r], NULL, rank_main, &args[r]), 0);
    }
    for (int r = 0; r < P; r++) pthread_join(th[r], NULL);
    pvr_loop_job_release(run->job);
    pvr_volume_destroy(run->vol);
    run->vol = NULL;
}

TestSuite(protocol, .timeout = 120);

Test(protocol, mismatched_camera)
{
    job_run bad, good;
    memset(&bad, 0, sizeof bad);
    memset(&good, 0, sizeof good);
    bad.kind = good.kind = SCRIPT_FRAME;
    bad.odd_rank = 2;
    bad.agree_rank = -1;
    good.odd_rank = -1;
    good.agree_rank = 2; /* passes the same camera as rank 0: no complaint */
    run_job(&bad);
    run_job(&good);
    for (int r = 0; r < P; r++) cr_expect_eq(good.st[r], PVR_OK, "agreeing frame, rank %d: %s", r, good.msg[r]);
    cr_expect_eq(bad.st[1], PVR_OK, "rank 1 passed NULL: %s", bad.msg[1]);
    for (int r = 0; r <= 2; r += 2) {
        cr_expect_eq(bad.st[r], PVR_EINVAL, "rank %d: %s", r, bad.msg[r]);
        cr_expect(strstr(bad.msg[r], "rank 2") && strstr(bad.msg[r], "camera.eye[1]"),
                  "rank %d's message names neither rank 2 nor the field: %s", r, bad.msg[r]);
    }
    /* the frame was made with rank 0's camera: the same image */
    cr_assert_not_null(bad.img);
    cr_assert_not_null(good.img);
    cr_expect(memcmp(bad.img, good.img, (size_t)W * H * 4 * sizeof(float)) == 0,
              "rank 0's image changed with rank 2's camera");
    {
        int lit = 0;
        for (int i = 0; i < W * H; i++) lit += good.img[4 * i + 3] > 0.01f;
        cr_expect(lit > W * H / 20, "only %d pixels lit: the scene is not in view", lit);
    }
    free(bad.img);
    free(good.img);
}

Test(protocol, mismatched_tf)
{
    job_run run;
    memset(&run, 0, sizeof run);
    run.kind = SCRIPT_FRAME;
    run.odd_rank = 1;
    run.odd_tf = 1;
    run.agree_rank = -1;
    run_job(&run);
    cr_expect_eq(run.st[2], PVR_OK, "%s", run.msg[2]);
    for (int r = 0; r <= 1; r++) {
        cr_expect_eq(run.st[r], PVR_EINVAL, "rank %d: %s", r, run.msg[r]);
        /* one alpha point more: the count differs first */
        cr_expect(strstr(run.msg[r], "rank 1") && strstr(run.msg[r], "tf.alpha points"), "rank %d: %s", r,
                  run.msg[r]);
    }
    free(run.img);
}

Test(protocol, abort)
{
    job_run run;
    memset(&run, 0, sizeof run);
    run.kind = SCRIPT_ABORT_DIST;
    run_job(&run);
    cr_expect_eq(run.st[0], PVR_OK, "%s", run.msg[0]);
    for (int r = 1; r < P; r++) {
        cr_expect_eq(run.st[r], PVR_ECANCELED, "rank %d's distribute: %s", r, run.msg[r]);
        cr_expect(strstr(run.msg[r], "aborted") != NULL, "rank %d: %s", r, run.msg[r]);
    }
    cr_expect_eq(run.st2[1], PVR_EINVAL, "pvr_ctx_abort on rank 1 was taken");

    memset(&run, 0, sizeof run);
    run.kind = SCRIPT_ABORT_FRAME;
    run_job(&run);
    cr_expect_eq(run.st[0], PVR_OK, "%s", run.msg[0]);
    for (int r = 1; r < P; r++) cr_expect_eq(run.st[r], PVR_ECANCELED, "rank %d's frame: %s", r, run.msg[r]);
    cr_expect_eq(pvr_ctx_abort(NULL, NULL), PVR_EINVAL);
}

Test(protocol, call_mismatch)
{
    job_run run;
    memset(&run, 0, sizeof run);
    run.kind = SCRIPT_CALL_MISMATCH;
    run.odd_rank = -1;
    run.agree_rank = -1;
    run_job(&run);
    cr_expect_eq(run.st[1], PVR_EPROTO, "%s", run.msg[1]);
    cr_expect(strstr(run.msg[1], "pvr_ctx_frame") && strstr(run.msg[1], "pvr_ctx_distribute"), "%s", run.msg[1]);
    cr_expect_neq(run.st[0], PVR_OK, "rank 0's frame ended OK without rank 1");
    free(run.img);
}

Test(protocol, needs_caps)
{
    pvr_loop_job *job = NULL;
    pvr_transport *t[2] = {0};
    pvr_decomp *d = NULL;
    pvr_image *img = NULL;
    pvr_camera cam;
    pvr_composite_job cj;
    pvr_rect piece;
    pvr_err err;
    int gdims[3] = {16, 16, 16};
    double lo[3] = {0, 0, 0}, hi[3] = {15, 15, 15};
    cr_assert_eq(pvr_loop_job_create(2, 0, &job), PVR_OK);
    for (int r = 0; r < 2; r++) {
        pvr_transport_config cfg;
        pvr_transport_config_default(&cfg);
        cfg.rank = r;
        cfg.size = 2;
        cfg.loop_job = job;
        cr_assert_eq(pvr_transport_open("loop", &cfg, &t[r], &err), PVR_OK, "%s", err.msg);
    }
    /* a handle that lacks two-sided messages (as a backend may say at open) */
    t[0]->caps_off |= PVR_CAP_TWO_SIDED;
    cr_assert_eq(pvr_decomp_create(gdims, 2, &d, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 0, 0, 1, 30, 0, 16, 16), PVR_OK);
    cr_assert_eq(pvr_image_create(16, 16, &img), PVR_OK);
    memset(&cj, 0, sizeof cj);
    cj.t = t[0];
    cj.decomp = d;
    cj.cam = &cam;
    for (int a = 0; a < 3; a++) cj.spacing[a] = 1;
    for (const char *const *n = pvr_compositor_names(); *n; n++) {
        memset(&err, 0, sizeof err);
        cr_expect_eq(pvr_composite(*n, &cj, img, &piece, NULL, &err), PVR_ENOTSUP, "%s ran without two-sided", *n);
        cr_expect(strstr(err.msg, "needs") && strstr(err.msg, "loop"), "%s: %s", *n, err.msg);
    }
    pvr_image_destroy(img);
    pvr_decomp_destroy(d);
    pvr_transport_close(t[0]);
    pvr_transport_close(t[1]);
    pvr_loop_job_release(job);
}

Test(protocol, names_from_tables)
{
    static const char *want[] = {"serial", "direct-send", "binary-swap", "radix-k", "auto"};
    const char *const *n = pvr_compositor_names();
    pvr_ctx *ctx = NULL;
    pvr_err err;
    int i = 0;
    for (; n[i]; i++) {
        cr_expect(i < 5, "more strategies than known: %s", n[i]);
        if (i < 5) cr_expect_str_eq(n[i], want[i]);
        cr_expect(pvr_compositor_available(n[i]));
    }
    cr_expect_eq(i, 5);
    /* the refusal lists them */
    memset(&err, 0, sizeof err);
    cr_expect_eq(pvr_ctx_create(NULL, "bogus", &ctx, &err), PVR_EINVAL);
    for (i = 0; i < 5; i++) cr_expect(strstr(err.msg, want[i]) != NULL, "'%s' not listed: %s", want[i], err.msg);
    cr_expect(strstr(err.msg, "radix-k:K") != NULL, "%s", err.msg);
    n = pvr_transport_names();
    for (i = 0; n[i]; i++) cr_expect(pvr_transport_available(n[i]), "%s listed, not available", n[i]);
    cr_expect_str_eq(n[i - 1], "loop");
}
