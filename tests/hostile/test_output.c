/*
 * test_output.c - pvr-render's output file against hostile and careless
 * use: format-bearing, long and odd names; a full disk; a file-size limit;
 * signals during the write; permissions of a replaced file; names in the
 * --json output. Each case asserts the exit status, a message naming the
 * problem, and that no other file appeared and the old file survived.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <cjson/cJSON.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include "hostile.h"
#include "pvr/pvr.h"

TestSuite(hostile_output, .init = hst_setup, .fini = hst_teardown, .timeout = 240);

static void render(const char *const *extra, pvrt_result *r)
{
    char *argv[40];
    int n = 0, i;
    argv[n++] = (char *)HST_RENDER;
    for (i = 0; extra[i]; i++) argv[n++] = (char *)extra[i];
    argv[n] = NULL;
    hst_run(argv, NULL, 120000, r);
}

static char *slurp(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    char *b;
    long n;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    b = malloc((size_t)n + 1);
    cr_assert(b);
    cr_assert_eq(fread(b, 1, (size_t)n, f), (size_t)n);
    fclose(f);
    b[n] = 0;
    *len = (size_t)n;
    return b;
}

/* 1 when path reads back as an image of w x h with some lit pixel. */
static int good_image(const char *path, int w, int h)
{
    pvr_image *img = NULL;
    pvr_err e;
    int ok;
    if (pvr_image_read(path, &img, &e)) return 0;
    ok = pvr_image_width(img) == w && pvr_image_height(img) == h;
    if (ok) {
        const float *p = pvr_image_cpixels(img);
        size_t i, n = (size_t)w * (size_t)h, lit = 0;
        for (i = 0; i < n; i++) lit += p[4 * i] > 0.05f;
        ok = lit > 0;
    }
    pvr_image_destroy(img);
    return ok;
}

Test(hostile_output, format_fields_are_refused)
{
    static const char *const bad[] = {"%s%d.png", "%n%d.png", "%x-%x-%x-%x-%d.png", "%d%d.png", "f%5s.png",
                                      "%%d.png", "%.3d.png", "%-3d.png", "%ld.png", "%010d.png", "%*d.png", NULL};
    int i;
    for (i = 0; bad[i]; i++) {
        pvrt_result r;
        char out[PATH_MAX];
        const char *args[] = {"builtin:ml:8", "-s", "16x16", "-n", "2", "-q", "-o", out, NULL};
        hst_path(out, sizeof out, bad[i]);
        render(args, &r);
        hst_expect_fail(&r, "frame-number field", bad[i]);
        cr_expect_eq(hst_extra_files(NULL, NULL, 0), 0, "%s left a file", bad[i]);
        pvrt_result_free(&r);
    }
}

Test(hostile_output, one_field_names_every_frame)
{
    pvrt_result r;
    char out[PATH_MAX], first[64];
    const char *args[] = {"builtin:ml:8", "-s", "16x16", "-n", "3", "-q", "-o", out, NULL};
    const char *want[] = {"f-000-%.png", "f-001-%.png", "f-002-%.png", NULL};
    /* A '%' is literal only with one frame; with several it must be the
     * field. So the trailing '%' here is refused, and the name without it
     * names every frame. */
    hst_path(out, sizeof out, "f-%03d-%.png");
    render(args, &r);
    hst_expect_fail(&r, "frame-number field", "trailing %");
    pvrt_result_free(&r);
    hst_path(out, sizeof out, "f-%03d-.png");
    render(args, &r);
    cr_assert_eq(r.exit_code, 0, "%s", r.out);
    pvrt_result_free(&r);
    cr_expect(hst_exists("f-000-.png") && hst_exists("f-001-.png") && hst_exists("f-002-.png"));
    cr_expect_eq(hst_extra_files((const char *const[]){"f-000-.png", "f-001-.png", "f-002-.png", NULL}, first,
                                 sizeof first),
                 0, "extra file %s", first);
    (void)want;
    {
        /* With one frame the name is taken literally, '%' and all. */
        const char *one[] = {"builtin:ml:8", "-s", "16x16", "-q", "-o", out, NULL};
        hst_path(out, sizeof out, "100%s%n%d.png");
        render(one, &r);
        cr_expect_eq(r.exit_code, 0, "%s", r.out);
        cr_expect(hst_exists("100%s%n%d.png"));
        pvrt_result_free(&r);
    }
}

