/*
 * test_faults.c - kill -9 of one rank mid-frame, under every backend.
 *
 * A 4-rank job renders builtin:ml:64 for up to 100000 frames, rank 0
 * writing every frame to its own PNG (f%06d.png), with PVR_TIMEOUT_MS=5000.
 * Once frames are being written, rank 2 gets SIGKILL. Then:
 *   - the job ends within the timeout plus slack, with a non-zero status;
 *   - its output names the lost rank ("rank 2");
 *   - no process of the job remains (every process carrying this test's
 *     PVRT_FAULT marker in its environment is gone);
 *   - no /dev/shm/pvr-<job>* segment remains;
 *   - every image in the output folder is complete (reads back at full
 *     size) and no temporary ".f*.tmp-*" file is left: rank 0 writes
 *     through temp + rename, so a kill can never leave half a PNG.
 *
 * Two ways to start the job:
 *   launcher: pvr-run (shm, zmq) or mpirun (mpi), as users do. The
 *     launcher ends the survivors itself once it sees rank 2 die, and it
 *     is the one that names the rank.
 *   bare (shm, zmq): the test starts the 4 ranks itself with the variables
 *     pvr-run would set, so nobody ends the survivors: they must notice
 *     the lost peer through the transport, exit non-zero within the
 *     timeout and say which rank was lost, on their own.
 *
 * mpi after a timeout (issue 15, item 4): a rank that timed out must end
 * the job (MPI_Abort), never wait in a collective its peer will not join:
 *   mpmd: the reproducer, one rank rendering 1 frame and the other
 *     3 (mpirun MPMD, PVR_TIMEOUT_MS=8000): rank 0 leaves after frame 0
 *     while rank 1 waits for frame 1's broadcast;
 *   stopped: a 2-rank job rendering for ever, rank 1 gets SIGSTOP: rank 0
 *     times out, and the stopped rank must be ended too.
 * Either way the job ends within the timeout plus slack, non-zero, with a
 * message naming the timeout ("within N ms"), and no process is left.
 *
 * Processes are found through /proc/PID/environ (PVR_RANK or
 * OMPI_COMM_WORLD_RANK, plus the marker); every child gets
 * PR_SET_PDEATHSIG so nothing outlives a crashed test, and whatever is
 * left at the end is killed (and fails the test).
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <criterion/logging.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "pvr/pvr.h"
#include "support/launch.h"

#define FAULT_RANKS 4
#define FAULT_VICTIM 2
#define FAULT_TIMEOUT_MS 5000
#define FAULT_SLACK_MS 15000
#define FAULT_SIZE 48

static double fault_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static void fault_sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

/* Reads /proc/pid/environ; returns the value of name (copied) or -1. */
static int fault_env_of(pid_t pid, const char *name, char *val, size_t cap)
{
    char path[64], buf[65536];
    size_t n = 0, nl = strlen(name);
    ssize_t r;
    int fd;
    snprintf(path, sizeof path, "/proc/%ld/environ", (long)pid);
    if ((fd = open(path, O_RDONLY)) < 0) return -1;
    while (n < sizeof buf - 1 && (r = read(fd, buf + n, sizeof buf - 1 - n)) > 0) n += (size_t)r;
    close(fd);
    buf[n] = 0;
    for (size_t i = 0; i < n;) {
        const char *e = buf + i;
        size_t l = strlen(e);
        if (l > nl && strncmp(e, name, nl) == 0 && e[nl] == '=') {
            snprintf(val, cap, "%s", e + nl + 1);
            return 0;
        }
        i += l + 1;
    }
    return -1;
}

/* pids of live processes whose environment holds PVRT_FAULT=tag. With
 * rankvar, only the one whose rankvar equals rank (returned in *hit). */
