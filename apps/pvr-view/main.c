/*
 * pvr-view - an interactive viewer in the browser for a running pvr job.
 *
 * Rank 0 serves HTTP (libmicrohttpd, its own polling thread, non-blocking
 * sockets) on 127.0.0.1 by default; every rank holds its brick and renders
 * frames together (pvr_ctx_frame), one process or a job over mpi, shm or
 * zmq. The page (page.c) asks for frames with GET /render?az=..&el=..;
 * the request is suspended (MHD_suspend_connection) until the render loop
 * has a frame at least as new as the view it asked for, then answered with
 * the JPEG or PNG and the frame's view and phase timings in headers. The
 * render loop always renders the newest view asked for (older ones are
 * skipped), so however many requests come, the job renders one frame at a
 * time. A slow or vanished client holds only its own connection: MHD never
 * blocks on a socket, each response is a copy of the frame, at most
 * VIEW_MAX_CONN connections are open (each for at most VIEW_CONN_TIMEOUT
 * seconds of silence) and at most VIEW_MAX_WAITING wait for a frame.
 *
 * Endpoints (GET or HEAD; anything else 405): / the page, /info (JSON:
 * volume, size, presets, ranks), /tf?name=P (JSON: the preset's opacity
 * points and colours over the value range, for the ramp editor), /render
 * (a frame). A bad parameter is a 400 naming it, an unknown path 404, a
 * missing or wrong token 403, too many waiting requests 503; the reason is
 * the body, as text. With --bind on an address other than loopback a
 * token is required (drawn from /dev/urandom unless --token gives one) and
 * printed in the URL.
 */
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>
#include <cjson/cJSON.h>
#include <microhttpd.h>
#include "pvr/pvr.h"

#define VIEW_MAX_CONN 32
#define VIEW_MAX_WAITING 24
#define VIEW_CONN_TIMEOUT 15   /* seconds a connection may stay silent */
#define VIEW_MAX_SIDE 2048
#define VIEW_MAX_RAMP 32
#define VIEW_IDLE_MS 2000      /* heartbeat to the other ranks when nothing happens */

extern const char *const pvrv_page[];
static const char *prog = "pvr-view";

/* The command rank 0 broadcasts before each step of the loop. */
enum { CMD_IDLE = 1, CMD_FRAME = 2, CMD_QUIT = 3 };

/* A view as a request asks for it. */
typedef struct view {
    double az, el, zoom, rate;
    int w, h, png, bricks;
    pvr_shading shading;
    char tf[32];
    int nramp;                   /* opacity points given (0: the preset's) */
    double ramp[2 * VIEW_MAX_RAMP];
} view;

/* The newest frame, shared between the render loop and the HTTP thread. */
typedef struct shared {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    view want;                   /* the newest view asked for */
    uint64_t want_seq;           /* bumped by each /render */
    uint64_t frame_seq;          /* the want_seq the current frame answers */
    unsigned char *frame;        /* encoded */
    size_t frame_len;
    int frame_png;
    char frame_view[2048], frame_timing[384]; /* X-Pvr-View holds the ramp: 64 numbers at most */
    char frame_err[PVR_ERR_MAX];  /* the last frame failed: why */
    struct MHD_Connection *waiting[VIEW_MAX_WAITING];
    int nwaiting;
    int quit;
} shared;

typedef struct server {
    shared sh;
    const char *token;           /* NULL: none required */
    const char *volume_name;
    const pvr_volume *vol;       /* rank 0 keeps it for the presets */
    double range[2];
    int width, height, ranks, quality;
    const char *transport;
    view initial;
} server;

/* Per-request state kept across the handler's calls. */
typedef struct req {
    int seen;                    /* the first call (headers only) is past */
    uint64_t seq;                /* /render: the view's sequence number */
    int suspended;
} req;

static volatile sig_atomic_t got_signal;
static void on_signal(int s) { got_signal = s; }

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* --- responses ---------------------------------------------------------------- */

