/*
 * transport.c - the transport registry and the checked wrappers.
 *
 * Backends are listed in a static table, each under its build switch
 * (PVR_WITH_MPI, PVR_WITH_ZMQ, PVR_WITH_SHM). Callers never reach an op
 * directly: the wrappers below check arguments against the handle (ranks
 * in range, reserved tags, NULL buffers, caps) before the op runs, and make
 * any failure sticky so a broken transport cannot be used by accident.
 */
#include <errno.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "pvr/transport_plugin.h"

#ifdef PVR_WITH_MPI
extern const pvr_transport_ops pvri_mpi_ops;
#endif
#ifdef PVR_WITH_ZMQ
extern const pvr_transport_ops pvri_zmq_ops;
#endif
#ifdef PVR_WITH_SHM
extern const pvr_transport_ops pvri_shm_ops;
#endif
extern const pvr_transport_ops pvri_loop_ops; /* always built in */

static const pvr_transport_ops *const transport_table[] = {
#ifdef PVR_WITH_MPI
    &pvri_mpi_ops,
#endif
#ifdef PVR_WITH_ZMQ
    &pvri_zmq_ops,
#endif
#ifdef PVR_WITH_SHM
    &pvri_shm_ops,
#endif
    &pvri_loop_ops,
    NULL};

/* The names, from the table (one row adds a backend). */
#define TRANSPORT_N (sizeof transport_table / sizeof transport_table[0] - 1)
static const char *transport_names[TRANSPORT_N + 1];
static pthread_once_t transport_names_once = PTHREAD_ONCE_INIT;

static void transport_names_init(void)
{
    size_t i;
    for (i = 0; i < TRANSPORT_N; i++) transport_names[i] = transport_table[i]->name;
    transport_names[TRANSPORT_N] = NULL;
}

const char *const *pvr_transport_names(void)
{
    pthread_once(&transport_names_once, transport_names_init);
    return transport_names;
}

static const pvr_transport_ops *transport_find(const char *name)
{
    for (int i = 0; name && transport_table[i]; i++)
        if (strcmp(transport_table[i]->name, name) == 0)
            return transport_table[i];
    return NULL;
}

int pvr_transport_available(const char *name) { return transport_find(name) != NULL; }

double pvri_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

int pvri_host_has_cores_for(int ranks)
{
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    return ncpu > 0 && ranks <= ncpu;
}

pvr_status pvri_transport_fail(pvr_transport *t, pvr_status s, const char *fmt, ...)
{
    va_list ap;
    int n = snprintf(t->errmsg, sizeof t->errmsg, "%s: ", t->ops ? t->ops->name : "transport");
    if (n < 0 || (size_t)n >= sizeof t->errmsg) n = 0;
    va_start(ap, fmt);
    vsnprintf(t->errmsg + n, sizeof t->errmsg - (size_t)n, fmt, ap);
    va_end(ap);
    return s;
}

/* Checks a table once, before first use (nng's nni_sp_tran_register). */
static const char *transport_missing_op(const pvr_transport_ops *o)
{
    if (o->version != PVR_TRANSPORT_OPS_V2) return "version";
    if (!o->open) return "open";
    if (!o->close) return "close";
    if (!o->send) return "send";
    if (!o->recv) return "recv";
    if (!o->sendrecv) return "sendrecv";
    if (!o->barrier) return "barrier";
    if (o->caps & PVR_CAP_ONE_SIDED) {
        if (!o->expose) return "expose";
        if (!o->unexpose) return "unexpose";
        if (!o->put) return "put";
        if (!o->get) return "get";
        if (!o->fence) return "fence";
    }
    if (o->caps & PVR_CAP_NOTIFY) {
        if (!o->notify) return "notify";
        if (!o->wait) return "wait";
    }
    if ((o->caps & PVR_CAP_LOADSTORE) && (!(o->caps & PVR_CAP_ONE_SIDED) || !o->peer_window)) return "peer_window";
    return NULL;
}

void pvr_transport_config_default(pvr_transport_config *cfg)
{
    if (!cfg) return;
    memset(cfg, 0, sizeof *cfg);
    cfg->rank = -1;
}

/* More ranks than any backend or the k-d tree takes (decomp: 2^20). */
#define PVRI_MAX_RANKS 1000000L

