/*
 * test_frame.c - the whole frame loop (pvr_ctx_distribute, then two
 * pvr_ctx_frame: update broadcasts, render, the shared image's expose,
 * composite, gather, statistics) on loop threads, with a failure at every
 * transport call of every rank.
 *
 * Truth: the fault-free run at p ranks must equal the one-process render of
 * the whole volume within 1e-5 (early termination off, as the p-invariance
 * claim requires); then under faults every frame ends on every rank, the
 * rank whose call failed returns an error, and when any rank returns OK
 * for a frame, rank 0's image of that frame is the fault-free one.
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "inproc.h"

#define FW 28
#define FH 20
#define FRAMES 2
#define FLOG 512

typedef struct ctx_run {
    int p;
    const char *strategy;
    unsigned loop_flags;
    unsigned comp_flags; /* pvr_ctx_set_composite_flags */
    int timeout_ms;
    int fault_rank;
    pvr_fault_spec spec;
    const pvr_volume *vol;
    pvr_camera cam[FRAMES];
    const pvr_tf *tf;
    pvr_render_params rp;
    /* out */
    pvr_status dist[IP_MAXP], frame[FRAMES][IP_MAXP];
    unsigned long calls[IP_MAXP];
    unsigned short cls[IP_MAXP][FLOG];
    char err[IP_MAXP][PVR_ERR_MAX + 16];
    float *out[FRAMES]; /* rank 0's images, NaN before */
} ctx_run;

typedef struct ctx_job {
    ctx_run *c;
    pvr_loop_job *job;
} ctx_job;

static void ctx_rank_job(int rank, void *arg)
{
    ctx_job *cj = arg;
    ctx_run *c = cj->c;
    pvr_err err = {{0}};
    pvr_transport *t, *w = NULL;
    pvr_ctx *ctx = NULL;
    pvr_image *out = NULL;
    pvr_status s;
    for (int k = 0; k < FRAMES; k++) c->frame[k][rank] = PVR_ECANCELED;
    c->dist[rank] = PVR_ECANCELED;
    if (!(t = ip_open(cj->job, rank, c->timeout_ms, &err))) {
        snprintf(c->err[rank], sizeof c->err[rank], "open: %s", err.msg);
        return;
    }
    if (pvr_transport_fault_wrap(t, rank == c->fault_rank ? &c->spec : NULL, &w, &err) != PVR_OK) {
        pvr_transport_close(t);
        return;
    }
    if ((s = pvr_ctx_create(w, c->strategy, &ctx, &err)) != PVR_OK) goto done;
    pvr_ctx_set_threads(ctx, 1);
    pvr_ctx_set_composite_flags(ctx, c->comp_flags);
    s = c->dist[rank] = pvr_ctx_distribute(ctx, rank == 0 ? c->vol : NULL, NULL, &err);
    if (rank == 0 && pvr_image_create(FW, FH, &out) != PVR_OK) s = PVR_ENOMEM;
    for (int k = 0; k < FRAMES && s == PVR_OK; k++) {
        if (out) {
            float *px = pvr_image_pixels(out);
            for (size_t i = 0; i < (size_t)FW * FH * 4; i++) px[i] = NAN;
        }
        s = c->frame[k][rank] = pvr_ctx_frame(ctx, rank == 0 ? &c->cam[k] : NULL, rank == 0 ? c->tf : NULL,
                                              rank == 0 ? &c->rp : NULL, out, NULL, &err);
        if (out) memcpy(c->out[k], pvr_image_cpixels(out), (size_t)FW * FH * 4 * sizeof(float));
    }
done:
    if (s) snprintf(c->err[rank], sizeof c->err[rank], "%s", err.msg);
    c->calls[rank] = pvr_fault_calls(w, PVR_FAULT_OP_ALL);
    for (unsigned long i = 0; i < c->calls[rank] && i < FLOG; i++)
        c->cls[rank][i] = (unsigned short)pvr_fault_call_class(w, i + 1);
    pvr_image_destroy(out);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(w);
}

static int ctx_run_frames(ctx_run *c)
{
    ctx_job cj;
    int ok;
    for (int k = 0; k < FRAMES; k++) {
        free(c->out[k]);
        c->out[k] = malloc((size_t)FW * FH * 4 * sizeof(float));
        for (size_t i = 0; i < (size_t)FW * FH * 4; i++) c->out[k][i] = NAN;
    }
    cj.c = c;
    if (pvr_loop_job_create(c->p, c->loop_flags, &cj.job) != PVR_OK) return 0;
    ok = ip_run_threads(c->p, ctx_rank_job, &cj, 60000);
    pvr_loop_job_release(cj.job);
    return ok;
}

