/*
 * test_frames.c - forged frames. Rank 0 of a 2-rank job runs in the test
 * process.
 *
 *   forged_frames_are_dropped  rank 1 is real (a forked child); an intruder
 *       DEALER that passed the handshake (it has the job's PLAIN password)
 *       sends bad frames, each at the exact boundary of one check (part
 *       count, header size, magic, version, job, token, source, destination,
 *       kind, flags, piece size, payload size one byte off); each must be
 *       dropped (counter + reason), and the real message rank 1 sends
 *       afterwards must arrive intact.
 *   replayed_frame_is_dropped  rank 1 is forged: the test's own DEALER
 *       acknowledges rank 0's HELLO as rank 1 and so owns rank 1's
 *       connection; a frame it sends again with the same sequence number
 *       (right token, right connection) is dropped and counted, so is an
 *       older one, and the next valid frame still arrives.
 *   pieces  (forged rank 1 too) a message longer than a piece arrives
 *       reassembled; a piece that does not continue the message, has the
 *       wrong length, starts a message over an unfinished one or claims a
 *       message over PVR_ZMQ_QUEUE_MB fails the receive with PVR_EPROTO.
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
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
#define WAIT_MS 30000 /* bound on waits for an event; never waited out when all is well */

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
    if (!buf || zt_open(1, 2, a->eps, a->job, NULL, 60000, &t, &err)) return 10;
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
    h->aux = 10; /* a DATA message of one piece: aux = its length */
}

/* A DEALER with the job's PLAIN credentials (ZT_TOKEN) connected to url,
 * so it passes the handshake and reaches the frame checks. */
static void *member_dealer(void *ctx, const char *url, const char *id)
{
    void *s = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 0;
    uint8_t tok[16];
    char pass[65];
    cr_assert_not_null(s);
    zmq_setsockopt(s, ZMQ_LINGER, &linger, sizeof linger);
    cr_assert_eq(pvri_zmq_parse_token(ZT_TOKEN, tok), 0);
    cr_assert_eq(pvri_zmq_plain_password(tok, pass), 0);
    cr_assert_eq(zmq_setsockopt(s, ZMQ_PLAIN_USERNAME, PVRI_ZMQ_PLAIN_USER, strlen(PVRI_ZMQ_PLAIN_USER)), 0);
    cr_assert_eq(zmq_setsockopt(s, ZMQ_PLAIN_PASSWORD, pass, 64), 0);
    if (id) cr_assert_eq(zmq_setsockopt(s, ZMQ_ROUTING_ID, id, strlen(id)), 0);
    cr_assert_eq(zmq_connect(s, url), 0);
    return s;
}

static void send_hdr(void *sock, const pvri_zmq_hdr *h, const void *payload, size_t plen)
{
    unsigned char hb[PVRI_ZMQ_HDR_SIZE];
    pvri_zmq_hdr_pack(h, hb);
    cr_assert_eq(zmq_send(sock, hb, sizeof hb, ZMQ_SNDMORE), (int)sizeof hb);
    cr_assert_eq(zmq_send(sock, payload, plen, 0), (int)plen);
}

/* Runs rank 0's progress engine until its drop counter passes before
 * (bounded), then checks the one drop and its reason. */
static void expect_drop(pvr_transport *t, uint64_t before, const char *needle, const char *what)
{
    double end = zt_now_ms() + WAIT_MS;
    while (pvri_zmq_dropped(t) == before && zt_now_ms() < end) cr_assert_eq(pvri_zmq_progress(t, 50), PVR_OK);
    cr_expect_eq(pvri_zmq_dropped(t), before + 1, "%s: not dropped", what);
    cr_expect(strstr(pvr_transport_errmsg(t), needle) != NULL, "%s: errmsg '%s' lacks '%s'", what,
              pvr_transport_errmsg(t), needle);
    cr_expect(strstr(pvri_zmq_last_drop(t), needle) != NULL, "%s: last drop '%s'", what, pvri_zmq_last_drop(t));
}

