/*
 * loop.c - the "loop" transport: ranks as threads of one process sharing a
 * pvr_loop_job (see include/pvr/loop.h for the contract).
 *
 * One mutex per job guards everything shared: the per-rank queues of
 * undelivered messages, each rank's state (never opened, open, closed),
 * the barrier counters and the windows. Each rank has a condition variable
 * (CLOCK_MONOTONIC) that whoever changes something it may wait for
 * signals: a message queued for it, a barrier completed, a rank closed.
 * Payloads are copied outside the lock.
 *
 * The barrier counts arrivals per generation; the last arrival starts the
 * next generation and wakes everyone. A waiter that gives up (timeout, a
 * closed rank) takes its arrival back, so the others can never pass the
 * barrier without it.
 */
#include <errno.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pvr/loop.h"
#include "pvr/transport_plugin.h"

enum { LOOP_DATA = 1, LOOP_NOTIFY = 2 };
enum { LOOP_UNOPENED = 0, LOOP_OPEN = 1, LOOP_CLOSED = 2 };

typedef struct loop_msg {
    struct loop_msg *next;
    int src, kind, tag;
    size_t len;
    unsigned char *data; /* len bytes (NULL when 0) */
} loop_msg;

typedef struct loop_rank {
    pthread_cond_t cv;
    int state;
    loop_msg *head, *tail; /* messages queued for this rank, in arrival order */
    size_t expose_len;     /* the length this rank asked expose for */
    unsigned char *win;    /* its window while exposed (and after it closed) */
} loop_rank;

struct pvr_loop_job {
    pthread_mutex_t mu;
    int size;
    unsigned flags;
    int refs; /* the creator's + one per open handle */
    unsigned bar_count, bar_gen;
    loop_rank *r;
};

typedef struct loop_state {
    pvr_loop_job *job; /* referenced (also after a failed open) */
    int claimed;       /* this handle holds rank t->rank of the job */
} loop_state;

/* Jobs alive in this process (pvr_loop_jobs_live). */
static pthread_mutex_t loop_live_mu = PTHREAD_MUTEX_INITIALIZER;
static int loop_live;

static void loop_live_add(int d)
{
    pthread_mutex_lock(&loop_live_mu);
    loop_live += d;
    pthread_mutex_unlock(&loop_live_mu);
}

int pvr_loop_jobs_live(void)
{
    int n;
    pthread_mutex_lock(&loop_live_mu);
    n = loop_live;
    pthread_mutex_unlock(&loop_live_mu);
    return n;
}

static pvr_loop_job *loop_job(pvr_transport *t) { return ((loop_state *)pvri_tstate(t))->job; }

static void loop_job_free(pvr_loop_job *j)
{
    for (int i = 0; i < j->size; i++) {
        loop_msg *m = j->r[i].head;
        while (m) {
            loop_msg *n = m->next;
            free(m->data);
            free(m);
            m = n;
        }
        free(j->r[i].win);
        pthread_cond_destroy(&j->r[i].cv);
    }
    pthread_mutex_destroy(&j->mu);
    free(j->r);
    free(j);
    loop_live_add(-1);
}

/* Drops one reference (the caller holds none of the job's locks). */
static void loop_job_unref(pvr_loop_job *j)
{
    int last;
    pthread_mutex_lock(&j->mu);
    last = --j->refs == 0;
    pthread_mutex_unlock(&j->mu);
    if (last) loop_job_free(j);
}

pvr_status pvr_loop_job_create(int size, unsigned flags, pvr_loop_job **out)
{
    pvr_loop_job *j;
    pthread_condattr_t ca;
    int i, made = 0;
    if (!out) return PVR_EINVAL;
    *out = NULL;
    if (size < 1 || size > PVR_LOOP_MAX_RANKS || (flags & ~PVR_LOOP_NO_LOADSTORE)) return PVR_EINVAL;
    if (!(j = calloc(1, sizeof *j))) return PVR_ENOMEM;
    if (!(j->r = calloc((size_t)size, sizeof *j->r))) {
        free(j);
        return PVR_ENOMEM;
    }
    if (pthread_mutex_init(&j->mu, NULL) != 0) {
        free(j->r);
        free(j);
        return PVR_ENOMEM;
    }
    if (pthread_condattr_init(&ca) != 0 || pthread_condattr_setclock(&ca, CLOCK_MONOTONIC) != 0) goto fail;
    for (i = 0; i < size; i++, made++)
        if (pthread_cond_init(&j->r[i].cv, &ca) != 0) break;
    pthread_condattr_destroy(&ca);
    if (made < size) goto fail;
    j->size = size;
    j->flags = flags;
    j->refs = 1;
    loop_live_add(1);
    *out = j;
    return PVR_OK;
fail:
    for (i = 0; i < made; i++) pthread_cond_destroy(&j->r[i].cv);
    pthread_mutex_destroy(&j->mu);
    free(j->r);
    free(j);
    return PVR_ENOMEM;
}

