/*
 * test_auth.c - handshake authentication of the zmq backend: PLAIN with a
 * password derived from the job token, on whenever the job has a token.
 *
 *   default      the mechanism a handle gets: PLAIN with a token, CURVE with
 *                PVR_ZMQ_CURVE=1, NULL without a token; the password is the
 *                documented BLAKE2b hash of the token (computed here with
 *                libsodium, not with the library)
 *   intruders    rank 0 in the test, rank 1 real: a NULL DEALER, a PLAIN
 *                DEALER with another token's password and one with the
 *                right password but another user name each send a frame
 *                that is valid in every other respect: refused (counted,
 *                with the reason) and nothing reaches the frame checks; the
 *                right credentials (the control) do reach them; the real
 *                message still arrives
 *   busy_rank    a rank that computes without calling the transport still
 *                completes a handshake (its ZAP handler is a thread of its
 *                own): a client with the job's credentials gets
 *                HANDSHAKE_SUCCEEDED while the rank sits in read()
 *   late_start   three ranks that start up to 3 s apart open and talk
 *   one_sided    a token on one rank only (PLAIN against NULL), and an old
 *                rank without handshake authentication (a NULL ROUTER and a
 *                NULL DEALER speaking protocol version 1, as pvr before
 *                version 2 did): open fails naming the mechanism mismatch
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>
#include <sodium.h>
#include <zmq.h>
#include "support/launch.h"
#include "zmq_util.h"
#include "../../transports/zmq/zmq_internal.h"

#define OTHER_TOKEN "ffeeddccbbaa99887766554433221100"
#define WAIT_MS 30000 /* bound on waits for an event */

static pvr_status open1(const char *token, pvr_transport **t, pvr_err *err)
{
    pvr_transport_config cfg;
    pvr_transport_config_default(&cfg);
    cfg.rank = 0;
    cfg.size = 1;
    cfg.job = "auth-default";
    cfg.token = token;
    cfg.timeout_ms = 5000;
    return pvr_transport_open("zmq", &cfg, t, err);
}

