/*
 * test_loop.c - the loop transport against the transport contract.
 *
 * The conformance program's cases (tests/progs/conform.c: per (source, tag)
 * order, sizes from 0 bytes to 64 MiB, sendrecv rings, one-sided put/get,
 * fence, notify/wait, load/store windows, barrier ordering, bcast/gatherv,
 * PVR_EPROTO without a write past the cap) run unchanged on every thread of
 * a loop job, at p = 1, 2, 3, 4, 8, with and without PVR_CAP_LOADSTORE, and
 * through a count-only fault wrapper (which must be transparent). Then the
 * loop-only parts: how a job is opened and refused, a lost peer (closed
 * transport) seen at once, a barrier that gave up not counted, timeouts,
 * exact receive-capacity boundaries. Single-threaded cases drive several
 * ranks of one job from one thread (sends never block).
 */
#define PVR_CONFORM_NO_MAIN
#include "progs/conform.c"

#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <pthread.h>

#include "inproc.h"

#define LOOP_BOUND_MS 120000

typedef struct conf_run {
    pvr_loop_job *job;
    int wrap;
    int failures[IP_MAXP];
    int opened[IP_MAXP];
    char err[IP_MAXP][PVR_ERR_MAX + 16];
} conf_run;

static void conf_rank(int rank, void *arg)
{
    conf_run *cr = arg;
    pvr_err err = {{0}};
    pvr_transport *t = ip_open(cr->job, rank, 20000, &err);
    if (!t) {
        snprintf(cr->err[rank], sizeof cr->err[rank], "%s", err.msg);
        return;
    }
    if (cr->wrap) {
        pvr_transport *w = NULL;
        if (pvr_transport_fault_wrap(t, NULL, &w, &err) != PVR_OK) {
            snprintf(cr->err[rank], sizeof cr->err[rank], "wrap: %s", err.msg);
            pvr_transport_close(t);
            return;
        }
        t = w;
    }
    cr->opened[rank] = 1;
    cr->failures[rank] = conform_run(t, cr->wrap ? "fault(loop)" : "loop", NULL);
    pvr_transport_close(t);
}

struct loop_conf_param {
    int p;
    unsigned flags;
    int wrap;
};

ParameterizedTestParameters(loop, conformance)
{
    static struct loop_conf_param params[] = {
        {1, 0, 0}, {2, 0, 0}, {3, 0, 0}, {4, 0, 0}, {8, 0, 0},
        {3, PVR_LOOP_NO_LOADSTORE, 0}, {4, 0, 1}, {3, PVR_LOOP_NO_LOADSTORE, 1},
    };
    return cr_make_param_array(struct loop_conf_param, params, sizeof params / sizeof params[0]);
}

ParameterizedTest(struct loop_conf_param *prm, loop, conformance, .timeout = 300)
{
    conf_run cr;
    memset(&cr, 0, sizeof cr);
    cr.wrap = prm->wrap;
    cr_assert_eq(pvr_loop_job_create(prm->p, prm->flags, &cr.job), PVR_OK);
    cr_assert(ip_run_threads(prm->p, conf_rank, &cr, LOOP_BOUND_MS), "p=%d: a rank did not end within %d ms",
              prm->p, LOOP_BOUND_MS);
    pvr_loop_job_release(cr.job);
    for (int r = 0; r < prm->p; r++) {
        cr_expect(cr.opened[r], "rank %d did not open: %s", r, cr.err[r]);
        cr_expect_eq(cr.failures[r], 0, "p=%d flags %u wrap %d: rank %d had %d conformance failure(s) (stderr)",
                     prm->p, prm->flags, prm->wrap, r, cr.failures[r]);
    }
    cr_expect_eq(pvr_loop_jobs_live(), 0, "the job was not freed after every rank closed");
}

/* --- opening ----------------------------------------------------------------- */

Test(loop, listed_and_always_available)
{
    const char *const *n = pvr_transport_names();
    int found = 0;
    for (; *n; n++) found |= strcmp(*n, "loop") == 0;
    cr_expect(found, "pvr_transport_names lacks loop");
    cr_expect(pvr_transport_available("loop"));
}

