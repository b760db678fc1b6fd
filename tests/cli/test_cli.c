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
#include <cjson/cJSON.h>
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

/* Per-channel sums and maxima of an image region [x0,x1) x [y0,y1). */
typedef struct chan_stats {
    double sum[3], max[3];
} chan_stats;

static chan_stats region_stats(const pvr_image *img, int x0, int y0, int x1, int y1)
{
    chan_stats st;
    const float *px = pvr_image_cpixels(img);
    int w = pvr_image_width(img), x, y, c;
    memset(&st, 0, sizeof st);
    for (y = y0; y < y1; y++)
        for (x = x0; x < x1; x++)
            for (c = 0; c < 3; c++) {
                double v = px[4 * ((size_t)y * (size_t)w + (size_t)x) + (size_t)c];
                st.sum[c] += v;
                if (v > st.max[c]) st.max[c] = v;
            }
    return st;
}

/* The PNG holds the head, not just any image of the right size: lit
 * pixels in the middle, background (black) in every corner. */
Test(cli, renders_builtin_head_to_png)
{
    char out[8192];
    pvr_image *img;
    pvr_err e;
    char p[512];
    chan_stats mid, corner;
    int c, k;
    int rc = run("builtin:head --size 64x48 -o out.png --json", out, sizeof out);
    cr_assert_eq(rc, 0, "%s", out);
    cr_expect(strstr(out, "\"phases\"") && strstr(out, "\"render\"") && strstr(out, "\"samples\""), "%s", out);
    snprintf(p, sizeof p, "%s/out.png", tmpdir);
    cr_assert_eq(pvr_image_read(p, &img, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_image_width(img), 64);
    cr_assert_eq(pvr_image_height(img), 48);
    mid = region_stats(img, 24, 16, 40, 32);
    cr_expect_gt(mid.max[0] + mid.max[1] + mid.max[2], 0.3, "the middle is dark: max %g %g %g", mid.max[0],
                 mid.max[1], mid.max[2]);
    cr_expect_gt(mid.sum[0], 0.1 * 16 * 16, "too few lit pixels in the middle (red sum %g)", mid.sum[0]);
    for (k = 0; k < 4; k++) {
        int x0 = k & 1 ? 60 : 0, y0 = k & 2 ? 44 : 0;
        corner = region_stats(img, x0, y0, x0 + 4, y0 + 4);
        for (c = 0; c < 3; c++)
            cr_expect_eq(corner.max[c], 0.0, "corner %d channel %d is %g, not the black background", k, c,
                         corner.max[c]);
    }
    pvr_image_destroy(img);
}

/* --json reports the memory: bytes per voxel of the bricks (the int16 head
 * keeps 2 bytes per voxel, plus its ghost and face layers and macrocells),
 * the largest brick, and the peak resident set size of the process. */
Test(cli, json_reports_memory)
{
    char out[8192];
    const char *brace;
    cJSON *j, *m, *bpv, *bb, *rss;
    int rc = run("builtin:head --size 32x32 -o out.png --json", out, sizeof out);
    cr_assert_eq(rc, 0, "%s", out);
    brace = strchr(out, '{');
    cr_assert(brace, "%s", out);
    j = cJSON_Parse(brace);
    cr_assert(j, "not JSON: %s", out);
    m = cJSON_GetObjectItemCaseSensitive(j, "memory");
    bpv = m ? cJSON_GetObjectItemCaseSensitive(m, "brick_bytes_per_voxel") : NULL;
    bb = m ? cJSON_GetObjectItemCaseSensitive(m, "brick_bytes_max_rank") : NULL;
    rss = m ? cJSON_GetObjectItemCaseSensitive(m, "peak_rss_max_rank") : NULL;
    cr_assert(cJSON_IsNumber(bpv) && cJSON_IsNumber(bb) && cJSON_IsNumber(rss), "no memory object: %s", out);
    cr_expect(bpv->valuedouble >= 2 && bpv->valuedouble <= 2.5, "int16 head: %g bytes per voxel", bpv->valuedouble);
    cr_expect(bb->valuedouble >= 2.0 * 64 * 64 * 93, "brick bytes %g", bb->valuedouble);
    cr_expect(rss->valuedouble > bb->valuedouble, "peak RSS %g below the brick's %g bytes", rss->valuedouble,
              bb->valuedouble);
    cJSON_Delete(j);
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
    expect_fail("builtin:head -o out.tiff", ".png, .exr, .jpg or .gif");
    expect_fail("builtin:head --alpha -o out.jpg", "--alpha");
    expect_fail("builtin:head --alpha --background 1,1,1 -o out.png", "exclude");
    expect_fail("builtin:head --fps 0 --frames 2 -o out.gif", "--fps");
    expect_fail("builtin:head -o out.png --wire f64", "--wire");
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

/* The TF file is used, not parsed and then ignored: a pure green TF (no
 * shading, so no white highlights) gives a green image; the default preset
 * would be skin coloured (red dominant). */
Test(cli, paraview_tf_file_renders)
{
    const char *tf = "[{\"Name\": \"green\", \"ColorSpace\": \"RGB\", \"RGBPoints\": [0, 0, 1, 0, 3926, 0, 1, 0],"
                     " \"Points\": [0, 0, 0.5, 0, 400, 0, 0.5, 0, 600, 1, 0.5, 0, 3926, 1, 0.5, 0]}]";
    char out[8192], p[512];
    pvr_image *img;
    pvr_err e;
    chan_stats all;
    write_file("green.json", tf, strlen(tf));
    cr_assert_eq(run("builtin:head --size 32x32 --tf green.json --shading none -o out.png -q", out, sizeof out), 0,
                 "%s", out);
    snprintf(p, sizeof p, "%s/out.png", tmpdir);
    cr_assert_eq(pvr_image_read(p, &img, &e), PVR_OK, "%s", e.msg);
    all = region_stats(img, 0, 0, 32, 32);
    cr_expect_gt(all.max[1], 0.5, "no green: max %g", all.max[1]);
    cr_expect_gt(all.sum[1], 20.0, "too little green: sum %g", all.sum[1]);
    cr_expect_leq(all.max[0], 1.0 / 255, "red %g in a green TF's image", all.max[0]);
    cr_expect_leq(all.max[2], 1.0 / 255, "blue %g in a green TF's image", all.max[2]);
    pvr_image_destroy(img);
    /* and EXR output from the same TF */
    cr_expect_eq(run("builtin:head --size 32x32 --tf green.json -o out.exr -q", out, sizeof out), 0, "%s", out);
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
