/*
 * test_shm_short.c - a /dev/shm too small for the job (issue 15, item 6).
 *
 * The shm segments used to be sized with a sparse ftruncate, so a short
 * /dev/shm killed the ranks with SIGBUS at their first store into a page
 * tmpfs could not supply. Each case mounts a small tmpfs on /dev/shm in a
 * private mount namespace (unshare -m; skipped without the right to), runs
 * a job there and asserts: a non-zero exit that is not a signal nor a
 * timeout, a message naming /dev/shm and the size needed, no segment left
 * in that /dev/shm, no output file, and no process of the job left (every
 * process carrying this test's PVRT_HST_MARK in its environment).
 *
 *   control segment: 1 MiB, a 2-rank job's rings need 4 MiB (pvr-render);
 *   windows: 64 MiB, a 4096x4096 shared image per rank needs 512 MiB
 *     (pvr-render, the reproducer, and tests/progs/shared_image
 *     through the API, which prints the transport's own message), and a
 *     512x512 one that fits works.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "hostile.h"

#define SHORT_PROG PVR_BUILD_DIR "/tests/progs/shared_image"

static char short_mark[64];

static void short_setup(void)
{
    static int n;
    hst_setup();
    snprintf(short_mark, sizeof short_mark, "shmshort-%ld-%d", (long)getpid(), n++);
}

TestSuite(hostile_shm_short, .init = short_setup, .fini = hst_teardown, .timeout = 120);

/* Live processes carrying PVRT_HST_MARK=short_mark; with kill_them they get
 * SIGKILL. */
