/*
 * test_image.c - pvr_image_write / pvr_image_read through OpenImageIO:
 * EXR round trips floats bit for bit; PNG matches the over-background
 * value within 1/255; extension rules; atomic replace and no stray
 * temporary files; failures leave no file.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include "tio.h"

TestSuite(image, .init = tio_setup, .fini = tio_teardown, .timeout = 60);

/* A premultiplied test pattern: alpha ramps across x, colour <= alpha,
 * with values that are not representable in 8 bits or half floats. */
static pvr_image *pattern(int w, int h, float seed)
{
    pvr_image *img = NULL;
    float *px;
    int x, y;
    pvr_rect all;
    cr_assert_eq(pvr_image_create(w, h, &img), PVR_OK);
    px = pvr_image_pixels(img);
    for (y = 0; y < h; y++)
        for (x = 0; x < w; x++) {
            float *p = px + 4 * ((size_t)y * w + x);
            float a = (float)x / (float)(w - 1);
            p[3] = a;
            p[0] = a * (0.1234567f + seed * (float)y / (float)h);
            p[1] = a * 0.987654321f * (float)(h - y) / (float)h;
            p[2] = a * (float)((x * 7 + y * 3) % 11) / 10.0f;
        }
    all.x0 = 0;
    all.y0 = 0;
    all.x1 = w;
    all.y1 = h;
    pvr_image_set_active(img, all);
    return img;
}