Test(loop, one_rank_without_a_job)
{
    pvr_transport *t = NULL;
    pvr_err err = {{0}};
    unsigned char m[3] = {7, 8, 9}, got[8];
    size_t len = 0;
    cr_assert_eq(pvr_transport_open("loop", NULL, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_transport_rank(t), 0);
    cr_expect_eq(pvr_transport_size(t), 1);
    cr_expect_str_eq(pvr_transport_name(t), "loop");
    cr_expect_eq(pvr_transport_caps(t) & PVR_CAP_LOADSTORE, PVR_CAP_LOADSTORE);
    cr_expect_eq(pvr_send(t, 0, 1, m, 3), PVR_OK);
    cr_expect_eq(pvr_recv(t, 0, 1, got, sizeof got, &len), PVR_OK);
    cr_expect_eq(len, 3);
    cr_expect_arr_eq(got, m, 3);
    cr_expect_eq(pvr_barrier(t), PVR_OK);
    /* nothing queued from ourselves: nobody else can send it */
    cr_expect_eq(pvr_recv(t, 0, 2, got, sizeof got, &len), PVR_ETIMEDOUT);
    cr_expect_eq(pvr_send(t, 0, 1, m, 3), PVR_ESTATE, "errors are sticky");
    pvr_transport_close(t);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

Test(loop, refuses_bad_opens)
{
    pvr_loop_job *job = NULL;
    pvr_transport_config cfg;
    pvr_transport *t = NULL, *t0 = NULL;
    pvr_err err = {{0}};
    cr_expect_eq(pvr_loop_job_create(0, 0, &job), PVR_EINVAL);
    cr_expect_eq(pvr_loop_job_create(PVR_LOOP_MAX_RANKS + 1, 0, &job), PVR_EINVAL);
    cr_expect_eq(pvr_loop_job_create(2, 0x80, &job), PVR_EINVAL);
    cr_expect_null(job);
    pvr_transport_config_default(&cfg);
    cfg.rank = 0;
    cfg.size = 2;
    cr_expect_eq(pvr_transport_open("loop", &cfg, &t, &err), PVR_EINVAL, "2 ranks need a job");
    cr_expect(strstr(err.msg, "pvr_loop_job_create") != NULL, "message: %s", err.msg);
    cr_assert_eq(pvr_loop_job_create(2, 0, &job), PVR_OK);
    cfg.loop_job = job;
    cfg.size = 3;
    cr_expect_eq(pvr_transport_open("loop", &cfg, &t, &err), PVR_EINVAL, "size differs from the job's");
    cfg.size = 0;
    cfg.rank = 2;
    cr_expect_eq(pvr_transport_open("loop", &cfg, &t, &err), PVR_EINVAL, "rank out of range");
    cfg.rank = 0;
    cr_assert_eq(pvr_transport_open("loop", &cfg, &t0, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_transport_size(t0), 2);
    cr_expect_eq(pvr_transport_open("loop", &cfg, &t, &err), PVR_ESTATE, "rank 0 twice");
    cr_expect_null(t);
    /* the refused open did not take rank 0 away from its owner */
    cr_expect_eq(pvr_send(t0, 0, 5, NULL, 0), PVR_OK);
    pvr_transport_close(t0);
    cr_expect_eq(pvr_transport_open("loop", &cfg, &t, &err), PVR_ESTATE, "rank 0 again after close");
    pvr_loop_job_release(job);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

/* --- single-threaded: several ranks of one job from one thread ------------------ */

static void open_ranks(pvr_loop_job **job, int p, unsigned flags, int timeout_ms, pvr_transport **t)
{
    pvr_err err = {{0}};
    cr_assert_eq(pvr_loop_job_create(p, flags, job), PVR_OK);
    for (int r = 0; r < p; r++) {
        t[r] = ip_open(*job, r, timeout_ms, &err);
        cr_assert_not_null(t[r], "open rank %d: %s", r, err.msg);
    }
    pvr_loop_job_release(*job); /* the ranks keep it */
}

Test(loop, capacity_boundaries)
{
    pvr_loop_job *job;
    pvr_transport *t[2];
    unsigned char m[16], b[32];
    size_t len = 0;
    for (int i = 0; i < 16; i++) m[i] = (unsigned char)(i + 1);
    open_ranks(&job, 2, 0, 5000, t);
    /* exactly cap: the message, its real length */
    cr_assert_eq(pvr_send(t[1], 0, 3, m, 16), PVR_OK);
    memset(b, 0xa5, sizeof b);
    cr_expect_eq(pvr_recv(t[0], 1, 3, b, 16, &len), PVR_OK);
    cr_expect_eq(len, 16);
    cr_expect_arr_eq(b, m, 16);
    cr_expect_eq(b[16], 0xa5, "a byte past the message was written");
    /* a shorter message into a larger buffer */
    cr_assert_eq(pvr_send(t[1], 0, 3, m, 5), PVR_OK);
    cr_expect_eq(pvr_recv(t[0], 1, 3, b, sizeof b, &len), PVR_OK);
    cr_expect_eq(len, 5);
    /* cap + 1 bytes: PVR_EPROTO, nothing written */
    cr_assert_eq(pvr_send(t[1], 0, 4, m, 16), PVR_OK);
    memset(b, 0xa5, sizeof b);
    cr_expect_eq(pvr_recv(t[0], 1, 4, b, 15, &len), PVR_EPROTO);
    for (int i = 0; i < 32; i++) cr_expect_eq(b[i], 0xa5, "byte %d written by a refused receive", i);
    cr_expect(strstr(pvr_transport_errmsg(t[0]), "exceeds") != NULL, "%s", pvr_transport_errmsg(t[0]));
    cr_expect_eq(pvr_recv(t[0], 1, 4, b, 16, &len), PVR_ESTATE, "sticky");
    pvr_transport_close(t[0]);
    pvr_transport_close(t[1]);
    cr_expect_eq(pvr_loop_jobs_live(), 0, "queued messages and the job are freed by the closes");
}

Test(loop, per_source_and_tag_order)
{
    pvr_loop_job *job;
    pvr_transport *t[3];
    int v, i;
    size_t len;
    open_ranks(&job, 3, 0, 5000, t);
    for (i = 0; i < 6; i++) {
        v = 100 + i;
        cr_assert_eq(pvr_send(t[1], 0, i % 2, &v, sizeof v), PVR_OK);
        v = 200 + i;
        cr_assert_eq(pvr_send(t[2], 0, i % 2, &v, sizeof v), PVR_OK);
    }
    /* tag 1 of rank 2 first, then tag 0 of rank 1, ...: each stream in order */
    for (i = 1; i < 6; i += 2) {
        cr_assert_eq(pvr_recv(t[0], 2, 1, &v, sizeof v, &len), PVR_OK);
        cr_expect_eq(v, 200 + i);
    }
    for (i = 0; i < 6; i += 2) {
        cr_assert_eq(pvr_recv(t[0], 1, 0, &v, sizeof v, &len), PVR_OK);
        cr_expect_eq(v, 100 + i);
    }
    for (i = 0; i < 6; i += 2) {
        cr_assert_eq(pvr_recv(t[0], 2, 0, &v, sizeof v, &len), PVR_OK);
        cr_expect_eq(v, 200 + i);
    }
    for (i = 1; i < 6; i += 2) {
        cr_assert_eq(pvr_recv(t[0], 1, 1, &v, sizeof v, &len), PVR_OK);
        cr_expect_eq(v, 100 + i);
    }
    /* notify and data of the same tag are different streams */
    cr_assert_eq(pvr_notify(t[1], 0, 9), PVR_OK);
    v = 7;
    cr_assert_eq(pvr_send(t[1], 0, 9, &v, sizeof v), PVR_OK);
    cr_expect_eq(pvr_recv(t[0], 1, 9, &v, sizeof v, &len), PVR_OK);
    cr_expect_eq(pvr_wait(t[0], 1, 9), PVR_OK);
    for (i = 0; i < 3; i++) pvr_transport_close(t[i]);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

Test(loop, closed_peer_is_lost_at_once)
{
    pvr_loop_job *job;
    pvr_transport *t[3];
    int v = 42;
    size_t len;
    /* an hour: only the close can end these waits within the test's time */
    open_ranks(&job, 3, 0, 3600 * 1000, t);
    cr_assert_eq(pvr_send(t[1], 0, 1, &v, sizeof v), PVR_OK);
    pvr_transport_close(t[1]);
    v = 0;
    cr_expect_eq(pvr_recv(t[0], 1, 1, &v, sizeof v, &len), PVR_OK, "sent before the close: delivered");
    cr_expect_eq(v, 42);
    cr_expect_eq(pvr_recv(t[0], 1, 1, &v, sizeof v, &len), PVR_EPEERLOST);
    cr_expect(strstr(pvr_transport_errmsg(t[0]), "rank 1") != NULL, "%s", pvr_transport_errmsg(t[0]));
    cr_expect_eq(pvr_send(t[2], 1, 1, &v, sizeof v), PVR_EPEERLOST, "send to a closed rank");
    pvr_transport_close(t[2]);
    pvr_transport_close(t[0]);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

Test(loop, timeouts)
{
    pvr_loop_job *job;
    pvr_transport *t[2];
    int v;
    size_t len;
    double t0;
    open_ranks(&job, 2, 0, 40, t);
    t0 = ip_now_ms();
    cr_expect_eq(pvr_recv(t[0], 1, 1, &v, sizeof v, &len), PVR_ETIMEDOUT);
    cr_expect_geq(ip_now_ms() - t0, 39.0, "gave up before the timeout");
    cr_expect(strstr(pvr_transport_errmsg(t[0]), "rank 1") != NULL, "%s", pvr_transport_errmsg(t[0]));
    cr_expect_eq(pvr_barrier(t[1]), PVR_ETIMEDOUT);
    cr_expect_eq(pvr_wait(t[1], 0, 1), PVR_ESTATE);
    pvr_transport_close(t[0]);
    pvr_transport_close(t[1]);
}

/* A barrier that gave up must not count: the others cannot pass it. */
typedef struct bar_run {
    pvr_transport *t[3];
    pvr_status st[3];
} bar_run;

static void bar_rank(int rank, void *arg)
{
    bar_run *b = arg;
    b->st[rank] = pvr_barrier(b->t[rank]);
}

Test(loop, barrier_withdraws_a_rank_that_gave_up)
{
    pvr_loop_job *job;
    bar_run b;
    memset(&b, 0, sizeof b);
    open_ranks(&job, 3, 0, 30, b.t);
    cr_assert_eq(pvr_barrier(b.t[0]), PVR_ETIMEDOUT, "alone at the barrier");
    /* rank 0 stays open (failed): ranks 1 and 2 arrive and must time out */
    pvr_transport_set_timeout(b.t[1], 200);
    pvr_transport_set_timeout(b.t[2], 200);
    /* rank 0's call is refused at once (failed handle); 1 and 2 wait */
    cr_assert(ip_run_threads(3, bar_rank, &b, 60000));
    cr_expect_eq(b.st[0], PVR_ESTATE, "rank 0 is failed");
    cr_expect_eq(b.st[1], PVR_ETIMEDOUT, "rank 1 passed a barrier rank 0 had left: %s", pvr_status_name(b.st[1]));
    cr_expect_eq(b.st[2], PVR_ETIMEDOUT, "rank 2 passed a barrier rank 0 had left: %s", pvr_status_name(b.st[2]));
    for (int r = 0; r < 3; r++) pvr_transport_close(b.t[r]);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

/* expose with lengths that differ: PVR_EINVAL on every rank */
typedef struct exp_run {
    pvr_loop_job *job;
    pvr_status st[3];
    int caps[3];
} exp_run;

static void exp_rank(int rank, void *arg)
{
    exp_run *e = arg;
    pvr_err err;
    void *base = NULL;
    pvr_transport *t = ip_open(e->job, rank, 20000, &err);
    if (!t) {
        e->st[rank] = PVR_ECANCELED;
        return;
    }
    e->caps[rank] = (int)pvr_transport_caps(t);
    e->st[rank] = pvr_transport_expose(t, rank == 2 ? 64 : 128, &base);
    pvr_transport_close(t);
}

Test(loop, expose_lengths_must_agree)
{
    exp_run e;
    memset(&e, 0, sizeof e);
    cr_assert_eq(pvr_loop_job_create(3, PVR_LOOP_NO_LOADSTORE, &e.job), PVR_OK);
    cr_assert(ip_run_threads(3, exp_rank, &e, 60000));
    pvr_loop_job_release(e.job);
    for (int r = 0; r < 3; r++) {
        cr_expect_eq(e.st[r], PVR_EINVAL, "rank %d: %s", r, pvr_status_name(e.st[r]));
        cr_expect_eq(e.caps[r] & PVR_CAP_LOADSTORE, 0, "PVR_LOOP_NO_LOADSTORE");
        cr_expect_eq(e.caps[r] & PVR_CAP_ONE_SIDED, PVR_CAP_ONE_SIDED);
    }
    cr_expect_eq(pvr_loop_jobs_live(), 0, "windows and job freed");
}
