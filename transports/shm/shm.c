/*
 * shm.c - the "shm" transport: ranks as processes on one node, talking
 * through one POSIX shared-memory segment per job.
 *
 * Layout of the segment "/pvr-<job>" (mode 0600, created O_EXCL by rank 0):
 *   shmtx_hdr      magic/version (written last), rank count, ring size,
 *                  owner uid, a hash of the job token, every rank's pid and
 *                  closed flag, the barrier counters, the expose handshake,
 *                  one doorbell per rank
 *   rings          one single-producer single-consumer byte ring per
 *                  ordered pair (src -> dst), P*P of them
 *   windows        (page-aligned, after the rings) the one-sided windows of
 *                  all ranks while a window is exposed; the segment is grown
 *                  on expose and shrunk again (ftruncate) on unexpose
 *
 * Memory: every byte of the segment is reserved with posix_fallocate when
 * it is created or grown (rank 0 at open and at expose), never left sparse:
 * with a sparse file a full /dev/shm shows up as SIGBUS at the first store
 * into a page tmpfs cannot supply. A failed reservation is an error on
 * every rank (PVR_ENOMEM) naming /dev/shm, the bytes needed and what is
 * free. Shared images (pvr_image_create_shared) are expose windows too.
 *
 * Lifetime: rank 0 creates the segment (O_EXCL: a name already there means
 * the job id is in use, PVR_ESTATE), reserves and initialises it, registers
 * its pid and writes the magic word last; the others wait (with the
 * timeout) for it to appear with the right size, owner and magic, check the
 * token hash, and claim their rank slot (compare-and-swap of the pid). After
 * a startup barrier (every rank has it mapped) every rank unlinks the name
 * (the first one wins): the mappings and the kept file descriptors stay
 * valid, and nothing is left in /dev/shm even if every rank is then killed
 * with SIGKILL. If startup fails, the first registered rank to close
 * unlinks the name (the job cannot start any more), so a rank killed during
 * startup leaves nothing as long as one rank of the job survives it; the
 * unlink checks the name still is our segment (same inode), never another
 * job's. pvr-run's watchdog removes "/pvr-<job>*" when the whole job dies.
 *
 * Jobs sharing an id: rank 0 of the second job finds the name taken
 * (PVR_ESTATE, "job id ... is in use"); a rank of the second job that finds
 * the first job's segment is refused because the hash of its PVR_TOKEN
 * (pvr-run makes one per job) differs ("belongs to another job"), before it
 * touches the segment. Ranks that never registered do not mark a slot
 * closed nor unlink. Without tokens (both NULL) only rank 0's O_EXCL tells
 * jobs apart.
 *
 * Two-sided: a message is a 16-byte header (kind, tag, length) and its
 * payload, streamed through the pair's ring in chunks as space allows, so
 * any size (64 MiB and more) passes through a bounded buffer. The receiver
 * keeps, per source, the state of the message it is reading; messages that
 * nobody asked for yet (another tag) are buffered in process memory, in
 * order, and matched later, so matching is per (source, tag) in order.
 * send, recv and sendrecv share one progress loop: while its own send is
 * blocked on a full ring a rank also drains the rings from all peers into
 * its buffer queue, so send-send exchanges cannot deadlock. Messages to
 * self go straight into the local queue.
 *
 * Waiting: each rank has a doorbell (sequence counter + process-shared
 * robust mutex + CLOCK_MONOTONIC condvar). Whoever writes into a ring, frees
 * space in it, or completes a barrier rings the doorbell of the rank that
 * may wait for it. A waiter sleeps on its doorbell in slices of at most
 * SHMTX_SLICE_MS, and between slices checks the peers it waits for with
 * kill(pid, 0) and their closed flags: a vanished peer gives PVR_EPEERLOST
 * naming the rank (an exited but unreaped process, a zombie, counts as
 * gone: /proc/<pid>/stat); no progress for t->timeout_ms gives PVR_ETIMEDOUT (the
 * timeout counts from the last progress, so a long transfer that keeps
 * moving does not time out).
 *
 * One-sided: expose(len) is collective: every rank posts len, a barrier,
 * all check the lengths agree (else PVR_EINVAL on every rank), rank 0 grows
 * the segment by P windows of len rounded up to a page (zero-filled), a
 * barrier, and every rank maps the window area. put/get are one memcpy into
 * / out of the peer's window; peer_window hands out the mapping itself
 * (PVR_CAP_LOADSTORE). fence is a barrier with full memory fences.
 * notify/wait travel as zero-length messages of their own kind through the
 * rings, so they are ordered after every earlier put (the ring hand-off has
 * release/acquire semantics).
 *
 * Decisions where the headers leave room: a job id is required when
 * size > 1 (PVR_JOB); with size 1 and none given a private one is made up.
 * Rank -1 with size 1 means rank 0. At most SHMTX_MAX_RANKS ranks.
 * A too-long message for recv is PVR_EPROTO with its real length in *len,
 * nothing of it written, and is not consumed further (the handle is failed
 * anyway).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <time.h>
#include <unistd.h>

#include "pvr/transport_plugin.h"

#define SHMTX_MAGIC 0x50565253484d3031ull /* "PVRSHM01" */
#define SHMTX_VERSION 2u
#define SHMTX_MAX_RANKS 128
#define SHMTX_SLICE_MS 50
#define SHMTX_CHECK_MS 2  /* no progress this long: check the peers are alive */
#define SHMTX_SPIN_US 50  /* default spin before sleeping (ranks <= cores) */
#define SHMTX_RING_MAX (1u << 20)
#define SHMTX_RING_MIN (1u << 12)
#define SHMTX_RING_BUDGET (64u << 20)
#define SHMTX_CACHELINE 64

enum { SHMTX_KIND_DATA = 1, SHMTX_KIND_NOTIFY = 2 };

/* --- shared layout -------------------------------------------------------- */

typedef struct shmtx_bell {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    uint64_t seq;     /* atomic */
    uint32_t waiters; /* atomic */
} shmtx_bell;

typedef struct shmtx_rank {
    int64_t pid;        /* atomic; 0 until registered */
    uint32_t closed;    /* atomic; 1 after a normal close */
    uint64_t expose_len; /* expose handshake */
    char pad[SHMTX_CACHELINE - 24];
} shmtx_rank;