static double fdiff(const float *a, const float *b)
{
    double m = 0;
    for (size_t i = 0; i < (size_t)FW * FH * 4; i++) {
        double d = fabs((double)a[i] - (double)b[i]);
        if (!(d <= 1e30)) return 1e30;
        if (d > m) m = d;
    }
    return m;
}

static const char *ctx_report(const ctx_run *c, char *buf, size_t cap)
{
    size_t o = 0;
    buf[0] = 0;
    for (int r = 0; r < c->p && o + 1 < cap; r++) {
        int k = snprintf(buf + o, cap - o, "\n  rank %d: distribute %s, frame 1 %s, frame 2 %s (%lu calls) %s", r,
                         pvr_status_name(c->dist[r]), pvr_status_name(c->frame[0][r]),
                         pvr_status_name(c->frame[1][r]), c->calls[r], c->err[r]);
        if (k < 0) break;
        o += (size_t)k;
    }
    return buf;
}

/* The scene and the one-process reference images. */
typedef struct ctx_scene {
    pvr_volume *vol;
    pvr_tf *tf;
    pvr_camera cam[FRAMES];
    pvr_render_params rp;
    float *ref[FRAMES];
} ctx_scene;

static void ctx_scene_make(ctx_scene *sc)
{
    pvr_err err = {{0}};
    double lo[3] = {0, 0, 0}, hi[3];
    int dims[3];
    cr_assert_eq(pvr_volume_marschner_lobb(17, &sc->vol, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_tf_preset("transparent", &sc->tf), PVR_OK);
    pvr_volume_dims(sc->vol, dims);
    {
        double sp[3], org[3];
        pvr_volume_spacing(sc->vol, sp);
        pvr_volume_origin(sc->vol, org);
        for (int a = 0; a < 3; a++) {
            lo[a] = org[a];
            hi[a] = org[a] + (dims[a] - 1) * sp[a];
        }
    }
    cr_assert_eq(pvr_camera_orbit(&sc->cam[0], lo, hi, 30, 20, 1.0, 30, 0, FW, FH), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&sc->cam[1], lo, hi, 200, -35, 1.2, 30, 1, FW, FH), PVR_OK);
    pvr_render_params_default(&sc->rp);
    sc->rp.ert = 1.0; /* off: the image does not depend on p */
    sc->rp.threads = 1;
    for (int k = 0; k < FRAMES; k++) {
        pvr_ctx *ctx;
        pvr_image *img;
        cr_assert_eq(pvr_ctx_create(NULL, "serial", &ctx, &err), PVR_OK);
        pvr_ctx_set_threads(ctx, 1);
        cr_assert_eq(pvr_ctx_distribute(ctx, sc->vol, NULL, &err), PVR_OK, "%s", err.msg);
        cr_assert_eq(pvr_image_create(FW, FH, &img), PVR_OK);
        cr_assert_eq(pvr_ctx_frame(ctx, &sc->cam[k], sc->tf, &sc->rp, img, NULL, &err), PVR_OK, "%s", err.msg);
        sc->ref[k] = malloc((size_t)FW * FH * 4 * sizeof(float));
        memcpy(sc->ref[k], pvr_image_cpixels(img), (size_t)FW * FH * 4 * sizeof(float));
        pvr_image_destroy(img);
        pvr_ctx_destroy(ctx);
    }
}

static void ctx_scene_free(ctx_scene *sc)
{
    for (int k = 0; k < FRAMES; k++) free(sc->ref[k]);
    pvr_tf_destroy(sc->tf);
    pvr_volume_destroy(sc->vol);
}

static void ctx_init(ctx_run *c, const ctx_scene *sc, int p, const char *strategy, unsigned loop_flags)
{
    memset(c, 0, sizeof *c);
    c->p = p;
    c->strategy = strategy;
    c->loop_flags = loop_flags;
    c->timeout_ms = 20000;
    c->fault_rank = -1;
    c->vol = sc->vol;
    c->tf = sc->tf;
    c->rp = sc->rp;
    for (int k = 0; k < FRAMES; k++) c->cam[k] = sc->cam[k];
}

static void ctx_free(ctx_run *c)
{
    for (int k = 0; k < FRAMES; k++) free(c->out[k]);
}

