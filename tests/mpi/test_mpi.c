/*
 * tests/mpi/test_mpi.c - what only the mpi backend has to get right:
 * who initializes and finalizes MPI, borrowed communicators, errors that
 * come back as codes (timeouts on silent peers, a message longer than the
 * buffer), tags, notify tags kept apart from message tags, and messages
 * and puts longer than INT_MAX bytes. The shared conformance suite
 * (tests/transport) covers the common behaviour.
 *
 * One binary, two roles. Under Criterion each test runs
 *   mpirun --oversubscribe -np P <this binary>
 * with PVR_MPI_CASE=<case> (bounded in time by tests/support/launch.c);
 * with PVR_MPI_CASE set, main() runs that case as an MPI rank instead of
 * Criterion and exits 0 when every check held on that rank.
 */
#define _DEFAULT_SOURCE
#include <criterion/criterion.h>
#include <limits.h>
#include <math.h>
#include <mpi.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "pvr/transport.h"
#include "support/launch.h"

/* ------------------------------------------------------------ rank side */

static int w_rank = -1;

#define W_CHECK(cond, ...)                                                             \
    do {                                                                               \
        if (!(cond)) {                                                                 \
            fprintf(stderr, "rank %d: %s:%d: check failed: %s: ", w_rank, __FILE__,    \
                    __LINE__, #cond);                                                  \
            fprintf(stderr, __VA_ARGS__);                                              \
            fputc('\n', stderr);                                                       \
            return 1;                                                                  \
        }                                                                              \
    } while (0)

static double w_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static pvr_transport *w_open(MPI_Comm *comm, pvr_status *st, pvr_err *err)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_transport_config_default(&cfg);
    cfg.mpi_comm = comm;
    *st = pvr_transport_open("mpi", &cfg, &t, err);
    return t;
}

/* The transport initializes MPI itself, and so finalizes it at close. */
static int case_own(void)
{
    pvr_err err;
    pvr_status s;
    pvr_transport *t;
    int inited = 1, fin = 0, r, p;
    size_t len = 0;
    MPI_Initialized(&inited);
    W_CHECK(!inited, "MPI initialized before open");
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK && t, "open: %s", err.msg);
    r = w_rank = pvr_transport_rank(t);
    p = pvr_transport_size(t);
    W_CHECK(p == 2, "size %d", p);
    MPI_Initialized(&inited);
    W_CHECK(inited, "open did not initialize MPI");
    {
        int mine = 1000 + r, got = -1;
        s = pvr_sendrecv(t, (r + 1) % p, 1, &mine, sizeof mine, (r + p - 1) % p, 1, &got, sizeof got, &len);
        W_CHECK(s == PVR_OK, "sendrecv: %s", pvr_transport_errmsg(t));
        W_CHECK(len == sizeof got && got == 1000 + (r + p - 1) % p, "got %d len %zu", got, len);
    }
    W_CHECK((pvr_transport_caps(t) & (PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY)) ==
                (PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY),
            "caps %#x", pvr_transport_caps(t));
    pvr_transport_close(t);
    MPI_Finalized(&fin);
    W_CHECK(fin, "close did not finalize the MPI it initialized");
    return 0;
}

/* A communicator of the caller's: rank and size come from it, and close
 * leaves MPI running. */
