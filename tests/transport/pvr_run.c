/*
 * pvr_run.c - tests of the pvr-run launcher: options, the environment it
 * hands each rank, exit status forwarding, ending the other ranks when one
 * fails, and removing /dev/shm/pvr-<job>* after the job; and, with pvr-run
 * itself SIGKILLed, that nothing of the job outlives it (the children of
 * a shell-wrapper PROGRAM, a segment made during startup). The ranks here
 * are small sh scripts, so the truth is what the shell sees.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "support/launch.h"

static char run_bin[512];

static void run_sh(const char *opts_n, const char *t, const char *script, int bound, pvrt_result *r)
{
    char *argv[16];
    int a = 0;
    pvrt_build_path(run_bin, sizeof run_bin, "bin/pvr-run");
    argv[a++] = run_bin;
    argv[a++] = "-n";
    argv[a++] = (char *)opts_n;
    argv[a++] = "-t";
    argv[a++] = (char *)t;
    argv[a++] = "--";
    argv[a++] = "sh";
    argv[a++] = "-c";
    argv[a++] = (char *)script;
    argv[a] = NULL;
    cr_assert_eq(pvrt_run(argv, NULL, bound, r), 0);
    cr_assert(!r->timed_out, "pvr-run hung; output:\n%s", r->out);
}

static void run_args(char **argv, pvrt_result *r)
{
    cr_assert_eq(pvrt_run(argv, NULL, 10000, r), 0);
    cr_assert(!r->timed_out);
}

Test(pvr_run, bad_options_exit_2)
{
    pvrt_result r;
    char *bad[][8] = {
        {run_bin, "-n", "0", "-t", "shm", "--", "true", NULL},
        {run_bin, "-n", "2", "-t", "tcp", "--", "true", NULL},
        {run_bin, "-n", "2", "-t", "shm", NULL},
        {run_bin, "-n", "x", "-t", "shm", "--", "true", NULL},
        {run_bin, "-t", "shm", "--", "true", NULL},
        {run_bin, "--bogus", "-n", "1", "-t", "shm", "--", NULL},
        {run_bin, "-n", "1", "-t", "shm", "--timeout", "-5", NULL},
        {run_bin, "-n", "1", "-t", "shm", "--hosts", "/nonexistent/hosts", NULL},
    };
    pvrt_build_path(run_bin, sizeof run_bin, "bin/pvr-run");
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        run_args(bad[i], &r);
        cr_expect_eq(r.exit_code, 2, "case %zu: exit %d; output:\n%s", i, r.exit_code, r.out);
        cr_expect(strstr(r.out, "usage") || strstr(r.out, "pvr-run:"), "case %zu: no message", i);
        pvrt_result_free(&r);
    }
}

Test(pvr_run, help_and_version)
{
    pvrt_result r;
    char *help[] = {run_bin, "--help", NULL};
    char *ver[] = {run_bin, "--version", NULL};
    pvrt_build_path(run_bin, sizeof run_bin, "bin/pvr-run");
    run_args(help, &r);
    cr_expect_eq(r.exit_code, 0);
    cr_expect(strstr(r.out, "usage: pvr-run") != NULL);
    pvrt_result_free(&r);
    run_args(ver, &r);
    cr_expect_eq(r.exit_code, 0);
    cr_expect(strstr(r.out, PVR_VERSION) != NULL, "%s", r.out);
    pvrt_result_free(&r);
}

Test(pvr_run, environment_per_rank)
{
    pvrt_result r;
    /* Each rank checks its own variables; all must pass. */
    run_sh("3", "shm",
           "test \"$PVR_SIZE\" = 3 && test \"$PVR_TRANSPORT\" = shm && "
           "test \"$PVR_RANK\" -ge 0 && test \"$PVR_RANK\" -lt 3 && test -n \"$PVR_JOB\" && "
           "test ${#PVR_TOKEN} = 32 && test -z \"$PVR_ENDPOINTS\" && "
           "echo \"R=$PVR_RANK J=$PVR_JOB T=$PVR_TOKEN\"",
           10000, &r);
    cr_expect_eq(r.exit_code, 0, "%s", r.out);
    cr_expect(strstr(r.out, "R=0 ") && strstr(r.out, "R=1 ") && strstr(r.out, "R=2 "), "%s", r.out);
    pvrt_result_free(&r);
    run_sh("3", "zmq",
           "n=$(echo \"$PVR_ENDPOINTS\" | tr ',' '\\n' | grep -c '^127.0.0.1:[0-9][0-9]*$'); "
           "u=$(echo \"$PVR_ENDPOINTS\" | tr ',' '\\n' | sort -u | wc -l); "
           "test \"$n\" = 3 && test \"$u\" = 3 && test \"$PVR_TRANSPORT\" = zmq",
           10000, &r);
    cr_expect_eq(r.exit_code, 0, "zmq endpoints: %s", r.out);
    pvrt_result_free(&r);
}

