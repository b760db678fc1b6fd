/*
 * test_sparse.c - sparse image pieces end to end: for every strategy, on
 * shm at p = 1, 4, 8 and once on zmq and mpi, compositing with sparse pieces
 * gives bitwise the same final image as with dense pieces (comp_check
 * --compare-dense, which also checks both against a one-process composite)
 * on synthetic images with 0, 50 and 90% empty pixels per row and on real
 * renders of the embedded head; a half-empty image sends under 60% of the
 * dense bytes, a 0%-empty one falls back to dense (within 1%), a 90%-empty
 * one under 20%. Each job runs under a time bound; no /dev/shm segment may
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

#define JOB_BOUND_MS 120000

struct sp_param {
    char backend[8];
    int p;
};

static void sp_skip_unavailable(const char *backend)
{
    if (!pvr_transport_available(backend)) cr_skip_test("backend %s is not built in", backend);
    if (strcmp(backend, "mpi") == 0 && !pvrt_have_mpirun()) cr_skip_test("mpirun is not in PATH");
}

/* Runs comp_check on p ranks of backend with extra args (NULL-terminated);
 * expects exit 0 and, when p > 1, "identical yes" for every strategy. */
static void sp_run(const char *backend, int p, const char *const *extra)
{
    const char *args[64];
    char prefix[160];
    pvrt_result r;
    int n = 0, i;
    args[n++] = "--compare-dense";
    for (i = 0; extra && extra[i] && n < 62; i++) args[n++] = extra[i];
    args[n] = NULL;
    cr_assert_eq(pvrt_run_job(backend, p, "tests/progs/comp_check", args, JOB_BOUND_MS, &r), 0);
    cr_expect(!r.timed_out, "%s p=%d timed out:\n%s", backend, p, r.out);
    cr_expect_eq(r.exit_code, 0, "%s p=%d exited %d:\n%s", backend, p, r.exit_code, r.out);
    if (r.exit_code == 0 && r.out) {
        static const char *const strat[] = {"serial", "direct-send", "binary-swap", "radix-k", "radix-k:2"};
        for (i = 0; i < 5; i++) {
            char want[64];
            snprintf(want, sizeof want, "compare: %s p %d identical yes", strat[i], p);
            cr_expect(strstr(r.out, want) != NULL, "%s p=%d: no '%s' in:\n%s", backend, p, want, r.out);
        }
    }
    /* this job's segments only (other jobs may run beside a test run); only
     * shm jobs make segments and print their job id, and counting every
     * "pvr-" entry would see other jobs' live segments */
    if (pvrt_job_shm_prefix(r.out, "job ", prefix, sizeof prefix))
        cr_expect_eq(pvrt_shm_count(prefix, NULL, 0), 0, "a /dev/shm segment (%s*) was left behind", prefix);
    else
        cr_expect(strcmp(backend, "shm") != 0, "shm p=%d: no job id in the output:\n%s", p, r.out);
    pvrt_result_free(&r);
}

ParameterizedTestParameters(sparse, same_image_fewer_bytes)
{
    static struct sp_param params[] = {{"shm", 1}, {"shm", 4}, {"shm", 8}, {"zmq", 4}, {"mpi", 4}};
    return cr_make_param_array(struct sp_param, params, sizeof params / sizeof params[0]);
}