typedef struct shmtx_hdr {
    uint64_t magic; /* atomic; written last by rank 0 */
    uint32_t version;
    uint32_t nranks;
    uint64_t ring_size;
    uint64_t rings_off;  /* from segment start */
    uint64_t window_off; /* page aligned */
    uint64_t total;      /* bytes without windows */
    int64_t uid;
    uint32_t bar_count; /* atomic */
    uint32_t bar_gen;   /* atomic */
    uint32_t expose_status; /* written by rank 0 between the expose barriers */
    uint32_t expose_errno;  /* why rank 0 could not grow the segment */
    uint64_t expose_stride;
    uint64_t token_hash;    /* of the job's PVR_TOKEN: tells jobs sharing an id apart */
    /* then: shmtx_rank ranks[P]; shmtx_bell bells[P] */
} shmtx_hdr;

typedef struct shmtx_ring {
    uint64_t head; /* atomic: bytes ever written (producer) */
    char pad0[SHMTX_CACHELINE - 8];
    uint64_t tail; /* atomic: bytes ever consumed (consumer) */
    char pad1[SHMTX_CACHELINE - 8];
    /* then ring_size data bytes */
} shmtx_ring;

typedef struct shmtx_msghdr {
    uint32_t kind;
    int32_t tag;
    uint64_t len;
} shmtx_msghdr;

/* --- process-local state -------------------------------------------------- */

typedef struct shmtx_qmsg {
    struct shmtx_qmsg *next;
    int src, kind, tag;
    size_t len;
    unsigned char *data;
} shmtx_qmsg;

/* The message being read from one source's ring. */
typedef struct shmtx_in {
    int active;   /* header read, payload pending */
    int to_user;  /* payload goes into the posted receive */
    shmtx_msghdr h;
    unsigned char *dst;
    size_t got;
    shmtx_qmsg *q;
} shmtx_in;

/* One posted receive (at most one per call). */
typedef struct shmtx_post {
    int active, done;
    int src, kind, tag;
    unsigned char *buf;
    size_t cap;
    size_t *len;
} shmtx_post;

/* One send in progress. */
typedef struct shmtx_out {
    int active;
    int dst;
    shmtx_msghdr h;
    const unsigned char *buf;
    size_t sent; /* of sizeof h + len */
} shmtx_out;

struct shmtx {
    int fd;
    int created;  /* rank 0: we created the name */
    int unlinked; /* the name is gone */
    int started;  /* startup barrier passed */
    int registered; /* our pid is in the segment (it is our job's) */
    char name[160];
    unsigned char *base;
    size_t map_len;
    shmtx_hdr *hdr;
    shmtx_rank *ranks;
    shmtx_bell *bells;
    unsigned char *win;
    size_t win_map;
    size_t win_stride;
    shmtx_in *in;   /* [P] */
    shmtx_qmsg *qhead, *qtail;
    double spin_us; /* spin this long on the doorbell before sleeping */
};

/* --- small helpers -------------------------------------------------------- */

#define LD(p) __atomic_load_n((p), __ATOMIC_ACQUIRE)
#define ST(p, v) __atomic_store_n((p), (v), __ATOMIC_RELEASE)

static struct shmtx *shmtx_st(pvr_transport *t) { return (struct shmtx *)pvri_tstate(t); }

static size_t shmtx_align(size_t v, size_t a) { return (v + a - 1) / a * a; }

static size_t shmtx_page(void)
{
    long p = sysconf(_SC_PAGESIZE);
    return p > 0 ? (size_t)p : 4096;
}

static shmtx_ring *shmtx_ring_at(struct shmtx *s, int src, int dst)
{
    size_t stride = sizeof(shmtx_ring) + (size_t)s->hdr->ring_size;
    return (shmtx_ring *)(s->base + s->hdr->rings_off +
                          ((size_t)src * s->hdr->nranks + (size_t)dst) * stride);
}

static unsigned char *shmtx_ring_data(shmtx_ring *r) { return (unsigned char *)(r + 1); }

static void shmtx_sleep_ms(double ms)
{
    struct timespec ts;
    if (ms <= 0) return;
    ts.tv_sec = (time_t)(ms / 1000.0);
    ts.tv_nsec = (long)((ms - (double)ts.tv_sec * 1000.0) * 1e6);
    nanosleep(&ts, NULL);
}

static void shmtx_lock(pthread_mutex_t *mu)
{
    int rc = pthread_mutex_lock(mu);
    /* A rank died holding it: the state it guards (a waiter count) is
     * repaired by the waiters themselves; the death is reported by the
     * liveness check. */
    if (rc == EOWNERDEAD) pthread_mutex_consistent(mu);
}

static void shmtx_ring_bell(struct shmtx *s, int r)
{
    shmtx_bell *b = &s->bells[r];
    __atomic_add_fetch(&b->seq, 1, __ATOMIC_SEQ_CST);
    if (__atomic_load_n(&b->waiters, __ATOMIC_SEQ_CST) > 0) {
        shmtx_lock(&b->mu);
        pthread_cond_broadcast(&b->cv);
        pthread_mutex_unlock(&b->mu);
    }
}

static void shmtx_cpu_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

/* Sleeps on our doorbell until it moves past `seen` or ms pass. A short
 * spin first (spin_us, only when every rank has a core of its own): most
 * waits inside a frame end within microseconds, and a futex wake-up and
 * reschedule cost more than that. */
