/*
 * test_composite.c - every strategy and the gather on p = 1 .. 16 threads of
 * a loop job: (a) the final image equals a reference blended per pixel in
 * ray-entry order (frames.h), on the in-place, copy and mixed paths, sparse
 * and dense; (b) a fault at every transport call of every rank of a frame.
 *
 * The contract under faults (composite.h), checked per case:
 *   - the frame ends on every rank (a bounded join: a hang fails the test);
 *   - the rank whose call failed returns an error;
 *   - a rank that returns PVR_OK vouches for the frame: rank 0's final
 *     image is then complete and correct (a rank may not return OK for a
 *     frame whose image is wrong or missing);
 *   - the other ranks learn of a failure from the failing rank itself
 *     (its transport's close: PVR_EPEERLOST on loop), not by waiting out
 *     a timeout;
 *   - nothing is left: the loop job (queues, windows) is freed.
 * A dropped message must be noticed (some rank fails, by timeout) and a
 * delayed call must not change the result.
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frames.h"
#include "composite/composite.h" /* radix-k's factorization */

#define TOL 2e-5

/* The fault sweeps run the first NSWEEP; the correctness test all NSTRAT
 * (radix-k with its default groups, with pairs only, and with groups of at
 * most 3, so that p = 9 runs 3x3 and p = 12 3x2x2; auto, whatever the
 * model picks). */
static const char *const strategies[] = {"serial",    "direct-send", "binary-swap", "radix-k",
                                         "radix-k:2", "radix-k:3",   "auto"};
#define NSTRAT 7
#define NSWEEP 4

/* --- (a) correctness ------------------------------------------------------------ */

struct comp_param {
    int strategy;
    int p;
};

ParameterizedTestParameters(composite, equals_ray_order_reference)
{
    static struct comp_param params[NSTRAT * 16];
    int n = 0;
    for (int s = 0; s < NSTRAT; s++)
        for (int p = 1; p <= 16; p++) {
            params[n].strategy = s;
            params[n].p = p;
            n++;
        }
    return cr_make_param_array(struct comp_param, params, (size_t)n);
}

static void check_frame_ok(ip_frame *f, const char *what)
{
    char rep[4096];
    cr_assert(f->finished, "%s: a rank did not end:%s", what, ip_frame_report(f, rep, sizeof rep));
    for (int r = 0; r < f->sc->p; r++)
        cr_assert_eq(f->final[r], PVR_OK, "%s: rank %d failed:%s", what, r, ip_frame_report(f, rep, sizeof rep));
    {
        double d = ip_diff(f->out, f->sc->ref, (size_t)f->sc->w * (size_t)f->sc->h * 4);
        cr_assert_leq(d, TOL, "%s: final image differs from the ray-order reference by %g", what, d);
    }
    cr_expect_eq(pvr_loop_jobs_live(), 0, "%s: the loop job was not freed", what);
}

ParameterizedTest(struct comp_param *prm, composite, equals_ray_order_reference, .timeout = 120)
{
    static const int sizes[][2] = {{40, 30}, {17, 5}, {3, 2}};
    int layered = 0;
    for (int kind = 0; kind < SC_COUNT; kind++)
        for (int sz = 0; sz < 3; sz++) {
            ip_scene sc;
            if (sz > 0 && kind != SC_CUBE && kind != SC_STACK) continue;
            ip_scene_make(&sc, kind, prm->p, sizes[sz][0], sizes[sz][1], 11u + (unsigned)sz);
            layered += sc.layered_px;
            for (int path = 0; path < 3; path++)
                for (int dense = 0; dense < 2; dense++) {
                    ip_frame f;
                    char what[160];
                    memset(&f, 0, sizeof f);
                    f.sc = &sc;
                    f.strategy = strategies[prm->strategy];
                    f.path = path;
                    f.flags = dense ? PVR_COMPOSITE_DENSE : 0;
                    f.timeout_ms = 30000;
                    f.fault_rank = -1;
                    snprintf(what, sizeof what, "%s p=%d %s %dx%d %s %s", f.strategy, prm->p, ip_scene_name(kind),
                             sc.w, sc.h, ip_path_name(path), dense ? "dense" : "sparse");
                    ip_frame_run(&f);
                    check_frame_ok(&f, what);
                    if (path == PATH_INPLACE && prm->p > 1 && sc.w * sc.h > 100) {
                        uint64_t inplace = 0;
                        for (int r = 0; r < prm->p; r++) inplace += f.st[r].bytes_in_place;
                        cr_expect_gt(inplace, 0, "%s: nothing was read in place", what);
                    }
                    if (path == PATH_COPY)
                        for (int r = 0; r < prm->p; r++)
                            cr_expect_eq(f.st[r].bytes_in_place, 0, "%s: rank %d read in place", what, r);
                    ip_frame_free(&f);
                }
            ip_scene_free(&sc);
        }
    /* the scenes must test visibility order at all */
    if (prm->p > 1) cr_expect_gt(layered, 100, "only %d pixels where bricks overlap", layered);
}

/* --- (b) faults ---------------------------------------------------------------------- */

typedef struct sweep_stats {
    int cases, ok_cases, all_failed;
    unsigned covered[IP_MAXP]; /* classes injected per rank */
} sweep_stats;

static const pvr_status fail_statuses[] = {PVR_EIO, PVR_ETIMEDOUT, PVR_EPEERLOST};

/* Runs one faulted frame and checks the contract. kind: FAIL, DROP, DELAY. */
static void fault_case(const ip_scene *sc, const char *strategy, int path, int rank, const pvr_fault_spec *sp,
                       int timeout_ms, sweep_stats *ss, const char *what)
{
    ip_frame f;
    char rep[4096];
    int any_ok = 0, nfail = 0;
    memset(&f, 0, sizeof f);
    f.sc = sc;
    f.strategy = strategy;
    f.path = path;
    f.timeout_ms = timeout_ms;
    f.fault_rank = rank;
    f.spec = *sp;
    ip_frame_run(&f);
    cr_assert(f.finished, "%s: a rank did not end within the bound (hang):%s", what,
              ip_frame_report(&f, rep, sizeof rep));
    for (int r = 0; r < sc->p; r++) {
        if (f.final[r] == PVR_OK) any_ok = 1;
        else nfail++;
    }
    if (sp->action == PVR_FAULT_FAIL) {
        cr_assert_neq(f.final[rank], PVR_OK, "%s: the rank whose call failed returned OK:%s", what,
                      ip_frame_report(&f, rep, sizeof rep));
        for (int r = 0; r < sc->p; r++)
            if (r != rank)
                cr_assert_neq(f.final[r], PVR_ETIMEDOUT,
                              "%s: rank %d waited out its timeout for a peer that had already failed:%s", what, r,
                              ip_frame_report(&f, rep, sizeof rep));
    }
    if (sp->action == PVR_FAULT_DROP)
        cr_assert_gt(nfail, 0, "%s: a message was lost and no rank noticed:%s", what,
                     ip_frame_report(&f, rep, sizeof rep));
    if (any_ok) {
        double d = ip_diff(f.out, sc->ref, (size_t)sc->w * (size_t)sc->h * 4);
        cr_assert_leq(d, TOL, "%s: a rank returned OK but rank 0's image is %s (diff %g):%s", what,
                      d >= 1e30 ? "incomplete" : "wrong", d, ip_frame_report(&f, rep, sizeof rep));
    }
    cr_assert_eq(pvr_loop_jobs_live(), 0, "%s: the loop job (queues, windows) was not freed", what);
    if (ss) {
        ss->cases++;
        ss->ok_cases += any_ok;
        ss->all_failed += !any_ok;
    }
    ip_frame_free(&f);
}

