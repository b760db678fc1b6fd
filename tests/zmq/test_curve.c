/*
 * test_curve.c - CURVE encryption of the zmq backend (PVR_ZMQ_CURVE=1).
 *
 *   keys        the derived key pairs are real Curve25519 pairs (libzmq's
 *               own zmq_curve_public agrees), differ per token, ignore hex
 *               case
 *   config      PVR_ZMQ_CURVE other than 0/1, or CURVE without a token,
 *               fail open with PVR_EINVAL naming the variable
 *   pvr_run     conform (every case) on 2 and 3 ranks and zmq_nsping on 2,
 *               through pvr-run with PVR_ZMQ_CURVE=1 in the environment;
 *               a bad value shows the variable does reach the ranks;
 *               conform's kill case: the survivors still report the loss
 *   clean_job   3 ranks in-process: ring, put/fence/get, barrier with
 *               CURVE on, nothing dropped or refused
 *   intruders   a plaintext DEALER, a CURVE DEALER with the keys of another
 *               token, and one with the right server key but a client key
 *               of its own each send a frame that is valid in every other
 *               respect: the rank refuses the connection (counted) and no
 *               frame reaches the frame checks; a CURVE DEALER with the
 *               right keys (the control) does reach them; the real peer's
 *               message still arrives intact
 *   mixed       CURVE on one rank only: both opens time out with a message
 *               naming the refused handshake
 *   wire        tcpdump on lo while 2 ranks exchange a 64-byte marker: the
 *               marker and the token bytes appear in a plaintext capture
 *               (the control) and in no CURVE capture; skipped with the
 *               reason when tcpdump cannot capture
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zmq.h>
#include "support/launch.h"
#include "zmq_util.h"
#include "../../transports/zmq/zmq_internal.h"

#define OTHER_TOKEN "ffeeddccbbaa99887766554433221100"
#define REAL_LEN 100000

static void z85(const uint8_t key[32], char out[41]) { cr_assert_not_null(zmq_z85_encode(out, key, 32)); }

Test(zmq_curve, keys)
{
    uint8_t tok[16], tok2[16];
    pvri_zmq_curve_keys k, k2, kup;
    char sec[41], pub[41], want[41];
    cr_assert(zmq_has("curve"), "libzmq without CURVE");
    cr_assert_eq(pvri_zmq_parse_token(ZT_TOKEN, tok), 0);
    cr_assert_eq(pvri_zmq_curve_derive(tok, &k), 0);
    /* libzmq derives the public key from the secret on its own */
    z85(k.server_secret, sec);
    cr_assert_eq(zmq_curve_public(want, sec), 0);
    z85(k.server_public, pub);
    cr_expect_str_eq(pub, want, "server public key is not the secret's");
    z85(k.client_secret, sec);
    cr_assert_eq(zmq_curve_public(want, sec), 0);
    z85(k.client_public, pub);
    cr_expect_str_eq(pub, want, "client public key is not the secret's");
    cr_expect(memcmp(k.server_secret, k.client_secret, 32) != 0, "server and client share a key");
    /* another token, other keys; the same token in upper case, the same keys */
    cr_assert_eq(pvri_zmq_parse_token(OTHER_TOKEN, tok2), 0);
    cr_assert_eq(pvri_zmq_curve_derive(tok2, &k2), 0);
    cr_expect(memcmp(k.server_secret, k2.server_secret, 32) != 0);
    cr_expect(memcmp(k.client_secret, k2.client_secret, 32) != 0);
    cr_assert_eq(pvri_zmq_parse_token("00112233445566778899AABBCCDDEEFF", tok2), 0);
    cr_assert_eq(pvri_zmq_curve_derive(tok2, &kup), 0);
    cr_expect(memcmp(&k, &kup, sizeof k) == 0, "hex case changes the keys");
}

static pvr_status open_cfg(int rank, int size, const char *eps, const char *token, int timeout_ms,
                           pvr_transport **t, pvr_err *err)
{
    pvr_transport_config cfg;
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = size;
    cfg.endpoints = eps;
    cfg.job = "curve-config";
    cfg.token = token;
    cfg.timeout_ms = timeout_ms;
    return pvr_transport_open("zmq", &cfg, t, err);
}

