/*
 * test_config.c - the transport configuration (pvr_transport_config_env:
 * one reader and parser of the PVR_* transport variables) and the default
 * render threads per rank.
 *
 *   parser_refuses        malformed and out-of-range values of every knob are
 *                         PVR_EINVAL naming the variable and the value, and
 *                         leave the config untouched
 *   parser_takes          well-formed values land in their fields, with
 *                         the documented mapping (PVR_SHM_SPIN_US=0: never,
 *                         PVR_MPI_NO_SHARED=1: mpi_shared off, ...)
 *   fields_win            a set field is not overwritten, even by a bad
 *                         variable; a set field out of range is refused by
 *                         its field name
 *   backend_filter        another backend's variable is not read (a bad
 *                         PVR_ZMQ_QUEUE_MB does not stop shm or loop)
 *   endpoints_or_hosts    PVR_ENDPOINTS and PVR_HOSTS_FILE: one or the other
 *   open_refuses_bad_env  pvr_transport_open goes through the parser
 *   field_takes_effect    cfg.zmq_curve turns CURVE on (and off against
 *                         PVR_ZMQ_CURVE=1); cfg.hosts_file is the file zmq
 *                         reads
 *   zmq_node_by_host      two zmq ranks on loopback are one host of two
 *   threads_share         pvr_threads_share splits the cores: sum = cores,
 *                         shares differ by at most one, never 0
 *   loop_node_threads     ranks of a loop job are all on one host; their
 *                         contexts' default threads add up to the CPUs the
 *                         process may use (sched_getaffinity), an explicit
 *                         count wins
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <pthread.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pvr/pvr.h"
#include "pvr/loop.h"
#include "support/launch.h"
#ifdef PVR_WITH_ZMQ
#include "../../transports/zmq/zmq_internal.h"
#endif

#define TOKEN "00112233445566778899aabbccddeeff"

static const char *const all_vars[] = {"PVR_RANK",        "PVR_SIZE",          "PVR_TIMEOUT_MS", "PVR_JOB",
                                       "PVR_TOKEN",       "PVR_ENDPOINTS",     "PVR_HOSTS_FILE", "PVR_SHM_SPIN_US",
                                       "PVR_MPI_NO_SHARED", "PVR_ZMQ_CURVE",   "PVR_ZMQ_IPC",    "PVR_ZMQ_QUEUE_MB",
                                       NULL};

static void cfg_clean_env(void)
{
    for (int i = 0; all_vars[i]; i++) unsetenv(all_vars[i]);
}

TestSuite(config, .init = cfg_clean_env, .timeout = 60);

Test(config, parser_refuses)
{
    static const struct {
        const char *var, *value;
    } bad[] = {
        {"PVR_SHM_SPIN_US", "fast"},     {"PVR_SHM_SPIN_US", "-1"},      {"PVR_SHM_SPIN_US", "1000001"},
        {"PVR_SHM_SPIN_US", "2.5"},      {"PVR_SHM_SPIN_US", " 7"},      {"PVR_MPI_NO_SHARED", "yes"},
        {"PVR_MPI_NO_SHARED", "2"},      {"PVR_ZMQ_CURVE", "true"},      {"PVR_ZMQ_CURVE", "01"},
        {"PVR_ZMQ_IPC", "on"},           {"PVR_ZMQ_QUEUE_MB", "0"},      {"PVR_ZMQ_QUEUE_MB", "lots"},
        {"PVR_ZMQ_QUEUE_MB", "1048577"}, {"PVR_ZMQ_QUEUE_MB", "99999999999999999999"},
        {"PVR_TIMEOUT_MS", "0"},         {"PVR_TIMEOUT_MS", "10s"},      {"PVR_SIZE", "x"},
        {"PVR_SIZE", "0"},               {"PVR_RANK", "1.5"},            {"PVR_RANK", "-2"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        pvr_transport_config cfg, before;
        pvr_err err;
        pvr_status s;
        pvr_transport_config_default(&cfg);
        before = cfg;
        memset(&err, 0, sizeof err);
        setenv(bad[i].var, bad[i].value, 1);
        s = pvr_transport_config_env(&cfg, NULL, &err);
        unsetenv(bad[i].var);
        cr_expect_eq(s, PVR_EINVAL, "%s='%s' was taken (status %s)", bad[i].var, bad[i].value, pvr_status_name(s));
        cr_expect(strstr(err.msg, bad[i].var) != NULL, "%s='%s': message does not name it: %s", bad[i].var,
                  bad[i].value, err.msg);
        {
            /* the value, as given (quoted) */
            char q[64];
            snprintf(q, sizeof q, "'%s'", bad[i].value);
            cr_expect(strstr(err.msg, q) != NULL, "%s='%s': message does not show the value: %s", bad[i].var,
                      bad[i].value, err.msg);
        }
        cr_expect(memcmp(&cfg, &before, sizeof cfg) == 0, "%s='%s': the config was changed", bad[i].var,
                  bad[i].value);
    }
}