/*
 * The environment knobs, one row each: the variable, the field it fills,
 * how it is parsed, the backend it belongs to (NULL: every backend). The
 * one parser (knob_parse) and the one reader (pvr_transport_config_env)
 * go over this table; a new knob is a row here and a field in
 * pvr_transport_config.
 */
typedef enum {
    KNOB_INT,  /* int in [lo, hi]; unset while the field is <= unset_max */
    KNOB_SPIN, /* int microseconds 0..hi, 0 stored as -1 (never); unset at 0 */
    KNOB_BOOL, /* "0"/"1" stored as PVR_KNOB_OFF/ON (inverted: "1" is OFF); unset at 0 */
    KNOB_STR   /* const char *, any text; unset while NULL */
} knob_kind;

typedef struct {
    const char *env;     /* the variable */
    const char *field;   /* the field, for messages about set values */
    size_t off;          /* offsetof(pvr_transport_config, field) */
    knob_kind kind;
    long lo, hi;         /* KNOB_INT/KNOB_SPIN: the range */
    int unset_max;       /* KNOB_INT: the field is unset while <= this */
    int check_set;       /* 1: a set field is range-checked too */
    int invert;          /* KNOB_BOOL: "1" means off (PVR_MPI_NO_SHARED) */
    const char *unit;    /* for messages ("" when none) */
    const char *backend; /* NULL: common to every backend */
} knob;

#define KOFF(f) offsetof(pvr_transport_config, f)
static const knob knobs[] = {
    {"PVR_RANK", "rank", KOFF(rank), KNOB_INT, -1, PVRI_MAX_RANKS - 1, -1, 0, 0, "", NULL},
    {"PVR_SIZE", "size", KOFF(size), KNOB_INT, 1, PVRI_MAX_RANKS, 0, 0, 0, " ranks", NULL},
    {"PVR_TIMEOUT_MS", "timeout_ms", KOFF(timeout_ms), KNOB_INT, 1, 2147483647L, 0, 0, 0, " milliseconds", NULL},
    {"PVR_JOB", "job", KOFF(job), KNOB_STR, 0, 0, 0, 0, 0, "", NULL},
    {"PVR_TOKEN", "token", KOFF(token), KNOB_STR, 0, 0, 0, 0, 0, "", NULL},
    /* endpoints and hosts_file: one or the other (knob_skip) */
    {"PVR_ENDPOINTS", "endpoints", KOFF(endpoints), KNOB_STR, 0, 0, 0, 0, 0, "", NULL},
    {"PVR_HOSTS_FILE", "hosts_file", KOFF(hosts_file), KNOB_STR, 0, 0, 0, 0, 0, "", "zmq"},
    {"PVR_SHM_SPIN_US", "shm_spin_us", KOFF(shm_spin_us), KNOB_SPIN, 0, 1000000L, 0, 1, 0, " microseconds", "shm"},
    {"PVR_MPI_NO_SHARED", "mpi_shared", KOFF(mpi_shared), KNOB_BOOL, 0, 1, 0, 1, 1, "", "mpi"},
    {"PVR_ZMQ_CURVE", "zmq_curve", KOFF(zmq_curve), KNOB_BOOL, 0, 1, 0, 1, 0, "", "zmq"},
    {"PVR_ZMQ_IPC", "zmq_ipc", KOFF(zmq_ipc), KNOB_BOOL, 0, 1, 0, 1, 0, "", "zmq"},
    {"PVR_ZMQ_QUEUE_MB", "zmq_queue_mb", KOFF(zmq_queue_mb), KNOB_INT, 1, 1L << 20, 0, 1, 0, " MiB", "zmq"},
};
#define NKNOBS (sizeof knobs / sizeof knobs[0])

static int *knob_int(pvr_transport_config *cfg, const knob *k) { return (int *)(void *)((char *)cfg + k->off); }
static const char **knob_str(pvr_transport_config *cfg, const knob *k)
{
    return (const char **)(void *)((char *)cfg + k->off);
}

static int knob_is_set(pvr_transport_config *cfg, const knob *k)
{
    switch (k->kind) {
    case KNOB_INT: return *knob_int(cfg, k) > k->unset_max;
    case KNOB_SPIN:
    case KNOB_BOOL: return *knob_int(cfg, k) != 0;
    case KNOB_STR: return *knob_str(cfg, k) != NULL;
    }
    return 0;
}