Test(pvr_run, jobs_get_distinct_ids)
{
    pvrt_result a, b;
    run_sh("1", "shm", "echo \"J=$PVR_JOB T=$PVR_TOKEN\"", 10000, &a);
    run_sh("1", "shm", "echo \"J=$PVR_JOB T=$PVR_TOKEN\"", 10000, &b);
    cr_expect(strcmp(a.out, b.out) != 0, "two jobs share id/token: %s", a.out);
    pvrt_result_free(&a);
    pvrt_result_free(&b);
}

Test(pvr_run, forwards_exit_status_and_ends_others)
{
    pvrt_result r;
    /* rank 1 fails at once with 7; the others would sleep 30 s. */
    run_sh("3", "shm", "if [ \"$PVR_RANK\" = 1 ]; then exit 7; fi; exec sleep 30", 20000, &r);
    cr_expect_eq(r.exit_code, 7, "exit %d; output:\n%s", r.exit_code, r.out);
    cr_expect(r.elapsed_ms < 5000, "others not ended: %.0f ms", r.elapsed_ms);
    cr_expect(strstr(r.out, "pvr-run: rank 1 exited with status 7") != NULL, "%s", r.out);
    pvrt_result_free(&r);
    /* a signal: 128 + 9 */
    run_sh("2", "shm", "if [ \"$PVR_RANK\" = 0 ]; then kill -9 $$; fi; exec sleep 30", 20000, &r);
    cr_expect_eq(r.exit_code, 137, "exit %d; output:\n%s", r.exit_code, r.out);
    cr_expect(strstr(r.out, "rank 0 killed by signal 9") != NULL, "%s", r.out);
    pvrt_result_free(&r);
    /* all succeed: 0 */
    run_sh("4", "shm", "exit 0", 10000, &r);
    cr_expect_eq(r.exit_code, 0, "%s", r.out);
    pvrt_result_free(&r);
}

Test(pvr_run, a_killed_rank_is_the_cause_when_found_with_its_survivors)
{
    pvrt_result r;
    /* The fault tests' race made deterministic: rank 2 stops pvr-run, then
     * ranks 0 and 1 exit 3 (the survivors' "peer lost") and rank 2 is killed;
     * only then is pvr-run continued, so it finds all three dead in one turn.
     * waitpid hands them back in fork order; the status must still be rank
     * 2's 137, not the first reaped survivor's 3. */
    run_sh("3", "shm",
           "if [ \"$PVR_RANK\" = 2 ]; then kill -STOP $PPID; (sleep 1.2; kill -CONT $PPID) & "
           "sleep 0.9; kill -9 $$; fi; sleep 0.6; exit 3",
           20000, &r);
    cr_expect_eq(r.exit_code, 137, "exit %d; output:\n%s", r.exit_code, r.out);
    cr_expect(strstr(r.out, "rank 2 killed by signal 9") != NULL, "%s", r.out);
    cr_expect(strstr(r.out, "rank 0 exited with status 3") != NULL, "%s", r.out);
    pvrt_result_free(&r);
}