static void shmtx_wait_bell(struct shmtx *s, int me, uint64_t seen, double ms)
{
    shmtx_bell *b = &s->bells[me];
    struct timespec ts;
    long ns;
    if (ms <= 0) return;
    if (s->spin_us > 0) {
        double t0 = pvri_now_ms();
        for (unsigned i = 1;; i++) {
            if (__atomic_load_n(&b->seq, __ATOMIC_ACQUIRE) != seen) return;
            if ((i & 63) == 0 && (pvri_now_ms() - t0) * 1e3 >= s->spin_us) break;
            shmtx_cpu_relax();
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &ts);
    ns = ts.tv_nsec + (long)(ms * 1e6);
    ts.tv_sec += ns / 1000000000L;
    ts.tv_nsec = ns % 1000000000L;
    shmtx_lock(&b->mu);
    __atomic_add_fetch(&b->waiters, 1, __ATOMIC_SEQ_CST);
    while (__atomic_load_n(&b->seq, __ATOMIC_SEQ_CST) == seen) {
        int rc = pthread_cond_timedwait(&b->cv, &b->mu, &ts);
        if (rc == EOWNERDEAD) pthread_mutex_consistent(&b->mu);
        else if (rc == ETIMEDOUT) break;
    }
    __atomic_sub_fetch(&b->waiters, 1, __ATOMIC_SEQ_CST);
    pthread_mutex_unlock(&b->mu);
}

/* 1 when pid has exited but nobody reaped it yet (kill(pid, 0) still
 * succeeds on a zombie): a launcher blocked elsewhere must not turn a dead
 * peer into a timeout. Linux /proc; elsewhere this just says 0. */
static int shmtx_is_zombie(pid_t pid)
{
    char path[64], buf[256], *rp;
    ssize_t n;
    int fd;
    snprintf(path, sizeof path, "/proc/%ld/stat", (long)pid);
    fd = open(path, O_RDONLY);
    if (fd < 0) return 0;
    n = read(fd, buf, sizeof buf - 1);
    close(fd);
    if (n <= 0) return 0;
    buf[n] = 0;
    rp = strrchr(buf, ')'); /* the command name may contain anything */
    return rp && rp[1] == ' ' && (rp[2] == 'Z' || rp[2] == 'X');
}

/* 1 when rank r is gone: exited, killed, or closed its transport. */
static int shmtx_peer_gone(struct shmtx *s, int r)
{
    int64_t pid = LD(&s->ranks[r].pid);
    if (LD(&s->ranks[r].closed)) return 1;
    if (pid <= 0) return 0;
    if (kill((pid_t)pid, 0) == -1 && errno == ESRCH) return 1;
    return shmtx_is_zombie((pid_t)pid);
}

/* The wait helper every blocking loop uses. `peers` lists the ranks whose
 * death would stop progress (-1 = all). Returns OK to retry, or an error. */
typedef struct shmtx_waiter {
    double last_progress;
    uint64_t seen;
    int gone_once; /* a peer looked gone; re-check progress once more */
} shmtx_waiter;

static void shmtx_waiter_init(struct shmtx *s, int me, shmtx_waiter *w)
{
    w->last_progress = pvri_now_ms();
    w->seen = __atomic_load_n(&s->bells[me].seq, __ATOMIC_SEQ_CST);
    w->gone_once = 0;
}

static void shmtx_progressed(struct shmtx *s, int me, shmtx_waiter *w)
{
    (void)s;
    (void)me;
    w->last_progress = pvri_now_ms();
    w->gone_once = 0;
}

static pvr_status shmtx_block(pvr_transport *t, shmtx_waiter *w, const int *peers, int npeers,
                              const char *what)
{
    struct shmtx *s = shmtx_st(t);
    double now = pvri_now_ms(), left;
    int i;
    /* The liveness check costs a kill() and a /proc read per peer: not on
     * the short waits of a frame, only once SHMTX_CHECK_MS went by without
     * progress (a dead peer is still reported within milliseconds). */
    for (i = 0; i < (npeers < 0 ? t->size : npeers) && (now - w->last_progress >= SHMTX_CHECK_MS || w->gone_once);
         i++) {
        int r = npeers < 0 ? i : peers[i];
        if (r < 0 || r == t->rank) continue;
        if (shmtx_peer_gone(s, r)) {
            /* Its last writes may have landed after our last look: give the
             * caller one more round before calling it lost. */
            if (!w->gone_once) {
                w->gone_once = 1;
                return PVR_OK;
            }
            return pvri_transport_fail(t, PVR_EPEERLOST, "%s: rank %d is gone (%s)", what, r,
                                       LD(&s->ranks[r].closed) ? "closed its transport"
                                                               : "process exited or was killed");
        }
    }
    left = w->last_progress + t->timeout_ms - now;
    if (left <= 0) {
        /* name the ranks waited for, so a user can tell which one is stuck */
        char who[96] = "";
        int k, n = 0;
        size_t used = 0;
        for (k = 0; k < (npeers < 0 ? 0 : npeers) && used < sizeof who - 16; k++) {
            if (peers[k] < 0 || peers[k] == t->rank) continue;
            used += (size_t)snprintf(who + used, sizeof who - used, "%s%d", n++ ? ", " : "", peers[k]);
        }
        if (n)
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "%s: no progress for %d ms waiting for rank%s %s", what,
                                       t->timeout_ms, n > 1 ? "s" : "", who);
        return pvri_transport_fail(t, PVR_ETIMEDOUT, "%s: no progress for %d ms (waiting for all ranks)", what,
                                   t->timeout_ms);
    }
    shmtx_wait_bell(s, t->rank, w->seen, left < SHMTX_SLICE_MS ? left : SHMTX_SLICE_MS);
    w->seen = __atomic_load_n(&s->bells[t->rank].seq, __ATOMIC_SEQ_CST);
    return PVR_OK;
}

/* --- barrier -------------------------------------------------------------- */

static pvr_status shmtx_barrier_impl(pvr_transport *t, const char *what)
{
    struct shmtx *s = shmtx_st(t);
    shmtx_hdr *h = s->hdr;
    shmtx_waiter w;
    uint32_t gen;
    pvr_status st;
    if (t->size == 1) {
        __atomic_thread_fence(__ATOMIC_SEQ_CST);
        return PVR_OK;
    }
    shmtx_waiter_init(s, t->rank, &w);
    gen = __atomic_load_n(&h->bar_gen, __ATOMIC_SEQ_CST);
    if (__atomic_add_fetch(&h->bar_count, 1, __ATOMIC_SEQ_CST) == (uint32_t)t->size) {
        __atomic_store_n(&h->bar_count, 0, __ATOMIC_SEQ_CST);
        __atomic_add_fetch(&h->bar_gen, 1, __ATOMIC_SEQ_CST);
        for (int r = 0; r < t->size; r++)
            if (r != t->rank) shmtx_ring_bell(s, r);
        return PVR_OK;
    }
    while (__atomic_load_n(&h->bar_gen, __ATOMIC_SEQ_CST) == gen) {
        if ((st = shmtx_block(t, &w, NULL, -1, what)) != PVR_OK) return st;
    }
    return PVR_OK;
}

static pvr_status shmtx_barrier(pvr_transport *t) { return shmtx_barrier_impl(t, "barrier"); }

/* --- open / close --------------------------------------------------------- */

static int shmtx_job_ok(const char *job)
{
    size_t n = strlen(job);
    if (n == 0 || n > 100) return 0;
    for (size_t i = 0; i < n; i++) {
        char c = job[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
              c == '-' || c == '_' || c == '.'))
            return 0;
    }
    return 1;
}

static pvr_status shmtx_init_sync(pvr_transport *t, struct shmtx *s)
{
    pthread_mutexattr_t ma;
    pthread_condattr_t ca;
    int rc = 0;
    if (pthread_mutexattr_init(&ma) || pthread_condattr_init(&ca))
        return pvri_transport_fail(t, PVR_ETRANSPORT, "pthread attribute init failed");
    rc |= pthread_mutexattr_setpshared(&ma, PTHREAD_PROCESS_SHARED);
    rc |= pthread_mutexattr_setrobust(&ma, PTHREAD_MUTEX_ROBUST);
    rc |= pthread_condattr_setpshared(&ca, PTHREAD_PROCESS_SHARED);
    rc |= pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    for (int r = 0; !rc && r < t->size; r++) {
        rc |= pthread_mutex_init(&s->bells[r].mu, &ma);
        rc |= pthread_cond_init(&s->bells[r].cv, &ca);
    }
    pthread_mutexattr_destroy(&ma);
    pthread_condattr_destroy(&ca);
    if (rc) return pvri_transport_fail(t, PVR_ETRANSPORT, "process-shared mutex/condvar init failed");
    return PVR_OK;
}