static int case_borrowed(void)
{
    pvr_err err;
    pvr_status s;
    pvr_transport *t;
    MPI_Comm sub;
    int wr, sr, sp, fin = 1;
    MPI_Init(NULL, NULL);
    MPI_Comm_rank(MPI_COMM_WORLD, &wr);
    w_rank = wr;
    MPI_Comm_split(MPI_COMM_WORLD, wr % 2, -wr, &sub); /* reversed order inside each half */
    MPI_Comm_rank(sub, &sr);
    MPI_Comm_size(sub, &sp);
    t = w_open(&sub, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    W_CHECK(pvr_transport_rank(t) == sr && pvr_transport_size(t) == sp, "rank %d/%d, want %d/%d",
            pvr_transport_rank(t), pvr_transport_size(t), sr, sp);
    if (sp > 1) {
        int mine = wr, got = -1, expect_w;
        size_t len;
        s = pvr_sendrecv(t, (sr + 1) % sp, 2, &mine, sizeof mine, (sr + sp - 1) % sp, 2, &got, sizeof got,
                         &len);
        W_CHECK(s == PVR_OK, "sendrecv: %s", pvr_transport_errmsg(t));
        /* world rank of sub rank (sr-1): sub ranks are reversed world ranks of one parity */
        {
            int all[64];
            MPI_Allgather(&wr, 1, MPI_INT, all, 1, MPI_INT, sub);
            expect_w = all[(sr + sp - 1) % sp];
        }
        W_CHECK(got == expect_w, "got world rank %d, want %d", got, expect_w);
    }
    W_CHECK(pvr_barrier(t) == PVR_OK, "barrier: %s", pvr_transport_errmsg(t));
    pvr_transport_close(t);
    MPI_Finalized(&fin);
    W_CHECK(!fin, "close finalized an MPI it did not initialize");
    W_CHECK(MPI_Barrier(MPI_COMM_WORLD) == MPI_SUCCESS, "MPI unusable after close");
    MPI_Comm_free(&sub);
    MPI_Finalize();
    return 0;
}

/* After MPI_Finalize, open fails with a code instead of crashing. */
static int case_finalized(void)
{
    pvr_err err;
    pvr_status s;
    pvr_transport *t;
    MPI_Init(NULL, NULL);
    MPI_Finalize();
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_ESTATE && t == NULL, "status %s", pvr_status_name(s));
    W_CHECK(strstr(err.msg, "finalized") != NULL, "message '%s'", err.msg);
    return 0;
}

/* Rank 1 stays silent: rank 0's recv, barrier and wait time out, naming
 * the peer, and the handle is sticky afterwards. */
static int case_timeout(void)
{
    pvr_err err;
    pvr_status s;
    pvr_transport *t, *t2;
    char buf[16];
    size_t len;
    double t0, dt;
    MPI_Init(NULL, NULL);
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    w_rank = pvr_transport_rank(t);
    t2 = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open 2: %s", err.msg);
    if (w_rank == 0) {
        W_CHECK(pvr_transport_set_timeout(t, 300) == PVR_OK, "set_timeout");
        t0 = w_now_ms();
        s = pvr_recv(t, 1, 9, buf, sizeof buf, &len);
        dt = w_now_ms() - t0;
        W_CHECK(s == PVR_ETIMEDOUT, "recv gave %s", pvr_status_name(s));
        W_CHECK(dt >= 290 && dt < 5000, "timed out after %.0f ms", dt);
        W_CHECK(strstr(pvr_transport_errmsg(t), "rank 1") != NULL, "errmsg '%s'", pvr_transport_errmsg(t));
        s = pvr_send(t, 1, 9, buf, 1);
        W_CHECK(s == PVR_ESTATE, "call after failure gave %s", pvr_status_name(s));

        /* a send the peer never takes (rendezvous size) */
        {
            size_t n = (size_t)8 << 20;
            char *big = calloc(1, n);
            W_CHECK(big != NULL, "calloc");
            W_CHECK(pvr_transport_set_timeout(t2, 300) == PVR_OK, "set_timeout");
            t0 = w_now_ms();
            s = pvr_send(t2, 1, 4, big, n);
            dt = w_now_ms() - t0;
            free(big);
            W_CHECK(s == PVR_ETIMEDOUT, "send gave %s (%s)", pvr_status_name(s), pvr_transport_errmsg(t2));
            W_CHECK(dt < 5000, "send timed out after %.0f ms", dt);
            W_CHECK(strstr(pvr_transport_errmsg(t2), "rank 1") != NULL, "errmsg '%s'",
                    pvr_transport_errmsg(t2));
        }
    }
    /* both handles failed on rank 0; let rank 0 finish first, then close */
    MPI_Barrier(MPI_COMM_WORLD);
    pvr_transport_close(t2);
    pvr_transport_close(t);
    MPI_Finalize();
    return 0;
}