Test(pvr_run, sigkill_after_grace)
{
    pvrt_result r;
    /* rank 1 ignores SIGTERM: pvr-run must SIGKILL it after the ~2 s grace. */
    run_sh("2", "shm",
           "if [ \"$PVR_RANK\" = 0 ]; then sleep 0.2; exit 5; fi; trap '' TERM; "
           "while :; do sleep 0.1; done",
           20000, &r);
    cr_expect_eq(r.exit_code, 5, "%s", r.out);
    cr_expect(r.elapsed_ms > 1500 && r.elapsed_ms < 8000, "took %.0f ms", r.elapsed_ms);
    cr_expect(strstr(r.out, "rank 1 killed by signal 9") != NULL, "%s", r.out);
    pvrt_result_free(&r);
}

Test(pvr_run, removes_job_segments)
{
    pvrt_result r;
    char job[128] = "", prefix[160];
    const char *p;
    size_t i = 0;
    run_sh("2", "shm",
           "echo \"J=$PVR_JOB;\"; : > /dev/shm/pvr-$PVR_JOB-r$PVR_RANK; : > /dev/shm/pvr-$PVR_JOB",
           10000, &r);
    cr_expect_eq(r.exit_code, 0, "%s", r.out);
    p = strstr(r.out, "J=");
    cr_assert_not_null(p, "%s", r.out);
    p += 2;
    while (p[i] && p[i] != ';' && i + 1 < sizeof job) {
        job[i] = p[i];
        i++;
    }
    job[i] = 0;
    snprintf(prefix, sizeof prefix, "pvr-%s", job);
    cr_expect_eq(pvrt_shm_count(prefix, NULL, 0), 0, "segments of job %s left", job);
    pvrt_result_free(&r);
}

Test(pvr_run, hosts_file_sets_variable)
{
    pvrt_result r;
    char path[] = "/tmp/pvr-run-hostsXXXXXX";
    char script[512];
    int fd = mkstemp(path);
    FILE *f;
    cr_assert(fd >= 0);
    f = fdopen(fd, "w");
    fprintf(f, "# two ranks\n127.0.0.1:5001\n127.0.0.1:5002 # second\n");
    fclose(f);
    snprintf(script, sizeof script, "test \"$PVR_HOSTS_FILE\" = %s && test -z \"$PVR_ENDPOINTS\"", path);
    {
        char *argv[] = {run_bin, "-n", "2", "-t", "zmq", "--hosts", path, "--", "sh", "-c", script, NULL};
        pvrt_build_path(run_bin, sizeof run_bin, "bin/pvr-run");
        run_args(argv, &r);
        cr_expect_eq(r.exit_code, 0, "%s", r.out);
        pvrt_result_free(&r);
    }
    {
        /* three ranks, two lines: refused */
        char *argv[] = {run_bin, "-n", "3", "-t", "zmq", "--hosts", path, "--", "true", NULL};
        run_args(argv, &r);
        cr_expect_eq(r.exit_code, 2, "%s", r.out);
        pvrt_result_free(&r);
    }
    unlink(path);
}

