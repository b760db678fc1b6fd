/*
 * zmq_bench - two zmq ranks on loopback (this process forks the second):
 * ping-pong latency for 8 bytes and bandwidth for 16 MiB messages.
 *   zmq_bench [iters_small] [iters_large]
 * Prints: "latency_8B_us <half round trip>" and "bandwidth_16MiB_MBps <MB/s>"
 * (MB = 1e6 bytes; bandwidth = 2 * 16 MiB per round trip / time).
 */
#define _DEFAULT_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include "pvr/transport.h"
#include "support/launch.h"

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static int run(int rank, const char *eps, int n_small, int n_large)
{
    pvr_transport_config cfg;
    pvr_transport *t;
    pvr_err err;
    size_t big = (size_t)16 << 20, len;
    unsigned char small[8] = {0}, *buf = malloc(big);
    double t0, lat, bw;
    int peer = 1 - rank;
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = 2;
    cfg.endpoints = eps;
    cfg.job = "zmq-bench";
    cfg.timeout_ms = 30000;
    if (!buf || pvr_transport_open("zmq", &cfg, &t, &err)) {
        fprintf(stderr, "rank %d: open: %s\n", rank, err.msg);
        return 1;
    }
    memset(buf, 1, big);
    for (int phase = 0; phase < 2; phase++) {
        int iters = phase ? n_large : n_small;
        void *b = phase ? (void *)buf : (void *)small;
        size_t n = phase ? big : sizeof small;
        if (pvr_barrier(t)) goto fail;
        for (int w = 0; w < 2; w++) /* warm-up */
            if (rank == 0 ? pvr_send(t, peer, 1, b, n) || pvr_recv(t, peer, 1, b, n, &len)
                          : pvr_recv(t, peer, 1, b, n, &len) || pvr_send(t, peer, 1, b, n))
                goto fail;
        t0 = now_ms();
        for (int i = 0; i < iters; i++)
            if (rank == 0 ? pvr_send(t, peer, 1, b, n) || pvr_recv(t, peer, 1, b, n, &len)
                          : pvr_recv(t, peer, 1, b, n, &len) || pvr_send(t, peer, 1, b, n))
                goto fail;
        if (rank == 0) {
            double dt = now_ms() - t0;
            if (phase == 0) {
                lat = dt * 1e3 / iters / 2;
                printf("latency_8B_us %.1f\n", lat);
            } else {
                bw = 2.0 * (double)big * iters / (dt * 1e-3) / 1e6;
                printf("bandwidth_16MiB_MBps %.0f\n", bw);
            }
        }
    }
    pvr_transport_close(t);
    free(buf);
    return 0;
fail:
    fprintf(stderr, "rank %d: %s\n", rank, pvr_transport_errmsg(t));
    pvr_transport_close(t);
    return 1;
}

int main(int argc, char **argv)
{
    char eps[128];
    int n_small = argc > 1 ? atoi(argv[1]) : 2000, n_large = argc > 2 ? atoi(argv[2]) : 20, st, rc;
    pid_t pid;
    if (n_small < 1 || n_large < 1) return 2;
    snprintf(eps, sizeof eps, "127.0.0.1:%d,127.0.0.1:%d", pvrt_free_port(), pvrt_free_port());
    fflush(NULL);
    pid = fork();
    if (pid == 0) _exit(run(1, eps, n_small, n_large));
    rc = run(0, eps, n_small, n_large);
    waitpid(pid, &st, 0);
    return rc || !WIFEXITED(st) || WEXITSTATUS(st);
}