Test(image, exr_round_trip_exact)
{
    char p[TIO_PATH_MAX];
    pvr_image *a = pattern(37, 23, 0.5f), *b = NULL;
    pvr_err err = {""};
    size_t n = 37 * 23 * 4;
    cr_assert_eq(pvr_image_write(a, tio_path(p, "out.exr"), NULL, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_width(b), 37);
    cr_assert_eq(pvr_image_height(b), 23);
    cr_expect_eq(memcmp(pvr_image_cpixels(a), pvr_image_cpixels(b), n * sizeof(float)), 0, "EXR floats differ");
    cr_expect_eq(pvr_image_max_abs_diff(a, b), 0.0);
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

static void png_check(const float *bg, const char *name)
{
    char p[TIO_PATH_MAX];
    pvr_image *a = pattern(40, 30, 0.8f), *b = NULL;
    pvr_err err = {""};
    const float *pa, *pb;
    float zero[3] = {0, 0, 0};
    const float *g = bg ? bg : zero;
    size_t i;
    double worst = 0;
    cr_assert_eq(pvr_image_write(a, tio_path(p, name), bg, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_assert(pvr_image_width(b) == 40 && pvr_image_height(b) == 30);
    pa = pvr_image_cpixels(a);
    pb = pvr_image_cpixels(b);
    for (i = 0; i < 40 * 30; i++) {
        int c;
        for (c = 0; c < 3; c++) {
            double want = pa[4 * i + c] + (1.0 - pa[4 * i + 3]) * g[c];
            double d;
            if (want > 1) want = 1;
            if (want < 0) want = 0;
            d = fabs(pb[4 * i + c] - want);
            if (d > worst) worst = d;
        }
        cr_expect_eq(pb[4 * i + 3], 1.0f, "PNG pixels read back opaque");
    }
    /* Rounding to 8 bits: at most half a step, plus float slack. */
    cr_expect_leq(worst, 0.5 / 255.0 + 1e-6, "worst PNG error %g", worst);
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

Test(image, png_over_black) { png_check(NULL, "black.png"); }

Test(image, png_over_background)
{
    const float bg[3] = {1.0f, 0.5f, 0.25f};
    png_check(bg, "bg.PNG");
}

Test(image, png_clamps_out_of_range)
{
    char p[TIO_PATH_MAX];
    pvr_image *a = NULL, *b = NULL;
    float *px;
    const float *pb;
    cr_assert_eq(pvr_image_create(2, 1, &a), PVR_OK);
    px = pvr_image_pixels(a);
    px[0] = 3.0f;   px[1] = -1.0f;   px[2] = NAN;  px[3] = 1.0f;
    px[4] = 0.25f;  px[5] = 0.5f;    px[6] = 1.0f; px[7] = 1.0f;
    pvr_image_set_active(a, (pvr_rect){0, 0, 2, 1});
    cr_assert_eq(pvr_image_write(a, tio_path(p, "clamp.png"), NULL, NULL), PVR_OK);
    cr_assert_eq(pvr_image_read(p, &b, NULL), PVR_OK);
    pb = pvr_image_cpixels(b);
    cr_expect_eq(pb[0], 1.0f);
    cr_expect_eq(pb[1], 0.0f);
    cr_expect_eq(pb[2], 0.0f);
    cr_expect_float_eq(pb[4], 64.0f / 255.0f, 1e-6); /* 0.25 * 255 = 63.75 rounds to 64 */
    cr_expect_float_eq(pb[5], 128.0f / 255.0f, 1e-6); /* 127.5 rounds up */
    cr_expect_eq(pb[6], 1.0f);
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

Test(image, exr_uppercase_extension_and_active_rect)
{
    char p[TIO_PATH_MAX];
    pvr_image *a = NULL, *b = NULL;
    float *px;
    pvr_rect r;
    cr_assert_eq(pvr_image_create(16, 8, &a), PVR_OK);
    px = pvr_image_pixels(a);
    px[4 * (3 * 16 + 5) + 0] = 0.5f;
    px[4 * (3 * 16 + 5) + 3] = 0.5f;
    px[4 * (6 * 16 + 9) + 3] = 0.25f;
    pvr_image_set_active(a, (pvr_rect){5, 3, 10, 7});
    cr_assert_eq(pvr_image_write(a, tio_path(p, "UP.EXR"), NULL, NULL), PVR_OK);
    cr_assert_eq(pvr_image_read(p, &b, NULL), PVR_OK);
    cr_expect_eq(pvr_image_max_abs_diff(a, b), 0.0);
    r = pvr_image_active(b);
    /* The read image's active rectangle must cover every non-zero pixel. */
    cr_expect(r.x0 <= 5 && r.y0 <= 3 && r.x1 >= 10 && r.y1 >= 7, "active %d,%d-%d,%d", r.x0, r.y0, r.x1, r.y1);
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

Test(image, bad_extensions)
{
    static const char *const names[] = {"x.tif", "x.tiff", "noext", "x.", ".png", "x.pngx", "x.jpgx"};
    char p[TIO_PATH_MAX];
    pvr_image *a = pattern(4, 4, 0);
    size_t i;
    int tmp;
    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        pvr_err err = {""};
        cr_expect_eq(pvr_image_write(a, tio_path(p, names[i]), NULL, &err), PVR_EINVAL, "%s", names[i]);
        cr_expect(err.msg[0], "%s: no message", names[i]);
    }
    {
        pvr_err err = {""};
        pvr_image_write(a, tio_path(p, "x.tiff"), NULL, &err);
        cr_expect(strstr(err.msg, ".tiff"), "%s", err.msg);
    }
    cr_expect_eq(tio_count_entries(tio_dir(), &tmp), 0, "rejected writes created files");
    cr_expect_eq(pvr_image_write(NULL, p, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_image_write(a, NULL, NULL, NULL), PVR_EINVAL);
    {
        const float badbg[3] = {0, 2, 0};
        cr_expect_eq(pvr_image_write(a, tio_path(p, "bg.png"), badbg, NULL), PVR_EINVAL);
    }
    pvr_image_destroy(a);
}

Test(image, missing_directory_leaves_no_file)
{
    char p[TIO_PATH_MAX], d[TIO_PATH_MAX];
    pvr_image *a = pattern(4, 4, 0);
    pvr_err err = {""};
    struct stat sb;
    pvr_status s = pvr_image_write(a, tio_path(p, "no/such/dir/x.png"), NULL, &err);
    cr_expect(s == PVR_ENOENT || s == PVR_EIO, "%s", pvr_status_name(s));
    cr_expect(strstr(err.msg, "x.png"), "%s", err.msg);
    cr_expect_neq(stat(p, &sb), 0);
    cr_expect_neq(stat(tio_path(d, "no"), &sb), 0, "a folder was created");
    cr_expect_eq(tio_count_entries(tio_dir(), NULL), 0);
    pvr_image_destroy(a);
}

Test(image, replace_existing_atomically_no_temp_left)
{
    char p[TIO_PATH_MAX];
    pvr_image *a = pattern(20, 10, 0.1f), *b = pattern(20, 10, 0.9f), *r = NULL;
    int tmp, round;
    for (round = 0; round < 3; round++) {
        cr_assert_eq(pvr_image_write(a, tio_path(p, "img.exr"), NULL, NULL), PVR_OK);
        cr_assert_eq(pvr_image_write(b, p, NULL, NULL), PVR_OK);
        cr_assert_eq(pvr_image_read(p, &r, NULL), PVR_OK);
        cr_expect_eq(pvr_image_max_abs_diff(b, r), 0.0, "file holds the second image");
        pvr_image_destroy(r);
        r = NULL;
        cr_assert_eq(pvr_image_write(a, tio_path(p, "img.png"), NULL, NULL), PVR_OK);
        cr_assert_eq(pvr_image_write(b, p, NULL, NULL), PVR_OK);
    }
    cr_expect_eq(tio_count_entries(tio_dir(), &tmp), 2);
    cr_expect_eq(tmp, 0, "temporary files left behind");
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

Test(image, failed_replace_keeps_target_and_removes_temp)
{
    /* The target is a folder: the temp file is written, the rename fails,
     * the temp file must be removed and the folder kept. */
    char p[TIO_PATH_MAX], inner[TIO_PATH_MAX];
    pvr_image *a = pattern(4, 4, 0);
    pvr_err err = {""};
    struct stat sb;
    int tmp;
    cr_assert_eq(mkdir(tio_path(p, "dir.png"), 0700), 0);
    tio_write_file(tio_path(inner, "dir.png/keep"), "x", 1, "wb");
    cr_expect_eq(pvr_image_write(a, p, NULL, &err), PVR_EIO);
    cr_expect(strstr(err.msg, "dir.png"), "%s", err.msg);
    cr_expect(stat(p, &sb) == 0 && S_ISDIR(sb.st_mode));
    cr_expect_eq(tio_count_entries(tio_dir(), &tmp), 1);
    cr_expect_eq(tmp, 0, "temporary file left behind");
    pvr_image_destroy(a);
}

Test(image, read_errors)
{
    char p[TIO_PATH_MAX];
    pvr_image *b = (pvr_image *)1;
    pvr_err err = {""};
    long n;
    cr_expect_eq(pvr_image_read(tio_path(p, "none.png"), &b, &err), PVR_ENOENT);
    cr_expect_null(b);
    cr_expect(strstr(err.msg, "none.png"));
    tio_write_file(tio_path(p, "junk.png"), "definitely not a png", 20, "wb");
    tio_write_file(tio_path(p, "junk.exr"), "\x76\x2f\x31\x01garbage", 11, "wb");
    tio_stderr_begin();
    cr_expect_eq(pvr_image_read(tio_path(p, "junk.png"), &b, &err), PVR_EFORMAT);
    cr_expect_eq(pvr_image_read(tio_path(p, "junk.exr"), &b, &err), PVR_EFORMAT);
    n = tio_stderr_end();
    cr_expect_eq(n, 0, "the reader printed %ld bytes", n);
    cr_expect_eq(pvr_image_read(tio_dir(), &b, &err), PVR_EIO);
    cr_expect_eq(pvr_image_read(NULL, &b, &err), PVR_EINVAL);
    cr_expect_eq(pvr_image_read(p, NULL, &err), PVR_EINVAL);
}
