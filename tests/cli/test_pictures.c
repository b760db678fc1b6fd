/*
 * test_pictures.c - pvr-render's picture options: --background composited
 * in memory (an EXR shows it), --alpha (straight alpha, clear corners),
 * an orbit as an animated GIF, --show-bricks (every pixel of a one-rank
 * render is the plain render times rank 0's tint; over two shm ranks the
 * image holds both ranks' tints), and the anatomy presets on the shipped
 * heads (the bone preset shows less than the skin preset: bone lies inside).
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include "pvr/pvr.h"
#include "support/launch.h"

#define RENDER PVR_BUILD_DIR "/bin/pvr-render"

static char dir[256];

static void setup(void)
{
    snprintf(dir, sizeof dir, "/tmp/pvr-pict-XXXXXX");
    cr_assert(mkdtemp(dir) != NULL);
}

static void teardown(void)
{
    char cmd[512];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0) cr_log_warn("cleanup of %s failed", dir);
}

TestSuite(pictures, .init = setup, .fini = teardown, .timeout = 120);

static int render(const char *args)
{
    char cmd[2048];
    int st;
    snprintf(cmd, sizeof cmd, "cd '%s' && timeout 60 %s %s -q >log.txt 2>&1", dir, RENDER, args);
    st = system(cmd);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

static pvr_image *load(const char *name)
{
    char p[512];
    pvr_image *img = NULL;
    pvr_err e;
    snprintf(p, sizeof p, "%s/%s", dir, name);
    cr_assert_eq(pvr_image_read(p, &img, &e), PVR_OK, "%s", e.msg);
    return img;
}

static const float *px(const pvr_image *img, int x, int y)
{
    return pvr_image_cpixels(img) + 4 * ((size_t)y * (size_t)pvr_image_width(img) + (size_t)x);
}

Test(pictures, background_reaches_exr_and_alpha_png_is_clear)
{
    pvr_image *a, *b;
    cr_assert_eq(render("builtin:head -s 48x48 --background 0,0,1 -o bg.exr"), 0);
    a = load("bg.exr");
    cr_expect_float_eq(px(a, 0, 0)[2], 1.0, 1e-6, "EXR corner: %g", px(a, 0, 0)[2]);
    cr_expect_float_eq(px(a, 0, 0)[3], 1.0, 1e-6);
    cr_expect_float_eq(px(a, 24, 24)[3], 1.0, 1e-6);
    pvr_image_destroy(a);
    cr_assert_eq(render("builtin:head -s 48x48 --alpha -o a.png"), 0);
    cr_assert_eq(render("builtin:head -s 48x48 -o plain.exr"), 0);
    a = load("a.png");
    b = load("plain.exr");
    cr_expect_eq(px(a, 0, 0)[3], 0.0f, "a clear corner");
    /* the head: read back premultiplied, equal to the render within 8 bits */
    cr_expect_lt(pvr_image_max_abs_diff(a, b), 2.0 / 255, "%g", pvr_image_max_abs_diff(a, b));
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

