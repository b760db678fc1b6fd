/*
 * test_errors.c - zmq backend: timeouts, short buffers, endpoint lists
 * (PVR_ENDPOINTS, PVR_HOSTS_FILE, malformed ones), tokens, bind clashes.
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include "zmq_util.h"
#include "support/launch.h"

/* A rank 1 that opens, then stays silent until the pipe closes. */
struct silent_args {
    const char *eps, *job, *token;
    int fd, wfd; /* read end: EOF = parent done; write end (closed in the child) */
};
static int silent_rank1(void *p)
{
    struct silent_args *a = p;
    pvr_transport *t = NULL;
    pvr_err err;
    char c;
    close(a->wfd);
    if (zt_open(1, 2, a->eps, a->job, a->token, 60000, &t, &err)) return 10;
    while (read(a->fd, &c, 1) > 0) {
    }
    pvr_transport_close(t);
    return 0;
}

static pid_t start_silent(struct silent_args *a, const char *eps, const char *job, const char *token, int *wfd)
{
    int fds[2];
    pid_t pid;
    cr_assert_eq(pipe(fds), 0);
    a->eps = eps;
    a->job = job;
    a->token = token;
    a->fd = fds[0];
    a->wfd = fds[1];
    pid = zt_spawn(silent_rank1, a);
    close(fds[0]);
    *wfd = fds[1];
    return pid;
}

