/*
 * conform.c - the per-rank transport conformance program.
 *
 *   conform --backend NAME [--case NAME]
 *
 * Every rank of a job runs this (under pvr-run for shm/zmq, mpirun for
 * mpi). It opens the transport from the environment, runs the cases in a
 * fixed order (all ranks the same), and exits 0 only if every case passed
 * on this rank. Failures go to stderr as "conform[R/P NAME] case: ...".
 *
 * Cases (default: all but kill, eproto last because errors are sticky):
 *   order        interleaved tags from every source, received in another
 *                tag order; per (source, tag) order must hold
 *   sizes        0 and 1 byte ping-pong between 0 and everyone, a short
 *                message into a larger buffer, 64 MiB between 0 and 1
 *   ring         sendrecv to r+1 from r-1 at several sizes
 *   onesided     put/get at several offsets and sizes with fence, window
 *                edges, notify/wait pairs, expose again after unexpose
 *   barrier      staggered arrivals; rank 0 checks (CLOCK_MONOTONIC is
 *                shared on one host) that nobody left before all came
 *   collectives  pvr_bcast from several roots and sizes, pvr_gatherv of
 *                rank-dependent sizes (some 0) to two roots
 *   eproto       the capacity boundary exactly: rank 1 sends 10 bytes and
 *                then 11; rank 0 receives both into a 10-byte cap. 10 fit
 *                (content intact, the guard bytes after the cap untouched),
 *                11 are PVR_EPROTO with the real length 11 and nothing
 *                written past the cap (a receive that took cap + 1 bytes,
 *                a silent one-byte overrun, once survived), then ESTATE
 *   kill         (only on request) ring exchanges; rank P-1 SIGKILLs
 *                itself at round 3; survivors must see a non-OK status
 *                and exit 3; SIGTERM (pvr-run ending the job) is ignored
 *                meanwhile so the transport itself has to report it
 * Exit codes: 0 pass, 1 a case failed, 2 usage or open failed, 3 the
 * kill case saw the expected error.
 */
#define _GNU_SOURCE
#include <getopt.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "pvr/transport.h"

typedef struct conf {
    pvr_transport *t;
    int rank, size;
    const char *backend;
    int failures;
    int broken; /* a transport call failed: stop */
} conf;

