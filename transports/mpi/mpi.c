/*
 * transports/mpi/mpi.c - the "mpi" transport: OpenMPI two-sided messages and
 * MPI-3 RMA windows behind pvr_transport_ops.
 *
 * Layout of this file:
 *   state and helpers   the backend state, MPI error text, byte datatypes
 *                       for messages longer than INT_MAX, the backoff wait
 *   open / close        MPI ownership (init only when nobody did, finalize
 *                       only what we initialized), communicator dups
 *   two-sided           send, recv, sendrecv: one progress engine
 *   one-sided           expose/unexpose (MPI_Win_allocate, or
 *                       MPI_Win_allocate_shared on one node, + lock_all),
 *                       put/get (+ flush), fence, notify/wait
 *   barrier             MPI_Ibarrier + test loop
 *
 * Never blocks without a bound: every wait is a test loop (MPI_Improbe,
 * MPI_Test) with backoff sleeps that honours t->timeout_ms and fails with
 * PVR_ETIMEDOUT naming the peer. The communicators use MPI_ERRORS_RETURN, so
 * MPI failures come back as PVR_ETRANSPORT with MPI_Error_string text.
 *
 * Communicators and tags. open duplicates the caller's communicator (any
 * intracommunicator: MPI_COMM_WORLD, a split with any rank order, one from
 * MPI_Comm_create_group) three times, so pvr has tag spaces of its own and
 * never matches the host's messages, and maps each pvr tag to one of them:
 *   comm   the caller's messages: MPI tag = pvr tag;
 *   ncomm  the caller's notifications: MPI tag = pvr tag;
 *   lcomm  pvr's own traffic: a tag in one of the library's blocks
 *          (pvri_tag_reserved, transport_plugin.h: collectives, frame,
 *          compositors; 3 x 4096 tags) becomes 2 * index, + 1 for a
 *          notification, i.e. 0 .. 24575.
 * So the library's tags always fit the 32767 that the MPI standard
 * guarantees for MPI_TAG_UB, whatever their pvr values (up to 2^30 + 4095).
 * The bound for callers' tags is MPI_TAG_UB as MPI_COMM_WORLD carries it
 * (the standard defines it there; OpenMPI attaches it to no other
 * communicator, which is why a split communicator used to fail with "tag
 * 1056964610 does not fit MPI_TAG_UB 32767"). open puts it in t->tag_ub
 * and the core refuses a caller's tag above it with PVR_EINVAL naming the
 * bound, the handle left usable (OpenMPI's ob1 gives 2^31 - 1, UCX less).
 * Barriers and windows use comm (collectives never match messages).
 *
 * Messages: counted in bytes. Up to INT_MAX bytes go as MPI_BYTE; longer
 * ones as one element of a struct type (n chunks of 1 GiB + the rest), and
 * the receiver learns the length with MPI_Get_elements_x. A matched probe
 * (MPI_Improbe + MPI_Imrecv) takes a message out of the queue before it is
 * received, so a message longer than the caller's capacity is drained into
 * scratch memory (nothing written past cap) and reported as PVR_EPROTO.
 *
 * One-sided: passive target. expose allocates the window with
 * MPI_Win_allocate after all ranks agreed on its length (a timed
 * allreduce, so a missing rank times out instead of hanging) and opens a
 * lock_all epoch that lasts until unexpose. put/get complete with
 * MPI_Win_flush(peer) before returning (the caller may reuse its buffer and
 * the data is at the target). fence = flush_all + win_sync + timed barrier
 * + win_sync. notify sends a zero-byte message after a flush; wait receives
 * it and syncs the window so local loads see the puts.
 * On one node (MPI_Comm_split_type with MPI_COMM_TYPE_SHARED keeps every
 * rank) the window is MPI_Win_allocate_shared memory and the handle has
 * PVR_CAP_LOADSTORE: peer_window is MPI_Win_shared_query's base, so the
 * compositors read peers' images in place as on shm. Loads and stores are
 * then ordered by messages: send, recv and sendrecv call MPI_Win_sync (a
 * memory barrier in the unified model) before sending and after receiving
 * while such a window is exposed. Across nodes the cap is off.
 *
 * Ownership: open calls MPI_Init_thread(FUNNELED) only when MPI is not
 * initialized, and only that handle calls MPI_Finalize, at its close (or,
 * after an error that may leave a peer blocked, MPI_Abort: see "Close after
 * an error" below). A handle still open on that MPI then answers
 * PVR_ESTATE; a program that wants several handles initializes MPI itself.
 * After MPI_Finalize, open fails with PVR_ESTATE. Only the dups made here
 * are freed.
 *
 * Errors that cannot be undone: a matched receive cannot be cancelled, so
 * after a timeout in the middle of a message MPI may still write into that
 * receive buffer; a collective request (Ibarrier, Iallreduce) that timed
 * out is left to MPI. Either way the handle is failed and only close works.
 * Without ULFM, OpenMPI's mpirun ends the job when a rank dies, so
 * PVR_EPEERLOST is never reported; a silent peer gives PVR_ETIMEDOUT.
 *
 * Close after an error. Such a handle is "dirty" (st->dirty): a timeout, an
 * MPI error, a request left to MPI, or a local failure in the middle of a
 * collective. A peer may then be blocked for good in a collective this
 * rank will never join (MPI_Win_free, MPI_Win_allocate, MPI_Finalize's
 * fence: all untimed), and any collective we start may match a different
 * one of the peer's (the timed-out request is still pending). So close of a
 * dirty handle makes no collective call at all: no window barrier, no
 * MPI_Win_free, no MPI_Comm_free, no MPI_Finalize. Then
 *   - if this handle initialized MPI (and open succeeded), close writes one
 *     line "pvr: mpi rank R: <last error>; ending the job with MPI_Abort"
 *     to stderr (the process is about to die; nobody else can report it)
 *     and calls MPI_Abort(comm, 1): mpirun ends every rank, stopped ones
 *     too, and exits non-zero. close does not return.
 *   - if the host initialized MPI, close returns having freed only local
 *     memory (the window and the communicators are left to MPI). The host
 *     must then end with MPI_Abort, not MPI_Finalize, which may never
 *     return.
 *   - a failed open that initialized MPI leaves it initialized and
 *     unfinalized (the caller has the error to print); the process should
 *     exit (mpirun then ends the job) or call MPI_Abort.
 * Errors that leave nothing pending close normally (timed window barrier,
 * MPI_Win_free, frees, MPI_Finalize if ours): a message longer than the
 * buffer (drained), window lengths that differ (every rank saw the same
 * allreduce), a tag out of range. If close's own window barrier times out,
 * the handle turns dirty and the rules above apply.
 *
 * Thread safety: one thread per handle; MPI_THREAD_FUNNELED is enough.
 */
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sched.h>
#include <time.h>
#include <mpi.h>
#include "pvr/transport_plugin.h"

