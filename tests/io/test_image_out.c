/*
 * test_image_out.c - the outputs beyond PNG/EXR: straight-alpha PNG
 * (colour divided by alpha, checked against values computed by hand),
 * the background composited in memory (so EXR shows it too), JPEG within
 * JPEG's error of the image over black, in-memory encoding, animated GIF.
 * (OIIO reads 8-bit straight alpha back premultiplied, rounded to 8 bits.)
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "tio.h"

TestSuite(imgout, .init = tio_setup, .fini = tio_teardown, .timeout = 60);

/* 8x8: left half opaque-ish colour, right half transparent, one pixel
 * (2,2) of premultiplied (0.2, 0.1, 0, 0.4). */
static pvr_image *sample(void)
{
    pvr_image *img;
    float *px;
    int x, y;
    pvr_rect all = {0, 0, 8, 8};
    cr_assert_eq(pvr_image_create(8, 8, &img), PVR_OK);
    px = pvr_image_pixels(img);
    for (y = 0; y < 8; y++)
        for (x = 0; x < 4; x++) {
            float *p = px + 4 * (y * 8 + x);
            p[0] = 0.6f; p[1] = 0.3f; p[2] = 0.1f; p[3] = 0.8f;
        }
    px[4 * (2 * 8 + 2) + 0] = 0.2f;
    px[4 * (2 * 8 + 2) + 1] = 0.1f;
    px[4 * (2 * 8 + 2) + 2] = 0.0f;
    px[4 * (2 * 8 + 2) + 3] = 0.4f;
    pvr_image_set_active(img, all);
    return img;
}

static const float *pix(const pvr_image *img, int x, int y)
{
    return pvr_image_cpixels(img) + 4 * ((size_t)y * (size_t)pvr_image_width(img) + (size_t)x);
}

/* Straight alpha: (0.2, 0.1, 0, 0.4) is stored as colour (0.5, 0.25, 0)
 * = bytes (128, 64, 0) and alpha 102; OIIO reads it back premultiplied:
 * 128/255 * 102/255 = 0.20078. Written premultiplied it would come back
 * as 51/255 * 0.4 = 0.08. Transparent pixels stay transparent, no
 * background. */
