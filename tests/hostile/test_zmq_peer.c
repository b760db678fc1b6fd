/*
 * test_zmq_peer.c - a hostile peer against a zmq rank (issue 15, item 5).
 *
 * A 2-rank zmq job runs in two forked children of the test, with a job
 * token as pvr-run gives every job. The test itself is the hostile peer: a
 * plain TCP socket that speaks ZMTP 3.0 by hand (RFC 23, RFC 37; greeting,
 * commands and frames built here, not by libzmq) at rank 0's endpoint on
 * 127.0.0.1. Every case asserts that
 *   - rank 0 refuses the connection: it closes it (the peer's writes fail)
 *     or answers ERROR and closes, before the peer has sent what it meant to;
 *   - rank 0's peak resident memory (VmHWM in /proc/PID/status) grows by
 *     less than 64 MiB over its resident size before the attack, while the
 *     peer tries to send 300 MiB;
 *   - the job still works: rank 1's message reaches rank 0 intact, both
 *     exit 0, and no process of the job is left.
 *
 *   null_more_frames      NULL mechanism, then 1 MiB frames all flagged MORE
 *                         and never a last one: the attack (rank RSS
 *                         128 MB -> 1.7 GB before handshake authentication)
 *   plain_huge_hello      PLAIN greeting, then a HELLO command announced as
 *                         1 GiB whose bytes follow: one frame before any
 *                         credential check
 *   plain_wrong_password  PLAIN HELLO with the password another token gives,
 *                         then 1 MiB MORE frames: ERROR, never WELCOME, and
 *                         nothing buffered; the control with the job's
 *                         password gets WELCOME
 *   curve_wrong_keys      rank with PVR_ZMQ_CURVE=1 and a libzmq client with
 *                         another token's keys: its handshake fails; the
 *                         control with the job's keys completes it
 *
 * The PLAIN password is derived here from the documented formula
 * (BLAKE2b-256(token || "pvr-plain-password") in hex, zmq_internal.h) with
 * libsodium directly, not with the library's function.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include <sodium.h>
#include <zmq.h>
#include "hostile.h"
#include "pvr/transport.h"

#define HZ_TOKEN "0123456789abcdef0123456789abcdef"
#define HZ_OTHER_TOKEN "fedcba9876543210fedcba9876543210"
#define HZ_MARKER "after the attack, the job still talks"
#define HZ_ATTACK_BYTES ((size_t)300 << 20)
#define HZ_FRAME ((size_t)1 << 20)
#define HZ_RSS_LIMIT_KB (64L * 1024)
#define HZ_WAIT_MS 60000 /* bound on every wait for the job; nothing waits it out when all is well */

static double hz_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

/* ---- the job ----------------------------------------------------------- */

typedef struct hz_job {
    pid_t pid[2];
    int port[2];
    char eps[128], job[64];
    int ready_rd; /* both ranks write one byte after open */
    int go_wr;    /* one byte tells rank 1 to send its message; EOF makes it quit */
    int curve;
} hz_job;

static hz_job *hz_current;

