/*
 * test_simd.c - every ray-packet path the CPU has (PVR_SIMD=sse2, avx2, avx512)
 * against the scalar path: the same pixels (within 1e-6; by construction
 * the same bits) and the same counters (samples, skips, terminations,
 * preshaded voxels), for every shading mode and voxel type, with and
 * without skipping and early termination, supersampled, from outside and
 * inside the volume, on a brick of the interior (ghost voxels) and on the
 * whole volume (the replicated face layers), with non-finite voxels and a
 * fractional shininess, jittered (supersampled too); and rays exactly along each axis on the faces and
 * on a brick seam, where the packets' split bricks must still composite to
 * the whole.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

static const char *const paths[] = {"sse2", "avx2", "avx512"};

/* Selects a path for the renders that follow; 0 when the CPU lacks it. */
static int use_path(const char *name)
{
    setenv("PVR_SIMD", name, 1);
    return strcmp(pvr_render_simd(), name) == 0;
}

static double field(int i, int j, int k)
{
    double x = i / 30.0 - 0.5, y = j / 27.0 - 0.45, z = k / 33.0 - 0.52, r = sqrt(x * x + y * y + z * z);
    return 0.5 + 0.48 * cos(11.0 * r) * cos(2.0 * x - 3.0 * z);
}

static pvr_volume *volume(pvr_voxel_type t, const int d[3], int with_nan)
{
    const double sp[3] = {1.0, 1.1, 0.9};
    pvr_volume *v;
    pvr_err e;
    int i, j, k;
    cr_assert_eq(pvr_volume_create(t, d, sp, NULL, &v, &e), PVR_OK);
    for (k = 0; k < d[2]; k++)
        for (j = 0; j < d[1]; j++)
            for (i = 0; i < d[0]; i++) {
                size_t n = (size_t)i + (size_t)d[0] * ((size_t)j + (size_t)d[1] * (size_t)k);
                double f = field(i, j, k);
                void *p = pvr_volume_data(v);
                switch (t) {
                case PVR_UINT8: ((uint8_t *)p)[n] = (uint8_t)(255 * f); break;
                case PVR_INT16: ((int16_t *)p)[n] = (int16_t)(-3000 + 9000 * f); break;
                case PVR_UINT16: ((uint16_t *)p)[n] = (uint16_t)(65535 * f); break;
                default:
                    ((float *)p)[n] = (float)f;
                    if (with_nan && (i * 7 + j * 3 + k) % 97 == 0) ((float *)p)[n] = (i & 1) ? NAN : INFINITY;
                    break;
                }
            }
    pvr_volume_touch(v);
    return v;
}

typedef struct scene {
    double az, el, zoom;
    int ortho, ss, skip;
    double ert, rate, shin, light;
    int jitter;
} scene;

static const scene scenes[] = {
    {30, 20, 1.1, 0, 1, 1, 0.99, 1.5, 32, 0, 0},   {120, -35, 1.4, 1, 1, 1, 1, 2, 32, 0, 0},
    {200, 60, 1, 0, 2, 0, 0.95, 1.2, 7.5, 0, 0},   {-20, 5, 6, 0, 1, 1, 0.99, 1, 32, 0, 0}, /* eye inside */
    {75, 10, 1.2, 0, 1, 1, 0.9, 0.7, 20, 1, 0},    /* a fixed light */
    {30, 20, 1.1, 0, 1, 1, 0.99, 1.5, 32, 0, 1}, {200, 60, 1, 0, 2, 0, 0.95, 0.6, 7.5, 0, 1}, /* jittered */
};

/* Renders b with the scene on the current path. */
static pvr_image *render(pvr_brick *b, const scene *s, pvr_shading sh, const char *tfname, pvr_counters *c)
{
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_image *img;
    pvr_err e;
    double lo[3], hi[3];
    pvr_brick_volume_box(b, lo, hi);
    cr_assert_eq(pvr_tf_preset(tfname, &tf), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, s->az, s->el, s->zoom, 30, s->ortho, 53, 47), PVR_OK);
    pvr_render_params_default(&rp);
    rp.shading = sh;
    rp.supersample = s->ss;
    rp.skip_empty = s->skip;
    rp.ert = s->ert;
    rp.rate = s->rate;
    rp.shininess = s->shin;
    rp.jitter = s->jitter;
    if (s->light) {
        rp.light[0] = 0.3;
        rp.light[1] = -0.5;
        rp.light[2] = 1;
    }
    cr_assert_eq(pvr_image_create(53, 47, &img), PVR_OK);
    memset(c, 0, sizeof *c);
    cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, c, &e), PVR_OK, "%s", e.msg);
    pvr_tf_destroy(tf);
    return img;
}

