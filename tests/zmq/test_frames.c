/*
 * test_frames.c - forged frames. Rank 0 of a 2-rank job runs in the test
 * process, rank 1 in a forked child. A raw DEALER socket that is not part
 * of the job connects to rank 0's endpoint and sends bad frames; each must
 * be dropped (counter + reason), and the real message rank 1 sends
 * afterwards must arrive intact.
 */
#include <criterion/criterion.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>
#include <zmq.h>
#include "zmq_util.h"
#include "../../transports/zmq/zmq_internal.h"

#define REAL_LEN 100000

struct r1_args {
    const char *eps, *job;
};

static int forged_rank1(void *p)
{
    struct r1_args *a = p;
    pvr_transport *t = NULL;
    pvr_err err;
    unsigned char *buf = malloc(REAL_LEN);
    size_t len;
    int go = 0;
    if (!buf || zt_open(1, 2, a->eps, a->job, NULL, 20000, &t, &err)) return 10;
    if (pvr_recv(t, 0, 1, &go, sizeof go, &len) || go != 42) return 11;
    zt_fill(buf, REAL_LEN, 77);
    if (pvr_send(t, 0, 2, buf, REAL_LEN)) return 12;
    if (pvr_recv(t, 0, 3, &go, sizeof go, &len)) return 13;
    pvr_transport_close(t);
    free(buf);
    return 0;
}

static void base_hdr(pvri_zmq_hdr *h, const char *job)
{
    memset(h, 0, sizeof *h);
    h->magic = PVRI_ZMQ_MAGIC;
    h->version = PVRI_ZMQ_VERSION;
    h->kind = PVRI_ZMQ_K_DATA;
    h->job = pvri_zmq_job_hash(job);
    cr_assert_eq(pvri_zmq_parse_token(ZT_TOKEN, h->token), 0);
    h->src = 1;
    h->dst = 0;
    h->tag = 2; /* the tag the real message uses */
    h->seq = 1;
    h->len = 10;
}

/* Sends [hdr][payload of plen bytes] (or one raw part) and waits until
 * rank 0 has dropped it. */
static void send_and_expect_drop(pvr_transport *t, void *sock, const pvri_zmq_hdr *h, size_t plen,
                                 const char *needle, const char *what)
{
    unsigned char hb[PVRI_ZMQ_HDR_SIZE], payload[64];
    uint64_t before = pvri_zmq_dropped(t);
    double end = zt_now_ms() + 5000;
    memset(payload, 'X', sizeof payload);
    pvri_zmq_hdr_pack(h, hb);
    cr_assert_eq(zmq_send(sock, hb, sizeof hb, ZMQ_SNDMORE), (int)sizeof hb);
    cr_assert_eq(zmq_send(sock, payload, plen, 0), (int)plen);
    while (pvri_zmq_dropped(t) == before && zt_now_ms() < end) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
    cr_expect_eq(pvri_zmq_dropped(t), before + 1, "%s: not dropped", what);
    cr_expect(strstr(pvr_transport_errmsg(t), needle) != NULL, "%s: errmsg '%s' lacks '%s'", what,
              pvr_transport_errmsg(t), needle);
    cr_expect(strstr(pvri_zmq_last_drop(t), needle) != NULL, "%s: last drop '%s'", what, pvri_zmq_last_drop(t));
}

static void send_raw_and_expect_drop(pvr_transport *t, void *sock, const void *bytes, size_t n, int parts,
                                     const char *needle, const char *what)
{
    uint64_t before = pvri_zmq_dropped(t);
    double end = zt_now_ms() + 5000;
    for (int i = 0; i < parts; i++)
        cr_assert_eq(zmq_send(sock, bytes, n, i + 1 < parts ? ZMQ_SNDMORE : 0), (int)n);
    while (pvri_zmq_dropped(t) == before && zt_now_ms() < end) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
    cr_expect_eq(pvri_zmq_dropped(t), before + 1, "%s: not dropped", what);
    cr_expect(strstr(pvr_transport_errmsg(t), needle) != NULL, "%s: errmsg '%s' lacks '%s'", what,
              pvr_transport_errmsg(t), needle);
}

