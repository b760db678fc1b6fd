/*
 * test_dist.c - distributed rendering end to end: the final image of every
 * strategy on every backend and process count equals the single-process
 * render of the whole volume within 1e-5 (dist_check), and the compositors
 * agree with a one-process composite of synthetic images, with binary-swap
 * sending exactly N (1 - 1/p) pixels for a full-image footprint
 * (comp_check); on shm and mpi (one node: shared windows) also with pixels
 * read in place from shared images (which dist_check's pvr_ctx uses there
 * by default), alone and mixed with ranks that copy. Each job runs under a time bound; no /dev/shm segment may
 * remain afterwards.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "support/launch.h"

#define JOB_BOUND_MS 180000

struct job_param {
    char backend[8];
    int p;
};

static void skip_unavailable(const char *backend)
{
    if (!pvr_transport_available(backend)) cr_skip_test("backend %s is not built in", backend);
    if (strcmp(backend, "mpi") == 0 && !pvrt_have_mpirun()) cr_skip_test("mpirun is not in PATH");
}

/* Runs PROG on p ranks of backend with extra args (NULL-terminated). */
static void run_job(const char *backend, int p, const char *prog, const char *const *extra)
{
    char prefix[160];
    pvrt_result r;
    cr_assert_eq(pvrt_run_job(backend, p, prog, extra, JOB_BOUND_MS, &r), 0);
    cr_expect(!r.timed_out, "%s p=%d %s timed out:\n%s", backend, p, prog, r.out);
    cr_expect_eq(r.exit_code, 0, "%s p=%d %s exited %d:\n%s", backend, p, prog, r.exit_code, r.out);
    /* this job's segments only (other jobs may run beside a test run);
     * mpi jobs have no job id and make no pvr- segments */
    if (pvrt_job_shm_prefix(r.out, "job ", prefix, sizeof prefix))
        cr_expect_eq(pvrt_shm_count(prefix, NULL, 0), 0, "a /dev/shm segment (%s*) was left behind", prefix);
    pvrt_result_free(&r);
}

ParameterizedTestParameters(dist, every_strategy_backend_p)
{
    static struct job_param params[3 * 7];
    static const char *const be[] = {"shm", "zmq", "mpi"};
    static const int ps[] = {1, 2, 3, 4, 5, 8, 16};
    size_t i, j, n = 0;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 7; j++) {
            snprintf(params[n].backend, sizeof params[n].backend, "%s", be[i]);
            params[n].p = ps[j];
            n++;
        }
    return cr_make_param_array(struct job_param, params, n);
}

/* Spherical shells of 40^3 voxels: every brick boundary cuts shells. */
ParameterizedTest(struct job_param *jp, dist, every_strategy_backend_p, .timeout = 400)
{
    static const char *const args[] = {"--scene", "builtin:shells:40", "--size", "72x64", NULL};
    static const char *const cargs[] = {"--full", "--size", "64x48", NULL};
    static const char *const sargs[] = {"--empty", "--size", "61x43", "--seed", "5", NULL};
    skip_unavailable(jp->backend);
    run_job(jp->backend, jp->p, "tests/progs/dist_check", args);
    if (jp->p > 1) {
        run_job(jp->backend, jp->p, "tests/progs/comp_check", cargs);
        run_job(jp->backend, jp->p, "tests/progs/comp_check", sargs);
    }
    if (jp->p > 1 && strcmp(jp->backend, "zmq") != 0) { /* shm, and mpi on one node */
        /* pixels read in place from shared images: alone (with the exact
         * binary-swap count of bytes read in place), and mixed with ranks
         * that send through the rings or keep private images */
        static const char *const iargs[] = {"--full", "--shared", "--size", "64x48", NULL};
        static const char *const margs[] = {"--empty", "--shared", "--mixed", "--size", "61x43", "--seed", "5", NULL};
        run_job(jp->backend, jp->p, "tests/progs/comp_check", iargs);
        run_job(jp->backend, jp->p, "tests/progs/comp_check", margs);
    }
}

struct view_param {
    int p;
    char shading[8];
    char tf[12];
    int ortho;
};