static void shmtx_layout(int p, size_t *ring_size, size_t *rings_off, size_t *window_off)
{
    size_t rs = SHMTX_RING_MAX;
    size_t head = sizeof(shmtx_hdr) + (size_t)p * sizeof(shmtx_rank) + (size_t)p * sizeof(shmtx_bell);
    while (rs > SHMTX_RING_MIN && rs * (size_t)p * (size_t)p > SHMTX_RING_BUDGET) rs /= 2;
    *ring_size = rs;
    *rings_off = shmtx_align(head, SHMTX_CACHELINE);
    *window_off = shmtx_align(*rings_off + (size_t)p * (size_t)p * (sizeof(shmtx_ring) + rs),
                              shmtx_page());
}

/* FNV-1a 64 of the job token (NULL counts as ""): equal hashes say the
 * same job, so a rank of another job that reuses the id is refused. The
 * segment is the user's own (mode 0600), so this is an identity check,
 * not a secret; the token itself is never stored. */
static uint64_t shmtx_token_hash(const char *token)
{
    uint64_t h = 0xcbf29ce484222325ull;
    const char *p;
    for (p = "pvr-shm-token:"; *p; p++) h = (h ^ (unsigned char)*p) * 0x100000001b3ull;
    for (p = token ? token : ""; *p; p++) h = (h ^ (unsigned char)*p) * 0x100000001b3ull;
    return h;
}

/*
 * Gives the segment [off, off + len) real pages (posix_fallocate, which
 * returns the error instead of setting errno), growing it to off + len. A
 * sparse ftruncate would let the first store past what /dev/shm can hold
 * kill the rank with SIGBUS; this fails here instead, naming /dev/shm, the
 * size needed and what is free. Returns 0 or the error number.
 */
static int shmtx_reserve(int fd, size_t off, size_t len)
{
    int rc;
    if (len == 0) return 0;
    do rc = posix_fallocate(fd, (off_t)off, (off_t)len);
    while (rc == EINTR);
    return rc;
}

static pvr_status shmtx_no_room(pvr_transport *t, const char *op, int fd, int rc, const char *what, size_t need)
{
    struct statvfs vs;
    char freebuf[64] = "";
    if (fd >= 0 && fstatvfs(fd, &vs) == 0)
        snprintf(freebuf, sizeof freebuf, ", %.1f MiB free",
                 (double)vs.f_bavail * (double)vs.f_frsize / 1048576.0);
    if (rc == ENOSPC || rc == ENOMEM || rc == EFBIG)
        return pvri_transport_fail(t, PVR_ENOMEM,
                                   "%s/dev/shm has no room for %s: it needs %zu bytes (%.1f MiB)%s (%s); "
                                   "make /dev/shm larger or the job smaller",
                                   op, what, need, (double)need / 1048576.0, freebuf, strerror(rc));
    return pvri_transport_fail(t, PVR_ETRANSPORT, "%s/dev/shm: cannot reserve %zu bytes (%.1f MiB) for %s%s: %s",
                               op, need, (double)need / 1048576.0, what, freebuf, strerror(rc));
}

/* Unlinks our segment's name, unless it now names another segment (a new
 * job that reuses the id after ours unlinked it). */
static void shmtx_unlink_ours(struct shmtx *s)
{
    struct stat a, b;
    int fd;
    if (s->unlinked || s->fd < 0 || !s->name[0]) return;
    s->unlinked = 1;
    if (fstat(s->fd, &a) != 0) return;
    fd = shm_open(s->name, O_RDONLY, 0);
    if (fd < 0) return;
    if (fstat(fd, &b) == 0 && a.st_dev == b.st_dev && a.st_ino == b.st_ino) shm_unlink(s->name);
    close(fd);
}

static void shmtx_set_ptrs(struct shmtx *s, int p)
{
    s->hdr = (shmtx_hdr *)s->base;
    s->ranks = (shmtx_rank *)(s->base + sizeof(shmtx_hdr));
    s->bells = (shmtx_bell *)(s->base + sizeof(shmtx_hdr) + (size_t)p * sizeof(shmtx_rank));
}