/* Pixels, active rectangles and counters; voxels_shaded only when both
 * renders preshaded (check_shaded: separate bricks, no shared cache). */
static void expect_same(const char *path, const char *what, pvr_image *a, pvr_image *b, const pvr_counters *ca,
                        const pvr_counters *cb, int check_shaded)
{
    double d = pvr_image_max_abs_diff(a, b);
    pvr_rect ra = pvr_image_active(a), rb = pvr_image_active(b);
    cr_expect(d <= 1e-6, "%s %s: image differs from scalar by %g", path, what, d);
    cr_expect(ra.x0 == rb.x0 && ra.y0 == rb.y0 && ra.x1 == rb.x1 && ra.y1 == rb.y1, "%s %s: active rectangle differs",
              path, what);
    cr_expect(ca->rays == cb->rays && ca->samples == cb->samples && ca->rays_terminated == cb->rays_terminated &&
                  ca->cells_skipped == cb->cells_skipped &&
                  (!check_shaded || ca->voxels_shaded == cb->voxels_shaded) &&
                  ca->pixels_active == cb->pixels_active,
              "%s %s: counters differ: samples %llu/%llu terminated %llu/%llu skipped %llu/%llu", path, what,
              (unsigned long long)ca->samples, (unsigned long long)cb->samples,
              (unsigned long long)ca->rays_terminated, (unsigned long long)cb->rays_terminated,
              (unsigned long long)ca->cells_skipped, (unsigned long long)cb->cells_skipped);
}

static void compare_paths(pvr_voxel_type t, int with_nan)
{
    const int d[3] = {31, 28, 34};
    const int boxes[2][2][3] = {{{0, 0, 0}, {30, 27, 33}}, {{7, 3, 11}, {25, 27, 26}}};
    const pvr_shading sh[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};
    const char *tfs[] = {"transparent", "opaque"};
    pvr_volume *v = volume(t, d, with_nan);
    int ib, is, isc, it, ip, tested = 0;
    for (ib = 0; ib < 2; ib++) {
        pvr_brick *b, *bp[2];
        pvr_err e;
        /* a brick per path, so each preshades (gouraud) for itself */
        cr_assert_eq(pvr_brick_create(v, boxes[ib][0], boxes[ib][1], NULL, &b, &e), PVR_OK, "%s", e.msg);
        for (ip = 0; ip < 2; ip++)
            cr_assert_eq(pvr_brick_create(v, boxes[ib][0], boxes[ib][1], NULL, &bp[ip], &e), PVR_OK, "%s", e.msg);
        for (is = 0; is < 3; is++)
            for (isc = 0; isc < (int)(sizeof scenes / sizeof scenes[0]); isc++)
                for (it = 0; it < 2; it++) {
                    pvr_counters cs, cp;
                    pvr_image *ref;
                    char what[160];
                    setenv("PVR_SIMD", "scalar", 1);
                    cr_assert_str_eq(pvr_render_simd(), "scalar");
                    ref = render(b, &scenes[isc], sh[is], tfs[it], &cs);
                    snprintf(what, sizeof what, "%s%s box %d %s scene %d %s", pvr_voxel_type_name(t),
                             with_nan ? " with NaN/Inf" : "", ib, pvr_shading_name(sh[is]), isc, tfs[it]);
                    for (ip = 0; ip < 2; ip++) {
                        pvr_image *img;
                        if (!use_path(paths[ip])) continue;
                        img = render(bp[ip], &scenes[isc], sh[is], tfs[it], &cp);
                        expect_same(paths[ip], what, ref, img, &cs, &cp, 1);
                        pvr_image_destroy(img);
                        tested++;
                    }
                    cr_expect(cs.samples > 0, "%s: nothing sampled", what);
                    pvr_image_destroy(ref);
                }
        pvr_brick_destroy(b);
        pvr_brick_destroy(bp[0]);
        pvr_brick_destroy(bp[1]);
    }
    if (!tested) cr_log_warn("no packet path on this CPU: only the scalar path ran");
    pvr_volume_destroy(v);
}

Test(simd, uint8_every_mode_equals_scalar) { compare_paths(PVR_UINT8, 0); }
Test(simd, int16_every_mode_equals_scalar) { compare_paths(PVR_INT16, 0); }
Test(simd, uint16_every_mode_equals_scalar) { compare_paths(PVR_UINT16, 0); }
Test(simd, float32_every_mode_equals_scalar) { compare_paths(PVR_FLOAT32, 0); }
Test(simd, float32_non_finite_voxels_equal_scalar) { compare_paths(PVR_FLOAT32, 1); }