/* Sends [hdr][payload of plen bytes] and waits until rank 0 has dropped it. */
static void send_and_expect_drop(pvr_transport *t, void *sock, const pvri_zmq_hdr *h, size_t plen,
                                 const char *needle, const char *what)
{
    static unsigned char payload[PVRI_ZMQ_FRAG + 1];
    uint64_t before = pvri_zmq_dropped(t);
    cr_assert_leq(plen, sizeof payload);
    memset(payload, 'X', plen);
    send_hdr(sock, h, payload, plen);
    expect_drop(t, before, needle, what);
}

/* Sends parts raw parts of n bytes each and waits until rank 0 has dropped them. */
static void send_raw_and_expect_drop(pvr_transport *t, void *sock, const void *bytes, size_t n, int parts,
                                     const char *needle, const char *what)
{
    uint64_t before = pvri_zmq_dropped(t);
    for (int i = 0; i < parts; i++)
        cr_assert_eq(zmq_send(sock, bytes, n, i + 1 < parts ? ZMQ_SNDMORE : 0), (int)n);
    expect_drop(t, before, needle, what);
}

Test(zmq_frames, forged_frames_are_dropped, .timeout = 120)
{
    char eps[256], job[128], url[64], needle[64];
    const char *colon;
    struct r1_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    pvri_zmq_hdr h;
    unsigned char garbage[96], hb[PVRI_ZMQ_HDR_SIZE], *buf;
    void *ctx, *sock;
    size_t len = 0;
    int go = 42;
    uint64_t drops;
    pid_t pid;

    zt_endpoints(2, eps, sizeof eps);
    zt_job(job, sizeof job, "forge");
    a.eps = eps;
    a.job = job;
    pid = zt_spawn(forged_rank1, &a);
    cr_assert_eq(zt_open(0, 2, eps, job, NULL, 60000, &t, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvri_zmq_dropped(t), 0);
    cr_assert_str_eq(pvri_zmq_security(t), "PLAIN");

    /* the intruder: a DEALER of its own that knows the password */
    colon = strchr(eps, ',');
    snprintf(url, sizeof url, "tcp://%.*s", (int)(colon - eps), eps);
    ctx = zmq_ctx_new();
    sock = member_dealer(ctx, url, NULL);

    base_hdr(&h, job);
    h.job ^= 1; /* one bit off */
    send_and_expect_drop(t, sock, &h, 10, "another job", "(a) job hash one bit off");
    base_hdr(&h, job);
    h.job = pvri_zmq_job_hash("some-other-job");
    send_and_expect_drop(t, sock, &h, 10, "another job", "(a') another job");

    base_hdr(&h, job);
    h.token[5] ^= 0x40;
    send_and_expect_drop(t, sock, &h, 10, "wrong job token", "(b) token bit in byte 5");
    base_hdr(&h, job);
    h.token[15] ^= 0x01;
    send_and_expect_drop(t, sock, &h, 10, "wrong job token", "(b') lowest bit of the last token byte");

    base_hdr(&h, job);
    h.src = 2; /* == size: the first rank past the job */
    send_and_expect_drop(t, sock, &h, 10, "out of range", "(c) source rank 2 of 2");
    h.src = 0xffffffffu;
    send_and_expect_drop(t, sock, &h, 10, "out of range", "(c') source rank 2^32-1");
    h.src = 0; /* rank 0 itself */
    send_and_expect_drop(t, sock, &h, 10, "out of range", "(c'') source = receiver");

    base_hdr(&h, job);
    h.len = 11; /* one byte more than the payload */
    send_and_expect_drop(t, sock, &h, 10, "header says 11 payload bytes, frame has 10", "(d) header one byte long");
    h.len = 9; /* one byte less */
    send_and_expect_drop(t, sock, &h, 10, "header says 9 payload bytes, frame has 10", "(d') header one byte short");
    h.len = 0;
    send_and_expect_drop(t, sock, &h, 1, "header says 0 payload bytes, frame has 1", "(d'') empty header, 1 byte");

    memset(garbage, 0xEE, sizeof garbage);
    /* part count: the header alone (one part short), three parts (one over) */
    base_hdr(&h, job);
    pvri_zmq_hdr_pack(&h, hb);
    send_raw_and_expect_drop(t, sock, hb, sizeof hb, 1, "1 parts", "(e) header without payload part");
    drops = pvri_zmq_dropped(t);
    cr_assert_eq(zmq_send(sock, hb, sizeof hb, ZMQ_SNDMORE), (int)sizeof hb);
    cr_assert_eq(zmq_send(sock, garbage, 10, ZMQ_SNDMORE), 10);
    cr_assert_eq(zmq_send(sock, garbage, 10, 0), 10);
    expect_drop(t, drops, "3 parts", "(e') header, payload and one part more");
    /* header size: one byte short and one over of 80 */
    send_raw_and_expect_drop(t, sock, garbage, PVRI_ZMQ_HDR_SIZE - 1, 2, "header of 79 bytes",
                             "(e'') 79-byte header");
    send_raw_and_expect_drop(t, sock, garbage, PVRI_ZMQ_HDR_SIZE + 1, 2, "header of 81 bytes",
                             "(e''') 81-byte header");
    send_raw_and_expect_drop(t, sock, garbage, PVRI_ZMQ_HDR_SIZE, 2, "bad magic", "(e'''') 80-byte garbage");
    base_hdr(&h, job);
    h.magic ^= 1u << 31; /* one bit off */
    snprintf(needle, sizeof needle, "bad magic 0x%08x", (unsigned)h.magic);
    send_and_expect_drop(t, sock, &h, 10, needle, "(e5) magic one bit off");

    /* version: the neighbours of the current one */
    base_hdr(&h, job);
    h.version = PVRI_ZMQ_VERSION - 1;
    snprintf(needle, sizeof needle, "version %u, expected %u", PVRI_ZMQ_VERSION - 1, PVRI_ZMQ_VERSION);
    send_and_expect_drop(t, sock, &h, 10, needle, "(f) previous version");
    h.version = PVRI_ZMQ_VERSION + 1;
    snprintf(needle, sizeof needle, "version %u, expected %u", PVRI_ZMQ_VERSION + 1, PVRI_ZMQ_VERSION);
    send_and_expect_drop(t, sock, &h, 10, needle, "(f') next version");

    base_hdr(&h, job);
    h.dst = 1;
    send_and_expect_drop(t, sock, &h, 10, "for rank 1 reached rank 0", "(g) frame for the other rank");
    h.dst = 2; /* past the job */
    send_and_expect_drop(t, sock, &h, 10, "for rank 2 reached rank 0", "(g') frame for rank 2 of 2");

    /* kind: the values just outside 1 .. K_MAX_-1 */
    base_hdr(&h, job);
    h.kind = 0;
    send_and_expect_drop(t, sock, &h, 10, "unknown frame kind 0", "(h) kind 0");
    h.kind = PVRI_ZMQ_K_MAX_;
    snprintf(needle, sizeof needle, "unknown frame kind %u", PVRI_ZMQ_K_MAX_);
    send_and_expect_drop(t, sock, &h, 10, needle, "(h') first kind past the last");

    base_hdr(&h, job);
    h.flags = 1;
    send_and_expect_drop(t, sock, &h, 10, "flags 0x00000001, expected 0", "(j) a flag bit");

    /* a payload frame one byte over the piece limit (libzmq lets it in:
     * its limit leaves room for CURVE's overhead) */
    base_hdr(&h, job);
    h.len = h.aux = PVRI_ZMQ_FRAG + 1;
    snprintf(needle, sizeof needle, "payload frame of %u bytes", PVRI_ZMQ_FRAG + 1);
    send_and_expect_drop(t, sock, &h, PVRI_ZMQ_FRAG + 1, needle, "(k) piece one byte over the limit");

    /* everything right, token included, but rank 1 already has its own
     * connection: an impersonation from another connection */
    base_hdr(&h, job);
    h.seq = 2;
    send_and_expect_drop(t, sock, &h, 10, "already has another connection", "(i) impersonation");

    /* garbage at the TCP level (not even ZMTP): libzmq closes that
     * connection; rank 0 must not crash or count a frame */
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
    drops = pvri_zmq_dropped(t);
    buf = malloc(REAL_LEN);
    cr_assert_not_null(buf);
    cr_assert_eq(pvr_send(t, 1, 1, &go, sizeof go), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_assert_eq(pvr_recv(t, 1, 2, buf, REAL_LEN, &len), PVR_OK, "%s", pvr_transport_errmsg(t));
    cr_expect_eq(len, REAL_LEN);
    cr_expect_eq(zt_check(buf, REAL_LEN, 77), REAL_LEN, "real message corrupted");
    cr_expect_eq(pvri_zmq_dropped(t), drops, "the real message's frames were dropped: %s", pvri_zmq_last_drop(t));
    cr_assert_eq(pvr_send(t, 1, 3, &go, sizeof go), PVR_OK);
    free(buf);
    pvr_transport_close(t);
    cr_expect_eq(zt_wait(pid, 30000), 0, "rank 1 failed");
}

/* ---- a forged rank 1 ------------------------------------------------------ */

typedef struct fake {
    void *ctx, *sock;
    char eps[256], job[128];
    uint64_t seq; /* last sequence number sent */
    pvr_transport *t; /* rank 0 */
} fake;

/* Sends one frame of kind as rank 1 with the next sequence number. */
static void fake_send(fake *f, unsigned kind, uint32_t tag, uint64_t off, uint64_t aux, const void *p, size_t n)
{
    pvri_zmq_hdr h;
    base_hdr(&h, f->job);
    h.kind = (uint16_t)kind;
    h.tag = tag;
    h.seq = ++f->seq;
    h.len = n;
    h.off = off;
    h.aux = aux;
    send_hdr(f->sock, &h, p, n);
}

/* Opens rank 0 of a 2-rank job whose rank 1 is the test's own DEALER: it
 * ACKs rank 0's HELLO (sequence 1), so rank 0's open completes and binds
 * that connection to rank 1. Nothing listens on rank 1's endpoint: rank
 * 0's frames to it just wait in its queue. */
static void fake_open(fake *f, const char *what)
{
    char url[64];
    const char *colon;
    pvr_err err;
    memset(f, 0, sizeof *f);
    zt_endpoints(2, f->eps, sizeof f->eps);
    zt_job(f->job, sizeof f->job, what);
    colon = strchr(f->eps, ',');
    snprintf(url, sizeof url, "tcp://%.*s", (int)(colon - f->eps), f->eps);
    f->ctx = zmq_ctx_new();
    f->sock = member_dealer(f->ctx, url, "fake-rank-1");
    fake_send(f, PVRI_ZMQ_K_ACK, 0, 0, 0, NULL, 0); /* queued until the connection is up */
    cr_assert_eq(zt_open(0, 2, f->eps, f->job, NULL, 60000, &f->t, &err), PVR_OK, "%s", err.msg);
}

static void fake_close(fake *f)
{
    pvr_transport_close(f->t);
    zmq_close(f->sock);
    zmq_ctx_term(f->ctx);
}

/* Receives tag from rank 1 on rank 0 and checks it is exactly want. */
static void expect_message(fake *f, int tag, const void *want, size_t n, const char *what)
{
    unsigned char buf[64];
    size_t len = 0;
    pvr_status s = pvr_recv(f->t, 1, tag, buf, sizeof buf, &len);
    cr_assert_eq(s, PVR_OK, "%s: %s: %s", what, pvr_status_name(s), pvr_transport_errmsg(f->t));
    cr_expect_eq(len, n, "%s: %zu bytes", what, len);
    cr_expect(len == n && memcmp(buf, want, n) == 0, "%s: wrong bytes", what);
}

Test(zmq_frames, replayed_frame_is_dropped, .timeout = 120)
{
    fake f;
    pvri_zmq_hdr h;
    uint64_t drops;
    fake_open(&f, "replay");
    cr_assert_eq(pvri_zmq_dropped(f.t), 0, "%s", pvri_zmq_last_drop(f.t));

    fake_send(&f, PVRI_ZMQ_K_DATA, 2, 0, 5, "first", 5); /* sequence 2 */
    expect_message(&f, 2, "first", 5, "the first message");

    /* the same frame again: right token, right connection, sequence 2 */
    base_hdr(&h, f.job);
    h.seq = 2;
    h.len = h.aux = 5;
    drops = pvri_zmq_dropped(f.t);
    send_hdr(f.sock, &h, "first", 5);
    expect_drop(f.t, drops, "sequence number 2 already seen", "replay of sequence 2");
    /* an older one */
    h.seq = 1;
    drops = pvri_zmq_dropped(f.t);
    send_hdr(f.sock, &h, "first", 5);
    expect_drop(f.t, drops, "sequence number 1 already seen", "replay of sequence 1");

    /* the next valid frame arrives, and nothing from the replays does */
    fake_send(&f, PVRI_ZMQ_K_DATA, 2, 0, 6, "second", 6); /* sequence 3 */
    expect_message(&f, 2, "second", 6, "the message after the replays");
    cr_expect_eq(pvri_zmq_dropped(f.t), 2);
    fake_close(&f);
}

/* Pieces ------------------------------------------------------------------- */

Test(zmq_frames, long_message_in_pieces_is_reassembled, .timeout = 120)
{
    fake f;
    size_t n = 2 * (size_t)PVRI_ZMQ_FRAG + 7, len = 0; /* two full pieces and 7 bytes */
    unsigned char *msg = malloc(n), *buf = malloc(n + 1);
    cr_assert(msg && buf);
    zt_fill(msg, n, 5);
    fake_open(&f, "pieces");
    fake_send(&f, PVRI_ZMQ_K_DATA, 4, 0, n, msg, PVRI_ZMQ_FRAG);
    fake_send(&f, PVRI_ZMQ_K_DATA, 4, PVRI_ZMQ_FRAG, n, msg + PVRI_ZMQ_FRAG, PVRI_ZMQ_FRAG);
    /* a message of another tag may not come between pieces, a notify may */
    fake_send(&f, PVRI_ZMQ_K_NOTIFY, 9, 0, 0, NULL, 0);
    fake_send(&f, PVRI_ZMQ_K_DATA, 4, 2 * (size_t)PVRI_ZMQ_FRAG, n, msg + 2 * PVRI_ZMQ_FRAG, 7);
    cr_assert_eq(pvr_recv(f.t, 1, 4, buf, n + 1, &len), PVR_OK, "%s", pvr_transport_errmsg(f.t));
    cr_expect_eq(len, n);
    cr_expect_eq(zt_check(buf, n, 5), n, "reassembled message differs at %zu", zt_check(buf, n, 5));
    cr_expect_eq(pvr_wait(f.t, 1, 9), PVR_OK, "%s", pvr_transport_errmsg(f.t));
    /* exactly one piece long: one frame */
    fake_send(&f, PVRI_ZMQ_K_DATA, 5, 0, PVRI_ZMQ_FRAG, msg, PVRI_ZMQ_FRAG);
    cr_assert_eq(pvr_recv(f.t, 1, 5, buf, n, &len), PVR_OK, "%s", pvr_transport_errmsg(f.t));
    cr_expect_eq(len, PVRI_ZMQ_FRAG);
    cr_expect_eq(zt_check(buf, PVRI_ZMQ_FRAG, 5), PVRI_ZMQ_FRAG);
    cr_expect_eq(pvri_zmq_dropped(f.t), 0, "%s", pvri_zmq_last_drop(f.t));
    fake_close(&f);
    free(msg);
    free(buf);
}

struct bad_piece { /* arrays, not pointers: Criterion copies parameters into another process */
    char name[48];
    int which;
    char needle[48];
};

enum {
    BP_SHORT_FIRST,   /* first piece of a 2-piece message one byte short of a piece */
    BP_LONG_LAST,     /* last piece one byte longer than what is left */
    BP_SHORT_LAST,    /* last piece one byte shorter than what is left */
    BP_GAP,           /* second piece at an offset one byte past the first's end */
    BP_OTHER_TAG,     /* second piece with another tag */
    BP_OTHER_LEN,     /* second piece claims a message one byte longer */
    BP_NO_FIRST,      /* a continuation with nothing begun */
    BP_RESTART,       /* a new message over an unfinished one */
    BP_OVER_LIMIT,    /* a first piece of a message one byte over PVR_ZMQ_QUEUE_MB */
    BP_NOTIFY_PAYLOAD /* a notify with a byte of payload */
};

ParameterizedTestParameters(zmq_frames, bad_pieces)
{
    static struct bad_piece cases[] = {
        {"short first piece", BP_SHORT_FIRST, "has 262143 bytes, not 262144"},
        {"last piece one byte long", BP_LONG_LAST, "has 11 bytes, not 10"},
        {"last piece one byte short", BP_SHORT_LAST, "has 9 bytes, not 10"},
        {"gap of one byte", BP_GAP, "does not continue the message"},
        {"other tag", BP_OTHER_TAG, "does not continue the message"},
        {"other message length", BP_OTHER_LEN, "does not continue the message"},
        {"continuation without a start", BP_NO_FIRST, "does not continue any message"},
        {"new message over an unfinished one", BP_RESTART, "began a new message"},
        {"message one byte over the queue limit", BP_OVER_LIMIT, "PVR_ZMQ_QUEUE_MB"},
        {"notify with a payload", BP_NOTIFY_PAYLOAD, "notify from rank 1 with a payload"},
    };
    return cr_make_param_array(struct bad_piece, cases, sizeof cases / sizeof *cases);
}

ParameterizedTest(struct bad_piece *c, zmq_frames, bad_pieces, .timeout = 120)
{
    static unsigned char p[PVRI_ZMQ_FRAG + 16];
    const size_t F = PVRI_ZMQ_FRAG, n = F + 10; /* a 2-piece message: F bytes, then 10 */
    fake f;
    double end;
    pvr_status s = PVR_OK;
    memset(p, 'P', sizeof p);
    setenv("PVR_ZMQ_QUEUE_MB", "1", 1);
    fake_open(&f, "badpiece");
    unsetenv("PVR_ZMQ_QUEUE_MB");
    switch (c->which) {
    case BP_SHORT_FIRST: fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, n, p, F - 1); break;
    case BP_LONG_LAST:
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, n, p, F);
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, F, n, p, 11);
        break;
    case BP_SHORT_LAST:
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, n, p, F);
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, F, n, p, 9);
        break;
    case BP_GAP:
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, n, p, F);
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, F + 1, n, p, 9);
        break;
    case BP_OTHER_TAG:
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, n, p, F);
        fake_send(&f, PVRI_ZMQ_K_DATA, 4, F, n, p, 10);
        break;
    case BP_OTHER_LEN:
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, n, p, F);
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, F, n + 1, p, 10);
        break;
    case BP_NO_FIRST: fake_send(&f, PVRI_ZMQ_K_DATA, 3, F, n, p, 10); break;
    case BP_RESTART:
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, n, p, F);
        fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, 10, p, 10);
        break;
    case BP_OVER_LIMIT: fake_send(&f, PVRI_ZMQ_K_DATA, 3, 0, ((size_t)1 << 20) + 1, p, F); break;
    case BP_NOTIFY_PAYLOAD: fake_send(&f, PVRI_ZMQ_K_NOTIFY, 3, 0, 0, p, 1); break;
    }
    end = zt_now_ms() + WAIT_MS;
    while (s == PVR_OK && zt_now_ms() < end) s = pvri_zmq_progress(f.t, 50);
    cr_expect_eq(s, PVR_EPROTO, "%s: got %s (%s)", c->name, pvr_status_name(s), pvr_transport_errmsg(f.t));
    cr_expect(strstr(pvr_transport_errmsg(f.t), c->needle) != NULL, "%s: message '%s' lacks '%s'", c->name,
              pvr_transport_errmsg(f.t), c->needle);
    cr_expect_eq(pvri_zmq_dropped(f.t), 0, "%s: dropped instead: %s", c->name, pvri_zmq_last_drop(f.t));
    fake_close(&f);
}