static pvr_status shmtx_open(pvr_transport *t, const pvr_transport_config *cfg)
{
    struct shmtx *s = shmtx_st(t);
    size_t ring_size, rings_off, window_off;
    int p = cfg->size > 0 ? cfg->size : 1;
    int rank = cfg->rank;
    double t0 = pvri_now_ms();
    uint64_t token_hash;
    pvr_status st;

    s->fd = -1;
    if (rank < 0 && p == 1) rank = 0;
    if (p > SHMTX_MAX_RANKS)
        return pvri_transport_fail(t, PVR_EINVAL, "size %d exceeds the shm limit of %d ranks", p,
                                   SHMTX_MAX_RANKS);
    if (rank < 0 || rank >= p)
        return pvri_transport_fail(t, PVR_EINVAL, "rank %d out of range for size %d (set PVR_RANK)",
                                   rank, p);
    t->rank = rank;
    t->size = p;
    {
        /* spin before sleeping only when every rank can have a core;
         * cfg->shm_spin_us (or PVR_SHM_SPIN_US, 0 = never) overrides */
        s->spin_us = pvri_host_has_cores_for(p) ? SHMTX_SPIN_US : 0;
        if (cfg->shm_spin_us > 0) s->spin_us = cfg->shm_spin_us;
        else if (cfg->shm_spin_us < 0) s->spin_us = 0;
    }
    if (!t->job[0]) {
        if (p > 1)
            return pvri_transport_fail(t, PVR_EINVAL, "no job id for a %d-rank job (set PVR_JOB)", p);
        snprintf(t->job, sizeof t->job, "solo-%ld-%lx", (long)getpid(),
                 (unsigned long)((uintptr_t)s ^ (uintptr_t)(pvri_now_ms() * 1000.0)));
    }
    if (!shmtx_job_ok(t->job))
        return pvri_transport_fail(t, PVR_EINVAL,
                                   "job id '%.40s' must be 1..100 characters of [A-Za-z0-9._-]", t->job);
    snprintf(s->name, sizeof s->name, "/pvr-%s", t->job);
    s->in = calloc((size_t)p, sizeof *s->in);
    if (!s->in) return pvri_transport_fail(t, PVR_ENOMEM, "out of memory");

    shmtx_layout(p, &ring_size, &rings_off, &window_off);
    s->map_len = window_off;

    token_hash = shmtx_token_hash(cfg->token);
    if (rank == 0) {
        int rc;
        s->fd = shm_open(s->name, O_RDWR | O_CREAT | O_EXCL, 0600);
        if (s->fd < 0 && errno == EEXIST)
            return pvri_transport_fail(t, PVR_ESTATE,
                                       "job id '%s' is in use: /dev/shm%s exists (another job with the same "
                                       "PVR_JOB is starting, or one was killed while starting; remove it if "
                                       "no such job runs)",
                                       t->job, s->name);
        if (s->fd < 0)
            return pvri_transport_fail(t, PVR_ETRANSPORT, "shm_open(%s): %s", s->name, strerror(errno));
        s->created = 1;
        /* real pages, not a sparse file: no SIGBUS later when /dev/shm is short */
        if ((rc = shmtx_reserve(s->fd, 0, s->map_len)) != 0) {
            char what[200];
            snprintf(what, sizeof what, "the job's segment %s (%d ranks)", s->name, p);
            return shmtx_no_room(t, "", s->fd, rc, what, s->map_len);
        }
        s->base = mmap(NULL, s->map_len, PROT_READ | PROT_WRITE, MAP_SHARED, s->fd, 0);
        if (s->base == MAP_FAILED) {
            s->base = NULL;
            return pvri_transport_fail(t, PVR_ETRANSPORT, "mmap(%s): %s", s->name, strerror(errno));
        }
        shmtx_set_ptrs(s, p);
        s->hdr->version = SHMTX_VERSION;
        s->hdr->nranks = (uint32_t)p;
        s->hdr->ring_size = ring_size;
        s->hdr->rings_off = rings_off;
        s->hdr->window_off = window_off;
        s->hdr->total = window_off;
        s->hdr->uid = (int64_t)geteuid();
        s->hdr->token_hash = token_hash;
        if ((st = shmtx_init_sync(t, s)) != PVR_OK) return st;
        /* registered before the magic: from the moment a peer can join, our
         * death is seen (and the name unlinked by a survivor) */
        __atomic_store_n(&s->ranks[0].pid, (int64_t)getpid(), __ATOMIC_SEQ_CST);
        s->registered = 1;
        __atomic_store_n(&s->hdr->magic, SHMTX_MAGIC, __ATOMIC_SEQ_CST);
    } else {
        struct stat sb;
        double delay = 1;
        for (;;) {
            s->fd = shm_open(s->name, O_RDWR, 0600);
            if (s->fd >= 0) {
                if (fstat(s->fd, &sb) != 0)
                    return pvri_transport_fail(t, PVR_ETRANSPORT, "fstat(%s): %s", s->name,
                                               strerror(errno));
                if (sb.st_uid != geteuid() || (sb.st_mode & 077))
                    return pvri_transport_fail(t, PVR_ETRANSPORT,
                                               "refusing %s: owned by uid %ld mode %03o, not ours",
                                               s->name, (long)sb.st_uid, (unsigned)(sb.st_mode & 0777));
                if ((size_t)sb.st_size == s->map_len) break;
                if (sb.st_size != 0)
                    return pvri_transport_fail(t, PVR_EPROTO,
                                               "%s has %ld bytes, expected %zu for %d ranks (another job "
                                               "with the same PVR_JOB and another rank count?)",
                                               s->name, (long)sb.st_size, s->map_len, p);
                close(s->fd);
                s->fd = -1;
            } else if (errno != ENOENT) {
                return pvri_transport_fail(t, PVR_ETRANSPORT, "shm_open(%s): %s", s->name,
                                           strerror(errno));
            }
            if (pvri_now_ms() - t0 > t->timeout_ms)
                return pvri_transport_fail(t, PVR_ETIMEDOUT,
                                           "rank %d: segment %s did not appear within %d ms", rank,
                                           s->name, t->timeout_ms);
            shmtx_sleep_ms(delay);
            if (delay < 50) delay *= 2;
        }
        s->base = mmap(NULL, s->map_len, PROT_READ | PROT_WRITE, MAP_SHARED, s->fd, 0);
        if (s->base == MAP_FAILED) {
            s->base = NULL;
            return pvri_transport_fail(t, PVR_ETRANSPORT, "mmap(%s): %s", s->name, strerror(errno));
        }
        shmtx_set_ptrs(s, p);
        delay = 1;
        while (__atomic_load_n(&s->hdr->magic, __ATOMIC_SEQ_CST) != SHMTX_MAGIC) {
            if (pvri_now_ms() - t0 > t->timeout_ms)
                return pvri_transport_fail(t, PVR_ETIMEDOUT,
                                           "rank %d: segment %s not initialised within %d ms", rank,
                                           s->name, t->timeout_ms);
            shmtx_sleep_ms(delay);
            if (delay < 50) delay *= 2;
        }
        if (s->hdr->version != SHMTX_VERSION || s->hdr->nranks != (uint32_t)p ||
            s->hdr->ring_size != ring_size || s->hdr->rings_off != rings_off ||
            s->hdr->window_off != window_off || s->hdr->uid != (int64_t)geteuid())
            return pvri_transport_fail(t, PVR_EPROTO,
                                       "segment %s: header mismatch (version %u, %u ranks; we are "
                                       "version %u of %d ranks)",
                                       s->name, s->hdr->version, s->hdr->nranks, SHMTX_VERSION, p);
        if (s->hdr->token_hash != token_hash)
            return pvri_transport_fail(t, PVR_ESTATE,
                                       "rank %d: /dev/shm%s belongs to another job with the same job id "
                                       "'%s' (its PVR_TOKEN differs from ours); refusing to join it",
                                       rank, s->name, t->job);
        /* Atomically: two ranks claiming the same number both check 0. */
        {
            int64_t zero = 0;
            if (!__atomic_compare_exchange_n(&s->ranks[rank].pid, &zero, (int64_t)getpid(), 0,
                                             __ATOMIC_SEQ_CST, __ATOMIC_SEQ_CST))
                return pvri_transport_fail(t, PVR_ESTATE, "rank %d is already registered in %s (pid %lld)",
                                           rank, s->name, (long long)zero);
        }
        s->registered = 1;
    }
    st = shmtx_barrier_impl(t, "startup barrier");
    if (st != PVR_OK) return st;
    s->started = 1;
    /* Every rank has it mapped: the name goes. Each rank tries, so a rank
     * killed right here cannot leave it behind. */
    shmtx_unlink_ours(s);
    return PVR_OK;
}

static void shmtx_unmap_window(struct shmtx *s)
{
    if (s->win) munmap(s->win, s->win_map);
    s->win = NULL;
    s->win_map = 0;
    s->win_stride = 0;
}