static int hz_rank_main(const hz_job *j, int rank, int ready_wr, int go_rd)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char buf[128], c = 'R';
    size_t len = 0;
    prctl(PR_SET_PDEATHSIG, SIGKILL); /* never outlive the test */
    if (j->curve) setenv("PVR_ZMQ_CURVE", "1", 1);
    else unsetenv("PVR_ZMQ_CURVE");
    unsetenv("PVR_ZMQ_QUEUE_MB");
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = 2;
    cfg.endpoints = j->eps;
    cfg.job = j->job;
    cfg.token = HZ_TOKEN;
    cfg.timeout_ms = HZ_WAIT_MS;
    if (pvr_transport_open("zmq", &cfg, &t, &err)) {
        fprintf(stderr, "rank %d: open: %s\n", rank, err.msg);
        return 10;
    }
    if (write(ready_wr, &c, 1) != 1) return 11;
    if (rank == 1) {
        if (read(go_rd, &c, 1) != 1) return 12; /* the test went away */
        if (pvr_send(t, 0, 7, HZ_MARKER, sizeof HZ_MARKER)) {
            fprintf(stderr, "rank 1: send: %s\n", pvr_transport_errmsg(t));
            return 13;
        }
    } else {
        /* in the transport all along: the attack arrives while rank 0 waits */
        if (pvr_recv(t, 1, 7, buf, sizeof buf, &len)) {
            fprintf(stderr, "rank 0: recv: %s\n", pvr_transport_errmsg(t));
            return 14;
        }
        if (len != sizeof HZ_MARKER || memcmp(buf, HZ_MARKER, len) != 0) {
            fprintf(stderr, "rank 0: wrong message (%zu bytes)\n", len);
            return 15;
        }
    }
    if (pvr_barrier(t)) {
        fprintf(stderr, "rank %d: barrier: %s\n", rank, pvr_transport_errmsg(t));
        return 16;
    }
    pvr_transport_close(t);
    return 0;
}

static void hz_start(hz_job *j, int curve)
{
    int ready[2], go[2];
    memset(j, 0, sizeof *j);
    j->curve = curve;
    j->port[0] = pvrt_free_port();
    j->port[1] = pvrt_free_port();
    cr_assert(j->port[0] && j->port[1], "no free port");
    snprintf(j->eps, sizeof j->eps, "127.0.0.1:%d,127.0.0.1:%d", j->port[0], j->port[1]);
    snprintf(j->job, sizeof j->job, "hostile-zmq-%ld", (long)getpid());
    cr_assert_eq(pipe(ready), 0);
    cr_assert_eq(pipe(go), 0);
    hz_current = j;
    for (int r = 0; r < 2; r++) {
        fflush(NULL);
        j->pid[r] = fork();
        cr_assert(j->pid[r] >= 0, "fork failed");
        if (j->pid[r] == 0) {
            close(ready[0]);
            close(go[1]);
            _exit(hz_rank_main(j, r, ready[1], go[0]));
        }
    }
    close(ready[1]);
    close(go[0]);
    j->ready_rd = ready[0];
    j->go_wr = go[1];
    /* both opened */
    for (int got = 0; got < 2;) {
        struct pollfd p = {j->ready_rd, POLLIN, 0};
        char c;
        cr_assert_gt(poll(&p, 1, HZ_WAIT_MS), 0, "the job did not open within %d ms", HZ_WAIT_MS);
        cr_assert_eq(read(j->ready_rd, &c, 1), 1, "a rank died during open");
        got++;
    }
}