/*
 * The parser: text (the variable's value) into the field's value.
 * PVR_OK and *out, or PVR_EINVAL with a message naming the variable and
 * the value (never used as a format).
 */
static pvr_status knob_parse(const knob *k, const char *text, int *out, pvr_err *err)
{
    char *end;
    long v;
    if (k->kind == KNOB_BOOL) {
        if (strcmp(text, "0") == 0 || strcmp(text, "1") == 0) {
            int on = text[0] == '1';
            if (k->invert) on = !on; /* PVR_MPI_NO_SHARED=1: the knob is off */
            *out = on ? PVR_KNOB_ON : PVR_KNOB_OFF;
            return PVR_OK;
        }
        return pvr_err_set(err, PVR_EINVAL, "%s must be 0 or 1, not '%.60s'", k->env, text);
    }
    errno = 0;
    v = strtol(text, &end, 10);
    if (end == text || *end || text[0] == ' ' || text[0] == '\t')
        return pvr_err_set(err, PVR_EINVAL, "%s must be an integer %ld..%ld%s, not '%.60s'", k->env, k->lo, k->hi,
                           k->unit, text);
    if (errno == ERANGE || v < k->lo || v > k->hi)
        return pvr_err_set(err, PVR_EINVAL, "%s is out of range: '%.60s' (want %ld..%ld%s)", k->env, text, k->lo,
                           k->hi, k->unit);
    *out = k->kind == KNOB_SPIN && v == 0 ? -1 : (int)v;
    return PVR_OK;
}

/* A field set by the caller, checked against the knob's range. */
static pvr_status knob_check_set(pvr_transport_config *cfg, const knob *k, pvr_err *err)
{
    int v;
    if (!k->check_set || k->kind == KNOB_STR) return PVR_OK;
    v = *knob_int(cfg, k);
    if (k->kind == KNOB_BOOL && v != PVR_KNOB_ON && v != PVR_KNOB_OFF)
        return pvr_err_set(err, PVR_EINVAL, "transport config: %s = %d (want PVR_KNOB_ON, PVR_KNOB_OFF or 0)",
                           k->field, v);
    if (k->kind == KNOB_SPIN && v > k->hi)
        return pvr_err_set(err, PVR_EINVAL, "transport config: %s = %d is out of range (want 1..%ld%s, < 0: never)",
                           k->field, v, k->hi, k->unit);
    if (k->kind == KNOB_INT && (v < k->lo || v > k->hi))
        return pvr_err_set(err, PVR_EINVAL, "transport config: %s = %d is out of range (want %ld..%ld%s, 0: unset)",
                           k->field, v, k->lo, k->hi, k->unit);
    return PVR_OK;
}

/* 1 when row k does not apply: another backend's, or the endpoints/hosts
 * pair already decided (a set hosts_file shuts PVR_ENDPOINTS out, given
 * endpoints shut PVR_HOSTS_FILE out). */
static int knob_skip(const pvr_transport_config *cfg, const knob *k, const char *backend)
{
    if (k->backend && backend && strcmp(k->backend, backend) != 0) return 1;
    if (k->off == KOFF(endpoints) && cfg->hosts_file) return 1;
    if (k->off == KOFF(hosts_file) && cfg->endpoints && *cfg->endpoints) return 1;
    return 0;
}

pvr_status pvr_transport_config_env(pvr_transport_config *cfg_io, const char *backend, pvr_err *err)
{
    pvr_transport_config cfg;
    size_t i;
    pvr_status s;
    if (!cfg_io) return pvr_err_set(err, PVR_EINVAL, "transport config: NULL");
    cfg = *cfg_io;
    for (i = 0; i < NKNOBS; i++) {
        const knob *k = &knobs[i];
        const char *text;
        if (knob_skip(&cfg, k, backend)) continue;
        if (knob_is_set(&cfg, k)) {
            if ((s = knob_check_set(&cfg, k, err)) != PVR_OK) return s;
            continue;
        }
        text = getenv(k->env);
        if (k->kind == KNOB_STR) {
            if (text) *knob_str(&cfg, k) = text;
            continue;
        }
        if (!text || !*text) continue;
        if ((s = knob_parse(k, text, knob_int(&cfg, k), err)) != PVR_OK) return s;
    }
    *cfg_io = cfg;
    return PVR_OK;
}