struct frame_param {
    int strategy;
    int p;
    int copy;
};

/* radix-k:2 reaches the frame as a code with a parameter (composite.h) */
static const char *const strategies[] = {"serial", "direct-send", "binary-swap", "radix-k", "radix-k:2"};
#define NFSTRAT 5

ParameterizedTestParameters(frame, fail_every_call)
{
    static struct frame_param params[NFSTRAT * 3 * 2];
    static const int ps[] = {2, 3, 4};
    int n = 0;
    for (int s = 0; s < NFSTRAT; s++)
        for (int i = 0; i < 3; i++)
            for (int copy = 0; copy < 2; copy++) {
                params[n].strategy = s;
                params[n].p = ps[i];
                params[n].copy = copy;
                n++;
            }
    return cr_make_param_array(struct frame_param, params, (size_t)n);
}

ParameterizedTest(struct frame_param *prm, frame, fail_every_call, .timeout = 300)
{
    static const pvr_status sts[] = {PVR_EIO, PVR_EPEERLOST, PVR_ETIMEDOUT};
    const char *strategy = strategies[prm->strategy];
    unsigned flags = prm->copy ? PVR_LOOP_NO_LOADSTORE : 0;
    ctx_scene sc;
    ctx_run cnt;
    char rep[4096];
    int cases = 0, k = 0;
    memset(&sc, 0, sizeof sc);
    ctx_scene_make(&sc);
    ctx_init(&cnt, &sc, prm->p, strategy, flags);
    cr_assert(ctx_run_frames(&cnt), "fault-free run did not end:%s", ctx_report(&cnt, rep, sizeof rep));
    for (int r = 0; r < prm->p; r++) {
        cr_assert_eq(cnt.dist[r], PVR_OK, "%s", ctx_report(&cnt, rep, sizeof rep));
        for (int f = 0; f < FRAMES; f++)
            cr_assert_eq(cnt.frame[f][r], PVR_OK, "%s", ctx_report(&cnt, rep, sizeof rep));
    }
    for (int f = 0; f < FRAMES; f++)
        cr_assert_leq(fdiff(cnt.out[f], sc.ref[f]), 1e-5, "%s p=%d frame %d differs from the one-process render by %g",
                      strategy, prm->p, f + 1, fdiff(cnt.out[f], sc.ref[f]));
    for (int r = 0; r < prm->p; r++)
        for (unsigned long n = 1; n <= cnt.calls[r] && n <= FLOG; n++)
            for (int after = 0; after < 2; after++) {
                ctx_run c;
                char what[200];
                int any_ok[FRAMES] = {0};
                ctx_init(&c, &sc, prm->p, strategy, flags);
                c.fault_rank = r;
                c.spec.action = PVR_FAULT_FAIL;
                c.spec.nth = n;
                c.spec.after = after;
                c.spec.status = sts[k++ % 3];
                snprintf(what, sizeof what, "%s p=%d %s: %s at call %lu (%s) of rank %d%s", strategy, prm->p,
                         prm->copy ? "copy" : "in-place", pvr_status_name(c.spec.status), n,
                         pvr_fault_class_name(cnt.cls[r][n - 1]), r, after ? " after forwarding" : "");
                cr_assert(ctx_run_frames(&c), "%s: a rank did not end (hang):%s", what, ctx_report(&c, rep, sizeof rep));
                {
                    int failed = c.dist[r] != PVR_OK;
                    for (int f = 0; f < FRAMES; f++) failed |= c.frame[f][r] != PVR_OK;
                    cr_assert(failed, "%s: the rank whose call failed returned OK throughout:%s", what,
                              ctx_report(&c, rep, sizeof rep));
                }
                for (int q = 0; q < prm->p; q++) {
                    for (int f = 0; f < FRAMES; f++) any_ok[f] |= c.frame[f][q] == PVR_OK;
                    if (q != r) {
                        cr_assert_neq(c.dist[q], PVR_ETIMEDOUT, "%s: rank %d waited out its timeout:%s", what, q,
                                      ctx_report(&c, rep, sizeof rep));
                        for (int f = 0; f < FRAMES; f++)
                            cr_assert_neq(c.frame[f][q], PVR_ETIMEDOUT, "%s: rank %d waited out its timeout:%s",
                                          what, q, ctx_report(&c, rep, sizeof rep));
                    }
                }
                for (int f = 0; f < FRAMES; f++)
                    if (any_ok[f])
                        cr_assert_leq(fdiff(c.out[f], cnt.out[f]), 0.0,
                                      "%s: a rank returned OK for frame %d, but rank 0's image is not the fault-free "
                                      "one:%s",
                                      what, f + 1, ctx_report(&c, rep, sizeof rep));
                cr_assert_eq(pvr_loop_jobs_live(), 0, "%s: the loop job was not freed", what);
                ctx_free(&c);
                cases++;
            }
    cr_log_info("frame %s p=%d %s: %d fault cases", strategy, prm->p, prm->copy ? "copy" : "in-place", cases);
    ctx_free(&cnt);
    ctx_scene_free(&sc);
}