static void shmtx_close(pvr_transport *t)
{
    struct shmtx *s = shmtx_st(t);
    if (!s) return;
    /* Only a registered rank speaks for its slot: a rank of another job
     * with the same id, or a duplicate, must not mark the real one closed. */
    if (s->registered && s->base && t->rank >= 0 && t->rank < t->size && s->hdr &&
        __atomic_load_n(&s->hdr->magic, __ATOMIC_SEQ_CST) == SHMTX_MAGIC) {
        __atomic_store_n(&s->ranks[t->rank].closed, 1, __ATOMIC_SEQ_CST);
        for (int r = 0; r < t->size; r++)
            if (r != t->rank) shmtx_ring_bell(s, r);
    }
    /* Still named (startup did not finish): the job cannot start any more,
     * so whoever of it closes first removes the name - rank 0 or a joined
     * peer - and nothing is left in /dev/shm even if the rest is killed. A
     * rank that never registered (another job's, a duplicate) leaves it. */
    if (!s->started && (s->created || s->registered)) shmtx_unlink_ours(s);
    s->unlinked = 1;
    shmtx_unmap_window(s);
    if (s->base) munmap(s->base, s->map_len);
    s->base = NULL;
    if (s->fd >= 0 && (s->created || s->name[0])) close(s->fd);
    s->fd = -1;
    while (s->qhead) {
        shmtx_qmsg *q = s->qhead;
        s->qhead = q->next;
        free(q->data);
        free(q);
    }
    if (s->in) {
        for (int r = 0; r < t->size; r++)
            if (s->in[r].q) {
                free(s->in[r].q->data);
                free(s->in[r].q);
            }
        free(s->in);
        s->in = NULL;
    }
}

/* --- two-sided engine ----------------------------------------------------- */

static void shmtx_queue_push(struct shmtx *s, shmtx_qmsg *q)
{
    q->next = NULL;
    if (s->qtail) s->qtail->next = q; else s->qhead = q;
    s->qtail = q;
}

/* Takes the first queued message matching (src, kind, tag) into the post. */
static pvr_status shmtx_queue_match(pvr_transport *t, shmtx_post *p)
{
    struct shmtx *s = shmtx_st(t);
    shmtx_qmsg *q, *prev = NULL;
    for (q = s->qhead; q; prev = q, q = q->next) {
        if (q->src != p->src || q->kind != p->kind || q->tag != p->tag) continue;
        if (q->len > p->cap) {
            *p->len = q->len; /* the real length, as recv promises */
            return pvri_transport_fail(t, PVR_EPROTO,
                                       "recv from rank %d tag %d: message of %zu bytes exceeds the "
                                       "%zu-byte buffer", p->src, p->tag, q->len, p->cap);
        }
        if (q->len) memcpy(p->buf, q->data, q->len);
        *p->len = q->len;
        if (prev) prev->next = q->next; else s->qhead = q->next;
        if (s->qtail == q) s->qtail = prev;
        free(q->data);
        free(q);
        p->done = 1;
        return PVR_OK;
    }
    return PVR_OK;
}

static void shmtx_ring_read(struct shmtx *s, shmtx_ring *r, uint64_t tail, void *dst, size_t n)
{
    size_t rs = (size_t)s->hdr->ring_size;
    size_t off = (size_t)(tail % rs);
    size_t first = n < rs - off ? n : rs - off;
    memcpy(dst, shmtx_ring_data(r) + off, first);
    if (n > first) memcpy((unsigned char *)dst + first, shmtx_ring_data(r), n - first);
}

static void shmtx_ring_write(struct shmtx *s, shmtx_ring *r, uint64_t head, const void *src, size_t n)
{
    size_t rs = (size_t)s->hdr->ring_size;
    size_t off = (size_t)(head % rs);
    size_t first = n < rs - off ? n : rs - off;
    memcpy(shmtx_ring_data(r) + off, src, first);
    if (n > first) memcpy(shmtx_ring_data(r), (const unsigned char *)src + first, n - first);
}

/* Reads what is available from src's ring. *moved is set when bytes moved. */
static pvr_status shmtx_progress_in(pvr_transport *t, int src, shmtx_post *p, int *moved)
{
    struct shmtx *s = shmtx_st(t);
    shmtx_ring *r = shmtx_ring_at(s, src, t->rank);
    shmtx_in *in = &s->in[src];
    for (;;) {
        uint64_t head = LD(&r->head), tail = r->tail;
        size_t avail = (size_t)(head - tail);
        if (!in->active) {
            shmtx_msghdr h;
            if (avail < sizeof h) return PVR_OK;
            shmtx_ring_read(s, r, tail, &h, sizeof h);
            ST(&r->tail, tail + sizeof h);
            shmtx_ring_bell(s, src);
            *moved = 1;
            avail -= sizeof h;
            tail += sizeof h;
            if ((h.kind != SHMTX_KIND_DATA && h.kind != SHMTX_KIND_NOTIFY) || h.tag < 0 ||
                (h.kind == SHMTX_KIND_NOTIFY && h.len != 0) || h.len > (uint64_t)SIZE_MAX / 2)
                return pvri_transport_fail(t, PVR_EPROTO,
                                           "bad message header from rank %d (kind %u, tag %d, "
                                           "length %llu)", src, (unsigned)h.kind, (int)h.tag,
                                           (unsigned long long)h.len);
            memset(in, 0, sizeof *in);
            in->active = 1;
            in->h = h;
            if (p && p->active && !p->done && p->src == src && p->kind == (int)h.kind &&
                p->tag == h.tag) {
                if (h.len > p->cap) {
                    *p->len = (size_t)h.len;
                    return pvri_transport_fail(t, PVR_EPROTO,
                                               "recv from rank %d tag %d: message of %llu bytes "
                                               "exceeds the %zu-byte buffer", src, p->tag,
                                               (unsigned long long)h.len, p->cap);
                }
                in->to_user = 1;
                in->dst = p->buf;
            } else {
                in->q = calloc(1, sizeof *in->q);
                if (!in->q) return pvri_transport_fail(t, PVR_ENOMEM, "out of memory");
                in->q->src = src;
                in->q->kind = (int)h.kind;
                in->q->tag = h.tag;
                in->q->len = (size_t)h.len;
                if (h.len && !(in->q->data = malloc((size_t)h.len)))
                    return pvri_transport_fail(t, PVR_ENOMEM,
                                               "out of memory buffering %llu bytes from rank %d",
                                               (unsigned long long)h.len, src);
                in->dst = in->q->data;
            }
        }
        if (in->got < in->h.len) {
            size_t n = (size_t)in->h.len - in->got;
            if (n > avail) n = avail;
            if (n == 0) return PVR_OK;
            shmtx_ring_read(s, r, tail, in->dst + in->got, n);
            ST(&r->tail, tail + n);
            shmtx_ring_bell(s, src);
            in->got += n;
            *moved = 1;
        }
        if (in->got == in->h.len) {
            if (in->to_user) {
                *p->len = (size_t)in->h.len;
                p->done = 1;
                memset(in, 0, sizeof *in);
                return PVR_OK; /* stop: leave the rest for later calls */
            }
            shmtx_msghdr done_h = in->h;
            shmtx_queue_push(s, in->q);
            memset(in, 0, sizeof *in);
            /* A message started before the receive was posted (drained
             * while a send was blocked) may be the one it wants; it is
             * older than anything still in the ring, so it goes first. */
            if (p && p->active && !p->done && p->src == src && p->kind == (int)done_h.kind &&
                p->tag == done_h.tag)
                return shmtx_queue_match(t, p);
        }
    }
}