/*
 * Rays exactly along each axis, orthographic, through lines on the
 * volume's faces (they read the replicated face layer and the one-sided
 * gradient), on its edges, and on the seam x/y/z = 16 between two bricks:
 * each path equals scalar, and the two bricks composite to the whole
 * within 1e-5 (the one extra "over").
 */
Test(simd, rays_along_faces_and_seams)
{
    const int d[3] = {33, 33, 33};
    static const double cs[][2] = {{16, 16}, {16, 0}, {32, 16}, {0, 0}, {32, 32}, {0, 32}, {16.5, 0.25}};
    pvr_voxel_type types[] = {PVR_UINT8, PVR_FLOAT32};
    size_t ity, c;
    int ax, sgn, ip;
    for (ity = 0; ity < 2; ity++) {
        pvr_volume *v = volume(types[ity], d, 0);
        pvr_brick *whole, *lo, *hi;
        pvr_tf *tf;
        pvr_err e;
        int l0[3] = {0, 0, 0}, h0[3] = {32, 32, 32};
        cr_assert_eq(pvr_brick_create(v, l0, h0, NULL, &whole, &e), PVR_OK);
        cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
        for (ax = 0; ax < 3; ax++) {
            int a1 = (ax + 1) % 3, a2 = (ax + 2) % 3, hl[3] = {32, 32, 32}, lh[3] = {0, 0, 0};
            hl[a1] = 16; /* the seam lies across the rays: along a1 */
            lh[a1] = 16;
            cr_assert_eq(pvr_brick_create(v, l0, hl, NULL, &lo, &e), PVR_OK);
            cr_assert_eq(pvr_brick_create(v, lh, h0, NULL, &hi, &e), PVR_OK);
            for (sgn = -1; sgn <= 1; sgn += 2)
                for (c = 0; c < sizeof cs / sizeof cs[0]; c++) {
                    double eye[3], foc[3], up[3] = {0, 0, 0};
                    pvr_camera cam;
                    pvr_shading sh;
                    eye[ax] = sgn > 0 ? -7 : 40;
                    foc[ax] = sgn > 0 ? 40 : -7;
                    eye[a1] = foc[a1] = cs[c][0];
                    eye[a2] = foc[a2] = cs[c][1];
                    up[a2] = 1;
                    cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, 40, 1, 17, 15), PVR_OK);
                    for (sh = PVR_SHADE_NONE; sh <= PVR_SHADE_PHONG; sh = (pvr_shading)(sh + 1)) {
                        pvr_render_params rp;
                        pvr_image *ref, *iw, *il, *ih;
                        pvr_counters cr0, cp;
                        pvr_render_params_default(&rp);
                        rp.shading = sh;
                        rp.ert = 1;
                        rp.rate = 1.25;
                        pvr_image_create(17, 15, &ref);
                        pvr_image_create(17, 15, &iw);
                        pvr_image_create(17, 15, &il);
                        pvr_image_create(17, 15, &ih);
                        setenv("PVR_SIMD", "scalar", 1);
                        memset(&cr0, 0, sizeof cr0);
                        cr_assert_eq(pvr_render_brick(whole, tf, &cam, &rp, ref, &cr0, &e), PVR_OK);
                        cr_expect(cr0.samples > 0, "the rays take samples");
                        for (ip = 0; ip < 2; ip++) {
                            char what[128];
                            double dd;
                            if (!use_path(paths[ip])) continue;
                            snprintf(what, sizeof what, "%s along %c%c through (%g, %g) %s",
                                     pvr_voxel_type_name(types[ity]), sgn > 0 ? '+' : '-', "xyz"[ax], cs[c][0],
                                     cs[c][1], pvr_shading_name(sh));
                            memset(&cp, 0, sizeof cp);
                            cr_assert_eq(pvr_render_brick(whole, tf, &cam, &rp, iw, &cp, &e), PVR_OK);
                            expect_same(paths[ip], what, ref, iw, &cr0, &cp, 0);
                            cr_assert_eq(pvr_render_brick(lo, tf, &cam, &rp, il, NULL, &e), PVR_OK);
                            cr_assert_eq(pvr_render_brick(hi, tf, &cam, &rp, ih, NULL, &e), PVR_OK);
                            pvr_image_over(ih, il); /* rays cross the seam along a1: composite in either order */
                            {
                                pvr_image *alt;
                                pvr_image_create(17, 15, &alt);
                                cr_assert_eq(pvr_render_brick(hi, tf, &cam, &rp, alt, NULL, &e), PVR_OK);
                                pvr_image_over(alt, il);
                                dd = pvr_image_max_abs_diff(ref, ih) < pvr_image_max_abs_diff(ref, alt)
                                         ? pvr_image_max_abs_diff(ref, ih)
                                         : pvr_image_max_abs_diff(ref, alt);
                                pvr_image_destroy(alt);
                            }
                            cr_expect(dd <= 1e-5, "%s %s: two bricks differ from the whole by %g", paths[ip], what, dd);
                        }
                        pvr_image_destroy(ref);
                        pvr_image_destroy(iw);
                        pvr_image_destroy(il);
                        pvr_image_destroy(ih);
                    }
                }
            pvr_brick_destroy(lo);
            pvr_brick_destroy(hi);
        }
        pvr_tf_destroy(tf);
        pvr_brick_destroy(whole);
        pvr_volume_destroy(v);
    }
}