/* Rank 0 passes an output image of the wrong size (or none): every rank
 * must give up with an error at once. The transports stay open until every
 * rank is done and the timeout is an hour, so only the frame's own protocol
 * (rank 0 aborting the update) can end the other ranks' frames. */
typedef struct bad_out_run {
    pvr_loop_job *job;
    const ctx_scene *sc;
    int out_w;
    pthread_barrier_t done;
    pvr_status st[IP_MAXP];
} bad_out_run;

static void bad_out_rank(int rank, void *arg)
{
    bad_out_run *b = arg;
    pvr_err err = {{0}};
    pvr_transport *t = ip_open(b->job, rank, 3600 * 1000, &err);
    pvr_ctx *ctx = NULL;
    pvr_image *out = NULL;
    b->st[rank] = PVR_ECANCELED + 100;
    if (t && pvr_ctx_create(t, "binary-swap", &ctx, &err) == PVR_OK) {
        pvr_ctx_set_threads(ctx, 1);
        if (pvr_ctx_distribute(ctx, rank == 0 ? b->sc->vol : NULL, NULL, &err) == PVR_OK) {
            if (rank == 0 && b->out_w > 0) pvr_image_create(b->out_w, FH, &out);
            b->st[rank] = pvr_ctx_frame(ctx, rank == 0 ? &b->sc->cam[0] : NULL, rank == 0 ? b->sc->tf : NULL,
                                        rank == 0 ? &b->sc->rp : NULL, out, NULL, &err);
        }
    }
    pthread_barrier_wait(&b->done);
    pvr_image_destroy(out);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(t);
}

Test(frame, rank0_bad_output_aborts_every_rank, .timeout = 120)
{
    ctx_scene sc;
    memset(&sc, 0, sizeof sc);
    ctx_scene_make(&sc);
    for (int k = 0; k < 2; k++) {
        bad_out_run b;
        memset(&b, 0, sizeof b);
        b.sc = &sc;
        b.out_w = k == 0 ? FW + 1 : 0;
        pthread_barrier_init(&b.done, NULL, 3);
        cr_assert_eq(pvr_loop_job_create(3, 0, &b.job), PVR_OK);
        cr_assert(ip_run_threads(3, bad_out_rank, &b, 30000),
                  "%s output on rank 0: the other ranks did not end (waiting for rank 0)", k ? "no" : "a wrong-size");
        pvr_loop_job_release(b.job);
        pthread_barrier_destroy(&b.done);
        cr_expect_eq(b.st[0], PVR_EINVAL, "rank 0: %s", pvr_status_name(b.st[0]));
        cr_expect_eq(b.st[1], PVR_ECANCELED, "rank 1: %s", pvr_status_name(b.st[1]));
        cr_expect_eq(b.st[2], PVR_ECANCELED, "rank 2: %s", pvr_status_name(b.st[2]));
        cr_expect_eq(pvr_loop_jobs_live(), 0);
    }
    ctx_scene_free(&sc);
}

/* Early termination across bricks, measured. The default settings (ert
 * 0.99) on an opaque scene: every brick's ray stops at 0.99, but the
 * bricks behind an opaque front still add their (1 - 0.99) share, so a
 * distributed frame differs from the one-process one where the volume is
 * opaque. Frames now drop those parts (job.ert = the render's ert): the
 * image must come closer to the one-process image, and stay within the
 * per-brick termination's bound (1 - ert) of it. p = 8, every strategy;
 * PVR_COMPOSITE_NO_ERT gives the old images for the comparison. */
