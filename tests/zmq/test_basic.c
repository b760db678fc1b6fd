/*
 * test_basic.c - zmq backend: messages, ordering, large frames, one-sided
 * emulation, barrier, late starters, close with a dead peer. Every rank is
 * a forked child; results are checked against the known send pattern.
 * Timeouts are generous (a loaded machine must not fail a good run); what
 * a test checks is an event or an order, not a duration, except where the
 * point is that something does not wait for the timeout.
 */
#define _DEFAULT_SOURCE /* MAP_ANONYMOUS */
#include <criterion/criterion.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>
#include "zmq_util.h"
#include "../../transports/zmq/zmq_internal.h"

#define CHECK(cond, ...)                                                                 \
    do {                                                                                 \
        if (!(cond)) {                                                                   \
            fprintf(stderr, "rank %d: %s:%d: ", pvr_transport_rank(t), __FILE__, __LINE__); \
            fprintf(stderr, __VA_ARGS__);                                                \
            fprintf(stderr, " [%s]\n", pvr_transport_errmsg(t));                         \
            return 1;                                                                    \
        }                                                                                \
    } while (0)

static void expect_all_ok(int size, const int *rc)
{
    for (int r = 0; r < size; r++) cr_expect_eq(rc[r], 0, "rank %d exited %d", r, rc[r]);
}

/* --- ping-pong at several sizes ------------------------------------------ */
static int pingpong_rank(pvr_transport *t, void *arg)
{
    /* around the piece length too: one piece, one byte more, two pieces */
    static const size_t sizes[] = {0,
                                   1,
                                   8,
                                   1000,
                                   65536,
                                   PVRI_ZMQ_FRAG - 1,
                                   PVRI_ZMQ_FRAG,
                                   PVRI_ZMQ_FRAG + 1,
                                   2 * (size_t)PVRI_ZMQ_FRAG,
                                   1 << 20,
                                   3 * (size_t)PVRI_ZMQ_FRAG + 7};
    size_t cap = (size_t)1 << 20, len;
    unsigned char *buf = malloc(cap);
    int me = pvr_transport_rank(t);
    (void)arg;
    CHECK(buf, "malloc");
    CHECK(pvr_transport_caps(t) & PVR_CAP_MULTI_HOST, "caps");
    for (size_t i = 0; i < sizeof sizes / sizeof *sizes; i++) {
        size_t n = sizes[i];
        if (me == 0) {
            zt_fill(buf, n, (unsigned)i);
            CHECK(pvr_send(t, 1, (int)i, buf, n) == PVR_OK, "send %zu", n);
            memset(buf, 0, cap);
            CHECK(pvr_recv(t, 1, (int)i + 100, buf, cap, &len) == PVR_OK, "recv %zu", n);
            CHECK(len == n && zt_check(buf, n, (unsigned)i + 7) == n, "echo of %zu bytes wrong (len %zu)", n, len);
        } else {
            CHECK(pvr_recv(t, 0, (int)i, buf, cap, &len) == PVR_OK, "recv %zu", n);
            CHECK(len == n && zt_check(buf, n, (unsigned)i) == n, "%zu bytes wrong (len %zu)", n, len);
            zt_fill(buf, n, (unsigned)i + 7);
            CHECK(pvr_send(t, 0, (int)i + 100, buf, n) == PVR_OK, "send %zu", n);
        }
    }
    free(buf);
    return 0;
}

Test(zmq_basic, pingpong_sizes, .timeout = 150)
{
    int rc[2];
    zt_run(2, pingpong_rank, NULL, 60000, NULL, 120000, rc);
    expect_all_ok(2, rc);
}

/* --- 64 MiB both ways, with sendrecv ------------------------------------- */
static int large_rank(pvr_transport *t, void *arg)
{
    size_t n = (size_t)64 << 20, len = 0;
    int me = pvr_transport_rank(t), peer = 1 - me;
    unsigned char *s = malloc(n), *r = malloc(n);
    (void)arg;
    CHECK(s && r, "malloc");
    zt_fill(s, n, 40u + (unsigned)me);
    CHECK(pvr_sendrecv(t, peer, 5, s, n, peer, 5, r, n, &len) == PVR_OK, "sendrecv 64 MiB");
    CHECK(len == n, "len %zu", len);
    CHECK(zt_check(r, n, 40u + (unsigned)peer) == n, "64 MiB content differs at %zu", zt_check(r, n, 40u + (unsigned)peer));
    free(s);
    free(r);
    return 0;
}

