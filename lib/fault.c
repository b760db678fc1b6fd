/*
 * fault.c - the fault-injecting transport wrapper (pvr/fault.h).
 *
 * The wrapper is a transport handle of its own whose ops forward to the
 * inner handle through the public wrappers (so inner's own checks and
 * sticky state apply too). Each op first counts itself and asks
 * fault_hit() whether the spec picks this call; the core (transport.c)
 * then turns a returned error into the wrapper's sticky failed state.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pvr/fault.h"
#include "pvr/transport_plugin.h"

typedef struct fault_state {
    pvr_transport *inner;
    pvr_fault_spec spec;
    unsigned long calls[PVR_FAULT_OP_CLASSES];
    unsigned long counted; /* calls whose class is in spec.ops */
    unsigned long all;     /* every call */
    unsigned long injected;
    unsigned short log[PVR_FAULT_LOG]; /* class index + 1 of each call */
} fault_state;

extern const pvr_transport_ops pvri_fault_ops;

static fault_state *fault_st(pvr_transport *t) { return (fault_state *)pvri_tstate(t); }

static int fault_is_wrapper(const pvr_transport *t) { return t && t->ops == &pvri_fault_ops && t->state; }

static const char *const class_names[PVR_FAULT_OP_CLASSES] = {
    "send", "recv", "sendrecv", "barrier", "expose", "unexpose", "put", "get", "fence", "notify", "wait"};

const char *pvr_fault_class_name(unsigned op)
{
    for (int i = 0; i < PVR_FAULT_OP_CLASSES; i++)
        if (op == 1u << i) return class_names[i];
    return "?";
}

static int fault_class_index(unsigned op)
{
    for (int i = 0; i < PVR_FAULT_OP_CLASSES; i++)
        if (op == 1u << i) return i;
    return 0;
}

static pvr_status fault_check_spec(const pvr_fault_spec *s, pvr_err *err)
{
    if ((unsigned)s->action > PVR_FAULT_CORRUPT)
        return pvr_err_set(err, PVR_EINVAL, "fault: unknown action %d", (int)s->action);
    if (s->ops & ~PVR_FAULT_OP_ALL) return pvr_err_set(err, PVR_EINVAL, "fault: unknown op classes 0x%x", s->ops);
    if ((int)s->status < 0 || (int)s->status >= PVR_STATUS_COUNT_)
        return pvr_err_set(err, PVR_EINVAL, "fault: status %d is not a pvr_status", (int)s->status);
    if (s->delay_ms < 0 || s->delay_ms > 600000)
        return pvr_err_set(err, PVR_EINVAL, "fault: delay %d ms out of range 0..600000", s->delay_ms);
    return PVR_OK;
}