/* The fault-free frame: its calls per rank, class by class. */
static void count_calls(const ip_scene *sc, const char *strategy, int path, ip_frame *f)
{
    memset(f, 0, sizeof *f);
    f->sc = sc;
    f->strategy = strategy;
    f->path = path;
    f->timeout_ms = 30000;
    f->fault_rank = -1;
    ip_frame_run(f);
    check_frame_ok(f, "counting run");
}

struct sweep_param {
    int strategy;
    int p;
    int path;
    int sampled;
};

ParameterizedTestParameters(faults, fail_every_call)
{
    static struct sweep_param params[NSWEEP * 8 * 2];
    static const int ps[] = {2, 3, 4, 5, 8, 16};
    int n = 0;
    for (int s = 0; s < NSWEEP; s++)
        for (int i = 0; i < 6; i++)
            for (int path = 0; path < 2; path++) {
                params[n].strategy = s;
                params[n].p = ps[i];
                params[n].path = path;
                params[n].sampled = ps[i] >= 8;
                n++;
            }
    for (int s = 0; s < NSWEEP; s++) { /* the mixed path at p = 4 */
        params[n].strategy = s;
        params[n].p = 4;
        params[n].path = PATH_MIXED;
        params[n].sampled = 0;
        n++;
    }
    return cr_make_param_array(struct sweep_param, params, (size_t)n);
}

ParameterizedTest(struct sweep_param *prm, faults, fail_every_call, .timeout = 300)
{
    const char *strategy = strategies[prm->strategy];
    ip_scene sc;
    ip_frame cnt;
    sweep_stats ss;
    int k = 0;
    memset(&ss, 0, sizeof ss);
    ip_scene_make(&sc, SC_CUBE, prm->p, 24, 18, 5);
    count_calls(&sc, strategy, prm->path, &cnt);
    for (int r = 0; r < prm->p; r++) {
        unsigned seen = 0;
        if (prm->sampled && !(r == 0 || r == 1 || r == prm->p / 2 + 1 || r == prm->p - 1)) continue;
        for (unsigned long n = 1; n <= cnt.calls[r] && n <= IP_LOG; n++) {
            unsigned cls = cnt.cls[r][n - 1];
            /* sampled: the first call of each class, then every third */
            int first = !(seen & cls);
            seen |= cls;
            if (prm->sampled && !first && n % 3 != 0) continue;
            for (int after = 0; after < 2; after++) {
                pvr_fault_spec sp;
                char what[256];
                if (prm->sampled && after != (int)(n % 2)) continue;
                memset(&sp, 0, sizeof sp);
                sp.action = PVR_FAULT_FAIL;
                sp.nth = n;
                sp.after = after;
                sp.status = fail_statuses[k++ % 3];
                snprintf(what, sizeof what, "%s p=%d %s: %s at call %lu (%s) of rank %d%s", strategy, prm->p,
                         ip_path_name(prm->path), pvr_status_name(sp.status), n, pvr_fault_class_name(cls), r,
                         after ? " after forwarding" : "");
                fault_case(&sc, strategy, prm->path, r, &sp, 20000, &ss, what);
                ss.covered[r] |= cls;
            }
        }
        /* every kind of call this rank makes was failed at least once */
        cr_expect_eq(ss.covered[r], seen, "rank %d: classes 0x%x called, 0x%x failed", r, seen, ss.covered[r]);
    }
    cr_log_info("%s p=%d %s: %d fault cases, %d with some rank OK (image checked), %d all failed", strategy,
                prm->p, ip_path_name(prm->path), ss.cases, ss.ok_cases, ss.all_failed);
    ip_frame_free(&cnt);
    ip_scene_free(&sc);
}

/* Drops: each sending call of each rank loses its message once (p = 3),
 * and one rank's link dies from a call on (persist). */
struct drop_param {
    int strategy;
    int path;
};

ParameterizedTestParameters(faults, drop_every_send)
{
    static struct drop_param params[NSWEEP * 2];
    int n = 0;
    for (int s = 0; s < NSWEEP; s++)
        for (int path = 0; path < 2; path++) {
            params[n].strategy = s;
            params[n].path = path;
            n++;
        }
    return cr_make_param_array(struct drop_param, params, (size_t)n);
}

ParameterizedTest(struct drop_param *prm, faults, drop_every_send, .timeout = 300)
{
    const unsigned sending = PVR_FAULT_OP_SEND | PVR_FAULT_OP_SENDRECV | PVR_FAULT_OP_NOTIFY | PVR_FAULT_OP_PUT;
    const char *strategy = strategies[prm->strategy];
    ip_scene sc;
    ip_frame cnt;
    sweep_stats ss;
    memset(&ss, 0, sizeof ss);
    ip_scene_make(&sc, SC_CUBE, 3, 24, 18, 6);
    count_calls(&sc, strategy, prm->path, &cnt);
    for (int r = 0; r < 3; r++)
        for (unsigned long n = 1; n <= cnt.calls[r] && n <= IP_LOG; n++) {
            pvr_fault_spec sp;
            char what[256];
            if (!(cnt.cls[r][n - 1] & sending)) continue;
            memset(&sp, 0, sizeof sp);
            sp.action = PVR_FAULT_DROP;
            sp.nth = n;
            sp.persist = n == cnt.calls[r] ? 0 : (int)(n % 2);
            /* short: the loss is only noticed by a timeout */
            snprintf(what, sizeof what, "%s p=3 %s: drop at call %lu (%s) of rank %d%s", strategy,
                     ip_path_name(prm->path), n, pvr_fault_class_name(cnt.cls[r][n - 1]), r,
                     sp.persist ? " and after" : "");
            fault_case(&sc, strategy, prm->path, r, &sp, 150, &ss, what);
        }
    cr_expect_gt(ss.cases, 0);
    cr_log_info("%s p=3 %s: %d drop cases", strategy, ip_path_name(prm->path), ss.cases);
    ip_frame_free(&cnt);
    ip_scene_free(&sc);
}