Test(zmq_basic, large_64mib_sendrecv, .timeout = 200)
{
    int rc[2];
    zt_run(2, large_rank, NULL, 60000, NULL, 180000, rc);
    expect_all_ok(2, rc);
}

/* --- matching per (source, tag), in order --------------------------------- */
static int order_rank(pvr_transport *t, void *arg)
{
    int me = pvr_transport_rank(t), v;
    size_t len;
    (void)arg;
    if (me != 0) {
        /* tag 1: three messages, then tag 2: one */
        for (int i = 0; i < 3; i++) {
            v = me * 100 + i;
            CHECK(pvr_send(t, 0, 1, &v, sizeof v) == PVR_OK, "send");
        }
        v = me * 100 + 50;
        CHECK(pvr_send(t, 0, 2, &v, sizeof v) == PVR_OK, "send");
        return 0;
    }
    /* receive last-sent tag first and ranks in reverse, then the tag-1 run in order */
    for (int src = pvr_transport_size(t) - 1; src >= 1; src--) {
        CHECK(pvr_recv(t, src, 2, &v, sizeof v, &len) == PVR_OK && len == sizeof v && v == src * 100 + 50,
              "tag 2 from %d: %d", src, v);
        for (int i = 0; i < 3; i++)
            CHECK(pvr_recv(t, src, 1, &v, sizeof v, &len) == PVR_OK && v == src * 100 + i, "tag 1 #%d from %d: %d",
                  i, src, v);
    }
    /* a message to myself */
    v = 77;
    CHECK(pvr_send(t, 0, 9, &v, sizeof v) == PVR_OK, "send self");
    v = 0;
    CHECK(pvr_recv(t, 0, 9, &v, sizeof v, &len) == PVR_OK && v == 77, "recv self");
    return 0;
}

Test(zmq_basic, match_source_tag_in_order, .timeout = 150)
{
    int rc[3];
    zt_run(3, order_rank, NULL, 60000, NULL, 120000, rc);
    expect_all_ok(3, rc);
}

/* --- one-sided: put/fence, third-party get after fence, notify/wait ------- */
#define WIN 4096
static int onesided_rank(pvr_transport *t, void *arg)
{
    int me = pvr_transport_rank(t), p = pvr_transport_size(t);
    size_t slot = WIN / (size_t)p;
    unsigned char *win = NULL, buf[WIN], want[WIN];
    (void)arg;
    CHECK(pvr_transport_expose(t, WIN, (void **)&win) == PVR_OK && win, "expose");
    for (int iter = 0; iter < 5; iter++) {
        /* every rank writes its slot in every window (itself included) */
        memset(buf, (unsigned char)(16 * iter + me + 1), slot);
        for (int r = 0; r < p; r++) CHECK(pvr_put(t, r, (size_t)me * slot, buf, slot) == PVR_OK, "put");
        CHECK(pvr_fence(t) == PVR_OK, "fence");
        for (int r = 0; r < p; r++)
            for (size_t i = 0; i < slot; i++)
                CHECK(win[(size_t)r * slot + i] == (unsigned char)(16 * iter + r + 1), "iter %d slot %d byte %zu: %u",
                      iter, r, i, win[(size_t)r * slot + i]);
        CHECK(pvr_fence(t) == PVR_OK, "fence 2");
        /* rank 0 puts a fresh pattern into rank 1; after the fence rank 2 reads it */
        if (me == 0) {
            zt_fill(buf, WIN, 900u + (unsigned)iter);
            CHECK(pvr_put(t, 1, 0, buf, WIN) == PVR_OK, "put 0->1");
        }
        CHECK(pvr_fence(t) == PVR_OK, "fence 3");
        if (me == p - 1) {
            memset(buf, 0, WIN);
            CHECK(pvr_get(t, 1, 0, buf, WIN) == PVR_OK, "get");
            CHECK(zt_check(buf, WIN, 900u + (unsigned)iter) == WIN, "third-party get saw stale data at %zu",
                  zt_check(buf, WIN, 900u + (unsigned)iter));
            CHECK(pvr_get(t, 0, 10, buf, 5) == PVR_OK, "small get");
        }
        CHECK(pvr_fence(t) == PVR_OK, "fence 4");
    }
    /* notify orders puts between a pair, without a fence */
    if (me == 0) {
        zt_fill(want, WIN, 4242u);
        CHECK(pvr_put(t, 1, 0, want, WIN) == PVR_OK, "put");
        CHECK(pvr_notify(t, 1, 3) == PVR_OK, "notify");
    } else if (me == 1) {
        CHECK(pvr_wait(t, 0, 3) == PVR_OK, "wait");
        CHECK(zt_check(win, WIN, 4242u) == WIN, "put not visible after wait");
    }
    CHECK(pvr_transport_unexpose(t) == PVR_OK, "unexpose");
    return 0;
}

