/* zmq_util.c - see zmq_util.h. */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <stdint.h>
#include <unistd.h>
#include "zmq_util.h"
#include "support/launch.h"

double zt_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

void zt_endpoints(int n, char *buf, size_t cap)
{
    size_t o = 0;
    buf[0] = 0;
    for (int i = 0; i < n && o < cap; i++)
        o += (size_t)snprintf(buf + o, cap - o, "%s127.0.0.1:%d", i ? "," : "", pvrt_free_port());
}

void zt_job(char *buf, size_t cap, const char *what)
{
    static int counter; /* test-local; each Criterion test is its own process */
    snprintf(buf, cap, "zmqtest-%s-%ld-%d", what, (long)getpid(), counter++);
}

pid_t zt_spawn(int (*fn)(void *), void *arg)
{
    pid_t pid;
    fflush(NULL);
    pid = fork();
    if (pid == 0) _exit(fn(arg) & 0xff);
    return pid;
}

int zt_wait(pid_t pid, int ms)
{
    double end = zt_now_ms() + ms;
    int st;
    for (;;) {
        pid_t r = waitpid(pid, &st, WNOHANG);
        if (r == pid) break;
        if (r < 0 && errno != EINTR) return -2;
        if (zt_now_ms() > end) {
            kill(pid, SIGKILL);
            waitpid(pid, &st, 0);
            return -1;
        }
        zt_sleep_ms(5);
    }
    if (WIFEXITED(st)) return WEXITSTATUS(st);
    if (WIFSIGNALED(st)) return 128 + WTERMSIG(st);
    return -3;
}

pvr_status zt_open(int rank, int size, const char *eps, const char *job, const char *token, int timeout_ms,
                   pvr_transport **t, pvr_err *err)
{
    pvr_transport_config cfg;
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = size;
    cfg.endpoints = eps;
    cfg.job = job;
    cfg.token = token ? token : ZT_TOKEN;
    cfg.timeout_ms = timeout_ms;
    return pvr_transport_open("zmq", &cfg, t, err);
}

struct zt_job_args {
    int rank, size, timeout_ms, delay_ms;
    const char *eps, *job;
    zt_rank_fn fn;
    void *arg;
};

static int zt_rank_main(void *p)
{
    struct zt_job_args *a = p;
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_status s;
    int rc;
    if (a->delay_ms > 0) zt_sleep_ms(a->delay_ms);
    s = zt_open(a->rank, a->size, a->eps, a->job, NULL, a->timeout_ms, &t, &err);
    if (s) {
        fprintf(stderr, "rank %d: open: %s: %s\n", a->rank, pvr_status_name(s), err.msg);
        return 10;
    }
    rc = a->fn(t, a->arg);
    if (rc) fprintf(stderr, "rank %d: failed (%d): %s\n", a->rank, rc, pvr_transport_errmsg(t));
    pvr_transport_close(t);
    return rc;
}

int zt_run(int size, zt_rank_fn fn, void *arg, int timeout_ms, const int *delay_ms, int bound_ms, int *rc)
{
    char eps[4096];
    zt_endpoints(size, eps, sizeof eps);
    return zt_run_on(size, eps, fn, arg, timeout_ms, delay_ms, bound_ms, rc);
}

int zt_run_on(int size, const char *eps, zt_rank_fn fn, void *arg, int timeout_ms, const int *delay_ms,
              int bound_ms, int *rc)
{
    char job[128];
    pid_t pids[64];
    int bad = 0;
    double end;
    if (size > 64) return size;
    zt_job(job, sizeof job, "run");
    for (int r = 0; r < size; r++) {
        struct zt_job_args a = {r, size, timeout_ms, delay_ms ? delay_ms[r] : 0, eps, job, fn, arg};
        pids[r] = zt_spawn(zt_rank_main, &a);
    }
    end = zt_now_ms() + bound_ms;
    for (int r = 0; r < size; r++) {
        double left = end - zt_now_ms();
        rc[r] = pids[r] < 0 ? -4 : zt_wait(pids[r], left > 0 ? (int)left : 1);
        if (rc[r] != 0) bad++;
    }
    return bad;
}

void zt_fill(unsigned char *buf, size_t n, unsigned seed)
{
    uint32_t x = seed * 2654435761u + 12345u;
    for (size_t i = 0; i < n; i++) {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        buf[i] = (unsigned char)(x >> 11);
    }
}

size_t zt_check(const unsigned char *buf, size_t n, unsigned seed)
{
    uint32_t x = seed * 2654435761u + 12345u;
    for (size_t i = 0; i < n; i++) {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        if (buf[i] != (unsigned char)(x >> 11)) return i;
    }
    return n;
}

void zt_sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}