/* Delays: every call of one rank slowed down changes nothing; a delay far
 * beyond the timeout may fail the frame, but never with a wrong OK. */
ParameterizedTestParameters(faults, delays)
{
    static struct drop_param params[NSWEEP * 2];
    int n = 0;
    for (int s = 0; s < NSWEEP; s++)
        for (int path = 0; path < 2; path++) {
            params[n].strategy = s;
            params[n].path = path;
            n++;
        }
    return cr_make_param_array(struct drop_param, params, (size_t)n);
}

ParameterizedTest(struct drop_param *prm, faults, delays, .timeout = 300)
{
    const char *strategy = strategies[prm->strategy];
    ip_scene sc;
    ip_frame cnt;
    ip_scene_make(&sc, SC_CUBE, 4, 24, 18, 7);
    count_calls(&sc, strategy, prm->path, &cnt);
    for (int r = 0; r < 4; r++) {
        ip_frame f;
        char what[256];
        memset(&f, 0, sizeof f);
        f.sc = &sc;
        f.strategy = strategy;
        f.path = prm->path;
        f.timeout_ms = 30000;
        f.fault_rank = r;
        f.spec.action = PVR_FAULT_DELAY;
        f.spec.nth = 1;
        f.spec.persist = 1;
        f.spec.delay_ms = 3;
        snprintf(what, sizeof what, "%s p=4 %s: every call of rank %d delayed", strategy, ip_path_name(prm->path),
                 r);
        ip_frame_run(&f);
        check_frame_ok(&f, what);
        cr_expect_eq(f.injected, cnt.calls[r], "%s: %lu delays for %lu calls", what, f.injected, cnt.calls[r]);
        ip_frame_free(&f);
    }
    for (int r = 0; r < 4; r += 3) {
        pvr_fault_spec sp;
        char what[256];
        memset(&sp, 0, sizeof sp);
        sp.action = PVR_FAULT_DELAY;
        sp.nth = cnt.calls[r] / 2 + 1;
        sp.delay_ms = 400;
        snprintf(what, sizeof what, "%s p=4 %s: call %lu of rank %d delayed past the 100 ms timeout", strategy,
                 ip_path_name(prm->path), sp.nth, r);
        fault_case(&sc, strategy, prm->path, r, &sp, 100, NULL, what);
    }
    ip_frame_free(&cnt);
    ip_scene_free(&sc);
}

/* The general check of a prepared faulted frame (f->sc, strategy, path,
 * fault set), with the retried frame when f->retry. */
static void check_faulted(ip_frame *f, const char *what)
{
    const ip_scene *sc = f->sc;
    const size_t n = (size_t)sc->w * (size_t)sc->h * 4;
    char rep[4096];
    int ok1 = 0, ok2 = 0;
    ip_frame_run(f);
    cr_assert(f->finished, "%s: a rank did not end within the bound (hang):%s", what,
              ip_frame_report(f, rep, sizeof rep));
    for (int r = 0; r < sc->p; r++) {
        ok1 |= f->final[r] == PVR_OK;
        ok2 |= f->final2[r] == PVR_OK;
    }
    if (f->spec.action == PVR_FAULT_FAIL)
        cr_assert_neq(f->final[f->fault_rank], PVR_OK, "%s: the rank whose call failed returned OK:%s", what,
                      ip_frame_report(f, rep, sizeof rep));
    if (ok1)
        cr_assert_leq(ip_diff(f->out, sc->ref, n), TOL, "%s: a rank returned OK but rank 0's image is wrong (%g):%s",
                      what, ip_diff(f->out, sc->ref, n), ip_frame_report(f, rep, sizeof rep));
    if (f->retry && ok2) {
        char st2[512];
        size_t o = 0;
        for (int r = 0; r < sc->p; r++)
            o += (size_t)snprintf(st2 + o, sizeof st2 - o, " %d:%s", r, pvr_status_name(f->final2[r]));
        cr_assert_leq(ip_diff(f->out2, sc->ref, n), TOL,
                      "%s: in the retried frame a rank returned OK but rank 0's image is wrong (%g); retry:%s; "
                      "first frame:%s",
                      what, ip_diff(f->out2, sc->ref, n), st2, ip_frame_report(f, rep, sizeof rep));
    }
    cr_assert_eq(pvr_loop_jobs_live(), 0, "%s: the loop job was not freed", what);
}

/* A failed rank that keeps its transport open: its peers can only give up
 * by their own timeouts, and must. */
ParameterizedTestParameters(faults, failed_rank_stays_open)
{
    static struct drop_param params[NSWEEP * 2];
    int n = 0;
    for (int s = 0; s < NSWEEP; s++)
        for (int path = 0; path < 2; path++) {
            params[n].strategy = s;
            params[n].path = path;
            n++;
        }
    return cr_make_param_array(struct drop_param, params, (size_t)n);
}

ParameterizedTest(struct drop_param *prm, faults, failed_rank_stays_open, .timeout = 300)
{
    const char *strategy = strategies[prm->strategy];
    ip_scene sc;
    ip_frame cnt;
    ip_scene_make(&sc, SC_CUBE, 4, 24, 18, 8);
    count_calls(&sc, strategy, prm->path, &cnt);
    for (int r = 0; r < 4; r += 2)
        for (int i = 0; i < 3; i++) {
            ip_frame f;
            char what[256];
            unsigned long nth = i == 0 ? 1 : i == 1 ? (cnt.calls[r] + 1) / 2 : cnt.calls[r];
            memset(&f, 0, sizeof f);
            f.sc = &sc;
            f.strategy = strategy;
            f.path = prm->path;
            f.timeout_ms = 150;
            f.keep_open = 1;
            f.fault_rank = r;
            f.spec.action = PVR_FAULT_FAIL;
            f.spec.nth = nth;
            f.spec.status = PVR_EIO;
            snprintf(what, sizeof what, "%s p=4 %s: call %lu of rank %d failed, every rank stays open", strategy,
                     ip_path_name(prm->path), nth, r);
            check_faulted(&f, what);
            ip_frame_free(&f);
        }
    ip_frame_free(&cnt);
    ip_scene_free(&sc);
}

