/*
 * inproc.h - helpers of the in-process suite: ranks as threads over the
 * loop transport, each run bounded (a hang fails the test instead of
 * stalling the suite), and the loop job opened per rank.
 */
#ifndef PVR_TEST_INPROC_H
#define PVR_TEST_INPROC_H

#include "pvr/pvr.h"

#define IP_MAXP 16

/* One rank's body: fn(rank, arg). */
typedef void (*ip_rank_fn)(int rank, void *arg);

/*
 * Runs fn on p threads (rank 0 .. p-1) and waits at most bound_ms for all
 * of them. Returns 1 when every thread ended (all joined), 0 when some did
 * not (they are left running: the test fails, and its process ends them).
 * No assertion may be made inside fn (Criterion asserts are not
 * thread-safe): fn records, the test asserts after the run.
 */
int ip_run_threads(int p, ip_rank_fn fn, void *arg, int bound_ms);

/* Opens rank `rank` of job with timeout_ms; NULL on failure (err says). */
pvr_transport *ip_open(pvr_loop_job *job, int rank, int timeout_ms, pvr_err *err);

/* Monotonic milliseconds. */
double ip_now_ms(void);

#endif