Test(config, parser_takes)
{
    pvr_transport_config cfg;
    pvr_err err;
    setenv("PVR_RANK", "3", 1);
    setenv("PVR_SIZE", "8", 1);
    setenv("PVR_TIMEOUT_MS", "1234", 1);
    setenv("PVR_JOB", "job-x", 1);
    setenv("PVR_SHM_SPIN_US", "250", 1);
    setenv("PVR_MPI_NO_SHARED", "1", 1);
    setenv("PVR_ZMQ_CURVE", "1", 1);
    setenv("PVR_ZMQ_IPC", "0", 1);
    setenv("PVR_ZMQ_QUEUE_MB", "8", 1);
    pvr_transport_config_default(&cfg);
    cr_assert_eq(pvr_transport_config_env(&cfg, NULL, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(cfg.rank, 3);
    cr_expect_eq(cfg.size, 8);
    cr_expect_eq(cfg.timeout_ms, 1234);
    cr_expect_str_eq(cfg.job, "job-x");
    cr_expect_eq(cfg.shm_spin_us, 250);
    cr_expect_eq(cfg.mpi_shared, PVR_KNOB_OFF);
    cr_expect_eq(cfg.zmq_curve, PVR_KNOB_ON);
    cr_expect_eq(cfg.zmq_ipc, PVR_KNOB_OFF);
    cr_expect_eq(cfg.zmq_queue_mb, 8);

    /* the other ends of the ranges, and the inverted ones */
    setenv("PVR_SHM_SPIN_US", "0", 1);
    setenv("PVR_MPI_NO_SHARED", "0", 1);
    setenv("PVR_ZMQ_CURVE", "0", 1);
    setenv("PVR_ZMQ_IPC", "1", 1);
    setenv("PVR_ZMQ_QUEUE_MB", "1048576", 1);
    pvr_transport_config_default(&cfg);
    cr_assert_eq(pvr_transport_config_env(&cfg, NULL, &err), PVR_OK, "%s", err.msg);
    cr_expect_lt(cfg.shm_spin_us, 0, "PVR_SHM_SPIN_US=0 is 'never spin' (< 0), got %d", cfg.shm_spin_us);
    cr_expect_eq(cfg.mpi_shared, PVR_KNOB_ON);
    cr_expect_eq(cfg.zmq_curve, PVR_KNOB_OFF);
    cr_expect_eq(cfg.zmq_ipc, PVR_KNOB_ON);
    cr_expect_eq(cfg.zmq_queue_mb, 1048576);

    /* nothing set: every knob stays unset (0), rank -1 */
    cfg_clean_env();
    pvr_transport_config_default(&cfg);
    cr_assert_eq(pvr_transport_config_env(&cfg, NULL, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(cfg.rank, -1);
    cr_expect_eq(cfg.size, 0);
    cr_expect_eq(cfg.shm_spin_us, 0);
    cr_expect_eq(cfg.mpi_shared, 0);
    cr_expect_eq(cfg.zmq_queue_mb, 0);
    cr_expect_null(cfg.job);
    cr_expect_null(cfg.hosts_file);
}

Test(config, fields_win)
{
    pvr_transport_config cfg;
    pvr_err err;
    setenv("PVR_ZMQ_QUEUE_MB", "8", 1);
    setenv("PVR_ZMQ_CURVE", "1", 1);
    setenv("PVR_SHM_SPIN_US", "fast", 1); /* bad, but never read: the field is set */
    setenv("PVR_TIMEOUT_MS", "5000", 1);
    setenv("PVR_JOB", "from-env", 1);
    pvr_transport_config_default(&cfg);
    cfg.zmq_queue_mb = 4;
    cfg.zmq_curve = PVR_KNOB_OFF;
    cfg.shm_spin_us = 10;
    cfg.timeout_ms = 700;
    cfg.job = "mine";
    cr_assert_eq(pvr_transport_config_env(&cfg, NULL, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(cfg.zmq_queue_mb, 4);
    cr_expect_eq(cfg.zmq_curve, PVR_KNOB_OFF);
    cr_expect_eq(cfg.shm_spin_us, 10);
    cr_expect_eq(cfg.timeout_ms, 700);
    cr_expect_str_eq(cfg.job, "mine");

    /* set fields out of range are refused, by field name */
    pvr_transport_config_default(&cfg);
    cfg.zmq_queue_mb = 2 << 20;
    memset(&err, 0, sizeof err);
    cr_expect_eq(pvr_transport_config_env(&cfg, "zmq", &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "zmq_queue_mb") != NULL, "%s", err.msg);
    pvr_transport_config_default(&cfg);
    cfg.zmq_ipc = 7;
    memset(&err, 0, sizeof err);
    cr_expect_eq(pvr_transport_config_env(&cfg, "zmq", &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "zmq_ipc") != NULL, "%s", err.msg);
    pvr_transport_config_default(&cfg);
    cfg.shm_spin_us = 2000000;
    memset(&err, 0, sizeof err);
    cr_expect_eq(pvr_transport_config_env(&cfg, "shm", &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "shm_spin_us") != NULL, "%s", err.msg);
    /* never spin, explicitly */
    pvr_transport_config_default(&cfg);
    cfg.shm_spin_us = -1;
    unsetenv("PVR_SHM_SPIN_US");
    cr_expect_eq(pvr_transport_config_env(&cfg, "shm", &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(cfg.shm_spin_us, -1);
    cr_expect_eq(pvr_transport_config_env(NULL, NULL, &err), PVR_EINVAL);
}

Test(config, backend_filter)
{
    pvr_transport_config cfg;
    pvr_err err;
    setenv("PVR_ZMQ_QUEUE_MB", "lots", 1);
    setenv("PVR_MPI_NO_SHARED", "maybe", 1);
    setenv("PVR_SHM_SPIN_US", "40", 1);
    pvr_transport_config_default(&cfg);
    cr_expect_eq(pvr_transport_config_env(&cfg, "shm", &err), PVR_OK, "shm read another backend's knob: %s",
                 err.msg);
    cr_expect_eq(cfg.shm_spin_us, 40);
    cr_expect_eq(cfg.zmq_queue_mb, 0);
    pvr_transport_config_default(&cfg);
    cr_expect_eq(pvr_transport_config_env(&cfg, "loop", &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(cfg.shm_spin_us, 0, "loop took shm's knob");
    pvr_transport_config_default(&cfg);
    cr_expect_eq(pvr_transport_config_env(&cfg, "zmq", &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "PVR_ZMQ_QUEUE_MB") != NULL, "%s", err.msg);
    pvr_transport_config_default(&cfg);
    cr_expect_eq(pvr_transport_config_env(&cfg, "mpi", &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "PVR_MPI_NO_SHARED") && strstr(err.msg, "'maybe'"), "%s", err.msg);
}

Test(config, endpoints_or_hosts)
{
    pvr_transport_config cfg;
    pvr_err err;
    setenv("PVR_ENDPOINTS", "127.0.0.1:5000,127.0.0.1:5001", 1);
    setenv("PVR_HOSTS_FILE", "/env/hosts", 1);
    /* both in the environment: endpoints, as zmq always preferred them */
    pvr_transport_config_default(&cfg);
    cr_assert_eq(pvr_transport_config_env(&cfg, "zmq", &err), PVR_OK, "%s", err.msg);
    cr_expect_str_eq(cfg.endpoints, "127.0.0.1:5000,127.0.0.1:5001");
    cr_expect_null(cfg.hosts_file);
    /* an explicit hosts file shuts PVR_ENDPOINTS out */
    pvr_transport_config_default(&cfg);
    cfg.hosts_file = "/mine/hosts";
    cr_assert_eq(pvr_transport_config_env(&cfg, "zmq", &err), PVR_OK, "%s", err.msg);
    cr_expect_null(cfg.endpoints);
    cr_expect_str_eq(cfg.hosts_file, "/mine/hosts");
    /* explicit endpoints shut PVR_HOSTS_FILE out */
    pvr_transport_config_default(&cfg);
    cfg.endpoints = "127.0.0.1:7000";
    cr_assert_eq(pvr_transport_config_env(&cfg, "zmq", &err), PVR_OK, "%s", err.msg);
    cr_expect_str_eq(cfg.endpoints, "127.0.0.1:7000");
    cr_expect_null(cfg.hosts_file);
    /* the hosts file alone */
    unsetenv("PVR_ENDPOINTS");
    pvr_transport_config_default(&cfg);
    cr_assert_eq(pvr_transport_config_env(&cfg, "zmq", &err), PVR_OK, "%s", err.msg);
    cr_expect_str_eq(cfg.hosts_file, "/env/hosts");
}

Test(config, open_refuses_bad_env)
{
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_transport_config cfg;
    if (!pvr_transport_available("shm")) cr_skip_test("shm not built in");
    pvr_transport_config_default(&cfg);
    cfg.rank = 0;
    cfg.size = 1;
    setenv("PVR_SHM_SPIN_US", "fast", 1);
    memset(&err, 0, sizeof err);
    cr_expect_eq(pvr_transport_open("shm", &cfg, &t, &err), PVR_EINVAL);
    cr_expect_null(t);
    cr_expect(strstr(err.msg, "PVR_SHM_SPIN_US") && strstr(err.msg, "'fast'"), "%s", err.msg);
    /* the same variable does not concern loop */
    cr_assert_eq(pvr_transport_open("loop", &cfg, &t, &err), PVR_OK, "%s", err.msg);
    pvr_transport_close(t);
    /* and a good one opens shm */
    setenv("PVR_SHM_SPIN_US", "0", 1);
    cr_assert_eq(pvr_transport_open("shm", &cfg, &t, &err), PVR_OK, "%s", err.msg);
    pvr_transport_close(t);
}

#ifdef PVR_WITH_ZMQ
static pvr_status zmq1(int curve, const char *hosts_file, int size, pvr_transport **t, pvr_err *err)
{
    pvr_transport_config cfg;
    pvr_transport_config_default(&cfg);
    cfg.rank = 0;
    cfg.size = size;
    cfg.job = "config-test";
    cfg.token = TOKEN;
    cfg.timeout_ms = 2000;
    cfg.zmq_curve = curve;
    cfg.hosts_file = hosts_file;
    memset(err, 0, sizeof *err);
    return pvr_transport_open("zmq", &cfg, t, err);
}
#endif

Test(config, field_takes_effect)
{
#ifdef PVR_WITH_ZMQ
    pvr_transport *t = NULL;
    pvr_err err;
    /* a job of one opens no sockets, but chooses its security */
    cr_assert_eq(zmq1(PVR_KNOB_ON, NULL, 1, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvri_zmq_curve(t), 1);
    cr_expect_str_eq(pvri_zmq_security(t), "CURVE");
    pvr_transport_close(t);
    /* the field beats PVR_ZMQ_CURVE=1 */
    setenv("PVR_ZMQ_CURVE", "1", 1);
    cr_assert_eq(zmq1(PVR_KNOB_OFF, NULL, 1, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvri_zmq_curve(t), 0);
    cr_expect_str_eq(pvri_zmq_security(t), "PLAIN");
    pvr_transport_close(t);
    /* unset: the variable */
    cr_assert_eq(zmq1(0, NULL, 1, &t, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvri_zmq_curve(t), 1);
    pvr_transport_close(t);
    unsetenv("PVR_ZMQ_CURVE");
    /* cfg.hosts_file is the file zmq reads, over PVR_HOSTS_FILE */
    setenv("PVR_HOSTS_FILE", "/nonexistent/from-env", 1);
    cr_expect_eq(zmq1(0, "/nonexistent/from-field", 2, &t, &err), PVR_ENOENT, "%s", err.msg);
    cr_expect_null(t);
    cr_expect(strstr(err.msg, "/nonexistent/from-field") != NULL, "%s", err.msg);
    cr_expect_eq(zmq1(0, NULL, 2, &t, &err), PVR_ENOENT, "%s", err.msg);
    cr_expect(strstr(err.msg, "/nonexistent/from-env") != NULL, "%s", err.msg);
    unsetenv("PVR_HOSTS_FILE");
#else
    cr_skip_test("zmq not built in");
#endif
}

#ifdef PVR_WITH_ZMQ
typedef struct zmq_rank {
    const char *eps;
    int rank;
    pvr_status st;
    int node_size, node_rank;
    char msg[PVR_ERR_MAX];
} zmq_rank;

static void *zmq_rank_main(void *p)
{
    zmq_rank *z = p;
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    memset(&err, 0, sizeof err);
    pvr_transport_config_default(&cfg);
    cfg.rank = z->rank;
    cfg.size = 2;
    cfg.job = "config-node";
    cfg.token = TOKEN;
    cfg.endpoints = z->eps;
    cfg.timeout_ms = 60000;
    z->st = pvr_transport_open("zmq", &cfg, &t, &err);
    snprintf(z->msg, sizeof z->msg, "%s", err.msg);
    z->node_size = pvr_transport_node_size(t);
    z->node_rank = pvr_transport_node_rank(t);
    if (t) pvr_barrier(t);
    pvr_transport_close(t);
    return NULL;
}
#endif

/* zmq counts the ranks whose endpoints name this host: two on loopback are
 * one host of two ranks */
Test(config, zmq_node_by_host)
{
#ifdef PVR_WITH_ZMQ
    char eps[128];
    pthread_t th[2];
    zmq_rank z[2];
    int p0 = pvrt_free_port(), p1 = pvrt_free_port();
    cr_assert(p0 > 0 && p1 > 0 && p0 != p1);
    snprintf(eps, sizeof eps, "127.0.0.1:%d,127.0.0.1:%d", p0, p1);
    for (int r = 0; r < 2; r++) {
        memset(&z[r], 0, sizeof z[r]);
        z[r].eps = eps;
        z[r].rank = r;
        cr_assert_eq(pthread_create(&th[r], NULL, zmq_rank_main, &z[r]), 0);
    }
    for (int r = 0; r < 2; r++) pthread_join(th[r], NULL);
    for (int r = 0; r < 2; r++) {
        cr_assert_eq(z[r].st, PVR_OK, "rank %d: %s", r, z[r].msg);
        cr_expect_eq(z[r].node_size, 2, "rank %d: node size %d", r, z[r].node_size);
        cr_expect_eq(z[r].node_rank, r, "rank %d: node rank %d", r, z[r].node_rank);
    }
#else
    cr_skip_test("zmq not built in");
#endif
}

Test(config, threads_share)
{
    for (int cores = 1; cores <= 64; cores++)
        for (int ns = 1; ns <= 12; ns++) {
            int sum = 0, lo = 1 << 30, hi = 0;
            for (int r = 0; r < ns; r++) {
                int s = pvr_threads_share(cores, ns, r);
                cr_assert_geq(s, 1, "cores %d, %d ranks: rank %d gets %d", cores, ns, r, s);
                sum += s;
                if (s < lo) lo = s;
                if (s > hi) hi = s;
            }
            /* every core used once when there are enough; one each when not */
            cr_expect_eq(sum, cores >= ns ? cores : ns, "cores %d over %d ranks: sum %d", cores, ns, sum);
            cr_expect_leq(hi - lo, 1, "cores %d over %d ranks: shares %d..%d", cores, ns, lo, hi);
        }
    /* nonsense in, still at least one thread */
    cr_expect_eq(pvr_threads_share(0, 0, 0), 1);
    cr_expect_eq(pvr_threads_share(8, 2, 5), 4);
    cr_expect_eq(pvr_threads_default(NULL) >= 1, 1);
}

Test(config, loop_node_threads)
{
    enum { P = 3 };
    pvr_loop_job *job = NULL;
    pvr_transport *t[P] = {0};
    pvr_ctx *ctx[P] = {0};
    pvr_err err;
    cpu_set_t set;
    int cpus, sum = 0;
    if (getenv("OMP_NUM_THREADS")) cr_skip_test("OMP_NUM_THREADS is set: the user's count stands");
    CPU_ZERO(&set);
    cr_assert_eq(sched_getaffinity(0, sizeof set, &set), 0);
    cpus = CPU_COUNT(&set);
    cr_assert_eq(pvr_loop_job_create(P, 0, &job), PVR_OK);
    for (int r = 0; r < P; r++) {
        pvr_transport_config cfg;
        pvr_transport_config_default(&cfg);
        cfg.rank = r;
        cfg.size = P;
        cfg.loop_job = job;
        cr_assert_eq(pvr_transport_open("loop", &cfg, &t[r], &err), PVR_OK, "%s", err.msg);
        cr_expect_eq(pvr_transport_node_size(t[r]), P);
        cr_expect_eq(pvr_transport_node_rank(t[r]), r);
        cr_assert_eq(pvr_ctx_create(t[r], NULL, &ctx[r], &err), PVR_OK, "%s", err.msg);
        sum += pvr_ctx_threads(ctx[r]);
    }
    /* the job's ranks share the process's CPUs, none left idle */
    cr_expect_eq(sum, cpus >= P ? cpus : P, "%d ranks on %d CPUs take %d threads in all", P, cpus, sum);
    /* one process alone takes every CPU */
    cr_expect_eq(pvr_threads_default(NULL), cpus);
    /* an explicit count wins */
    pvr_ctx_set_threads(ctx[1], 5);
    cr_expect_eq(pvr_ctx_threads(ctx[1]), 5);
    pvr_ctx_set_threads(ctx[1], 0);
    cr_expect_eq(pvr_ctx_threads(ctx[1]), pvr_threads_share(cpus, P, 1));
    for (int r = 0; r < P; r++) {
        pvr_ctx_destroy(ctx[r]);
        pvr_transport_close(t[r]);
    }
    pvr_loop_job_release(job);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
    cr_expect_eq(pvr_transport_node_size(NULL), 1);
    cr_expect_eq(pvr_transport_node_rank(NULL), 0);
}