/* pvr's own tags, renumbered (mpitx_map_tag), fit the guaranteed 32767. */
typedef char mpitx_reserved_tags_fit[2 * PVRI_TAG_NRESERVED <= 32768 ? 1 : -1];

#define MPITX_CHUNK ((size_t)1 << 30)
#define MPITX_SPIN_MS 2.0       /* poll without sleeping this long first */
#define MPITX_SLEEP_MAX_NS 1000000L

struct mpitx {
    MPI_Comm comm;          /* callers' messages, barrier, window */
    MPI_Comm ncomm;         /* callers' notifications */
    MPI_Comm lcomm;         /* pvr's own messages and notifications */
    int have_comm, have_ncomm, have_lcomm;
    int own_mpi;            /* we called MPI_Init_thread: finalize at close */
    int tag_ub;             /* MPI_TAG_UB of MPI_COMM_WORLD */
    MPI_Win win;
    int have_win, win_locked;
    size_t win_len;
    int one_node;           /* every rank shares memory with us */
    int shared_cores;       /* this node runs more ranks than it has cores: waits yield */
    int win_shared;         /* win came from MPI_Win_allocate_shared */
    void **peer_base;       /* win_shared: every rank's window, mapped here */
    int opened;             /* open succeeded */
    int dirty;              /* MPI state a peer may be blocked on: see close */
};

/* ---- helpers --------------------------------------------------------- */

/* Marks the handle dirty (a peer may be blocked on MPI state we leave
 * behind: close then makes no collective call) and returns s. */
static pvr_status mpitx_dirty(pvr_transport *t, pvr_status s)
{
    struct mpitx *st = pvri_tstate(t);
    if (st) st->dirty = 1;
    return s;
}

static pvr_status mpitx_err(pvr_transport *t, int rc, const char *what)
{
    char text[MPI_MAX_ERROR_STRING];
    int n = 0;
    if (MPI_Error_string(rc, text, &n) != MPI_SUCCESS || n <= 0)
        strcpy(text, "unknown MPI error");
    return mpitx_dirty(t, pvri_transport_fail(t, PVR_ETRANSPORT, "%s: %s (MPI error %d)", what, text, rc));
}

static int mpitx_finalized(void)
{
    int f = 0;
    MPI_Finalized(&f);
    return f;
}

#define MPITX_ENTER(t, st)                                                         \
    do {                                                                           \
        if (!(st)->have_comm || mpitx_finalized())                                 \
            return pvri_transport_fail((t), PVR_ESTATE,                            \
                                       "MPI was finalized under this handle");     \
    } while (0)

/*
 * A datatype describing len contiguous bytes, sent as `count` elements.
 * *owned is set when the caller must MPI_Type_free it.
 */
static int mpitx_bytes_type(size_t len, MPI_Datatype *dt, int *count, int *owned)
{
    MPI_Datatype chunk, types[2];
    int bl[2], rc;
    MPI_Aint disp[2];
    size_t n, rem;

    *owned = 0;
    if (len <= (size_t)INT_MAX) {
        *dt = MPI_BYTE;
        *count = (int)len;
        return MPI_SUCCESS;
    }
    n = len / MPITX_CHUNK;
    rem = len % MPITX_CHUNK;
    if (n > (size_t)INT_MAX || len > (size_t)PTRDIFF_MAX) return MPI_ERR_COUNT;
    rc = MPI_Type_contiguous((int)MPITX_CHUNK, MPI_BYTE, &chunk);
    if (rc != MPI_SUCCESS) return rc;
    bl[0] = (int)n;
    bl[1] = (int)rem;
    disp[0] = 0;
    disp[1] = (MPI_Aint)(n * MPITX_CHUNK);
    types[0] = chunk;
    types[1] = MPI_BYTE;
    rc = MPI_Type_create_struct(rem ? 2 : 1, bl, disp, types, dt);
    MPI_Type_free(&chunk);
    if (rc != MPI_SUCCESS) return rc;
    rc = MPI_Type_commit(dt);
    if (rc != MPI_SUCCESS) {
        MPI_Type_free(dt);
        return rc;
    }
    *count = 1;
    *owned = 1;
    return MPI_SUCCESS;
}