static int fault_scan(const char *tag, const char *rankvar, int rank, pid_t *pids, int max, pid_t *hit)
{
    DIR *d = opendir("/proc");
    struct dirent *e;
    int n = 0;
    if (hit) *hit = -1;
    if (!d) return 0;
    while ((e = readdir(d))) {
        char v[128], *end;
        long pid = strtol(e->d_name, &end, 10);
        if (*end || pid <= 0 || pid == getpid()) continue;
        if (fault_env_of((pid_t)pid, "PVRT_FAULT", v, sizeof v) != 0 || strcmp(v, tag) != 0) continue;
        {
            /* zombies of our own children do not count as remaining */
            char sp[64], st[256];
            FILE *f;
            snprintf(sp, sizeof sp, "/proc/%ld/stat", pid);
            if ((f = fopen(sp, "r"))) {
                size_t k = fread(st, 1, sizeof st - 1, f);
                char *rp;
                fclose(f);
                st[k] = 0;
                rp = strrchr(st, ')');
                if (rp && rp[1] == ' ' && rp[2] == 'Z') continue;
            }
        }
        if (n < max && pids) pids[n] = (pid_t)pid;
        n++;
        if (rankvar && hit && fault_env_of((pid_t)pid, rankvar, v, sizeof v) == 0 && atoi(v) == rank) {
            char comm[64] = "";
            FILE *f;
            snprintf(v, sizeof v, "/proc/%ld/comm", pid);
            if ((f = fopen(v, "r"))) {
                if (!fgets(comm, sizeof comm, f)) comm[0] = 0;
                fclose(f);
            }
            if (strncmp(comm, "pvr-render", 10) == 0) *hit = (pid_t)pid;
        }
    }
    closedir(d);
    return n;
}

/* Forks and execs argv with extra env entries, output appended to log.
 * pgid 0: new process group; else joins pgid. */
static pid_t fault_spawn(char *const argv[], char *const env[], const char *log, pid_t pgid)
{
    pid_t pid = fork();
    if (pid < 0) return -1;
    if (pid == 0) {
        int fd = open(log, O_WRONLY | O_CREAT | O_APPEND, 0600);
        setpgid(0, pgid);
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (fd >= 0) {
            dup2(fd, 1);
            dup2(fd, 2);
            close(fd);
        }
        for (int i = 0; env && env[i]; i++) putenv(env[i]);
        execvp(argv[0], argv);
        _exit(127);
    }
    setpgid(pid, pgid ? pgid : pid);
    return pid;
}

/* Waits for pid up to ms; returns 1 when it ended (status in *st). */
static int fault_wait(pid_t pid, double deadline_ms, int *st)
{
    while (fault_now_ms() < deadline_ms) {
        pid_t r = waitpid(pid, st, WNOHANG);
        if (r == pid) return 1;
        if (r < 0 && errno != EINTR) return 1;
        fault_sleep_ms(20);
    }
    return 0;
}

static char *fault_slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    char *buf;
    long n;
    if (!f) return strdup("");
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc((size_t)n + 1);
    if (!buf) {
        fclose(f);
        return strdup("");
    }
    n = (long)fread(buf, 1, (size_t)n, f);
    buf[n] = 0;
    fclose(f);
    return buf;
}

/* Frames written so far; also checks each is complete and that no
 * temporary file is left (when check != 0). */
static int fault_frames(const char *dir, int check)
{
    DIR *d = opendir(dir);
    struct dirent *e;
    int n = 0;
    if (!d) return 0;
    while ((e = readdir(d))) {
        size_t l = strlen(e->d_name);
        if (e->d_name[0] == '.' && strstr(e->d_name, ".tmp-")) {
            if (check) cr_expect(0, "temporary file left behind: %s/%s", dir, e->d_name);
            continue;
        }
        if (l < 5 || strcmp(e->d_name + l - 4, ".png") != 0) continue;
        n++;
        if (check) {
            char p[512];
            pvr_image *img = NULL;
            pvr_err err;
            memset(&err, 0, sizeof err);
            snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
            cr_expect_eq(pvr_image_read(p, &img, &err), PVR_OK, "half-written image %s: %s", p, err.msg);
            if (img) {
                cr_expect_eq(pvr_image_width(img), FAULT_SIZE, "%s", p);
                cr_expect_eq(pvr_image_height(img), FAULT_SIZE, "%s", p);
            }
            pvr_image_destroy(img);
        }
    }
    closedir(d);
    return n;
}

typedef struct fault_ctx {
    char dir[128];
    char tag[64];
    char job[128];
    char out[200];
    char *env[16];
    char envbuf[16][160];
    int nenv;
} fault_ctx;

