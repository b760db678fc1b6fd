/*
 * threads.h - test helper: ranks as threads of the test process, each run
 * bounded, so a hang fails the test instead of stalling the suite.
 */
#ifndef PVR_TEST_THREADS_H
#define PVR_TEST_THREADS_H

/* One rank's body: fn(rank, arg). */
typedef void (*pvrt_rank_fn)(int rank, void *arg);

/*
 * Runs fn on p threads (rank 0 .. p-1) and waits at most bound_ms for all
 * of them. Returns 1 when every thread ended (all joined), 0 when some did
 * not or could not start (those left running keep their state: the test
 * fails, and its process ends them). No assertion may be made inside fn
 * (Criterion asserts are not thread-safe): fn records, the test asserts
 * after the run.
 */
int pvrt_run_threads(int p, pvrt_rank_fn fn, void *arg, int bound_ms);

#endif