Test(imgout, png_straight_alpha)
{
    char p[TIO_PATH_MAX];
    pvr_image *a = sample(), *b;
    pvr_write_opts o;
    pvr_err err = {""};
    const float bg[3] = {1, 1, 1};
    memset(&o, 0, sizeof o);
    o.alpha = 1;
    cr_assert_eq(pvr_image_write_opts(a, tio_path(p, "a.png"), &o, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_expect_float_eq(pix(b, 2, 2)[3], 102.0 / 255, 1e-6);
    cr_expect_float_eq(pix(b, 2, 2)[0], 128.0 / 255 * 102.0 / 255, 1.5 / 255, "%g", pix(b, 2, 2)[0]);
    cr_expect_float_eq(pix(b, 2, 2)[1], 64.0 / 255 * 102.0 / 255, 1.5 / 255, /* OIIO premultiplies in 8 bits */ "%g", pix(b, 2, 2)[1]);
    cr_expect_float_eq(pix(b, 0, 0)[0], 0.6, 2.0 / 255);
    cr_expect_float_eq(pix(b, 0, 0)[3], 0.8, 1.0 / 255);
    cr_expect_eq(pix(b, 6, 6)[3], 0.0f);
    cr_expect_eq(pix(b, 6, 6)[0], 0.0f);
    pvr_image_destroy(b);
    /* straight alpha is PNG only; a background with it is ignored (the
     * CLI refuses the pair) */
    o.background = bg;
    cr_assert_eq(pvr_image_write_opts(a, tio_path(p, "a.png"), &o, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pix(b, 6, 6)[0], 0.0f);
    pvr_image_destroy(b);
    o.background = NULL;
    cr_expect_eq(pvr_image_write_opts(a, tio_path(p, "a.jpg"), &o, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "alpha"), "%s", err.msg);
    cr_expect_eq(pvr_image_write_opts(a, tio_path(p, "a.exr"), &o, &err), PVR_EINVAL);
    pvr_image_destroy(a);
}

/* In memory: colour + (1 - a) bg, alpha 1, everywhere; EXR keeps it. */
Test(imgout, background_in_memory_for_every_type)
{
    char p[TIO_PATH_MAX];
    const float bg[3] = {0.0f, 0.25f, 1.0f};
    pvr_image *a = sample(), *b;
    pvr_err err = {""};
    pvr_rect r;
    pvr_image_background(a, bg);
    r = pvr_image_active(a);
    cr_expect(r.x0 == 0 && r.y0 == 0 && r.x1 == 8 && r.y1 == 8);
    cr_expect_float_eq(pix(a, 6, 6)[2], 1.0, 1e-7);
    cr_expect_float_eq(pix(a, 6, 6)[3], 1.0, 1e-7);
    cr_expect_float_eq(pix(a, 2, 2)[1], 0.1 + 0.6 * 0.25, 1e-6);
    cr_expect_float_eq(pix(a, 0, 0)[2], 0.1 + 0.2 * 1.0, 1e-6);
    cr_assert_eq(pvr_image_write(a, tio_path(p, "bg.exr"), NULL, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_image_max_abs_diff(a, b), 0.0);
    pvr_image_destroy(b);
    pvr_image_destroy(a);
}

/* JPEG: the image over black within JPEG's error on flat regions. */
Test(imgout, jpeg_write_and_encode)
{
    char p[TIO_PATH_MAX];
    pvr_image *a = sample(), *b;
    pvr_err err = {""};
    unsigned char *bytes = NULL;
    size_t n = 0;
    pvr_write_opts o;
    cr_assert_eq(pvr_image_write(a, tio_path(p, "a.jpg"), NULL, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_expect_float_eq(pix(b, 0, 7)[0], 0.6, 0.04, "%g", pix(b, 0, 7)[0]);
    cr_expect_float_eq(pix(b, 7, 7)[0], 0.0, 0.04, "%g", pix(b, 7, 7)[0]);
    cr_expect_float_eq(pix(b, 7, 7)[3], 1.0, 1e-6);
    pvr_image_destroy(b);
    memset(&o, 0, sizeof o);
    o.quality = 95;
    cr_assert_eq(pvr_image_encode(a, "jpeg", &o, &bytes, &n, &err), PVR_OK, "%s", err.msg);
    cr_expect(n > 100 && bytes[0] == 0xff && bytes[1] == 0xd8, "not a JPEG: %zu bytes", n);
    free(bytes);
    cr_assert_eq(pvr_image_encode(a, "png", NULL, &bytes, &n, &err), PVR_OK, "%s", err.msg);
    cr_expect(n > 8 && memcmp(bytes, "\x89PNG", 4) == 0);
    tio_write_file(tio_path(p, "mem.png"), bytes, n, "wb");
    free(bytes);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_expect_float_eq(pix(b, 2, 2)[0], 0.2, 0.5 / 255);
    pvr_image_destroy(b);
    o.quality = 101;
    cr_expect_eq(pvr_image_encode(a, "jpeg", &o, &bytes, &n, &err), PVR_EINVAL);
    cr_expect_eq(pvr_image_encode(a, "tiff", NULL, &bytes, &n, &err), PVR_EINVAL);
    cr_expect_null(bytes);
    pvr_image_destroy(a);
}

/* Three frames of flat grey 0.2, 0.5, 0.8: a GIF89a whose first frame
 * reads back as 0.2 (GIF's palette holds a flat grey exactly). */
Test(imgout, gif_animation)
{
    char p[TIO_PATH_MAX];
    pvr_anim *an;
    pvr_image *img, *b;
    pvr_err err = {""};
    unsigned char head[6];
    FILE *f;
    int k, i;
    cr_expect_eq(pvr_anim_create(tio_path(p, "a.png"), 10, &an, &err), PVR_EINVAL);
    cr_expect_eq(pvr_anim_create(tio_path(p, "a.gif"), 0, &an, &err), PVR_EINVAL);
    cr_assert_eq(pvr_anim_create(tio_path(p, "a.gif"), 10, &an, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_anim_write(an, &err), PVR_EINVAL, "no frames yet");
    cr_assert_eq(pvr_image_create(16, 12, &img), PVR_OK);
    for (k = 0; k < 3; k++) {
        float *px = pvr_image_pixels(img);
        for (i = 0; i < 16 * 12; i++) {
            px[4 * i] = px[4 * i + 1] = px[4 * i + 2] = 0.2f + 0.3f * (float)k;
            px[4 * i + 3] = 1;
        }
        cr_assert_eq(pvr_anim_add(an, img, NULL, &err), PVR_OK, "%s", err.msg);
    }
    pvr_image_destroy(img);
    cr_assert_eq(pvr_image_create(8, 8, &img), PVR_OK);
    cr_expect_eq(pvr_anim_add(an, img, NULL, &err), PVR_EINVAL, "a frame of another size");
    pvr_image_destroy(img);
    cr_assert_eq(pvr_anim_write(an, &err), PVR_OK, "%s", err.msg);
    pvr_anim_destroy(an);
    f = fopen(p, "rb");
    cr_assert(f);
    cr_assert_eq(fread(head, 1, 6, f), 6u);
    fclose(f);
    cr_expect_eq(memcmp(head, "GIF89a", 6), 0);
    cr_assert_eq(pvr_image_read(p, &b, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_image_width(b), 16);
    cr_expect_float_eq(pix(b, 5, 5)[0], 0.2, 1.0 / 255, "%g", pix(b, 5, 5)[0]);
    pvr_image_destroy(b);
}