/* A barrier with a missing rank, and a wait for a notify never sent. */
static int case_barrier_timeout(void) /* and a lonely open */
{
    pvr_err err;
    pvr_status s;
    pvr_transport *t, *t2;
    double t0, dt;
    MPI_Init(NULL, NULL);
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    t2 = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    w_rank = pvr_transport_rank(t);
    if (w_rank == 0) {
        pvr_transport_set_timeout(t, 300);
        t0 = w_now_ms();
        s = pvr_barrier(t);
        dt = w_now_ms() - t0;
        W_CHECK(s == PVR_ETIMEDOUT, "barrier gave %s", pvr_status_name(s));
        W_CHECK(dt >= 290 && dt < 5000, "after %.0f ms", dt);
        pvr_transport_set_timeout(t2, 300);
        s = pvr_wait(t2, 1, 77);
        W_CHECK(s == PVR_ETIMEDOUT, "wait gave %s", pvr_status_name(s));
        W_CHECK(strstr(pvr_transport_errmsg(t2), "rank 1") != NULL, "errmsg '%s'", pvr_transport_errmsg(t2));
        /* open is collective: alone, it times out instead of hanging */
        {
            pvr_transport_config cfg;
            pvr_transport *t3 = NULL;
            pvr_transport_config_default(&cfg);
            cfg.timeout_ms = 300;
            t0 = w_now_ms();
            s = pvr_transport_open("mpi", &cfg, &t3, &err);
            dt = w_now_ms() - t0;
            W_CHECK(s == PVR_ETIMEDOUT && t3 == NULL, "lonely open gave %s", pvr_status_name(s));
            W_CHECK(dt < 5000, "after %.0f ms", dt);
            W_CHECK(strstr(err.msg, "idup") != NULL, "message '%s'", err.msg);
        }
    }
    MPI_Barrier(MPI_COMM_WORLD);
    pvr_transport_close(t2);
    pvr_transport_close(t);
    MPI_Finalize();
    return 0;
}

/* A message longer than the buffer: PVR_EPROTO, the real length, nothing
 * written past cap; the next message on the same channel is intact. */
static int case_proto(void)
{
    pvr_err err;
    pvr_status s;
    pvr_transport *t, *t2;
    unsigned char msg[100], buf[64];
    size_t len = 0;
    MPI_Init(NULL, NULL);
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    t2 = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    w_rank = pvr_transport_rank(t);
    for (int i = 0; i < 100; i++) msg[i] = (unsigned char)(i + 1);
    if (w_rank == 1) {
        W_CHECK(pvr_send(t, 0, 5, msg, 100) == PVR_OK, "send: %s", pvr_transport_errmsg(t));
        W_CHECK(pvr_send(t, 0, 5, msg, 7) == PVR_OK, "send: %s", pvr_transport_errmsg(t));
        /* sendrecv with a too-long incoming half on the second handle */
        W_CHECK(pvr_sendrecv(t2, 0, 6, msg, 50, 0, 6, buf, 64, &len) == PVR_OK, "sendrecv: %s",
                pvr_transport_errmsg(t2));
        W_CHECK(len == 3, "len %zu", len);
    } else {
        memset(buf, 0xAA, sizeof buf);
        s = pvr_recv(t, 1, 5, buf, 10, &len);
        W_CHECK(s == PVR_EPROTO, "recv gave %s", pvr_status_name(s));
        W_CHECK(len == 100, "reported length %zu", len);
        for (int i = 10; i < 64; i++) W_CHECK(buf[i] == 0xAA, "byte %d written past cap", i);
        W_CHECK(strstr(pvr_transport_errmsg(t), "100") != NULL, "errmsg '%s'", pvr_transport_errmsg(t));
        W_CHECK(pvr_recv(t, 1, 5, buf, 10, &len) == PVR_ESTATE, "sticky");
        memset(buf, 0xAA, sizeof buf);
        s = pvr_sendrecv(t2, 1, 6, msg, 3, 1, 6, buf, 20, &len);
        W_CHECK(s == PVR_EPROTO, "sendrecv gave %s", pvr_status_name(s));
        W_CHECK(len == 50, "reported length %zu", len);
        for (int i = 20; i < 64; i++) W_CHECK(buf[i] == 0xAA, "byte %d written past cap", i);
    }
    MPI_Barrier(MPI_COMM_WORLD);
    pvr_transport_close(t2);
    pvr_transport_close(t);
    MPI_Finalize();
    return 0;
}