ParameterizedTestParameters(dist, shading_tf_projection)
{
    static struct view_param params[2 * 3 * 2 * 2];
    static const char *const sh[] = {"phong", "gouraud", "none"}, *const tf[] = {"opaque", "transparent"};
    static const int ps[] = {3, 8};
    size_t a, b, c, d, n = 0;
    for (a = 0; a < 2; a++)
        for (b = 0; b < 3; b++)
            for (c = 0; c < 2; c++)
                for (d = 0; d < 2; d++) {
                    params[n].p = ps[a];
                    snprintf(params[n].shading, sizeof params[n].shading, "%s", sh[b]);
                    snprintf(params[n].tf, sizeof params[n].tf, "%s", tf[c]);
                    params[n].ortho = (int)d;
                    n++;
                }
    return cr_make_param_array(struct view_param, params, n);
}

/* The embedded head (real data, anisotropic spacing) at p = 3 and 8. */
ParameterizedTest(struct view_param *vp, dist, shading_tf_projection, .timeout = 200)
{
    const char *args[16];
    int n = 0;
    skip_unavailable("shm");
    args[n++] = "--scene"; args[n++] = "builtin:head";
    args[n++] = "--shading"; args[n++] = vp->shading;
    args[n++] = "--tf"; args[n++] = vp->tf;
    args[n++] = "--az"; args[n++] = "160";
    if (vp->ortho) args[n++] = "--ortho";
    args[n] = NULL;
    run_job("shm", vp->p, "tests/progs/dist_check", args);
}

/* Balanced bricks (and jitter) on shm: the bricks move to balance the
 * head's non-empty macrocells (and then by measured times), the image
 * stays the one-process one. */
Test(dist, balanced_bricks_and_jitter, .timeout = 300)
{
    static const char *const cost[] = {"--scene", "builtin:head", "--tf", "opaque", "--balance", "cost", NULL};
    static const char *const timed[] = {"--scene", "builtin:head", "--balance", "time", "--jitter", "--rate", "0.7",
                                        NULL};
    static const char *const jit[] = {"--scene", "builtin:shells:40", "--jitter", NULL};
    static const int ps[] = {2, 3, 8};
    size_t i;
    skip_unavailable("shm");
    for (i = 0; i < sizeof ps / sizeof ps[0]; i++) {
        run_job("shm", ps[i], "tests/progs/dist_check", cost);
        run_job("shm", ps[i], "tests/progs/dist_check", timed);
    }
    run_job("shm", 3, "tests/progs/dist_check", jit);
}

Test(dist, eye_inside_the_volume, .timeout = 200)
{
    static const char *const a[] = {"--zoom", "5", "--shading", "phong", NULL};
    static const char *const b[] = {"--zoom", "3.5", "--ortho", "--shading", "gouraud", "--az", "200", NULL};
    skip_unavailable("shm");
    run_job("shm", 3, "tests/progs/dist_check", a);
    run_job("shm", 8, "tests/progs/dist_check", a);
    run_job("shm", 8, "tests/progs/dist_check", b);
}

Test(dist, ranks_whose_bricks_cover_no_pixel, .timeout = 200)
{
    /* a narrow orthographic view of one corner column: most bricks are
     * outside it and must take part with nothing to give */
    static const char *const a[] = {"--ortho", "--lookat", "0.2,-1,0.2,0.2,0.5,0.2", "--min-idle", "4", NULL};
    static const char *const b[] = {"--lookat", "0.15,-0.6,0.15,0.15,0.5,0.15", "--min-idle", "1", NULL};
    skip_unavailable("shm");
    run_job("shm", 8, "tests/progs/dist_check", a);
    run_job("shm", 3, "tests/progs/dist_check", b);
    skip_unavailable("mpi");
    run_job("mpi", 8, "tests/progs/dist_check", a);
}