/* Writes what fits into dst's ring. */
static void shmtx_progress_out(pvr_transport *t, shmtx_out *o, int *moved)
{
    struct shmtx *s = shmtx_st(t);
    shmtx_ring *r = shmtx_ring_at(s, t->rank, o->dst);
    size_t rs = (size_t)s->hdr->ring_size;
    size_t total = sizeof o->h + (size_t)o->h.len;
    uint64_t head = r->head, tail = LD(&r->tail);
    size_t space = rs - (size_t)(head - tail);
    size_t wrote = 0;
    while (o->sent < total && space > 0) {
        size_t n;
        if (o->sent < sizeof o->h) {
            /* the header goes in whole */
            if (space < sizeof o->h) break;
            shmtx_ring_write(s, r, head, &o->h, sizeof o->h);
            n = sizeof o->h;
        } else {
            size_t off = o->sent - sizeof o->h;
            n = (size_t)o->h.len - off;
            if (n > space) n = space;
            shmtx_ring_write(s, r, head, o->buf + off, n);
        }
        head += n;
        space -= n;
        o->sent += n;
        wrote += n;
    }
    if (wrote) {
        ST(&r->head, head);
        shmtx_ring_bell(s, o->dst);
        *moved = 1;
    }
    if (o->sent == total) o->active = 0;
}

static pvr_status shmtx_self_send(pvr_transport *t, int kind, int tag, const void *buf, size_t len)
{
    struct shmtx *s = shmtx_st(t);
    shmtx_qmsg *q = calloc(1, sizeof *q);
    if (!q) return pvri_transport_fail(t, PVR_ENOMEM, "out of memory");
    q->src = t->rank;
    q->kind = kind;
    q->tag = tag;
    q->len = len;
    if (len && !(q->data = malloc(len))) {
        free(q);
        return pvri_transport_fail(t, PVR_ENOMEM, "out of memory for a %zu-byte self message", len);
    }
    if (len) memcpy(q->data, buf, len);
    shmtx_queue_push(s, q);
    return PVR_OK;
}

/* The one engine: optional send (dst >= 0) and optional receive (src >= 0). */
static pvr_status shmtx_xfer(pvr_transport *t, int kind, int dst, int stag, const void *sbuf,
                             size_t slen, int src, int rtag, void *rbuf, size_t rcap, size_t *rlen,
                             const char *what)
{
    struct shmtx *s = shmtx_st(t);
    shmtx_out o;
    shmtx_post p;
    shmtx_waiter w;
    pvr_status st;
    int peers[2], np = 0;

    memset(&o, 0, sizeof o);
    memset(&p, 0, sizeof p);
    if (dst >= 0) {
        if (dst == t->rank) {
            if ((st = shmtx_self_send(t, kind, stag, sbuf, slen)) != PVR_OK) return st;
        } else {
            o.active = 1;
            o.dst = dst;
            o.h.kind = (uint32_t)kind;
            o.h.tag = stag;
            o.h.len = slen;
            o.buf = sbuf;
            peers[np++] = dst;
        }
    }
    if (src >= 0) {
        p.active = 1;
        p.src = src;
        p.kind = kind;
        p.tag = rtag;
        p.buf = rbuf;
        p.cap = rcap;
        p.len = rlen;
        if ((st = shmtx_queue_match(t, &p)) != PVR_OK) return st;
        if (!p.done && src == t->rank)
            return pvri_transport_fail(t, PVR_ETIMEDOUT,
                                       "%s: waiting for a message from ourselves (tag %d) that was "
                                       "never sent", what, rtag);
        if (!p.done) peers[np++] = src;
    }
    shmtx_waiter_init(s, t->rank, &w);
    for (;;) {
        int moved = 0;
        int send_blocked;
        if (o.active) shmtx_progress_out(t, &o, &moved);
        if (p.active && !p.done) {
            if ((st = shmtx_progress_in(t, src, &p, &moved)) != PVR_OK) return st;
        }
        send_blocked = o.active && !moved;
        if (send_blocked) {
            /* Drain everyone into the queue so a peer blocked sending to us
             * can finish and read what we send (no send-send deadlock). */
            for (int r = 0; r < t->size; r++) {
                if (r == t->rank || (p.active && !p.done && r == src)) continue;
                if ((st = shmtx_progress_in(t, r, NULL, &moved)) != PVR_OK) return st;
            }
        }
        if (!o.active && (!p.active || p.done)) return PVR_OK;
        if (moved) {
            shmtx_progressed(s, t->rank, &w);
            continue;
        }
        {
            int live[2], nl = 0;
            for (int i = 0; i < np; i++) {
                int recv_pending = p.active && !p.done && peers[i] == src;
                /* a finished send's peer still counts when the receive
                 * half waits for the same rank (sendrecv with src == dst) */
                if (peers[i] == dst && !o.active && !recv_pending) continue;
                if (peers[i] == src && !recv_pending) continue;
                live[nl++] = peers[i];
            }
            if ((st = shmtx_block(t, &w, live, nl, what)) != PVR_OK) return st;
        }
    }
}

static pvr_status shmtx_send(pvr_transport *t, int dst, int tag, const void *buf, size_t len)
{
    return shmtx_xfer(t, SHMTX_KIND_DATA, dst, tag, buf, len, -1, 0, NULL, 0, NULL, "send");
}

static pvr_status shmtx_recv(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len)
{
    return shmtx_xfer(t, SHMTX_KIND_DATA, -1, 0, NULL, 0, src, tag, buf, cap, len, "recv");
}

static pvr_status shmtx_sendrecv(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen,
                                 int src, int rtag, void *rbuf, size_t rcap, size_t *rlen)
{
    return shmtx_xfer(t, SHMTX_KIND_DATA, dst, stag, sbuf, slen, src, rtag, rbuf, rcap, rlen,
                      "sendrecv");
}