void pvr_loop_job_release(pvr_loop_job *job)
{
    if (job) loop_job_unref(job);
}

/* --- waiting ------------------------------------------------------------- */

static void loop_deadline(struct timespec *ts, int ms)
{
    long ns;
    clock_gettime(CLOCK_MONOTONIC, ts);
    ts->tv_sec += ms / 1000;
    ns = ts->tv_nsec + (long)(ms % 1000) * 1000000L;
    ts->tv_sec += ns / 1000000000L;
    ts->tv_nsec = ns % 1000000000L;
}

/* Sleeps on our condition variable (the job locked) until signalled or the
 * deadline; 1 when the deadline has passed. */
static int loop_sleep(pvr_loop_job *j, int me, const struct timespec *dl)
{
    return pthread_cond_timedwait(&j->r[me].cv, &j->mu, dl) == ETIMEDOUT;
}

static void loop_wake_all(pvr_loop_job *j)
{
    for (int i = 0; i < j->size; i++) pthread_cond_signal(&j->r[i].cv);
}

/* --- open / close -------------------------------------------------------- */

static pvr_status loop_open(pvr_transport *t, const pvr_transport_config *cfg)
{
    loop_state *st = pvri_tstate(t);
    pvr_loop_job *j = cfg->loop_job;
    int rank = cfg->rank, size = cfg->size;
    pvr_status s;
    if (!j) {
        if (size > 1)
            return pvri_transport_fail(t, PVR_EINVAL,
                                       "a %d-rank job needs a job object (pvr_loop_job_create, cfg.loop_job)", size);
        if ((s = pvr_loop_job_create(1, 0, &j)) != PVR_OK) return pvri_transport_fail(t, s, "cannot create a job");
        if (rank < 0) rank = 0;
    } else {
        pthread_mutex_lock(&j->mu);
        j->refs++; /* ours now, released by close (also after a failed open) */
        pthread_mutex_unlock(&j->mu);
    }
    st->job = j;
    if (size <= 0) size = j->size;
    if (size != j->size)
        return pvri_transport_fail(t, PVR_EINVAL, "size %d, but the job has %d ranks", size, j->size);
    if (rank < 0 && size == 1) rank = 0;
    if (rank < 0 || rank >= size)
        return pvri_transport_fail(t, PVR_EINVAL, "rank %d out of range for a job of %d ranks", rank, size);
    pthread_mutex_lock(&j->mu);
    if (j->r[rank].state != LOOP_UNOPENED) {
        int was = j->r[rank].state;
        pthread_mutex_unlock(&j->mu);
        return pvri_transport_fail(t, PVR_ESTATE, "rank %d of this job was already %s", rank,
                                   was == LOOP_OPEN ? "opened" : "opened and closed");
    }
    j->r[rank].state = LOOP_OPEN;
    pthread_mutex_unlock(&j->mu);
    st->claimed = 1;
    t->rank = rank;
    t->size = size;
    if (j->flags & PVR_LOOP_NO_LOADSTORE) t->caps_off |= PVR_CAP_LOADSTORE;
    return PVR_OK;
}

static void loop_close(pvr_transport *t)
{
    loop_state *st = pvri_tstate(t);
    pvr_loop_job *j = st ? st->job : NULL;
    if (!j) return;
    pthread_mutex_lock(&j->mu);
    if (st->claimed) {
        loop_rank *me = &j->r[t->rank];
        loop_msg *m = me->head;
        me->state = LOOP_CLOSED;
        me->head = me->tail = NULL;
        while (m) { /* never to be received */
            loop_msg *n = m->next;
            free(m->data);
            free(m);
            m = n;
        }
        /* The window stays until the job ends: a peer may still read it. */
        loop_wake_all(j);
    }
    pthread_mutex_unlock(&j->mu);
    st->job = NULL;
    loop_job_unref(j);
}

/* --- two-sided ------------------------------------------------------------ */