/* Poll-then-sleep backoff: busy for MPITX_SPIN_MS (latency), then
 * nanosleep from 1 us doubling to 1 ms (no core burnt on a silent peer).
 * When the node runs more ranks than it has cores (mpirun --oversubscribe),
 * a busy poll takes the core from the very peer it waits for: there each
 * poll of the spin window gives the core away (sched_yield), as Open MPI's
 * own waits do when oversubscribed (mpi_yield_when_idle). */
typedef struct mpitx_backoff {
    double t0, deadline;
    long sleep_ns;
    int yield;
} mpitx_backoff;

static void mpitx_backoff_init(mpitx_backoff *b, pvr_transport *t)
{
    b->t0 = pvri_now_ms();
    b->deadline = b->t0 + (double)t->timeout_ms;
    b->sleep_ns = 0;
    b->yield = ((struct mpitx *)pvri_tstate(t))->shared_cores;
}

/* 1 when the deadline has passed. */
static int mpitx_backoff_step(mpitx_backoff *b)
{
    double now = pvri_now_ms();
    if (now >= b->deadline) return 1;
    if (now - b->t0 < MPITX_SPIN_MS) {
        if (b->yield) sched_yield();
        return 0;
    }
    if (b->sleep_ns == 0) b->sleep_ns = 1000;
    {
        struct timespec ts;
        ts.tv_sec = 0;
        ts.tv_nsec = b->sleep_ns;
        nanosleep(&ts, NULL);
    }
    if (b->sleep_ns < MPITX_SLEEP_MAX_NS) b->sleep_ns *= 2;
    if (b->sleep_ns > MPITX_SLEEP_MAX_NS) b->sleep_ns = MPITX_SLEEP_MAX_NS;
    return 0;
}

/* Gives up on a point-to-point request after a timeout or an error:
 * cancel, then free. (Cancelling or freeing an active collective request
 * is erroneous in MPI, so those are left to MPI; the handle is failed.) */
static void mpitx_abandon(MPI_Request *req)
{
    if (*req == MPI_REQUEST_NULL) return;
    MPI_Cancel(req);
    MPI_Request_free(req);
    *req = MPI_REQUEST_NULL;
}

/* Waits for one request with the handle's timeout. `what` and `peer`
 * name the operation in the error text; peer < 0 marks a collective. */
static pvr_status mpitx_wait_req(pvr_transport *t, MPI_Request *req, const char *what, int peer)
{
    mpitx_backoff b;
    int flag = 0, rc;
    mpitx_backoff_init(&b, t);
    for (;;) {
        rc = MPI_Test(req, &flag, MPI_STATUS_IGNORE);
        if (rc != MPI_SUCCESS) {
            if (peer >= 0) mpitx_abandon(req);
            return mpitx_err(t, rc, what);
        }
        if (flag) return PVR_OK;
        if (mpitx_backoff_step(&b)) {
            if (peer >= 0) mpitx_abandon(req);
            if (peer >= 0)
                return mpitx_dirty(t, pvri_transport_fail(t, PVR_ETIMEDOUT,
                                                          "%s: rank %d did not answer within %d ms", what,
                                                          peer, t->timeout_ms));
            return mpitx_dirty(t, pvri_transport_fail(t, PVR_ETIMEDOUT,
                                                      "%s: not every rank arrived within %d ms", what,
                                                      t->timeout_ms));
        }
    }
}

/* Where pvr tag `tag` travels (see "Communicators and tags" above):
 * *comm and the MPI tag *mtag, for a message or (notify = 1) a
 * notification. The core has refused callers' tags above the bound
 * already; the check here only keeps MPI from ever seeing one. */
static pvr_status mpitx_map_tag(pvr_transport *t, const struct mpitx *st, int tag, int notify, MPI_Comm *comm,
                                int *mtag, const char *what)
{
    int r = pvri_tag_reserved(tag);
    if (r >= 0) {
        *comm = st->lcomm;
        *mtag = 2 * r + (notify ? 1 : 0);
        return PVR_OK;
    }
    if (tag < 0 || tag > st->tag_ub)
        return pvri_transport_fail(t, PVR_EINVAL, "%s: tag %d is above MPI_TAG_UB %d", what, tag, st->tag_ub);
    *comm = notify ? st->ncomm : st->comm;
    *mtag = tag;
    return PVR_OK;
}

/* One more dup of `base` for open, set to return errors. Collective: the
 * nonblocking form, so a rank that never opens gives PVR_ETIMEDOUT instead
 * of a hang. */
