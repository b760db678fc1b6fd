/*
 * conformance.c - the one transport conformance suite, run unchanged
 * against every backend (shm, zmq, mpi) for p = 1, 2, 3, 4, 8.
 *
 * Each test runs tests/progs/conform on p ranks: through BUILD/bin/pvr-run
 * for shm and zmq, through mpirun --oversubscribe for mpi, under a time
 * bound (the whole process group is killed on expiry), and asserts exit 0.
 * The kill test (p = 3) has one rank SIGKILL itself mid-exchange with a
 * 3 s transport timeout: the job must end within timeout + slack, and for
 * shm/zmq both survivors must report the expected transport error (conform
 * exit 3, as pvr-run prints); for mpi, mpirun aborting the job counts (it
 * must end, non-zero, in time). After every run no /dev/shm segment of the
 * job may remain. A backend not built in, or mpi without mpirun, is
 * skipped with the reason.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "pvr/transport.h"
#include "support/launch.h"

#define CONF_BOUND_MS 120000
#define KILL_TIMEOUT_MS 3000
#define KILL_SLACK_MS 9000

struct conf_param {
    char backend[8];
    int p;
};

static void conf_skip_unavailable(const char *backend)
{
    if (!pvr_transport_available(backend))
        cr_skip_test("backend %s is not built in (make PVR_WITH_%s=1)", backend,
                     strcmp(backend, "mpi") == 0 ? "MPI" : strcmp(backend, "zmq") == 0 ? "ZMQ" : "SHM");
    if (strcmp(backend, "mpi") == 0 && !pvrt_have_mpirun())
        cr_skip_test("backend mpi is built in but mpirun is not in PATH");
}

static void conf_assert_no_segments(const char *out)
{
    char prefix[160], first[256];
    int n;
    /* the job id pvr-run's ranks printed ("conform[...] job ID") */
    if (!pvrt_job_shm_prefix(out, "] job ", prefix, sizeof prefix)) return; /* mpi: no job id, no segments */
    n = pvrt_shm_count(prefix, first, sizeof first);
    cr_assert_eq(n, 0, "%d /dev/shm segment(s) of job %s left behind, e.g. %s", n, prefix + 4, first);
}

/* Builds the command for backend b with p ranks; extra conform args after. */
static void conf_run(const char *b, int p, const char *conf_case, int transport_timeout,
                     int bound_ms, pvrt_result *res)
{
    static char run[512], prog[512], np[16], tmo[32], xenv[48];
    char *argv[32];
    int a = 0;
    pvrt_build_path(run, sizeof run, "bin/pvr-run");
    pvrt_build_path(prog, sizeof prog, "tests/progs/conform");
    snprintf(np, sizeof np, "%d", p);
    snprintf(tmo, sizeof tmo, "%d", transport_timeout);
    if (strcmp(b, "mpi") == 0) {
        snprintf(xenv, sizeof xenv, "PVR_TIMEOUT_MS=%d", transport_timeout);
        argv[a++] = "mpirun";
        argv[a++] = "--oversubscribe";
        argv[a++] = "-np";
        argv[a++] = np;
        argv[a++] = "-x";
        argv[a++] = xenv;
    } else {
        argv[a++] = run;
        argv[a++] = "-n";
        argv[a++] = np;
        argv[a++] = "-t";
        argv[a++] = (char *)b;
        argv[a++] = "--timeout";
        argv[a++] = tmo;
        /* the survivors of the kill case must outlive pvr-run's SIGTERM
         * long enough for the transport itself to report the loss */
        argv[a++] = "--grace";
        argv[a++] = "15000";
        argv[a++] = "--";
    }
    argv[a++] = prog;
    argv[a++] = "--backend";
    argv[a++] = (char *)b;
    if (conf_case) {
        argv[a++] = "--case";
        argv[a++] = (char *)conf_case;
    }
    argv[a] = NULL;
    {
        char *mpienv[8];
        char *const *base = pvrt_mpi_env();
        int e = 0;
        static char tenv[48];
        snprintf(tenv, sizeof tenv, "PVR_TIMEOUT_MS=%d", transport_timeout);
        while (base[e] && e < 6) {
            mpienv[e] = base[e];
            e++;
        }
        mpienv[e++] = tenv;
        mpienv[e] = NULL;
        cr_assert_eq(pvrt_run(argv, mpienv, bound_ms, res), 0, "could not start %s", argv[0]);
    }
}