static pvr_status loop_post(pvr_transport *t, int kind, int dst, int tag, const void *buf, size_t len)
{
    pvr_loop_job *j = loop_job(t);
    loop_msg *m = calloc(1, sizeof *m);
    if (!m || (len && !(m->data = malloc(len)))) {
        free(m);
        return pvri_transport_fail(t, PVR_ENOMEM, "out of memory for a %zu-byte message to rank %d", len, dst);
    }
    m->src = t->rank;
    m->kind = kind;
    m->tag = tag;
    m->len = len;
    if (len) memcpy(m->data, buf, len);
    pthread_mutex_lock(&j->mu);
    if (j->r[dst].state == LOOP_CLOSED) {
        pthread_mutex_unlock(&j->mu);
        free(m->data);
        free(m);
        return pvri_transport_fail(t, PVR_EPEERLOST, "%s to rank %d: it closed its transport",
                                   kind == LOOP_NOTIFY ? "notify" : "send", dst);
    }
    if (j->r[dst].tail) j->r[dst].tail->next = m;
    else j->r[dst].head = m;
    j->r[dst].tail = m;
    pthread_cond_signal(&j->r[dst].cv);
    pthread_mutex_unlock(&j->mu);
    return PVR_OK;
}

static pvr_status loop_take(pvr_transport *t, int kind, int src, int tag, void *buf, size_t cap, size_t *len,
                            const char *what)
{
    pvr_loop_job *j = loop_job(t);
    loop_rank *me = &j->r[t->rank];
    struct timespec dl;
    int late = 0;
    loop_deadline(&dl, t->timeout_ms);
    pthread_mutex_lock(&j->mu);
    for (;;) {
        loop_msg *m, *prev = NULL;
        for (m = me->head; m; prev = m, m = m->next)
            if (m->src == src && m->kind == kind && m->tag == tag) break;
        if (m) {
            if (m->len > cap) {
                size_t n = m->len;
                *len = n; /* the real length, as transport.h promises */
                pthread_mutex_unlock(&j->mu);
                return pvri_transport_fail(t, PVR_EPROTO,
                                           "%s from rank %d tag %d: message of %zu bytes exceeds the %zu-byte buffer",
                                           what, src, tag, n, cap);
            }
            if (prev) prev->next = m->next;
            else me->head = m->next;
            if (me->tail == m) me->tail = prev;
            pthread_mutex_unlock(&j->mu);
            if (m->len) memcpy(buf, m->data, m->len);
            *len = m->len;
            free(m->data);
            free(m);
            return PVR_OK;
        }
        if (src == t->rank) {
            pthread_mutex_unlock(&j->mu);
            return pvri_transport_fail(t, PVR_ETIMEDOUT,
                                       "%s: waiting for a message from ourselves (tag %d) that was never sent", what,
                                       tag);
        }
        if (j->r[src].state == LOOP_CLOSED) {
            pthread_mutex_unlock(&j->mu);
            return pvri_transport_fail(t, PVR_EPEERLOST, "%s: rank %d is gone (closed its transport)", what, src);
        }
        if (late) {
            pthread_mutex_unlock(&j->mu);
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "%s: no message from rank %d (tag %d) within %d ms", what,
                                       src, tag, t->timeout_ms);
        }
        late = loop_sleep(j, t->rank, &dl);
    }
}

static pvr_status loop_send(pvr_transport *t, int dst, int tag, const void *buf, size_t len)
{
    return loop_post(t, LOOP_DATA, dst, tag, buf, len);
}

static pvr_status loop_recv(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len)
{
    return loop_take(t, LOOP_DATA, src, tag, buf, cap, len, "recv");
}

/* Sends never block, so send-then-receive cannot deadlock. */
static pvr_status loop_sendrecv(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen, int src,
                                int rtag, void *rbuf, size_t rcap, size_t *rlen)
{
    pvr_status s = loop_post(t, LOOP_DATA, dst, stag, sbuf, slen);
    if (s) return s;
    return loop_take(t, LOOP_DATA, src, rtag, rbuf, rcap, rlen, "sendrecv");
}

/* --- barrier -------------------------------------------------------------- */

static pvr_status loop_barrier_impl(pvr_transport *t, const char *what)
{
    pvr_loop_job *j = loop_job(t);
    struct timespec dl;
    unsigned gen;
    int late = 0;
    if (t->size == 1) return PVR_OK;
    loop_deadline(&dl, t->timeout_ms);
    pthread_mutex_lock(&j->mu);
    gen = j->bar_gen;
    if (++j->bar_count == (unsigned)t->size) {
        j->bar_count = 0;
        j->bar_gen++;
        loop_wake_all(j);
        pthread_mutex_unlock(&j->mu);
        return PVR_OK;
    }
    for (;;) {
        int gone = -1;
        if (j->bar_gen != gen) break;
        for (int r = 0; r < t->size && gone < 0; r++)
            if (r != t->rank && j->r[r].state == LOOP_CLOSED) gone = r;
        if (gone >= 0 || late) {
            j->bar_count--; /* take our arrival back */
            pthread_mutex_unlock(&j->mu);
            if (gone >= 0)
                return pvri_transport_fail(t, PVR_EPEERLOST, "%s: rank %d is gone (closed its transport)", what,
                                           gone);
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "%s: not every rank arrived within %d ms", what,
                                       t->timeout_ms);
        }
        late = loop_sleep(j, t->rank, &dl);
    }
    pthread_mutex_unlock(&j->mu);
    return PVR_OK;
}

