/*
 * test_accuracy.c - the accuracy model: the reference renderer, the error
 * metrics, and pre-integration (exact where it must be, p-invariant,
 * more accurate than point sampling at coarse steps).
 */
#include <criterion/criterion.h>
#include <math.h>
#include <string.h>
#include "pvr/pvr.h"

static pvr_tf *iso_tf(void)
{
    pvr_tf *tf;
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0.0, 0.0);
    pvr_tf_add_alpha(tf, 0.45, 0.0);
    pvr_tf_add_alpha(tf, 0.5, 0.6);
    pvr_tf_add_alpha(tf, 0.55, 0.0);
    pvr_tf_add_rgb(tf, 0.0, 1, 0.8, 0.6);
    pvr_tf_add_rgb(tf, 1.0, 0.6, 0.8, 1);
    return tf;
}

typedef struct scene {
    pvr_volume *v;
    pvr_brick *b;
    pvr_camera cam;
} scene;

static void scene_ml(scene *s, int n, int w)
{
    pvr_err e;
    int lo[3] = {0, 0, 0}, hi[3] = {n - 1, n - 1, n - 1};
    double wl[3], wh[3];
    cr_assert_eq(pvr_volume_marschner_lobb(n, &s->v, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(s->v, lo, hi, NULL, &s->b, &e), PVR_OK);
    pvr_brick_volume_box(s->b, wl, wh);
    pvr_camera_orbit(&s->cam, wl, wh, 20, 30, 1, 30, 0, w, w);
}

static void scene_free(scene *s)
{
    pvr_brick_destroy(s->b);
    pvr_volume_destroy(s->v);
}

static double rmse_of(scene *s, const pvr_tf *tf, pvr_render_params rp, const pvr_image *ref)
{
    pvr_image *img;
    pvr_image_error er;
    pvr_err e;
    pvr_image_create(s->cam.width, s->cam.height, &img);
    cr_assert_eq(pvr_render_brick(s->b, tf, &s->cam, &rp, img, NULL, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_image_compare(img, ref, &er), PVR_OK);
    pvr_image_destroy(img);
    return er.rmse;
}

Test(metrics, rmse_max_psnr_of_a_known_offset)
{
    pvr_image *a, *b;
    pvr_image_error er;
    float *p;
    int i;
    pvr_image_create(4, 2, &a);
    pvr_image_create(4, 2, &b);
    p = pvr_image_pixels(b);
    for (i = 0; i < 32; i++) p[i] = (i % 2) ? 0.1f : 0.0f; /* half the channels off by 0.1 */
    cr_assert_eq(pvr_image_compare(b, a, &er), PVR_OK);
    cr_expect(fabs(er.rmse - 0.1 / sqrt(2.0)) < 1e-7);
    cr_expect(fabs(er.max_abs - 0.1) < 1e-7);
    cr_expect(fabs(er.psnr - 20 * log10(sqrt(2.0) / 0.1)) < 1e-5);
    cr_assert_eq(pvr_image_compare(a, a, &er), PVR_OK);
    cr_expect(er.rmse == 0 && isinf(er.psnr));
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

/* The renderer converges to the reference of its own model: with the same
 * volume model, finer steps and the reference's rays per pixel, the error
 * falls, and is small at 8 samples per voxel. */
Test(reference, renderer_converges_to_its_reference, .timeout = 120)
{
    scene s;
    pvr_tf *tf = iso_tf();
    pvr_render_params rp;
    pvr_reference_params rf;
    pvr_image *ref;
    pvr_err e;
    double r05, r1, r2, r8;
    scene_ml(&s, 41, 64);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    rp.ert = 1;
    pvr_reference_params_default(&rf);
    rf.supersample = 2;
    pvr_image_create(64, 64, &ref);
    cr_assert_eq(pvr_render_reference(s.v, tf, &s.cam, &rp, &rf, ref, &e), PVR_OK, "%s", e.msg);
    rp.supersample = 2;
    rp.rate = 0.5; r05 = rmse_of(&s, tf, rp, ref);
    rp.rate = 1; r1 = rmse_of(&s, tf, rp, ref);
    rp.rate = 2; r2 = rmse_of(&s, tf, rp, ref);
    rp.rate = 8; r8 = rmse_of(&s, tf, rp, ref);
    cr_expect(r05 > r1 && r1 > r2 && r2 > r8, "rmse must fall with the rate: %g %g %g %g", r05, r1, r2, r8);
    cr_expect(r8 < 0.01, "rate 8 vs reference: rmse %g", r8);
    pvr_image_destroy(ref);
    pvr_tf_destroy(tf);
    scene_free(&s);
}

/* Against the analytic Marschner-Lobb field, error stops falling with the
 * rate: what is left is the 41^3 grid's reconstruction error, the very
 * thing the signal was designed to show; a finer grid lowers it. */
Test(reference, analytic_field_shows_reconstruction_error, .timeout = 120)
{
    scene s41, s81;
    pvr_tf *tf = iso_tf();
    pvr_render_params rp;
    pvr_reference_params rf;
    pvr_image *ref41, *ref81;
    pvr_err e;
    double a41, a81;
    scene_ml(&s41, 41, 48);
    scene_ml(&s81, 81, 48);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    rp.ert = 1;
    rp.rate = 4;
    rp.supersample = 2;
    pvr_reference_params_default(&rf);
    rf.field = pvr_marschner_lobb;
    pvr_image_create(48, 48, &ref41);
    pvr_image_create(48, 48, &ref81);
    cr_assert_eq(pvr_render_reference(s41.v, tf, &s41.cam, &rp, &rf, ref41, &e), PVR_OK);
    cr_assert_eq(pvr_render_reference(s81.v, tf, &s81.cam, &rp, &rf, ref81, &e), PVR_OK);
    a41 = rmse_of(&s41, tf, rp, ref41);
    a81 = rmse_of(&s81, tf, rp, ref81);
    cr_expect(a81 < 0.7 * a41, "finer grid must reconstruct better: %g (81^3) vs %g (41^3)", a81, a41);
    pvr_image_destroy(ref41);
    pvr_image_destroy(ref81);
    pvr_tf_destroy(tf);
    scene_free(&s41);
    scene_free(&s81);
}

/* At least 10% less error than point sampling at coarse steps. */
Test(preint, beats_point_sampling_at_coarse_steps, .timeout = 120)
{
    scene s;
    pvr_tf *tf = iso_tf();
    pvr_render_params rp;
    pvr_reference_params rf;
    pvr_image *ref;
    pvr_err e;
    const double rates[] = {0.5, 1};
    int i;
    scene_ml(&s, 41, 64);
    pvr_render_params_default(&rp);
    rp.ert = 1;
    pvr_reference_params_default(&rf);
    rf.supersample = 1;
    pvr_image_create(64, 64, &ref);
    for (i = 0; i < 2; i++) {
        const pvr_shading sh[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD};
        double plain, pre;
        rp.shading = sh[i];
        cr_assert_eq(pvr_render_reference(s.v, tf, &s.cam, &rp, &rf, ref, &e), PVR_OK);
        rp.rate = rates[i];
        rp.preintegrate = 0; plain = rmse_of(&s, tf, rp, ref);
        rp.preintegrate = 1; pre = rmse_of(&s, tf, rp, ref);
        cr_expect(pre < 0.9 * plain, "%s rate %g: pre-integrated rmse %g vs point-sampled %g",
                  pvr_shading_name(sh[i]), rates[i], pre, plain);
    }
    pvr_image_destroy(ref);
    pvr_tf_destroy(tf);
    scene_free(&s);
}

/* A constant field makes every segment constant: the table's diagonal must
 * reproduce point sampling (transmittance exp(-sigma L)). */
Test(preint, constant_slab_matches_beer_lambert)
{
    int dims[3] = {4, 4, 101}, i;
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_image *img;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_err e;
    double eye[3] = {1.5, 1.5, -10}, foc[3] = {1.5, 1.5, 50}, up[3] = {0, 1, 0};
    const double rates[] = {4, 1, 0.5};
    int lo[3] = {0, 0, 0}, hi[3] = {3, 3, 100};
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, NULL, NULL, &v, &e), PVR_OK);
    for (i = 0; i < 4 * 4 * 101; i++) ((float *)pvr_volume_data(v))[i] = 3.0f;
    pvr_volume_touch(v);
    cr_assert_eq(pvr_brick_create(v, lo, hi, NULL, &b, &e), PVR_OK);
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0, 0.01);
    pvr_tf_add_rgb(tf, 0, 1, 1, 1);
    pvr_camera_lookat(&cam, eye, foc, up, 10, 1, 1, 1);
    pvr_image_create(1, 1, &img);
    for (i = 0; i < 3; i++) {
        double T, want = exp(log1p(-0.01) * 100.0);
        pvr_render_params_default(&rp);
        rp.shading = PVR_SHADE_NONE;
        rp.ert = 1;
        rp.preintegrate = 1;
        rp.rate = rates[i];
        cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e), PVR_OK, "%s", e.msg);
        T = 1 - pvr_image_cpixels(img)[3];
        cr_expect(fabs(T - want) < 1e-4, "rate %g: T %g vs %g", rates[i], T, want);
    }
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* Pre-integrated bricks composite to the whole, every shading mode. */
Test(preint, two_bricks_equal_one)
{
    scene s;
    pvr_tf *tf;
    pvr_render_params rp;
    pvr_err e;
    const pvr_shading sh[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};
    int k;
    scene_ml(&s, 33, 48);
    tf = iso_tf();
    for (k = 0; k < 3; k++) {
        int lo1[3] = {0, 0, 0}, hi1[3] = {32, 32, 13}, lo2[3] = {0, 0, 13}, hi2[3] = {32, 32, 32};
        pvr_brick *b1, *b2;
        pvr_image *i0, *i1, *i2;
        double d;
        pvr_render_params_default(&rp);
        rp.preintegrate = 1;
        rp.shading = sh[k];
        rp.ert = 1;
        rp.rate = 0.7;
        cr_assert_eq(pvr_brick_create(s.v, lo1, hi1, NULL, &b1, &e), PVR_OK);
        cr_assert_eq(pvr_brick_create(s.v, lo2, hi2, NULL, &b2, &e), PVR_OK);
        pvr_image_create(48, 48, &i0); pvr_image_create(48, 48, &i1); pvr_image_create(48, 48, &i2);
        cr_assert_eq(pvr_render_brick(s.b, tf, &s.cam, &rp, i0, NULL, &e), PVR_OK);
        cr_assert_eq(pvr_render_brick(b1, tf, &s.cam, &rp, i1, NULL, &e), PVR_OK);
        cr_assert_eq(pvr_render_brick(b2, tf, &s.cam, &rp, i2, NULL, &e), PVR_OK);
        /* the low-z brick is in front when the eye is below the split plane */
        if (s.cam.eye[2] < -1 + 13 * (2.0 / 32)) pvr_image_over(i2, i1), d = pvr_image_max_abs_diff(i0, i2);
        else pvr_image_over(i1, i2), d = pvr_image_max_abs_diff(i0, i1);
        cr_expect(d < 1e-5, "%s: split differs by %g", pvr_shading_name(sh[k]), d);
        pvr_image_destroy(i0); pvr_image_destroy(i1); pvr_image_destroy(i2);
        pvr_brick_destroy(b1); pvr_brick_destroy(b2);
    }
    pvr_tf_destroy(tf);
    scene_free(&s);
}