/* PVR_SIMD names a path; an unknown name or none leaves the best. */
Test(simd, the_environment_chooses_the_path)
{
    const char *best;
    unsetenv("PVR_SIMD");
    best = pvr_render_simd();
    cr_expect(!strcmp(best, "avx512") || !strcmp(best, "avx2") || !strcmp(best, "sse2") || !strcmp(best, "scalar"),
              "path %s", best);
    setenv("PVR_SIMD", "scalar", 1);
    cr_expect_str_eq(pvr_render_simd(), "scalar");
    if (!strcmp(best, "avx512")) { /* each lower path can be named */
        setenv("PVR_SIMD", "avx2", 1);
        cr_expect_str_eq(pvr_render_simd(), "avx2");
        setenv("PVR_SIMD", "sse2", 1);
        cr_expect_str_eq(pvr_render_simd(), "sse2");
    }
    setenv("PVR_SIMD", "no-such-isa", 1);
    cr_expect_str_eq(pvr_render_simd(), best);
    unsetenv("PVR_SIMD");
}

/* Early termination when the opacity reaches the threshold exactly: a
 * constant volume, opacity 1/2 per sample, ert 0.75 = 1 - 2^-2: every ray
 * stops after exactly 2 samples on every path (>=, not >). */
Test(simd, termination_exactly_at_the_threshold)
{
    double sp[3] = {1, 1, 1}, eye[3] = {15.5, 100, 15.5}, foc[3] = {15.5, 15.5, 15.5}, up[3] = {0, 0, -1};
    const double range[2] = {0, 10};
    int dims[3] = {32, 32, 32}, lo[3] = {0, 0, 0}, hi[3] = {31, 31, 31}, ip, sh;
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_err e;
    size_t n;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, sp, NULL, &v, &e), PVR_OK);
    for (n = 0; n < 32 * 32 * 32; n++) ((float *)pvr_volume_data(v))[n] = 5;
    pvr_volume_touch(v);
    cr_assert_eq(pvr_brick_create(v, lo, hi, range, &b, &e), PVR_OK);
    pvr_tf_create(0, &tf);
    pvr_tf_add_rgb(tf, 0, 0, 0, 1);
    pvr_tf_add_rgb(tf, 10, 0, 0, 1);
    pvr_tf_add_alpha(tf, 0, 0.5);
    pvr_tf_add_alpha(tf, 10, 0.5);
    cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, 13, 1, 16, 16), PVR_OK);
    for (ip = -1; ip < 2; ip++)
        for (sh = 0; sh < 3; sh++) {
            pvr_render_params rp;
            pvr_counters c;
            pvr_image *img;
            if (ip < 0) setenv("PVR_SIMD", "scalar", 1);
            else if (!use_path(paths[ip])) continue;
            pvr_render_params_default(&rp);
            rp.shading = (pvr_shading)sh;
            rp.rate = 1;
            rp.ert = 0.75;
            pvr_image_create(16, 16, &img);
            memset(&c, 0, sizeof c);
            cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, &c, &e), PVR_OK, "%s", e.msg);
            cr_expect(c.rays == 256 && c.rays_terminated == 256 && c.samples == 512,
                      "%s %s: %llu rays, %llu terminated, %llu samples (want 256, 256, 512)", pvr_render_simd(),
                      pvr_shading_name(rp.shading), (unsigned long long)c.rays, (unsigned long long)c.rays_terminated,
                      (unsigned long long)c.samples);
            cr_expect(pvr_image_cpixels(img)[3] == 0.75f, "alpha %g", pvr_image_cpixels(img)[3]);
            pvr_image_destroy(img);
        }
    unsetenv("PVR_SIMD");
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}