Test(pictures, orbit_as_gif)
{
    char p[512];
    FILE *f;
    unsigned char head[6];
    pvr_image *a, *b;
    cr_assert_eq(render("builtin:head -s 40x40 --frames 4 --fps 5 -o orbit.gif"), 0);
    snprintf(p, sizeof p, "%s/orbit.gif", dir);
    f = fopen(p, "rb");
    cr_assert(f);
    cr_assert_eq(fread(head, 1, 6, f), 6u);
    fclose(f);
    cr_expect_eq(memcmp(head, "GIF89a", 6), 0);
    /* the first frame is the azimuth-0 view (within GIF's 256 colours) */
    cr_assert_eq(render("builtin:head -s 40x40 -o f0.png"), 0);
    a = load("orbit.gif");
    b = load("f0.png");
    {   /* GIF's palette: small on average, not per pixel */
        double sum = 0;
        int i;
        for (i = 0; i < 40 * 40 * 4; i++) sum += fabs(pvr_image_cpixels(a)[i] - pvr_image_cpixels(b)[i]);
        cr_expect_lt(sum / (40 * 40 * 4), 0.02, "mean difference %g", sum / (40 * 40 * 4));
        cr_expect_lt(pvr_image_max_abs_diff(a, b), 0.25, "%g", pvr_image_max_abs_diff(a, b));
    }
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

/* tint of rank r (frame.c) */
static const float TINT[2][3] = {{1, .3f, .3f}, {.3f, 1, .3f}};

Test(pictures, show_bricks_tints_each_rank)
{
    pvr_image *plain, *one, *two;
    int x, y, c, n0 = 0, n1 = 0, lit = 0;
    cr_assert_eq(render("builtin:head -s 48x48 --ert 1 -o plain.exr"), 0);
    cr_assert_eq(render("builtin:head -s 48x48 --ert 1 --show-bricks -o one.exr"), 0);
    plain = load("plain.exr");
    one = load("one.exr");
    for (y = 0; y < 48; y++)
        for (x = 0; x < 48; x++)
            for (c = 0; c < 4; c++)
                cr_expect_float_eq(px(one, x, y)[c], px(plain, x, y)[c] * (c < 3 ? TINT[0][c] : 1.0f), 1e-6,
                                   "(%d,%d) channel %d", x, y, c);
    {
        char out[300];
        pvrt_result r;
        const char *args[] = {"builtin:head", "-s", "48x48", "--ert", "1", "--show-bricks", "-q", "-o", out, NULL};
        snprintf(out, sizeof out, "%s/two.exr", dir);
        cr_assert_eq(pvrt_run_job("shm", 2, "bin/pvr-render", args, 60000, &r), 0);
        cr_assert(!r.timed_out && r.exit_code == 0, "exit %d: %s", r.exit_code, r.out);
        pvrt_result_free(&r);
    }
    two = load("two.exr");
    for (y = 0; y < 48; y++)
        for (x = 0; x < 48; x++) {
            const float *p = px(plain, x, y), *t = px(two, x, y);
            int is0 = 1, is1 = 1;
            if (p[3] < 0.2f) continue;
            lit++;
            for (c = 0; c < 3; c++) {
                if (!(t[c] > p[c] * TINT[0][c] - 1e-4f && t[c] < p[c] * TINT[0][c] + 1e-4f)) is0 = 0;
                if (!(t[c] > p[c] * TINT[1][c] - 1e-4f && t[c] < p[c] * TINT[1][c] + 1e-4f)) is1 = 0;
            }
            n0 += is0;
            n1 += is1;
        }
    cr_expect_gt(n0, lit / 10, "rank 0's tint on %d of %d lit pixels", n0, lit);
    cr_expect_gt(n1, lit / 10, "rank 1's tint on %d of %d lit pixels", n1, lit);
    pvr_image_destroy(plain);
    pvr_image_destroy(one);
    pvr_image_destroy(two);
}

/* Opaque skin covers more of the view than the bone inside it, on the
 * embedded head and on the shipped 256^2 CT: the presets find both. */
static int coverage(const char *name)
{
    pvr_image *img = load(name);
    int x, y, n = 0;
    for (y = 0; y < pvr_image_height(img); y++)
        for (x = 0; x < pvr_image_width(img); x++) n += px(img, x, y)[3] > 0.5f;
    pvr_image_destroy(img);
    return n;
}

Test(pictures, anatomy_presets_on_the_heads)
{
    char args[512];
    const char *vols[] = {"builtin:head", PVR_SOURCE_DIR "/data/cthead_256x256x113_uint16.nhdr"};
    int v;
    for (v = 0; v < 2; v++) {
        int skin, bone;
        snprintf(args, sizeof args, "%s -s 48x48 --tf ct-skin -o skin.exr", vols[v]);
        cr_assert_eq(render(args), 0, "%s", args);
        snprintf(args, sizeof args, "%s -s 48x48 --tf ct-bone -o bone.exr", vols[v]);
        cr_assert_eq(render(args), 0, "%s", args);
        skin = coverage("skin.exr");
        bone = coverage("bone.exr");
        cr_expect_gt(skin, 300, "%s: skin covers %d pixels", vols[v], skin);
        cr_expect_gt(bone, 100, "%s: bone covers %d pixels", vols[v], bone);
        cr_expect_gt(skin, bone, "%s: skin %d, bone %d", vols[v], skin, bone);
    }
}
