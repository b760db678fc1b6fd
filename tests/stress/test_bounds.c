/*
 * test_bounds.c - stress case (c): opacity exactly 0 and 1 and colours at
 * 0 and 1, in transfer functions, in images fed to "over", and in rendered
 * images for every shading mode: every output channel stays in [0, 1] and
 * colour stays <= opacity (premultiplied).
 *
 * Why it must hold (float, round to nearest, which is monotone):
 *   TF: a piecewise-linear curve p0 + w (p1 - p0), w in [0, 1], between
 *     points in [0, 1] lies between them; the end values are held outside.
 *   over: d' = s + (1 - a_s) d with s <= a_s <= 1 and d <= 1 gives
 *     d' <= a_s + (1 - a_s) = 1 exactly (for a_s >= 1/2, 1 - a_s is exact by
 *     Sterbenz; below, fl(1 - a_s) may round up by half an ulp of 1/2...1,
 *     and a_s + fl(1 - a_s) <= 1 + 2^-25 rounds back to 1). The same
 *     argument for colour against opacity gives c' <= a'.
 *   ray caster: w = (1 - A) a' with a' <= 1, C += w c, A += w: A <= 1 as
 *     above, and C <= A as long as every sample colour c <= 1. So the
 *     per-sample colour must be clamped to 1 whenever lighting can push it
 *     above 1: phong's (ambient + diffuse) c + specular, and gouraud's
 *     (ambient + diffuse) c, with ambient + diffuse up to 2 (both may be
 *     1: render_params_check allows [0, 1] each).
 *   supersampling: the average sum(k^2 values <= 1) * fl(1/k^2) <= 1.
 */
#include <criterion/criterion.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "stress.h"

Test(bounds, tf_points_at_zero_and_one)
{
    pvr_tf *tf;
    const double range[2] = {-3, 5};
    int k;
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    /* steps (equal x twice) from 0 to 1 and back, colours jumping 0 <-> 1 */
    cr_assert_eq(pvr_tf_add_alpha(tf, 0.0, 0.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0.25, 0.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0.25, 1.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0.5, 1.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0.75, 0.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 1.0, 1.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 0.0, 1, 0, 1), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 0.3, 0, 1, 0), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 0.3, 1, 1, 1), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 1.0, 0, 0, 0), PVR_OK);
    /* out-of-range points are refused, not clamped silently */
    cr_expect_eq(pvr_tf_add_alpha(tf, 0.5, nextafter(1.0, 2.0)), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_alpha(tf, 0.5, -1e-300), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_alpha(tf, 0.5, NAN), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_rgb(tf, 0.5, 1, INFINITY, 0), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_rgb(tf, NAN, 1, 1, 0), PVR_EINVAL);
    for (k = -2000; k <= 12000; k++) {
        double x = range[0] + (range[1] - range[0]) * k / 10000.0, rgba[4];
        int c;
        pvr_tf_eval(tf, x, range, rgba);
        for (c = 0; c < 4; c++)
            cr_expect(rgba[c] >= 0 && rgba[c] <= 1, "tf at %.17g: channel %d = %.17g", x, c, rgba[c]);
    }
    {
        static const double xs[] = {-1e308, -INFINITY, INFINITY, 1e308, 0x1p-1074, -0.0};
        size_t i;
        for (i = 0; i < sizeof xs / sizeof xs[0]; i++) {
            double rgba[4];
            int c;
            pvr_tf_eval(tf, xs[i], range, rgba);
            for (c = 0; c < 4; c++) cr_expect(rgba[c] >= 0 && rgba[c] <= 1, "tf at %g: channel %d = %g", xs[i], c, rgba[c]);
        }
    }
    cr_expect(pvr_tf_max_alpha(tf, -3, 5, range) == 1.0);
    cr_expect(pvr_tf_max_alpha(tf, -3, -2.9, range) == 0.0);
    pvr_tf_destroy(tf);
}

static void put(float *p, float c, float a) { p[0] = p[1] = p[2] = c; p[3] = a; }