int pvr_transport_node_size(const pvr_transport *t) { return t && t->node_size > 0 ? t->node_size : 1; }
int pvr_transport_node_rank(const pvr_transport *t)
{
    return t && t->node_size > 0 && t->node_rank >= 0 && t->node_rank < t->node_size ? t->node_rank : 0;
}

pvr_status pvr_transport_open(const char *name, const pvr_transport_config *cfg_in,
                              pvr_transport **out, pvr_err *err)
{
    pvr_transport_config cfg;
    const pvr_transport_ops *ops;
    pvr_transport *t;
    const char *missing;
    pvr_status s;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "transport: no output handle");
    *out = NULL;
    if (!name) return pvr_err_set(err, PVR_EINVAL, "transport: no backend name");
    ops = transport_find(name);
    if (!ops) {
        char have[64] = "";
        size_t n = 0;
        for (int i = 0; transport_table[i] && n < sizeof have; i++)
            n += (size_t)snprintf(have + n, sizeof have - n, " %s", transport_table[i]->name);
        return pvr_err_set(err, PVR_ENOTSUP, "transport '%s' is not built in (have:%s)", name ? name : "(null)",
                           have);
    }
    missing = transport_missing_op(ops);
    if (missing)
        return pvr_err_set(err, PVR_EINVAL, "transport '%s': ops table lacks '%s'", ops->name, missing);

    /* every field the caller left unset, from the environment, checked */
    if (cfg_in) cfg = *cfg_in; else pvr_transport_config_default(&cfg);
    if ((s = pvr_transport_config_env(&cfg, ops->name, err)) != PVR_OK) return s;
    if (cfg.timeout_ms <= 0) cfg.timeout_ms = PVR_DEFAULT_TIMEOUT_MS;

    t = calloc(1, sizeof *t);
    if (!t) return pvr_err_set(err, PVR_ENOMEM, "transport: out of memory");
    t->ops = ops;
    t->timeout_ms = cfg.timeout_ms;
    t->rank = -1;
    if (cfg.job) snprintf(t->job, sizeof t->job, "%s", cfg.job);
    if (ops->state_size && !(t->state = calloc(1, ops->state_size))) {
        free(t);
        return pvr_err_set(err, PVR_ENOMEM, "transport: out of memory");
    }
    s = ops->open(t, &cfg);
    if (s == PVR_OK && (t->size < 1 || t->rank < 0 || t->rank >= t->size)) {
        s = pvri_transport_fail(t, PVR_EINVAL, "open gave rank %d of size %d", t->rank, t->size);
    }
    if (s == PVR_OK && (t->node_size < 1 || t->node_size > t->size || t->node_rank < 0 ||
                        t->node_rank >= t->node_size)) {
        /* the backend did not say (shm, loop): every rank is on this host */
        t->node_size = t->size;
        t->node_rank = t->rank;
    }
    if (s != PVR_OK) {
        pvr_err_set(err, s, "%s", t->errmsg[0] ? t->errmsg : pvr_strerror(s));
        ops->close(t);
        free(t->state);
        free(t);
        return s;
    }
    *out = t;
    return PVR_OK;
}

void pvr_transport_close(pvr_transport *t)
{
    if (!t) return;
    t->ops->close(t);
    free(t->state);
    free(t);
}

/* NULL handles are harmless: rank -1, size 0, no caps, "none". */
int pvr_transport_rank(const pvr_transport *t) { return t ? t->rank : -1; }
int pvr_transport_size(const pvr_transport *t) { return t ? t->size : 0; }
unsigned pvr_transport_caps(const pvr_transport *t) { return t ? t->ops->caps & ~t->caps_off : 0u; }
const char *pvr_transport_name(const pvr_transport *t) { return t ? t->ops->name : "none"; }
size_t pvr_transport_window_len(const pvr_transport *t) { return t ? t->window_len : 0; }

void *pvr_transport_peer_window(pvr_transport *t, int rank)
{
    if (!t || t->failed || !(pvr_transport_caps(t) & PVR_CAP_LOADSTORE) || !t->window_len) return NULL;
    if (rank < 0 || rank >= t->size) return NULL;
    return t->ops->peer_window(t, rank);
}
const char *pvr_transport_errmsg(const pvr_transport *t) { return t ? t->errmsg : "no transport"; }
int pvr_transport_timeout(const pvr_transport *t) { return t ? t->timeout_ms : 0; }