/* SIGTERM to pvr-run itself ends every rank. */
Test(pvr_run, sigterm_to_launcher_ends_ranks)
{
    pvrt_result r;
    char dir[] = "/tmp/pvr-run-termXXXXXX", script[512], path[600];
    char *argv[12];
    int a = 0;
    cr_assert_not_null(mkdtemp(dir));
    snprintf(script, sizeof script, "echo $$ > %s/pid$PVR_RANK; exec sleep 60", dir);
    pvrt_build_path(run_bin, sizeof run_bin, "bin/pvr-run");
    argv[a++] = run_bin;
    argv[a++] = "-n";
    argv[a++] = "2";
    argv[a++] = "-t";
    argv[a++] = "shm";
    argv[a++] = "--";
    argv[a++] = "sh";
    argv[a++] = "-c";
    argv[a++] = script;
    argv[a] = NULL;
    /* the bound expiring sends SIGTERM to pvr-run's own process group */
    cr_assert_eq(pvrt_run(argv, NULL, 1500, &r), 0);
    cr_expect(r.timed_out);
    cr_expect(r.elapsed_ms < 6000, "pvr-run took %.0f ms to end after SIGTERM", r.elapsed_ms);
    cr_expect(strstr(r.out, "got signal 15") != NULL, "%s", r.out);
    for (int i = 0; i < 2; i++) {
        FILE *f;
        long pid = 0;
        snprintf(path, sizeof path, "%s/pid%d", dir, i);
        f = fopen(path, "r");
        cr_assert_not_null(f, "rank %d never started", i);
        cr_assert_eq(fscanf(f, "%ld", &pid), 1);
        fclose(f);
        unlink(path);
        cr_expect(kill((pid_t)pid, 0) != 0, "rank %d (pid %ld) still alive", i, pid);
    }
    rmdir(dir);
    pvrt_result_free(&r);
}

/* ---- pvr-run itself killed with SIGKILL ---------------------------------
 * PR_SET_PDEATHSIG reaches only pvr-run's direct children. These start
 * pvr-run (own process group, PDEATHSIG so the test cannot leak it), wait
 * until the job runs, SIGKILL pvr-run, and then wait - event-driven, with
 * a generous bound - until nothing of the job is left: every process whose
 * environment holds this test's PVRT_MARK, and /dev/shm/pvr-<job>*. Any
 * survivor fails the test and is killed. */

static double run_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static void run_nap(void)
{
    struct timespec ts = {0, 20000000L};
    nanosleep(&ts, NULL);
}

/* Live (not zombie) processes whose environment holds PVRT_MARK=mark;
 * with kill_them, SIGKILLs them. */
static int run_marked(const char *mark, int kill_them)
{
    DIR *d = opendir("/proc");
    struct dirent *e;
    char want[128];
    int n = 0;
    size_t wl = (size_t)snprintf(want, sizeof want, "PVRT_MARK=%s", mark);
    if (!d) return 0;
    while ((e = readdir(d))) {
        char path[64], buf[65536], st[512], *rp;
        long pid;
        char *end;
        size_t got = 0, i;
        ssize_t r;
        int fd, hit = 0;
        pid = strtol(e->d_name, &end, 10);
        if (*end || pid <= 0 || pid == (long)getpid()) continue;
        snprintf(path, sizeof path, "/proc/%ld/environ", pid);
        if ((fd = open(path, O_RDONLY)) < 0) continue;
        while (got < sizeof buf - 1 && (r = read(fd, buf + got, sizeof buf - 1 - got)) > 0) got += (size_t)r;
        close(fd);
        buf[got] = 0;
        for (i = 0; i < got; i += strlen(buf + i) + 1)
            if (strlen(buf + i) == wl && memcmp(buf + i, want, wl) == 0) hit = 1;
        if (!hit) continue;
        snprintf(path, sizeof path, "/proc/%ld/stat", pid);
        if ((fd = open(path, O_RDONLY)) >= 0) {
            r = read(fd, st, sizeof st - 1);
            close(fd);
            st[r > 0 ? r : 0] = 0;
            rp = strrchr(st, ')');
            if (rp && rp[1] == ' ' && (rp[2] == 'Z' || rp[2] == 'X')) continue;
        }
        n++;
        if (kill_them) kill((pid_t)pid, SIGKILL);
    }
    closedir(d);
    return n;
}

/* Starts pvr-run with argv (argv[0] = pvr-run) and PVRT_MARK=mark, output
 * into log. */
static pid_t run_start(char *const argv[], const char *mark, const char *log)
{
    pid_t pid = fork();
    if (pid == 0) {
        int fd = open(log, O_WRONLY | O_CREAT | O_TRUNC, 0600);
        setpgid(0, 0);
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (fd >= 0) {
            dup2(fd, 1);
            dup2(fd, 2);
            close(fd);
        }
        setenv("PVRT_MARK", mark, 1);
        execv(argv[0], argv);
        _exit(127);
    }
    return pid;
}

