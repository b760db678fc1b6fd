/*
 * threads.c - ranks as threads under a time bound (threads.h).
 */
#include "threads.h"

#include <errno.h>
#include <pthread.h>
#include <stdlib.h>
#include <time.h>

typedef struct pvrt_thread_run {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int done;
    pvrt_rank_fn fn;
    void *arg;
} pvrt_thread_run;

typedef struct pvrt_thread {
    pvrt_thread_run *run;
    int rank;
    pthread_t th;
} pvrt_thread;

static void *pvrt_thread_body(void *a)
{
    pvrt_thread *me = a;
    me->run->fn(me->rank, me->run->arg);
    pthread_mutex_lock(&me->run->mu);
    me->run->done++;
    pthread_cond_broadcast(&me->run->cv);
    pthread_mutex_unlock(&me->run->mu);
    return NULL;
}

int pvrt_run_threads(int p, pvrt_rank_fn fn, void *arg, int bound_ms)
{
    pvrt_thread_run *run = calloc(1, sizeof *run);
    pvrt_thread *th = calloc((size_t)p, sizeof *th);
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
        if (pthread_create(&th[r].th, NULL, pvrt_thread_body, &th[r]) != 0) break;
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