static void fault_addenv(fault_ctx *f, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static void fault_addenv(fault_ctx *f, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(f->envbuf[f->nenv], sizeof f->envbuf[0], fmt, ap);
    va_end(ap);
    f->env[f->nenv] = f->envbuf[f->nenv];
    f->nenv++;
    f->env[f->nenv] = NULL;
}

static void fault_init(fault_ctx *f, const char *backend)
{
    static int counter;
    char tmo[16];
    memset(f, 0, sizeof *f);
    snprintf(f->dir, sizeof f->dir, "/tmp/pvr-fault-%s-XXXXXX", backend);
    cr_assert_not_null(mkdtemp(f->dir));
    snprintf(f->tag, sizeof f->tag, "pvrfault-%ld-%d-%s", (long)getpid(), counter++, backend);
    snprintf(f->out, sizeof f->out, "%s/f%%06d.png", f->dir);
    snprintf(tmo, sizeof tmo, "%d", FAULT_TIMEOUT_MS);
    fault_addenv(f, "PVRT_FAULT=%s", f->tag);
    fault_addenv(f, "PVR_TIMEOUT_MS=%s", tmo);
    fault_addenv(f, "OMPI_ALLOW_RUN_AS_ROOT=%s", "1");
    fault_addenv(f, "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=%s", "1");
    fault_addenv(f, "OMPI_MCA_rmaps_base_oversubscribe=%s", "1");
    fault_addenv(f, "OMP_NUM_THREADS=%s", "1");
}

/* Ends whatever of the job is left (failing the test if anything was),
 * and removes the output folder. */
static void fault_finish(fault_ctx *f, pid_t pgid)
{
    pid_t left[64];
    int n = 0;
    double until = fault_now_ms() + 3000;
    while (fault_now_ms() < until && (n = fault_scan(f->tag, NULL, 0, left, 64, NULL)) > 0) fault_sleep_ms(50);
    if (n > 0) {
        for (int i = 0; i < n && i < 64; i++) kill(left[i], SIGKILL);
        cr_expect(0, "%d process(es) of the job still running 3 s after it ended (first pid %ld)", n,
                  (long)left[0]);
    }
    if (pgid > 0) kill(-pgid, SIGKILL);
    while (waitpid(-1, NULL, WNOHANG) > 0) {
    }
    if (f->job[0]) {
        char pre[160], first[256] = "";
        snprintf(pre, sizeof pre, "pvr-%s", f->job);
        n = pvrt_shm_count(pre, first, sizeof first);
        cr_expect_eq(n, 0, "shared-memory segment left: /dev/shm/%s", first);
        if (n) {
            char p[300];
            snprintf(p, sizeof p, "/dev/shm/%s", first);
            unlink(p);
        }
    }
    fault_frames(f->dir, 1);
    {
        char cmd[256];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", f->dir);
        if (system(cmd) != 0) cr_log_warn("could not remove %s", f->dir);
    }
}

/* Waits until the victim rank runs and frames are being written, then
 * sends it sig (SIGKILL, or SIGSTOP). Returns the time (ms) or fails. */
static double fault_signal_victim(fault_ctx *f, const char *rankvar, pid_t pgid, int victim_rank, int sig)
{
    pid_t victim = -1;
    double until = fault_now_ms() + 60000, t;
    while (fault_now_ms() < until) {
        fault_scan(f->tag, rankvar, victim_rank, NULL, 0, &victim);
        if (victim > 0) break;
        fault_sleep_ms(50);
    }
    if (victim <= 0) {
        kill(-pgid, SIGKILL);
        cr_assert_fail("rank %d never started", victim_rank);
    }
    if (fault_env_of(victim, "PVR_JOB", f->job, sizeof f->job) != 0) f->job[0] = 0;
    /* mid-run: rank 0 has written a couple of frames */
    while (fault_now_ms() < until && fault_frames(f->dir, 0) < 2) fault_sleep_ms(20);
    if (fault_frames(f->dir, 0) < 2) {
        kill(-pgid, SIGKILL);
        cr_assert_fail("no frames were written within 60 s");
    }
    fault_sleep_ms(700);
    cr_assert_eq(kill(victim, sig), 0, "kill %ld: %s", (long)victim, strerror(errno));
    t = fault_now_ms();
    cr_log_info("sent signal %d to rank %d (pid %ld) after %d frames", sig, victim_rank, (long)victim,
                fault_frames(f->dir, 0));
    return t;
}

static double fault_kill_victim(fault_ctx *f, const char *rankvar, pid_t pgid)
{
    return fault_signal_victim(f, rankvar, pgid, FAULT_VICTIM, SIGKILL);
}

/* pvr-run or mpirun starts the job. */
static void fault_launcher(const char *backend)
{
    fault_ctx f;
    char render[256], run[256], log[256], *out;
    int st = 0, ended;
    double t_kill, t_end;
    pid_t pid;
    fault_init(&f, backend);
    snprintf(render, sizeof render, "%s/bin/pvr-render", PVR_BUILD_DIR);
    snprintf(run, sizeof run, "%s/bin/pvr-run", PVR_BUILD_DIR);
    snprintf(log, sizeof log, "%s/job.log", f.dir);
    if (strcmp(backend, "mpi") == 0) {
        char *argv[] = {"mpirun", "--oversubscribe", "-np", "4", render, "--transport", "mpi", "--frames", "100000",
                        "-q", "-j", "1", "-s", "48x48", "-o", f.out, "builtin:ml:64", NULL};
        pid = fault_spawn(argv, f.env, log, 0);
    } else {
        char *argv[] = {run, "-n", "4", "-t", (char *)backend, "--", render, "--transport", (char *)backend, "--frames",
                        "100000", "-q", "-j", "1", "-s", "48x48", "-o", f.out, "builtin:ml:64", NULL};
        pid = fault_spawn(argv, f.env, log, 0);
    }
    cr_assert(pid > 0);
    t_kill = fault_kill_victim(&f, strcmp(backend, "mpi") == 0 ? "OMPI_COMM_WORLD_RANK" : "PVR_RANK", pid);
    ended = fault_wait(pid, t_kill + FAULT_TIMEOUT_MS + FAULT_SLACK_MS, &st);
    t_end = fault_now_ms();
    out = fault_slurp(log);
    if (!ended) {
        kill(-pid, SIGKILL);
        waitpid(pid, &st, 0);
    }
    cr_log_info("%s via launcher: ended %.0f ms after the kill, status %d; output:\n%s", backend, t_end - t_kill,
                WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st), out);
    cr_expect(ended, "%s: job still running %d ms after rank %d was killed:\n%s", backend,
              FAULT_TIMEOUT_MS + FAULT_SLACK_MS, FAULT_VICTIM, out);
    cr_expect(!(WIFEXITED(st) && WEXITSTATUS(st) == 0), "%s: job exited 0 after losing a rank:\n%s", backend, out);
    cr_expect(strstr(out, "rank 2") != NULL, "%s: no message names rank 2:\n%s", backend, out);
    free(out);
    fault_finish(&f, pid);
}