static void fault_sleep_ms(int ms)
{
    struct timespec ts;
    ts.tv_sec = ms / 1000;
    ts.tv_nsec = (long)(ms % 1000) * 1000000L;
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

/* Counts a call of class op; returns the action to inject (NONE: forward).
 * Delays are done here. */
static pvr_fault_action fault_hit(pvr_transport *t, unsigned op)
{
    fault_state *f = fault_st(t);
    const pvr_fault_spec *sp = &f->spec;
    unsigned ops = sp->ops ? sp->ops : PVR_FAULT_OP_ALL;
    int ci = fault_class_index(op);
    f->calls[ci]++;
    if (f->all < PVR_FAULT_LOG) f->log[f->all] = (unsigned short)(ci + 1);
    f->all++;
    /* the inner handle gets the wrapper's timeout (set_timeout is core-only) */
    if (f->inner->timeout_ms != t->timeout_ms) pvr_transport_set_timeout(f->inner, t->timeout_ms);
    if (!(ops & op)) return PVR_FAULT_NONE;
    f->counted++;
    if (sp->action == PVR_FAULT_NONE || sp->nth == 0) return PVR_FAULT_NONE;
    if (f->counted != sp->nth && !(sp->persist && f->counted > sp->nth)) return PVR_FAULT_NONE;
    f->injected++;
    if (sp->action == PVR_FAULT_DELAY) {
        fault_sleep_ms(sp->delay_ms);
        return PVR_FAULT_NONE;
    }
    return sp->action;
}

static pvr_status fault_fail(pvr_transport *t, unsigned op)
{
    fault_state *f = fault_st(t);
    pvr_status s = f->spec.status ? f->spec.status : PVR_EIO;
    return pvri_transport_fail(t, s, "injected %s at call %lu (%s #%lu, rank %d)%s", pvr_status_name(s), f->all,
                               pvr_fault_class_name(op), f->calls[fault_class_index(op)], t->rank,
                               f->spec.after ? " after forwarding it" : "");
}

/* The inner call's status, with its message copied up. */
static pvr_status fault_fwd(pvr_transport *t, pvr_status s)
{
    fault_state *f = fault_st(t);
    if (s != PVR_OK) snprintf(t->errmsg, sizeof t->errmsg, "%s", pvr_transport_errmsg(f->inner));
    return s;
}

/* FAIL before the call: return at once; FAIL after: forward, then fail. */
#define FAULT_OP(t, op, call)                                                \
    do {                                                                     \
        pvr_fault_action a_ = fault_hit((t), (op));                          \
        if (a_ == PVR_FAULT_FAIL) {                                          \
            if (fault_st(t)->spec.after) (void)(call);                       \
            return fault_fail((t), (op));                                    \
        }                                                                    \
        return fault_fwd((t), (call));                                       \
    } while (0)

static pvr_status fault_open(pvr_transport *t, const pvr_transport_config *cfg)
{
    (void)cfg;
    return pvri_transport_fail(t, PVR_EINVAL, "opened by pvr_transport_fault_wrap only");
}

static void fault_close(pvr_transport *t)
{
    fault_state *f = fault_st(t);
    if (f && f->inner) pvr_transport_close(f->inner);
    if (f) f->inner = NULL;
}

/* CORRUPT: a copy of the payload with its first byte inverted (NULL for
 * an empty payload: sent unchanged). *bad says whether it ran out of
 * memory. */
static unsigned char *fault_corrupt(const void *buf, size_t len, int *bad)
{
    unsigned char *c;
    *bad = 0;
    if (!len) return NULL;
    if (!(c = malloc(len))) {
        *bad = 1;
        return NULL;
    }
    memcpy(c, buf, len);
    c[0] = (unsigned char)~c[0];
    return c;
}

static pvr_status fault_send(pvr_transport *t, int dst, int tag, const void *buf, size_t len)
{
    pvr_fault_action a = fault_hit(t, PVR_FAULT_OP_SEND);
    fault_state *f = fault_st(t);
    if (a == PVR_FAULT_DROP) return PVR_OK;
    if (a == PVR_FAULT_CORRUPT) {
        int bad;
        unsigned char *c = fault_corrupt(buf, len, &bad);
        pvr_status s;
        if (bad) return pvri_transport_fail(t, PVR_ENOMEM, "corrupt: out of memory");
        s = fault_fwd(t, pvr_send(f->inner, dst, tag, c ? c : buf, len));
        free(c);
        return s;
    }
    if (a == PVR_FAULT_FAIL) {
        if (f->spec.after) (void)pvr_send(f->inner, dst, tag, buf, len);
        return fault_fail(t, PVR_FAULT_OP_SEND);
    }
    return fault_fwd(t, pvr_send(f->inner, dst, tag, buf, len));
}

static pvr_status fault_recv(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len)
{
    FAULT_OP(t, PVR_FAULT_OP_RECV, pvr_recv(fault_st(t)->inner, src, tag, buf, cap, len));
}

static pvr_status fault_sendrecv(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen, int src,
                                 int rtag, void *rbuf, size_t rcap, size_t *rlen)
{
    pvr_fault_action a = fault_hit(t, PVR_FAULT_OP_SENDRECV);
    fault_state *f = fault_st(t);
    if (a == PVR_FAULT_DROP) /* the send half is lost, the receive goes on */
        return fault_fwd(t, pvr_recv(f->inner, src, rtag, rbuf, rcap, rlen));
    if (a == PVR_FAULT_CORRUPT) {
        int bad;
        unsigned char *c = fault_corrupt(sbuf, slen, &bad);
        pvr_status s;
        if (bad) return pvri_transport_fail(t, PVR_ENOMEM, "corrupt: out of memory");
        s = fault_fwd(t, pvr_sendrecv(f->inner, dst, stag, c ? c : sbuf, slen, src, rtag, rbuf, rcap, rlen));
        free(c);
        return s;
    }
    if (a == PVR_FAULT_FAIL) {
        if (f->spec.after) (void)pvr_sendrecv(f->inner, dst, stag, sbuf, slen, src, rtag, rbuf, rcap, rlen);
        return fault_fail(t, PVR_FAULT_OP_SENDRECV);
    }
    return fault_fwd(t, pvr_sendrecv(f->inner, dst, stag, sbuf, slen, src, rtag, rbuf, rcap, rlen));
}

static pvr_status fault_barrier(pvr_transport *t) { FAULT_OP(t, PVR_FAULT_OP_BARRIER, pvr_barrier(fault_st(t)->inner)); }

static pvr_status fault_expose(pvr_transport *t, size_t len, void **base)
{
    FAULT_OP(t, PVR_FAULT_OP_EXPOSE, pvr_transport_expose(fault_st(t)->inner, len, base));
}

static pvr_status fault_unexpose(pvr_transport *t)
{
    FAULT_OP(t, PVR_FAULT_OP_UNEXPOSE, pvr_transport_unexpose(fault_st(t)->inner));
}

static pvr_status fault_put(pvr_transport *t, int dst, size_t off, const void *buf, size_t len)
{
    pvr_fault_action a = fault_hit(t, PVR_FAULT_OP_PUT);
    fault_state *f = fault_st(t);
    if (a == PVR_FAULT_DROP) return PVR_OK;
    if (a == PVR_FAULT_CORRUPT) {
        int bad;
        unsigned char *c = fault_corrupt(buf, len, &bad);
        pvr_status s;
        if (bad) return pvri_transport_fail(t, PVR_ENOMEM, "corrupt: out of memory");
        s = fault_fwd(t, pvr_put(f->inner, dst, off, c ? c : buf, len));
        free(c);
        return s;
    }
    if (a == PVR_FAULT_FAIL) {
        if (f->spec.after) (void)pvr_put(f->inner, dst, off, buf, len);
        return fault_fail(t, PVR_FAULT_OP_PUT);
    }
    return fault_fwd(t, pvr_put(f->inner, dst, off, buf, len));
}

static pvr_status fault_get(pvr_transport *t, int src, size_t off, void *buf, size_t len)
{
    FAULT_OP(t, PVR_FAULT_OP_GET, pvr_get(fault_st(t)->inner, src, off, buf, len));
}

static pvr_status fault_fence(pvr_transport *t) { FAULT_OP(t, PVR_FAULT_OP_FENCE, pvr_fence(fault_st(t)->inner)); }

static pvr_status fault_notify(pvr_transport *t, int dst, int tag)
{
    pvr_fault_action a = fault_hit(t, PVR_FAULT_OP_NOTIFY);
    fault_state *f = fault_st(t);
    if (a == PVR_FAULT_DROP) return PVR_OK;
    if (a == PVR_FAULT_FAIL) {
        if (f->spec.after) (void)pvr_notify(f->inner, dst, tag);
        return fault_fail(t, PVR_FAULT_OP_NOTIFY);
    }
    return fault_fwd(t, pvr_notify(f->inner, dst, tag));
}

static pvr_status fault_wait(pvr_transport *t, int src, int tag)
{
    FAULT_OP(t, PVR_FAULT_OP_WAIT, pvr_wait(fault_st(t)->inner, src, tag));
}

static void *fault_peer_window(pvr_transport *t, int rank)
{
    return pvr_transport_peer_window(fault_st(t)->inner, rank);
}

const pvr_transport_ops pvri_fault_ops = {
    .version = PVR_TRANSPORT_OPS_V2,
    .name = "fault",
    .caps = PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY | PVR_CAP_EMULATED | PVR_CAP_MULTI_HOST |
            PVR_CAP_LOADSTORE,
    .state_size = sizeof(fault_state),
    .open = fault_open,
    .close = fault_close,
    .send = fault_send,
    .recv = fault_recv,
    .sendrecv = fault_sendrecv,
    .barrier = fault_barrier,
    .expose = fault_expose,
    .unexpose = fault_unexpose,
    .put = fault_put,
    .get = fault_get,
    .fence = fault_fence,
    .notify = fault_notify,
    .wait = fault_wait,
    .peer_window = fault_peer_window,
};

pvr_status pvr_transport_fault_wrap(pvr_transport *inner, const pvr_fault_spec *spec, pvr_transport **out,
                                    pvr_err *err)
{
    pvr_transport *t;
    fault_state *f;
    pvr_status s;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "fault: no output handle");
    *out = NULL;
    if (!inner) return pvr_err_set(err, PVR_EINVAL, "fault: no transport to wrap");
    if (spec && (s = fault_check_spec(spec, err))) return s;
    t = calloc(1, sizeof *t);
    f = calloc(1, sizeof *f);
    if (!t || !f) {
        free(t);
        free(f);
        return pvr_err_set(err, PVR_ENOMEM, "fault: out of memory");
    }
    f->inner = inner;
    if (spec) f->spec = *spec;
    t->ops = &pvri_fault_ops;
    t->state = f;
    t->rank = pvr_transport_rank(inner);
    t->size = pvr_transport_size(inner);
    t->node_size = pvr_transport_node_size(inner);
    t->node_rank = pvr_transport_node_rank(inner);
    t->timeout_ms = pvr_transport_timeout(inner);
    t->caps_off = pvri_fault_ops.caps & ~pvr_transport_caps(inner);
    t->window_len = pvr_transport_window_len(inner);
    t->failed = inner->failed;
    memcpy(t->job, inner->job, sizeof t->job);
    *out = t;
    return PVR_OK;
}