static pvr_status mpitx_dup(pvr_transport *t, MPI_Comm base, MPI_Comm *out, int *have, const char *what)
{
    MPI_Request req = MPI_REQUEST_NULL;
    char where[64];
    pvr_status s;
    int rc = MPI_Comm_idup(base, out, &req);
    snprintf(where, sizeof where, "open: MPI_Comm_idup (%s)", what);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, where);
    if ((s = mpitx_wait_req(t, &req, where, -1)) != PVR_OK) return s;
    *have = 1;
    rc = MPI_Comm_set_errhandler(*out, MPI_ERRORS_RETURN);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Comm_set_errhandler");
    return PVR_OK;
}

/* ---- open / close ---------------------------------------------------- */

static pvr_status mpitx_open(pvr_transport *t, const pvr_transport_config *cfg)
{
    struct mpitx *st = pvri_tstate(t);
    MPI_Comm base = MPI_COMM_WORLD;
    int inited = 0, fin = 0, provided = 0, rc, flag = 0, *ub = NULL;
    pvr_status s;

    MPI_Finalized(&fin);
    if (fin) return pvri_transport_fail(t, PVR_ESTATE, "MPI was already finalized; cannot open");
    MPI_Initialized(&inited);
    if (!inited) {
        rc = MPI_Init_thread(NULL, NULL, MPI_THREAD_FUNNELED, &provided);
        if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Init_thread");
        st->own_mpi = 1;
    }
    if (cfg && cfg->mpi_comm) base = *(MPI_Comm *)cfg->mpi_comm;
    if (base == MPI_COMM_NULL) return pvri_transport_fail(t, PVR_EINVAL, "mpi_comm is MPI_COMM_NULL");
    rc = MPI_Comm_test_inter(base, &flag);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "mpi_comm: MPI_Comm_test_inter");
    if (flag) return pvri_transport_fail(t, PVR_EINVAL, "mpi_comm is an intercommunicator");

    /* The tag bound is an attribute of MPI_COMM_WORLD only (OpenMPI sets
     * it on no other communicator) and holds for every communicator. */
    rc = MPI_Comm_get_attr(MPI_COMM_WORLD, MPI_TAG_UB, &ub, &flag);
    st->tag_ub = (rc == MPI_SUCCESS && flag && ub) ? *ub : 32767;
    if (st->tag_ub > 0x7ffffffe) st->tag_ub = 0x7ffffffe;
    /* pvr's own traffic needs 0 .. 2 * PVRI_TAG_NRESERVED - 1 = 24575 */
    if (st->tag_ub < 32767)
        return pvri_transport_fail(t, PVR_ENOTSUP, "MPI_TAG_UB is %d, below the 32767 the MPI standard guarantees",
                                   st->tag_ub);

    /* Dups are collective and timed (mpitx_dup). */
    if ((s = mpitx_dup(t, base, &st->comm, &st->have_comm, "messages")) != PVR_OK) return s;
    if ((s = mpitx_dup(t, st->comm, &st->ncomm, &st->have_ncomm, "notify")) != PVR_OK) return s;
    if ((s = mpitx_dup(t, st->comm, &st->lcomm, &st->have_lcomm, "pvr's own")) != PVR_OK) return s;
    t->tag_ub = st->tag_ub;

    if ((rc = MPI_Comm_rank(st->comm, &t->rank)) != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Comm_rank");
    if ((rc = MPI_Comm_size(st->comm, &t->size)) != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Comm_size");
    {
        /* One node? Then windows can be shared memory (PVR_CAP_LOADSTORE).
         * Collective, like the dups above. cfg->mpi_shared off (or
         * PVR_MPI_NO_SHARED=1) turns it off (every rank must agree). The
         * node's communicator also gives pvr_transport_node_size. */
        MPI_Comm node = MPI_COMM_NULL;
        int nsize = 0, nrank = 0;
        if (MPI_Comm_split_type(st->comm, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node) == MPI_SUCCESS &&
            node != MPI_COMM_NULL) {
            if (MPI_Comm_size(node, &nsize) != MPI_SUCCESS) nsize = 0;
            if (MPI_Comm_rank(node, &nrank) != MPI_SUCCESS) nsize = 0;
            MPI_Comm_free(&node);
        }
        if (nsize > 0) {
            t->node_size = nsize;
            t->node_rank = nrank;
            st->shared_cores = !pvri_host_has_cores_for(nsize);
        }
        st->one_node = nsize == t->size && cfg->mpi_shared != PVR_KNOB_OFF;
        if (!st->one_node) t->caps_off |= PVR_CAP_LOADSTORE;
    }
    st->opened = 1;
    return PVR_OK;
}

/* close of a dirty handle (see the header): no collective call. Ends the
 * job when the MPI is ours, else leaves the rest to the host. */
static void mpitx_close_dirty(pvr_transport *t, struct mpitx *st)
{
    if (st->own_mpi && st->opened) {
        /* User-supplied text never becomes a format: errmsg goes as %s. */
        fprintf(stderr, "pvr: mpi rank %d: %s; ending the job with MPI_Abort\n", t->rank,
                t->errmsg[0] ? t->errmsg : "transport error");
        fflush(NULL);
        MPI_Abort(st->have_comm ? st->comm : MPI_COMM_WORLD, 1);
    }
    /* The window, the dups and MPI itself are left to MPI (Abort/Finalize). */
    free(st->peer_base);
    st->peer_base = NULL;
    st->have_win = st->win_locked = st->have_comm = st->have_ncomm = st->have_lcomm = 0;
    st->own_mpi = 0;
}

static void mpitx_close(pvr_transport *t)
{
    struct mpitx *st = pvri_tstate(t);
    if (!st) return;
    if (mpitx_finalized()) return; /* someone finalized under us: nothing left to free */
    if (!st->dirty && st->have_win) {
        /* The window is freed collectively and untimed: first meet the
         * others in a timed barrier, so a peer that never comes makes this
         * handle dirty instead of hanging MPI_Win_free. */
        char keep[PVR_ERR_MAX];
        MPI_Request req = MPI_REQUEST_NULL;
        pvr_status s;
        int failed_before = t->failed;
        memcpy(keep, t->errmsg, sizeof keep);
        int rc = MPI_Ibarrier(st->comm, &req);
        if (rc != MPI_SUCCESS) s = mpitx_err(t, rc, "close: MPI_Ibarrier");
        else s = mpitx_wait_req(t, &req, "close: window barrier", -1);
        /* keep the error that failed the handle, if any; else say why close gave up */
        if (s == PVR_OK || failed_before) memcpy(t->errmsg, keep, sizeof keep);
        if (s == PVR_OK) {
            if (st->win_locked) MPI_Win_unlock_all(st->win);
            st->win_locked = 0;
            MPI_Win_free(&st->win);
            st->have_win = 0;
            st->win_len = 0;
            st->win_shared = 0;
            free(st->peer_base);
            st->peer_base = NULL;
        }
    }
    if (st->dirty) {
        mpitx_close_dirty(t, st);
        return;
    }
    if (st->have_lcomm) MPI_Comm_free(&st->lcomm);
    if (st->have_ncomm) MPI_Comm_free(&st->ncomm);
    if (st->have_comm) MPI_Comm_free(&st->comm);
    st->have_lcomm = st->have_ncomm = st->have_comm = 0;
    if (st->own_mpi) MPI_Finalize();
    st->own_mpi = 0;
}

/* ---- two-sided ------------------------------------------------------- */

/*
 * The one progress engine behind send, recv and sendrecv. dst < 0 skips
 * the send half, src < 0 the receive half. The receive half probes with
 * MPI_Improbe, checks the length against rcap, then MPI_Imrecv's the
 * message (into scratch when it is too long).
 */
static pvr_status mpitx_xfer(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen,
                             int src, int rtag, void *rbuf, size_t rcap, size_t *rlen)
{
    struct mpitx *st = pvri_tstate(t);
    MPI_Request sreq = MPI_REQUEST_NULL, rreq = MPI_REQUEST_NULL;
    MPI_Datatype sdt = MPI_BYTE, rdt = MPI_BYTE;
    int scount = 0, rcount = 0, sown = 0, rown = 0, rc, flag;
    int send_done = dst < 0, recv_state = src < 0 ? 2 : 0; /* 0 probe, 1 receiving, 2 done */
    char dummy = 0;
    void *scratch = NULL;
    size_t mlen = 0;
    pvr_status s = PVR_OK;
    mpitx_backoff b;
    MPI_Comm scomm = MPI_COMM_NULL, rcomm = MPI_COMM_NULL;
    int smtag = 0, rmtag = 0;

    MPITX_ENTER(t, st);
    if (dst >= 0 && (s = mpitx_map_tag(t, st, stag, 0, &scomm, &smtag, "send"))) return s;
    if (src >= 0 && (s = mpitx_map_tag(t, st, rtag, 0, &rcomm, &rmtag, "recv"))) return s;

    if (dst >= 0) {
        rc = mpitx_bytes_type(slen, &sdt, &scount, &sown);
        if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "send: datatype");
        rc = MPI_Isend(slen ? sbuf : (const void *)&dummy, scount, sdt, dst, smtag, scomm, &sreq);
        if (rc != MPI_SUCCESS) {
            s = mpitx_err(t, rc, "MPI_Isend");
            goto out;
        }
    }

    mpitx_backoff_init(&b, t);
    while (!send_done || recv_state != 2) {
        if (recv_state == 0) {
            MPI_Message msg;
            MPI_Status status;
            MPI_Count n = 0;
            rc = MPI_Improbe(src, rmtag, rcomm, &flag, &msg, &status);
            if (rc != MPI_SUCCESS) {
                s = mpitx_err(t, rc, "MPI_Improbe");
                goto out;
            }
            if (flag) {
                void *dest = rbuf;
                rc = MPI_Get_elements_x(&status, MPI_BYTE, &n);
                if (rc != MPI_SUCCESS || n < 0 || n == MPI_UNDEFINED) {
                    /* Matched but unreadable: drain it and give up. */
                    MPI_Mrecv(NULL, 0, MPI_BYTE, &msg, MPI_STATUS_IGNORE);
                    s = pvri_transport_fail(t, PVR_EPROTO, "recv: cannot size a message from rank %d", src);
                    goto out;
                }
                mlen = (size_t)n;
                if (mlen > rcap) {
                    scratch = malloc(mlen ? mlen : 1);
                    dest = scratch;
                    if (!scratch) {
                        /* No room to drain properly: a truncated receive
                         * consumes the message and writes nothing of it. */
                        MPI_Mrecv(&dummy, 0, MPI_BYTE, &msg, MPI_STATUS_IGNORE);
                        s = pvri_transport_fail(t, PVR_EPROTO,
                                                "recv: message of %zu bytes from rank %d tag %d is "
                                                "longer than the %zu-byte buffer",
                                                mlen, src, rtag, rcap);
                        *rlen = mlen;
                        goto out;
                    }
                }
                rc = mpitx_bytes_type(mlen, &rdt, &rcount, &rown);
                if (rc != MPI_SUCCESS) {
                    MPI_Mrecv(&dummy, 0, MPI_BYTE, &msg, MPI_STATUS_IGNORE);
                    s = mpitx_err(t, rc, "recv: datatype");
                    goto out;
                }
                rc = MPI_Imrecv(mlen ? dest : (void *)&dummy, rcount, rdt, &msg, &rreq);
                if (rc != MPI_SUCCESS) {
                    s = mpitx_err(t, rc, "MPI_Imrecv");
                    goto out;
                }
                recv_state = 1;
                continue; /* test at once: small messages are already here */
            }
        } else if (recv_state == 1) {
            rc = MPI_Test(&rreq, &flag, MPI_STATUS_IGNORE);
            if (rc != MPI_SUCCESS) {
                s = mpitx_err(t, rc, "recv: MPI_Test");
                goto out;
            }
            if (flag) recv_state = 2;
        }
        if (!send_done) {
            rc = MPI_Test(&sreq, &flag, MPI_STATUS_IGNORE);
            if (rc != MPI_SUCCESS) {
                s = mpitx_err(t, rc, "send: MPI_Test");
                goto out;
            }
            if (flag) send_done = 1;
        }
        if (send_done && recv_state == 2) break;
        if (mpitx_backoff_step(&b)) {
            st->dirty = 1; /* a request is left to MPI */
            if (recv_state != 2 && !send_done)
                s = pvri_transport_fail(t, PVR_ETIMEDOUT,
                                        "sendrecv: no exchange with rank %d (send, tag %d) / rank %d "
                                        "(recv, tag %d) within %d ms",
                                        dst, stag, src, rtag, t->timeout_ms);
            else if (recv_state != 2)
                s = pvri_transport_fail(t, PVR_ETIMEDOUT,
                                        "recv: nothing from rank %d (tag %d) within %d ms", src, rtag,
                                        t->timeout_ms);
            else
                s = pvri_transport_fail(t, PVR_ETIMEDOUT,
                                        "send: rank %d did not take the %zu-byte message (tag %d) "
                                        "within %d ms",
                                        dst, slen, stag, t->timeout_ms);
            goto out;
        }
    }
    if (src >= 0) {
        *rlen = mlen;
        if (scratch)
            s = pvri_transport_fail(t, PVR_EPROTO,
                                    "recv: message of %zu bytes from rank %d tag %d is longer than "
                                    "the %zu-byte buffer",
                                    mlen, src, rtag, rcap);
    }
out:
    if (sreq != MPI_REQUEST_NULL || rreq != MPI_REQUEST_NULL) st->dirty = 1;
    mpitx_abandon(&sreq);
    if (rreq != MPI_REQUEST_NULL) {
        /* A matched receive cannot be cancelled: MPI may still write into
         * its buffer later, so scratch memory is left to it (a small leak
         * on a path where the peer stopped mid-message). */
        MPI_Request_free(&rreq);
        scratch = NULL;
    }
    if (sown) MPI_Type_free(&sdt);
    if (rown) MPI_Type_free(&rdt);
    free(scratch);
    return s;
}