/* Four free loopback ports for zmq: "127.0.0.1:p0,...". */
static void fault_ports(char *list, size_t cap)
{
    int fds[FAULT_RANKS];
    size_t o = 0;
    list[0] = 0;
    for (int i = 0; i < FAULT_RANKS; i++) {
        struct sockaddr_in a;
        socklen_t l = sizeof a;
        memset(&a, 0, sizeof a);
        a.sin_family = AF_INET;
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        fds[i] = socket(AF_INET, SOCK_STREAM, 0);
        cr_assert(fds[i] >= 0);
        cr_assert_eq(bind(fds[i], (struct sockaddr *)&a, sizeof a), 0);
        cr_assert_eq(getsockname(fds[i], (struct sockaddr *)&a, &l), 0);
        o += (size_t)snprintf(list + o, cap - o, "%s127.0.0.1:%u", i ? "," : "", (unsigned)ntohs(a.sin_port));
    }
    for (int i = 0; i < FAULT_RANKS; i++) close(fds[i]);
}

/* The test starts the ranks itself: survivors must notice on their own. */
static void fault_bare(const char *backend)
{
    fault_ctx f;
    char render[256], logs[FAULT_RANKS][256], ranks[FAULT_RANKS][32], eps[256], tok[40];
    char *env[FAULT_RANKS][24];
    pid_t pids[FAULT_RANKS], pgid = 0;
    int st[FAULT_RANKS], ended[FAULT_RANKS], named = 0;
    double t_kill, t_end[FAULT_RANKS];
    unsigned seed = (unsigned)getpid() ^ (unsigned)time(NULL);
    fault_init(&f, backend);
    snprintf(render, sizeof render, "%s/bin/pvr-render", PVR_BUILD_DIR);
    snprintf(f.job, sizeof f.job, "fault%ld%s", (long)getpid(), backend);
    for (int i = 0; i < 32; i++) tok[i] = "0123456789abcdef"[(seed = seed * 1103515245u + 12345u) >> 28];
    tok[32] = 0;
    fault_ports(eps, sizeof eps);
    fault_addenv(&f, "PVR_JOB=%s", f.job);
    fault_addenv(&f, "PVR_TOKEN=%s", tok);
    fault_addenv(&f, "PVR_SIZE=%s", "4");
    fault_addenv(&f, "PVR_TRANSPORT=%s", backend);
    if (strcmp(backend, "zmq") == 0) fault_addenv(&f, "PVR_ENDPOINTS=%s", eps);
    for (int r = 0; r < FAULT_RANKS; r++) {
        char *argv[] = {render, "--transport", (char *)backend, "--frames", "100000", "-q", "-j", "1", "-s", "48x48",
                        "-o", f.out, "builtin:ml:64", NULL};
        int k = 0;
        for (; f.env[k]; k++) env[r][k] = f.env[k];
        snprintf(ranks[r], sizeof ranks[r], "PVR_RANK=%d", r);
        env[r][k++] = ranks[r];
        env[r][k] = NULL;
        snprintf(logs[r], sizeof logs[r], "%s/rank%d.log", f.dir, r);
        pids[r] = fault_spawn(argv, env[r], logs[r], pgid);
        cr_assert(pids[r] > 0);
        if (r == 0) pgid = pids[0];
        ended[r] = 0;
        st[r] = 0;
    }
    t_kill = fault_kill_victim(&f, "PVR_RANK", pgid);
    for (int r = 0; r < FAULT_RANKS; r++) {
        ended[r] = fault_wait(pids[r], t_kill + FAULT_TIMEOUT_MS + FAULT_SLACK_MS, &st[r]);
        t_end[r] = fault_now_ms();
    }
    for (int r = 0; r < FAULT_RANKS; r++) {
        char *out = fault_slurp(logs[r]);
        if (!ended[r]) {
            kill(pids[r], SIGKILL);
            waitpid(pids[r], &st[r], 0);
        }
        if (r == FAULT_VICTIM) {
            free(out);
            continue;
        }
        cr_log_info("%s bare rank %d: ended %.0f ms after the kill, status %d: %s", backend, r, t_end[r] - t_kill,
                    WIFEXITED(st[r]) ? WEXITSTATUS(st[r]) : 128 + WTERMSIG(st[r]), out);
        cr_expect(ended[r], "%s: rank %d still running %d ms after rank %d was killed: %s", backend, r,
                  FAULT_TIMEOUT_MS + FAULT_SLACK_MS, FAULT_VICTIM, out);
        cr_expect(WIFEXITED(st[r]) && WEXITSTATUS(st[r]) != 0, "%s: rank %d did not exit non-zero (status %d): %s",
                  backend, r, st[r], out);
        if (strstr(out, "rank 2")) named++;
        free(out);
    }
    /* Every survivor fails; at least one (the first to notice) names rank
     * 2 - the others may report the rank that left after it. (shm used to
     * drop a sendrecv's peer from its liveness checks once the send half was
     * done, and so ended by a timeout naming nobody; fixed in shmtx_xfer.) */
    cr_expect(named >= 1, "%s: no survivor names rank 2", backend);
    fault_finish(&f, pgid);
}

