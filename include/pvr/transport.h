/*
 * pvr/transport.h - the message and one-sided transport that compositors use.
 *
 * A transport connects the `size` ranks of one job. Backends: "mpi"
 * (OpenMPI), "zmq" (libzmq over TCP, one host or several), "shm" (POSIX
 * shared memory, one host), "loop" (the ranks are threads of one process;
 * always built in; pvr/loop.h). Which were built in: pvr_transport_available().
 * pvr/fault.h wraps any open transport in a fault-injecting one (tests).
 *
 * Two-sided: send/recv are blocking, matched per (source, tag) in order.
 * recv reports the real length and fails with PVR_EPROTO (nothing written
 * past cap) when the message is longer than cap. Every blocking call fails
 * with PVR_ETIMEDOUT after the transport's timeout, or PVR_EPEERLOST when a
 * backend can tell the peer is gone.
 *
 * One-sided (caps & PVR_CAP_ONE_SIDED): pvr_transport_expose() is collective
 * and gives every rank a window of `len` bytes allocated by the backend (in
 * shared memory for shm, an MPI window for mpi). put/get copy into / out of
 * a peer's window at a byte offset. fence() is collective: when it returns,
 * every put and get issued before it by any rank is complete and visible.
 * With PVR_CAP_NOTIFY, notify(peer, tag)/wait(peer, tag) order puts between
 * two ranks: puts issued before notify are visible after the matching wait.
 * PVR_CAP_EMULATED says one-sided calls travel as messages (zmq).
 * PVR_CAP_LOADSTORE says every peer's window is mapped in this process too
 * (shm): pvr_transport_peer_window() gives a pointer to it, so a compositor
 * can read a peer's pixels in place instead of receiving a copy.
 *
 * Errors: after a transport error the handle answers PVR_ESTATE to every
 * call but close. pvr_transport_errmsg() holds the last detailed message
 * (backend text, the peer involved); report it before closing.
 *
 * Close after an error never waits for a peer without bound. shm and zmq
 * free everything as usual (zmq lingers at most 1 s). mpi, after an error that may leave a peer blocked in an MPI
 * collective (a timeout, an MPI error: see transports/mpi/mpi.c), makes no
 * collective call at all (no MPI_Win_free, MPI_Comm_free, MPI_Finalize):
 * if the handle initialized MPI, close prints the error on stderr and ends
 * the whole job with MPI_Abort (exit status 1; close does not return); if
 * the host initialized MPI, close returns and the host must end with
 * MPI_Abort, not MPI_Finalize (which could wait for ever). Errors that
 * leave nothing pending (a message longer than the buffer, window lengths
 * that differ) close normally.
 *
 * Thread safety: one handle is used by one thread at a time (the thread
 * that calls the compositor); MPI_THREAD_FUNNELED suffices.
 */
#ifndef PVR_TRANSPORT_H
#define PVR_TRANSPORT_H

#include <stddef.h>
#include <stdint.h>
#include "status.h"