Test(bounds, over_of_extreme_pixels_stays_in_unit_range)
{
    /* opacities and colour fractions at and next to the ends */
    const float vals[] = {0.0f, 0x1p-149f, 0x1p-24f, 0.25f, 0.5f, nextafterf(0.5f, 0.0f), nextafterf(1.0f, 0.0f), 1.0f};
    const int nv = (int)(sizeof vals / sizeof vals[0]);
    pvr_image *d, *s;
    pvr_rect one = {0, 0, 1, 1};
    int i, j, k, l;
    long n = 0, bad = 0;
    unsigned long long seed = 12345;
    cr_assert_eq(pvr_image_create(1, 1, &d), PVR_OK);
    cr_assert_eq(pvr_image_create(1, 1, &s), PVR_OK);
    for (i = 0; i < nv; i++)         /* front opacity */
        for (j = 0; j < nv; j++)     /* front colour = fraction * opacity */
            for (k = 0; k < nv; k++) /* back opacity */
                for (l = 0; l < nv; l++) {
                    float as = vals[i], cs = vals[j] * as, ad = vals[k], cd = vals[l] * ad;
                    const float *o = pvr_image_cpixels(d);
                    put(pvr_image_pixels(s), cs, as);
                    put(pvr_image_pixels(d), cd, ad);
                    pvr_image_set_active(s, one);
                    pvr_image_set_active(d, one);
                    cr_assert_eq(pvr_image_over(d, s), PVR_OK);
                    n++;
                    if (!(o[3] >= 0 && o[3] <= 1 && o[0] >= 0 && o[0] <= o[3])) {
                        bad++;
                        cr_expect(0, "front (%a, %a) over back (%a, %a) = (%a, %a)", cs, as, cd, ad, o[0], o[3]);
                    }
                }
    /* and random chains of 64 layers with opacities near 0 and 1 */
    for (i = 0; i < 20000; i++) {
        put(pvr_image_pixels(d), 0, 0);
        pvr_image_set_active(d, one);
        for (k = 0; k < 64; k++) {
            float a, f;
            const float *o = pvr_image_cpixels(d);
            seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
            a = vals[(seed >> 33) % (unsigned)nv];
            f = vals[(seed >> 40) % (unsigned)nv];
            put(pvr_image_pixels(s), f * a, a);
            pvr_image_set_active(s, one);
            if (seed >> 63) cr_assert_eq(pvr_image_over(d, s), PVR_OK); /* s in front */
            else {
                /* s behind: d = d over s, through a copy */
                float keep[4];
                memcpy(keep, o, sizeof keep);
                memcpy(pvr_image_pixels(d), pvr_image_cpixels(s), sizeof keep);
                memcpy(pvr_image_pixels(s), keep, sizeof keep);
                cr_assert_eq(pvr_image_over(d, s), PVR_OK);
            }
            n++;
            if (!(o[3] >= 0 && o[3] <= 1 && o[0] >= 0 && o[0] <= o[3])) {
                bad++;
                if (bad < 5) cr_expect(0, "chain %d step %d: (%a, %a)", i, k, o[0], o[3]);
            }
        }
    }
    printf("bounds: %ld over operations on extreme pixels, %ld outside [0,1] or colour > alpha\n", n, bad);
    cr_expect_eq(bad, 0);
    pvr_image_destroy(d);
    pvr_image_destroy(s);
}

/* A sphere of value 1 in a field of 0, with a linear ramp band: the
 * sampled values reach both ends exactly. */
static double f_sphere(double x, double y, double z)
{
    double r = sqrt((x - 12) * (x - 12) + (y - 11) * (y - 11) + (z - 12.5) * (z - 12.5));
    if (r < 6) return 1.0;
    if (r < 9) return (9 - r) / 3;
    return 0.0;
}

/* TFs: 0 = opaque white step, 1 = opaque white everywhere, 2 = fully
 * transparent, 3 = opaque black, 4 = opacity 1 with colour 1 only at the
 * top end (a step between colour 0 and 1). */
static pvr_tf *bounds_tf(int which)
{
    pvr_tf *tf;
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    switch (which) {
    case 0:
        pvr_tf_add_alpha(tf, 0, 0); pvr_tf_add_alpha(tf, 0.5, 0); pvr_tf_add_alpha(tf, 0.5, 1); pvr_tf_add_alpha(tf, 1, 1);
        pvr_tf_add_rgb(tf, 0, 1, 1, 1);
        break;
    case 1:
        pvr_tf_add_alpha(tf, 0, 1);
        pvr_tf_add_rgb(tf, 0, 1, 1, 1);
        break;
    case 2:
        pvr_tf_add_alpha(tf, 0, 0);
        pvr_tf_add_rgb(tf, 0, 1, 1, 1);
        break;
    case 3:
        pvr_tf_add_alpha(tf, 0, 1);
        pvr_tf_add_rgb(tf, 0, 0, 0, 0);
        break;
    default:
        pvr_tf_add_alpha(tf, 0, 0.0); pvr_tf_add_alpha(tf, 0.2, 1);
        pvr_tf_add_rgb(tf, 0, 0, 0, 0); pvr_tf_add_rgb(tf, 0.9, 0, 0, 0); pvr_tf_add_rgb(tf, 0.9, 1, 1, 1);
        break;
    }
    return tf;
}

