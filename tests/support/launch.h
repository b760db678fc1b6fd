/*
 * launch.h - test helpers to run a multi-process job (pvr-run, mpirun, any
 * program) under a time bound and collect its exit status and output.
 *
 * The job runs in its own process group with stdout and stderr captured
 * into one buffer. When the bound expires the whole group gets SIGTERM and
 * one second later SIGKILL, and the result says it timed out. Whatever is
 * left in the group after the main process exits is killed as well, so a
 * test never leaves processes behind.
 *
 * Not thread-safe (it forks); meant for Criterion tests and test programs.
 */
#ifndef PVR_TEST_LAUNCH_H
#define PVR_TEST_LAUNCH_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvrt_result {
    int timed_out;     /* 1: the bound expired and the group was killed */
    int exit_code;     /* exit status, or 128 + signal; -1 if never started */
    int signaled;      /* 1: ended by a signal (exit_code = 128 + signal) */
    double elapsed_ms; /* wall time from start to exit */
    char *out;         /* stdout + stderr, NUL-terminated (malloc'd, may be empty) */
    size_t out_len;
} pvrt_result;

/*
 * Runs argv[0] (searched in PATH) with argv, the current environment plus
 * `env` ("NAME=VALUE" strings, NULL-terminated, may be NULL), for at most
 * timeout_ms. Output beyond 4 MiB is dropped. Returns 0 when the program
 * was started (see res for how it ended), -1 when fork/pipe failed.
 * Free res with pvrt_result_free.
 */
int pvrt_run(char *const argv[], char *const env[], int timeout_ms, pvrt_result *res);
void pvrt_result_free(pvrt_result *res);

/* Number of /dev/shm entries whose name starts with prefix ("pvr-"); the
 * first one found is copied into first (if given, size firstlen). */
int pvrt_shm_count(const char *prefix, char *first, size_t firstlen);

/* Writes PVR_BUILD_DIR "/" rel into buf (size len) and returns buf. */
const char *pvrt_build_path(char *buf, size_t len, const char *rel);

/* 1 when mpirun is in PATH. */
int pvrt_have_mpirun(void);

/*
 * Runs the build's program `prog` (a path under PVR_BUILD_DIR) as a job of p
 * ranks on backend: under `mpirun --oversubscribe -np P` (with
 * pvrt_mpi_env) for mpi, else under `pvr-run -n P -t BACKEND --`; each
 * rank gets `--transport BACKEND` and then args (NULL-terminated, may be
 * NULL). Bounded like pvrt_run, whose return value it returns.
 */
int pvrt_run_job(const char *backend, int p, const char *prog, const char *const *args, int bound_ms,
                 pvrt_result *r);

/* The /dev/shm name prefix "pvr-<job>" of the job whose id out shows after
 * `marker` ("job " where a rank prints it alone, "] job " after a tag like
 * "conform[0/3 shm]"), up to the end of the word. 1 when found, else 0 and
 * prefix "" (mpi jobs have no id and make no segments). */
int pvrt_job_shm_prefix(const char *out, const char *marker, char *prefix, size_t cap);

/* A TCP port on 127.0.0.1 that was free a moment ago (bound to port 0 and
 * released); 0 on failure. */
int pvrt_free_port(void);

/* Environment needed to run OpenMPI as root, oversubscribed (static list). */
char *const *pvrt_mpi_env(void);

#ifdef __cplusplus
}
#endif
#endif