static pvr_status loop_barrier(pvr_transport *t) { return loop_barrier_impl(t, "barrier"); }

/* --- one-sided ------------------------------------------------------------ */

static pvr_status loop_expose(pvr_transport *t, size_t len, void **base)
{
    pvr_loop_job *j = loop_job(t);
    unsigned char *w = calloc(1, len ? len : 1), *old;
    pvr_status s;
    *base = NULL;
    pthread_mutex_lock(&j->mu);
    old = j->r[t->rank].win; /* left by an earlier failed expose */
    j->r[t->rank].win = w;
    j->r[t->rank].expose_len = len;
    pthread_mutex_unlock(&j->mu);
    free(old);
    /* every rank has posted its length and window after this */
    if ((s = loop_barrier_impl(t, "expose")) != PVR_OK) return s;
    pthread_mutex_lock(&j->mu);
    for (int r = 0; r < t->size; r++) {
        if (j->r[r].expose_len != len) {
            size_t l = j->r[r].expose_len;
            pthread_mutex_unlock(&j->mu);
            return pvri_transport_fail(t, PVR_EINVAL,
                                       "expose: rank %d asked for %zu bytes, we for %zu (the call is collective, "
                                       "lengths must agree)",
                                       r, l, len);
        }
        if (!j->r[r].win) {
            pthread_mutex_unlock(&j->mu);
            return pvri_transport_fail(t, PVR_ENOMEM, "expose: rank %d could not allocate %zu bytes", r, len);
        }
    }
    pthread_mutex_unlock(&j->mu);
    *base = w;
    return PVR_OK;
}

static pvr_status loop_unexpose(pvr_transport *t)
{
    pvr_loop_job *j = loop_job(t);
    unsigned char *w;
    pvr_status s;
    /* nobody reads or writes our window after this barrier */
    if ((s = loop_barrier_impl(t, "unexpose")) != PVR_OK) return s;
    pthread_mutex_lock(&j->mu);
    w = j->r[t->rank].win;
    j->r[t->rank].win = NULL;
    pthread_mutex_unlock(&j->mu);
    free(w);
    return PVR_OK;
}

static unsigned char *loop_window(pvr_transport *t, int rank)
{
    pvr_loop_job *j = loop_job(t);
    unsigned char *w;
    pthread_mutex_lock(&j->mu);
    w = j->r[rank].win;
    pthread_mutex_unlock(&j->mu);
    return w;
}

static pvr_status loop_put(pvr_transport *t, int dst, size_t off, const void *buf, size_t len)
{
    unsigned char *w = loop_window(t, dst);
    if (!w) return pvri_transport_fail(t, PVR_ESTATE, "put: rank %d has no window", dst);
    if (len) memcpy(w + off, buf, len);
    return PVR_OK;
}

static pvr_status loop_get(pvr_transport *t, int src, size_t off, void *buf, size_t len)
{
    unsigned char *w = loop_window(t, src);
    if (!w) return pvri_transport_fail(t, PVR_ESTATE, "get: rank %d has no window", src);
    if (len) memcpy(buf, w + off, len);
    return PVR_OK;
}

static pvr_status loop_fence(pvr_transport *t) { return loop_barrier_impl(t, "fence"); }

static pvr_status loop_notify(pvr_transport *t, int dst, int tag)
{
    return loop_post(t, LOOP_NOTIFY, dst, tag, NULL, 0);
}

static pvr_status loop_wait(pvr_transport *t, int src, int tag)
{
    size_t len = 0;
    return loop_take(t, LOOP_NOTIFY, src, tag, NULL, 0, &len, "wait");
}

static void *loop_peer_window(pvr_transport *t, int rank) { return loop_window(t, rank); }

const pvr_transport_ops pvri_loop_ops = {
    .version = PVR_TRANSPORT_OPS_V2,
    .name = "loop",
    .caps = PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY | PVR_CAP_LOADSTORE,
    .state_size = sizeof(loop_state),
    .open = loop_open,
    .close = loop_close,
    .send = loop_send,
    .recv = loop_recv,
    .sendrecv = loop_sendrecv,
    .barrier = loop_barrier,
    .expose = loop_expose,
    .unexpose = loop_unexpose,
    .put = loop_put,
    .get = loop_get,
    .fence = loop_fence,
    .notify = loop_notify,
    .wait = loop_wait,
    .peer_window = loop_peer_window,
};