Test(zmq_curve, config)
{
    char eps[256];
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_status s;
    unsetenv("PVR_TOKEN");
    zt_endpoints(2, eps, sizeof eps);

    setenv("PVR_ZMQ_CURVE", "yes", 1);
    s = open_cfg(0, 2, eps, ZT_TOKEN, 2000, &t, &err);
    cr_expect_eq(s, PVR_EINVAL, "got %s", pvr_status_name(s));
    cr_expect_null(t);
    cr_expect(strstr(err.msg, "PVR_ZMQ_CURVE must be 0 or 1") != NULL, "message: %s", err.msg);

    setenv("PVR_ZMQ_CURVE", "1", 1);
    for (int size = 1; size <= 2; size++) {
        s = open_cfg(0, size, size == 1 ? NULL : eps, NULL, 2000, &t, &err);
        cr_expect_eq(s, PVR_EINVAL, "size %d no token: got %s", size, pvr_status_name(s));
        cr_expect(strstr(err.msg, "PVR_ZMQ_CURVE=1 needs the job token") && strstr(err.msg, "PVR_TOKEN"),
                  "size %d: message: %s", size, err.msg);
        s = open_cfg(0, size, size == 1 ? NULL : eps, "", 2000, &t, &err);
        cr_expect_eq(s, PVR_EINVAL, "size %d empty token: got %s", size, pvr_status_name(s));
    }
    /* a job of one with CURVE and a token opens (no sockets) */
    s = open_cfg(0, 1, NULL, ZT_TOKEN, 2000, &t, &err);
    cr_expect_eq(s, PVR_OK, "%s", err.msg);
    cr_expect_eq(pvri_zmq_curve(t), 1);
    pvr_transport_close(t);
    /* "0" and unset mean off */
    setenv("PVR_ZMQ_CURVE", "0", 1);
    cr_assert_eq(open_cfg(0, 1, NULL, ZT_TOKEN, 2000, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvri_zmq_curve(t), 0);
    pvr_transport_close(t);
}

/* ---- whole jobs through pvr-run ------------------------------------------ */

static void run_job(const char *prog, const char *arg1, const char *arg2, const char *arg3, const char *arg4,
                    int p, const char *curve, int timeout_ms, pvrt_result *r)
{
    static char run[512], path[512], np[16], cenv[64], tmo[16];
    char *argv[20], *env[3];
    int a = 0;
    pvrt_build_path(run, sizeof run, "bin/pvr-run");
    pvrt_build_path(path, sizeof path, prog);
    snprintf(np, sizeof np, "%d", p);
    snprintf(cenv, sizeof cenv, "PVR_ZMQ_CURVE=%s", curve);
    snprintf(tmo, sizeof tmo, "%d", timeout_ms);
    argv[a++] = run;
    argv[a++] = "-n";
    argv[a++] = np;
    argv[a++] = "-t";
    argv[a++] = "zmq";
    argv[a++] = "--timeout";
    argv[a++] = tmo;
    argv[a++] = "--grace"; /* the kill case: survivors report the loss themselves */
    argv[a++] = "15000";
    argv[a++] = "--";
    argv[a++] = path;
    if (arg1) argv[a++] = (char *)arg1;
    if (arg2) argv[a++] = (char *)arg2;
    if (arg3) argv[a++] = (char *)arg3;
    if (arg4) argv[a++] = (char *)arg4;
    argv[a] = NULL;
    env[0] = cenv;
    env[1] = NULL;
    cr_assert_eq(pvrt_run(argv, env, 120000, r), 0, "could not start %s", run);
}

ParameterizedTestParameters(zmq_curve, pvr_run_conform)
{
    static int p[] = {2, 3};
    return cr_make_param_array(int, p, 2);
}

ParameterizedTest(int *p, zmq_curve, pvr_run_conform, .timeout = 150)
{
    pvrt_result r;
    run_job("tests/progs/conform", "--backend", "zmq", NULL, NULL, *p, "1", 60000, &r);
    cr_log_info("conform with CURVE p=%d: exit %d in %.0f ms", *p, r.exit_code, r.elapsed_ms);
    cr_expect(!r.timed_out, "p=%d: no end in time; output:\n%s", *p, r.out);
    cr_expect_eq(r.exit_code, 0, "p=%d: conform exit %d; output:\n%s", *p, r.exit_code, r.out);
    pvrt_result_free(&r);
}

/* A lost rank is still reported under CURVE (conform's kill case): the
 * survivors see the loss (their timeout is 60 s; the job ends well before). */
Test(zmq_curve, pvr_run_kill, .timeout = 150)
{
    pvrt_result r;
    run_job("tests/progs/conform", "--backend", "zmq", "--case", "kill", 3, "1", 60000, &r);
    cr_log_info("kill with CURVE: exit %d in %.0f ms", r.exit_code, r.elapsed_ms);
    cr_expect(!r.timed_out, "the job hung; output:\n%s", r.out);
    cr_expect(r.elapsed_ms < 55000, "took %.0f ms (the timeout, not the loss?); output:\n%s", r.elapsed_ms, r.out);
    cr_expect(strstr(r.out, "rank 0 exited with status 3") && strstr(r.out, "rank 1 exited with status 3"),
              "a survivor did not report the loss; output:\n%s", r.out);
    pvrt_result_free(&r);
}

Test(zmq_curve, pvr_run_nsping, .timeout = 120)
{
    pvrt_result r;
    run_job("tests/progs/zmq_nsping", NULL, NULL, NULL, NULL, 2, "1", 60000, &r);
    cr_expect_eq(r.exit_code, 0, "zmq_nsping with CURVE: exit %d; output:\n%s", r.exit_code, r.out);
    cr_expect(strstr(r.out, "rank 0 ok") && strstr(r.out, "rank 1 ok"), "output:\n%s", r.out);
    pvrt_result_free(&r);
    /* the variable reaches the ranks: a bad value fails every open */
    run_job("tests/progs/zmq_nsping", NULL, NULL, NULL, NULL, 2, "maybe", 60000, &r);
    cr_expect_neq(r.exit_code, 0, "PVR_ZMQ_CURVE=maybe was accepted; output:\n%s", r.out);
    cr_expect(strstr(r.out, "PVR_ZMQ_CURVE must be 0 or 1") != NULL, "output:\n%s", r.out);
    pvrt_result_free(&r);
}

/* ---- in-process jobs ------------------------------------------------------ */

static int clean_rank(pvr_transport *t, void *arg)
{
    int me = pvr_transport_rank(t), n = pvr_transport_size(t);
    unsigned char *sb = malloc(1 << 20), *rb = malloc(1 << 20), *win = NULL;
    size_t len;
    (void)arg;
    if (!sb || !rb) return 20;
    if (!pvri_zmq_curve(t)) return 21;
    for (int round = 0; round < 3; round++) {
        size_t sz = (size_t)1 << (10 * round);
        zt_fill(sb, sz, (unsigned)(me * 10 + round));
        if (pvr_sendrecv(t, (me + 1) % n, 7, sb, sz, (me + n - 1) % n, 7, rb, 1 << 20, &len)) return 22;
        if (len != sz || zt_check(rb, sz, (unsigned)(((me + n - 1) % n) * 10 + round)) != sz) return 23;
    }
    if (pvr_transport_expose(t, 4096, (void **)&win)) return 24;
    zt_fill(sb, 1000, 500u + (unsigned)me);
    if (pvr_put(t, (me + 1) % n, 1000, sb, 1000) || pvr_fence(t)) return 25;
    if (zt_check(win + 1000, 1000, 500u + (unsigned)((me + n - 1) % n)) != 1000) return 26;
    if (pvr_get(t, (me + 1) % n, 1000, rb, 1000) || zt_check(rb, 1000, 500u + (unsigned)me) != 1000) return 27;
    if (pvr_transport_unexpose(t) || pvr_barrier(t)) return 28;
    if (pvri_zmq_dropped(t) || pvri_zmq_refused(t)) {
        fprintf(stderr, "rank %d: dropped %llu refused %llu: %s / %s\n", me,
                (unsigned long long)pvri_zmq_dropped(t), (unsigned long long)pvri_zmq_refused(t),
                pvri_zmq_last_drop(t), pvri_zmq_last_refused(t));
        return 29;
    }
    free(sb);
    free(rb);
    return 0;
}

Test(zmq_curve, clean_job, .timeout = 150)
{
    int rc[3];
    setenv("PVR_ZMQ_CURVE", "1", 1);
    cr_expect_eq(zt_run(3, clean_rank, NULL, 60000, NULL, 120000, rc), 0, "rank exits %d %d %d", rc[0], rc[1],
                 rc[2]);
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
    unsigned char *buf = malloc(REAL_LEN);
    size_t len;
    int go = 0;
    if (!buf || zt_open(1, 2, a->eps, a->job, NULL, 60000, &t, &err)) return 10;
    if (!pvri_zmq_curve(t)) return 14;
    if (pvr_recv(t, 0, 1, &go, sizeof go, &len) || go != 42) return 11;
    zt_fill(buf, REAL_LEN, 77);
    if (pvr_send(t, 0, 2, buf, REAL_LEN)) return 12;
    if (pvr_recv(t, 0, 3, &go, sizeof go, &len)) return 13;
    pvr_transport_close(t);
    free(buf);
    return 0;
}

enum { INTR_PLAIN, INTR_WRONG_TOKEN, INTR_OWN_CLIENT_KEY, INTR_RIGHT_KEYS };

/* A DEALER of the given kind connected to url. */
static void *intruder(void *ctx, int kind, const char *url)
{
    void *s = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 0;
    uint8_t tok[16];
    pvri_zmq_curve_keys k;
    cr_assert_not_null(s);
    zmq_setsockopt(s, ZMQ_LINGER, &linger, sizeof linger);
    if (kind != INTR_PLAIN) {
        cr_assert_eq(pvri_zmq_parse_token(kind == INTR_WRONG_TOKEN ? OTHER_TOKEN : ZT_TOKEN, tok), 0);
        cr_assert_eq(pvri_zmq_curve_derive(tok, &k), 0);
        cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_SERVERKEY, k.server_public, 32), 0);
        if (kind == INTR_OWN_CLIENT_KEY) {
            char pub[41], sec[41];
            cr_assert_eq(zmq_curve_keypair(pub, sec), 0);
            cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_PUBLICKEY, pub, 41), 0);
            cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_SECRETKEY, sec, 41), 0);
        } else {
            cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_PUBLICKEY, k.client_public, 32), 0);
            cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_SECRETKEY, k.client_secret, 32), 0);
        }
    }
    cr_assert_eq(zmq_connect(s, url), 0);
    return s;
}