Test(zmq_auth, default)
{
    pvr_transport *t = NULL;
    pvr_err err;
    uint8_t tok[16];
    unsigned char in[16 + 18], h[32];
    char want[65], got[65];
    unsetenv("PVR_TOKEN");
    unsetenv("PVR_ZMQ_CURVE");
    cr_assert_eq(open1(ZT_TOKEN, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_str_eq(pvri_zmq_security(t), "PLAIN");
    pvr_transport_close(t);
    cr_assert_eq(open1("", &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_str_eq(pvri_zmq_security(t), "NULL");
    pvr_transport_close(t);
    setenv("PVR_ZMQ_CURVE", "1", 1);
    cr_assert_eq(open1(ZT_TOKEN, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_str_eq(pvri_zmq_security(t), "CURVE");
    pvr_transport_close(t);
    setenv("PVR_ZMQ_CURVE", "0", 1);
    cr_assert_eq(open1(ZT_TOKEN, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_str_eq(pvri_zmq_security(t), "PLAIN");
    pvr_transport_close(t);
    unsetenv("PVR_ZMQ_CURVE");

    /* the password: hex(BLAKE2b-256(token bytes || "pvr-plain-password")) */
    cr_assert_eq(pvri_zmq_parse_token(ZT_TOKEN, tok), 0);
    cr_assert(sodium_init() >= 0);
    memcpy(in, tok, 16);
    memcpy(in + 16, "pvr-plain-password", 18);
    crypto_generichash(h, sizeof h, in, sizeof in, NULL, 0);
    sodium_bin2hex(want, sizeof want, h, sizeof h);
    cr_assert_eq(pvri_zmq_plain_password(tok, got), 0);
    cr_expect_str_eq(got, want);
    /* not the token itself, and another token gives another password */
    cr_expect(strstr(got, ZT_TOKEN) == NULL);
    cr_assert_eq(pvri_zmq_parse_token(OTHER_TOKEN, tok), 0);
    cr_assert_eq(pvri_zmq_plain_password(tok, want), 0);
    cr_expect_str_neq(got, want);
}

/* ---- intruders ------------------------------------------------------------ */

struct r1_args {
    const char *eps, *job;
};

static int real_rank1(void *p)
{
    struct r1_args *a = p;
    pvr_transport *t = NULL;
    pvr_err err;
    int go = 0;
    size_t len;
    if (zt_open(1, 2, a->eps, a->job, NULL, 60000, &t, &err)) return 10;
    if (strcmp(pvri_zmq_security(t), "PLAIN") != 0) return 14;
    if (pvr_recv(t, 0, 1, &go, sizeof go, &len) || go != 42) return 11;
    if (pvr_send(t, 0, 2, "the real one", 12)) return 12;
    if (pvr_recv(t, 0, 3, &go, sizeof go, &len)) return 13;
    pvr_transport_close(t);
    return 0;
}

enum { IN_NULL, IN_WRONG_PASSWORD, IN_WRONG_USER, IN_RIGHT };

static void *intruder(void *ctx, int kind, const char *url)
{
    void *s = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 0;
    uint8_t tok[16];
    char pass[65];
    const char *user = kind == IN_WRONG_USER ? "root" : PVRI_ZMQ_PLAIN_USER;
    cr_assert_not_null(s);
    zmq_setsockopt(s, ZMQ_LINGER, &linger, sizeof linger);
    if (kind != IN_NULL) {
        cr_assert_eq(pvri_zmq_parse_token(kind == IN_WRONG_PASSWORD ? OTHER_TOKEN : ZT_TOKEN, tok), 0);
        cr_assert_eq(pvri_zmq_plain_password(tok, pass), 0);
        cr_assert_eq(zmq_setsockopt(s, ZMQ_PLAIN_USERNAME, user, strlen(user)), 0);
        cr_assert_eq(zmq_setsockopt(s, ZMQ_PLAIN_PASSWORD, pass, 64), 0);
    }
    cr_assert_eq(zmq_connect(s, url), 0);
    return s;
}

/* A frame that is right in every field: rank 1, tag 2, sequence 1. */
static void send_valid_frame(void *sock, const char *job)
{
    pvri_zmq_hdr h;
    unsigned char hb[PVRI_ZMQ_HDR_SIZE];
    memset(&h, 0, sizeof h);
    h.magic = PVRI_ZMQ_MAGIC;
    h.version = PVRI_ZMQ_VERSION;
    h.kind = PVRI_ZMQ_K_DATA;
    h.job = pvri_zmq_job_hash(job);
    cr_assert_eq(pvri_zmq_parse_token(ZT_TOKEN, h.token), 0);
    h.src = 1;
    h.dst = 0;
    h.tag = 2;
    h.seq = 1;
    h.len = h.aux = 5;
    pvri_zmq_hdr_pack(&h, hb);
    cr_assert_eq(zmq_send(sock, hb, sizeof hb, ZMQ_SNDMORE), (int)sizeof hb);
    cr_assert_eq(zmq_send(sock, "FORGE", 5, 0), 5);
}

Test(zmq_auth, intruders, .timeout = 200)
{
    static const char *const names[] = {"NULL DEALER", "another token's password", "another user name",
                                        "the job's credentials (control)"};
    static const char *const why[] = {NULL, "wrong password", "wrong user name", NULL};
    char eps[256], job[128], url[64], buf[32];
    struct r1_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    void *ctx;
    size_t len = 0;
    int go = 42;
    pid_t pid;

    zt_endpoints(2, eps, sizeof eps);
    zt_job(job, sizeof job, "auth-intr");
    a.eps = eps;
    a.job = job;
    pid = zt_spawn(real_rank1, &a);
    cr_assert_eq(zt_open(0, 2, eps, job, NULL, 60000, &t, &err), PVR_OK, "%s", err.msg);
    cr_assert_str_eq(pvri_zmq_security(t), "PLAIN");
    cr_assert_eq(pvri_zmq_refused(t), 0, "refused at open: %s", pvri_zmq_last_refused(t));
    snprintf(url, sizeof url, "tcp://%.*s", (int)(strchr(eps, ',') - eps), eps);
    ctx = zmq_ctx_new();
    for (int kind = IN_NULL; kind <= IN_RIGHT; kind++) {
        uint64_t d0 = pvri_zmq_dropped(t), r0 = pvri_zmq_refused(t);
        void *s = intruder(ctx, kind, url);
        double end = zt_now_ms() + WAIT_MS;
        send_valid_frame(s, job);
        if (kind == IN_RIGHT) {
            while (pvri_zmq_dropped(t) == d0 && zt_now_ms() < end) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
            cr_expect_eq(pvri_zmq_dropped(t), d0 + 1, "%s: frame did not reach the frame checks", names[kind]);
            cr_expect(strstr(pvri_zmq_last_drop(t), "already has another connection") != NULL, "%s: %s",
                      names[kind], pvri_zmq_last_drop(t));
            cr_expect_eq(pvri_zmq_refused(t), r0, "%s: refused: %s", names[kind], pvri_zmq_last_refused(t));
        } else {
            while (pvri_zmq_refused(t) == r0 && zt_now_ms() < end) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
            cr_expect_gt(pvri_zmq_refused(t), r0, "%s: connection not refused", names[kind]);
            /* it retries; none of its frames may reach the frame layer */
            for (int i = 0; i < 6; i++) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
            cr_expect_eq(pvri_zmq_dropped(t), d0, "%s: a frame reached the frame checks: %s", names[kind],
                         pvri_zmq_last_drop(t));
            if (why[kind])
                cr_expect(strstr(pvri_zmq_last_refused(t), why[kind]) && strstr(pvri_zmq_last_refused(t), "ZAP"),
                          "%s: %s", names[kind], pvri_zmq_last_refused(t));
            cr_log_info("%s: %s", names[kind], pvri_zmq_last_refused(t));
        }
        zmq_close(s);
    }
    zmq_ctx_term(ctx);

    cr_assert_eq(pvr_send(t, 1, 1, &go, sizeof go), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_assert_eq(pvr_recv(t, 1, 2, buf, sizeof buf, &len), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_expect(len == 12 && memcmp(buf, "the real one", 12) == 0, "the intruder's frame got in");
    cr_assert_eq(pvr_send(t, 1, 3, &go, sizeof go), PVR_OK);
    pvr_transport_close(t);
    cr_expect_eq(zt_wait(pid, 60000), 0, "rank 1 failed");
}

/* ---- a busy rank still completes handshakes --------------------------------- */

struct busy_args {
    const char *eps, *job;
    int ready_wr, go_rd;
};

static int busy_rank(void *p)
{
    struct busy_args *a = p;
    pvr_transport *t = NULL;
    pvr_err err;
    char c = 'R';
    int rank = a->ready_wr >= 0 ? 0 : 1;
    if (zt_open(rank, 2, a->eps, a->job, NULL, 60000, &t, &err)) return 10;
    if (rank == 0) {
        /* "render": no transport call until the test says so */
        if (write(a->ready_wr, &c, 1) != 1 || read(a->go_rd, &c, 1) != 1) return 11;
    }
    if (pvr_barrier(t)) return 12;
    pvr_transport_close(t);
    return 0;
}

Test(zmq_auth, busy_rank, .timeout = 200)
{
    char eps[256], job[128], url[64], mon_url[64];
    struct busy_args a0, a1;
    int ready[2], go[2], linger = 0, ev = 0;
    uint8_t tok[16];
    char pass[65], c;
    void *ctx, *s, *mon;
    double end;
    pid_t p0, p1;
    zt_endpoints(2, eps, sizeof eps);
    zt_job(job, sizeof job, "auth-busy");
    cr_assert(pipe(ready) == 0 && pipe(go) == 0);
    a0.eps = a1.eps = eps;
    a0.job = a1.job = job;
    a0.ready_wr = ready[1];
    a0.go_rd = go[0];
    a1.ready_wr = a1.go_rd = -1;
    p0 = zt_spawn(busy_rank, &a0);
    p1 = zt_spawn(busy_rank, &a1);
    close(ready[1]);
    close(go[0]);
    cr_assert_eq(read(ready[0], &c, 1), 1, "rank 0 did not open");

    /* rank 0 now sits in read(): a member connects and must get through */
    ctx = zmq_ctx_new();
    s = zmq_socket(ctx, ZMQ_DEALER);
    zmq_setsockopt(s, ZMQ_LINGER, &linger, sizeof linger);
    cr_assert_eq(pvri_zmq_parse_token(ZT_TOKEN, tok), 0);
    cr_assert_eq(pvri_zmq_plain_password(tok, pass), 0);
    zmq_setsockopt(s, ZMQ_PLAIN_USERNAME, PVRI_ZMQ_PLAIN_USER, strlen(PVRI_ZMQ_PLAIN_USER));
    zmq_setsockopt(s, ZMQ_PLAIN_PASSWORD, pass, 64);
    snprintf(mon_url, sizeof mon_url, "inproc://auth-busy-mon");
    cr_assert_eq(zmq_socket_monitor(s, mon_url, ZMQ_EVENT_HANDSHAKE_SUCCEEDED | ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL |
                                                    ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL |
                                                    ZMQ_EVENT_HANDSHAKE_FAILED_AUTH),
                 0);
    mon = zmq_socket(ctx, ZMQ_PAIR);
    zmq_setsockopt(mon, ZMQ_LINGER, &linger, sizeof linger);
    cr_assert_eq(zmq_connect(mon, mon_url), 0);
    snprintf(url, sizeof url, "tcp://%.*s", (int)(strchr(eps, ',') - eps), eps);
    cr_assert_eq(zmq_connect(s, url), 0);
    end = zt_now_ms() + WAIT_MS;
    while (!ev && zt_now_ms() < end) {
        zmq_pollitem_t it = {mon, 0, ZMQ_POLLIN, 0};
        zmq_msg_t m;
        int more;
        uint16_t id = 0;
        if (zmq_poll(&it, 1, 100) <= 0) continue;
        zmq_msg_init(&m);
        zmq_msg_recv(&m, mon, 0);
        if (zmq_msg_size(&m) >= 2) memcpy(&id, zmq_msg_data(&m), 2);
        more = zmq_msg_more(&m);
        zmq_msg_close(&m);
        while (more) {
            zmq_msg_init(&m);
            zmq_msg_recv(&m, mon, 0);
            more = zmq_msg_more(&m);
            zmq_msg_close(&m);
        }
        ev = id;
    }
    cr_expect_eq(ev, ZMQ_EVENT_HANDSHAKE_SUCCEEDED, "handshake with a busy rank: event 0x%x (0: none within %d ms)",
                 ev, WAIT_MS);
    zmq_socket_monitor(s, NULL, 0);
    zmq_close(mon);
    zmq_close(s);
    zmq_ctx_term(ctx);

    cr_assert_eq(write(go[1], "G", 1), 1);
    cr_expect_eq(zt_wait(p0, 60000), 0, "rank 0 failed");
    cr_expect_eq(zt_wait(p1, 60000), 0, "rank 1 failed");
    close(go[1]);
    close(ready[0]);
}

/* ---- ranks that start at different times ------------------------------------- */

static int ring_rank(pvr_transport *t, void *arg)
{
    int me = pvr_transport_rank(t), n = pvr_transport_size(t), got = -1;
    size_t len;
    (void)arg;
    if (strcmp(pvri_zmq_security(t), "PLAIN") != 0) return 20;
    if (pvr_sendrecv(t, (me + 1) % n, 1, &me, sizeof me, (me + n - 1) % n, 1, &got, sizeof got, &len)) return 21;
    if (got != (me + n - 1) % n) return 22;
    if (pvri_zmq_refused(t)) {
        fprintf(stderr, "rank %d: refused: %s\n", me, pvri_zmq_last_refused(t));
        return 23;
    }
    return pvr_barrier(t) ? 24 : 0;
}

Test(zmq_auth, late_start, .timeout = 200)
{
    int rc[3], delay[3] = {3000, 0, 1500};
    zt_run(3, ring_rank, NULL, 60000, delay, 150000, rc);
    for (int r = 0; r < 3; r++) cr_expect_eq(rc[r], 0, "rank %d exited %d", r, rc[r]);
}

/* ---- a mechanism on one side only -------------------------------------------- */

/* Rank 1 in a child: a real rank with the given token (or none), whose list
 * points rank 0 at a port nobody listens on, so it waits in its open and
 * only rank 0's DEALER meets rank 1's ROUTER (killed afterwards). */
struct side_args {
    const char *eps, *job, *token;
};

static int side_rank1(void *p)
{
    struct side_args *a = p;
    pvr_transport *t = NULL;
    pvr_err err;
    return zt_open(1, 2, a->eps, a->job, a->token, 120000, &t, &err) == PVR_OK ? 30 : 0;
}

/* An old rank 1 (protocol version 1, no handshake authentication): a NULL
 * ROUTER on its endpoint and a NULL DEALER to rank 0 that says HELLO as
 * version 1 did; it stays until killed. */
static int old_rank1(void *p)
{
    struct side_args *a = p;
    char url0[64], url1[64];
    void *ctx = zmq_ctx_new(), *r = zmq_socket(ctx, ZMQ_ROUTER), *d = zmq_socket(ctx, ZMQ_DEALER);
    unsigned char hb[PVRI_ZMQ_HDR_SIZE];
    pvri_zmq_hdr h;
    const char *comma = strchr(a->eps, ',');
    snprintf(url0, sizeof url0, "tcp://%.*s", (int)(comma - a->eps), a->eps);
    snprintf(url1, sizeof url1, "tcp://%s", comma + 1);
    if (zmq_bind(r, url1) != 0 || zmq_connect(d, url0) != 0) return 40;
    memset(&h, 0, sizeof h);
    h.magic = PVRI_ZMQ_MAGIC;
    h.version = 1;
    h.kind = PVRI_ZMQ_K_HELLO;
    h.job = pvri_zmq_job_hash(a->job);
    pvri_zmq_parse_token(ZT_TOKEN, h.token);
    h.src = 1;
    h.seq = 1;
    pvri_zmq_hdr_pack(&h, hb);
    zmq_send(d, hb, sizeof hb, ZMQ_SNDMORE);
    zmq_send(d, "", 0, 0);
    for (;;) pause();
}

struct side_case { /* arrays: Criterion copies parameters into another process */
    char name[40];
    char token0[40], token1[40]; /* "" = no token */
    int old;
    char needle[80];
};

ParameterizedTestParameters(zmq_auth, one_sided)
{
    static struct side_case cases[] = {
        {"token on rank 0 only", ZT_TOKEN, "", 0, "this rank authenticates with PLAIN"},
        {"token on rank 1 only", "", ZT_TOKEN, 0, "this rank has no job token"},
        {"an old rank 1", ZT_TOKEN, "", 1, "older pvr without handshake authentication"},
    };
    return cr_make_param_array(struct side_case, cases, sizeof cases / sizeof *cases);
}

ParameterizedTest(struct side_case *c, zmq_auth, one_sided, .timeout = 150)
{
    char eps[256], eps1[256], job[128];
    struct side_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_status s;
    pid_t pid;
    unsetenv("PVR_ZMQ_CURVE");
    unsetenv("PVR_TOKEN");
    zt_endpoints(2, eps, sizeof eps);
    snprintf(eps1, sizeof eps1, "127.0.0.1:%d%s", pvrt_free_port(), strchr(eps, ','));
    zt_job(job, sizeof job, "auth-side");
    a.eps = c->old ? eps : eps1;
    a.job = job;
    a.token = c->token1;
    pid = zt_spawn(c->old ? old_rank1 : side_rank1, &a);
    s = zt_open(0, 2, eps, job, c->token0, 60000, &t, &err);
    cr_expect_eq(s, PVR_ETRANSPORT, "%s: got %s: %s", c->name, pvr_status_name(s), err.msg);
    cr_expect(strstr(err.msg, "security mechanism mismatch") && strstr(err.msg, c->needle), "%s: message: %s",
              c->name, err.msg);
    kill(pid, SIGKILL);
    cr_expect_eq(zt_wait(pid, 30000), 128 + SIGKILL, "%s: rank 1 ended on its own", c->name);
}
