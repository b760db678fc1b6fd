/*
 * shm_jobs.c - the shm segment's identity and lifetime across processes:
 *   - two jobs that share a job id (PVR_JOB) do not mix their ranks: a
 *     rank of the second job (another PVR_TOKEN) is refused by the first
 *     job's segment, its rank 0 finds the id in use, and the first job
 *     then starts and exchanges as if nothing happened;
 *   - a rank killed during startup leaves no /dev/shm segment when a rank
 *     of its job survives it (the survivor unlinks the name).
 * Rank 0 of the first job runs in a forked child; the test is the other
 * rank. Every child is killed and reaped by the test, every segment of
 * the test's job ids is checked (and removed, failing the test) at the end.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "pvr/transport.h"
#include "support/launch.h"

/* The segment's first word, written last by rank 0 (transports/shm). */
#define JOBS_SHM_MAGIC 0x50565253484d3031ull

static void jobs_skip_no_shm(void)
{
    if (!pvr_transport_available("shm")) cr_skip_test("backend shm is not built in");
}

static void jobs_sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

/* 1 once /dev/shm/pvr-<job> exists and rank 0 has written its magic word
 * (so rank 0 is registered); waits at most bound_ms. */
static int jobs_wait_initialised(const char *job, int bound_ms)
{
    char name[160];
    snprintf(name, sizeof name, "/pvr-%s", job);
    for (int waited = 0; waited < bound_ms; waited += 10) {
        int fd = shm_open(name, O_RDONLY, 0);
        if (fd >= 0) {
            uint64_t magic = 0;
            ssize_t n = pread(fd, &magic, sizeof magic, 0);
            close(fd);
            if (n == (ssize_t)sizeof magic && magic == JOBS_SHM_MAGIC) return 1;
        }
        jobs_sleep_ms(10);
    }
    return 0;
}

static int jobs_segments(const char *job, int remove)
{
    char prefix[160], first[256];
    int n;
    snprintf(prefix, sizeof prefix, "pvr-%s", job);
    n = pvrt_shm_count(prefix, first, sizeof first);
    if (n && remove) {
        char name[300];
        snprintf(name, sizeof name, "/%s", first);
        shm_unlink(name);
    }
    return n;
}

static void jobs_cfg(pvr_transport_config *cfg, const char *job, int rank, int size, const char *token,
                     int timeout_ms)
{
    pvr_transport_config_default(cfg);
    cfg->rank = rank;
    cfg->size = size;
    cfg->job = job;
    cfg->token = token;
    cfg->timeout_ms = timeout_ms;
}

/* Rank 0 in a child: open, receive an int on tag 5, send it + 1 back,
 * barrier, close. Exit 0 when all of it worked, else the failing step. */
static pid_t jobs_fork_rank0(const char *job, int size, const char *token)
{
    pid_t pid = fork();
    if (pid == 0) {
        pvr_transport_config cfg;
        pvr_transport *t = NULL;
        pvr_err err;
        int v = 0, rc = 0;
        size_t len = 0;
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        jobs_cfg(&cfg, job, 0, size, token, 20000);
        if (pvr_transport_open("shm", &cfg, &t, &err) != PVR_OK) _exit(2);
        if (pvr_recv(t, 1, 5, &v, sizeof v, &len) != PVR_OK || len != sizeof v) rc = 3;
        v++;
        if (!rc && pvr_send(t, 1, 5, &v, sizeof v) != PVR_OK) rc = 4;
        if (!rc && pvr_barrier(t) != PVR_OK) rc = 5;
        pvr_transport_close(t);
        _exit(rc);
    }
    return pid;
}