/* Sends a frame that is right in every field (token included): rank 1,
 * tag 2, sequence 1. */
static void send_valid_frame(void *sock, const char *job)
{
    pvri_zmq_hdr h;
    unsigned char hb[PVRI_ZMQ_HDR_SIZE], payload[10];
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
    h.len = sizeof payload;
    pvri_zmq_hdr_pack(&h, hb);
    memset(payload, 'X', sizeof payload);
    cr_assert_eq(zmq_send(sock, hb, sizeof hb, ZMQ_SNDMORE), (int)sizeof hb);
    cr_assert_eq(zmq_send(sock, payload, sizeof payload, 0), (int)sizeof payload);
}

Test(zmq_curve, intruders, .timeout = 200)
{
    static const char *const names[] = {"plaintext DEALER", "CURVE keys of another token",
                                        "right server key, own client key", "right keys (control)"};
    char eps[256], job[128], url[64];
    const char *colon;
    struct r1_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    unsigned char *buf;
    void *ctx;
    size_t len = 0;
    int go = 42;
    pid_t pid;

    setenv("PVR_ZMQ_CURVE", "1", 1);
    zt_endpoints(2, eps, sizeof eps);
    zt_job(job, sizeof job, "curve-intr");
    a.eps = eps;
    a.job = job;
    pid = zt_spawn(real_rank1, &a);
    cr_assert_eq(zt_open(0, 2, eps, job, NULL, 60000, &t, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvri_zmq_curve(t), 1);
    cr_assert_eq(pvri_zmq_dropped(t), 0);
    cr_assert_eq(pvri_zmq_refused(t), 0, "refused at open: %s", pvri_zmq_last_refused(t));

    colon = strchr(eps, ',');
    snprintf(url, sizeof url, "tcp://%.*s", (int)(colon - eps), eps);
    ctx = zmq_ctx_new();
    for (int kind = INTR_PLAIN; kind <= INTR_RIGHT_KEYS; kind++) {
        uint64_t d0 = pvri_zmq_dropped(t), r0 = pvri_zmq_refused(t);
        void *s = intruder(ctx, kind, url);
        double end = zt_now_ms() + 30000;
        send_valid_frame(s, job);
        if (kind == INTR_RIGHT_KEYS) {
            /* the control: through the handshake, stopped by the frame
             * checks (rank 1 already has its own connection) */
            while (pvri_zmq_dropped(t) == d0 && zt_now_ms() < end) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
            cr_expect_eq(pvri_zmq_dropped(t), d0 + 1, "%s: frame did not reach the frame checks", names[kind]);
            cr_expect(strstr(pvri_zmq_last_drop(t), "already has another connection") != NULL, "%s: %s",
                      names[kind], pvri_zmq_last_drop(t));
            cr_expect_eq(pvri_zmq_refused(t), r0, "%s: refused: %s", names[kind], pvri_zmq_last_refused(t));
        } else {
            while (pvri_zmq_refused(t) == r0 && zt_now_ms() < end) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
            cr_expect_gt(pvri_zmq_refused(t), r0, "%s: connection not refused", names[kind]);
            /* let it retry a few times; nothing may reach the frame layer */
            for (int i = 0; i < 6; i++) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
            cr_expect_eq(pvri_zmq_dropped(t), d0, "%s: a frame reached the frame checks: %s", names[kind],
                         pvri_zmq_last_drop(t));
            cr_log_info("%s: %llu refusal(s), last: %s", names[kind],
                        (unsigned long long)(pvri_zmq_refused(t) - r0), pvri_zmq_last_refused(t));
        }
        /* (a plaintext peer shows up as "mechanism mismatch" or, when it
         * hangs up first, as a broken pipe: either side may notice first) */
        if (kind == INTR_OWN_CLIENT_KEY)
            cr_expect(strstr(pvri_zmq_last_refused(t), "ZAP") != NULL, "%s: %s", names[kind],
                      pvri_zmq_last_refused(t));
        zmq_close(s);
    }
    zmq_ctx_term(ctx);

    /* the job still works: the real message, not an intruder's, arrives */
    buf = malloc(REAL_LEN);
    cr_assert_not_null(buf);
    cr_assert_eq(pvr_send(t, 1, 1, &go, sizeof go), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_assert_eq(pvr_recv(t, 1, 2, buf, REAL_LEN, &len), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_expect_eq(len, REAL_LEN);
    cr_expect_eq(zt_check(buf, REAL_LEN, 77), REAL_LEN, "real message corrupted");
    cr_expect_eq(pvri_zmq_dropped(t), 1, "only the control frame may have been dropped");
    cr_assert_eq(pvr_send(t, 1, 3, &go, sizeof go), PVR_OK);
    free(buf);
    pvr_transport_close(t);
    cr_expect_eq(zt_wait(pid, 60000), 0, "rank 1 failed");
}

/* CURVE on one side only: open fails naming the mismatch from the side
 * that has it, and from the side that has not. Rank 0 runs in the test
 * with one setting, rank 1 in a child with the other; rank 1's list points
 * rank 0 at a port nobody listens on, so rank 1 waits in its open (killed
 * afterwards) and rank 0's DEALER keeps meeting rank 1's ROUTER until it
 * sees the mismatch: no race between the two sides' failures. */
struct mixed_args {
    const char *eps, *job;
    int curve;
};

static int mixed_rank1(void *p)
{
    struct mixed_args *a = p;
    pvr_transport *t = NULL;
    pvr_err err;
    if (a->curve) setenv("PVR_ZMQ_CURVE", "1", 1);
    else unsetenv("PVR_ZMQ_CURVE");
    return zt_open(1, 2, a->eps, a->job, NULL, 120000, &t, &err) == PVR_OK ? 30 : 0;
}

ParameterizedTestParameters(zmq_curve, mixed)
{
    static int curve0[] = {1, 0};
    return cr_make_param_array(int, curve0, 2);
}

ParameterizedTest(int *curve0, zmq_curve, mixed, .timeout = 120)
{
    char eps[256], eps1[256], job[128];
    struct mixed_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_status s;
    pid_t pid;
    zt_endpoints(2, eps, sizeof eps);
    snprintf(eps1, sizeof eps1, "127.0.0.1:%d%s", pvrt_free_port(), strchr(eps, ','));
    zt_job(job, sizeof job, "curve-mixed");
    a.eps = eps1;
    a.job = job;
    a.curve = !*curve0;
    pid = zt_spawn(mixed_rank1, &a);
    if (*curve0) setenv("PVR_ZMQ_CURVE", "1", 1);
    else unsetenv("PVR_ZMQ_CURVE");
    s = zt_open(0, 2, eps, job, NULL, 60000, &t, &err);
    cr_expect_eq(s, PVR_ETRANSPORT, "CURVE %s on rank 0: got %s: %s", *curve0 ? "on" : "off", pvr_status_name(s),
                 err.msg);
    cr_expect(strstr(err.msg, "security mechanism mismatch") != NULL, "rank 0 message: %s", err.msg);
    cr_expect(strstr(err.msg, *curve0 ? "this rank has PVR_ZMQ_CURVE=1" : "this rank authenticates with PLAIN") != NULL,
              "rank 0 message: %s", err.msg);
    kill(pid, SIGKILL);
    cr_expect_eq(zt_wait(pid, 30000), 128 + SIGKILL, "rank 1 ended on its own");
}

/* ---- bytes on the wire ---------------------------------------------------- */

#define MARKER_LEN 64
#define BULK_LEN (256 * 1024)

static void make_marker(unsigned char m[MARKER_LEN])
{
    static const char s[] = "<<pvr-curve wire test marker: if you can read this it is clear>>";
    memcpy(m, s, MARKER_LEN); /* exactly 64 characters */
}

static int wire_rank(pvr_transport *t, void *arg)
{
    int want_curve = *(const int *)arg, me = pvr_transport_rank(t);
    unsigned char m[MARKER_LEN], *bulk = malloc(BULK_LEN);
    size_t len;
    if (!bulk) return 20;
    if (pvri_zmq_curve(t) != want_curve) return 21;
    make_marker(m);
    if (me == 0) {
        for (size_t o = 0; o < BULK_LEN; o += MARKER_LEN) memcpy(bulk + o, m, MARKER_LEN);
        if (pvr_send(t, 1, 5, m, MARKER_LEN) || pvr_send(t, 1, 6, bulk, BULK_LEN)) return 22;
    } else {
        unsigned char got[MARKER_LEN];
        if (pvr_recv(t, 0, 5, got, sizeof got, &len) || len != MARKER_LEN || memcmp(got, m, MARKER_LEN)) return 23;
        if (pvr_recv(t, 0, 6, bulk, BULK_LEN, &len) || len != BULK_LEN) return 24;
        for (size_t o = 0; o < BULK_LEN; o += MARKER_LEN)
            if (memcmp(bulk + o, m, MARKER_LEN)) return 25;
    }
    free(bulk);
    return pvr_barrier(t) ? 26 : 0;
}

static size_t count_in(const unsigned char *hay, size_t n, const unsigned char *needle, size_t k)
{
    size_t c = 0;
    for (size_t i = 0; i + k <= n; i++)
        if (hay[i] == needle[0] && memcmp(hay + i, needle, k) == 0) c++;
    return c;
}

static unsigned char *slurp(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    unsigned char *b = NULL;
    long sz;
    *n = 0;
    if (!f) return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (sz = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0 &&
        (b = malloc((size_t)sz + 1)) != NULL)
        *n = fread(b, 1, (size_t)sz, f);
    fclose(f);
    return b;
}

/* Starts tcpdump on lo for the job's ports; returns its pid once it is
 * listening, or -1 with the reason in why. */
static pid_t start_capture(const char *eps, const char *pcap, const char *log, char *why, size_t wn)
{
    char filter[256];
    const char *p = eps;
    size_t o = 0;
    pid_t pid;
    double end;
    filter[0] = 0;
    while ((p = strchr(p, ':')) != NULL) {
        o += (size_t)snprintf(filter + o, sizeof filter - o, "%stcp port %d", o ? " or " : "", atoi(p + 1));
        p++;
    }
    fflush(NULL);
    pid = fork();
    if (pid < 0) {
        snprintf(why, wn, "fork: %s", strerror(errno));
        return -1;
    }
    if (pid == 0) {
        int fd = open(log, O_WRONLY | O_CREAT | O_TRUNC, 0600);
        prctl(PR_SET_PDEATHSIG, SIGKILL); /* never outlive the test */
        if (fd >= 0) {
            dup2(fd, 1);
            dup2(fd, 2);
        }
        execlp("tcpdump", "tcpdump", "-i", "lo", "--immediate-mode", "-U", "-n", "-s", "0", "-B", "16384", "-w",
               pcap, filter, (char *)NULL);
        fprintf(stderr, "cannot run tcpdump: %s\n", strerror(errno));
        _exit(127);
    }
    end = zt_now_ms() + 30000;
    while (zt_now_ms() < end) {
        size_t n;
        unsigned char *b = slurp(log, &n);
        int st, listening = b && count_in(b, n, (const unsigned char *)"listening on", 12) > 0;
        if (waitpid(pid, &st, WNOHANG) == pid) {
            if (b) b[n] = 0;
            snprintf(why, wn, "tcpdump exited at start: %.300s", b ? (char *)b : "");
            free(b);
            return -1;
        }
        free(b);
        if (listening) return pid;
        zt_sleep_ms(20);
    }
    kill(pid, SIGKILL);
    waitpid(pid, NULL, 0);
    snprintf(why, wn, "tcpdump did not start listening within 30 s");
    return -1;
}

struct capture {
    size_t bytes, marker, token;
};

/* Sends a marker of its own through lo to port (a listener of the test's
 * on it) and waits until the capture file holds it: tcpdump writes packets
 * in order, so everything sent before it is in the file too. 0 ok, -1 not
 * seen within 30 s (why says so). */
static int capture_sync(const char *pcap, int port, const char *what, char *why, size_t wn)
{
    char mk[96];
    struct sockaddr_in sa;
    int l = socket(AF_INET, SOCK_STREAM, 0), c = socket(AF_INET, SOCK_STREAM, 0), a, one = 1;
    double end = zt_now_ms() + 30000;
    snprintf(mk, sizeof mk, "<<pvr capture sync: %s, pid %ld>>", what, (long)getpid());
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)port);
    sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    cr_assert(l >= 0 && c >= 0);
    setsockopt(l, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    cr_assert_eq(bind(l, (struct sockaddr *)&sa, sizeof sa), 0, "sync: bind port %d: %s", port, strerror(errno));
    cr_assert_eq(listen(l, 1), 0);
    cr_assert_eq(connect(c, (struct sockaddr *)&sa, sizeof sa), 0);
    cr_assert((a = accept(l, NULL, NULL)) >= 0);
    cr_assert_eq(send(c, mk, strlen(mk), 0), (ssize_t)strlen(mk));
    close(c);
    close(a);
    close(l);
    while (zt_now_ms() < end) {
        size_t n;
        unsigned char *b = slurp(pcap, &n);
        int seen = b && count_in(b, n, (const unsigned char *)mk, strlen(mk)) > 0;
        free(b);
        if (seen) return 0;
        zt_sleep_ms(20);
    }
    snprintf(why, wn, "tcpdump did not write the %s marker within 30 s", what);
    return -1;
}

/* Runs the 2-rank marker job with CURVE on/off under a capture. 0 ok, -1
 * capture impossible (why says why). */
static int capture_job(int curve, struct capture *c, char *why, size_t wn)
{
    char eps[256], pcap[128], log[128];
    unsigned char m[MARKER_LEN], tok[16], *b;
    int rc[2], bad;
    pid_t cap;
    size_t n;
    zt_endpoints(2, eps, sizeof eps);
    snprintf(pcap, sizeof pcap, "/tmp/pvr-curve-%ld-%d.pcap", (long)getpid(), curve);
    snprintf(log, sizeof log, "/tmp/pvr-curve-%ld-%d.log", (long)getpid(), curve);
    if ((cap = start_capture(eps, pcap, log, why, wn)) < 0) {
        unlink(pcap);
        unlink(log);
        return -1;
    }
    if (capture_sync(pcap, atoi(strchr(eps, ':') + 1), "start", why, wn) != 0) {
        kill(cap, SIGKILL);
        zt_wait(cap, 30000);
        unlink(pcap);
        unlink(log);
        return -1;
    }
    setenv("PVR_ZMQ_CURVE", curve ? "1" : "0", 1);
    bad = zt_run_on(2, eps, wire_rank, &curve, 60000, NULL, 120000, rc);
    if (capture_sync(pcap, atoi(strchr(eps, ':') + 1), "end", why, wn) != 0)
        cr_log_warn("%s: the capture may miss the job's last packets", why);
    kill(cap, SIGINT);
    if (zt_wait(cap, 30000) < 0) snprintf(why, wn, "tcpdump did not stop");
    cr_assert_eq(bad, 0, "curve=%d job failed: ranks %d %d", curve, rc[0], rc[1]);
    b = slurp(log, &n);
    if (b) {
        b[n] = 0;
        for (size_t i = 0; i < n; i++)
            if (b[i] == '\n') b[i] = ' ';
        cr_log_info("curve=%d tcpdump: %s", curve, (char *)b);
    }
    free(b);
    b = slurp(pcap, &n);
    unlink(pcap);
    unlink(log);
    cr_assert_not_null(b, "no capture file %s", pcap);
    make_marker(m);
    cr_assert_eq(pvri_zmq_parse_token(ZT_TOKEN, tok), 0);
    c->bytes = n;
    c->marker = count_in(b, n, m, MARKER_LEN);
    c->token = count_in(b, n, tok, 16);
    free(b);
    return 0;
}

Test(zmq_curve, wire, .timeout = 200)
{
    struct capture plain, enc;
    char why[400] = "";
    if (capture_job(0, &plain, why, sizeof why) != 0) cr_skip_test("cannot capture on lo: %s", why);
    cr_log_info("plaintext capture: %zu bytes, marker %zu times, token %zu times", plain.bytes, plain.marker,
                plain.token);
    /* the control: a plaintext capture shows both, so the method works */
    cr_assert_gt(plain.bytes, (size_t)BULK_LEN, "capture too small (%zu bytes): did it see the job?", plain.bytes);
    cr_assert_gt(plain.marker, (size_t)(BULK_LEN / MARKER_LEN / 2), "plaintext marker not captured");
    cr_assert_gt(plain.token, 0, "plaintext token not captured");
    if (capture_job(1, &enc, why, sizeof why) != 0) cr_skip_test("cannot capture on lo: %s", why);
    cr_log_info("CURVE capture: %zu bytes, marker %zu times, token %zu times", enc.bytes, enc.marker, enc.token);
    cr_assert_gt(enc.bytes, (size_t)BULK_LEN, "capture too small (%zu bytes): did it see the job?", enc.bytes);
    cr_expect_eq(enc.marker, 0, "the marker crossed the wire in clear %zu times", enc.marker);
    cr_expect_eq(enc.token, 0, "the job token crossed the wire in clear %zu times", enc.token);
}