Test(zmq_basic, onesided_put_get_fence_notify, .timeout = 150)
{
    int rc[3];
    zt_run(3, onesided_rank, NULL, 60000, NULL, 120000, rc);
    expect_all_ok(3, rc);
}

/* --- one-sided over more than one piece ------------------------------------ */
/* A put of two pieces and a byte, at an odd offset, lands whole; a get of
 * a piece and a byte from another odd offset reads what is there. */
#define BIGWIN (3 * (size_t)PVRI_ZMQ_FRAG)
static int bigwin_rank(pvr_transport *t, void *arg)
{
    int me = pvr_transport_rank(t), peer = 1 - me;
    size_t n = 2 * (size_t)PVRI_ZMQ_FRAG + 1, g = (size_t)PVRI_ZMQ_FRAG + 1;
    unsigned char *win = NULL, *buf = malloc(BIGWIN);
    (void)arg;
    CHECK(buf, "malloc");
    CHECK(pvr_transport_expose(t, BIGWIN, (void **)&win) == PVR_OK, "expose");
    zt_fill(buf, n, 60u + (unsigned)me);
    CHECK(pvr_put(t, peer, 3, buf, n) == PVR_OK, "put");
    CHECK(pvr_fence(t) == PVR_OK, "fence");
    CHECK(zt_check(win + 3, n, 60u + (unsigned)peer) == n, "put arrived wrong at %zu",
          zt_check(win + 3, n, 60u + (unsigned)peer));
    CHECK(win[2] == 0 && win[3 + n] == 0, "put wrote outside its range");
    memset(buf, 0, BIGWIN);
    CHECK(pvr_get(t, peer, 5, buf, g) == PVR_OK, "get");
    /* the peer's window holds my pattern from offset 3: bytes 2.. of it */
    {
        unsigned char *want = malloc(n);
        CHECK(want, "malloc");
        zt_fill(want, n, 60u + (unsigned)me);
        CHECK(memcmp(buf, want + 2, g) == 0, "get read the wrong bytes");
        free(want);
    }
    CHECK(pvr_transport_unexpose(t) == PVR_OK, "unexpose");
    free(buf);
    return 0;
}

Test(zmq_basic, onesided_over_several_pieces, .timeout = 150)
{
    int rc[2];
    zt_run(2, bigwin_rank, NULL, 60000, NULL, 120000, rc);
    expect_all_ok(2, rc);
}

/* --- barrier: no rank leaves before the last arrives; late starters ------- */
/* Each rank counts its arrival in a shared counter just before it enters
 * barrier k; whoever leaves barrier k must see all p arrivals of round k.
 * Ranks enter at staggered times (me * 150 ms) so a barrier that let a
 * rank through early would show, but the check is the order, not time. */
static volatile uint32_t *arrivals; /* shared by the forked ranks (MAP_SHARED) */

static int barrier_rank(pvr_transport *t, void *arg)
{
    int me = pvr_transport_rank(t), p = pvr_transport_size(t);
    (void)arg;
    CHECK(pvr_barrier(t) == PVR_OK, "first barrier");
    for (int k = 0; k < 3; k++) {
        uint32_t seen;
        zt_sleep_ms(me * 150);
        __atomic_add_fetch(arrivals, 1, __ATOMIC_SEQ_CST);
        CHECK(pvr_barrier(t) == PVR_OK, "barrier %d", k);
        seen = __atomic_load_n(arrivals, __ATOMIC_SEQ_CST);
        CHECK(seen >= (uint32_t)((k + 1) * p), "left barrier %d having seen %u arrivals, want %d", k, seen,
              (k + 1) * p);
    }
    return 0;
}