Test(hostile_output, long_names_are_never_truncated)
{
    pvrt_result r;
    char out[PATH_MAX + 64], name[300], victim[PATH_MAX], sub[PATH_MAX];
    const char *args[] = {"builtin:ml:8", "-s", "16x16", "-q", "-o", out, NULL};
    int i;
    /* A legal 252-character name is written (the temporary name must not
     * pass NAME_MAX). */
    memset(name, 'a', 248);
    strcpy(name + 248, ".png");
    hst_path(out, sizeof out, name);
    render(args, &r);
    cr_expect_eq(r.exit_code, 0, "252-char name: %s", r.out);
    cr_expect(good_image(out, 16, 16));
    pvrt_result_free(&r);
    unlink(out);
    /* A name over NAME_MAX is refused by length, with nothing written. */
    memset(name, 'b', 290);
    strcpy(name + 290, ".png");
    hst_path(out, sizeof out, name);
    render(args, &r);
    hst_expect_fail(&r, "at most 255", "long name");
    cr_expect_eq(hst_extra_files(NULL, NULL, 0), 0);
    pvrt_result_free(&r);
    /* A path over 1023 characters in folders that exist: written under
     * exactly its own name, not a truncated one (the old code wrote the
     * first 1023 characters' file). */
    hst_path(sub, sizeof sub, "");
    for (i = 0; i < 6; i++) {
        size_t n = strlen(sub);
        memset(sub + n, 'd', 200);
        sub[n + 200] = '/';
        sub[n + 201] = 0;
        cr_assert(mkdir(sub, 0755) == 0 || errno == EEXIST);
    }
    snprintf(out, sizeof out, "%simage.png", sub);
    cr_assert(strlen(out) > 1100);
    memcpy(victim, out, 1023); /* what a 1024-byte buffer held */
    victim[1023] = 0;
    {
        FILE *f = fopen(victim, "wb");
        if (f) { /* the truncated name may be a folder prefix; only a file counts */
            fputs("victim", f);
            fclose(f);
        }
    }
    render(args, &r);
    cr_expect_eq(r.exit_code, 0, "long path: %s", r.out);
    cr_expect(good_image(out, 16, 16), "the image is not under its own long name");
    {
        size_t n;
        char *v = slurp(victim, &n);
        if (v) cr_expect(n == 6 && !memcmp(v, "victim", 6), "a shorter-named file was overwritten");
        free(v);
    }
    pvrt_result_free(&r);
    /* A path of PATH_MAX or more is refused by length. */
    {
        size_t n;
        strcpy(out, hst_dir);
        n = strlen(out);
        while (n < PATH_MAX + 10) {
            out[n++] = '/';
            out[n++] = '.';
        }
        strcpy(out + n, "/x.png");
        render(args, &r);
        hst_expect_fail(&r, "too long", "PATH_MAX");
        pvrt_result_free(&r);
    }
}

Test(hostile_output, replaced_file_keeps_its_permissions)
{
    pvrt_result r;
    char out[PATH_MAX];
    struct stat sb;
    const char *args[] = {"builtin:ml:8", "-s", "16x16", "-q", "-o", out, NULL};
    hst_path(out, sizeof out, "secret.png");
    hst_write("secret.png", "old", 3);
    cr_assert_eq(chmod(out, 0600), 0);
    render(args, &r);
    cr_expect_eq(r.exit_code, 0, "%s", r.out);
    pvrt_result_free(&r);
    cr_assert_eq(stat(out, &sb), 0);
    cr_expect_eq(sb.st_mode & 07777, 0600, "mode is %o", (unsigned)(sb.st_mode & 07777));
    cr_expect(good_image(out, 16, 16));
}

/* Disk full: a 64 KiB tmpfs in a private mount namespace. The old image
 * must survive byte for byte, no other file may appear, the message must
 * name ENOSPC, and the status is non-zero. */