static int run_file_ready(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0 && sb.st_size > 0;
}

static long run_read_long(const char *path)
{
    FILE *f = fopen(path, "r");
    long v = -1;
    if (!f) return -1;
    if (fscanf(f, "%ld", &v) != 1) v = -1;
    fclose(f);
    return v;
}

/* Waits (bound_ms at most) until nothing carries the mark and, if job is
 * given, no /dev/shm/pvr-<job>* is left; then checks both. Returns the ms
 * it took. */
static double run_expect_all_gone(const char *mark, const char *job, double t0, int bound_ms, const char *log)
{
    char prefix[160] = "", first[256] = "";
    int procs = 0, segs = 0;
    if (job) snprintf(prefix, sizeof prefix, "pvr-%s", job);
    while (run_now_ms() - t0 < bound_ms) {
        procs = run_marked(mark, 0);
        segs = job ? pvrt_shm_count(prefix, first, sizeof first) : 0;
        if (!procs && !segs) break;
        run_nap();
    }
    if (procs || segs) {
        FILE *f = fopen(log, "r");
        char out[4096] = "";
        if (f) {
            size_t k = fread(out, 1, sizeof out - 1, f);
            out[k] = 0;
            fclose(f);
        }
        cr_expect_eq(procs, 0, "%d process(es) of the job still alive %d ms after pvr-run got SIGKILL; output:\n%s",
                     procs, bound_ms, out);
        cr_expect_eq(segs, 0, "/dev/shm/%s still there %d ms after pvr-run got SIGKILL; output:\n%s", first,
                     bound_ms, out);
        run_marked(mark, 1);
        if (segs) {
            char name[300];
            snprintf(name, sizeof name, "/%s", first);
            shm_unlink(name);
        }
    }
    return run_now_ms() - t0;
}

/* PROGRAM is a shell wrapper that starts the real work as its own child:
 * the grandchildren must die with a SIGKILLed pvr-run too. */
Test(pvr_run, sigkill_of_launcher_ends_a_wrapper_programs_children, .timeout = 90)
{
    char dir[] = "/tmp/pvr-run-wrapXXXXXX", script[512], mark[64], log[600], gc[2][600];
    char *argv[16];
    long gpid[2];
    pid_t run;
    double t0, took;
    int st, a = 0;
    cr_assert_not_null(mkdtemp(dir));
    snprintf(mark, sizeof mark, "wrap-%ld", (long)getpid());
    snprintf(log, sizeof log, "%s/log", dir);
    for (int i = 0; i < 2; i++) snprintf(gc[i], sizeof gc[i], "%s/gc%d", dir, i);
    /* sh stays the parent (no exec): sleep is pvr-run's grandchild */
    snprintf(script, sizeof script, "sleep 300 & echo $! > %s/gc$PVR_RANK; wait", dir);
    pvrt_build_path(run_bin, sizeof run_bin, "bin/pvr-run");
    argv[a++] = run_bin;
    argv[a++] = "-n";
    argv[a++] = "2";
    argv[a++] = "-t";
    argv[a++] = "shm";
    argv[a++] = "--grace";
    argv[a++] = "1000";
    argv[a++] = "--";
    argv[a++] = "sh";
    argv[a++] = "-c";
    argv[a++] = script;
    argv[a] = NULL;
    run = run_start(argv, mark, log);
    cr_assert(run > 0);
    t0 = run_now_ms();
    while ((!run_file_ready(gc[0]) || !run_file_ready(gc[1])) && run_now_ms() - t0 < 30000) run_nap();
    if (!run_file_ready(gc[0]) || !run_file_ready(gc[1])) {
        kill(run, SIGKILL);
        waitpid(run, &st, 0);
        run_marked(mark, 1);
        cr_assert_fail("the wrapped ranks never started");
    }
    for (int i = 0; i < 2; i++) {
        gpid[i] = run_read_long(gc[i]);
        cr_expect(gpid[i] > 0 && kill((pid_t)gpid[i], 0) == 0, "grandchild %d (pid %ld) not running", i, gpid[i]);
    }
    cr_expect(run_marked(mark, 0) >= 6, "the scan should see pvr-run, its watchdog, 2 wrappers and 2 grandchildren");
    cr_assert_eq(kill(run, SIGKILL), 0);
    waitpid(run, &st, 0);
    t0 = run_now_ms();
    took = run_expect_all_gone(mark, NULL, t0, 30000, log);
    cr_log_info("every process of the job gone %.0f ms after SIGKILL of pvr-run (grace 1000 ms)", took);
    for (int i = 0; i < 2; i++) unlink(gc[i]);
    unlink(log);
    rmdir(dir);
}

