/*
 * hostile.c - the shared helpers of the hostile-input suite (hostile.h).
 */
#define _GNU_SOURCE
#include "hostile.h"

#include <criterion/criterion.h>
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

char hst_dir[256];

void hst_setup(void)
{
    snprintf(hst_dir, sizeof hst_dir, "/tmp/pvr-hostile-XXXXXX");
    cr_assert(mkdtemp(hst_dir) != NULL, "mkdtemp failed");
}

void hst_teardown(void)
{
    char cmd[1024];
    if (!hst_dir[0]) return;
    /* A test may leave a tmpfs mounted only inside its own namespace, so
     * the folder is always plain here. */
    snprintf(cmd, sizeof cmd, "chmod -R u+rwx '%s' 2>/dev/null; rm -rf '%s'", hst_dir, hst_dir);
    if (system(cmd) != 0) cr_log_warn("cleanup of %s failed", hst_dir);
}

const char *hst_path(char *buf, size_t cap, const char *name)
{
    snprintf(buf, cap, "%s/%s", hst_dir, name);
    return buf;
}

void hst_write(const char *name, const void *data, size_t n)
{
    char p[512];
    FILE *f = fopen(hst_path(p, sizeof p, name), "wb");
    cr_assert(f, "cannot create %s", p);
    cr_assert_eq(fwrite(data, 1, n, f), n);
    cr_assert_eq(fclose(f), 0);
}

int hst_exists(const char *name)
{
    char p[512];
    struct stat sb;
    return lstat(hst_path(p, sizeof p, name), &sb) == 0;
}

int hst_extra_files(const char *const *allowed, char *first, size_t cap)
{
    DIR *d = opendir(hst_dir);
    struct dirent *e;
    int n = 0;
    if (first && cap) first[0] = 0;
    cr_assert(d, "cannot list %s", hst_dir);
    while ((e = readdir(d))) {
        const char *const *a;
        int ok = !strcmp(e->d_name, ".") || !strcmp(e->d_name, "..");
        for (a = allowed; a && *a && !ok; a++) ok = !strcmp(*a, e->d_name);
        if (ok) continue;
        if (first && cap && !n) snprintf(first, cap, "%s", e->d_name);
        n++;
    }
    closedir(d);
    return n;
}

void hst_run(char *const argv[], char *const env[], int bound_ms, pvrt_result *r)
{
    cr_assert_eq(pvrt_run(argv, env, bound_ms, r), 0, "cannot start %s", argv[0]);
}

void hst_sh(const char *script, int bound_ms, pvrt_result *r)
{
    char *full;
    size_t n = strlen(script) + 1024;
    char *argv[4];
    full = malloc(n);
    cr_assert(full);
    snprintf(full, n, "RENDER='%s'; RUN='%s'; D='%s'; export RENDER RUN D; cd \"$D\" || exit 99; %s", HST_RENDER, HST_RUN, hst_dir,
             script);
    argv[0] = (char *)"sh";
    argv[1] = (char *)"-c";
    argv[2] = full;
    argv[3] = NULL;
    hst_run(argv, NULL, bound_ms, r);
    free(full);
}

void hst_expect_fail(const pvrt_result *r, const char *needle, const char *what)
{
    const char *out = r->out ? r->out : "";
    cr_expect(!r->timed_out, "%s: timed out (hang); output: %s", what, out);
    cr_expect(!r->signaled, "%s: killed by signal %d; output: %s", what, r->exit_code - 128, out);
    cr_expect(r->exit_code >= 1 && r->exit_code <= 127, "%s: exit %d, want 1..127; output: %s", what,
              r->exit_code, out);
    if (needle)
        cr_expect(strstr(out, needle) != NULL, "%s: message should name '%s'; got: %s", what, needle, out);
}

int hst_can_unshare(void)
{
    static int known = -1;
    if (known < 0)
        known = geteuid() == 0 &&
                system("unshare -m sh -c 'mount -t tmpfs -o size=64k tmpfs /mnt' >/dev/null 2>&1") == 0;
    return known;
}
