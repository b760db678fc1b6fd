/*
 * pvr_run.c - tests of the pvr-run launcher: options, the environment it
 * hands each rank, exit status forwarding, ending the other ranks when one
 * fails, and removing /dev/shm/pvr-<job>* after the job. The ranks here are
 * small sh scripts, so the truth is what the shell sees.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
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