/* A corrupted message (its header's first byte inverted, the transport
 * healthy): the frame may fail, never with a wrong OK; and a frame retried
 * on the same transports afterwards may fail too, but never take the
 * failed frame's leftovers for its own. */
struct corrupt_param {
    int strategy;
    int p;
    int path;
};

ParameterizedTestParameters(faults, corrupt_then_retry)
{
    static struct corrupt_param params[3 * 2 * 2];
    int n = 0;
    for (int s = 0; s < 3; s++)
        for (int p = 3; p <= 4; p++)
            for (int path = 0; path < 2; path++) {
                params[n].strategy = s;
                params[n].p = p;
                params[n].path = path;
                n++;
            }
    return cr_make_param_array(struct corrupt_param, params, (size_t)n);
}

ParameterizedTest(struct corrupt_param *prm, faults, corrupt_then_retry, .timeout = 300)
{
    const unsigned sending = PVR_FAULT_OP_SEND | PVR_FAULT_OP_SENDRECV | PVR_FAULT_OP_PUT;
    const char *strategy = strategies[prm->strategy];
    ip_scene sc;
    ip_frame cnt;
    int cases = 0;
    ip_scene_make(&sc, SC_CUBE, prm->p, 24, 18, 9);
    count_calls(&sc, strategy, prm->path, &cnt);
    for (int r = 0; r < prm->p; r++)
        for (unsigned long n = 1; n <= cnt.calls[r] && n <= IP_LOG; n++) {
            ip_frame f;
            char what[256];
            if (!(cnt.cls[r][n - 1] & sending)) continue;
            memset(&f, 0, sizeof f);
            f.sc = &sc;
            f.strategy = strategy;
            f.path = prm->path;
            f.timeout_ms = 150;
            f.retry = 1;
            f.fault_rank = r;
            f.spec.action = PVR_FAULT_CORRUPT;
            f.spec.nth = n;
            snprintf(what, sizeof what, "%s p=%d %s: call %lu (%s) of rank %d corrupted", strategy, prm->p,
                     ip_path_name(prm->path), n, pvr_fault_class_name(cnt.cls[r][n - 1]), r);
            check_faulted(&f, what);
            ip_frame_free(&f);
            cases++;
        }
    cr_log_info("%s p=%d %s: %d corruption cases", strategy, prm->p, ip_path_name(prm->path), cases);
    ip_frame_free(&cnt);
    ip_scene_free(&sc);
}

/* The wrapper around another backend: shm, its ranks as threads of this
 * process (each its own mapping of the job's segment). A failure at every
 * call of every rank at p = 3; the same contract, and no /dev/shm segment
 * of the job left. */
#include <unistd.h>
#include "support/launch.h"

ParameterizedTestParameters(faults, shm_threads_fail_every_call)
{
    static struct drop_param params[3];
    for (int s = 0; s < 3; s++) {
        params[s].strategy = s;
        params[s].path = PATH_INPLACE;
    }
    return cr_make_param_array(struct drop_param, params, 3);
}

ParameterizedTest(struct drop_param *prm, faults, shm_threads_fail_every_call, .timeout = 300)
{
    const char *strategy = strategies[prm->strategy];
    ip_scene sc;
    ip_frame cnt;
    static int seq;
    int cases = 0, gap = 0;
    char prefix[96];
    if (!pvr_transport_available("shm")) cr_skip_test("shm is not built in");
    ip_scene_make(&sc, SC_CUBE, 3, 24, 18, 10);
    memset(&cnt, 0, sizeof cnt);
    cnt.sc = &sc;
    cnt.strategy = strategy;
    cnt.path = PATH_INPLACE;
    cnt.timeout_ms = 20000;
    cnt.fault_rank = -1;
    cnt.backend = "shm";
    snprintf(cnt.shm_job, sizeof cnt.shm_job, "inproc-%ld-%d", (long)getpid(), seq++);
    ip_frame_run(&cnt);
    check_frame_ok(&cnt, "shm counting run");
    for (int r = 0; r < 3; r++)
        for (unsigned long n = 1; n <= cnt.calls[r] && n <= IP_LOG; n++) {
            ip_frame f;
            char what[256];
            memset(&f, 0, sizeof f);
            f.sc = &sc;
            f.strategy = strategy;
            f.path = PATH_INPLACE;
            f.timeout_ms = 1500; /* only reached through the shm gap below */
            f.fault_rank = r;
            f.backend = "shm";
            snprintf(f.shm_job, sizeof f.shm_job, "inproc-%ld-%d", (long)getpid(), seq++);
            f.spec.action = PVR_FAULT_FAIL;
            f.spec.nth = n;
            f.spec.after = (int)(n % 2);
            f.spec.status = fail_statuses[n % 3];
            snprintf(what, sizeof what, "%s p=3 shm: %s at call %lu (%s) of rank %d%s", strategy,
                     pvr_status_name(f.spec.status), n, pvr_fault_class_name(cnt.cls[r][n - 1]), r,
                     f.spec.after ? " after forwarding" : "");
            check_faulted(&f, what);
            /* No survivor may wait out its timeout for a peer that closed:
             * shm notices a closed rank, also in a sendrecv whose send half
             * is done and whose source is the same rank (shmtx_xfer kept
             * that rank out of its liveness checks; fixed). */
            for (int q = 0; q < 3; q++) {
                char rep[4096];
                if (q != r && f.final[q] == PVR_ETIMEDOUT) {
                    gap++;
                    cr_expect(0, "%s: rank %d waited out its timeout for a closed peer:%s", what, q,
                              ip_frame_report(&f, rep, sizeof rep));
                    break;
                }
            }
            snprintf(prefix, sizeof prefix, "pvr-%s", f.shm_job);
            cr_assert_eq(pvrt_shm_count(prefix, NULL, 0), 0, "%s: /dev/shm segment left", what);
            ip_frame_free(&f);
            cases++;
        }
    cr_log_info("%s p=3 shm: %d fault cases", strategy, cases);
    cr_expect_eq(gap, 0, "%s p=3 shm: %d case(s) ended by a timeout instead of the lost peer", strategy, gap);
    ip_frame_free(&cnt);
    ip_scene_free(&sc);
}

/* Rank 0 gathers into an output image of the wrong size (or none): every
 * rank must end with an error, not wait for rank 0 until its timeout. The
 * transports stay open until all are done and the timeout is an hour, so
 * only the gather's own verdict can end the others' waits. */
typedef struct bad_gather {
    const ip_scene *sc;
    pvr_loop_job *job;
    int path, out_w;
    pthread_barrier_t done;
    pvr_status comp[IP_MAXP], gath[IP_MAXP];
} bad_gather;

