/*
 * zmq_util.h - helpers for the zmq suite: free loopback ports, ranks run
 * as forked children under a time bound, opening a handle for a rank.
 */
#ifndef PVR_TESTS_ZMQ_UTIL_H
#define PVR_TESTS_ZMQ_UTIL_H

#include <stddef.h>
#include <sys/types.h>
#include "pvr/transport.h"

#define ZT_TOKEN "00112233445566778899aabbccddeeff"

/* "127.0.0.1:p0,127.0.0.1:p1,..." for n fresh ports into buf. */
void zt_endpoints(int n, char *buf, size_t cap);
/* A job id unique to this process and call. */
void zt_job(char *buf, size_t cap, const char *what);

/* Runs fn(arg) in a forked child that _exits with its return value. */
pid_t zt_spawn(int (*fn)(void *), void *arg);
/* Waits for pid up to ms; on timeout kills it. Returns its exit code,
 * 128+signal when killed by a signal, or -1 on timeout. */
int zt_wait(pid_t pid, int ms);

/* Opens rank/size of the job on eps with ZT_TOKEN (or token) and timeout. */
pvr_status zt_open(int rank, int size, const char *eps, const char *job, const char *token, int timeout_ms,
                   pvr_transport **t, pvr_err *err);

double zt_now_ms(void);

#endif

/* Runs a job of `size` ranks, each in its own forked child: sleeps
 * delay_ms[rank] (delay_ms may be NULL), opens with timeout_ms, runs
 * fn(t, arg), closes. fn returns 0 for success (it may print why not).
 * Waits up to bound_ms in all. Fills rc[rank] (exit code, -1 timeout);
 * returns the number of ranks that did not exit 0. */
typedef int (*zt_rank_fn)(pvr_transport *t, void *arg);
int zt_run(int size, zt_rank_fn fn, void *arg, int timeout_ms, const int *delay_ms, int bound_ms, int *rc);
/* The same on a given endpoint list. */
int zt_run_on(int size, const char *eps, zt_rank_fn fn, void *arg, int timeout_ms, const int *delay_ms,
              int bound_ms, int *rc);

/* Fills buf[0..n) with a pattern from seed that no shift of another seed repeats. */
void zt_fill(unsigned char *buf, size_t n, unsigned seed);
/* Index of the first byte that differs from zt_fill's pattern, or n. */
size_t zt_check(const unsigned char *buf, size_t n, unsigned seed);
void zt_sleep_ms(int ms);