static int short_marked(int kill_them)
{
    DIR *d = opendir("/proc");
    struct dirent *e;
    char want[96];
    int n = 0;
    size_t wl = (size_t)snprintf(want, sizeof want, "PVRT_HST_MARK=%s", short_mark);
    if (!d) return 0;
    while ((e = readdir(d))) {
        char path[64], buf[65536], st[512], *rp, *end;
        long pid = strtol(e->d_name, &end, 10);
        size_t got = 0, i;
        ssize_t r;
        int fd, hit = 0;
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

/* Runs `cmd` (a shell command line with $RUN, $RENDER, $D) in a private
 * mount namespace with a tmpfs of `size` on /dev/shm; afterwards the
 * namespace's /dev/shm listing is in $D/left. */
static void short_run(const char *size, const char *cmd, pvrt_result *r)
{
    char script[2048];
    if (!hst_can_unshare()) cr_skip_test("needs root and unshare -m (private mount namespace)");
    snprintf(script, sizeof script,
             "export RUN RENDER D PVRT_HST_MARK=%s; exec unshare -m sh -c 'mount -t tmpfs -o size=%s tmpfs /dev/shm || exit 99; "
             "%s; rc=$?; ls -A /dev/shm > \"$D/left\"; exit $rc'",
             short_mark, size, cmd);
    hst_sh(script, 90000, r);
}

/* Nothing left: no segment in the namespace's /dev/shm, no file but
 * "left" in the scratch folder, no process of the job. */
static void short_expect_clean(const char *what)
{
    char p[512], first[256], left[512] = "";
    const char *allowed[] = {"left", NULL};
    FILE *f;
    int n;
    f = fopen(hst_path(p, sizeof p, "left"), "r");
    cr_expect(f != NULL, "%s: the /dev/shm listing was not written", what);
    if (f) {
        size_t k = fread(left, 1, sizeof left - 1, f);
        left[k] = 0;
        fclose(f);
    }
    cr_expect_str_eq(left, "", "%s: segment(s) left in /dev/shm: %s", what, left);
    n = hst_extra_files(allowed, first, sizeof first);
    cr_expect_eq(n, 0, "%s: %d file(s) left in the scratch folder, e.g. %s", what, n, first);
    n = short_marked(0);
    if (n) short_marked(1);
    cr_expect_eq(n, 0, "%s: %d process(es) of the job left", what, n);
}

static void short_expect_no_sigbus(const pvrt_result *r, const char *what)
{
    const char *out = r->out ? r->out : "";
    cr_expect(!strstr(out, "signal 7") && !strstr(out, "Bus error"), "%s: a rank died of SIGBUS: %s", what, out);
}

Test(hostile_shm_short, control_segment_larger_than_dev_shm)
{
    pvrt_result r;
    short_run("1m", "\"$RUN\" -n 2 -t shm -- \"$RENDER\" --transport shm builtin:ml:16 -q -o \"$D/out.png\"", &r);
    cr_log_info("exit %d: %s", r.exit_code, r.out);
    hst_expect_fail(&r, "/dev/shm", "1 MiB /dev/shm, 2 ranks");
    short_expect_no_sigbus(&r, "1 MiB /dev/shm");
    /* the size needed, in bytes: 2 ranks' rings of 1 MiB each way and the header */
    cr_expect(strstr(r.out, "needs ") && strstr(r.out, " bytes"), "message should give the size needed: %s", r.out);
    short_expect_clean("1 MiB /dev/shm");
    pvrt_result_free(&r);
}

/* The reproducer: the control segment fits, the two 256 MiB
 * shared images do not. */
Test(hostile_shm_short, shared_images_larger_than_dev_shm_cli)
{
    pvrt_result r;
    short_run("64m",
              "\"$RUN\" -n 2 -t shm -- \"$RENDER\" --transport shm builtin:ml:16 -s 4096x4096 -q -o \"$D/out.png\"",
              &r);
    cr_log_info("exit %d: %s", r.exit_code, r.out);
    hst_expect_fail(&r, "4096x4096", "64 MiB /dev/shm, 4096x4096");
    short_expect_no_sigbus(&r, "64 MiB /dev/shm, 4096x4096");
    /* The frame passes on the transport's reason, which names /dev/shm. */
    cr_expect(strstr(r.out, "/dev/shm") != NULL, "the message should name /dev/shm: %s", r.out);
    short_expect_clean("64 MiB /dev/shm, 4096x4096");
    pvrt_result_free(&r);
}

Test(hostile_shm_short, shared_images_larger_than_dev_shm_api)
{
    pvrt_result r;
    char need[64];
    /* every rank's window: 4096 * 4096 pixels of 4 floats, on 2 ranks */
    snprintf(need, sizeof need, "needs %zu bytes", (size_t)2 * 4096 * 4096 * 4 * sizeof(float));
    short_run("64m", "\"$RUN\" -n 2 -t shm -- " SHORT_PROG " 4096x4096", &r);
    cr_log_info("exit %d: %s", r.exit_code, r.out);
    hst_expect_fail(&r, "/dev/shm has no room", "64 MiB /dev/shm, shared 4096x4096");
    short_expect_no_sigbus(&r, "64 MiB /dev/shm, shared 4096x4096");
    cr_expect(strstr(r.out, need) != NULL, "message should say it %s: %s", need, r.out);
    /* every rank fails alike; pvr-run may end the slower one before it prints */
    cr_expect(strstr(r.out, "]: PVR_ENOMEM: shm: expose: ") != NULL, "want PVR_ENOMEM from expose: %s", r.out);
    short_expect_clean("64 MiB /dev/shm, shared 4096x4096");
    pvrt_result_free(&r);
}

/* What fits still works: 2 x 4 MiB of windows beside a 4 MiB segment. */
Test(hostile_shm_short, shared_images_that_fit_work)
{
    pvrt_result r;
    short_run("64m", "\"$RUN\" -n 2 -t shm -- " SHORT_PROG " 512x512", &r);
    cr_expect(!r.timed_out && !r.signaled && r.exit_code == 0, "512x512 in 64 MiB: exit %d: %s", r.exit_code, r.out);
    short_expect_clean("64 MiB /dev/shm, shared 512x512");
    pvrt_result_free(&r);
}