/* pvr-run killed while rank 0 waits in the shm startup barrier for a rank
 * that has not come: the segment rank 0 created must not stay. */
Test(pvr_run, sigkill_of_launcher_during_startup_leaves_no_segment, .timeout = 90)
{
    char dir[] = "/tmp/pvr-run-startXXXXXX", script[1024], mark[64], log[600], jobf[600], conform[512];
    char job[128] = "", prefix[160], segpath[300];
    char *argv[16];
    pid_t run;
    double t0, took;
    int st, a = 0;
    struct stat sb;
    cr_assert_not_null(mkdtemp(dir));
    snprintf(mark, sizeof mark, "start-%ld", (long)getpid());
    snprintf(log, sizeof log, "%s/log", dir);
    snprintf(jobf, sizeof jobf, "%s/job", dir);
    pvrt_build_path(conform, sizeof conform, "tests/progs/conform");
    /* rank 1 never opens the transport */
    snprintf(script, sizeof script,
             "echo $PVR_JOB > %s/job; if [ \"$PVR_RANK\" = 1 ]; then exec sleep 300; fi; "
             "exec %s --backend shm",
             dir, conform);
    pvrt_build_path(run_bin, sizeof run_bin, "bin/pvr-run");
    argv[a++] = run_bin;
    argv[a++] = "-n";
    argv[a++] = "2";
    argv[a++] = "-t";
    argv[a++] = "shm";
    argv[a++] = "--timeout";
    argv[a++] = "60000";
    argv[a++] = "--";
    argv[a++] = "sh";
    argv[a++] = "-c";
    argv[a++] = script;
    argv[a] = NULL;
    run = run_start(argv, mark, log);
    cr_assert(run > 0);
    t0 = run_now_ms();
    while (!run_file_ready(jobf) && run_now_ms() - t0 < 30000) run_nap();
    if (run_file_ready(jobf)) {
        FILE *f = fopen(jobf, "r");
        if (f) {
            if (!fgets(job, sizeof job, f)) job[0] = 0;
            fclose(f);
        }
        job[strcspn(job, "\n")] = 0;
    }
    snprintf(segpath, sizeof segpath, "/dev/shm/pvr-%s", job);
    while (job[0] && stat(segpath, &sb) != 0 && run_now_ms() - t0 < 30000) run_nap();
    if (!job[0] || stat(segpath, &sb) != 0) {
        kill(run, SIGKILL);
        waitpid(run, &st, 0);
        run_marked(mark, 1);
        cr_assert_fail("rank 0 never created %s", segpath);
    }
    cr_assert_eq(kill(run, SIGKILL), 0);
    waitpid(run, &st, 0);
    t0 = run_now_ms();
    took = run_expect_all_gone(mark, job, t0, 30000, log);
    snprintf(prefix, sizeof prefix, "pvr-%s", job);
    cr_log_info("job %s: processes and %s gone %.0f ms after SIGKILL of pvr-run in startup", job, prefix, took);
    unlink(jobf);
    unlink(log);
    rmdir(dir);
}
