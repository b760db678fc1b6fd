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
};

static inline void *pvri_tstate(pvr_transport *t) { return t->state; }

/* Sets t->errmsg ("<backend>: ...") and returns s. */
pvr_status pvri_transport_fail(pvr_transport *t, pvr_status s, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Monotonic clock in milliseconds, for backend timeouts. */
double pvri_now_ms(void);

#ifdef __cplusplus
}
#endif
#endif