/* Pre-integrated segments straddle brick boundaries: still p-invariant. */
Test(dist, preintegration_across_bricks, .timeout = 200)
{
    static const char *const a[] = {"--preint", "--rate", "0.8", "--shading", "phong", NULL};
    static const char *const b[] = {"--preint", "--shading", "gouraud", "--ortho", "--tf", "opaque", NULL};
    static const char *const c[] = {"--preint", "--shading", "none", "--zoom", "4", NULL};
    static const char *const d[] = {"--light", "1,0.5,-1", "--shading", "gouraud", NULL};
    skip_unavailable("shm");
    run_job("shm", 4, "tests/progs/dist_check", d); /* a fixed light reaches every rank */
    run_job("shm", 3, "tests/progs/dist_check", a);
    run_job("shm", 8, "tests/progs/dist_check", b);
    run_job("shm", 5, "tests/progs/dist_check", c);
}

/* Skipping on (empty space, tight footprints, sparse pieces) against the
 * plain one-process render at 1e-6, p in {1, 4, 8}, every strategy. */
Test(dist, skipping_never_changes_the_image, .timeout = 300)
{
    static const char *const o[] = {"--scene", "builtin:head", "--tf", "opaque", "--shading", "phong", "--tol", "1e-6", NULL};
    static const char *const t[] = {"--scene", "builtin:head", "--tf", "transparent", "--shading", "gouraud", "--tol", "1e-6",
                                    NULL};
    static const char *const o2[] = {"--scene", "builtin:head", "--tf", "opaque", "--shading", "gouraud", "--tol", "1e-6",
                                     NULL};
    static const char *const t2[] = {"--scene", "builtin:head", "--tf", "transparent", "--shading", "phong", "--tol",
                                     "1e-6", NULL};
    static const int ps[] = {1, 4, 8};
    int i;
    skip_unavailable("shm");
    for (i = 0; i < 3; i++) {
        run_job("shm", ps[i], "tests/progs/dist_check", o);
        run_job("shm", ps[i], "tests/progs/dist_check", t);
        run_job("shm", ps[i], "tests/progs/dist_check", o2);
        run_job("shm", ps[i], "tests/progs/dist_check", t2);
    }
}

/*
 * The README's p-invariance claim with the defaults a user gets: early ray
 * termination stays on (a back brick cannot know the front's opacity), so
 * the image may move by up to 1 - ert per channel, never more; with
 * --ert 1 it is the 1e-5 claim above. pvr-render itself, head 64x64,
 * default everything, p = 2, 3, 5, 8 on shm against one process.
 */
Test(dist, cli_default_ert_bound, .timeout = 400)
{
    static const int ps[] = {2, 3, 5, 8};
    char dir[] = "/tmp/pvr-pinv-XXXXXX", ref[128], out[128], render[512], run[512];
    pvr_render_params def;
    pvr_image *a = NULL, *b = NULL;
    size_t i;
    pvr_render_params_default(&def);
    cr_assert(def.ert < 1, "the default has early termination on");
    cr_assert(mkdtemp(dir));
    snprintf(ref, sizeof ref, "%s/p1.exr", dir);
    pvrt_build_path(render, sizeof render, "bin/pvr-render");
    pvrt_build_path(run, sizeof run, "bin/pvr-run");
    {
        char *argv[] = {render, (char *)"builtin:head", (char *)"-s", (char *)"64x64", (char *)"-q", (char *)"-o", ref, NULL};
        pvrt_result r;
        cr_assert_eq(pvrt_run(argv, NULL, JOB_BOUND_MS, &r), 0);
        cr_assert_eq(r.exit_code, 0, "%s", r.out);
        pvrt_result_free(&r);
    }
    cr_assert_eq(pvr_image_read(ref, &a, NULL), PVR_OK);
    for (i = 0; i < sizeof ps / sizeof ps[0]; i++) {
        char np[8];
        char *argv[] = {run, (char *)"-n", np, (char *)"-t", (char *)"shm", (char *)"--", render,
                        (char *)"builtin:head", (char *)"-s", (char *)"64x64", (char *)"-q", (char *)"-o", out, NULL};
        pvrt_result r;
        double d;
        snprintf(np, sizeof np, "%d", ps[i]);
        snprintf(out, sizeof out, "%s/p%d.exr", dir, ps[i]);
        cr_assert_eq(pvrt_run(argv, NULL, JOB_BOUND_MS, &r), 0);
        cr_assert_eq(r.exit_code, 0, "p=%d: %s", ps[i], r.out);
        pvrt_result_free(&r);
        cr_assert_eq(pvr_image_read(out, &b, NULL), PVR_OK);
        d = pvr_image_max_abs_diff(a, b);
        cr_expect(d <= 1.0 - def.ert + 1e-6, "p=%d moved the image by %g > 1 - ert = %g", ps[i], d, 1.0 - def.ert);
        pvr_image_destroy(b);
        b = NULL;
    }
    pvr_image_destroy(a);
    {
        char cmd[160];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
        if (system(cmd) != 0) cr_log_warn("cannot remove %s", dir);
    }
}