Test(zmq_basic, barrier_and_late_start, .timeout = 150)
{
    int rc[4];
    int delay[4] = {900, 0, 400, 200}; /* ranks start at different times */
    arrivals = mmap(NULL, sizeof *arrivals, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    cr_assert(arrivals != MAP_FAILED);
    *arrivals = 0;
    zt_run(4, barrier_rank, NULL, 60000, delay, 120000, rc);
    expect_all_ok(4, rc);
    munmap((void *)arrivals, sizeof *arrivals);
}

/* --- close does not hang when the peer is dead ---------------------------- */
static int deadpeer_rank(pvr_transport *t, void *arg)
{
    size_t n = (size_t)8 << 20;
    unsigned char *buf;
    double t0;
    (void)arg;
    CHECK(pvr_barrier(t) == PVR_OK, "barrier");
    if (pvr_transport_rank(t) == 1) _exit(0); /* dies without closing */
    zt_sleep_ms(300);
    buf = calloc(1, n);
    CHECK(buf, "malloc");
    for (int i = 0; i < 4; i++) CHECK(pvr_send(t, 1, 1, buf, n) == PVR_OK, "send to dead peer is buffered");
    free(buf);
    t0 = zt_now_ms();
    pvr_transport_close(t);
    /* close lingers at most 1 s, never the 120 s timeout: anything well
     * under that shows it did not wait for the dead peer */
    if (zt_now_ms() - t0 > 30000) {
        fprintf(stderr, "close took %.0f ms\n", zt_now_ms() - t0);
        _exit(2);
    }
    _exit(0);
}

Test(zmq_basic, close_with_dead_peer, .timeout = 250)
{
    int rc[2];
    zt_run(2, deadpeer_rank, NULL, 120000, NULL, 200000, rc);
    expect_all_ok(2, rc);
}

/* --- a job of one needs no endpoints -------------------------------------- */
Test(zmq_basic, single_rank_without_endpoints)
{
    pvr_transport *t = NULL;
    pvr_err err;
    unsigned char *win, buf[16];
    size_t len;
    int v = 5;
    unsetenv("PVR_ENDPOINTS");
    unsetenv("PVR_HOSTS_FILE");
    cr_assert_eq(zt_open(0, 1, NULL, "single", NULL, 60000, &t, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_send(t, 0, 1, &v, sizeof v), PVR_OK);
    v = 0;
    cr_assert_eq(pvr_recv(t, 0, 1, &v, sizeof v, &len), PVR_OK);
    cr_expect_eq(v, 5);
    cr_assert_eq(pvr_barrier(t), PVR_OK);
    cr_assert_eq(pvr_transport_expose(t, 16, (void **)&win), PVR_OK);
    cr_assert_eq(pvr_put(t, 0, 4, "abcd", 4), PVR_OK);
    cr_assert_eq(pvr_fence(t), PVR_OK);
    cr_assert_eq(pvr_get(t, 0, 4, buf, 4), PVR_OK);
    cr_expect_eq(memcmp(buf, "abcd", 4), 0);
    cr_assert_eq(pvr_notify(t, 0, 2), PVR_OK);
    cr_assert_eq(pvr_wait(t, 0, 2), PVR_OK);
    cr_assert_eq(pvr_transport_unexpose(t), PVR_OK);
    pvr_transport_close(t);
}

/* --- a killed peer: PVR_EPEERLOST well before the timeout ------------------ */
static int lost_rank(pvr_transport *t, void *arg)
{
    int v;
    size_t len;
    double t0;
    pvr_status s;
    (void)arg;
    CHECK(pvr_barrier(t) == PVR_OK, "barrier");
    if (pvr_transport_rank(t) == 1) raise(SIGKILL);
    t0 = zt_now_ms();
    s = pvr_recv(t, 1, 1, &v, sizeof v, &len); /* timeout is 120 s */
    /* PVR_EPEERLOST (not PVR_ETIMEDOUT) is the proof it did not wait out the timeout */
    CHECK(s == PVR_EPEERLOST, "recv from a killed peer gave %s", pvr_status_name(s));
    CHECK(zt_now_ms() - t0 < 60000, "took %.0f ms", zt_now_ms() - t0);
    CHECK(strstr(pvr_transport_errmsg(t), "rank 1") != NULL, "message names the peer");
    return 0;
}

Test(zmq_basic, killed_peer_is_reported_lost, .timeout = 250)
{
    int rc[2];
    zt_run(2, lost_rank, NULL, 120000, NULL, 200000, rc);
    cr_expect_eq(rc[0], 0, "rank 0 exited %d", rc[0]);
    cr_expect_eq(rc[1], 128 + SIGKILL, "rank 1 exited %d", rc[1]);
}