Test(preint, refuses_rates_its_ghosts_cannot_serve)
{
    pvr_render_params rp;
    pvr_err e;
    pvr_render_params_default(&rp);
    rp.preintegrate = 1;
    rp.rate = 0.25;
    cr_expect_eq(pvr_render_params_check(&rp, &e), PVR_EINVAL);
    cr_expect(strstr(e.msg, "pre-integration") != NULL, "%s", e.msg);
}

/* The error budget picks a setting that meets it (checked again by an
 * independent render against a fresh reference), and reports when no
 * setting can. */
Test(budget, chosen_setting_meets_the_budget, .timeout = 180)
{
    pvr_volume *v;
    pvr_tf *tf;
    pvr_camera cam, small;
    pvr_render_params rp, out;
    pvr_reference_params rf;
    pvr_image *ref, *img;
    pvr_brick *b;
    pvr_image_error er;
    pvr_err e;
    double lo[3] = {0, 0, 0}, hi[3] = {63 * 3.2, 63 * 3.2, 92 * 1.5}, ce, ct;
    int met, l0[3] = {0, 0, 0}, h0[3] = {63, 63, 92};
    cr_assert_eq(pvr_volume_builtin_head(&v, &e), PVR_OK);
    pvr_tf_preset("opaque", &tf);
    pvr_camera_orbit(&cam, lo, hi, 30, 10, 1, 30, 0, 256, 256);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_GOURAUD;
    cr_assert_eq(pvr_choose_settings(v, tf, &cam, &rp, 0.01, 64, &out, &ce, &ct, &met, &e), PVR_OK, "%s", e.msg);
    cr_expect(met && ce <= 0.01, "met %d rmse %g", met, ce);
    cr_expect_eq(out.shading, PVR_SHADE_GOURAUD); /* the look is not traded away */
    small = cam;
    small.width = small.height = 64;
    pvr_camera_update(&small);
    pvr_image_create(64, 64, &ref);
    pvr_image_create(64, 64, &img);
    pvr_reference_params_default(&rf);
    cr_assert_eq(pvr_render_reference(v, tf, &small, &out, &rf, ref, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(v, l0, h0, NULL, &b, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(b, tf, &small, &out, img, NULL, &e), PVR_OK);
    pvr_image_compare(img, ref, &er);
    cr_expect(er.rmse <= 0.01, "re-rendered rmse %g", er.rmse);
    cr_assert_eq(pvr_choose_settings(v, tf, &cam, &rp, 1e-9, 48, &out, &ce, &ct, &met, &e), PVR_OK);
    cr_expect(!met, "a budget of 1e-9 cannot be met");
    cr_expect(ce > 1e-9);
    cr_expect_eq(pvr_choose_settings(v, tf, &cam, &rp, 0, 48, &out, &ce, &ct, &met, &e), PVR_EINVAL);
    pvr_brick_destroy(b);
    pvr_image_destroy(ref);
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}