static enum MHD_Result reply(struct MHD_Connection *c, unsigned code, const char *type, const void *body, size_t len)
{
    struct MHD_Response *r = MHD_create_response_from_buffer(len, (void *)body, MHD_RESPMEM_MUST_COPY);
    enum MHD_Result ok;
    if (!r) return MHD_NO;
    MHD_add_response_header(r, "Content-Type", type);
    MHD_add_response_header(r, "Cache-Control", "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    ok = MHD_queue_response(c, code, r);
    MHD_destroy_response(r);
    return ok;
}

/* A 4xx/5xx with the reason as text. The reason may quote the request,
 * so it is built with %s from the caller's pieces, never as a format. */
static enum MHD_Result reply_err(struct MHD_Connection *c, unsigned code, const char *why)
{
    char body[PVR_ERR_MAX + 64];
    size_t n = strlen(why);
    if (n > sizeof body - 2) n = sizeof body - 2;
    memcpy(body, why, n);
    body[n++] = '\n';
    return reply(c, code, "text/plain; charset=utf-8", body, n);
}

/* Shows a request's text safely in a reason: printable ASCII, at most 40. */
static void shown(const char *s, char *out, size_t cap)
{
    size_t i;
    for (i = 0; s && s[i] && i + 1 < cap && i < 40; i++) out[i] = s[i] >= 32 && s[i] < 127 ? s[i] : '?';
    out[i] = '\0';
}

static enum MHD_Result bad_param(struct MHD_Connection *c, const char *name, const char *value, const char *expect)
{
    char v[48], why[256];
    shown(value, v, sizeof v);
    snprintf(why, sizeof why, "bad parameter %s='%s': expected %s", name, v, expect);
    return reply_err(c, MHD_HTTP_BAD_REQUEST, why);
}

/* --- parameters ------------------------------------------------------------------ */

static int num(const char *s, double lo, double hi, double *out)
{
    char *end;
    double v;
    if (!s || !*s) return -1;
    errno = 0;
    v = strtod(s, &end);
    if (*end || errno || !isfinite(v) || v < lo || v > hi) return -1;
    *out = v;
    return 0;
}

static int is_preset(const char *n)
{
    const char *const *p;
    for (p = pvr_tf_preset_names(); *p; p++)
        if (strcmp(*p, n) == 0) return 1;
    return 0;
}

/* Parses a /render query into v (starting from the server's initial
 * view); on a bad value replies 400 and returns -1. */
static int parse_view(struct MHD_Connection *c, const server *sv, view *v, enum MHD_Result *res)
{
    const char *s;
    double d;
    *v = sv->initial;
#define ARG(name) MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, name)
#define BAD(name, val, what) \
    do { \
        *res = bad_param(c, name, val, what); \
        return -1; \
    } while (0)
    if ((s = ARG("az"))) {
        if (num(s, -1e6, 1e6, &v->az)) BAD("az", s, "an azimuth in degrees");
    }
    if ((s = ARG("el"))) {
        if (num(s, -90, 90, &v->el)) BAD("el", s, "an elevation in degrees, -90..90");
    }
    if ((s = ARG("zoom"))) {
        if (num(s, 0.05, 20, &v->zoom)) BAD("zoom", s, "a zoom 0.05..20");
    }
    if ((s = ARG("rate"))) {
        if (num(s, 0.05, 16, &v->rate)) BAD("rate", s, "samples per voxel 0.05..16");
    }
    if ((s = ARG("w"))) {
        if (num(s, 16, VIEW_MAX_SIDE, &d) || d != floor(d)) BAD("w", s, "a width 16..2048");
        v->w = (int)d;
    }
    if ((s = ARG("h"))) {
        if (num(s, 16, VIEW_MAX_SIDE, &d) || d != floor(d)) BAD("h", s, "a height 16..2048");
        v->h = (int)d;
    }
    if ((s = ARG("shading"))) {
        if (pvr_shading_parse(s, &v->shading)) BAD("shading", s, "phong, gouraud or none");
    }
    if ((s = ARG("fmt"))) {
        if (strcmp(s, "png") == 0) v->png = 1;
        else if (strcmp(s, "jpeg") == 0 || strcmp(s, "jpg") == 0) v->png = 0;
        else BAD("fmt", s, "jpeg or png");
    }
    if ((s = ARG("bricks"))) {
        if (strcmp(s, "0") && strcmp(s, "1")) BAD("bricks", s, "0 or 1");
        v->bricks = s[0] == '1';
    }
    if ((s = ARG("tf")) && *s) {
        if (strlen(s) >= sizeof v->tf || !is_preset(s)) BAD("tf", s, "a preset name (see /info)");
        strcpy(v->tf, s);
        v->nramp = 0;
    }
    if ((s = ARG("ramp")) && *s) {
        const char *p = s;
        int n = 0;
        for (;;) {
            char *end;
            double x;
            errno = 0;
            x = strtod(p, &end);
            if (end == p || errno || !(x >= 0 && x <= 1) || n >= 2 * VIEW_MAX_RAMP)
                BAD("ramp", s, "2..32 pairs u,a with u and a in [0,1]");
            v->ramp[n++] = x;
            if (*end == '\0') break;
            if (*end != ',') BAD("ramp", s, "2..32 pairs u,a with u and a in [0,1]");
            p = end + 1;
        }
        if (n < 4 || n % 2) BAD("ramp", s, "2..32 pairs u,a with u and a in [0,1]");
        v->nramp = n / 2;
    }
#undef ARG
#undef BAD
    return 0;
}

/* --- the HTTP side ------------------------------------------------------------------ */

static int token_ok(const server *sv, struct MHD_Connection *c)
{
    const char *t;
    size_t i, n;
    unsigned char diff = 0;
    if (!sv->token) return 1;
    t = MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, "token");
    if (!t) return 0;
    n = strlen(sv->token);
    if (strlen(t) != n) return 0;
    for (i = 0; i < n; i++) diff |= (unsigned char)(t[i] ^ sv->token[i]); /* no early exit */
    return diff == 0;
}

static char *page_text(size_t *len)
{
    size_t n = 0, k;
    char *s;
    for (k = 0; pvrv_page[k]; k++) n += strlen(pvrv_page[k]);
    if (!(s = malloc(n + 1))) return NULL;
    for (n = 0, k = 0; pvrv_page[k]; k++) {
        size_t m = strlen(pvrv_page[k]);
        memcpy(s + n, pvrv_page[k], m);
        n += m;
    }
    s[n] = '\0';
    *len = n;
    return s;
}

static char *g_page;
static size_t g_page_len;

static enum MHD_Result reply_json(struct MHD_Connection *c, cJSON *j)
{
    char *txt = j ? cJSON_PrintUnformatted(j) : NULL;
    enum MHD_Result r;
    cJSON_Delete(j);
    if (!txt) return reply_err(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "out of memory");
    r = reply(c, MHD_HTTP_OK, "application/json", txt, strlen(txt));
    cJSON_free(txt);
    return r;
}