/* Runs an mpirun job to its end (at most bound_ms after t_from) and checks
 * it ended non-zero with a message naming the timeout of timeout_ms. */
static void fault_mpi_expect_end(pid_t pid, const char *log, double t_from, int timeout_ms,
                                 const char *what)
{
    char *out, needle[64];
    int st = 0, ended;
    double t_end;
    ended = fault_wait(pid, t_from + timeout_ms + FAULT_SLACK_MS + 15000, &st);
    t_end = fault_now_ms();
    out = fault_slurp(log);
    if (!ended) {
        kill(-pid, SIGKILL);
        waitpid(pid, &st, 0);
    }
    cr_log_info("mpi %s: ended %.0f ms after the fault, status %d; output:\n%s", what, t_end - t_from,
                WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st), out);
    cr_expect(ended, "mpi %s: job still running %d ms after the fault (a rank hangs in a collective):\n%s", what,
              timeout_ms + FAULT_SLACK_MS + 15000, out);
    cr_expect(!(WIFEXITED(st) && WEXITSTATUS(st) == 0), "mpi %s: job exited 0 after a timeout:\n%s", what, out);
    snprintf(needle, sizeof needle, "within %d ms", timeout_ms);
    cr_expect(strstr(out, needle) != NULL, "mpi %s: no message names the %d ms timeout:\n%s", what, timeout_ms,
              out);
    free(out);
}