/* The capacity boundary exactly (a mutant accepting cap + 1 bytes, a
 * silent one-byte overrun, survived the suite): a message of cap bytes is
 * received whole with the byte after the buffer untouched; cap + 1 bytes
 * is PVR_EPROTO with the real length and nothing written past cap. For
 * recv and sendrecv, small (eager) and 1 MiB (rendezvous) messages; every
 * refusal fails its handle, so each has its own. */
static int case_boundary(void)
{
    enum { NH = 4 };
    static const size_t caps[2] = {10, (size_t)1 << 20};
    pvr_err err;
    pvr_status s;
    pvr_transport *t[NH];
    unsigned char *msg, *buf;
    size_t len, maxcap = caps[1];
    MPI_Init(NULL, NULL);
    for (int h = 0; h < NH; h++) {
        t[h] = w_open(NULL, &s, &err);
        W_CHECK(s == PVR_OK, "open %d: %s", h, err.msg);
    }
    w_rank = pvr_transport_rank(t[0]);
    msg = malloc(maxcap + 1);
    buf = malloc(maxcap + 64);
    W_CHECK(msg && buf, "malloc");
    for (size_t i = 0; i <= maxcap; i++) msg[i] = (unsigned char)(i * 7 + 3);
    for (int h = 0; h < NH; h++) {
        size_t cap = caps[h % 2];
        int use_sendrecv = h >= 2;
        if (w_rank == 1) {
            /* exactly cap on tag 1, then cap + 1 on tag 2 */
            W_CHECK(pvr_send(t[h], 0, 1, msg, cap) == PVR_OK, "send cap: %s", pvr_transport_errmsg(t[h]));
            W_CHECK(pvr_send(t[h], 0, 2, msg, cap + 1) == PVR_OK, "send cap+1: %s", pvr_transport_errmsg(t[h]));
            continue;
        }
        memset(buf, 0xAA, cap + 64);
        len = 0;
        s = use_sendrecv ? pvr_sendrecv(t[h], -1, 0, NULL, 0, 1, 1, buf, cap, &len)
                         : pvr_recv(t[h], 1, 1, buf, cap, &len);
        W_CHECK(s == PVR_OK, "handle %d: %zu bytes into %zu: %s (%s)", h, cap, cap, pvr_status_name(s),
                pvr_transport_errmsg(t[h]));
        W_CHECK(len == cap, "handle %d: length %zu, want %zu", h, len, cap);
        W_CHECK(memcmp(buf, msg, cap) == 0, "handle %d: content of the exact-fit message", h);
        for (size_t i = cap; i < cap + 64; i++) W_CHECK(buf[i] == 0xAA, "handle %d: byte %zu past cap written", h, i);
        memset(buf, 0xAA, cap + 64);
        len = 0;
        if (use_sendrecv) {
            /* both halves at once; the byte goes to a tag rank 1 never
             * reads, so only the receive half can fail */
            unsigned char one = 1;
            s = pvr_sendrecv(t[h], 1, 3, &one, 1, 1, 2, buf, cap, &len);
        } else {
            s = pvr_recv(t[h], 1, 2, buf, cap, &len);
        }
        W_CHECK(s == PVR_EPROTO, "handle %d: %zu bytes into %zu gave %s, want PVR_EPROTO", h, cap + 1, cap,
                pvr_status_name(s));
        W_CHECK(len == cap + 1, "handle %d: reported length %zu, want %zu", h, len, cap + 1);
        for (size_t i = cap; i < cap + 64; i++)
            W_CHECK(buf[i] == 0xAA, "handle %d: byte %zu past the %zu-byte cap written (overrun)", h, i, cap);
        W_CHECK(pvr_recv(t[h], 1, 1, buf, cap, &len) == PVR_ESTATE, "handle %d: not sticky after EPROTO", h);
    }
    MPI_Barrier(MPI_COMM_WORLD);
    free(msg);
    free(buf);
    for (int h = NH - 1; h >= 0; h--) pvr_transport_close(t[h]);
    MPI_Finalize();
    return 0;
}