static enum MHD_Result do_info(server *sv, struct MHD_Connection *c)
{
    cJSON *j = cJSON_CreateObject(), *p = cJSON_CreateArray();
    const char *const *n;
    if (!j || !p) {
        cJSON_Delete(j);
        cJSON_Delete(p);
        return reply_err(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "out of memory");
    }
    for (n = pvr_tf_preset_names(); *n; n++) cJSON_AddItemToArray(p, cJSON_CreateString(*n));
    cJSON_AddItemToObject(j, "presets", p);
    cJSON_AddStringToObject(j, "volume", sv->volume_name);
    cJSON_AddStringToObject(j, "tf", sv->initial.tf);
    cJSON_AddNumberToObject(j, "width", sv->width);
    cJSON_AddNumberToObject(j, "height", sv->height);
    cJSON_AddNumberToObject(j, "ranks", sv->ranks);
    cJSON_AddStringToObject(j, "transport", sv->transport ? sv->transport : "none");
    cJSON_AddNumberToObject(j, "az", sv->initial.az);
    cJSON_AddNumberToObject(j, "el", sv->initial.el);
    cJSON_AddNumberToObject(j, "zoom", sv->initial.zoom);
    cJSON_AddNumberToObject(j, "range_lo", sv->range[0]);
    cJSON_AddNumberToObject(j, "range_hi", sv->range[1]);
    return reply_json(c, j);
}

/* /tf?name=P: opacity points at relative positions (clipped to the value
 * range, the ends evaluated) and colours at 33 positions. */
static enum MHD_Result do_tf(server *sv, struct MHD_Connection *c)
{
    const char *name = MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, "name");
    pvr_tf *tf = NULL;
    cJSON *j, *al, *co;
    double lo = sv->range[0], hi = sv->range[1], rgba[4], rel[2] = {0, 1};
    const double *rg;
    int i, rt;
    if (!name || !is_preset(name)) return bad_param(c, "name", name ? name : "", "a preset name (see /info)");
    if (pvr_tf_preset_for(name, sv->vol, &tf, NULL)) return reply_err(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "preset failed");
    rt = pvr_tf_relative(tf);
    rg = rt ? rel : sv->range;
    j = cJSON_CreateObject();
    al = cJSON_CreateArray();
    co = cJSON_CreateArray();
    if (!j || !al || !co) {
        pvr_tf_destroy(tf);
        cJSON_Delete(j);
        cJSON_Delete(al);
        cJSON_Delete(co);
        return reply_err(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "out of memory");
    }
    {
        double pt[2], first[2];
        pvr_tf_eval(tf, rt ? 0 : lo, rg, rgba);
        first[0] = 0;
        first[1] = rgba[3];
        cJSON_AddItemToArray(al, cJSON_CreateDoubleArray(first, 2));
        for (i = 0; i < pvr_tf_alpha_count(tf) && i < VIEW_MAX_RAMP - 2; i++) {
            double xa[2];
            pvr_tf_alpha_point(tf, i, xa);
            pt[0] = rt ? xa[0] : (xa[0] - lo) / (hi - lo);
            pt[1] = xa[1];
            if (pt[0] > 0 && pt[0] < 1) cJSON_AddItemToArray(al, cJSON_CreateDoubleArray(pt, 2));
        }
        pvr_tf_eval(tf, rt ? 1 : hi, rg, rgba);
        first[0] = 1;
        first[1] = rgba[3];
        cJSON_AddItemToArray(al, cJSON_CreateDoubleArray(first, 2));
    }
    for (i = 0; i <= 32; i++) {
        double u = i / 32.0, c4[4];
        pvr_tf_eval(tf, rt ? u : lo + u * (hi - lo), rg, rgba);
        c4[0] = u;
        c4[1] = rgba[0];
        c4[2] = rgba[1];
        c4[3] = rgba[2];
        cJSON_AddItemToArray(co, cJSON_CreateDoubleArray(c4, 4));
    }
    pvr_tf_destroy(tf);
    cJSON_AddStringToObject(j, "name", name);
    cJSON_AddItemToObject(j, "alpha", al);
    cJSON_AddItemToObject(j, "colors", co);
    return reply_json(c, j);
}

/* The current frame, with its view and timings. */
static enum MHD_Result send_frame(server *sv, struct MHD_Connection *c, int head)
{
    struct MHD_Response *r;
    enum MHD_Result ok;
    pthread_mutex_lock(&sv->sh.mu);
    if (sv->sh.frame_err[0]) {
        char why[PVR_ERR_MAX + 32];
        snprintf(why, sizeof why, "the frame failed: %s", sv->sh.frame_err);
        pthread_mutex_unlock(&sv->sh.mu);
        return reply_err(c, MHD_HTTP_INTERNAL_SERVER_ERROR, why);
    }
    r = MHD_create_response_from_buffer(head ? 0 : sv->sh.frame_len, head ? NULL : sv->sh.frame,
                                        MHD_RESPMEM_MUST_COPY);
    if (r) {
        MHD_add_response_header(r, "Content-Type", sv->sh.frame_png ? "image/png" : "image/jpeg");
        MHD_add_response_header(r, "Cache-Control", "no-store");
        MHD_add_response_header(r, "X-Pvr-View", sv->sh.frame_view);
        MHD_add_response_header(r, "X-Pvr-Timing", sv->sh.frame_timing);
    }
    pthread_mutex_unlock(&sv->sh.mu);
    if (!r) return MHD_NO;
    ok = MHD_queue_response(c, MHD_HTTP_OK, r);
    MHD_destroy_response(r);
    return ok;
}