Test(frame, early_termination_across_bricks_nears_one_process, .timeout = 300)
{
    static const char *const strat[] = {"serial", "direct-send", "binary-swap", "radix-k"};
    pvr_err err = {{0}};
    pvr_volume *vol;
    pvr_tf *tf;
    pvr_render_params rp;
    pvr_camera cam[FRAMES];
    float *ref[FRAMES];
    double lo[3] = {0, 0, 0}, hi[3];
    int dims[3];
    cr_assert_eq(pvr_volume_builtin_head(&vol, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_tf_preset("opaque", &tf), PVR_OK);
    pvr_volume_dims(vol, dims);
    {
        double sp[3], org[3];
        pvr_volume_spacing(vol, sp);
        pvr_volume_origin(vol, org);
        for (int a = 0; a < 3; a++) {
            lo[a] = org[a];
            hi[a] = org[a] + (dims[a] - 1) * sp[a];
        }
    }
    cr_assert_eq(pvr_camera_orbit(&cam[0], lo, hi, 30, 20, 1.0, 30, 0, FW, FH), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&cam[1], lo, hi, 200, -35, 1.2, 30, 1, FW, FH), PVR_OK);
    pvr_render_params_default(&rp); /* ert 0.99 */
    rp.threads = 1;
    for (int k = 0; k < FRAMES; k++) { /* one process */
        pvr_ctx *ctx;
        pvr_image *img;
        cr_assert_eq(pvr_ctx_create(NULL, "serial", &ctx, &err), PVR_OK);
        pvr_ctx_set_threads(ctx, 1);
        cr_assert_eq(pvr_ctx_distribute(ctx, vol, NULL, &err), PVR_OK, "%s", err.msg);
        cr_assert_eq(pvr_image_create(FW, FH, &img), PVR_OK);
        cr_assert_eq(pvr_ctx_frame(ctx, &cam[k], tf, &rp, img, NULL, &err), PVR_OK, "%s", err.msg);
        ref[k] = malloc((size_t)FW * FH * 4 * sizeof(float));
        memcpy(ref[k], pvr_image_cpixels(img), (size_t)FW * FH * 4 * sizeof(float));
        pvr_image_destroy(img);
        pvr_ctx_destroy(ctx);
    }
    for (int si = 0; si < 4; si++) {
        double mx[2] = {0, 0}, rms[2] = {0, 0};
        for (int off = 0; off < 2; off++) {
            ctx_run c;
            char rep[4096];
            memset(&c, 0, sizeof c);
            c.p = 8;
            c.strategy = strat[si];
            c.loop_flags = PVR_LOOP_NO_LOADSTORE;
            c.comp_flags = off ? PVR_COMPOSITE_NO_ERT : 0;
            c.timeout_ms = 30000;
            c.fault_rank = -1;
            c.vol = vol;
            c.tf = tf;
            c.rp = rp;
            for (int k = 0; k < FRAMES; k++) c.cam[k] = cam[k];
            cr_assert(ctx_run_frames(&c), "a rank did not end:%s", ctx_report(&c, rep, sizeof rep));
            for (int k = 0; k < FRAMES; k++) {
                double ss = 0;
                for (int r = 0; r < 8; r++)
                    cr_assert_eq(c.frame[k][r], PVR_OK, "%s", ctx_report(&c, rep, sizeof rep));
                if (fdiff(c.out[k], ref[k]) > mx[off]) mx[off] = fdiff(c.out[k], ref[k]);
                for (size_t i = 0; i < (size_t)FW * FH * 4; i++)
                    ss += ((double)c.out[k][i] - ref[k][i]) * ((double)c.out[k][i] - ref[k][i]);
                rms[off] += sqrt(ss / ((double)FW * FH * 4)) / FRAMES;
            }
            for (int k = 0; k < FRAMES; k++) free(c.out[k]);
        }
        cr_log_info("ert across bricks, head opaque, p=8 %s: max %.3g rms %.3g from one process (per brick only: "
                    "max %.3g rms %.3g)", strat[si], mx[0], rms[0], mx[1], rms[1]);
        cr_expect_leq(mx[0], 1.0 - rp.ert + 1e-5, "%s: %g from one process", strat[si], mx[0]);
        cr_expect_leq(rms[0], rms[1], "%s: across bricks (%g) is not closer than per brick (%g)", strat[si], rms[0],
                      rms[1]);
        cr_expect_gt(mx[1], 1e-4, "%s: the scene never terminates inside a brick (per brick only: %g)", strat[si],
                     mx[1]);
    }
    for (int k = 0; k < FRAMES; k++) free(ref[k]);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(vol);
}