Test(hostile_output, disk_full_keeps_the_old_file)
{
    static const char *const fills[] = {"0", "52", "59", NULL}; /* KiB taken before the render */
    int i;
    if (!hst_can_unshare()) cr_skip_test("needs root and unshare -m for a private tmpfs");
    for (i = 0; fills[i]; i++) {
        pvrt_result r;
        char script[2048];
        snprintf(script, sizeof script,
                 "mkdir m && unshare -m sh -c '"
                 "mount -t tmpfs -o size=64k tmpfs m || exit 97; "
                 "$RENDER builtin:head -s 16x16 -q -o m/old.png || exit 98; cp m/old.png ref.png; "
                 "[ %s -gt 0 ] && { dd if=/dev/zero of=m/fill bs=1024 count=%s 2>/dev/null; sync; }; "
                 "$RENDER builtin:head -s 512x512 -q -o m/old.png; rc=$?; "
                 "rm -f m/fill; ls -A m > list.txt; cmp -s m/old.png ref.png && echo SAME > same.txt; exit $rc'",
                 fills[i], fills[i]);
        hst_sh(script, 120000, &r);
        cr_assert(r.exit_code != 97 && r.exit_code != 98, "setup failed: %s", r.out);
        hst_expect_fail(&r, "ENOSPC", fills[i]);
        cr_expect(hst_exists("same.txt"), "fill %s KiB: the old PNG was replaced or damaged", fills[i]);
        {
            size_t n;
            char p[PATH_MAX], *l = slurp(hst_path(p, sizeof p, "list.txt"), &n);
            cr_expect(l && !strcmp(l, "old.png\n"), "fill %s KiB: files left on the full disk: %s", fills[i],
                      l ? l : "?");
            free(l);
        }
        pvrt_result_free(&r);
        hst_sh("rm -rf m same.txt list.txt ref.png", 10000, &r);
        pvrt_result_free(&r);
    }
}

/* ulimit -f: the write fails with EFBIG and a message; SIGXFSZ does not
 * kill the process halfway through the file. */
Test(hostile_output, file_size_limit_is_an_error)
{
    pvrt_result r;
    hst_sh("$RENDER builtin:head -s 16x16 -q -o old.exr && cp old.exr ref.exr && "
           "(ulimit -f 64; exec $RENDER builtin:head -s 1024x1024 -q -o old.exr); rc=$?; "
           "cmp -s old.exr ref.exr || echo CHANGED; exit $rc",
           120000, &r);
    hst_expect_fail(&r, "EFBIG", "ulimit -f");
    cr_expect(!strstr(r.out, "CHANGED"), "the old file changed: %s", r.out);
    cr_expect_eq(hst_extra_files((const char *const[]){"old.exr", "ref.exr", NULL}, NULL, 0), 0);
    pvrt_result_free(&r);
}

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

/*
 * Signals at many moments of a large EXR render-and-write. Whenever the
 * signal lands, the folder must afterwards hold either the old image or a
 * complete new one, and nothing else. The moments are spread over the
 * measured length of one undisturbed run, so several of them fall inside
 * the write; the property is checked for every one, so the test does not
 * depend on where they fall.
 */
Test(hostile_output, signals_during_write_leave_no_temporary)
{
    static const int sigs[] = {SIGTERM, SIGINT, SIGHUP, SIGUSR1, SIGQUIT};
    char out[PATH_MAX];
    const char *args[] = {"builtin:ml:8", "-s", "2048x2048", "-q", "-o", out, NULL};
    pvrt_result r;
    double t0, full;
    int k;
    hst_path(out, sizeof out, "img.exr");
    t0 = now_ms();
    render(args, &r);
    full = now_ms() - t0;
    cr_assert_eq(r.exit_code, 0, "%s", r.out);
    pvrt_result_free(&r);
    for (k = 0; k < 10; k++) {
        pid_t pid = fork();
        int st = 0;
        double at = full * (0.3 + 0.08 * k);
        struct timespec d;
        cr_assert(pid >= 0);
        if (pid == 0) {
            int devnull = open("/dev/null", O_WRONLY);
            dup2(devnull, 1);
            dup2(devnull, 2);
            execv(HST_RENDER, (char *const *)(const char *const[]){HST_RENDER, "builtin:ml:8", "-s", "2048x2048",
                                                                   "-q", "-o", out, NULL});
            _exit(127);
        }
        d.tv_sec = (time_t)(at / 1000);
        d.tv_nsec = (long)((at - 1000.0 * (double)d.tv_sec) * 1e6);
        nanosleep(&d, NULL);
        kill(pid, sigs[k % 5]);
        cr_assert_eq(waitpid(pid, &st, 0), pid);
        cr_expect((WIFSIGNALED(st) && WTERMSIG(st) == sigs[k % 5]) || (WIFEXITED(st) && WEXITSTATUS(st) == 0),
                  "signal %d: status %#x", sigs[k % 5], st);
        cr_expect_eq(hst_extra_files((const char *const[]){"img.exr", NULL}, NULL, 0), 0,
                     "signal %d at %.0f ms left a file", sigs[k % 5], at);
        cr_expect(good_image(out, 2048, 2048), "signal %d at %.0f ms: img.exr is not a complete image",
                  sigs[k % 5], at);
    }
}