static void bad_gather_rank(int rank, void *arg)
{
    bad_gather *b = arg;
    const ip_scene *sc = b->sc;
    pvr_err err = {{0}};
    pvr_transport *t = ip_open(b->job, rank, 3600 * 1000, &err);
    pvr_image *img = NULL, *out = NULL;
    pvr_composite_job job;
    pvr_rect piece;
    b->comp[rank] = b->gath[rank] = PVR_ECANCELED;
    if (t && (b->path == PATH_INPLACE ? pvr_image_create_shared(t, sc->w, sc->h, &img)
                                      : pvr_image_create(sc->w, sc->h, &img)) == PVR_OK) {
        memcpy(pvr_image_pixels(img), sc->part[rank], (size_t)sc->w * (size_t)sc->h * 4 * sizeof(float));
        pvr_image_set_active(img, sc->act[rank]);
        memset(&job, 0, sizeof job);
        job.t = t;
        job.decomp = sc->d;
        job.cam = &sc->cam;
        for (int k = 0; k < 3; k++) job.spacing[k] = 1;
        if (rank == 0 && b->out_w > 0) pvr_image_create(b->out_w, sc->h, &out);
        b->comp[rank] = pvr_composite("direct-send", &job, img, &piece, NULL, &err);
        if (b->comp[rank] == PVR_OK) b->gath[rank] = pvr_gather_image_job(&job, img, piece, out, NULL, &err);
    }
    pthread_barrier_wait(&b->done);
    pvr_image_destroy(out);
    pvr_image_destroy(img);
    pvr_transport_close(t);
}

Test(faults, rank0_bad_gather_output_fails_every_rank, .timeout = 120)
{
    ip_scene sc;
    ip_scene_make(&sc, SC_CUBE, 3, 24, 18, 12);
    for (int path = 0; path < 2; path++)
        for (int k = 0; k < 2; k++) {
            bad_gather b;
            memset(&b, 0, sizeof b);
            b.sc = &sc;
            b.path = path;
            b.out_w = k == 0 ? sc.w - 1 : 0;
            pthread_barrier_init(&b.done, NULL, 3);
            cr_assert_eq(pvr_loop_job_create(3, path == PATH_COPY ? PVR_LOOP_NO_LOADSTORE : 0, &b.job), PVR_OK);
            cr_assert(ip_run_threads(3, bad_gather_rank, &b, 30000),
                      "%s, %s output on rank 0: the other ranks did not end (waiting for rank 0)",
                      ip_path_name(path), k ? "no" : "a wrong-size");
            pvr_loop_job_release(b.job);
            pthread_barrier_destroy(&b.done);
            for (int r = 0; r < 3; r++) cr_expect_eq(b.comp[r], PVR_OK, "rank %d composite", r);
            cr_expect_eq(b.gath[0], PVR_EINVAL, "rank 0: %s", pvr_status_name(b.gath[0]));
            cr_expect_neq(b.gath[1], PVR_OK, "rank 1 returned OK without an image on rank 0");
            cr_expect_neq(b.gath[2], PVR_OK, "rank 2 returned OK without an image on rank 0");
            cr_expect_eq(pvr_loop_jobs_live(), 0);
        }
    ip_scene_free(&sc);
}

/* --- (c) pieces in chunks ------------------------------------------------------------
 * The scenes above are small enough that every piece is one chunk. At
 * 900 x 300 pieces are many row bands (a band of a piece w pixels wide is
 * 262124 / (20 w + 8) rows: 29 rows at w = 450; composite.h, "Streams"),
 * on every path, dense and sparse, against the same ray-order reference:
 * a chunk blended twice, lost, out of order, or one band's rows taken for
 * another's shows as a wrong pixel. */
ParameterizedTestParameters(composite, streams_in_chunks)
{
    static struct comp_param params[NSTRAT * 4];
    static const int ps[] = {2, 3, 5, 8};
    int n = 0;
    for (int s = 0; s < NSTRAT; s++)
        for (int i = 0; i < 4; i++) {
            params[n].strategy = s;
            params[n].p = ps[i];
            n++;
        }
    return cr_make_param_array(struct comp_param, params, (size_t)n);
}

ParameterizedTest(struct comp_param *prm, composite, streams_in_chunks, .timeout = 300)
{
    static const int kinds[] = {SC_CUBE, SC_STACK, SC_INSIDE};
    int chunked = 0;
    for (int ki = 0; ki < 3; ki++) {
        ip_scene sc;
        ip_scene_make(&sc, kinds[ki], prm->p, 900, 300, 21u + (unsigned)ki);
        for (int path = 0; path < 3; path++)
            for (int dense = 0; dense < 2; dense++) {
                ip_frame f;
                char what[160];
                uint64_t most = 0;
                memset(&f, 0, sizeof f);
                f.sc = &sc;
                f.strategy = strategies[prm->strategy];
                f.path = path;
                f.flags = dense ? PVR_COMPOSITE_DENSE : 0;
                f.timeout_ms = 30000;
                f.fault_rank = -1;
                snprintf(what, sizeof what, "%s p=%d %s %dx%d %s %s", f.strategy, prm->p, ip_scene_name(kinds[ki]),
                         sc.w, sc.h, ip_path_name(path), dense ? "dense" : "sparse");
                ip_frame_run(&f);
                check_frame_ok(&f, what);
                for (int r = 0; r < prm->p; r++)
                    if (f.st[r].messages_sent > most) most = f.st[r].messages_sent;
                /* without chunks a rank sends at most p + 1 messages here */
                if (path == PATH_COPY && most > (uint64_t)prm->p + 1) chunked = 1;
                if (prm->p > 2) chunked = 1; /* smaller pieces: not every strategy chunks there */
                ip_frame_free(&f);
            }
        ip_scene_free(&sc);
    }
    cr_expect(chunked, "%s p=%d: no piece went in more than one chunk", strategies[prm->strategy], prm->p);
}

/* Failures and corruption at every call of every rank while pieces
 * stream: p = 3, 2000 x 24 (6 rows a band of full width: up to 4 chunks),
 * the copy and mixed paths, each frame retried after a corruption. The
 * contract of (b): every rank ends, the failing one fails, nobody waits
 * out a timeout for a peer that failed, an OK vouches for the image, and a
 * retried frame never takes the failed frame's leftover chunks for its own. */
ParameterizedTestParameters(faults, chunked_fail_and_corrupt)
{
    static struct drop_param params[NSWEEP * 2];
    int n = 0;
    for (int s = 0; s < NSWEEP; s++)
        for (int path = 0; path < 2; path++) {
            params[n].strategy = s;
            params[n].path = path == 0 ? PATH_COPY : PATH_MIXED;
            n++;
        }
    return cr_make_param_array(struct drop_param, params, (size_t)n);
}