pvr_status pvr_fault_set(pvr_transport *t, const pvr_fault_spec *spec)
{
    pvr_fault_spec none;
    pvr_status s;
    if (!fault_is_wrapper(t)) return PVR_EINVAL;
    if (!spec) {
        memset(&none, 0, sizeof none);
        spec = &none;
    }
    if ((s = fault_check_spec(spec, NULL))) return s;
    fault_st(t)->spec = *spec;
    return PVR_OK;
}

unsigned long pvr_fault_calls(const pvr_transport *t, unsigned ops)
{
    const fault_state *f;
    unsigned long n = 0;
    if (!fault_is_wrapper(t)) return 0;
    f = (const fault_state *)t->state;
    for (int i = 0; i < PVR_FAULT_OP_CLASSES; i++)
        if (ops & (1u << i)) n += f->calls[i];
    return n;
}

unsigned long pvr_fault_injected(const pvr_transport *t)
{
    return fault_is_wrapper(t) ? ((const fault_state *)t->state)->injected : 0;
}

unsigned pvr_fault_call_class(const pvr_transport *t, unsigned long nth)
{
    const fault_state *f;
    if (!fault_is_wrapper(t) || nth == 0 || nth > PVR_FAULT_LOG) return 0;
    f = (const fault_state *)t->state;
    if (nth > f->all) return 0;
    return 1u << (f->log[nth - 1] - 1);
}