/* Tags across the whole pvr range (reserved ones included), zero-length
 * messages, and a notify never mistaken for a message of the same tag,
 * a caller's tag (3) and one in pvr's own blocks (2^30 + 1, which mpi
 * renumbers onto a communicator of its own) alike. */
static int case_tags(void)
{
    static const int tags[] = {0, 1, 32767, 32768, PVR_TAG_USER_MAX - 1, PVR_TAG_USER_MAX, 0x7ffffffe};
    pvr_err err;
    pvr_status s;
    pvr_transport *t;
    size_t len;
    int v;
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    w_rank = pvr_transport_rank(t);
    if (w_rank == 0) {
        /* send in reverse tag order; receiver takes them in forward order */
        for (int i = (int)(sizeof tags / sizeof tags[0]) - 1; i >= 0; i--) {
            v = tags[i];
            W_CHECK(pvr_send(t, 1, tags[i], &v, sizeof v) == PVR_OK, "send tag %d: %s", tags[i],
                    pvr_transport_errmsg(t));
        }
        W_CHECK(pvr_send(t, 1, 3, NULL, 0) == PVR_OK, "zero-length send: %s", pvr_transport_errmsg(t));
        v = 33;
        W_CHECK(pvr_send(t, 1, 3, &v, sizeof v) == PVR_OK, "send: %s", pvr_transport_errmsg(t));
        W_CHECK(pvr_notify(t, 1, 3) == PVR_OK, "notify: %s", pvr_transport_errmsg(t));
        v = 44;
        W_CHECK(pvr_send(t, 1, PVR_TAG_USER_MAX + 1, &v, sizeof v) == PVR_OK, "send: %s", pvr_transport_errmsg(t));
        W_CHECK(pvr_notify(t, 1, PVR_TAG_USER_MAX + 1) == PVR_OK, "notify: %s", pvr_transport_errmsg(t));
    } else {
        for (size_t i = 0; i < sizeof tags / sizeof tags[0]; i++) {
            v = -1;
            s = pvr_recv(t, 0, tags[i], &v, sizeof v, &len);
            W_CHECK(s == PVR_OK && len == sizeof v && v == tags[i], "tag %d: %s, got %d", tags[i],
                    pvr_status_name(s), v);
        }
        /* the notify on tag 3 is matched by wait even with two messages of tag 3 queued */
        W_CHECK(pvr_wait(t, 0, 3) == PVR_OK, "wait: %s", pvr_transport_errmsg(t));
        len = 99;
        W_CHECK(pvr_recv(t, 0, 3, &v, sizeof v, &len) == PVR_OK && len == 0, "zero-length recv len %zu", len);
        W_CHECK(pvr_recv(t, 0, 3, &v, sizeof v, &len) == PVR_OK && v == 33, "recv after notify: %d", v);
        W_CHECK(pvr_wait(t, 0, PVR_TAG_USER_MAX + 1) == PVR_OK, "wait (pvr's tag): %s", pvr_transport_errmsg(t));
        v = -1;
        W_CHECK(pvr_recv(t, 0, PVR_TAG_USER_MAX + 1, &v, sizeof v, &len) == PVR_OK && len == sizeof v && v == 44,
                "recv (pvr's tag) after notify: %d len %zu", v, len);
    }
    W_CHECK(pvr_barrier(t) == PVR_OK, "barrier");
    pvr_transport_close(t);
    return 0;
}

/* One-sided at 3 ranks: puts into the next rank, gets from the one after,
 * fence, notify/wait in a ring; different window lengths are refused on
 * every rank. */