/* With a shared window exposed, messages order loads and stores: our
 * stores are out before we send, and a peer's are visible after we receive. */
static void mpitx_shared_sync(struct mpitx *st)
{
    if (st->win_shared) MPI_Win_sync(st->win);
}

static pvr_status mpitx_send(pvr_transport *t, int dst, int tag, const void *buf, size_t len)
{
    mpitx_shared_sync(pvri_tstate(t));
    return mpitx_xfer(t, dst, tag, buf, len, -1, 0, NULL, 0, NULL);
}

static pvr_status mpitx_recv(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len)
{
    pvr_status s = mpitx_xfer(t, -1, 0, NULL, 0, src, tag, buf, cap, len);
    mpitx_shared_sync(pvri_tstate(t));
    return s;
}

static pvr_status mpitx_sendrecv(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen,
                                 int src, int rtag, void *rbuf, size_t rcap, size_t *rlen)
{
    pvr_status s;
    mpitx_shared_sync(pvri_tstate(t));
    s = mpitx_xfer(t, dst, stag, sbuf, slen, src, rtag, rbuf, rcap, rlen);
    mpitx_shared_sync(pvri_tstate(t));
    return s;
}

/* ---- barrier ---------------------------------------------------------- */

static pvr_status mpitx_barrier_on(pvr_transport *t, MPI_Comm comm, const char *what)
{
    MPI_Request req = MPI_REQUEST_NULL;
    int rc = MPI_Ibarrier(comm, &req);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Ibarrier");
    return mpitx_wait_req(t, &req, what, -1);
}