static enum MHD_Result handler(void *cls, struct MHD_Connection *c, const char *url, const char *method,
                               const char *version, const char *upload, size_t *upload_size, void **req_cls)
{
    server *sv = cls;
    req *rq = *req_cls;
    int head = strcmp(method, MHD_HTTP_METHOD_HEAD) == 0;
    (void)version;
    (void)upload;
    if (!rq) { /* headers only: make the request's state */
        if (!(rq = calloc(1, sizeof *rq))) return MHD_NO;
        *req_cls = rq;
        return MHD_YES;
    }
    if (*upload_size) { /* a body: not ours to take */
        *upload_size = 0;
        return MHD_YES;
    }
    if (rq->suspended) { /* resumed by the render loop */
        int ready;
        pthread_mutex_lock(&sv->sh.mu);
        ready = sv->sh.frame_seq >= rq->seq || sv->sh.frame_err[0] || sv->sh.quit;
        if (!ready && sv->sh.nwaiting < VIEW_MAX_WAITING) {
            sv->sh.waiting[sv->sh.nwaiting++] = c; /* not yet: wait on */
            pthread_mutex_unlock(&sv->sh.mu);
            MHD_suspend_connection(c);
            return MHD_YES;
        }
        pthread_mutex_unlock(&sv->sh.mu);
        rq->suspended = 0;
        if (!ready) return reply_err(c, MHD_HTTP_SERVICE_UNAVAILABLE, "too many requests waiting for a frame");
        return send_frame(sv, c, head);
    }
    if (!head && strcmp(method, MHD_HTTP_METHOD_GET) != 0)
        return reply_err(c, MHD_HTTP_METHOD_NOT_ALLOWED, "only GET and HEAD");
    if (!token_ok(sv, c)) return reply_err(c, MHD_HTTP_FORBIDDEN, "missing or wrong token (use the URL pvr-view printed)");
    if (strcmp(url, "/") == 0 || strcmp(url, "/index.html") == 0)
        return reply(c, MHD_HTTP_OK, "text/html; charset=utf-8", g_page, head ? 0 : g_page_len);
    if (strcmp(url, "/info") == 0) return do_info(sv, c);
    if (strcmp(url, "/tf") == 0) return do_tf(sv, c);
    if (strcmp(url, "/render") == 0) {
        view v;
        enum MHD_Result res = MHD_NO;
        if (parse_view(c, sv, &v, &res)) return res;
        pthread_mutex_lock(&sv->sh.mu);
        if (sv->sh.quit) {
            pthread_mutex_unlock(&sv->sh.mu);
            return reply_err(c, MHD_HTTP_SERVICE_UNAVAILABLE, "the viewer is stopping");
        }
        if (sv->sh.nwaiting >= VIEW_MAX_WAITING) {
            pthread_mutex_unlock(&sv->sh.mu);
            return reply_err(c, MHD_HTTP_SERVICE_UNAVAILABLE, "too many requests waiting for a frame");
        }
        sv->sh.want = v;
        rq->seq = ++sv->sh.want_seq;
        rq->suspended = 1;
        sv->sh.waiting[sv->sh.nwaiting++] = c;
        pthread_cond_signal(&sv->sh.cv);
        pthread_mutex_unlock(&sv->sh.mu);
        MHD_suspend_connection(c);
        return MHD_YES;
    }
    {
        char u[48], why[128];
        shown(url, u, sizeof u);
        snprintf(why, sizeof why, "no such page: %s (have /, /info, /tf, /render)", u);
        return reply_err(c, MHD_HTTP_NOT_FOUND, why);
    }
}

static void completed(void *cls, struct MHD_Connection *c, void **req_cls, enum MHD_RequestTerminationCode toe)
{
    server *sv = cls;
    int i;
    (void)toe;
    /* A connection can end while listed only if MHD stops it; take it off. */
    pthread_mutex_lock(&sv->sh.mu);
    for (i = 0; i < sv->sh.nwaiting; i++)
        if (sv->sh.waiting[i] == c) sv->sh.waiting[i--] = sv->sh.waiting[--sv->sh.nwaiting];
    pthread_mutex_unlock(&sv->sh.mu);
    free(*req_cls);
    *req_cls = NULL;
}

/* Resumes every waiting connection (mu held); each answers or waits on. */
static void resume_all(shared *sh)
{
    int i;
    for (i = 0; i < sh->nwaiting; i++) MHD_resume_connection(sh->waiting[i]);
    sh->nwaiting = 0;
}

/* --- rendering (rank 0) -------------------------------------------------------------- */

/* The TF of a view: the preset for the volume, its opacity replaced by the
 * view's ramp (relative positions over the value range) when given. */
static pvr_status view_tf(const server *sv, const view *v, pvr_tf **out, pvr_err *err)
{
    pvr_tf *p = NULL, *t = NULL;
    pvr_status s;
    int i, of_diag;
    double d;
    if ((s = pvr_tf_preset_for(v->tf, sv->vol, &p, err))) return s;
    if (!v->nramp) {
        *out = p;
        return PVR_OK;
    }
    if ((s = pvr_tf_create(pvr_tf_relative(p), &t))) goto done;
    for (i = 0; i < pvr_tf_rgb_count(p) && !s; i++) {
        double q[4];
        pvr_tf_rgb_point(p, i, q);
        s = pvr_tf_add_rgb(t, q[0], q[1], q[2], q[3]);
    }
    for (i = 0; i < v->nramp && !s; i++) {
        double u = v->ramp[2 * i], x = pvr_tf_relative(p) ? u : sv->range[0] + u * (sv->range[1] - sv->range[0]);
        s = pvr_tf_add_alpha(t, x, v->ramp[2 * i + 1]);
    }
    d = pvr_tf_unit_distance(p, &of_diag);
    if (!s) s = pvr_tf_set_unit_distance(t, d, of_diag);
done:
    pvr_tf_destroy(p);
    if (s) {
        pvr_tf_destroy(t);
        return pvr_err_set(err, s, "cannot build the transfer function");
    }
    *out = t;
    return PVR_OK;
}