/* Renders the sphere with every TF, ERT on/off, supersampling 1 and 3,
 * for the given modes and lightings; returns the number of renders that
 * broke a bound (each reported). */
static int render_bounds(const pvr_shading *modes, int nmodes, int light_lo, int light_hi)
{
    const int dims[3] = {25, 23, 26};
    pvr_volume *v = stress_volume(dims, NULL, NULL, f_sphere);
    pvr_brick *b = stress_whole(v);
    pvr_camera cam;
    double lo[3], hi[3];
    int which, mi, light, ert, ss, renders = 0, failures = 0;
    pvr_brick_volume_box(b, lo, hi);
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 30, 20, 1.3, 30, 0, 33, 31), PVR_OK);
    for (which = 0; which < 5; which++) {
        pvr_tf *tf = bounds_tf(which);
        for (mi = 0; mi < nmodes; mi++)
            for (light = light_lo; light <= light_hi; light++)
                for (ert = 0; ert < 2; ert++)
                    for (ss = 1; ss <= 3; ss += 2) {
                        pvr_render_params rp;
                        pvr_image *img;
                        size_t where = 0, bad, n, i, over_alpha = 0;
                        double what = 0, maxc = 0;
                        const float *px;
                        stress_params(&rp, modes[mi], 1.7, 1);
                        rp.ert = ert ? 0.99 : 1;
                        rp.supersample = ss;
                        if (light) { /* the brightest lighting the parameters allow */
                            rp.ambient = 1;
                            rp.diffuse = 1;
                            rp.specular = 1;
                            rp.shininess = 1;
                        }
                        img = stress_render(b, tf, &cam, &rp, NULL);
                        renders++;
                        bad = stress_bad_channels(img, 0, 1, &where, &what);
                        px = pvr_image_cpixels(img);
                        n = (size_t)cam.width * (size_t)cam.height;
                        for (i = 0; i < n; i++) {
                            int c;
                            for (c = 0; c < 3; c++) {
                                if (px[4 * i + c] > maxc) maxc = px[4 * i + c];
                                if (px[4 * i + c] > px[4 * i + 3] * (1 + 1e-6f) + 1e-7f) over_alpha++;
                            }
                        }
                        if (which == 2) cr_expect(stress_max_channel(img, 3) == 0, "transparent TF drew something");
                        if (which == 3)
                            cr_expect(stress_max_channel(img, 0) == 0 && stress_max_channel(img, 1) == 0 &&
                                          stress_max_channel(img, 2) == 0,
                                      "black TF (%s) drew colour", pvr_shading_name(modes[mi]));
                        if (bad || over_alpha) {
                            failures++;
                            cr_expect(0,
                                      "tf %d %s lighting %s ert %g ss %d: %zu channels outside [0,1] (first: "
                                      "pixel %zu channel %zu = %.9g), %zu colours above alpha, max colour %.6g",
                                      which, pvr_shading_name(modes[mi]), light ? "max (1,1,1,1)" : "default", rp.ert,
                                      ss, bad, where / 4, where % 4, what, over_alpha, maxc);
                        }
                        if (which == 1 && ert == 0)
                            cr_expect(stress_max_channel(img, 3) == 1.0f,
                                      "opaque TF, no ERT: some ray should reach alpha exactly 1 (max %.9g)",
                                      stress_max_channel(img, 3));
                        pvr_image_destroy(img);
                    }
        pvr_tf_destroy(tf);
    }
    printf("bounds: %d renders, %d with a channel outside [0,1] or colour > alpha\n", renders, failures);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
    return failures;
}

Test(bounds, rendered_images_stay_in_unit_range_for_every_mode)
{
    static const pvr_shading all[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};
    static const pvr_shading lit[] = {PVR_SHADE_NONE, PVR_SHADE_PHONG};
    cr_expect_eq(render_bounds(all, 3, 0, 0), 0, "default lighting");
    /* phong with ambient = diffuse = specular = 1: (a + d) c + s up to 3, clamped */
    cr_expect_eq(render_bounds(lit, 2, 1, 1), 0, "brightest lighting");
}

/* Gouraud with ambient = diffuse = 1 (allowed): the preshaded factor
 * a + d |n.L| reaches 2 and the sample colour must be clamped to 1 as phong
 * does; see the file comment. */
Test(bounds, gouraud_brightest_lighting_is_clamped)
{
    static const pvr_shading g[] = {PVR_SHADE_GOURAUD};
    cr_expect_eq(render_bounds(g, 1, 1, 1), 0,
                 "gouraud with ambient + diffuse > 1 gives colours above 1 and above alpha: lib/raycast.c "
                 "cast_ray multiplies the TF colour by the shade without clamping (phong clamps)");
}