static int case_rma(void)
{
    pvr_err err;
    pvr_status s;
    pvr_transport *t;
    unsigned char *base = NULL, mine[64], got[64];
    int r, p;
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    r = w_rank = pvr_transport_rank(t);
    p = pvr_transport_size(t);
    W_CHECK(pvr_transport_expose(t, 64 * (size_t)p, (void **)&base) == PVR_OK, "expose: %s",
            pvr_transport_errmsg(t));
    for (int i = 0; i < 64 * p; i++) W_CHECK(base[i] == 0, "window not zeroed at %d", i);
    W_CHECK(pvr_barrier(t) == PVR_OK, "barrier"); /* everyone checked before anyone puts */
    memset(mine, 0x10 + r, sizeof mine);
    W_CHECK(pvr_put(t, (r + 1) % p, 64 * (size_t)r, mine, 64) == PVR_OK, "put: %s", pvr_transport_errmsg(t));
    W_CHECK(pvr_fence(t) == PVR_OK, "fence: %s", pvr_transport_errmsg(t));
    {
        int from = (r + p - 1) % p;
        for (int i = 0; i < 64 * p; i++) {
            int want = (i / 64 == from) ? 0x10 + from : 0;
            W_CHECK(base[i] == want, "window[%d]=%d want %d", i, base[i], want);
        }
    }
    /* local store, fence, remote get sees it */
    base[0] = (unsigned char)(0x80 + r);
    W_CHECK(pvr_fence(t) == PVR_OK, "fence: %s", pvr_transport_errmsg(t));
    W_CHECK(pvr_get(t, (r + 2) % p, 0, got, 1) == PVR_OK, "get: %s", pvr_transport_errmsg(t));
    W_CHECK(got[0] == 0x80 + (r + 2) % p, "get %d", got[0]);
    W_CHECK(pvr_fence(t) == PVR_OK, "fence");
    /* ring of put + notify: rank 0 starts, each waits then forwards */
    if (r != 0) W_CHECK(pvr_wait(t, r - 1, 11) == PVR_OK, "wait: %s", pvr_transport_errmsg(t));
    if (r != 0) W_CHECK(base[63] == 0x40 + r - 1, "after wait base[63]=%d", base[63]);
    if (p > 1 && r != p - 1) {
        unsigned char b = (unsigned char)(0x40 + r);
        W_CHECK(pvr_put(t, r + 1, 63, &b, 1) == PVR_OK, "put");
        W_CHECK(pvr_notify(t, r + 1, 11) == PVR_OK, "notify: %s", pvr_transport_errmsg(t));
    }
    W_CHECK(pvr_transport_unexpose(t) == PVR_OK, "unexpose: %s", pvr_transport_errmsg(t));

    s = pvr_transport_expose(t, 100 + (size_t)r, (void **)&base);
    if (p > 1) {
        W_CHECK(s == PVR_EINVAL, "mismatched expose gave %s", pvr_status_name(s));
        W_CHECK(strstr(pvr_transport_errmsg(t), "differs") != NULL, "errmsg '%s'", pvr_transport_errmsg(t));
    }
    pvr_transport_close(t);
    return 0;
}

/* More than INT_MAX bytes in one message and in one put. */
static int case_big(void)
{
    const size_t n = ((size_t)1 << 31) + 4099;
    pvr_err err;
    pvr_status s;
    pvr_transport *t;
    unsigned char *buf, *base = NULL;
    size_t len = 0;
    t = w_open(NULL, &s, &err);
    W_CHECK(s == PVR_OK, "open: %s", err.msg);
    w_rank = pvr_transport_rank(t);
    pvr_transport_set_timeout(t, 120000);
    buf = malloc(n);
    W_CHECK(buf != NULL, "malloc %zu", n);
    if (w_rank == 0) {
        memset(buf, 0x5A, n);
        buf[0] = 1;
        buf[(size_t)INT_MAX] = 2;
        buf[n - 1] = 3;
        W_CHECK(pvr_send(t, 1, 1, buf, n) == PVR_OK, "big send: %s", pvr_transport_errmsg(t));
    } else {
        memset(buf, 0, n);
        W_CHECK(pvr_recv(t, 0, 1, buf, n, &len) == PVR_OK, "big recv: %s", pvr_transport_errmsg(t));
        W_CHECK(len == n, "len %zu", len);
        W_CHECK(buf[0] == 1 && buf[(size_t)INT_MAX] == 2 && buf[n - 1] == 3 && buf[n / 2] == 0x5A &&
                    buf[(size_t)INT_MAX + 1] == 0x5A,
                "content");
    }
    W_CHECK(pvr_transport_expose(t, n, (void **)&base) == PVR_OK, "expose: %s", pvr_transport_errmsg(t));
    if (w_rank == 0) {
        buf[(size_t)INT_MAX] = 7;
        W_CHECK(pvr_put(t, 1, 0, buf, n) == PVR_OK, "big put: %s", pvr_transport_errmsg(t));
    }
    W_CHECK(pvr_fence(t) == PVR_OK, "fence: %s", pvr_transport_errmsg(t));
    if (w_rank == 1)
        W_CHECK(base[0] == 1 && base[(size_t)INT_MAX] == 7 && base[n - 1] == 3 && base[n / 3] == 0x5A,
                "window content");
    W_CHECK(pvr_transport_unexpose(t) == PVR_OK, "unexpose");
    free(buf);
    pvr_transport_close(t);
    return 0;
}