static pvr_status mpitx_barrier(pvr_transport *t)
{
    struct mpitx *st = pvri_tstate(t);
    MPITX_ENTER(t, st);
    return mpitx_barrier_on(t, st->comm, "barrier");
}

/* ---- one-sided -------------------------------------------------------- */

static pvr_status mpitx_expose(pvr_transport *t, size_t len, void **base)
{
    struct mpitx *st = pvri_tstate(t);
    MPI_Request req = MPI_REQUEST_NULL;
    /* max of len and of -len (as max of ~len) in one allreduce */
    unsigned long long mine[2], all[2];
    size_t alloc = len ? len : 1;
    void *mem = NULL;
    pvr_status s;
    int rc;

    MPITX_ENTER(t, st);
    *base = NULL;
    if (st->have_win) return pvri_transport_fail(t, PVR_ESTATE, "expose: a window is already exposed");
    if (len > (size_t)PTRDIFF_MAX)
        return pvri_transport_fail(t, PVR_EOVERFLOW, "expose: %zu bytes do not fit MPI_Aint", len);

    /* Agree on the length first; a rank that never comes times out here
     * rather than in the blocking MPI_Win_allocate. */
    mine[0] = (unsigned long long)len;
    mine[1] = ~(unsigned long long)len;
    rc = MPI_Iallreduce(mine, all, 2, MPI_UNSIGNED_LONG_LONG, MPI_MAX, st->comm, &req);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "expose: MPI_Iallreduce");
    if ((s = mpitx_wait_req(t, &req, "expose", -1)) != PVR_OK) return s;
    if (all[0] != (unsigned long long)len || ~all[1] != (unsigned long long)len)
        return pvri_transport_fail(t, PVR_EINVAL,
                                   "expose: window length differs across ranks (%llu .. %llu bytes)",
                                   ~all[1], all[0]);

    if (st->one_node) {
        MPI_Info info = MPI_INFO_NULL;
        int r;
        if (!(st->peer_base = calloc((size_t)t->size, sizeof *st->peer_base)))
            /* the others go on into the untimed MPI_Win_allocate_shared */
            return mpitx_dirty(t, pvri_transport_fail(t, PVR_ENOMEM, "expose: out of memory"));
        /* each rank's window on its own pages (first touch by its owner) */
        if (MPI_Info_create(&info) == MPI_SUCCESS) MPI_Info_set(info, "alloc_shared_noncontig", "true");
        rc = MPI_Win_allocate_shared((MPI_Aint)alloc, 1, info, st->comm, &mem, &st->win);
        if (info != MPI_INFO_NULL) MPI_Info_free(&info);
        if (rc != MPI_SUCCESS) {
            free(st->peer_base);
            st->peer_base = NULL;
            return mpitx_err(t, rc, "MPI_Win_allocate_shared");
        }
        st->have_win = 1;
        st->win_shared = 1;
        for (r = 0; r < t->size; r++) {
            MPI_Aint sz = 0;
            int du = 0;
            void *b = NULL;
            rc = MPI_Win_shared_query(st->win, r, &sz, &du, &b);
            if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Win_shared_query");
            if ((size_t)sz < alloc)
                return mpitx_dirty(t, pvri_transport_fail(t, PVR_ETRANSPORT,
                                                          "expose: rank %d's shared window has %lld bytes, not %zu",
                                                          r, (long long)sz, alloc));
            st->peer_base[r] = b;
        }
    } else {
        rc = MPI_Win_allocate((MPI_Aint)alloc, 1, MPI_INFO_NULL, st->comm, &mem, &st->win);
        if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Win_allocate");
        st->have_win = 1;
    }
    st->win_len = alloc; /* the core treats a 0-byte window as 1 byte */
    MPI_Win_set_errhandler(st->win, MPI_ERRORS_RETURN);
    rc = MPI_Win_lock_all(MPI_MODE_NOCHECK, st->win);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Win_lock_all");
    st->win_locked = 1;
    memset(mem, 0, alloc);
    MPI_Win_sync(st->win);
    /* Nobody may put before every rank has zeroed its window. */
    if ((s = mpitx_barrier_on(t, st->comm, "expose")) != PVR_OK) return s;
    *base = mem;
    return PVR_OK;
}