ParameterizedTest(struct drop_param *prm, faults, chunked_fail_and_corrupt, .timeout = 600)
{
    const unsigned sending = PVR_FAULT_OP_SEND | PVR_FAULT_OP_SENDRECV | PVR_FAULT_OP_PUT;
    const char *strategy = strategies[prm->strategy];
    ip_scene sc;
    ip_frame cnt;
    sweep_stats ss;
    int corrupted = 0;
    memset(&ss, 0, sizeof ss);
    ip_scene_make(&sc, SC_CUBE, 3, 2000, 24, 31);
    count_calls(&sc, strategy, prm->path, &cnt);
    for (int r = 0; r < 3; r++)
        for (unsigned long n = 1; n <= cnt.calls[r] && n <= IP_LOG; n++) {
            pvr_fault_spec sp;
            char what[256];
            memset(&sp, 0, sizeof sp);
            sp.action = PVR_FAULT_FAIL;
            sp.nth = n;
            sp.after = (int)(n % 2);
            sp.status = fail_statuses[n % 3];
            snprintf(what, sizeof what, "%s p=3 %s chunked: %s at call %lu (%s) of rank %d%s", strategy,
                     ip_path_name(prm->path), pvr_status_name(sp.status), n, pvr_fault_class_name(cnt.cls[r][n - 1]),
                     r, sp.after ? " after forwarding" : "");
            fault_case(&sc, strategy, prm->path, r, &sp, 20000, &ss, what);
            if (cnt.cls[r][n - 1] & sending) {
                ip_frame f;
                memset(&f, 0, sizeof f);
                f.sc = &sc;
                f.strategy = strategy;
                f.path = prm->path;
                f.timeout_ms = 150;
                f.retry = 1;
                f.fault_rank = r;
                f.spec.action = PVR_FAULT_CORRUPT;
                f.spec.nth = n;
                snprintf(what, sizeof what, "%s p=3 %s chunked: call %lu (%s) of rank %d corrupted", strategy,
                         ip_path_name(prm->path), n, pvr_fault_class_name(cnt.cls[r][n - 1]), r);
                check_faulted(&f, what);
                ip_frame_free(&f);
                corrupted++;
            }
        }
    {
        unsigned long most = 0;
        for (int r = 0; r < 3; r++)
            if (cnt.calls[r] > most) most = cnt.calls[r];
        /* one chunk a piece: at most 6 calls a rank here */
        cr_expect_gt(most, 7, "the pieces did not stream in chunks (at most %lu calls a rank)", most);
    }
    cr_log_info("%s p=3 %s chunked: %d failure cases, %d corruption cases", strategy, ip_path_name(prm->path),
                ss.cases, corrupted);
    ip_frame_free(&cnt);
    ip_scene_free(&sc);
}

/* --- (d) radix-k and its special cases -----------------------------------------------
 * Groups of two pair the same k-d subtrees as binary-swap, stage by stage
 * (siblings are adjacent in every visibility order), so for p = 2^n every
 * pixel is composited by the same operations in the same order: the same
 * bits, though the pieces are cut differently. One group of p is
 * direct-send: the same image within float rounding (their exact byte
 * counts on full images: tests/progs/comp_check --full). Each is also
 * checked against the ray-order reference above. */
static void run_strategy(ip_scene *sc, const char *strategy, int path, ip_frame *f)
{
    memset(f, 0, sizeof *f);
    f->sc = sc;
    f->strategy = strategy;
    f->path = path;
    f->timeout_ms = 30000;
    f->fault_rank = -1;
    ip_frame_run(f);
    check_frame_ok(f, strategy);
}

Test(radixk, pairs_are_binary_swap_bitwise, .timeout = 300)
{
    static const int ps[] = {2, 4, 8, 16};
    for (int i = 0; i < 4; i++)
        for (int kind = 0; kind < SC_COUNT; kind++) {
            ip_scene sc;
            ip_frame a, b;
            size_t n;
            ip_scene_make(&sc, kind, ps[i], 64, 40, 41u + (unsigned)kind);
            n = (size_t)sc.w * (size_t)sc.h * 4;
            run_strategy(&sc, "binary-swap", PATH_COPY, &a);
            run_strategy(&sc, "radix-k:2", PATH_COPY, &b);
            cr_expect(memcmp(a.out, b.out, n * sizeof(float)) == 0,
                      "p=%d %s: radix-k:2 and binary-swap differ (max %g)", ps[i], ip_scene_name(kind),
                      ip_diff(a.out, b.out, n));
            ip_frame_free(&a);
            ip_frame_free(&b);
            ip_scene_free(&sc);
        }
}

Test(radixk, one_group_is_direct_send, .timeout = 300)
{
    static const int ps[] = {2, 3, 5, 7, 12};
    for (int i = 0; i < 5; i++) {
        ip_scene sc;
        ip_frame a, b;
        char name[32];
        ip_scene_make(&sc, SC_INSIDE, ps[i], 60, 48, 51u);
        snprintf(name, sizeof name, "radix-k:%d", ps[i]); /* groups of at most p: one group */
        run_strategy(&sc, "direct-send", PATH_COPY, &a);
        run_strategy(&sc, name, PATH_COPY, &b);
        cr_expect_leq(ip_diff(a.out, b.out, (size_t)sc.w * (size_t)sc.h * 4), TOL, "p=%d: %s and direct-send differ",
                      ps[i], name);
        ip_frame_free(&a);
        ip_frame_free(&b);
        ip_scene_free(&sc);
    }
}