/* The same under pvr-run (Ctrl-C reaches the launcher, which ends the
 * ranks): still no temporary file and a complete image. */
Test(hostile_output, launcher_interrupt_leaves_no_temporary)
{
    char out[PATH_MAX];
    int k;
    hst_path(out, sizeof out, "img.exr");
    for (k = 0; k < 4; k++) {
        pvrt_result r;
        char script[PATH_MAX + 512];
        snprintf(script, sizeof script,
                 "$RUN -n 2 -t shm -- $RENDER builtin:ml:8 -s 2048x2048 -q -o '%s' & p=$!; "
                 "sleep 0.%d; kill -INT $p; wait $p; exit 0",
                 out, 3 + 2 * k);
        hst_sh(script, 120000, &r);
        cr_expect(!r.timed_out, "pvr-run did not end: %s", r.out);
        cr_expect_eq(hst_extra_files((const char *const[]){"img.exr", NULL}, NULL, 0), 0, "run %d left a file", k);
        if (hst_exists("img.exr")) cr_expect(good_image(out, 2048, 2048), "run %d: partial image", k);
        pvrt_result_free(&r);
    }
}

Test(hostile_output, json_escapes_the_file_name)
{
    pvrt_result r;
    char out[PATH_MAX];
    const char *args[] = {"builtin:ml:8", "-s", "16x16", "--json", "-o", out, NULL};
    cJSON *j, *img, *file;
    const char *brace;
    hst_path(out, sizeof out, "a\"b\\c\n\t}, \"x\": {\".png");
    render(args, &r);
    cr_assert_eq(r.exit_code, 0, "%s", r.out);
    brace = strchr(r.out, '{');
    cr_assert(brace);
    j = cJSON_Parse(brace);
    cr_assert(j, "--json output does not parse: %s", r.out);
    img = cJSON_GetObjectItemCaseSensitive(j, "image");
    file = img ? cJSON_GetObjectItemCaseSensitive(img, "file") : NULL;
    cr_expect(cJSON_IsString(file) && !strcmp(file->valuestring, out), "file is not the name given");
    cr_expect(!cJSON_GetObjectItemCaseSensitive(j, "x"), "the name injected a key");
    cJSON_Delete(j);
    pvrt_result_free(&r);
}

Test(hostile_output, camera_options_that_make_no_camera)
{
    pvrt_result r;
    /* --up sets the orbit camera's axis too now; a zero axis or one along
     * the view has no meaning and must be named, not ignored. */
    const char *zero[] = {"builtin:ml:8", "-s", "16x16", "--up", "0,0,0", "-o", "x.png", NULL};
    render(zero, &r);
    hst_expect_fail(&r, "up", "--up 0,0,0");
    cr_expect(!hst_exists("x.png"));
    pvrt_result_free(&r);
}

Test(hostile_output, huge_spacing_names_the_box)
{
    pvrt_result r;
    char vol[PATH_MAX], out[PATH_MAX];
    unsigned char v[64];
    const char *args[] = {vol, "--raw", "4x4x4:uint8:1e200", "-s", "16x16", "-o", out, NULL};
    memset(v, 200, sizeof v);
    hst_write("v.raw", v, sizeof v);
    hst_path(vol, sizeof vol, "v.raw");
    hst_path(out, sizeof out, "o.png");
    render(args, &r);
    hst_expect_fail(&r, "spacing", "spacing 1e200");
    cr_expect(!hst_exists("o.png"));
    pvrt_result_free(&r);
}
