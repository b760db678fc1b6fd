/*
 * inproc.c - the in-process suite's helpers (inproc.h).
 */
#include "inproc.h"
#include "support/threads.h"

#include <errno.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

double ip_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

int ip_run_threads(int p, ip_rank_fn fn, void *arg, int bound_ms) { return pvrt_run_threads(p, fn, arg, bound_ms); }

pvr_transport *ip_open(pvr_loop_job *job, int rank, int timeout_ms, pvr_err *err)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = 0;
    cfg.loop_job = job;
    cfg.timeout_ms = timeout_ms;
    if (pvr_transport_open("loop", &cfg, &t, err) != PVR_OK) return NULL;
    return t;
}