/* Waits for rank r up to ms; its exit code, 128+signal, or -1 (killed on timeout). */
static int hz_reap(hz_job *j, int r, int ms)
{
    double end = hz_now_ms() + ms;
    int st;
    if (j->pid[r] <= 0) return -2;
    for (;;) {
        pid_t w = waitpid(j->pid[r], &st, WNOHANG);
        if (w == j->pid[r]) break;
        if (w < 0 && errno != EINTR) return -2;
        if (hz_now_ms() > end) {
            kill(j->pid[r], SIGKILL);
            waitpid(j->pid[r], &st, 0);
            j->pid[r] = 0;
            return -1;
        }
        usleep(5000);
    }
    j->pid[r] = 0;
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

/* Lets rank 1 send, then both must finish cleanly. */
static void hz_finish(hz_job *j)
{
    char c = 'G';
    int rc0, rc1;
    cr_assert_eq(write(j->go_wr, &c, 1), 1);
    rc1 = hz_reap(j, 1, HZ_WAIT_MS);
    rc0 = hz_reap(j, 0, HZ_WAIT_MS);
    close(j->go_wr);
    close(j->ready_rd);
    hz_current = NULL;
    cr_expect_eq(rc0, 0, "rank 0 did not finish cleanly after the attack (exit %d)", rc0);
    cr_expect_eq(rc1, 0, "rank 1 did not finish cleanly after the attack (exit %d)", rc1);
}

/* Kills what a failed test left. */
static void hz_fini(void)
{
    if (hz_current)
        for (int r = 0; r < 2; r++)
            if (hz_current->pid[r] > 0) {
                kill(hz_current->pid[r], SIGKILL);
                waitpid(hz_current->pid[r], NULL, 0);
                hz_current->pid[r] = 0;
            }
    hz_current = NULL;
    hst_teardown();
}

TestSuite(hostile_zmq, .init = hst_setup, .fini = hz_fini, .timeout = 240);

/* VmRSS or VmHWM of pid in kB, -1 if unreadable. */
static long hz_mem_kb(pid_t pid, const char *field)
{
    char path[64], line[256];
    long v = -1;
    size_t n = strlen(field);
    FILE *f;
    snprintf(path, sizeof path, "/proc/%ld/status", (long)pid);
    if (!(f = fopen(path, "r"))) return -1;
    while (fgets(line, sizeof line, f))
        if (strncmp(line, field, n) == 0 && line[n] == ':') {
            v = strtol(line + n + 1, NULL, 10);
            break;
        }
    fclose(f);
    return v;
}

/* ---- ZMTP by hand ------------------------------------------------------ */

static int hz_connect(int port)
{
    struct sockaddr_in a;
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    cr_assert(fd >= 0);
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    cr_assert_eq(connect(fd, (struct sockaddr *)&a, sizeof a), 0, "connect to rank 0: %s", strerror(errno));
    return fd;
}

/* Writes n bytes: 0 done, -1 the connection failed (errno), -2 nothing
 * could be written for HZ_WAIT_MS (the other side stopped reading). */
static int hz_write(int fd, const void *buf, size_t n, size_t *sent)
{
    const unsigned char *p = buf;
    while (n) {
        struct pollfd pf = {fd, POLLOUT, 0};
        ssize_t k;
        int rc = poll(&pf, 1, HZ_WAIT_MS);
        if (rc < 0 && errno == EINTR) continue;
        if (rc == 0) return -2;
        k = send(fd, p, n, MSG_NOSIGNAL);
        if (k < 0 && errno == EINTR) continue;
        if (k < 0) return -1;
        p += k;
        n -= (size_t)k;
        *sent += (size_t)k;
    }
    return 0;
}

/* The 64-byte ZMTP 3.0 greeting of a client with mechanism mech. */
static void hz_greeting(unsigned char g[64], const char *mech)
{
    memset(g, 0, 64);
    g[0] = 0xff;  /* signature: 0xff, 8 bytes padding, 0x7f */
    g[9] = 0x7f;
    g[10] = 3;    /* version 3.0 */
    g[11] = 0;
    memcpy(g + 12, mech, strlen(mech)); /* 20 bytes, zero-padded */
    g[32] = 0;    /* as-server: no */
}

/* A frame header: flags (bit 0 MORE, bit 2 COMMAND) and size, short or long. */
static size_t hz_frame_hdr(unsigned char *out, unsigned flags, uint64_t size)
{
    if (size < 256) {
        out[0] = (unsigned char)flags;
        out[1] = (unsigned char)size;
        return 2;
    }
    out[0] = (unsigned char)(flags | 0x02);
    for (int i = 0; i < 8; i++) out[1 + i] = (unsigned char)(size >> (56 - 8 * i));
    return 9;
}

/* A command frame (name, then body) into out; its length. */
static size_t hz_command(unsigned char *out, const char *name, const void *body, size_t blen)
{
    size_t nl = strlen(name), o = hz_frame_hdr(out, 0x04, 1 + nl + blen);
    out[o++] = (unsigned char)nl;
    memcpy(out + o, name, nl);
    o += nl;
    memcpy(out + o, body, blen);
    return o + blen;
}

/* The PLAIN password of a token, from the documented formula. */
static void hz_plain_password(const char *hex, char out[65])
{
    static const char label[] = "pvr-plain-password";
    unsigned char in[16 + sizeof label], h[32];
    size_t n = 0;
    cr_assert_eq(sodium_init() >= 0, 1);
    cr_assert_eq(sodium_hex2bin(in, 16, hex, 32, NULL, &n, NULL), 0);
    cr_assert_eq(n, 16);
    memcpy(in + 16, label, sizeof label - 1);
    crypto_generichash(h, sizeof h, in, 16 + sizeof label - 1, NULL, 0);
    sodium_bin2hex(out, 65, h, sizeof h);
}

/* Streams 1 MiB frames flagged MORE until total bytes went out or the
 * connection failed. Returns what hz_write returned last. */
static int hz_more_frames(int fd, size_t total, size_t *sent)
{
    unsigned char hdr[9], *payload = malloc(HZ_FRAME);
    int rc = 0;
    size_t h = hz_frame_hdr(hdr, 0x01, HZ_FRAME);
    cr_assert_not_null(payload);
    memset(payload, 'A', HZ_FRAME);
    while (*sent < total && rc == 0)
        if ((rc = hz_write(fd, hdr, h, sent)) == 0) rc = hz_write(fd, payload, HZ_FRAME, sent);
    free(payload);
    return rc;
}

struct attack {
    long rss0_kb, hwm1_kb;
    size_t sent;
    int rc; /* hz_write's last result: -1 = the rank closed the connection */
    int err;
};

static void hz_expect_refused(const struct attack *a, const char *what)
{
    long growth = a->hwm1_kb - a->rss0_kb;
    cr_log_info("%s: sent %zu bytes before the rank closed (rc %d, %s); rank 0 RSS %ld kB before, peak %ld kB "
                "after (+%ld kB)",
                what, a->sent, a->rc, a->rc == -1 ? strerror(a->err) : "-", a->rss0_kb, a->hwm1_kb, growth);
    cr_assert(a->rss0_kb > 0 && a->hwm1_kb > 0, "%s: cannot read rank 0's memory", what);
    cr_expect_lt(growth, HZ_RSS_LIMIT_KB, "%s: rank 0's peak memory grew by %ld kB (limit %ld kB)", what, growth,
                 HZ_RSS_LIMIT_KB);
    cr_expect_eq(a->rc, -1, "%s: the rank did not close the connection (%s after %zu bytes)", what,
                 a->rc == -2 ? "it stopped reading" : "everything was accepted", a->sent);
    cr_expect_lt(a->sent, HZ_ATTACK_BYTES, "%s: all %zu bytes were taken in", what, a->sent);
}

/* ---- the cases --------------------------------------------------------- */

Test(hostile_zmq, null_more_frames)
{
    hz_job j;
    struct attack a;
    unsigned char g[64], cmd[128];
    static const unsigned char ready_props[] = "\x0bSocket-Type\0\0\0\x06" "DEALER";
    int fd;
    hz_start(&j, 0);
    memset(&a, 0, sizeof a);
    a.rss0_kb = hz_mem_kb(j.pid[0], "VmRSS");
    fd = hz_connect(j.port[0]);
    hz_greeting(g, "NULL");
    a.rc = hz_write(fd, g, sizeof g, &a.sent);
    if (a.rc == 0) a.rc = hz_write(fd, cmd, hz_command(cmd, "READY", ready_props, sizeof ready_props - 1), &a.sent);
    if (a.rc == 0) a.rc = hz_more_frames(fd, HZ_ATTACK_BYTES, &a.sent);
    a.err = errno;
    a.hwm1_kb = hz_mem_kb(j.pid[0], "VmHWM");
    close(fd);
    hz_expect_refused(&a, "NULL peer, 1 MiB MORE frames");
    hz_finish(&j);
}

Test(hostile_zmq, plain_huge_hello)
{
    hz_job j;
    struct attack a;
    unsigned char g[64], hdr[9];
    int fd;
    hz_start(&j, 0);
    memset(&a, 0, sizeof a);
    a.rss0_kb = hz_mem_kb(j.pid[0], "VmRSS");
    fd = hz_connect(j.port[0]);
    hz_greeting(g, "PLAIN");
    a.rc = hz_write(fd, g, sizeof g, &a.sent);
    /* a HELLO command of 1 GiB, its bytes following as fast as they go */
    if (a.rc == 0) a.rc = hz_write(fd, hdr, hz_frame_hdr(hdr, 0x04, (uint64_t)1 << 30), &a.sent);
    if (a.rc == 0) {
        static unsigned char chunk[1 << 16];
        memset(chunk, 'B', sizeof chunk);
        memcpy(chunk, "\x05HELLO", 6);
        while (a.rc == 0 && a.sent < HZ_ATTACK_BYTES) a.rc = hz_write(fd, chunk, sizeof chunk, &a.sent);
    }
    a.err = errno;
    a.hwm1_kb = hz_mem_kb(j.pid[0], "VmHWM");
    close(fd);
    hz_expect_refused(&a, "PLAIN peer, 1 GiB HELLO");
    hz_finish(&j);
}

/* Reads the server's greeting and its commands until it sends ERROR or
 * WELCOME (sets *error / *welcome, returns 1) or closes (0); -2 when it
 * said nothing for HZ_WAIT_MS. */
static int hz_read_commands(int fd, int *error, int *welcome, char *reason, size_t rcap)
{
    unsigned char buf[4096];
    size_t have = 0, greet = 64;
    *error = *welcome = 0;
    reason[0] = 0;
    for (;;) {
        struct pollfd pf = {fd, POLLIN, 0};
        ssize_t k;
        int rc = poll(&pf, 1, HZ_WAIT_MS);
        if (rc < 0 && errno == EINTR) continue;
        if (rc == 0) return -2;
        k = recv(fd, buf + have, sizeof buf - have, 0);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return 0; /* closed (or reset) */
        have += (size_t)k;
        if (greet) {
            if (have < greet) continue;
            memmove(buf, buf + greet, have - greet);
            have -= greet;
            greet = 0;
        }
        for (;;) { /* whole frames */
            size_t hl, sz;
            if (have < 2) break;
            hl = buf[0] & 0x02 ? 9 : 2;
            if (have < hl) break;
            sz = hl == 2 ? buf[1] : 0;
            for (size_t i = 1; hl == 9 && i < 9; i++) sz = sz << 8 | buf[i];
            cr_assert_lt(sz, sizeof buf - 9, "a %zu-byte frame from the rank", sz);
            if (have < hl + sz) break;
            /* ERROR: name "\x05ERROR", then the reason (1-byte length). libzmq
             * 4.3.4 sends the name as 0x5e "RROR" (its "\x05ERROR" literal is
             * read as the hex escape \x05E): taken as ERROR too. */
            if ((buf[0] & 0x04) && ((sz >= 7 && memcmp(buf + hl, "\x05" "ERROR", 6) == 0) ||
                                    (sz >= 6 && memcmp(buf + hl, "\x5e" "RROR", 5) == 0))) {
                size_t at = buf[hl] == 0x05 ? 6 : 5, rl = buf[hl + at];
                *error = 1;
                if (rl > sz - at - 1) rl = sz - at - 1;
                if (rl >= rcap) rl = rcap - 1;
                memcpy(reason, buf + hl + at + 1, rl);
                reason[rl] = 0;
                return 1; /* refused; the rank closes when we do or its handshake timer ends */
            }
            if ((buf[0] & 0x04) && sz >= 8 && memcmp(buf + hl, "\x07" "WELCOME", 8) == 0) {
                *welcome = 1;
                return 1; /* a control: we stop here */
            }
            memmove(buf, buf + hl + sz, have - hl - sz);
            have -= hl + sz;
        }
    }
}

static size_t hz_plain_hello(unsigned char *out, const char *user, const char *pass)
{
    unsigned char body[300];
    size_t ul = strlen(user), pl = strlen(pass), o = 0;
    body[o++] = (unsigned char)ul;
    memcpy(body + o, user, ul);
    o += ul;
    body[o++] = (unsigned char)pl;
    memcpy(body + o, pass, pl);
    o += pl;
    return hz_command(out, "HELLO", body, o);
}

Test(hostile_zmq, plain_wrong_password)
{
    hz_job j;
    struct attack a;
    unsigned char g[64], cmd[400];
    char pass[65], reason[64];
    int fd, error, welcome, rc;
    hz_start(&j, 0);

    /* the control: the job's password is welcome */
    hz_plain_password(HZ_TOKEN, pass);
    fd = hz_connect(j.port[0]);
    hz_greeting(g, "PLAIN");
    memset(&a, 0, sizeof a);
    cr_assert_eq(hz_write(fd, g, sizeof g, &a.sent), 0);
    cr_assert_eq(hz_write(fd, cmd, hz_plain_hello(cmd, "pvr", pass), &a.sent), 0);
    rc = hz_read_commands(fd, &error, &welcome, reason, sizeof reason);
    close(fd);
    cr_assert(welcome && !error, "control: the job's own PLAIN password was not welcome (rc %d, error '%s')", rc,
              reason);

    /* another token's password: ERROR, never WELCOME */
    hz_plain_password(HZ_OTHER_TOKEN, pass);
    fd = hz_connect(j.port[0]);
    memset(&a, 0, sizeof a);
    cr_assert_eq(hz_write(fd, g, sizeof g, &a.sent), 0);
    cr_assert_eq(hz_write(fd, cmd, hz_plain_hello(cmd, "pvr", pass), &a.sent), 0);
    rc = hz_read_commands(fd, &error, &welcome, reason, sizeof reason);
    close(fd);
    cr_expect(rc >= 0, "wrong password: the rank said nothing (rc %d)", rc);
    cr_expect(!welcome, "wrong password: WELCOME");
    cr_expect(error, "wrong password: no ERROR command");
    cr_expect(reason[0] == '4', "wrong password: ERROR reason '%s', want a 4xx status", reason);

    /* and again, now streaming MORE frames right after the HELLO */
    a.rss0_kb = hz_mem_kb(j.pid[0], "VmRSS");
    fd = hz_connect(j.port[0]);
    a.sent = 0;
    a.rc = hz_write(fd, g, sizeof g, &a.sent);
    if (a.rc == 0) a.rc = hz_write(fd, cmd, hz_plain_hello(cmd, "pvr", pass), &a.sent);
    if (a.rc == 0) a.rc = hz_more_frames(fd, HZ_ATTACK_BYTES, &a.sent);
    a.err = errno;
    a.hwm1_kb = hz_mem_kb(j.pid[0], "VmHWM");
    close(fd);
    hz_expect_refused(&a, "PLAIN peer with a wrong password, 1 MiB MORE frames");
    hz_finish(&j);
}

/* Reads handshake events of a monitored socket until one of want arrives
 * (or HZ_WAIT_MS passes); the event, 0 if none. */
static int hz_monitor_until(void *mon, int want)
{
    double end = hz_now_ms() + HZ_WAIT_MS;
    while (hz_now_ms() < end) {
        zmq_pollitem_t it = {mon, 0, ZMQ_POLLIN, 0};
        zmq_msg_t m;
        uint16_t ev = 0;
        int more;
        if (zmq_poll(&it, 1, 200) <= 0) continue;
        zmq_msg_init(&m);
        if (zmq_msg_recv(&m, mon, 0) < 0) {
            zmq_msg_close(&m);
            continue;
        }
        if (zmq_msg_size(&m) >= 2) memcpy(&ev, zmq_msg_data(&m), 2);
        more = zmq_msg_more(&m);
        zmq_msg_close(&m);
        while (more) {
            zmq_msg_init(&m);
            zmq_msg_recv(&m, mon, 0);
            more = zmq_msg_more(&m);
            zmq_msg_close(&m);
        }
        if (ev & want) return ev;
    }
    return 0;
}

/* A libzmq CURVE client with the keys of token (server key too) at rank
 * 0; the first handshake outcome its monitor reports. */
static int hz_curve_client(const hz_job *j, const char *token)
{
    static const char label_s[] = "pvr-curve-server", label_c[] = "pvr-curve-client";
    unsigned char in[16 + 16], ss[32], sp[32], cs[32], cp[32];
    size_t n = 0;
    char url[64], mon_url[64];
    void *ctx = zmq_ctx_new(), *s, *mon;
    int linger = 0, ev;
    cr_assert_eq(sodium_hex2bin(in, 16, token, 32, NULL, &n, NULL), 0);
    /* the documented derivation (zmq_internal.h) */
    memcpy(in + 16, label_s, 16);
    crypto_generichash(ss, 32, in, 32, NULL, 0);
    memcpy(in + 16, label_c, 16);
    crypto_generichash(cs, 32, in, 32, NULL, 0);
    crypto_scalarmult_base(sp, ss);
    crypto_scalarmult_base(cp, cs);
    s = zmq_socket(ctx, ZMQ_DEALER);
    zmq_setsockopt(s, ZMQ_LINGER, &linger, sizeof linger);
    cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_SERVERKEY, sp, 32), 0);
    cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_PUBLICKEY, cp, 32), 0);
    cr_assert_eq(zmq_setsockopt(s, ZMQ_CURVE_SECRETKEY, cs, 32), 0);
    snprintf(mon_url, sizeof mon_url, "inproc://hz-mon-%ld", (long)getpid());
    cr_assert_eq(zmq_socket_monitor(s, mon_url,
                                    ZMQ_EVENT_HANDSHAKE_SUCCEEDED | ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL |
                                        ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL | ZMQ_EVENT_HANDSHAKE_FAILED_AUTH),
                 0);
    mon = zmq_socket(ctx, ZMQ_PAIR);
    zmq_setsockopt(mon, ZMQ_LINGER, &linger, sizeof linger);
    cr_assert_eq(zmq_connect(mon, mon_url), 0);
    snprintf(url, sizeof url, "tcp://127.0.0.1:%d", j->port[0]);
    cr_assert_eq(zmq_connect(s, url), 0);
    ev = hz_monitor_until(mon, ZMQ_EVENT_HANDSHAKE_SUCCEEDED | ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL |
                                   ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL | ZMQ_EVENT_HANDSHAKE_FAILED_AUTH);
    zmq_socket_monitor(s, NULL, 0);
    zmq_close(mon);
    zmq_close(s);
    zmq_ctx_term(ctx);
    return ev;
}

Test(hostile_zmq, curve_wrong_keys)
{
    hz_job j;
    int ev;
    hz_start(&j, 1);
    ev = hz_curve_client(&j, HZ_TOKEN);
    cr_expect_eq(ev, ZMQ_EVENT_HANDSHAKE_SUCCEEDED, "control: the job's own CURVE keys: event 0x%x", ev);
    ev = hz_curve_client(&j, HZ_OTHER_TOKEN);
    cr_expect(ev != 0 && ev != ZMQ_EVENT_HANDSHAKE_SUCCEEDED,
              "another token's CURVE keys: handshake event 0x%x, want a failure", ev);
    hz_finish(&j);
}