pvr_status pvr_transport_set_timeout(pvr_transport *t, int timeout_ms)
{
    if (!t || timeout_ms <= 0) return PVR_EINVAL;
    t->timeout_ms = timeout_ms;
    return PVR_OK;
}

/* Common checks. Argument errors are the caller's and leave the handle
 * usable; any failure inside an op (timeout, lost peer, bad frame, a
 * message too long for the buffer) is sticky. */
#define T_ENTER(t)                                                                   \
    do {                                                                             \
        if (!(t)) return PVR_EINVAL;                                                 \
        if ((t)->failed) return PVR_ESTATE;                                          \
    } while (0)
#define T_CALL(t, expr)                                                              \
    do {                                                                             \
        pvr_status s_ = (expr);                                                      \
        if (s_ != PVR_OK) (t)->failed = 1;                                           \
        return s_;                                                                   \
    } while (0)

static pvr_status check_peer(pvr_transport *t, int peer, const char *what)
{
    if (peer < 0 || peer >= t->size)
        return pvri_transport_fail(t, PVR_EINVAL, "%s: rank %d out of range 0..%d", what, peer,
                                   t->size - 1);
    return PVR_OK;
}

/* Any tag in [0, 0x7ffffffe]; a backend with a smaller tag space sets
 * t->tag_ub, and then a tag above it is refused here (the handle stays
 * usable), unless it is one of pvr's own, which the backend renumbers. */
static pvr_status check_tag(pvr_transport *t, int tag, const char *what)
{
    if (tag < 0 || tag >= 0x7fffffff)
        return pvri_transport_fail(t, PVR_EINVAL, "%s: tag %d out of range", what, tag);
    if (t->tag_ub > 0 && tag > t->tag_ub && pvri_tag_reserved(tag) < 0)
        return pvri_transport_fail(t, PVR_EINVAL,
                                   "%s: tag %d is above the tag bound %d of this transport "
                                   "(for mpi, MPI_TAG_UB): use tags 0..%d",
                                   what, tag, t->tag_ub, t->tag_ub);
    return PVR_OK;
}

int pvr_transport_max_tag(const pvr_transport *t)
{
    if (!t) return -1;
    return t->tag_ub > 0 && t->tag_ub < PVR_TAG_USER_MAX - 1 ? t->tag_ub : PVR_TAG_USER_MAX - 1;
}

pvr_status pvr_send(pvr_transport *t, int dst, int tag, const void *buf, size_t len)
{
    T_ENTER(t);
    if (check_peer(t, dst, "send") || check_tag(t, tag, "send")) return PVR_EINVAL;
    if (!buf && len) return pvri_transport_fail(t, PVR_EINVAL, "send: NULL buffer");
    T_CALL(t, t->ops->send(t, dst, tag, buf, len));
}

pvr_status pvr_recv(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len)
{
    size_t dummy;
    T_ENTER(t);
    if (check_peer(t, src, "recv") || check_tag(t, tag, "recv")) return PVR_EINVAL;
    if (!buf && cap) return pvri_transport_fail(t, PVR_EINVAL, "recv: NULL buffer");
    T_CALL(t, t->ops->recv(t, src, tag, buf, cap, len ? len : &dummy));
}

pvr_status pvr_sendrecv(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen,
                        int src, int rtag, void *rbuf, size_t rcap, size_t *rlen)
{
    size_t dummy;
    T_ENTER(t);
    if (dst != -1 && (check_peer(t, dst, "sendrecv") || check_tag(t, stag, "sendrecv"))) return PVR_EINVAL;
    if (src != -1 && (check_peer(t, src, "sendrecv") || check_tag(t, rtag, "sendrecv"))) return PVR_EINVAL;
    if ((!sbuf && slen && dst != -1) || (!rbuf && rcap && src != -1))
        return pvri_transport_fail(t, PVR_EINVAL, "sendrecv: NULL buffer");
    if (dst == -1 && src == -1) return PVR_OK;
    if (dst == -1) T_CALL(t, t->ops->recv(t, src, rtag, rbuf, rcap, rlen ? rlen : &dummy));
    if (src == -1) T_CALL(t, t->ops->send(t, dst, stag, sbuf, slen));
    T_CALL(t, t->ops->sendrecv(t, dst, stag, sbuf, slen, src, rtag, rbuf, rcap, rlen ? rlen : &dummy));
}