Test(shm_jobs, same_job_id_other_token_is_refused_and_first_job_unharmed, .timeout = 60)
{
    static const char ta[] = "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa", tb[] = "bbbbbbbbbbbbbbbbbbbbbbbbbbbbbbbb";
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64];
    pvr_status s;
    pid_t a0;
    int st = 0, v = 41;
    size_t len = 0;
    jobs_skip_no_shm();
    snprintf(job, sizeof job, "jobs-twin-%ld", (long)getpid());
    a0 = jobs_fork_rank0(job, 2, ta);
    cr_assert(a0 > 0);
    if (!jobs_wait_initialised(job, 20000)) {
        kill(a0, SIGKILL);
        waitpid(a0, NULL, 0);
        jobs_segments(job, 1);
        cr_assert_fail("rank 0 of the first job never initialised its segment");
    }

    /* the second job's rank 1 finds the first job's segment: refused */
    jobs_cfg(&cfg, job, 1, 2, tb, 3000);
    err.msg[0] = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_expect_eq(s, PVR_ESTATE, "a rank of another job (other token) gave %s: %s", pvr_status_name(s), err.msg);
    cr_expect(strstr(err.msg, "another job") && strstr(err.msg, job), "message should say another job uses '%s': %s",
              job, err.msg);
    if (s == PVR_OK) pvr_transport_close(t);
    t = NULL;

    /* the second job's rank 0: the id is taken */
    jobs_cfg(&cfg, job, 0, 2, tb, 3000);
    err.msg[0] = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_expect_eq(s, PVR_ESTATE, "a second rank 0 gave %s: %s", pvr_status_name(s), err.msg);
    cr_expect(strstr(err.msg, "in use") && strstr(err.msg, "/dev/shm"), "message should say the id is in use: %s",
              err.msg);
    if (s == PVR_OK) pvr_transport_close(t);
    t = NULL;

    /* the first job's own rank 1 joins and the job works: nobody took its
     * slot or marked it closed */
    jobs_cfg(&cfg, job, 1, 2, ta, 20000);
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_expect_eq(s, PVR_OK, "the first job's rank 1: %s: %s", pvr_status_name(s), err.msg);
    if (s == PVR_OK) {
        cr_expect_eq(pvr_send(t, 0, 5, &v, sizeof v), PVR_OK, "%s", pvr_transport_errmsg(t));
        cr_expect_eq(pvr_recv(t, 0, 5, &v, sizeof v, &len), PVR_OK, "%s", pvr_transport_errmsg(t));
        cr_expect_eq(v, 42, "reply %d", v);
        cr_expect_eq(pvr_barrier(t), PVR_OK, "%s", pvr_transport_errmsg(t));
        pvr_transport_close(t);
    } else {
        kill(a0, SIGKILL);
    }
    waitpid(a0, &st, 0);
    cr_expect(WIFEXITED(st) && WEXITSTATUS(st) == 0, "the first job's rank 0 failed (status %d)", st);
    cr_expect_eq(jobs_segments(job, 1), 0, "a segment of job %s is left", job);
}

/* Starts rank 0 of a job of `size` ranks in a child and kills it once its
 * segment is initialised (rank 0 is then in the startup barrier). */
static void jobs_rank0_killed(const char *job, int size)
{
    pid_t a0 = jobs_fork_rank0(job, size, NULL);
    cr_assert(a0 > 0);
    if (!jobs_wait_initialised(job, 20000)) {
        kill(a0, SIGKILL);
        waitpid(a0, NULL, 0);
        jobs_segments(job, 1);
        cr_assert_fail("rank 0 never initialised its segment");
    }
    kill(a0, SIGKILL);
    waitpid(a0, NULL, 0);
    cr_assert_eq(jobs_segments(job, 0), 1, "the name should still be there before rank 1 comes");
}

/* p = 3, rank 2 never comes: rank 0 dies in the startup barrier, rank 1
 * finds it gone there, and its open fails; the name must go with it. */
Test(shm_jobs, rank_killed_in_startup_leaves_no_segment_when_a_peer_survives, .timeout = 60)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64];
    pvr_status s;
    jobs_skip_no_shm();
    snprintf(job, sizeof job, "jobs-startup-%ld", (long)getpid());
    jobs_rank0_killed(job, 3);
    jobs_cfg(&cfg, job, 1, 3, NULL, 5000);
    err.msg[0] = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_expect_eq(s, PVR_EPEERLOST, "rank 1 with rank 0 dead in startup gave %s: %s", pvr_status_name(s), err.msg);
    cr_expect(strstr(err.msg, "rank 0") != NULL, "message should name rank 0: %s", err.msg);
    if (s == PVR_OK) pvr_transport_close(t);
    cr_expect_eq(jobs_segments(job, 1), 0, "the surviving rank left /dev/shm/pvr-%s behind", job);
}

/* p = 2: rank 0 counted itself in the startup barrier and died before it
 * could unlink the name; rank 1 completes the barrier, so every rank has
 * the segment mapped, and rank 1 unlinks it (not only rank 0 does). The
 * next call finds rank 0 gone. */
Test(shm_jobs, rank0_killed_after_arriving_leaves_no_segment, .timeout = 60)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64];
    pvr_status s;
    int v = 0;
    size_t len;
    jobs_skip_no_shm();
    snprintf(job, sizeof job, "jobs-arrived-%ld", (long)getpid());
    jobs_rank0_killed(job, 2);
    jobs_cfg(&cfg, job, 1, 2, NULL, 5000);
    err.msg[0] = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_expect_eq(s, PVR_OK, "rank 1: %s: %s", pvr_status_name(s), err.msg);
    cr_expect_eq(jobs_segments(job, 1), 0, "/dev/shm/pvr-%s is left after every rank mapped it", job);
    if (s == PVR_OK) {
        s = pvr_recv(t, 0, 1, &v, sizeof v, &len);
        cr_expect_eq(s, PVR_EPEERLOST, "recv from the dead rank 0 gave %s: %s", pvr_status_name(s),
                     pvr_transport_errmsg(t));
        pvr_transport_close(t);
    }
}