static int same_tf(const view *a, const view *b)
{
    return strcmp(a->tf, b->tf) == 0 && a->nramp == b->nramp &&
           memcmp(a->ramp, b->ramp, (size_t)(2 * a->nramp) * sizeof(double)) == 0;
}

static int bcast_cmd(pvr_transport *t, int p, int cmd)
{
    int32_t c = cmd;
    if (p == 1) return 0;
    return pvr_bcast(t, 0, &c, sizeof c) ? -1 : 0;
}

/* Rank 0's loop: wait for a view, render it with the job, encode it, hand
 * it to the waiting requests. Returns the exit status. */
static int serve_loop(server *sv, pvr_ctx *ctx, pvr_transport *t, int p, int threads_unused)
{
    view cur, last;
    pvr_tf *tf = NULL;
    pvr_image *img = NULL;
    int have_last = 0, rc = 0;
    double last_cmd = now_s();
    (void)threads_unused;
    memset(&last, 0, sizeof last);
    for (;;) {
        uint64_t seq;
        pvr_camera cam;
        pvr_render_params rp;
        pvr_frame_stats st;
        pvr_err err = {{0}};
        pvr_status s;
        double lo[3], hi[3], t0, t_enc;
        unsigned char *bytes = NULL;
        size_t nbytes = 0;
        pvr_write_opts wo;
        struct timespec dl;

        pthread_mutex_lock(&sv->sh.mu);
        clock_gettime(CLOCK_REALTIME, &dl);
        dl.tv_nsec += 200000000L;
        if (dl.tv_nsec >= 1000000000L) {
            dl.tv_sec++;
            dl.tv_nsec -= 1000000000L;
        }
        while (!got_signal && sv->sh.want_seq == sv->sh.frame_seq &&
               pthread_cond_timedwait(&sv->sh.cv, &sv->sh.mu, &dl) == 0) {
        }
        if (got_signal) {
            sv->sh.quit = 1;
            resume_all(&sv->sh);
            pthread_mutex_unlock(&sv->sh.mu);
            break;
        }
        if (sv->sh.want_seq == sv->sh.frame_seq) {
            pthread_mutex_unlock(&sv->sh.mu);
            if (p > 1 && now_s() - last_cmd > VIEW_IDLE_MS / 1000.0) {
                if (bcast_cmd(t, p, CMD_IDLE)) {
                    fprintf(stderr, "%s: the other ranks are gone: %s\n", prog, pvr_transport_errmsg(t));
                    rc = 1;
                    break;
                }
                last_cmd = now_s();
            }
            continue;
        }
        cur = sv->sh.want;
        seq = sv->sh.want_seq;
        pthread_mutex_unlock(&sv->sh.mu);

        t0 = now_s();
        if (!have_last || !same_tf(&cur, &last) || !tf) {
            pvr_tf_destroy(tf);
            tf = NULL;
            if ((s = view_tf(sv, &cur, &tf, &err))) goto frame_failed;
        }
        if (!img || pvr_image_width(img) != cur.w || pvr_image_height(img) != cur.h) {
            pvr_image_destroy(img);
            img = NULL;
            if ((s = pvr_image_create(cur.w, cur.h, &img))) {
                pvr_err_set(&err, s, "cannot allocate a %dx%d image", cur.w, cur.h);
                goto frame_failed;
            }
        }
        pvr_ctx_volume_box(ctx, lo, hi);
        if ((s = pvr_camera_orbit(&cam, lo, hi, cur.az, cur.el, cur.zoom, 30, 0, cur.w, cur.h))) {
            pvr_err_set(&err, s, "cannot place the camera");
            goto frame_failed;
        }
        pvr_render_params_default(&rp);
        rp.rate = cur.rate;
        rp.shading = cur.shading;
        pvr_ctx_set_show_bricks(ctx, cur.bricks); /* broadcast with the frame */
        if (bcast_cmd(t, p, CMD_FRAME)) {
            fprintf(stderr, "%s: the other ranks are gone: %s\n", prog, pvr_transport_errmsg(t));
            rc = 1;
            break;
        }
        last_cmd = now_s();
        if ((s = pvr_ctx_frame(ctx, &cam, tf, &rp, img, &st, &err))) {
            fprintf(stderr, "%s: frame: %s\n", prog, err.msg[0] ? err.msg : pvr_strerror(s));
            rc = 1; /* the job cannot go on after a failed collective */
            pthread_mutex_lock(&sv->sh.mu);
            snprintf(sv->sh.frame_err, sizeof sv->sh.frame_err, "%s", err.msg);
            sv->sh.quit = 1;
            resume_all(&sv->sh);
            pthread_mutex_unlock(&sv->sh.mu);
            break;
        }
        t_enc = now_s();
        memset(&wo, 0, sizeof wo);
        wo.quality = sv->quality;
        if ((s = pvr_image_encode(img, cur.png ? "png" : "jpeg", &wo, &bytes, &nbytes, &err))) goto frame_failed;
        t_enc = now_s() - t_enc;
        last = cur;
        have_last = 1;
        pthread_mutex_lock(&sv->sh.mu);
        free(sv->sh.frame);
        sv->sh.frame = bytes;
        sv->sh.frame_len = nbytes;
        sv->sh.frame_png = cur.png;
        sv->sh.frame_err[0] = '\0';
        sv->sh.frame_seq = seq;
        {
            /* the tf name is one of the presets (checked): no escaping needed */
            char ramp[16 * 2 * VIEW_MAX_RAMP + 8];
            size_t n = 0;
            int i;
            ramp[0] = '\0';
            for (i = 0; i < 2 * cur.nramp && n + 16 < sizeof ramp; i++)
                n += (size_t)snprintf(ramp + n, sizeof ramp - n, "%s%.4f", i ? "," : "", cur.ramp[i]);
            snprintf(sv->sh.frame_view, sizeof sv->sh.frame_view,
                     "{\"seq\":%llu,\"az\":%.3f,\"el\":%.3f,\"zoom\":%.4f,\"tf\":\"%s\",\"rate\":%g,\"shading\":\"%s\","
                     "\"w\":%d,\"h\":%d,\"fmt\":\"%s\",\"bricks\":%d,\"ramp\":[%s]}",
                     (unsigned long long)seq, cur.az, cur.el, cur.zoom, cur.tf, cur.rate, pvr_shading_name(cur.shading),
                     cur.w, cur.h, cur.png ? "png" : "jpeg", cur.bricks, ramp);
        }
        snprintf(sv->sh.frame_timing, sizeof sv->sh.frame_timing,
                 "{\"update\":%.3f,\"render\":%.3f,\"composite\":%.3f,\"gather\":%.3f,\"encode\":%.3f,\"total\":%.3f,"
                 "\"ranks\":%d,\"bytes\":%zu}",
                 1e3 * st.max_update, 1e3 * st.max_render, 1e3 * st.max_composite, 1e3 * st.max_gather, 1e3 * t_enc,
                 1e3 * (now_s() - t0), st.ranks, nbytes);
        resume_all(&sv->sh);
        pthread_mutex_unlock(&sv->sh.mu);
        continue;
    frame_failed:
        /* a bad view (not the job): say why to the requests, keep serving */
        fprintf(stderr, "%s: %s\n", prog, err.msg[0] ? err.msg : pvr_strerror(s));
        free(bytes);
        pthread_mutex_lock(&sv->sh.mu);
        snprintf(sv->sh.frame_err, sizeof sv->sh.frame_err, "%s", err.msg[0] ? err.msg : pvr_strerror(s));
        sv->sh.frame_seq = seq;
        resume_all(&sv->sh);
        pthread_mutex_unlock(&sv->sh.mu);
    }
    if (bcast_cmd(t, p, CMD_QUIT) && rc == 0 && !got_signal) rc = 1;
    pvr_tf_destroy(tf);
    pvr_image_destroy(img);
    return rc;
}