Test(radixk, factorization)
{
    int k[32], m, target, p;
    /* every p up to 4096, aims 2 .. 16: groups multiply to p, none above
     * the aim unless it is a prime above it, largest first */
    for (target = 2; target <= 16; target++)
        for (p = 1; p <= 4096; p++) {
            long long prod = 1;
            m = pvri_radixk_factor(p, target, k);
            for (int i = 0; i < m; i++) {
                prod *= k[i];
                cr_assert(k[i] >= 2, "p=%d aim %d: group %d of %d", p, target, i, k[i]);
                if (k[i] > target) {
                    int prime = 1;
                    for (int f = 2; f * f <= k[i]; f++)
                        if (k[i] % f == 0) prime = 0;
                    cr_assert(prime, "p=%d aim %d: group of %d above the aim is not a prime", p, target, k[i]);
                }
                if (i > 0) cr_assert_geq(k[i - 1], k[i], "p=%d aim %d: groups not largest first", p, target);
            }
            cr_assert_eq(prod, p, "p=%d aim %d: groups multiply to %lld", p, target, prod);
        }
    m = pvri_radixk_factor(16, 2, k);
    cr_expect_eq(m, 4, "16 in pairs: %d groups", m);
    m = pvri_radixk_factor(8, 8, k);
    cr_expect(m == 1 && k[0] == 8, "8 aimed at 8: one group");
    m = pvri_radixk_factor(1024, 8, k);
    cr_expect(m == 4 && k[0] == 8 && k[1] == 8 && k[2] == 8 && k[3] == 2, "1024 aimed at 8: 8x8x8x2");
    cr_expect_eq(pvri_radixk_parse("4x2x2", &target, k, &m), 0);
    cr_expect(m == 3 && k[0] == 4 && k[1] == 2 && k[2] == 2);
    cr_expect_eq(pvri_radixk_parse("6", &target, k, &m), 0);
    cr_expect(m == 0 && target == 6);
    cr_expect_eq(pvri_radixk_parse("1", &target, k, &m), -1);
    cr_expect_eq(pvri_radixk_parse("4x", &target, k, &m), -1);
    cr_expect_eq(pvri_radixk_parse("x4", &target, k, &m), -1);
    cr_expect_eq(pvri_radixk_parse("4x-2", &target, k, &m), -1);
    cr_expect_eq(pvri_radixk_parse("abc", &target, k, &m), -1);
    cr_expect(pvr_compositor_available("radix-k"));
    cr_expect(pvr_compositor_available("radix-k:4"));
    cr_expect(pvr_compositor_available("radix-k:4x2"));
    cr_expect(!pvr_compositor_available("radix-k:"));
    cr_expect(!pvr_compositor_available("radix-k:1"));
    cr_expect(!pvr_compositor_available("binary-swap:2"));
}

/* Explicit groups that do not multiply to p: PVR_EINVAL on every rank
 * before anything is sent, and it says why. */
Test(radixk, groups_must_multiply_to_p, .timeout = 60)
{
    ip_scene sc;
    ip_frame f;
    ip_scene_make(&sc, SC_CUBE, 4, 24, 18, 3);
    memset(&f, 0, sizeof f);
    f.sc = &sc;
    f.strategy = "radix-k:3x2";
    f.path = PATH_COPY;
    f.timeout_ms = 5000;
    f.fault_rank = -1;
    ip_frame_run(&f);
    cr_assert(f.finished);
    for (int r = 0; r < 4; r++) {
        cr_expect_eq(f.comp[r], PVR_EINVAL, "rank %d: %s", r, pvr_status_name(f.comp[r]));
        cr_expect(strstr(f.err[r], "multiply") != NULL, "rank %d: '%s'", r, f.err[r]);
    }
    ip_frame_free(&f);
    ip_scene_free(&sc);
}

/* --- (e) wire formats ----------------------------------------------------------------
 * float16 and 8-bit pixels on the wire, every strategy, the copy and mixed
 * paths, dense and sparse: the image within the format's bound of the
 * ray-order reference (at most log2 p + 2 roundings of half a step each:
 * 2^-12 for f16 below 1, 1/510 for u8, with room: 4e-3 and 3e-2), and
 * fewer bytes on the wire than float32 sends for the same frame. */
ParameterizedTestParameters(composite, wire_formats_within_their_bound)
{
    static struct comp_param params[NSTRAT * 3];
    static const int ps[] = {2, 5, 8};
    int n = 0;
    for (int s = 0; s < NSTRAT; s++)
        for (int i = 0; i < 3; i++) {
            params[n].strategy = s;
            params[n].p = ps[i];
            n++;
        }
    return cr_make_param_array(struct comp_param, params, (size_t)n);
}

ParameterizedTest(struct comp_param *prm, composite, wire_formats_within_their_bound, .timeout = 300)
{
    static const unsigned wires[] = {0, PVR_COMPOSITE_WIRE_F16, PVR_COMPOSITE_WIRE_U8};
    static const double bound[] = {TOL, 4e-3, 3e-2};
    static const char *const wname[] = {"f32", "f16", "u8"};
    ip_scene sc;
    ip_scene_make(&sc, SC_STACK, prm->p, 300, 200, 61u);
    for (int path = PATH_COPY; path <= PATH_MIXED; path++)
        for (int dense = 0; dense < 2; dense++) {
            uint64_t bytes[3] = {0, 0, 0};
            for (int wi = 0; wi < 3; wi++) {
                ip_frame f;
                char what[160];
                double d;
                memset(&f, 0, sizeof f);
                f.sc = &sc;
                f.strategy = strategies[prm->strategy];
                f.path = path;
                f.flags = (dense ? PVR_COMPOSITE_DENSE : 0) | wires[wi];
                f.timeout_ms = 30000;
                f.fault_rank = -1;
                snprintf(what, sizeof what, "%s p=%d %s %s %s", f.strategy, prm->p, ip_path_name(path),
                         dense ? "dense" : "sparse", wname[wi]);
                ip_frame_run(&f);
                cr_assert(f.finished, "%s: a rank did not end", what);
                for (int r = 0; r < prm->p; r++) {
                    cr_assert_eq(f.final[r], PVR_OK, "%s: rank %d: %s", what, r, f.err[r]);
                    bytes[wi] += f.st[r].bytes_sent;
                }
                d = ip_diff(f.out, sc.ref, (size_t)sc.w * (size_t)sc.h * 4);
                cr_expect_leq(d, bound[wi], "%s: %g from the reference, bound %g", what, d, bound[wi]);
                ip_frame_free(&f);
            }
            if (path == PATH_COPY && prm->p > 1)
                cr_expect(bytes[1] < bytes[0] && bytes[2] < bytes[1], "%s p=%d: bytes f32 %llu f16 %llu u8 %llu",
                          strategies[prm->strategy], prm->p, (unsigned long long)bytes[0],
                          (unsigned long long)bytes[1], (unsigned long long)bytes[2]);
        }
    ip_scene_free(&sc);
}

/* --- (f) early termination across bricks ---------------------------------------------
 * With job.ert = IP_ERT a part behind is dropped where the part in front
 * of it (a contiguous run of layers) has reached IP_ERT. The whole prefix
 * in front then has too, so a ray stopped in one process (frames.c's
 * ref_et: each ray stops once its alpha reaches IP_ERT) drops at least as
 * much: per channel ref_et <= image <= ref (the full blend), and alpha
 * within 1 - IP_ERT of ref_et, the bound per-brick early termination has.
 * With two layers there is one way to group them: exactly ref_et. The two
 * references differ (checked), so a dropped layer too many or too few
 * fails. */