Test(zmq_frames, forged_frames_are_dropped)
{
    char eps[256], job[128], url[64];
    const char *colon;
    struct r1_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    pvri_zmq_hdr h;
    unsigned char garbage[80], *buf;
    void *ctx, *sock;
    size_t len = 0;
    int go = 42, linger = 0;
    pid_t pid;

    zt_endpoints(2, eps, sizeof eps);
    zt_job(job, sizeof job, "forge");
    a.eps = eps;
    a.job = job;
    pid = zt_spawn(forged_rank1, &a);
    cr_assert_eq(zt_open(0, 2, eps, job, NULL, 10000, &t, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvri_zmq_dropped(t), 0);

    /* the intruder: a DEALER of its own, connected to rank 0 */
    colon = strchr(eps, ',');
    snprintf(url, sizeof url, "tcp://%.*s", (int)(colon - eps), eps);
    ctx = zmq_ctx_new();
    sock = zmq_socket(ctx, ZMQ_DEALER);
    cr_assert_not_null(sock);
    zmq_setsockopt(sock, ZMQ_LINGER, &linger, sizeof linger);
    cr_assert_eq(zmq_connect(sock, url), 0);

    base_hdr(&h, job);
    h.job = pvri_zmq_job_hash("some-other-job");
    send_and_expect_drop(t, sock, &h, 10, "another job", "(a) wrong job");

    base_hdr(&h, job);
    h.token[5] ^= 0x40;
    send_and_expect_drop(t, sock, &h, 10, "wrong job token", "(b) wrong token");

    base_hdr(&h, job);
    h.src = 7;
    send_and_expect_drop(t, sock, &h, 10, "out of range", "(c) source rank 7 of 2");
    h.src = 0; /* rank 0 itself */
    send_and_expect_drop(t, sock, &h, 10, "out of range", "(c') source = receiver");

    base_hdr(&h, job);
    h.len = 1000; /* sends only 10 */
    send_and_expect_drop(t, sock, &h, 10, "header says 1000 payload bytes, frame has 10", "(d) long header");
    h.len = 0;
    send_and_expect_drop(t, sock, &h, 10, "header says 0", "(d') short header");

    memset(garbage, 0xEE, sizeof garbage);
    send_raw_and_expect_drop(t, sock, garbage, 37, 1, "1 parts", "(e) one part of garbage");
    send_raw_and_expect_drop(t, sock, garbage, 37, 2, "header of 37 bytes", "(e') two parts of garbage");
    send_raw_and_expect_drop(t, sock, garbage, sizeof garbage, 2, "bad magic", "(e'') 80-byte garbage header");
    send_raw_and_expect_drop(t, sock, garbage, 10, 4, "4 parts", "(e''') four parts");

    base_hdr(&h, job);
    h.version = 9;
    send_and_expect_drop(t, sock, &h, 10, "version 9", "(f) version");
    base_hdr(&h, job);
    h.dst = 1;
    send_and_expect_drop(t, sock, &h, 10, "for rank 1 reached rank 0", "(g) wrong destination");
    base_hdr(&h, job);
    h.kind = 99;
    send_and_expect_drop(t, sock, &h, 10, "unknown frame kind", "(h) kind");
    /* everything right, token included, but rank 1 already has its own
     * connection: an impersonation from another connection */
    base_hdr(&h, job);
    h.seq = 2;
    send_and_expect_drop(t, sock, &h, 10, "already has another connection", "(i) impersonation");

    /* garbage at the TCP level (not even ZMTP): libzmq closes that
     * connection; rank 0 must not crash or count anything */
    {
        struct sockaddr_in sa;
        int fd = socket(AF_INET, SOCK_STREAM, 0);
        uint64_t before = pvri_zmq_dropped(t);
        memset(&sa, 0, sizeof sa);
        sa.sin_family = AF_INET;
        sa.sin_port = htons((uint16_t)atoi(strrchr(url, ':') + 1));
        sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        cr_assert_eq(connect(fd, (struct sockaddr *)&sa, sizeof sa), 0);
        cr_expect_eq(write(fd, garbage, sizeof garbage), (ssize_t)sizeof garbage);
        cr_assert_eq(pvri_zmq_progress(t, 200), PVR_OK);
        close(fd);
        cr_expect_eq(pvri_zmq_dropped(t), before);
    }
    zmq_close(sock);
    zmq_ctx_term(ctx);

    /* the real peer still gets through, intact */
    buf = malloc(REAL_LEN);
    cr_assert_not_null(buf);
    cr_assert_eq(pvr_send(t, 1, 1, &go, sizeof go), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_assert_eq(pvr_recv(t, 1, 2, buf, REAL_LEN, &len), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_expect_eq(len, REAL_LEN);
    cr_expect_eq(zt_check(buf, REAL_LEN, 77), REAL_LEN, "real message corrupted");
    cr_expect_eq(pvri_zmq_dropped(t), 14);
    cr_assert_eq(pvr_send(t, 1, 3, &go, sizeof go), PVR_OK);
    free(buf);
    pvr_transport_close(t);
    cr_expect_eq(zt_wait(pid, 10000), 0, "rank 1 failed");
}