ParameterizedTestParameters(transport, conformance)
{
    static struct conf_param params[] = {
        {"shm", 1}, {"shm", 2}, {"shm", 3}, {"shm", 4}, {"shm", 8},
        {"zmq", 1}, {"zmq", 2}, {"zmq", 3}, {"zmq", 4}, {"zmq", 8},
        {"mpi", 1}, {"mpi", 2}, {"mpi", 3}, {"mpi", 4}, {"mpi", 8},
    };
    return cr_make_param_array(struct conf_param, params, sizeof params / sizeof params[0]);
}

ParameterizedTest(struct conf_param *prm, transport, conformance, .timeout = 180)
{
    pvrt_result r;
    conf_skip_unavailable(prm->backend);
    conf_run(prm->backend, prm->p, NULL, 20000, CONF_BOUND_MS, &r);
    cr_log_info("%s p=%d: exit %d in %.0f ms", prm->backend, prm->p, r.exit_code, r.elapsed_ms);
    cr_expect(!r.timed_out, "%s p=%d: no end within %d ms; output:\n%s", prm->backend, prm->p,
              CONF_BOUND_MS, r.out);
    cr_expect_eq(r.exit_code, 0, "%s p=%d: conform exit %d; output:\n%s", prm->backend, prm->p,
                 r.exit_code, r.out);
    conf_assert_no_segments(r.out);
    pvrt_result_free(&r);
}

static int conf_count(const char *hay, const char *needle)
{
    int n = 0;
    for (const char *p = hay; p && (p = strstr(p, needle)) != NULL; p += strlen(needle)) n++;
    return n;
}

ParameterizedTestParameters(transport, kill)
{
    static struct conf_param params[] = {{"shm", 3}, {"zmq", 3}, {"mpi", 3}};
    return cr_make_param_array(struct conf_param, params, sizeof params / sizeof params[0]);
}

ParameterizedTest(struct conf_param *prm, transport, kill, .timeout = 120)
{
    pvrt_result r;
    conf_skip_unavailable(prm->backend);
    conf_run(prm->backend, prm->p, "kill", KILL_TIMEOUT_MS, 60000, &r);
    cr_log_info("%s kill: exit %d in %.0f ms", prm->backend, r.exit_code, r.elapsed_ms);
    cr_assert(!r.timed_out, "%s kill: the job hung (killed after 60 s); output:\n%s", prm->backend, r.out);
    cr_expect(r.elapsed_ms < KILL_TIMEOUT_MS + KILL_SLACK_MS,
              "%s kill: took %.0f ms, more than timeout %d + slack %d; output:\n%s", prm->backend,
              r.elapsed_ms, KILL_TIMEOUT_MS, KILL_SLACK_MS, r.out);
    cr_expect_neq(r.exit_code, 0, "%s kill: job exit 0 although a rank was killed", prm->backend);
    if (strcmp(prm->backend, "mpi") != 0) {
        /* pvr-run forwards the first failure: rank 2's SIGKILL. */
        cr_expect_eq(r.exit_code, 128 + 9, "%s kill: pvr-run exit %d, want 137; output:\n%s",
                     prm->backend, r.exit_code, r.out);
        cr_expect(strstr(r.out, "rank 2 killed by signal 9") != NULL,
                  "%s kill: pvr-run did not report rank 2's signal; output:\n%s", prm->backend, r.out);
        cr_expect(strstr(r.out, "rank 0 exited with status 3") && strstr(r.out, "rank 1 exited with status 3"),
                  "%s kill: a survivor did not report the expected error (exit 3); output:\n%s",
                  prm->backend, r.out);
        cr_expect_eq(conf_count(r.out, "kill: expected error"), 2,
                     "%s kill: want 2 survivor reports; output:\n%s", prm->backend, r.out);
    }
    conf_assert_no_segments(r.out);
    pvrt_result_free(&r);
}