static const struct {
    const char *name;
    int (*fn)(void);
} w_cases[] = {
    {"own", case_own},
    {"borrowed", case_borrowed},
    {"finalized", case_finalized},
    {"timeout", case_timeout},
    {"barrier_timeout", case_barrier_timeout},
    {"proto", case_proto},
    {"boundary", case_boundary},
    {"tags", case_tags},
    {"rma", case_rma},
    {"big", case_big},
};

/* ------------------------------------------------------- Criterion side */

static void run_case(const char *name, int np, int timeout_ms)
{
    char self[4096], npbuf[16], casevar[64];
    char *argv[8];
    char *env[8];
    char *const *menv = pvrt_mpi_env();
    pvrt_result res;
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    int e = 0;
    cr_assert(n > 0 && (size_t)n < sizeof self - 1, "readlink /proc/self/exe");
    self[n] = '\0';
    snprintf(npbuf, sizeof npbuf, "%d", np);
    snprintf(casevar, sizeof casevar, "PVR_MPI_CASE=%s", name);
    argv[0] = "mpirun";
    argv[1] = "--oversubscribe";
    argv[2] = "-np";
    argv[3] = npbuf;
    argv[4] = self;
    argv[5] = NULL;
    for (; menv[e] && e < 6; e++) env[e] = menv[e];
    env[e++] = casevar;
    env[e] = NULL;
    /* The ranks are this Criterion binary again: without this, Criterion's
     * sandbox startup in each rank takes the inherited map for its own. */
    unsetenv("BXFI_MAP");
    cr_assert(pvrt_run(argv, env, timeout_ms, &res) == 0, "could not start mpirun");
    cr_expect(!res.timed_out, "case %s (np %d) timed out after %.0f ms:\n%s", name, np, res.elapsed_ms,
              res.out);
    cr_expect(res.exit_code == 0, "case %s (np %d) exit %d:\n%s", name, np, res.exit_code, res.out);
    pvrt_result_free(&res);
}

TestSuite(mpi, .timeout = 120);

Test(mpi, open_initializes_and_finalizes_its_own_mpi) { run_case("own", 2, 60000); }
Test(mpi, borrowed_communicator_is_left_running) { run_case("borrowed", 5, 60000); }
Test(mpi, open_after_finalize_is_an_error) { run_case("finalized", 1, 60000); }
Test(mpi, silent_peer_times_out_on_recv_and_send) { run_case("timeout", 2, 60000); }
Test(mpi, barrier_and_wait_time_out) { run_case("barrier_timeout", 2, 60000); }
Test(mpi, too_long_message_is_eproto_without_overrun) { run_case("proto", 2, 60000); }
Test(mpi, cap_bytes_fit_and_cap_plus_one_is_eproto) { run_case("boundary", 2, 60000); }
Test(mpi, full_tag_range_and_notify_apart_from_messages) { run_case("tags", 2, 60000); }
Test(mpi, one_sided_at_three_ranks) { run_case("rma", 3, 60000); }
Test(mpi, one_sided_single_rank) { run_case("rma", 1, 60000); }

Test(mpi, messages_and_puts_over_int_max_bytes)
{
    long pages = sysconf(_SC_AVPHYS_PAGES), psz = sysconf(_SC_PAGESIZE);
    double avail = (double)pages * (double)psz;
    if (getenv("PVR_SANITIZE")) cr_skip_test("8 GiB case skipped under the sanitizers");
    if (avail < 12e9) cr_skip_test("needs ~9 GiB free memory, have %.1f GiB", avail / 1e9);
    run_case("big", 2, 110000);
}