/* The other ranks: take part in each frame rank 0 starts. */
static int worker_loop(pvr_ctx *ctx, pvr_transport *t, int rank)
{
    for (;;) {
        int32_t cmd = 0;
        pvr_err err = {{0}};
        pvr_status s;
        if ((s = pvr_bcast(t, 0, &cmd, sizeof cmd))) {
            if (got_signal) return 0;
            fprintf(stderr, "%s[%d]: rank 0 is gone: %s\n", prog, rank, pvr_transport_errmsg(t));
            return 1;
        }
        if (cmd == CMD_QUIT) return 0;
        if (cmd == CMD_IDLE) continue;
        if (cmd != CMD_FRAME) {
            fprintf(stderr, "%s[%d]: bad command %d from rank 0\n", prog, rank, (int)cmd);
            return 1;
        }
        if ((s = pvr_ctx_frame(ctx, NULL, NULL, NULL, NULL, NULL, &err))) {
            fprintf(stderr, "%s[%d]: frame: %s\n", prog, rank, err.msg[0] ? err.msg : pvr_strerror(s));
            return 1;
        }
    }
}

/* --- main ---------------------------------------------------------------------------- */

static void usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-view [OPTIONS] VOLUME\n"
            "\n"
            "Serves an interactive view of VOLUME to a web browser: orbit and zoom with the\n"
            "mouse, pick a preset, edit the opacity ramp, change the rate and shading; each\n"
            "frame shows its phase timings. Rank 0 of a distributed job serves.\n"
            "\n"
            "  VOLUME               a .nrrd/.nhdr file or builtin:head | builtin:ml:N | builtin:shells:N\n"
            "  -p, --port N         TCP port (default 8080; 0: any free port, printed)\n"
            "  -b, --bind ADDR      IPv4 address to listen on (default 127.0.0.1); any other\n"
            "                       than loopback needs the token printed in the URL\n"
            "      --token T        the token to require (default: none on loopback, else random)\n"
            "  -s, --size WxH       full frame size (default 512x512); half of it while moving\n"
            "      --azimuth DEG --elevation DEG --zoom Z\n"
            "                       the view to start with (as pvr-render's; default 0 0 1)\n"
            "  -t, --tf NAME        the preset to start with (default ct-skin-bone for CT-like\n"
            "                       data, else opaque)\n"
            "  -q, --quality Q      JPEG quality 1..100 (default 85)\n"
            "  -T, --transport NAME mpi | shm | zmq (default: PVR_TRANSPORT, else one process)\n"
            "  -c, --compositor NAME serial | direct-send | binary-swap (default binary-swap)\n"
            "  -j, --threads N      worker threads per rank (default: all cores)\n"
            "      --data-root DIR  a detached NRRD header may name data files only inside DIR\n"
            "  -h, --help           this text\n"
            "\n"
            "examples:\n"
            "  pvr-view builtin:head                      then open http://127.0.0.1:8080/\n"
            "  pvr-run -n 4 -t shm -- pvr-view --transport shm data/cthead_256x256x113_uint16.nhdr\n");
}