static void conf_fail(conf *c, const char *cs, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

#include <stdarg.h>
static void conf_fail(conf *c, const char *cs, const char *fmt, ...)
{
    va_list ap;
    char msg[600];
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    fprintf(stderr, "conform[%d/%d %s] %s: FAIL: %s\n", c->rank, c->size, c->backend, cs, msg);
    c->failures++;
}

/* Checks a transport status; on error reports it and marks the run broken. */
static int conf_ok(conf *c, const char *cs, pvr_status s, const char *what)
{
    if (s == PVR_OK) return 1;
    conf_fail(c, cs, "%s: %s (%s)", what, pvr_status_name(s), pvr_transport_errmsg(c->t));
    c->broken = 1;
    return 0;
}

static unsigned char pat(unsigned seed, size_t i)
{
    return (unsigned char)((i * 131u + seed * 7919u + (i >> 9) * 17u + 1u) & 0xffu);
}

static void fill(unsigned char *b, size_t n, unsigned seed)
{
    for (size_t i = 0; i < n; i++) b[i] = pat(seed, i);
}

/* Index of the first wrong byte, or n when all match. */
static size_t check(const unsigned char *b, size_t n, unsigned seed)
{
    for (size_t i = 0; i < n; i++)
        if (b[i] != pat(seed, i)) return i;
    return n;
}

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

/* --- order ---------------------------------------------------------------- */

#define ORDER_K 12
#define ORDER_TAGS 3

static void case_order(conf *c)
{
    const char *cs = "order";
    int r, k, tag;
    /* Message: {src, tag, seq within (src,tag,dst), k} */
    for (r = 0; r < c->size && !c->broken; r++) {
        int seq[ORDER_TAGS] = {0};
        if (r == c->rank) continue;
        for (k = 0; k < ORDER_K; k++) {
            int32_t m[4];
            tag = 10 + k % ORDER_TAGS;
            m[0] = c->rank;
            m[1] = tag;
            m[2] = seq[k % ORDER_TAGS]++;
            m[3] = k;
            if (!conf_ok(c, cs, pvr_send(c->t, r, tag, m, sizeof m), "send")) return;
        }
    }
    /* Receive per source, highest tag first, then the others. */
    for (r = 0; r < c->size && !c->broken; r++) {
        if (r == c->rank) continue;
        for (tag = 10 + ORDER_TAGS - 1; tag >= 10; tag--) {
            for (k = 0; k < ORDER_K / ORDER_TAGS; k++) {
                int32_t m[4] = {-1, -1, -1, -1};
                size_t len = 0;
                if (!conf_ok(c, cs, pvr_recv(c->t, r, tag, m, sizeof m, &len), "recv")) return;
                if (len != sizeof m || m[0] != r || m[1] != tag || m[2] != k ||
                    m[3] != (tag - 10) + ORDER_TAGS * k)
                    conf_fail(c, cs,
                              "from %d tag %d #%d: got len %zu {src %d, tag %d, seq %d, k %d}", r,
                              tag, k, len, (int)m[0], (int)m[1], (int)m[2], (int)m[3]);
            }
        }
    }
}

/* --- sizes ---------------------------------------------------------------- */

static void case_sizes(conf *c)
{
    const char *cs = "sizes";
    unsigned char one = 0, big8[16];
    size_t len;
    int r;
    if (c->size == 1) return;
    if (c->rank == 0) {
        for (r = 1; r < c->size && !c->broken; r++) {
            one = (unsigned char)(0x40 + r);
            if (!conf_ok(c, cs, pvr_send(c->t, r, 1, NULL, 0), "send 0")) return;
            if (!conf_ok(c, cs, pvr_send(c->t, r, 2, &one, 1), "send 1")) return;
            len = 99;
            if (!conf_ok(c, cs, pvr_recv(c->t, r, 1, NULL, 0, &len), "recv 0")) return;
            if (len != 0) conf_fail(c, cs, "0-byte message from %d arrived with length %zu", r, len);
            memset(big8, 0, sizeof big8);
            len = 0;
            if (!conf_ok(c, cs, pvr_recv(c->t, r, 2, big8, sizeof big8, &len), "recv 1")) return;
            if (len != 1 || big8[0] != (unsigned char)(0x80 + r))
                conf_fail(c, cs, "1-byte reply from %d: len %zu value 0x%02x, want 1 and 0x%02x", r,
                          len, big8[0], 0x80 + r);
        }
    } else {
        len = 99;
        if (!conf_ok(c, cs, pvr_recv(c->t, 0, 1, NULL, 0, &len), "recv 0")) return;
        if (len != 0) conf_fail(c, cs, "0-byte message arrived with length %zu", len);
        memset(big8, 0xee, sizeof big8);
        len = 0;
        /* a 1-byte message into a 16-byte buffer: real length, rest untouched */
        if (!conf_ok(c, cs, pvr_recv(c->t, 0, 2, big8, sizeof big8, &len), "recv 1")) return;
        if (len != 1 || big8[0] != (unsigned char)(0x40 + c->rank) || big8[1] != 0xee)
            conf_fail(c, cs, "1-byte message: len %zu value 0x%02x next 0x%02x", len, big8[0],
                      big8[1]);
        one = (unsigned char)(0x80 + c->rank);
        if (!conf_ok(c, cs, pvr_send(c->t, 0, 1, NULL, 0), "send 0")) return;
        if (!conf_ok(c, cs, pvr_send(c->t, 0, 2, &one, 1), "send 1")) return;
    }

    /* 64 MiB between 0 and 1, both ways, content checked. */
    if (c->rank <= 1) {
        const size_t n = (size_t)64 << 20;
        unsigned char *b = malloc(n);
        size_t bad;
        double t0;
        if (!b) {
            conf_fail(c, cs, "out of memory for 64 MiB");
            return;
        }
        t0 = now_ms();
        if (c->rank == 0) {
            fill(b, n, 1000);
            if (!conf_ok(c, cs, pvr_send(c->t, 1, 3, b, n), "send 64 MiB")) goto out;
            memset(b, 0, n);
            len = 0;
            if (!conf_ok(c, cs, pvr_recv(c->t, 1, 3, b, n, &len), "recv 64 MiB")) goto out;
            if (len != n || (bad = check(b, n, 1001)) != n)
                conf_fail(c, cs, "64 MiB reply: len %zu, first bad byte %zu", len,
                          len != n ? (size_t)0 : bad);
            fprintf(stderr, "conform[0/%d %s] sizes: 64 MiB round trip %.1f ms\n", c->size,
                    c->backend, now_ms() - t0);
        } else {
            len = 0;
            if (!conf_ok(c, cs, pvr_recv(c->t, 0, 3, b, n, &len), "recv 64 MiB")) goto out;
            if (len != n || (bad = check(b, n, 1000)) != n)
                conf_fail(c, cs, "64 MiB message: len %zu, first bad byte %zu", len,
                          len != n ? (size_t)0 : bad);
            fill(b, n, 1001);
            conf_ok(c, cs, pvr_send(c->t, 0, 3, b, n), "send 64 MiB");
        }
    out:
        free(b);
    }
}

/* --- ring ----------------------------------------------------------------- */

static void case_ring(conf *c)
{
    const char *cs = "ring";
    static const size_t sizes[] = {0, 1, 1000, 65539, (1u << 20) + 7, 4u << 20};
    int to = (c->rank + 1) % c->size, from = (c->rank + c->size - 1) % c->size;
    size_t maxn = 4u << 20;
    unsigned char *sb = malloc(maxn), *rb = malloc(maxn + 1);
    if (!sb || !rb) {
        conf_fail(c, cs, "out of memory");
        free(sb);
        free(rb);
        return;
    }
    for (size_t i = 0; i < sizeof sizes / sizeof *sizes && !c->broken; i++) {
        size_t n = sizes[i], len = (size_t)-1, bad;
        fill(sb, n, (unsigned)(c->rank * 100 + i));
        memset(rb, 0, n + 1);
        if (!conf_ok(c, cs, pvr_sendrecv(c->t, to, 20 + (int)i, sb, n, from, 20 + (int)i, rb, n + 1, &len),
                     "sendrecv"))
            break;
        if (len != n || (bad = check(rb, n, (unsigned)(from * 100 + i))) != n)
            conf_fail(c, cs, "%zu bytes from %d: len %zu, first bad byte %zu", n, from, len,
                      len != n ? (size_t)0 : bad);
    }
    free(sb);
    free(rb);
}

/* --- one-sided ------------------------------------------------------------ */

static void case_onesided(conf *c)
{
    const char *cs = "onesided";
    const size_t W = (1u << 20) + 123;
    unsigned caps = pvr_transport_caps(c->t);
    int to = (c->rank + 1) % c->size, from = (c->rank + c->size - 1) % c->size;
    static const size_t offs[] = {0, 1, 4096, 65536 + 5};
    static const size_t lens[] = {1, 7, 4096, 100000};
    unsigned char *win = NULL, *buf;
    size_t i;
    if (!(caps & PVR_CAP_ONE_SIDED)) {
        fprintf(stderr, "conform[%d/%d %s] onesided: skipped: backend has no PVR_CAP_ONE_SIDED\n",
                c->rank, c->size, c->backend);
        return;
    }
    buf = malloc(W);
    if (!buf) {
        conf_fail(c, cs, "out of memory");
        return;
    }
    for (int round = 0; round < 2 && !c->broken; round++) {
        if (!conf_ok(c, cs, pvr_transport_expose(c->t, W, (void **)&win), "expose")) break;
        if (!win) {
            conf_fail(c, cs, "expose gave a NULL base");
            c->broken = 1;
            break;
        }
        memset(win, 0, W);
        if (!conf_ok(c, cs, pvr_fence(c->t), "fence 0")) break;
        /* Puts at several offsets and sizes into the next rank, plus the
         * window's last bytes. Regions do not overlap. */
        for (i = 0; i < 4; i++) {
            size_t off = offs[i] * 2 + i * 200000;
            fill(buf, lens[i], (unsigned)(c->rank * 10 + i + round * 1000));
            if (!conf_ok(c, cs, pvr_put(c->t, to, off, buf, lens[i]), "put")) goto done;
        }
        fill(buf, 3, (unsigned)(c->rank + 77));
        if (!conf_ok(c, cs, pvr_put(c->t, to, W - 3, buf, 3), "put at the window end")) goto done;
        if (!conf_ok(c, cs, pvr_fence(c->t), "fence 1")) goto done;
        for (i = 0; i < 4; i++) {
            size_t off = offs[i] * 2 + i * 200000, bad;
            if ((bad = check(win + off, lens[i], (unsigned)(from * 10 + i + round * 1000))) != lens[i])
                conf_fail(c, cs, "put of %zu bytes at %zu from %d: first bad byte %zu", lens[i], off,
                          from, bad);
        }
        if (check(win + W - 3, 3, (unsigned)(from + 77)) != 3)
            conf_fail(c, cs, "put at the window end from %d is wrong", from);
        /* Get back what we put into the next rank. */
        for (i = 0; i < 4; i++) {
            size_t off = offs[i] * 2 + i * 200000, bad;
            memset(buf, 0, lens[i]);
            if (!conf_ok(c, cs, pvr_get(c->t, to, off, buf, lens[i]), "get")) goto done;
            if ((bad = check(buf, lens[i], (unsigned)(c->rank * 10 + i + round * 1000))) != lens[i])
                conf_fail(c, cs, "get of %zu bytes at %zu from %d: first bad byte %zu", lens[i], off,
                          to, bad);
        }
        if (!conf_ok(c, cs, pvr_fence(c->t), "fence 2")) goto done;
        /* notify/wait: put a block, notify; the receiver waits, then reads. */
        if (caps & PVR_CAP_NOTIFY) {
            for (int k = 0; k < 3; k++) {
                size_t off = 900000 + (size_t)k * 1000, bad;
                fill(buf, 999, (unsigned)(c->rank * 31 + k + 5000));
                if (!conf_ok(c, cs, pvr_put(c->t, to, off, buf, 999), "put before notify")) goto done;
                if (!conf_ok(c, cs, pvr_notify(c->t, to, 40 + k), "notify")) goto done;
                if (!conf_ok(c, cs, pvr_wait(c->t, from, 40 + k), "wait")) goto done;
                if ((bad = check(win + off, 999, (unsigned)(from * 31 + k + 5000))) != 999)
                    conf_fail(c, cs, "block %d put before notify by %d: first bad byte %zu", k, from,
                              bad);
            }
            if (!conf_ok(c, cs, pvr_fence(c->t), "fence 3")) goto done;
        } else {
            fprintf(stderr, "conform[%d/%d %s] onesided: notify/wait skipped: no PVR_CAP_NOTIFY\n",
                    c->rank, c->size, c->backend);
        }
        /* load/store: our own window is the base expose gave; a store into
         * the next rank's mapped window is seen by it after a fence, and
         * what we see there is what put/get see. Without the cap: NULL. */
        if (caps & PVR_CAP_LOADSTORE) {
            unsigned char *mine = pvr_transport_peer_window(c->t, c->rank);
            unsigned char *next = pvr_transport_peer_window(c->t, to);
            size_t bad;
            if (mine != win) conf_fail(c, cs, "peer_window(self) %p is not expose's base %p", (void *)mine, (void *)win);
            if (pvr_transport_window_len(c->t) != W)
                conf_fail(c, cs, "window_len %zu, exposed %zu", pvr_transport_window_len(c->t), W);
            if (pvr_transport_peer_window(c->t, c->size) || pvr_transport_peer_window(c->t, -1))
                conf_fail(c, cs, "peer_window of a rank out of range is not NULL");
            if (!next) {
                conf_fail(c, cs, "peer_window(%d) is NULL with PVR_CAP_LOADSTORE", to);
                goto done;
            }
            fill(buf, 5000, (unsigned)(c->rank * 7 + 6000 + round));
            memcpy(next + 300000, buf, 5000);
            if (!conf_ok(c, cs, pvr_fence(c->t), "fence after stores")) goto done;
            if ((bad = check(win + 300000, 5000, (unsigned)(from * 7 + 6000 + round))) != 5000)
                conf_fail(c, cs, "store by %d into our window: first bad byte %zu", from, bad);
            memset(buf, 0, 5000);
            if (!conf_ok(c, cs, pvr_get(c->t, to, 300000, buf, 5000), "get after stores")) goto done;
            if (memcmp(buf, next + 300000, 5000) != 0) conf_fail(c, cs, "get and a load from %d disagree", to);
            if (!conf_ok(c, cs, pvr_fence(c->t), "fence 4")) goto done;
        } else if (pvr_transport_peer_window(c->t, to)) {
            conf_fail(c, cs, "peer_window is not NULL without PVR_CAP_LOADSTORE");
        }
        if (!conf_ok(c, cs, pvr_transport_unexpose(c->t), "unexpose")) goto done;
    }
done:
    free(buf);
}

/* --- barrier -------------------------------------------------------------- */

static void case_barrier(conf *c)
{
    const char *cs = "barrier";
    for (int round = 0; round < 3 && !c->broken; round++) {
        int late = (round * 2 + 1) % c->size;
        double tt[2];
        void *all = NULL;
        size_t *lens = NULL;
        if (c->rank == late) {
            struct timespec ts = {0, 150000000L};
            nanosleep(&ts, NULL);
        }
        tt[0] = now_ms();
        if (!conf_ok(c, cs, pvr_barrier(c->t), "barrier")) return;
        tt[1] = now_ms();
        if (c->rank == 0) lens = calloc((size_t)c->size, sizeof *lens);
        if (!conf_ok(c, cs, pvr_gatherv(c->t, 0, tt, sizeof tt, c->rank == 0 ? &all : NULL, lens),
                     "gatherv of times")) {
            free(lens);
            return;
        }
        if (c->rank == 0) {
            const double *v = all;
            double max_in = -1e300, min_out = 1e300;
            for (int r = 0; r < c->size; r++) {
                if (lens[r] != sizeof tt) conf_fail(c, cs, "time block of rank %d has %zu bytes", r, lens[r]);
                if (v[2 * r] > max_in) max_in = v[2 * r];
                if (v[2 * r + 1] < min_out) min_out = v[2 * r + 1];
            }
            if (min_out < max_in)
                conf_fail(c, cs, "round %d: a rank left at %.3f ms before the last arrived at %.3f ms",
                          round, min_out, max_in);
            free(all);
        }
        free(lens);
    }
}

/* --- collectives ---------------------------------------------------------- */

static size_t gather_len(int r, int round)
{
    return (r + round) % 3 == 0 ? 0 : (size_t)r * 1000 + 17 + (size_t)round;
}

static void case_collectives(conf *c)
{
    const char *cs = "collectives";
    static const size_t sizes[] = {0, 1, 10000, (1u << 20) + 1};
    int roots[3] = {0, c->size - 1, c->size / 2};
    unsigned char *b = malloc((1u << 20) + 1);
    if (!b) {
        conf_fail(c, cs, "out of memory");
        return;
    }
    for (int ri = 0; ri < 3 && !c->broken; ri++) {
        for (size_t i = 0; i < sizeof sizes / sizeof *sizes; i++) {
            size_t n = sizes[i], bad;
            unsigned seed = (unsigned)(roots[ri] * 13 + i + 300);
            if (c->rank == roots[ri]) fill(b, n, seed);
            else memset(b, 0, n);
            if (!conf_ok(c, cs, pvr_bcast(c->t, roots[ri], b, n), "bcast")) goto out;
            if ((bad = check(b, n, seed)) != n)
                conf_fail(c, cs, "bcast of %zu bytes from root %d: first bad byte %zu", n, roots[ri],
                          bad);
        }
    }
    for (int round = 0; round < 2 && !c->broken; round++) {
        int root = round == 0 ? 0 : c->size - 1;
        size_t mine = gather_len(c->rank, round), off = 0;
        void *all = NULL;
        size_t *lens = calloc((size_t)c->size, sizeof *lens);
        unsigned char *blk = malloc(mine ? mine : 1);
        if (!lens || !blk) {
            conf_fail(c, cs, "out of memory");
            free(lens);
            free(blk);
            break;
        }
        fill(blk, mine, (unsigned)(c->rank + 700 + round));
        if (!conf_ok(c, cs,
                     pvr_gatherv(c->t, root, blk, mine, c->rank == root ? &all : NULL,
                                 c->rank == root ? lens : NULL),
                     "gatherv")) {
            free(lens);
            free(blk);
            break;
        }
        if (c->rank == root) {
            for (int r = 0; r < c->size; r++) {
                size_t want = gather_len(r, round), bad;
                if (lens[r] != want) {
                    conf_fail(c, cs, "gatherv to %d: block of rank %d has %zu bytes, want %zu", root,
                              r, lens[r], want);
                    break;
                }
                if ((bad = check((unsigned char *)all + off, want, (unsigned)(r + 700 + round))) != want)
                    conf_fail(c, cs, "gatherv to %d: block of rank %d: first bad byte %zu", root, r,
                              bad);
                off += want;
            }
            free(all);
        }
        free(lens);
        free(blk);
    }
out:
    free(b);
}

/* --- eproto --------------------------------------------------------------- */

static void case_eproto(conf *c)
{
    const char *cs = "eproto";
    enum { CAP = 10 };
    unsigned char msg[CAP + 1], rb[32];
    size_t len = 0, bad;
    pvr_status s;
    if (c->size < 2) {
        fprintf(stderr, "conform[%d/%d %s] eproto: skipped: needs 2 ranks\n", c->rank, c->size,
                c->backend);
        return;
    }
    if (c->rank == 1) {
        fill(msg, sizeof msg, 9);
        if (!conf_ok(c, cs, pvr_send(c->t, 0, 60, msg, CAP), "send cap bytes")) return;
        if (!conf_ok(c, cs, pvr_send(c->t, 0, 62, msg, CAP + 1), "send cap + 1 bytes")) return;
    }
    if (!conf_ok(c, cs, pvr_barrier(c->t), "barrier")) return;
    /* rank 0's handle is about to fail on purpose: no closing barrier */
    c->broken = 1;
    if (c->rank != 0) return;
    memset(rb, 0xa5, sizeof rb);
    s = pvr_recv(c->t, 1, 60, rb, CAP, &len);
    if (s != PVR_OK) {
        conf_fail(c, cs, "%d bytes into a %d-byte buffer gave %s (%s), want PVR_OK", CAP, CAP, pvr_status_name(s),
                  pvr_transport_errmsg(c->t));
        return;
    }
    if (len != CAP || (bad = check(rb, CAP, 9)) != CAP)
        conf_fail(c, cs, "exact fit: length %zu (want %d), first bad byte %zu", len, CAP, len != CAP ? 0 : bad);
    for (size_t i = CAP; i < sizeof rb; i++)
        if (rb[i] != 0xa5) {
            conf_fail(c, cs, "exact fit: guard byte %zu past the %d-byte cap was written", i, CAP);
            break;
        }
    memset(rb, 0xa5, sizeof rb);
    len = 0;
    s = pvr_recv(c->t, 1, 62, rb, CAP, &len);
    if (s != PVR_EPROTO)
        conf_fail(c, cs, "%d bytes into a %d-byte buffer gave %s, want PVR_EPROTO", CAP + 1, CAP,
                  pvr_status_name(s));
    if (len != CAP + 1) conf_fail(c, cs, "too long: reported length %zu, want the real %d", len, CAP + 1);
    for (size_t i = CAP; i < sizeof rb; i++)
        if (rb[i] != 0xa5) {
            conf_fail(c, cs, "too long: byte %zu past the %d-byte cap was written (overrun)", i, CAP);
            break;
        }
    if (!pvr_transport_errmsg(c->t)[0]) conf_fail(c, cs, "no error message after PVR_EPROTO");
    s = pvr_send(c->t, 1, 61, NULL, 0);
    if (s != PVR_ESTATE)
        conf_fail(c, cs, "call after the error gave %s, want PVR_ESTATE (sticky)", pvr_status_name(s));
}

/* --- kill ----------------------------------------------------------------- */
#ifndef PVR_CONFORM_NO_MAIN /* a process case: it raises SIGKILL */

static volatile sig_atomic_t kill_got_term;
static void kill_on_term(int sig)
{
    (void)sig;
    kill_got_term = 1;
}

static int case_kill(conf *c)
{
    int to = (c->rank + 1) % c->size, from = (c->rank + c->size - 1) % c->size;
    unsigned char sb[4096], rb[4096];
    double t0 = now_ms();
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = kill_on_term;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGTERM, &sa, NULL);
    if (c->size < 2) {
        fprintf(stderr, "conform[%d/%d %s] kill: needs 2 ranks\n", c->rank, c->size, c->backend);
        return 1;
    }
    for (int round = 0; now_ms() - t0 < 60000; round++) {
        size_t len;
        pvr_status s;
        if (round == 3 && c->rank == c->size - 1) {
            fprintf(stderr, "conform[%d/%d %s] kill: raising SIGKILL in round %d\n", c->rank, c->size,
                    c->backend, round);
            raise(SIGKILL);
        }
        memset(sb, round & 0xff, sizeof sb);
        s = pvr_sendrecv(c->t, to, 70, sb, sizeof sb, from, 70, rb, sizeof rb, &len);
        if (s == PVR_OK) s = pvr_barrier(c->t);
        if (s != PVR_OK) {
            fprintf(stderr,
                    "conform[%d/%d %s] kill: expected error after %.0f ms in round %d: %s (%s)%s\n",
                    c->rank, c->size, c->backend, now_ms() - t0, round, pvr_status_name(s),
                    pvr_transport_errmsg(c->t), kill_got_term ? " [SIGTERM seen]" : "");
            return 3;
        }
    }
    fprintf(stderr, "conform[%d/%d %s] kill: FAIL: no error within 60 s\n", c->rank, c->size,
            c->backend);
    return 1;
}