/* pvr-bench transport launches its own mpi ranks, reports a backend it
 * does not know without failing, and writes the CSV it promises. The
 * numbers are checked for consistency, not for value: every row's
 * bandwidth is bytes / latency, and all are positive. */
Test(mpi, bench_transport_writes_csv, .timeout = 120)
{
    char bench[4096], csvpath[] = "/tmp/pvr-mpi-bench-XXXXXX", line[512];
    char *argv[] = {bench,     "transport", "--backends", "mpi,nosuch", "--sizes", "1K,64K",
                    "--iters", "5",         "--csv",      csvpath,      NULL};
    int fd = mkstemp(csvpath), rows = 0, ops_seen = 0;
    pvrt_result res;
    FILE *f;
    cr_assert(fd >= 0, "mkstemp");
    close(fd);
    pvrt_build_path(bench, sizeof bench, "bin/pvr-bench");
    if (access(bench, X_OK) != 0) cr_skip_test("%s is not built", bench);
    unsetenv("BXFI_MAP");
    cr_assert(pvrt_run(argv, pvrt_mpi_env(), 100000, &res) == 0, "could not start pvr-bench");
    cr_expect(!res.timed_out && res.exit_code == 0, "pvr-bench exit %d:\n%s", res.exit_code, res.out);
    cr_expect(strstr(res.out, "nosuch") && strstr(res.out, "unknown backend"), "no report of 'nosuch':\n%s",
              res.out);
    pvrt_result_free(&res);
    f = fopen(csvpath, "r");
    cr_assert(f != NULL, "no CSV written");
    cr_assert(fgets(line, sizeof line, f) != NULL, "empty CSV");
    cr_expect_str_eq(line, "backend,op,p,bytes,latency_us,bandwidth_GBps,memcpy_GBps\n");
    while (fgets(line, sizeof line, f)) {
        char be[32], op[32];
        int p = 0;
        unsigned long long bytes = 0;
        double lat = 0, bw = 0, mc = 0;
        int n = sscanf(line, "%31[^,],%31[^,],%d,%llu,%lf,%lf,%lf", be, op, &p, &bytes, &lat, &bw, &mc);
        cr_assert(n >= 6, "bad row '%s'", line);
        cr_expect_str_eq(be, "mpi");
        cr_expect_eq(p, 2);
        cr_expect(lat > 0 && bw > 0, "row '%s'", line);
        cr_expect(fabs(bw - (double)bytes / (lat * 1e-6) / 1e9) <= 0.01 * bw + 1e-3, "bw != bytes/time: %s",
                  line);
        if (strcmp(op, "pingpong") == 0) {
            cr_expect_eq(bytes, 8ull);
            ops_seen |= 1;
        } else {
            cr_expect(n == 7 && mc > 0, "no memcpy figure: %s", line);
            cr_expect(bytes == 1024 || bytes == 65536, "bytes %llu", bytes);
            if (strcmp(op, "sendrecv") == 0) ops_seen |= 2;
            if (strcmp(op, "put_fence") == 0) ops_seen |= 4;
            if (strcmp(op, "put_notify") == 0) ops_seen |= 8;
        }
        rows++;
    }
    fclose(f);
    unlink(csvpath);
    cr_expect_eq(rows, 7, "rows %d", rows);
    cr_expect_eq(ops_seen, 15, "ops seen %#x", ops_seen);
}

int main(int argc, char *argv[])
{
    const char *c = getenv("PVR_MPI_CASE");
    struct criterion_test_set *tests;
    int result = 0;
    if (c) {
        for (size_t i = 0; i < sizeof w_cases / sizeof w_cases[0]; i++)
            if (strcmp(c, w_cases[i].name) == 0) return w_cases[i].fn();
        fprintf(stderr, "unknown PVR_MPI_CASE '%s'\n", c);
        return 2;
    }
    tests = criterion_initialize();
    if (criterion_handle_args(argc, argv, true)) result = !criterion_run_all_tests(tests);
    criterion_finalize(tests);
    return result;
}