Test(zmq_errors, recv_timeout_names_peer)
{
    char eps[256], job[128];
    struct silent_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    int wfd, buf;
    size_t len;
    double t0, dt;
    pid_t pid;
    zt_endpoints(2, eps, sizeof eps);
    zt_job(job, sizeof job, "timeout");
    pid = start_silent(&a, eps, job, NULL, &wfd);
    cr_assert_eq(zt_open(0, 2, eps, job, NULL, 60000, &t, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_transport_set_timeout(t, 500), PVR_OK);
    t0 = zt_now_ms();
    cr_expect_eq(pvr_recv(t, 1, 4, &buf, sizeof buf, &len), PVR_ETIMEDOUT);
    dt = zt_now_ms() - t0;
    /* never early; late only by what a loaded machine adds (generous) */
    cr_expect(dt >= 495 && dt < 500 + 20000, "timed out after %.1f ms, want 500", dt);
    cr_expect(strstr(pvr_transport_errmsg(t), "rank 1") != NULL, "errmsg: %s", pvr_transport_errmsg(t));
    /* the failure is sticky */
    cr_expect_eq(pvr_send(t, 1, 1, &buf, sizeof buf), PVR_ESTATE);
    pvr_transport_close(t);
    close(wfd);
    cr_expect_eq(zt_wait(pid, 60000), 0);
}

Test(zmq_errors, open_times_out_without_peer)
{
    char eps[256], job[128];
    pvr_transport *t = NULL;
    pvr_err err;
    double t0 = zt_now_ms(), dt;
    zt_endpoints(3, eps, sizeof eps);
    zt_job(job, sizeof job, "nopeer");
    cr_expect_eq(zt_open(0, 3, eps, job, NULL, 400, &t, &err), PVR_ETIMEDOUT);
    dt = zt_now_ms() - t0;
    cr_expect_null(t);
    cr_expect(dt >= 395 && dt < 400 + 20000, "open took %.1f ms", dt);
    cr_expect(strstr(err.msg, "rank 1") != NULL && strstr(err.msg, "2 peer(s) missing"), "err: %s", err.msg);
}

/* Rank 1 has another token: its ZAP handler refuses rank 0's PLAIN
 * password, and rank 0's open fails as soon as it learns that, naming the
 * token (no waiting for the timeout). Rank 1's own list points rank 0 at a
 * port nobody listens on, so rank 1 cannot be refused in turn and quit
 * before rank 0 has tried it: the outcome does not depend on who starts
 * first. (Rank 0's ZAP handler refusing a wrong password: test_auth.c.) */
Test(zmq_errors, wrong_token_peer_is_refused, .timeout = 120)
{
    char eps[256], eps1[256], job[128];
    struct silent_args a;
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_status s;
    int wfd;
    pid_t pid;
    zt_endpoints(2, eps, sizeof eps);
    snprintf(eps1, sizeof eps1, "127.0.0.1:%d%s", pvrt_free_port(), strchr(eps, ','));
    zt_job(job, sizeof job, "token");
    pid = start_silent(&a, eps1, job, "ffffffffffffffffffffffffffffffff", &wfd);
    s = zt_open(0, 2, eps, job, NULL, 60000, &t, &err);
    cr_expect_eq(s, PVR_ETRANSPORT, "got %s: %s", pvr_status_name(s), err.msg);
    cr_expect_null(t);
    cr_expect(strstr(err.msg, "rank 1") && strstr(err.msg, "refused this rank's PLAIN credentials") &&
                  strstr(err.msg, "wrong job token"),
              "err: %s", err.msg);
    kill(pid, SIGKILL); /* still waiting in its open */
    close(wfd);
    cr_expect_eq(zt_wait(pid, 30000), 128 + SIGKILL);
}

/* --- recv into a buffer that is too small ---------------------------------- */
/* Waits until rank 0 has closed (its connection is reported lost): then
 * nothing it needed from me can be lost in my close. */
static int wait_for_rank0_gone(pvr_transport *t)
{
    int v;
    size_t len;
    pvr_status s = pvr_recv(t, 0, 999, &v, sizeof v, &len);
    if (s != PVR_EPEERLOST) return fprintf(stderr, "rank 1 waiting for rank 0 to go: %s\n", pvr_status_name(s)), 1;
    return 0;
}

static int small_rank(pvr_transport *t, void *arg)
{
    unsigned char buf[100];
    (void)arg;
    if (pvr_transport_rank(t) == 1) {
        zt_fill(buf, sizeof buf, 3);
        return pvr_send(t, 0, 8, buf, sizeof buf) ? 1 : wait_for_rank0_gone(t);
    } else {
        size_t len = 0;
        pvr_status s;
        memset(buf, 0xAB, sizeof buf);
        s = pvr_recv(t, 1, 8, buf, 40, &len);
        if (s != PVR_EPROTO) return fprintf(stderr, "status %s\n", pvr_status_name(s)), 3;
        if (len != 100) return fprintf(stderr, "len %zu\n", len), 4;
        for (size_t i = 40; i < sizeof buf; i++)
            if (buf[i] != 0xAB) return fprintf(stderr, "byte %zu written past cap\n", i), 5;
        if (!strstr(pvr_transport_errmsg(t), "longer than")) return 6;
        return 0;
    }
}

Test(zmq_errors, recv_too_small_buffer, .timeout = 150)
{
    int rc[2];
    zt_run(2, small_rank, NULL, 60000, NULL, 120000, rc);
    cr_expect_eq(rc[0], 0, "rank 0 exited %d", rc[0]);
    cr_expect_eq(rc[1], 0, "rank 1 exited %d", rc[1]);
}

/* --- malformed endpoint lists ----------------------------------------------- */
struct bad_ep {
    char list[64];
    char needle[48];
};

ParameterizedTestParameters(zmq_errors, malformed_endpoints)
{
    static struct bad_ep cases[] = {
        {"127.0.0.1", "missing ':port'"},
        {"127.0.0.1:5000", "1 entries but the job has 2"},
        {"127.0.0.1:5000,127.0.0.1:5001,127.0.0.1:5002", "3 entries but the job has 2"},
        {"127.0.0.1:0,127.0.0.1:5001", "outside 1..65535"},
        {"127.0.0.1:70000,127.0.0.1:5001", "outside 1..65535"},
        {"127.0.0.1:50a,127.0.0.1:5001", "not a number"},
        {":5000,127.0.0.1:5001", "empty host"},
        {"127.0.0.1:5000,,127.0.0.1:5001", "empty endpoint"},
        {"127.0.0.1:5000,", "empty endpoint"},
        {"127.0.0.1:,127.0.0.1:5001", "port missing"},
        {"host name:5000,127.0.0.1:5001", "bad character"},
        {"[::1:5000,127.0.0.1:5001", "without ']'"},
        {"::1:5000,127.0.0.1:5001", "more than one ':'"},
        {"tcp://127.0.0.1:5000,127.0.0.1:5001", "more than one ':'"},
    };
    return cr_make_param_array(struct bad_ep, cases, sizeof cases / sizeof *cases);
}

ParameterizedTest(struct bad_ep *c, zmq_errors, malformed_endpoints)
{
    pvr_transport *t = (pvr_transport *)1;
    pvr_err err;
    cr_expect_eq(zt_open(0, 2, c->list, "bad", NULL, 500, &t, &err), PVR_EINVAL, "list '%s'", c->list);
    cr_expect_null(t);
    cr_expect(strstr(err.msg, c->needle) != NULL, "list '%s': message '%s' lacks '%s'", c->list, err.msg, c->needle);
}

Test(zmq_errors, bad_token_and_missing_endpoints)
{
    pvr_transport *t = NULL;
    pvr_err err;
    cr_expect_eq(zt_open(0, 2, "127.0.0.1:1,127.0.0.1:2", "j", "abc", 500, &t, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "token") != NULL, "%s", err.msg);
    cr_expect_eq(zt_open(0, 2, "127.0.0.1:1,127.0.0.1:2", "j", "0011223344556677889900aabbccddez", 500, &t, &err),
                 PVR_EINVAL);
    unsetenv("PVR_ENDPOINTS");
    unsetenv("PVR_HOSTS_FILE");
    cr_expect_eq(zt_open(0, 2, NULL, "j", NULL, 500, &t, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "PVR_HOSTS_FILE") != NULL, "%s", err.msg);
    setenv("PVR_HOSTS_FILE", "/nonexistent/pvr-hosts", 1);
    cr_expect_eq(zt_open(0, 2, NULL, "j", NULL, 500, &t, &err), PVR_ENOENT);
    cr_expect(strstr(err.msg, "/nonexistent/pvr-hosts") != NULL, "%s", err.msg);
    unsetenv("PVR_HOSTS_FILE");
}

Test(zmq_errors, bind_clash_is_reported)
{
    struct sockaddr_in a;
    socklen_t alen = sizeof a;
    char eps[128];
    pvr_transport *t = NULL;
    pvr_err err;
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    cr_assert(fd >= 0 && bind(fd, (struct sockaddr *)&a, sizeof a) == 0 && listen(fd, 1) == 0);
    cr_assert_eq(getsockname(fd, (struct sockaddr *)&a, &alen), 0);
    snprintf(eps, sizeof eps, "127.0.0.1:%d,127.0.0.1:%d", ntohs(a.sin_port), pvrt_free_port());
    cr_expect_eq(zt_open(0, 2, eps, "clash", NULL, 500, &t, &err), PVR_ETRANSPORT);
    cr_expect(strstr(err.msg, "cannot bind") != NULL, "%s", err.msg);
    close(fd);
}

/* --- PVR_HOSTS_FILE ---------------------------------------------------------- */
static int hosts_rank(pvr_transport *t, void *arg)
{
    int v = 1234, me = pvr_transport_rank(t);
    size_t len;
    (void)arg;
    if (me == 0) return pvr_send(t, 1, 1, &v, sizeof v) ? 1 : pvr_barrier(t) ? 2 : 0;
    v = 0;
    if (pvr_recv(t, 0, 1, &v, sizeof v, &len) || v != 1234) return 3;
    return pvr_barrier(t) ? 4 : 0;
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    cr_assert_not_null(f);
    fputs(text, f);
    fclose(f);
}

Test(zmq_errors, endpoints_from_hosts_file, .timeout = 150)
{
    char path[] = "/tmp/pvr-zmq-hostsXXXXXX", text[512];
    int fd = mkstemp(path), rc[2];
    pvr_transport *t = NULL;
    pvr_err err;
    cr_assert(fd >= 0);
    close(fd);
    snprintf(text, sizeof text,
             "# pvr test hosts\n\n   127.0.0.1:%d   # rank 0\n\t\n# rank 1 below\n127.0.0.1:%d\n\n",
             pvrt_free_port(), pvrt_free_port());
    write_file(path, text);
    unsetenv("PVR_ENDPOINTS");
    setenv("PVR_HOSTS_FILE", path, 1);
    zt_run(2, hosts_rank, NULL, 60000, NULL, 120000, rc); /* endpoints NULL: from the file */
    cr_expect(rc[0] == 0 && rc[1] == 0, "ranks exited %d %d", rc[0], rc[1]);

    /* too many entries, and a bad line, name the file and line */
    write_file(path, "127.0.0.1:5000\n127.0.0.1:5001\n127.0.0.1:5002\n");
    cr_expect_eq(zt_open(0, 2, NULL, "j", NULL, 500, &t, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, path) && strstr(err.msg, ":3"), "%s", err.msg);
    write_file(path, "127.0.0.1:5000\n# c\n127.0.0.1:port\n");
    cr_expect_eq(zt_open(0, 2, NULL, "j", NULL, 500, &t, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, ":3") && strstr(err.msg, "not a number"), "%s", err.msg);
    write_file(path, "# only one\n127.0.0.1:5000\n");
    cr_expect_eq(zt_open(0, 2, NULL, "j", NULL, 500, &t, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "1 endpoints for a 2-rank job"), "%s", err.msg);
    unsetenv("PVR_HOSTS_FILE");
    unlink(path);
}

/* --- other endpoint forms: host names, IPv6, all-interfaces ----------------- */
Test(zmq_errors, endpoint_forms, .timeout = 400)
{
    char eps[256];
    int rc[2];
    snprintf(eps, sizeof eps, "localhost:%d, localhost:%d", pvrt_free_port(), pvrt_free_port());
    zt_run_on(2, eps, hosts_rank, NULL, 60000, NULL, 120000, rc);
    cr_expect(rc[0] == 0 && rc[1] == 0, "%s: ranks exited %d %d", eps, rc[0], rc[1]);
    snprintf(eps, sizeof eps, "*:%d,0.0.0.0:%d", pvrt_free_port(), pvrt_free_port());
    zt_run_on(2, eps, hosts_rank, NULL, 60000, NULL, 120000, rc);
    cr_expect(rc[0] == 0 && rc[1] == 0, "%s: ranks exited %d %d", eps, rc[0], rc[1]);
    if (system("ip -6 addr show dev lo 2>/dev/null | grep -q '::1'") == 0) {
        snprintf(eps, sizeof eps, "[::1]:%d,[::1]:%d", pvrt_free_port(), pvrt_free_port());
        zt_run_on(2, eps, hosts_rank, NULL, 60000, NULL, 120000, rc);
        cr_expect(rc[0] == 0 && rc[1] == 0, "%s: ranks exited %d %d", eps, rc[0], rc[1]);
    }
    {
        pvr_transport *t = NULL;
        pvr_err err;
        cr_expect_eq(zt_open(0, 2, "nosuchhost.invalid:5000,127.0.0.1:5001", "j", NULL, 500, &t, &err),
                     PVR_ETRANSPORT);
        cr_expect(strstr(err.msg, "does not resolve") != NULL, "%s", err.msg);
    }
}

/* --- a peer may not make us queue without bound -------------------------- */
/* With PVR_ZMQ_QUEUE_MB=1, rank 1 sends 512 KiB messages on a tag rank 0
 * never asks for while rank 0 waits on another tag: the third would pass
 * the limit, so rank 0's recv fails with PVR_EPROTO naming rank 1 and the
 * variable, instead of holding whatever a rank with the token sends. A
 * single message over the limit fails the same way at its first piece,
 * even for a receive that asks for it with room enough; one under it (in
 * four pieces) arrives intact. Every outcome is an event (the limit is
 * passed, the message arrives), none a timeout: rank 1 stays until rank
 * 0 has closed, so its close cannot drop what rank 0 still needs. */
enum { FLOOD_MANY, FLOOD_ONE_BIG, FLOOD_JUST_UNDER };
#define FLOOD_UNDER ((size_t)900 << 10)

static int flood_rank(pvr_transport *t, void *arg)
{
    static unsigned char buf[2u << 20];
    int mode = *(int *)arg;
    if (pvr_transport_rank(t) == 1) {
        /* Flood only once rank 0's open is over (it says so): a flood
         * that arrives while rank 0 is still in open fails the open, not
         * the receive this test is about (seen under ASan on a loaded
         * machine: "open: PVR_EPROTO ... 1 MiB limit"). */
        char go;
        size_t glen;
        if (pvr_recv(t, 0, 9, &go, 1, &glen)) return 8;
        if (mode == FLOOD_ONE_BIG) {
            if (pvr_send(t, 0, 5, buf, sizeof buf)) return 1;
        } else if (mode == FLOOD_JUST_UNDER) {
            zt_fill(buf, FLOOD_UNDER, 31);
            if (pvr_send(t, 0, 5, buf, FLOOD_UNDER)) return 1;
        } else {
            for (int i = 0; i < 4; i++)
                if (pvr_send(t, 0, 5, buf, 512u << 10)) return 1;
        }
        return wait_for_rank0_gone(t);
    } else {
        size_t len = 0;
        pvr_status s;
        if (pvr_send(t, 1, 9, "g", 1)) return 9;
        /* the flood on another tag; the big message on its own tag, into a
         * buffer that would hold it */
        s = pvr_recv(t, 1, mode == FLOOD_MANY ? 6 : 5, buf, sizeof buf, &len);
        if (mode == FLOOD_JUST_UNDER) {
            if (s != PVR_OK) return fprintf(stderr, "just under: %s\n", pvr_transport_errmsg(t)), 6;
            if (len != FLOOD_UNDER || zt_check(buf, len, 31) != len) return fprintf(stderr, "just under: wrong bytes\n"), 7;
            return 0;
        }
        if (s == PVR_OK) return fprintf(stderr, "recv succeeded (%zu bytes)\n", len), 3;
        if (s != PVR_EPROTO) return fprintf(stderr, "status %s: %s\n", pvr_status_name(s), pvr_transport_errmsg(t)), 4;
        if (!strstr(pvr_transport_errmsg(t), "PVR_ZMQ_QUEUE_MB") || !strstr(pvr_transport_errmsg(t), "rank 1"))
            return fprintf(stderr, "message: %s\n", pvr_transport_errmsg(t)), 5;
        return 0;
    }
}

Test(zmq_errors, queue_limit_per_peer, .timeout = 400)
{
    static const char *const names[] = {"flood", "one big message", "a message just under the limit"};
    int rc[2];
    setenv("PVR_ZMQ_QUEUE_MB", "1", 1);
    for (int mode = FLOOD_MANY; mode <= FLOOD_JUST_UNDER; mode++) {
        zt_run(2, flood_rank, &mode, 60000, NULL, 120000, rc);
        cr_expect_eq(rc[0], 0, "%s: rank 0 exited %d", names[mode], rc[0]);
        cr_expect_eq(rc[1], 0, "%s: rank 1 exited %d", names[mode], rc[1]);
    }
    unsetenv("PVR_ZMQ_QUEUE_MB");
}

Test(zmq_errors, queue_limit_setting_is_checked)
{
    pvr_transport *t = (pvr_transport *)1;
    pvr_err err;
    char eps[64];
    zt_endpoints(1, eps, sizeof eps);
    setenv("PVR_ZMQ_QUEUE_MB", "lots", 1);
    cr_expect_eq(zt_open(0, 1, eps, "qlim", NULL, 500, &t, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "PVR_ZMQ_QUEUE_MB") != NULL, "message: %s", err.msg);
    unsetenv("PVR_ZMQ_QUEUE_MB");
}