static pvr_status mpitx_unexpose(pvr_transport *t)
{
    struct mpitx *st = pvri_tstate(t);
    int rc;
    pvr_status s;
    MPITX_ENTER(t, st);
    if (!st->have_win) return pvri_transport_fail(t, PVR_ESTATE, "unexpose: no window");
    /* Every rank must be done with every window before any is freed. */
    if (st->win_locked) {
        MPI_Win_flush_all(st->win);
        rc = MPI_Win_unlock_all(st->win);
        st->win_locked = 0;
        if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Win_unlock_all");
    }
    if ((s = mpitx_barrier_on(t, st->comm, "unexpose")) != PVR_OK) return s;
    rc = MPI_Win_free(&st->win);
    st->have_win = 0;
    st->win_len = 0;
    st->win_shared = 0;
    free(st->peer_base);
    st->peer_base = NULL;
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Win_free");
    return PVR_OK;
}

static void *mpitx_peer_window(pvr_transport *t, int rank)
{
    struct mpitx *st = pvri_tstate(t);
    return st->win_shared && st->peer_base ? st->peer_base[rank] : NULL;
}

static pvr_status mpitx_rma(pvr_transport *t, int is_put, int peer, size_t off, void *buf, size_t len)
{
    struct mpitx *st = pvri_tstate(t);
    MPI_Datatype dt = MPI_BYTE;
    int count = 0, owned = 0, rc;
    const char *what = is_put ? "put" : "get";

    MPITX_ENTER(t, st);
    if (!st->have_win) return pvri_transport_fail(t, PVR_ESTATE, "%s: no exposed window", what);
    if (off > st->win_len || len > st->win_len - off)
        return pvri_transport_fail(t, PVR_ERANGE, "%s: [%zu, %zu) outside the %zu-byte window", what,
                                   off, off + len, st->win_len);
    if (len == 0) return PVR_OK;
    rc = mpitx_bytes_type(len, &dt, &count, &owned);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, is_put ? "put: datatype" : "get: datatype");
    if (is_put)
        rc = MPI_Put(buf, count, dt, peer, (MPI_Aint)off, count, dt, st->win);
    else
        rc = MPI_Get(buf, count, dt, peer, (MPI_Aint)off, count, dt, st->win);
    if (owned) MPI_Type_free(&dt);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, is_put ? "MPI_Put" : "MPI_Get");
    rc = MPI_Win_flush(peer, st->win);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Win_flush");
    return PVR_OK;
}