static pvr_status need_caps(pvr_transport *t, unsigned caps, const char *what)
{
    if ((pvr_transport_caps(t) & caps) != caps)
        return pvri_transport_fail(t, PVR_ENOTSUP, "%s is not supported by this backend", what);
    return PVR_OK;
}

pvr_status pvr_transport_expose(pvr_transport *t, size_t len, void **base)
{
    pvr_status s;
    T_ENTER(t);
    if (need_caps(t, PVR_CAP_ONE_SIDED, "expose")) return PVR_ENOTSUP;
    if (!base) return pvri_transport_fail(t, PVR_EINVAL, "expose: NULL base");
    if (t->window_len) return pvri_transport_fail(t, PVR_ESTATE, "expose: a window is already exposed");
    s = t->ops->expose(t, len, base);
    if (s != PVR_OK) { t->failed = 1; return s; }
    t->window_len = len ? len : 1;
    return PVR_OK;
}

pvr_status pvr_transport_unexpose(pvr_transport *t)
{
    pvr_status s;
    T_ENTER(t);
    if (need_caps(t, PVR_CAP_ONE_SIDED, "unexpose")) return PVR_ENOTSUP;
    if (!t->window_len) return pvri_transport_fail(t, PVR_ESTATE, "unexpose: no window");
    s = t->ops->unexpose(t);
    t->window_len = 0;
    if (s != PVR_OK) t->failed = 1;
    return s;
}

static pvr_status check_window(pvr_transport *t, size_t off, size_t len, const char *what)
{
    if (!t->window_len) return pvri_transport_fail(t, PVR_ESTATE, "%s: no exposed window", what);
    /* Windows are the same length on every rank (expose is collective). */
    if (off > t->window_len || len > t->window_len - off)
        return pvri_transport_fail(t, PVR_ERANGE, "%s: [%zu, %zu) outside the %zu-byte window", what,
                                   off, off + len, t->window_len);
    return PVR_OK;
}

pvr_status pvr_put(pvr_transport *t, int dst, size_t off, const void *buf, size_t len)
{
    pvr_status s;
    T_ENTER(t);
    if (need_caps(t, PVR_CAP_ONE_SIDED, "put")) return PVR_ENOTSUP;
    if (check_peer(t, dst, "put")) return PVR_EINVAL;
    if ((s = check_window(t, off, len, "put"))) return s;
    if (!buf && len) return pvri_transport_fail(t, PVR_EINVAL, "put: NULL buffer");
    T_CALL(t, t->ops->put(t, dst, off, buf, len));
}

pvr_status pvr_get(pvr_transport *t, int src, size_t off, void *buf, size_t len)
{
    pvr_status s;
    T_ENTER(t);
    if (need_caps(t, PVR_CAP_ONE_SIDED, "get")) return PVR_ENOTSUP;
    if (check_peer(t, src, "get")) return PVR_EINVAL;
    if ((s = check_window(t, off, len, "get"))) return s;
    if (!buf && len) return pvri_transport_fail(t, PVR_EINVAL, "get: NULL buffer");
    T_CALL(t, t->ops->get(t, src, off, buf, len));
}

pvr_status pvr_fence(pvr_transport *t)
{
    T_ENTER(t);
    if (need_caps(t, PVR_CAP_ONE_SIDED, "fence")) return PVR_ENOTSUP;
    if (!t->window_len) return pvri_transport_fail(t, PVR_ESTATE, "fence: no exposed window");
    T_CALL(t, t->ops->fence(t));
}

pvr_status pvr_notify(pvr_transport *t, int dst, int tag)
{
    T_ENTER(t);
    if (need_caps(t, PVR_CAP_NOTIFY, "notify")) return PVR_ENOTSUP;
    if (check_peer(t, dst, "notify") || check_tag(t, tag, "notify")) return PVR_EINVAL;
    T_CALL(t, t->ops->notify(t, dst, tag));
}

pvr_status pvr_wait(pvr_transport *t, int src, int tag)
{
    T_ENTER(t);
    if (need_caps(t, PVR_CAP_NOTIFY, "wait")) return PVR_ENOTSUP;
    if (check_peer(t, src, "wait") || check_tag(t, tag, "wait")) return PVR_EINVAL;
    T_CALL(t, t->ops->wait(t, src, tag));
}

pvr_status pvr_barrier(pvr_transport *t)
{
    T_ENTER(t);
    T_CALL(t, t->ops->barrier(t));
}