/* --- one-sided ------------------------------------------------------------ */

static pvr_status shmtx_expose(pvr_transport *t, size_t len, void **base)
{
    struct shmtx *s = shmtx_st(t);
    shmtx_hdr *h = s->hdr;
    size_t stride, total;
    pvr_status st;
    int r;

    *base = NULL;
    if (len > ((size_t)1 << 40))
        return pvri_transport_fail(t, PVR_EINVAL, "expose: %zu bytes is more than 1 TiB", len);
    stride = shmtx_align(len ? len : 1, shmtx_page());
    if (stride > (SIZE_MAX - h->window_off) / (size_t)t->size)
        return pvri_transport_fail(t, PVR_EOVERFLOW, "expose: %d windows of %zu bytes overflow",
                                   t->size, stride);
    total = stride * (size_t)t->size;
    __atomic_store_n(&s->ranks[t->rank].expose_len, (uint64_t)len, __ATOMIC_SEQ_CST);
    if ((st = shmtx_barrier_impl(t, "expose")) != PVR_OK) return st;
    for (r = 0; r < t->size; r++) {
        uint64_t l = __atomic_load_n(&s->ranks[r].expose_len, __ATOMIC_SEQ_CST);
        if (l != (uint64_t)len)
            return pvri_transport_fail(t, PVR_EINVAL,
                                       "expose: rank %d asked for %llu bytes, we for %zu (the "
                                       "call is collective, lengths must agree)",
                                       r, (unsigned long long)l, len);
    }
    if (t->rank == 0) {
        /* Truncating to the base first drops old windows; reserving the new
         * ones gives zero-filled pages that exist (no SIGBUS on a full
         * /dev/shm, the error comes here). */
        int rc = ftruncate(s->fd, (off_t)h->window_off) == 0 ? 0 : errno;
        if (!rc && (rc = shmtx_reserve(s->fd, (size_t)h->window_off, total)) != 0) {
            /* nothing half-grown stays (fallocate frees what it took when
             * it fails; this is belt and braces); rc says why */
            int ignored = ftruncate(s->fd, (off_t)h->window_off);
            (void)ignored;
        }
        h->expose_stride = stride;
        h->expose_errno = (uint32_t)rc;
        __atomic_store_n(&h->expose_status, rc ? 2u : 1u, __ATOMIC_SEQ_CST);
    }
    if ((st = shmtx_barrier_impl(t, "expose")) != PVR_OK) return st;
    if (__atomic_load_n(&h->expose_status, __ATOMIC_SEQ_CST) != 1u) {
        char what[160];
        snprintf(what, sizeof what, "%d windows of %zu bytes (every rank's window or shared image)", t->size,
                 stride);
        return shmtx_no_room(t, "expose: ", s->fd, (int)h->expose_errno, what, total);
    }
    s->win = mmap(NULL, total, PROT_READ | PROT_WRITE, MAP_SHARED, s->fd, (off_t)h->window_off);
    if (s->win == MAP_FAILED) {
        s->win = NULL;
        return pvri_transport_fail(t, PVR_ETRANSPORT, "expose: mmap of %zu bytes: %s", total,
                                   strerror(errno));
    }
    s->win_map = total;
    s->win_stride = stride;
    *base = s->win + (size_t)t->rank * stride;
    return PVR_OK;
}

static pvr_status shmtx_unexpose(pvr_transport *t)
{
    struct shmtx *s = shmtx_st(t);
    pvr_status st;
    /* Nobody may still be reading or writing a window we unmap and shrink. */
    if ((st = shmtx_barrier_impl(t, "unexpose")) != PVR_OK) return st;
    shmtx_unmap_window(s);
    if ((st = shmtx_barrier_impl(t, "unexpose")) != PVR_OK) return st;
    if (t->rank == 0 && ftruncate(s->fd, (off_t)s->hdr->window_off) != 0)
        return pvri_transport_fail(t, PVR_ETRANSPORT, "unexpose: ftruncate: %s", strerror(errno));
    __atomic_store_n(&s->hdr->expose_status, 0u, __ATOMIC_SEQ_CST);
    return PVR_OK;
}

static pvr_status shmtx_put(pvr_transport *t, int dst, size_t off, const void *buf, size_t len)
{
    struct shmtx *s = shmtx_st(t);
    if (!s->win) return pvri_transport_fail(t, PVR_ESTATE, "put: no window mapped");
    if (len) memcpy(s->win + (size_t)dst * s->win_stride + off, buf, len);
    return PVR_OK;
}

static pvr_status shmtx_get(pvr_transport *t, int src, size_t off, void *buf, size_t len)
{
    struct shmtx *s = shmtx_st(t);
    if (!s->win) return pvri_transport_fail(t, PVR_ESTATE, "get: no window mapped");
    if (len) memcpy(buf, s->win + (size_t)src * s->win_stride + off, len);
    return PVR_OK;
}

static void *shmtx_peer_window(pvr_transport *t, int rank)
{
    struct shmtx *s = shmtx_st(t);
    return s->win ? s->win + (size_t)rank * s->win_stride : NULL;
}

static pvr_status shmtx_fence(pvr_transport *t)
{
    pvr_status st;
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
    st = shmtx_barrier_impl(t, "fence");
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
    return st;
}

static pvr_status shmtx_notify(pvr_transport *t, int dst, int tag)
{
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
    return shmtx_xfer(t, SHMTX_KIND_NOTIFY, dst, tag, NULL, 0, -1, 0, NULL, 0, NULL, "notify");
}

static pvr_status shmtx_wait(pvr_transport *t, int src, int tag)
{
    size_t len = 0;
    pvr_status st = shmtx_xfer(t, SHMTX_KIND_NOTIFY, -1, 0, NULL, 0, src, tag, NULL, 0, &len, "wait");
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
    return st;
}

const pvr_transport_ops pvri_shm_ops = {
    .version = PVR_TRANSPORT_OPS_V2,
    .name = "shm",
    .caps = PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY | PVR_CAP_LOADSTORE,
    .state_size = sizeof(struct shmtx),
    .open = shmtx_open,
    .close = shmtx_close,
    .send = shmtx_send,
    .recv = shmtx_recv,
    .sendrecv = shmtx_sendrecv,
    .barrier = shmtx_barrier,
    .expose = shmtx_expose,
    .unexpose = shmtx_unexpose,
    .put = shmtx_put,
    .get = shmtx_get,
    .fence = shmtx_fence,
    .notify = shmtx_notify,
    .wait = shmtx_wait,
    .peer_window = shmtx_peer_window,
};
