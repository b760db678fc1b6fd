/*
 * pvr/fault.h - a fault-injecting wrapper around any open transport, for
 * tests (SQLite's test_vfs.c does this for file systems).
 *
 * pvr_transport_fault_wrap(inner, &spec, &t) returns a handle t that
 * forwards every call to inner (which t then owns: closing t closes inner)
 * and counts the calls by class (PVR_FAULT_OP_*), as the backend sees them:
 * after the core's argument checks, a sendrecv with one side -1 counted as
 * the send or recv it becomes, collectives (pvr_bcast, pvr_gatherv) as the
 * sends and receives they make. Calls rejected by the core's argument checks
 * never reach the wrapper and are not counted.
 *
 * The spec says what to inject at the nth counted call (1-based; counted
 * calls are those whose class is in spec.ops, 0 = every class), and with
 * persist != 0 at every counted call after it too:
 *   PVR_FAULT_FAIL   the call returns spec.status (PVR_EIO, PVR_ETIMEDOUT,
 *                    PVR_EPEERLOST, ...; 0 = PVR_EIO) with a message naming
 *                    the call; by default it is not forwarded (the message is
 *                    not sent, not taken); with spec.after it is forwarded
 *                    first and its result replaced (the message went out or
 *                    was consumed, but the caller is told it failed). Like
 *                    any transport error it is sticky: the handle answers
 *                    PVR_ESTATE to every later call but close, so "once" and
 *                    "from then on" look the same to the caller.
 *   PVR_FAULT_DROP   a call that sends (send, the send half of sendrecv,
 *                    notify, put) returns PVR_OK without sending: the message
 *                    is lost and the peer waiting for it has to time out. A
 *                    receive half is still forwarded; a call that sends
 *                    nothing is forwarded unchanged.
 *   PVR_FAULT_DELAY  the call sleeps spec.delay_ms, then is forwarded.
 *   PVR_FAULT_CORRUPT a call that sends a payload (send, the send half of
 *                    sendrecv, put) sends a copy with its first byte
 *                    inverted (the caller's buffer is untouched): the
 *                    transport stays healthy and the receiver has to notice
 *                    (for pvr's own messages the first bytes are a header);
 *                    an empty payload goes unchanged.
 * action 0 (PVR_FAULT_NONE) only counts.
 *
 * The wrapper's caps are inner's (PVR_CAP_LOADSTORE included: peer windows
 * are inner's), its rank, size and timeout too; pvr_transport_set_timeout on
 * the wrapper reaches inner at the next call. Its name is "fault". Inner must
 * not be used directly while wrapped.
 *
 * Thread safety: as for any transport handle (one thread at a time).
 */
#ifndef PVR_FAULT_H
#define PVR_FAULT_H

#include "status.h"
#include "transport.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Call classes. */
#define PVR_FAULT_OP_SEND (1u << 0)
#define PVR_FAULT_OP_RECV (1u << 1)
#define PVR_FAULT_OP_SENDRECV (1u << 2)
#define PVR_FAULT_OP_BARRIER (1u << 3)
#define PVR_FAULT_OP_EXPOSE (1u << 4)
#define PVR_FAULT_OP_UNEXPOSE (1u << 5)
#define PVR_FAULT_OP_PUT (1u << 6)
#define PVR_FAULT_OP_GET (1u << 7)
#define PVR_FAULT_OP_FENCE (1u << 8)
#define PVR_FAULT_OP_NOTIFY (1u << 9)
#define PVR_FAULT_OP_WAIT (1u << 10)
#define PVR_FAULT_OP_CLASSES 11
#define PVR_FAULT_OP_ALL ((1u << PVR_FAULT_OP_CLASSES) - 1)

typedef enum pvr_fault_action {
    PVR_FAULT_NONE = 0,
    PVR_FAULT_FAIL = 1,
    PVR_FAULT_DROP = 2,
    PVR_FAULT_DELAY = 3,
    PVR_FAULT_CORRUPT = 4
} pvr_fault_action;

typedef struct pvr_fault_spec {
    pvr_fault_action action;
    unsigned ops;        /* classes counted toward nth (0 = all) */
    unsigned long nth;   /* 1-based index among counted calls; 0 = never */
    int persist;         /* also every counted call after the nth */
    pvr_status status;   /* FAIL: the status returned (0 = PVR_EIO) */
    int after;           /* FAIL: forward the call first, then fail it */
    int delay_ms;        /* DELAY: milliseconds to sleep before the call */
} pvr_fault_spec;

/*
 * Wraps inner. spec NULL = count only. On success *out owns inner; on
 * failure (PVR_EINVAL for a bad spec, PVR_ENOMEM) *out is NULL and inner is
 * left to the caller.
 */
pvr_status pvr_transport_fault_wrap(pvr_transport *inner, const pvr_fault_spec *spec, pvr_transport **out,
                                    pvr_err *err);
/* Replaces the spec; the counts go on (nth counts from the wrap). */
pvr_status pvr_fault_set(pvr_transport *t, const pvr_fault_spec *spec);
/* Calls of the classes in ops made so far (0 when t is not a wrapper). */
unsigned long pvr_fault_calls(const pvr_transport *t, unsigned ops);
/* Faults injected so far (fails, drops, delays). */
unsigned long pvr_fault_injected(const pvr_transport *t);
/* The class (one PVR_FAULT_OP_* bit) of the nth call (1-based) among all
 * calls, or 0 beyond the first PVR_FAULT_LOG calls or those made. */
#define PVR_FAULT_LOG 4096
unsigned pvr_fault_call_class(const pvr_transport *t, unsigned long nth);
/* Lower-case name of one class ("send", "recv", ...), "?" otherwise. */
const char *pvr_fault_class_name(unsigned op);

#ifdef __cplusplus
}
#endif
#endif
