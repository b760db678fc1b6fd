/*
 * test_cli.c - pvr-render as a user meets it: every bad input exits
 * non-zero with a message naming the problem and leaves no output file;
 * good input writes a readable image.
 */
#include <criterion/criterion.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include "pvr/pvr.h"

#define RENDER PVR_BUILD_DIR "/bin/pvr-render"

static char tmpdir[256];

static void setup(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/pvr-cli-XXXXXX");
    cr_assert(mkdtemp(tmpdir) != NULL);
}

static void teardown(void)
{
    char cmd[512];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    if (system(cmd) != 0) cr_log_warn("cleanup of %s failed", tmpdir);
}

/* Runs `pvr-render ARGS` (a shell fragment) with a time bound; returns
 * the exit status and fills out with stderr+stdout. */
static int run(const char *args, char *out, size_t cap)
{
    char cmd[2048], log[300];
    FILE *f;
    size_t n;
    int st;
    snprintf(log, sizeof log, "%s/log.txt", tmpdir);
    snprintf(cmd, sizeof cmd, "cd '%s' && timeout 60 %s %s >'%s' 2>&1", tmpdir, RENDER, args, log);
    st = system(cmd);
    f = fopen(log, "r");
    n = f ? fread(out, 1, cap - 1, f) : 0;
    out[n] = 0;
    if (f) fclose(f);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

static int exists(const char *name)
{
    char p[512];
    struct stat sb;
    snprintf(p, sizeof p, "%s/%s", tmpdir, name);
    return stat(p, &sb) == 0;
}

static void write_file(const char *name, const void *data, size_t n)
{
    char p[512];
    FILE *f;
    snprintf(p, sizeof p, "%s/%s", tmpdir, name);
    f = fopen(p, "wb");
    cr_assert(f);
    cr_assert_eq(fwrite(data, 1, n, f), n);
    fclose(f);
}

static void expect_fail(const char *args, const char *needle)
{
    char out[8192];
    int rc = run(args, out, sizeof out);
    cr_expect(rc != 0 && rc < 128, "'%s' should fail cleanly, got %d: %s", args, rc, out);
    cr_expect(strstr(out, needle) != NULL, "'%s': message should mention '%s', got: %s", args, needle, out);
    cr_expect(!exists("out.png"), "'%s' left an output file", args);
}

TestSuite(cli, .init = setup, .fini = teardown, .timeout = 120);

Test(cli, renders_builtin_head_to_png)
{
    char out[8192];
    pvr_image *img;
    pvr_err e;
    char p[512];
    int rc = run("builtin:head --size 64x48 -o out.png --json", out, sizeof out);
    cr_assert_eq(rc, 0, "%s", out);
    cr_expect(strstr(out, "\"phases\"") && strstr(out, "\"render\"") && strstr(out, "\"samples\""), "%s", out);
    snprintf(p, sizeof p, "%s/out.png", tmpdir);
    cr_assert_eq(pvr_image_read(p, &img, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(pvr_image_width(img), 64);
    cr_expect_eq(pvr_image_height(img), 48);
    pvr_image_destroy(img);
}

Test(cli, help_and_version)
{
    char out[8192];
    cr_expect_eq(run("--help", out, sizeof out), 0);
    cr_expect(strstr(out, "--supersample") && strstr(out, "examples"));
    cr_expect_eq(run("--version", out, sizeof out), 0);
    cr_expect(strstr(out, PVR_VERSION) != NULL);
}

Test(cli, bad_options_are_named)
{
    expect_fail("builtin:head -o out.png --rate 0", "--rate");
    expect_fail("builtin:head -o out.png --rate abc", "--rate");
    expect_fail("builtin:head -o out.png --size 0x10", "--size");
    expect_fail("builtin:head -o out.png --size 10", "--size");
    expect_fail("builtin:head -o out.png --supersample 99", "--supersample");
    expect_fail("builtin:head -o out.png --ert 1.5", "--ert");
    expect_fail("builtin:head -o out.png --zoom -2", "--zoom");
    expect_fail("builtin:head -o out.png --fov 200", "--fov");
    expect_fail("builtin:head -o out.png --shading toon", "--shading");
    expect_fail("builtin:head -o out.png --elevation 120", "--elevation");
    expect_fail("builtin:head -o out.png --eye 1,2", "--eye");
    expect_fail("builtin:head -o out.png --threads -1", "--threads");
    expect_fail("builtin:head -o out.png --bogus", "unknown option");
    expect_fail("builtin:head -o out.jpg", ".png or .exr");
    expect_fail("-o out.png", "no VOLUME");
    expect_fail("builtin:head -o out.png --eye 0,0,0 --focus 0,0,0", "eye");
    expect_fail("builtin:head -o out.png --tf nosuch.json", "nosuch.json");
}

Test(cli, bad_volumes_are_named)
{
    static const unsigned char bytes[100] = {0};
    write_file("short.raw", bytes, 100);
    expect_fail("missing.nhdr -o out.png", "missing.nhdr");
    expect_fail("short.raw --raw 8x8x8:uint8 -o out.png", "short.raw");
    expect_fail("short.raw --raw 100000x100000x100000:uint8 -o out.png", "overflow");
    expect_fail("short.raw --raw 4x4x4:int64 -o out.png", "int64");
    expect_fail("builtin:ml:0 -o out.png", "builtin:ml");
    expect_fail("builtin:teapot -o out.png", "builtin:teapot");
    {
        const char *hdr = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4\nencoding: raw\n\n";
        write_file("bad.nrrd", hdr, strlen(hdr));
        expect_fail("bad.nrrd -o out.png", "bad.nrrd");
    }
    {
        const char *hdr = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw\n\nxx";
        write_file("trunc.nrrd", hdr, strlen(hdr));
        expect_fail("trunc.nrrd -o out.png", "trunc.nrrd");
    }
}

Test(cli, bad_tf_json_is_named)
{
    const char *bad = "[{\"Name\": \"x\", \"RGBPoints\": [0, 1, 0]}]";
    const char *notjson = "{ this is not json";
    write_file("bad.json", bad, strlen(bad));
    write_file("notjson.json", notjson, strlen(notjson));
    expect_fail("builtin:head -o out.png --tf bad.json", "RGBPoints");
    expect_fail("builtin:head -o out.png --tf notjson.json", "notjson.json");
}

Test(cli, unwritable_output_leaves_nothing)
{
    char out[8192];
    int rc = run("builtin:head --size 16x16 -o /nonexistent-dir/out.png", out, sizeof out);
    cr_expect(rc != 0 && rc < 128, "%s", out);
    cr_expect(strstr(out, "/nonexistent-dir") != NULL, "%s", out);
}

Test(cli, paraview_tf_file_renders)
{
    const char *tf = "[{\"Name\": \"skin\", \"ColorSpace\": \"RGB\", \"RGBPoints\": [0, 0, 0, 0, 500, 1, 0.8, 0.6, 3926, 1, 1, 1],"
                     " \"Points\": [0, 0, 0.5, 0, 400, 0, 0.5, 0, 600, 1, 0.5, 0, 3926, 1, 0.5, 0]}]";
    char out[8192];
    write_file("skin.json", tf, strlen(tf));
    cr_expect_eq(run("builtin:head --size 32x32 --tf skin.json -o out.exr -q", out, sizeof out), 0, "%s", out);
    cr_expect(exists("out.exr"));
}

Test(cli, error_budget_says_what_it_chose)
{
    char out[8192];
    int rc = run("builtin:head --size 64x64 --error-budget 0.02 -o out.png", out, sizeof out);
    cr_assert_eq(rc, 0, "%s", out);
    cr_expect(strstr(out, "error budget 0.02: chose rate") != NULL, "%s", out);
    cr_expect(strstr(out, "calibration RMSE") != NULL, "%s", out);
    {
        char p[512];
        snprintf(p, sizeof p, "%s/out.png", tmpdir);
        cr_assert(exists("out.png"));
        remove(p);
    }
    expect_fail("builtin:head -o out.png --error-budget 0", "--error-budget");
    expect_fail("builtin:head -o out.png --preint --rate 0.25", "pre-integration");
}