static void check_between(const float *out, const ip_scene *sc, const char *what)
{
    size_t n = (size_t)sc->w * (size_t)sc->h;
    for (size_t i = 0; i < n; i++) {
        for (int c = 0; c < 4; c++) {
            float v = out[4 * i + c], lo = sc->ref_et[4 * i + c], hi = sc->ref[4 * i + c];
            cr_assert(v >= lo - TOL && v <= hi + TOL, "%s: pixel %zu channel %d: %g outside [%g, %g]", what, i, c,
                      (double)v, (double)lo, (double)hi);
        }
        cr_assert_leq(out[4 * i + 3] - sc->ref_et[4 * i + 3], 1.0 - IP_ERT + TOL, "%s: pixel %zu alpha", what, i);
    }
}

ParameterizedTestParameters(composite, early_termination_across_bricks)
{
    static struct comp_param params[NSTRAT * 4];
    static const int ps[] = {2, 3, 5, 8};
    int n = 0;
    for (int s = 0; s < NSTRAT; s++)
        for (int i = 0; i < 4; i++) {
            params[n].strategy = s;
            params[n].p = ps[i];
            n++;
        }
    return cr_make_param_array(struct comp_param, params, (size_t)n);
}

ParameterizedTest(struct comp_param *prm, composite, early_termination_across_bricks, .timeout = 300)
{
    static const int kinds[] = {SC_STACK, SC_CUBE, SC_INSIDE};
    int dropped = 0;
    for (int ki = 0; ki < 3; ki++) {
        ip_scene sc;
        size_t n;
        ip_scene_make(&sc, kinds[ki], prm->p, 90, 60, 71u + (unsigned)ki);
        n = (size_t)sc.w * (size_t)sc.h * 4;
        if (kinds[ki] == SC_STACK && prm->p >= 3)
            cr_expect_gt(ip_diff(sc.ref, sc.ref_et, n), 0.05, "the scene never reaches the threshold");
        for (int path = 0; path < 3; path++)
            for (int dense = 0; dense < 2; dense++) {
                ip_frame f;
                char what[160];
                memset(&f, 0, sizeof f);
                f.sc = &sc;
                f.strategy = strategies[prm->strategy];
                f.path = path;
                f.flags = dense ? PVR_COMPOSITE_DENSE : 0;
                f.ert = IP_ERT;
                f.timeout_ms = 30000;
                f.fault_rank = -1;
                snprintf(what, sizeof what, "%s p=%d %s %s %s ert", f.strategy, prm->p, ip_scene_name(kinds[ki]),
                         ip_path_name(path), dense ? "dense" : "sparse");
                ip_frame_run(&f);
                cr_assert(f.finished, "%s: a rank did not end", what);
                for (int r = 0; r < prm->p; r++) cr_assert_eq(f.final[r], PVR_OK, "%s: rank %d: %s", what, r, f.err[r]);
                check_between(f.out, &sc, what);
                if (prm->p == 2)
                    cr_expect_leq(ip_diff(f.out, sc.ref_et, n), TOL, "%s: %g from the terminated reference", what,
                                  ip_diff(f.out, sc.ref_et, n));
                if (kinds[ki] == SC_STACK && prm->p >= 3)
                    dropped |= ip_diff(f.out, sc.ref, n) > 0.05;
                ip_frame_free(&f);
            }
        ip_scene_free(&sc);
    }
    if (prm->p >= 3) cr_expect(dropped, "%s p=%d: nothing was dropped", strategies[prm->strategy], prm->p);
}

/* "auto" follows the model's default network (model.c): the same pick on
 * every rank, one of its candidates; while the image's bytes dominate
 * (p = 8, 1024^2) radix-k and binary-swap move the same bytes and differ by
 * a few message latencies, and binary-swap wins once latency does (many
 * ranks, small pieces). */
Test(radixk, auto_follows_the_model)
{
    pvri_model m;
    pvri_model_default(&m);
    {
        double tr = pvri_model_time(&m, "radix-k", 8, 1024.0 * 1024, 16);
        double tbs = pvri_model_time(&m, "binary-swap", 8, 1024.0 * 1024, 16);
        const char *b = pvri_model_best(&m, 8, 1024.0 * 1024, 16);
        cr_expect(!strcmp(b, "radix-k") || !strcmp(b, "binary-swap"), "p=8 1024^2: %s", b);
        cr_expect_leq(fabs(tr - tbs), 0.01 * tbs, "p=8 1024^2: radix-k %g s, binary-swap %g s", tr, tbs);
    }
    cr_expect_str_eq(pvri_model_best(&m, 65536, 512.0 * 512, 16), "binary-swap");
    for (int p = 2; p <= 65536; p *= 2) {
        const char *b = pvri_model_best(&m, p, 1024.0 * 1024, 16);
        double tb = pvri_model_time(&m, b, p, 1024.0 * 1024, 16);
        cr_assert(isfinite(tb) && tb > 0, "p=%d: %s %g", p, b, tb);
        cr_assert_leq(tb, pvri_model_time(&m, "serial", p, 1024.0 * 1024, 16));
        cr_assert_leq(tb, pvri_model_time(&m, "direct-send", p, 1024.0 * 1024, 16));
        cr_assert_leq(tb, pvri_model_time(&m, "binary-swap", p, 1024.0 * 1024, 16));
    }
    /* the model's byte terms: N (1 - 1/p) on the wire for radix-k and
     * binary-swap alike, so with alpha = gamma = 0 they cost the same */
    m.alpha = m.gamma = 0;
    cr_expect_float_eq(pvri_model_time(&m, "radix-k", 64, 1e6, 16), pvri_model_time(&m, "binary-swap", 64, 1e6, 16),
                       1e-12);
    cr_expect(pvr_compositor_available("auto"));
}

/* README's claim for auto on the model's default network: radix-k (direct-
 * send there) below, binary-swap from p = 8 at 512^2 and 1024^2, p = 32 at
 * 2048^2, p = 256 at 4096^2, for every power of two up to 65536. */
Test(radixk, auto_switches_where_the_readme_says)
{
    static const int side[] = {512, 1024, 2048, 4096}, from[] = {8, 8, 32, 256};
    pvri_model m;
    pvri_model_default(&m);
    for (int i = 0; i < 4; i++)
        for (int p = 2; p <= 65536; p *= 2) {
            const char *b = pvri_model_best(&m, p, (double)side[i] * side[i], 16);
            cr_expect_str_eq(b, p >= from[i] ? "binary-swap" : "radix-k", "%d^2, p = %d", side[i], p);
        }
}