#endif

/* --- running the cases ---------------------------------------------------- */

typedef struct conf_case {
    const char *name;
    void (*fn)(conf *);
} conf_case;

static const conf_case cases[] = {
    {"order", case_order},       {"sizes", case_sizes},
    {"ring", case_ring},         {"onesided", case_onesided},
    {"barrier", case_barrier},   {"collectives", case_collectives},
    {"eproto", case_eproto},     {NULL, NULL}};

/*
 * Runs the cases (only: one of them, NULL = all but kill) on an open
 * transport, then the closing barrier unless a case broke the handle.
 * Returns the number of failures on this rank. The in-process suite
 * (tests/inproc) includes this file with PVR_CONFORM_NO_MAIN and runs it
 * on every thread of a loop job.
 */
static int conform_run(pvr_transport *t, const char *backend, const char *only)
{
    conf c;
    memset(&c, 0, sizeof c);
    c.t = t;
    c.backend = backend;
    c.rank = pvr_transport_rank(t);
    c.size = pvr_transport_size(t);
    for (int i = 0; cases[i].name && !c.broken; i++) {
        if (only && strcmp(only, cases[i].name) != 0) continue;
        cases[i].fn(&c);
    }
    if (!c.broken) conf_ok(&c, "final", pvr_barrier(c.t), "closing barrier");
    if (c.failures)
        fprintf(stderr, "conform[%d/%d %s]: %d failure(s)\n", c.rank, c.size, backend, c.failures);
    return c.failures;
}