static int fail(const char *what, const char *arg)
{
    char a[48];
    shown(arg, a, sizeof a);
    fprintf(stderr, "%s: %s '%s' (see --help)\n", prog, what, a);
    return 2;
}

static int random_token(char *out, size_t cap)
{
    unsigned char b[16];
    int fd = open("/dev/urandom", O_RDONLY | O_CLOEXEC), i;
    if (fd < 0 || read(fd, b, sizeof b) != (ssize_t)sizeof b) {
        if (fd >= 0) close(fd);
        return -1;
    }
    close(fd);
    if (cap < 33) return -1;
    for (i = 0; i < 16; i++) snprintf(out + 2 * i, 3, "%02x", b[i]);
    return 0;
}

int main(int argc, char **argv)
{
    static const struct option lo[] = {
        {"port", required_argument, 0, 'p'},     {"bind", required_argument, 0, 'b'},
        {"token", required_argument, 0, 'k'},    {"size", required_argument, 0, 's'},
        {"tf", required_argument, 0, 't'},       {"quality", required_argument, 0, 'q'},
        {"transport", required_argument, 0, 'T'}, {"compositor", required_argument, 0, 'c'},
        {"threads", required_argument, 0, 'j'},  {"data-root", required_argument, 0, 'R'},
        {"azimuth", required_argument, 0, 'A'},  {"elevation", required_argument, 0, 'E'},
        {"zoom", required_argument, 0, 'Z'},     {"help", no_argument, 0, 'h'},
        {0, 0, 0, 0}};
    const char *bind_addr = "127.0.0.1", *token = NULL, *transport = getenv("PVR_TRANSPORT"), *compositor = "binary-swap",
               *tfname = NULL, *data_root = NULL;
    char tokbuf[40];
    int port = 8080, threads = 0, rank = 0, p = 1, rc = 1, o;
    double az0 = 0, el0 = 0, zoom0 = 1;
    struct sockaddr_in sa;
    server sv;
    pvr_transport *t = NULL;
    pvr_ctx *ctx = NULL;
    pvr_volume *vol = NULL;
    struct MHD_Daemon *d = NULL;
    pvr_err err = {{0}};
    pvr_status s;

    memset(&sv, 0, sizeof sv);
    sv.width = sv.height = 512;
    sv.quality = 85;
    if (transport && !*transport) transport = NULL;
    opterr = 0;
    while ((o = getopt_long(argc, argv, ":p:b:s:t:q:T:c:j:h", lo, NULL)) != -1) {
        double v;
        char *end;
        switch (o) {
        case 'p':
            if (num(optarg, 0, 65535, &v) || v != floor(v)) return fail("--port: expected 0..65535, got", optarg);
            port = (int)v;
            break;
        case 'b': bind_addr = optarg; break;
        case 'k':
            if (strlen(optarg) < 8 || strlen(optarg) > 128 || strspn(optarg, "0123456789abcdefABCDEF-_") != strlen(optarg))
                return fail("--token: expected 8..128 characters of [0-9a-fA-F-_], got", optarg);
            token = optarg;
            break;
        case 's': {
            long a, b;
            errno = 0;
            a = strtol(optarg, &end, 10);
            if (end == optarg || (*end != 'x' && *end != 'X')) return fail("--size: expected WxH, got", optarg);
            b = strtol(end + 1, &end, 10);
            if (*end || errno || a < 32 || b < 32 || a > VIEW_MAX_SIDE || b > VIEW_MAX_SIDE)
                return fail("--size: expected WxH with 32 <= W, H <= 2048, got", optarg);
            sv.width = (int)a;
            sv.height = (int)b;
            break;
        }
        case 't':
            if (!is_preset(optarg)) return fail("--tf: not a preset (see pvr-render --help), got", optarg);
            tfname = optarg;
            break;
        case 'q':
            if (num(optarg, 1, 100, &v) || v != floor(v)) return fail("--quality: expected 1..100, got", optarg);
            sv.quality = (int)v;
            break;
        case 'T':
            if (strcmp(optarg, "mpi") && strcmp(optarg, "shm") && strcmp(optarg, "zmq"))
                return fail("--transport: expected mpi, shm or zmq, got", optarg);
            transport = optarg;
            break;
        case 'c':
            if (!pvr_compositor_available(optarg)) return fail("--compositor: not available:", optarg);
            compositor = optarg;
            break;
        case 'j':
            if (num(optarg, 1, 1024, &v) || v != floor(v)) return fail("--threads: expected 1..1024, got", optarg);
            threads = (int)v;
            break;
        case 'R': data_root = optarg; break;
        case 'A':
            if (num(optarg, -1e6, 1e6, &az0)) return fail("--azimuth: expected degrees, got", optarg);
            break;
        case 'E':
            if (num(optarg, -90, 90, &el0)) return fail("--elevation: expected degrees in [-90, 90], got", optarg);
            break;
        case 'Z':
            if (num(optarg, 0.05, 20, &zoom0)) return fail("--zoom: expected 0.05..20, got", optarg);
            break;
        case 'h': usage(stdout); return 0;
        case ':': return fail("this option needs a value:", argv[optind - 1]);
        default: return fail("unknown option", argv[optind - 1]);
        }
    }
    if (optind != argc - 1) {
        fprintf(stderr, "%s: one VOLUME expected\n", prog);
        usage(stderr);
        return 2;
    }
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)port);
    if (inet_pton(AF_INET, bind_addr, &sa.sin_addr) != 1) return fail("--bind: not an IPv4 address:", bind_addr);
    if (!token && (ntohl(sa.sin_addr.s_addr) >> 24) != 127) {
        if (random_token(tokbuf, sizeof tokbuf)) {
            fprintf(stderr, "%s: cannot draw a token from /dev/urandom\n", prog);
            return 1;
        }
        token = tokbuf;
    }
    sv.token = token;
    sv.volume_name = argv[optind];
    sv.transport = transport;

    signal(SIGPIPE, SIG_IGN);
    {
        struct sigaction act;
        memset(&act, 0, sizeof act);
        act.sa_handler = on_signal;
        sigemptyset(&act.sa_mask);
        sigaction(SIGINT, &act, NULL);
        sigaction(SIGTERM, &act, NULL);
        sigaction(SIGHUP, &act, NULL);
    }
    if (transport) {
        if ((s = pvr_transport_open(transport, NULL, &t, &err))) {
            fprintf(stderr, "%s: --transport %s: %s\n", prog, transport, err.msg[0] ? err.msg : pvr_strerror(s));
            return 1;
        }
        rank = pvr_transport_rank(t);
        p = pvr_transport_size(t);
    }
    sv.ranks = p;
    if ((s = pvr_ctx_create(t, compositor, &ctx, &err))) {
        fprintf(stderr, "%s: %s\n", prog, err.msg);
        goto out;
    }
    pvr_ctx_set_threads(ctx, threads);
    if (rank == 0) {
        pvr_read_opts ro = {data_root, 0};
        if ((s = pvr_volume_open_opts(sv.volume_name, &ro, &vol, &err))) {
            fprintf(stderr, "%s: %s\n", prog, err.msg[0] ? err.msg : pvr_strerror(s));
            if (p > 1) pvr_ctx_abort(ctx, &err);
            goto out;
        }
        pvr_volume_range(vol, sv.range);
        sv.vol = vol;
    }
    if ((s = pvr_ctx_distribute(ctx, vol, NULL, &err))) {
        fprintf(stderr, "%s[%d]: %s\n", prog, rank, err.msg);
        goto out;
    }
    if (rank != 0) {
        rc = worker_loop(ctx, t, rank);
        goto out;
    }
    /* rank 0: the first view, the page, the server */
    sv.initial.az = az0;
    sv.initial.el = el0;
    sv.initial.zoom = zoom0;
    sv.initial.rate = 1;
    sv.initial.shading = PVR_SHADE_PHONG;
    sv.initial.w = sv.width;
    sv.initial.h = sv.height;
    if (!tfname) {
        /* CT-like (a value range wider than 8 bits): skin over bone */
        tfname = pvr_volume_type(vol) != PVR_UINT8 && pvr_volume_type(vol) != PVR_FLOAT32 ? "ct-skin-bone" : "opaque";
    }
    strcpy(sv.initial.tf, tfname);
    {
        pvr_tf *probe = NULL;
        if ((s = pvr_tf_preset_for(tfname, vol, &probe, &err))) {
            fprintf(stderr, "%s: --tf %s: %s\n", prog, tfname, err.msg);
            bcast_cmd(t, p, CMD_QUIT);
            goto out;
        }
        pvr_tf_destroy(probe);
    }
    if (!(g_page = page_text(&g_page_len))) {
        fprintf(stderr, "%s: out of memory\n", prog);
        bcast_cmd(t, p, CMD_QUIT);
        goto out;
    }
    pthread_mutex_init(&sv.sh.mu, NULL);
    pthread_cond_init(&sv.sh.cv, NULL);
    d = MHD_start_daemon(MHD_USE_AUTO_INTERNAL_THREAD | MHD_ALLOW_SUSPEND_RESUME, (uint16_t)port, NULL, NULL, handler,
                         &sv, MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&sa, MHD_OPTION_CONNECTION_LIMIT,
                         (unsigned)VIEW_MAX_CONN, MHD_OPTION_PER_IP_CONNECTION_LIMIT, (unsigned)VIEW_MAX_CONN,
                         MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)VIEW_CONN_TIMEOUT,
                         MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)65536, MHD_OPTION_NOTIFY_COMPLETED, completed, &sv,
                         MHD_OPTION_END);
    if (!d) {
        fprintf(stderr, "%s: cannot listen on %s port %d: %s\n", prog, bind_addr, port, strerror(errno));
        bcast_cmd(t, p, CMD_QUIT);
        goto out;
    }
    {
        const union MHD_DaemonInfo *di = MHD_get_daemon_info(d, MHD_DAEMON_INFO_BIND_PORT);
        int bound = di ? (int)di->port : port;
        printf("%s: %s on %d rank%s (%s): http://%s:%d/%s%s\n", prog, sv.volume_name, p, p > 1 ? "s" : "",
               transport ? transport : "one process", bind_addr, bound, token ? "?token=" : "", token ? token : "");
        fflush(stdout);
    }
    rc = serve_loop(&sv, ctx, t, p, threads);
    /* stop serving: waiting requests were told, now close */
    pthread_mutex_lock(&sv.sh.mu);
    sv.sh.quit = 1;
    resume_all(&sv.sh);
    pthread_mutex_unlock(&sv.sh.mu);
    MHD_stop_daemon(d);
    d = NULL;
    free(sv.sh.frame);
out:
    if (d) MHD_stop_daemon(d);
    free(g_page);
    pvr_volume_destroy(vol);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(t);
    return rc;
}