/* --wire: pixels between ranks as float16 or 8-bit reach the final image
 * within the format's rounding (f16: 2^-11 relative, a few steps of blending
 * below 4e-3; u8: 1/510 a step, below 3e-2 after blending), float32 stays
 * exact, and the flag takes effect (an 8-bit wire changes the image). Copy
 * path (--no-in-place) so the pixels do travel through the transport. */
Test(dist, cli_wire_formats, .timeout = 400)
{
    static const char *const wire[] = {"f32", "f16", "u8"};
    static const double bound[] = {1e-5, 4e-3, 3e-2};
    char dir[] = "/tmp/pvr-wire-XXXXXX", ref[128], out[128], render[512], run[512];
    pvr_image *a = NULL, *b = NULL;
    double d[3];
    size_t i;
    skip_unavailable("shm");
    cr_assert(mkdtemp(dir));
    snprintf(ref, sizeof ref, "%s/p1.exr", dir);
    pvrt_build_path(render, sizeof render, "bin/pvr-render");
    pvrt_build_path(run, sizeof run, "bin/pvr-run");
    {
        char *argv[] = {render, (char *)"builtin:head", (char *)"-s", (char *)"64x64", (char *)"--ert", (char *)"1",
                        (char *)"--tf", (char *)"transparent", (char *)"-q", (char *)"-o", ref, NULL};
        pvrt_result r;
        cr_assert_eq(pvrt_run(argv, NULL, JOB_BOUND_MS, &r), 0);
        cr_assert_eq(r.exit_code, 0, "%s", r.out);
        pvrt_result_free(&r);
    }
    cr_assert_eq(pvr_image_read(ref, &a, NULL), PVR_OK);
    for (i = 0; i < 3; i++) {
        char *argv[] = {run, (char *)"-n", (char *)"3", (char *)"-t", (char *)"shm", (char *)"--", render,
                        (char *)"builtin:head", (char *)"-s", (char *)"64x64", (char *)"--ert", (char *)"1",
                        (char *)"--tf", (char *)"transparent", (char *)"--no-in-place", (char *)"--wire",
                        (char *)wire[i], (char *)"-q", (char *)"-o", out, NULL};
        pvrt_result r;
        snprintf(out, sizeof out, "%s/%s.exr", dir, wire[i]);
        cr_assert_eq(pvrt_run(argv, NULL, JOB_BOUND_MS, &r), 0);
        cr_assert_eq(r.exit_code, 0, "--wire %s: %s", wire[i], r.out);
        pvrt_result_free(&r);
        cr_assert_eq(pvr_image_read(out, &b, NULL), PVR_OK);
        d[i] = pvr_image_max_abs_diff(a, b);
        cr_log_info("--wire %s: max difference from one process %g", wire[i], d[i]);
        cr_expect(d[i] <= bound[i], "--wire %s moved the image by %g > %g", wire[i], d[i], bound[i]);
        pvr_image_destroy(b);
        b = NULL;
    }
    cr_expect(d[2] > 1e-4, "--wire u8 left the image as float32 made it (%g): the flag had no effect", d[2]);
    pvr_image_destroy(a);
    {
        char cmd[160];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
        if (system(cmd) != 0) cr_log_warn("cannot remove %s", dir);
    }
}