ParameterizedTest(struct sp_param *sp, sparse, same_image_fewer_bytes, .timeout = 400)
{
    static const char *const half[] = {"--empty-pct", "50", "--size", "256x96", "--max-ratio", "0.6", NULL};
    static const char *const none[] = {"--empty-pct", "0", "--size", "96x64", "--min-ratio", "0.99",
                                       "--max-ratio", "1.01", NULL};
    static const char *const most[] = {"--empty-pct", "90", "--size", "160x72", "--max-ratio", "0.2", NULL};
    static const char *const rects[] = {"--empty", "--size", "61x43", "--seed", "5", NULL};
    /* exact byte counts: binary-swap, direct-send, radix-k (its default
     * groups, pairs, and one group of p, direct-send's special case) */
    static const char *const full[] = {"--full", "--size", "64x48", "--strategies",
                                       "serial,direct-send,binary-swap,radix-k,radix-k:2,radix-k:16", NULL};
    static const char *const head[] = {"--scene", "builtin:head", "--size", "96x80", NULL};
    static const char *const headop[] = {"--scene", "builtin:head", "--tf", "opaque", "--size", "80x96", "--seed", "3",
                                         NULL};
    sp_skip_unavailable(sp->backend);
    sp_run(sp->backend, sp->p, half);
    sp_run(sp->backend, sp->p, none);
    sp_run(sp->backend, sp->p, most);
    sp_run(sp->backend, sp->p, rects);
    sp_run(sp->backend, sp->p, full);
    sp_run(sp->backend, sp->p, head);
    sp_run(sp->backend, sp->p, headop);
}

/* The frame loop's switch, as a user reaches it: pvr-render --no-sparse
 * (pvr_ctx_set_composite_flags(PVR_COMPOSITE_DENSE)) on 4 shm ranks,
 * copying pieces through the transport (--no-in-place), must send more
 * bytes than the sparse default on the head (whose partial images have
 * empty pixels), and give bitwise the same image. */
static unsigned long long sp_bytes_sent(const char *json)
{
    const char *k = json ? strstr(json, "\"bytes_sent_total\": ") : NULL;
    return k ? strtoull(k + strlen("\"bytes_sent_total\": "), NULL, 10) : 0;
}

Test(sparse, ctx_flag_reaches_the_compositor, .timeout = 300)
{
    char dir[] = "/tmp/pvr-sparseflag-XXXXXX", a[96], b[96];
    const char *const sparse_args[] = {"builtin:head", "-s", "128x128", "--no-in-place", "--json", "-o", a, NULL};
    const char *const dense_args[] = {"builtin:head", "-s", "128x128", "--no-in-place", "--json", "--no-sparse",
                                      "-o", b, NULL};
    pvrt_result rs, rd;
    pvr_image *ia = NULL, *ib = NULL;
    unsigned long long bs, bd;
    sp_skip_unavailable("shm");
    cr_assert(mkdtemp(dir));
    snprintf(a, sizeof a, "%s/sparse.exr", dir);
    snprintf(b, sizeof b, "%s/dense.exr", dir);
    cr_assert_eq(pvrt_run_job("shm", 4, "bin/pvr-render", sparse_args, JOB_BOUND_MS, &rs), 0);
    cr_assert_eq(pvrt_run_job("shm", 4, "bin/pvr-render", dense_args, JOB_BOUND_MS, &rd), 0);
    cr_assert_eq(rs.exit_code, 0, "%s", rs.out);
    cr_assert_eq(rd.exit_code, 0, "%s", rd.out);
    bs = sp_bytes_sent(rs.out);
    bd = sp_bytes_sent(rd.out);
    cr_expect(bs > 0 && bd > 0, "no byte counts in:\n%s\n%s", rs.out, rd.out);
    cr_expect(bd > bs, "--no-sparse sent %llu bytes, the sparse default %llu: the flag did not reach the compositor",
              bd, bs);
    cr_assert_eq(pvr_image_read(a, &ia, NULL), PVR_OK);
    cr_assert_eq(pvr_image_read(b, &ib, NULL), PVR_OK);
    cr_expect_eq(pvr_image_max_abs_diff(ia, ib), 0.0, "dense and sparse pieces gave different images");
    pvr_image_destroy(ia);
    pvr_image_destroy(ib);
    pvrt_result_free(&rs);
    pvrt_result_free(&rd);
    {
        char cmd[160];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
        if (system(cmd) != 0) cr_log_warn("cannot remove %s", dir);
    }
}