static pvr_status mpitx_put(pvr_transport *t, int dst, size_t off, const void *buf, size_t len)
{
    /* MPI_Put takes a const origin buffer; the cast only joins the paths. */
    return mpitx_rma(t, 1, dst, off, (void *)(uintptr_t)buf, len);
}

static pvr_status mpitx_get(pvr_transport *t, int src, size_t off, void *buf, size_t len)
{
    return mpitx_rma(t, 0, src, off, buf, len);
}

static pvr_status mpitx_fence(pvr_transport *t)
{
    struct mpitx *st = pvri_tstate(t);
    pvr_status s;
    int rc;
    MPITX_ENTER(t, st);
    if (!st->have_win) return pvri_transport_fail(t, PVR_ESTATE, "fence: no exposed window");
    if ((rc = MPI_Win_flush_all(st->win)) != MPI_SUCCESS) return mpitx_err(t, rc, "MPI_Win_flush_all");
    MPI_Win_sync(st->win); /* our own stores to our window, out to memory */
    if ((s = mpitx_barrier_on(t, st->comm, "fence")) != PVR_OK) return s;
    MPI_Win_sync(st->win); /* everyone's puts, in to our loads */
    return PVR_OK;
}

static pvr_status mpitx_notify(pvr_transport *t, int dst, int tag)
{
    struct mpitx *st = pvri_tstate(t);
    MPI_Request req = MPI_REQUEST_NULL;
    MPI_Comm comm = MPI_COMM_NULL;
    char dummy = 0;
    pvr_status s;
    int rc, mtag = 0;
    MPITX_ENTER(t, st);
    if ((s = mpitx_map_tag(t, st, tag, 1, &comm, &mtag, "notify"))) return s;
    if (st->have_win) {
        /* puts are flushed already; this also covers stores to our own window */
        MPI_Win_flush(dst, st->win);
        MPI_Win_sync(st->win);
    }
    rc = MPI_Isend(&dummy, 0, MPI_BYTE, dst, mtag, comm, &req);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "notify: MPI_Isend");
    return mpitx_wait_req(t, &req, "notify", dst);
}

static pvr_status mpitx_wait(pvr_transport *t, int src, int tag)
{
    struct mpitx *st = pvri_tstate(t);
    MPI_Request req = MPI_REQUEST_NULL;
    MPI_Comm comm = MPI_COMM_NULL;
    char dummy = 0;
    pvr_status s;
    int rc, mtag = 0;
    MPITX_ENTER(t, st);
    if ((s = mpitx_map_tag(t, st, tag, 1, &comm, &mtag, "wait"))) return s;
    rc = MPI_Irecv(&dummy, 0, MPI_BYTE, src, mtag, comm, &req);
    if (rc != MPI_SUCCESS) return mpitx_err(t, rc, "wait: MPI_Irecv");
    if ((s = mpitx_wait_req(t, &req, "wait", src)) != PVR_OK) return s;
    if (st->have_win) MPI_Win_sync(st->win);
    return PVR_OK;
}

const pvr_transport_ops pvri_mpi_ops = {
    .version = PVR_TRANSPORT_OPS_V2,
    .name = "mpi",
    .caps = PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY | PVR_CAP_MULTI_HOST | PVR_CAP_LOADSTORE,
    .state_size = sizeof(struct mpitx),
    .open = mpitx_open,
    .close = mpitx_close,
    .send = mpitx_send,
    .recv = mpitx_recv,
    .sendrecv = mpitx_sendrecv,
    .barrier = mpitx_barrier,
    .expose = mpitx_expose,
    .unexpose = mpitx_unexpose,
    .put = mpitx_put,
    .get = mpitx_get,
    .fence = mpitx_fence,
    .notify = mpitx_notify,
    .wait = mpitx_wait,
    .peer_window = mpitx_peer_window,
};