#ifndef PVR_CONFORM_NO_MAIN
static void usage(FILE *f)
{
    fprintf(f, "usage: conform --backend NAME [--case NAME]\n"
               "cases: order sizes ring onesided barrier collectives eproto kill (default: all but kill)\n");
}

int main(int argc, char **argv)
{
    static const struct option lo[] = {{"backend", required_argument, NULL, 'b'},
                                       {"case", required_argument, NULL, 'c'},
                                       {"help", no_argument, NULL, 'h'},
                                       {NULL, 0, NULL, 0}};
    const char *backend = NULL, *only = NULL;
    conf c;
    pvr_err err;
    pvr_status s;
    int o, known = 0;

    while ((o = getopt_long(argc, argv, "b:c:h", lo, NULL)) != -1) {
        switch (o) {
        case 'b': backend = optarg; break;
        case 'c': only = optarg; break;
        case 'h': usage(stdout); return 0;
        default: usage(stderr); return 2;
        }
    }
    if (!backend || optind != argc) {
        usage(stderr);
        return 2;
    }
    if (only) {
        known = strcmp(only, "kill") == 0;
        for (int i = 0; cases[i].name; i++) known |= strcmp(only, cases[i].name) == 0;
        if (!known) {
            fprintf(stderr, "conform: unknown case '%s'\n", only);
            usage(stderr);
            return 2;
        }
    }
    memset(&c, 0, sizeof c);
    c.backend = backend;
    err.msg[0] = 0;
    s = pvr_transport_open(backend, NULL, &c.t, &err);
    if (s != PVR_OK) {
        fprintf(stderr, "conform[%s %s] open: FAIL: %s: %s\n", getenv("PVR_RANK") ? getenv("PVR_RANK") : "?",
                backend, pvr_status_name(s), err.msg);
        return 2;
    }
    c.rank = pvr_transport_rank(c.t);
    c.size = pvr_transport_size(c.t);
    /* The suite looks for left-over /dev/shm segments of this job. */
    if (c.rank == 0 && getenv("PVR_JOB"))
        fprintf(stderr, "conform[0/%d %s] job %s\n", c.size, backend, getenv("PVR_JOB"));
    if (only && strcmp(only, "kill") == 0) {
        int rc = case_kill(&c);
        pvr_transport_close(c.t);
        return rc;
    }
    c.failures = conform_run(c.t, backend, only);
    pvr_transport_close(c.t);
    return c.failures ? 1 : 0;
}
#endif
