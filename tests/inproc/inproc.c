/*
 * inproc.c - the in-process suite's helpers (inproc.h).
 */
#include "inproc.h"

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

typedef struct ip_run {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int done;
    ip_rank_fn fn;
    void *arg;
} ip_run;

typedef struct ip_thread {
    ip_run *run;
    int rank;
    pthread_t th;
} ip_thread;

static void *ip_body(void *a)
{
    ip_thread *me = a;
    me->run->fn(me->rank, me->run->arg);
    pthread_mutex_lock(&me->run->mu);
    me->run->done++;
    pthread_cond_broadcast(&me->run->cv);
    pthread_mutex_unlock(&me->run->mu);
    return NULL;
}

int ip_run_threads(int p, ip_rank_fn fn, void *arg, int bound_ms)
{
    ip_run *run = calloc(1, sizeof *run);
    ip_thread *th = calloc((size_t)p, sizeof *th);
    pthread_condattr_t ca;
    struct timespec dl;
    long ns;
    int started = 0, all;
    if (!run || !th) {
        free(run);
        free(th);
        return 0;
    }
    pthread_mutex_init(&run->mu, NULL);
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&run->cv, &ca);
    pthread_condattr_destroy(&ca);
    run->fn = fn;
    run->arg = arg;
    for (int r = 0; r < p; r++) {
        th[r].run = run;
        th[r].rank = r;
        if (pthread_create(&th[r].th, NULL, ip_body, &th[r]) != 0) break;
        started++;
    }
    clock_gettime(CLOCK_MONOTONIC, &dl);
    dl.tv_sec += bound_ms / 1000;
    ns = dl.tv_nsec + (long)(bound_ms % 1000) * 1000000L;
    dl.tv_sec += ns / 1000000000L;
    dl.tv_nsec = ns % 1000000000L;
    pthread_mutex_lock(&run->mu);
    while (run->done < started)
        if (pthread_cond_timedwait(&run->cv, &run->mu, &dl) == ETIMEDOUT) break;
    all = run->done == started;
    pthread_mutex_unlock(&run->mu);
    if (!all) {
        /* a hang: the threads keep run and th (not freed); the test fails
         * and its process ends them */
        return 0;
    }
    for (int r = 0; r < started; r++) pthread_join(th[r].th, NULL);
    pthread_cond_destroy(&run->cv);
    pthread_mutex_destroy(&run->mu);
    free(run);
    free(th);
    return started == p;
}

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