#ifdef __cplusplus
extern "C" {
#endif

enum {
    PVR_CAP_TWO_SIDED = 1u << 0,
    PVR_CAP_ONE_SIDED = 1u << 1,
    PVR_CAP_NOTIFY = 1u << 2,
    PVR_CAP_EMULATED = 1u << 3,   /* one-sided calls are emulated over messages */
    PVR_CAP_MULTI_HOST = 1u << 4, /* ranks may live on different hosts */
    PVR_CAP_LOADSTORE = 1u << 5   /* peers' windows are mapped here (shm) */
};

/*
 * Tags. Callers' tags are in [0, PVR_TAG_USER_MAX), and at most
 * pvr_transport_max_tag(t) on a given handle: mpi carries tags up to
 * MPI_TAG_UB as MPI_COMM_WORLD holds it (the standard guarantees 32767;
 * OpenMPI's ob1 gives 2^31 - 1), zmq and shm all of them. A tag above the
 * backend's bound is PVR_EINVAL with a message naming the bound, and the
 * handle stays usable.
 * pvr's own traffic uses three blocks of 4096 tags: [PVR_TAG_USER_MAX,
 * +4096) (pvr_bcast, pvr_gatherv) and, inside the callers' range,
 * [0x3e000000, +4096) (the frame) and [0x3f000000, +4096) (the
 * compositors). Callers should not use those: a message there may be taken
 * by the library. mpi carries the three blocks on a communicator of its
 * own, renumbered to MPI tags 0..24575, so they fit any MPI_TAG_UB on any
 * communicator (transports/mpi/mpi.c).
 */
#define PVR_TAG_USER_MAX 0x40000000
#define PVR_DEFAULT_TIMEOUT_MS 30000

typedef struct pvr_transport pvr_transport;

/*
 * How to open. Every field may be left 0/NULL (rank -1) to take it from
 * the environment that pvr-run sets (PVR_RANK, PVR_SIZE, PVR_JOB,
 * PVR_TOKEN, PVR_ENDPOINTS or PVR_HOSTS_FILE, PVR_TIMEOUT_MS) or that the
 * user sets for a backend (PVR_SHM_SPIN_US, PVR_MPI_NO_SHARED,
 * PVR_ZMQ_CURVE, PVR_ZMQ_IPC, PVR_ZMQ_QUEUE_MB), else its default; a field
 * that is set wins over its variable. pvr_transport_config_env() does the
 * reading (pvr_transport_open calls it). For mpi, rank and size always come
 * from the communicator.
 *
 * The on/off knobs take PVR_KNOB_ON or PVR_KNOB_OFF (0: unset).
 */
#define PVR_KNOB_ON 1
#define PVR_KNOB_OFF (-1)
typedef struct pvr_transport_config {
    int rank;               /* -1: from the environment */
    int size;               /* 0: from the environment */
    const char *job;        /* job id string; NULL: PVR_JOB */
    const char *token;      /* per-job secret (zmq); NULL: PVR_TOKEN */
    const char *endpoints;  /* zmq: "host:port,host:port,..." one per rank;
                               NULL: PVR_ENDPOINTS, else PVR_HOSTS_FILE */
    int timeout_ms;         /* 0: PVR_TIMEOUT_MS, else PVR_DEFAULT_TIMEOUT_MS */
    void *mpi_comm;         /* mpi: pointer to an MPI_Comm (any intracommunicator:
                               a split, a reordered one, one from
                               MPI_Comm_create_group); open dups it, the
                               caller keeps and frees its own. NULL:
                               MPI_COMM_WORLD */
    struct pvr_loop_job *loop_job; /* loop: the job from pvr_loop_job_create (pvr/loop.h);
                                      NULL: a private one-rank job (size 1 only) */
    const char *hosts_file; /* zmq: a file of "host:port" lines, one per rank ('#'
                               comments), used when endpoints is unset; NULL:
                               PVR_HOSTS_FILE (read only when neither endpoints
                               nor PVR_ENDPOINTS is given) */
    int shm_spin_us;        /* shm: microseconds a waiting rank spins before it
                               sleeps, 1..1000000; < 0: never spin; 0:
                               PVR_SHM_SPIN_US (0 = never), else 50 when every
                               rank has a core of its own, never otherwise */
    int mpi_shared;         /* mpi: PVR_KNOB_ON: windows in shared memory when all
                               ranks are on one node (PVR_CAP_LOADSTORE);
                               PVR_KNOB_OFF: never (every rank must agree); 0:
                               off when PVR_MPI_NO_SHARED=1, else on */
    int zmq_curve;          /* zmq: PVR_KNOB_ON: CURVE encryption (keys derived from
                               the token); PVR_KNOB_OFF: PLAIN with a token, else
                               none; 0: PVR_ZMQ_CURVE (0|1), else off */
    int zmq_ipc;            /* zmq: PVR_KNOB_ON: ipc:// between ranks whose endpoints
                               are on loopback; 0: PVR_ZMQ_IPC (0|1), else off */
    int zmq_queue_mb;       /* zmq: MiB of unreceived messages held per peer,
                               1..1048576; 0: PVR_ZMQ_QUEUE_MB, else 1024 */
} pvr_transport_config;

/* rank -1, size 0, everything else 0/NULL (every knob unset). */
void pvr_transport_config_default(pvr_transport_config *cfg);

/*
 * Fills the unset fields of cfg from the environment (the variables named
 * above) and checks the fields that are set: the one reader and parser of
 * pvr's transport variables. backend: "mpi", "zmq", "shm" or "loop" reads
 * the common variables and that backend's; NULL reads every one. A
 * malformed or out-of-range value (of a variable or a field) is PVR_EINVAL
 * with a message naming the variable (or field) and the value, and leaves
 * cfg as it was. Strings point into the environment (getenv).
 */
pvr_status pvr_transport_config_env(pvr_transport_config *cfg, const char *backend, pvr_err *err);

/*
 * The ranks of t's job on this rank's host: how many (at least 1), and this
 * rank's index among them (0 .. node_size-1). shm and loop: all of them;
 * mpi: MPI_Comm_split_type(MPI_COMM_TYPE_SHARED); zmq: ranks whose
 * endpoint names the same host (every loopback address is one host).
 * NULL: 1 and 0.
 */
int pvr_transport_node_size(const pvr_transport *t);
int pvr_transport_node_rank(const pvr_transport *t);

/* Opens backend `name` ("mpi", "zmq", "shm", "loop"). cfg NULL = all defaults.
 * On failure *out is NULL and err (if given) says why. */
pvr_status pvr_transport_open(const char *name, const pvr_transport_config *cfg,
                              pvr_transport **out, pvr_err *err);
/* Frees what open took; NULL is harmless. Never finalizes an MPI it did not
 * initialize; unlinks shm segments it owns. After an error see "Errors"
 * above (mpi may end the job with MPI_Abort instead of returning). */
void pvr_transport_close(pvr_transport *t);

/* 1 when backend `name` was built in. */
int pvr_transport_available(const char *name);
/* NULL-terminated list of built-in backend names. */
const char *const *pvr_transport_names(void);

int pvr_transport_rank(const pvr_transport *t);
int pvr_transport_size(const pvr_transport *t);
unsigned pvr_transport_caps(const pvr_transport *t);
const char *pvr_transport_name(const pvr_transport *t);
const char *pvr_transport_errmsg(const pvr_transport *t);
int pvr_transport_timeout(const pvr_transport *t);
/* The largest tag a caller may use on t (see "Tags" above): at least 32767
 * on every backend, below PVR_TAG_USER_MAX. -1 for NULL. */
int pvr_transport_max_tag(const pvr_transport *t);
pvr_status pvr_transport_set_timeout(pvr_transport *t, int timeout_ms);

/* Two-sided. tag in [0, pvr_transport_max_tag(t)] for callers. */
pvr_status pvr_send(pvr_transport *t, int dst, int tag, const void *buf, size_t len);
pvr_status pvr_recv(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len);
/* Sends to dst and receives from src at once (no deadlock when both sides
 * call it). dst or src may be -1 to skip that half. */
pvr_status pvr_sendrecv(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen,
                        int src, int rtag, void *rbuf, size_t rcap, size_t *rlen);

/* One-sided (collective expose/unexpose/fence). */
pvr_status pvr_transport_expose(pvr_transport *t, size_t len, void **base);
pvr_status pvr_transport_unexpose(pvr_transport *t);
pvr_status pvr_put(pvr_transport *t, int dst, size_t off, const void *buf, size_t len);
pvr_status pvr_get(pvr_transport *t, int src, size_t off, void *buf, size_t len);
pvr_status pvr_fence(pvr_transport *t);
/*
 * With PVR_CAP_LOADSTORE and a window exposed: the start of `rank`'s window
 * (pvr_transport_window_len() bytes) as mapped in this process, for loads
 * and stores; the caller orders them with messages, notify/wait or fence,
 * as for put/get. NULL without the cap, without a window, or for a rank out
 * of range. The pointer is valid until unexpose or close.
 */
void *pvr_transport_peer_window(pvr_transport *t, int rank);
/* Bytes of the exposed window (the same on every rank), 0 when none. */
size_t pvr_transport_window_len(const pvr_transport *t);
pvr_status pvr_notify(pvr_transport *t, int dst, int tag);
pvr_status pvr_wait(pvr_transport *t, int src, int tag);

pvr_status pvr_barrier(pvr_transport *t);

/* --- collectives, written once over the ops (lib/collective.c) ---------- */

/* Binomial-tree broadcast from root (the paper's Figure 4), any size. */
pvr_status pvr_bcast(pvr_transport *t, int root, void *buf, size_t len);

/*
 * Binomial-tree gather of variable-size blocks to root. Every rank passes
 * its block (sbuf, slen). On root, *rbuf receives a malloc'd buffer holding
 * all blocks in rank order and lens[r] (an array of size entries the caller
 * provides) each block's length; the caller frees *rbuf. Other ranks may
 * pass rbuf = lens = NULL.
 */
pvr_status pvr_gatherv(pvr_transport *t, int root, const void *sbuf, size_t slen,
                       void **rbuf, size_t *lens);

#ifdef __cplusplus
}
#endif
#endif
