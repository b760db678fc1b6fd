/*
 * pvr/transport_plugin.h - what a transport backend implements.
 *
 * For backend authors only (transports/<name>/). A backend fills one
 * static const pvr_transport_ops; the core (lib/transport.c) allocates
 * `state_size` zeroed bytes for it, checks arguments (ranks in range, tags,
 * NULL buffers with non-zero length, caps) before calling an op, and turns
 * an error into the handle's sticky failed state.
 *
 * Every op receives the handle; backend state is pvri_tstate(t). Ops that
 * fail set a message with pvri_transport_fail(t, status, fmt, ...) and
 * return its status. close must be safe after a failed open (state zeroed
 * or partly filled). Ops run on one thread at a time.
 *
 * The pvri_* helpers below are internal: libpvr.so does not export them
 * (lib/libpvr.map), so a backend is built into the library (or links
 * libpvr.a).
 */
#ifndef PVR_TRANSPORT_PLUGIN_H
#define PVR_TRANSPORT_PLUGIN_H

#include "transport.h"

#ifdef __cplusplus
extern "C" {
#endif

/* V2 added peer_window. */
#define PVR_TRANSPORT_OPS_V2 2

typedef struct pvr_transport_ops {
    int version;        /* PVR_TRANSPORT_OPS_V2 */
    const char *name;   /* "mpi", "zmq", "shm", "loop" ("fault": the wrapper) */
    unsigned caps;      /* PVR_CAP_* */
    size_t state_size;  /* bytes of backend state the core allocates */

    /* Required. open sets t->rank and t->size (from cfg, whose fields the
     * core has already filled from the environment where they were unset). */
    pvr_status (*open)(pvr_transport *t, const pvr_transport_config *cfg);
    void (*close)(pvr_transport *t);
    pvr_status (*send)(pvr_transport *t, int dst, int tag, const void *buf, size_t len);
    pvr_status (*recv)(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len);
    pvr_status (*sendrecv)(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen,
                           int src, int rtag, void *rbuf, size_t rcap, size_t *rlen);
    pvr_status (*barrier)(pvr_transport *t);

    /* Required with PVR_CAP_ONE_SIDED. */
    pvr_status (*expose)(pvr_transport *t, size_t len, void **base);
    pvr_status (*unexpose)(pvr_transport *t);
    pvr_status (*put)(pvr_transport *t, int dst, size_t off, const void *buf, size_t len);
    pvr_status (*get)(pvr_transport *t, int src, size_t off, void *buf, size_t len);
    pvr_status (*fence)(pvr_transport *t);
    /* Required with PVR_CAP_NOTIFY. */
    pvr_status (*notify)(pvr_transport *t, int dst, int tag);
    pvr_status (*wait)(pvr_transport *t, int src, int tag);
    /* Required with PVR_CAP_LOADSTORE: rank's window in this process (the
     * core checks a window is exposed and rank is in range). */
    void *(*peer_window)(pvr_transport *t, int rank);
} pvr_transport_ops;

/* The handle. Backends read and set these fields; callers see it opaque. */
struct pvr_transport {
    const pvr_transport_ops *ops;
    int rank, size;
    int timeout_ms;
    int failed;                 /* sticky: set after an error */
    unsigned caps_off;          /* of ops->caps, what this handle lacks (open
                                   may set it: mpi across nodes has no
                                   PVR_CAP_LOADSTORE) */
    size_t window_len;          /* exposed window, 0 when none */
    void *state;                /* ops->state_size bytes, zeroed */
    char job[128];              /* job id (cfg or PVR_JOB) */
    char errmsg[PVR_ERR_MAX];   /* last error text */
    int node_size, node_rank;   /* open may set them: the ranks on this
                                   rank's host and its index among them
                                   (pvr_transport_node_size); left 0, the
                                   core takes every rank as local */
    int tag_ub;                 /* open may set it: the largest caller tag
                                   (outside pvr's blocks below) the backend
                                   carries; the core refuses larger ones
                                   with PVR_EINVAL. 0: no bound of its own
                                   (tags up to 0x7ffffffe) */
};

static inline void *pvri_tstate(pvr_transport *t) { return t->state; }

/*
 * pvr's own tags. Every message and notification the library itself sends
 * (collectives, the frame's brick scatter, the compositors) uses a tag in
 * one of PVRI_TAG_NBLOCKS blocks of PVRI_TAG_BLOCK_LEN tags:
 *   [0x3e000000, +4096)          lib/frame.c (FRAME_TAG_BRICK)
 *   [0x3f000000, +4096)          lib/composite (PVRI_TAG_COMPOSITE ...)
 *   [PVR_TAG_USER_MAX, +4096)    lib/collective.c (COLL_TAG_*)
 * A new library tag must go into one of them. pvri_tag_reserved(tag) is
 * the tag's index among them, 0 .. PVRI_TAG_NRESERVED - 1, or -1 for any
 * other tag: a backend with a small tag space (mpi: MPI_TAG_UB may be as
 * low as 32767) carries these renumbered, apart from the callers' tags.
 */
#define PVRI_TAG_BLOCK_LEN 4096
#define PVRI_TAG_NBLOCKS 3
#define PVRI_TAG_NRESERVED (PVRI_TAG_NBLOCKS * PVRI_TAG_BLOCK_LEN)
static inline int pvri_tag_reserved(int tag)
{
    static const int base[PVRI_TAG_NBLOCKS] = {0x3e000000, 0x3f000000, PVR_TAG_USER_MAX};
    int b;
    for (b = 0; b < PVRI_TAG_NBLOCKS; b++)
        if (tag >= base[b] && tag - base[b] < PVRI_TAG_BLOCK_LEN) return b * PVRI_TAG_BLOCK_LEN + (tag - base[b]);
    return -1;
}

/* Sets t->errmsg ("<backend>: ...") and returns s. */
pvr_status pvri_transport_fail(pvr_transport *t, pvr_status s, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Monotonic clock in milliseconds, for backend timeouts. */
double pvri_now_ms(void);

/* 1 when `ranks` ranks on this host can each have a core of their own
 * (the online cores are known and at least as many); 0 when they share
 * cores, where a busy wait takes the core from the very peer it waits
 * for. Backends ask once, at open. */
int pvri_host_has_cores_for(int ranks);

#ifdef __cplusplus
}
#endif
#endif