/* The reproducer: MPMD, one rank renders 1 frame, the other 3. */
static void fault_mpi_mpmd(void)
{
    fault_ctx f;
    char render[256], log[256], out0[256], out1[256];
    pid_t pid;
    double t0;
    fault_init(&f, "mpi");
    snprintf(render, sizeof render, "%s/bin/pvr-render", PVR_BUILD_DIR);
    snprintf(log, sizeof log, "%s/job.log", f.dir);
    snprintf(out0, sizeof out0, "%s/a.png", f.dir);
    snprintf(out1, sizeof out1, "%s/b.png", f.dir);
    {
        char *argv[] = {"mpirun", "--oversubscribe", "-x", "PVR_TIMEOUT_MS=8000", "-np", "1", render, "--transport",
                        "mpi", "-n", "1", "-q", "-j", "1", "-s", "48x48", "-o", out0, "builtin:ml:16", ":", "-x",
                        "PVR_TIMEOUT_MS=8000", "-np", "1", render, "--transport", "mpi", "-n", "3", "-q", "-j", "1",
                        "-s", "48x48", "-o", out1, "builtin:ml:16", NULL};
        t0 = fault_now_ms();
        pid = fault_spawn(argv, f.env, log, 0);
    }
    cr_assert(pid > 0);
    /* the fault is there from the start: the ranks disagree on the frame count */
    fault_mpi_expect_end(pid, log, t0, 8000, "mpmd 1 vs 3 frames");
    fault_finish(&f, pid);
}

/* A rank stopped with SIGSTOP mid-run. */
static void fault_mpi_stopped(void)
{
    fault_ctx f;
    char render[256], log[256];
    pid_t pid;
    double t_stop;
    fault_init(&f, "mpi");
    snprintf(render, sizeof render, "%s/bin/pvr-render", PVR_BUILD_DIR);
    snprintf(log, sizeof log, "%s/job.log", f.dir);
    {
        char *argv[] = {"mpirun", "--oversubscribe", "-np", "2", render, "--transport", "mpi", "--frames", "100000",
                        "-q", "-j", "1", "-s", "48x48", "-o", f.out, "builtin:ml:64", NULL};
        pid = fault_spawn(argv, f.env, log, 0);
    }
    cr_assert(pid > 0);
    t_stop = fault_signal_victim(&f, "OMPI_COMM_WORLD_RANK", pid, 1, SIGSTOP);
    fault_mpi_expect_end(pid, log, t_stop, FAULT_TIMEOUT_MS, "rank 1 stopped");
    fault_finish(&f, pid);
}

TestSuite(faults, .timeout = 120);

static void fault_skip_no_mpirun(void)
{
    if (!pvr_transport_available("mpi")) cr_skip_test("backend mpi is not built in");
    if (!pvrt_have_mpirun()) cr_skip_test("mpirun is not in PATH");
}

Test(faults, mpi_mpmd_timeout_ends_job_not_hang, .timeout = 180) { fault_skip_no_mpirun(); fault_mpi_mpmd(); }
Test(faults, mpi_stopped_rank_ends_job_not_hang, .timeout = 180) { fault_skip_no_mpirun(); fault_mpi_stopped(); }

Test(faults, shm_kill9_via_pvr_run) { fault_launcher("shm"); }
Test(faults, zmq_kill9_via_pvr_run) { fault_launcher("zmq"); }
Test(faults, mpi_kill9_via_mpirun) { fault_launcher("mpi"); }
Test(faults, shm_kill9_bare_ranks_notice) { fault_bare("shm"); }
Test(faults, zmq_kill9_bare_ranks_notice) { fault_bare("zmq"); }
