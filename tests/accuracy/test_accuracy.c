/*
 * test_accuracy.c - the accuracy model: the reference renderer, the error
 * metrics, and pre-integration (exact where it must be, p-invariant,
 * more accurate than point sampling at coarse steps).
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>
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

/* --- converged references (issue 14) --------------------------------------- */

static void scene_ml_cam(scene *s, int n, int w, double az, double el)
{
    pvr_err e;
    int lo[3] = {0, 0, 0}, hi[3] = {n - 1, n - 1, n - 1};
    double wl[3], wh[3];
    cr_assert_eq(pvr_volume_marschner_lobb(n, &s->v, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(s->v, lo, hi, NULL, &s->b, &e), PVR_OK);
    pvr_brick_volume_box(s->b, wl, wh);
    pvr_camera_orbit(&s->cam, wl, wh, az, el, 1, 30, 0, w, w);
}

static double img_rmse(const pvr_image *a, const pvr_image *b)
{
    pvr_image_error er;
    cr_assert_eq(pvr_image_compare(a, b, &er), PVR_OK);
    return er.rmse;
}

/* On Marschner-Lobb against the analytic field: the converged reference's
 * own estimate bounds its distance to a far finer one (a tenth of the
 * tolerance, another seed), and it met its tolerance; a reference stopped
 * short (two subdivision levels) says it did not converge. */
Test(reference, convergence_check_holds_against_the_analytic_field, .timeout = 240)
{
    scene s;
    pvr_tf *tf = iso_tf();
    pvr_render_params rp;
    pvr_converge_params cp;
    pvr_reference_report r1, r2, r3;
    pvr_image *ref, *truth, *shortr;
    pvr_err e;
    double d, tol = 4e-3;
    scene_ml_cam(&s, 41, 32, 20, 30);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    pvr_image_create(32, 32, &ref);
    pvr_image_create(32, 32, &truth);
    pvr_image_create(32, 32, &shortr);
    pvr_converge_params_default(&cp, tol);
    cp.field = pvr_marschner_lobb;
    cr_assert_eq(pvr_render_reference_converged(s.v, tf, &s.cam, &rp, &cp, ref, &r1, &e), PVR_OK, "%s", e.msg);
    cr_expect(r1.converged && r1.estimate < tol, "estimate %g, converged %d", r1.estimate, r1.converged);
    cp.tol = tol / 10;
    cp.seed = 77;
    cr_assert_eq(pvr_render_reference_converged(s.v, tf, &s.cam, &rp, &cp, truth, &r2, &e), PVR_OK, "%s", e.msg);
    cr_expect(r2.converged, "the finer reference did not converge: %g", r2.estimate);
    d = img_rmse(ref, truth);
    cr_expect(d <= r1.estimate + r2.estimate, "reference off by %g, claimed %g (finer: %g)", d, r1.estimate, r2.estimate);
    cr_expect(d > 0, "two seeds gave the same image");
    cp.tol = tol / 10;
    cp.max_levels = 2;
    cr_assert_eq(pvr_render_reference_converged(s.v, tf, &s.cam, &rp, &cp, shortr, &r3, &e), PVR_OK);
    cr_expect(!r3.converged, "two levels cannot reach %g: estimate %g", tol / 10, r3.estimate);
    cr_expect(r3.estimate >= tol / 10, "an unconverged estimate below tol: %g", r3.estimate);
    cp.tol = 0;
    cr_expect_eq(pvr_render_reference_converged(s.v, tf, &s.cam, &rp, &cp, shortr, &r3, &e), PVR_EINVAL);
    pvr_image_destroy(ref);
    pvr_image_destroy(truth);
    pvr_image_destroy(shortr);
    pvr_tf_destroy(tf);
    scene_free(&s);
}

/* The bug of issue 14: a reference on the renderer's 2 x 2 pattern makes a
 * 2 x 2 candidate look several times better than it is; against the
 * converged reference its error is what it is against the analytic truth
 * (within the reference's own estimate). */
Test(reference, a_candidate_is_not_flattered_by_its_own_pattern, .timeout = 240)
{
    scene s;
    pvr_tf *tf = iso_tf();
    pvr_render_params rp;
    pvr_converge_params cp;
    pvr_reference_params rf;
    pvr_reference_report rr;
    pvr_image *conv, *grid, *img;
    pvr_err e;
    double eg, ec;
    scene_ml_cam(&s, 41, 40, 20, 30);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    rp.ert = 1;
    rp.rate = 8;
    rp.supersample = 2;
    pvr_image_create(40, 40, &conv);
    pvr_image_create(40, 40, &grid);
    pvr_image_create(40, 40, &img);
    pvr_converge_params_default(&cp, 1e-3);
    cr_assert_eq(pvr_render_reference_converged(s.v, tf, &s.cam, &rp, &cp, conv, &rr, &e), PVR_OK, "%s", e.msg);
    pvr_reference_params_default(&rf); /* the old calibration reference: 2 x 2 on the renderer's grid */
    cr_assert_eq(pvr_render_reference(s.v, tf, &s.cam, &rp, &rf, grid, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(s.b, tf, &s.cam, &rp, img, NULL, &e), PVR_OK);
    eg = img_rmse(img, grid);
    ec = img_rmse(img, conv);
    cr_expect(ec > 3 * eg, "2x2 against its own pattern %g, against the converged reference %g", eg, ec);
    cr_expect(rr.estimate < 0.1 * ec, "the reference (%g) must be 10x finer than what it judges (%g)", rr.estimate, ec);
    pvr_image_destroy(conv);
    pvr_image_destroy(grid);
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    scene_free(&s);
}

/* The reference's jittered rays and its empty-space stepping leave the
 * image as it was: jitter 0 is the renderer's grid (the old reference),
 * and the jittered pattern of one ray per pixel stays within the pixel. */
Test(reference, grid_pattern_is_the_renderers)
{
    scene s;
    pvr_tf *tf = iso_tf();
    pvr_render_params rp;
    pvr_reference_params rf;
    pvr_image *ref, *img;
    pvr_err e;
    double d;
    scene_ml_cam(&s, 33, 24, 20, 30);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    rp.ert = 1;
    rp.rate = 16;
    rp.supersample = 3;
    pvr_reference_params_default(&rf);
    rf.supersample = 3;
    pvr_image_create(24, 24, &ref);
    pvr_image_create(24, 24, &img);
    cr_assert_eq(pvr_render_reference(s.v, tf, &s.cam, &rp, &rf, ref, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(s.b, tf, &s.cam, &rp, img, NULL, &e), PVR_OK);
    d = img_rmse(img, ref);
    cr_expect(d < 2e-3, "same model, same rays, same rate: %g", d);
    pvr_image_destroy(ref);
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    scene_free(&s);
}

Test(metrics, ssim_of_equal_and_of_different_images)
{
    pvr_image *a, *b;
    pvr_rect all = {0, 0, 0, 0};
    float *p;
    int i;
    pvr_image_create(16, 16, &a);
    pvr_image_create(16, 16, &b);
    p = pvr_image_pixels(a);
    for (i = 0; i < 16 * 16 * 4; i++) p[i] = (float)((i * 37 % 101) / 101.0);
    memcpy(pvr_image_pixels(b), p, 16 * 16 * 4 * sizeof(float));
    cr_expect(fabs(pvr_image_ssim(a, b, all) - 1) < 1e-9);
    p = pvr_image_pixels(b);
    for (i = 0; i < 16 * 16 * 4; i++) p[i] = 1 - p[i];
    cr_expect(pvr_image_ssim(a, b, all) < 0.2, "an inverted image: %g", pvr_image_ssim(a, b, all));
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

/* --- the error budget at the frame's resolution ------------------------------- */

typedef struct bscene {
    pvr_volume *v;
    pvr_tf *tf;
    pvr_brick *b;
    pvr_camera cam;
} bscene;

static void bscene_open(bscene *s, const char *vol, const char *tf, int w, double az, double el)
{
    pvr_err e;
    int d[3], lo[3] = {0, 0, 0}, hi[3];
    double wl[3], wh[3];
    cr_assert_eq(pvr_volume_open(vol, &s->v, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_tf_preset(tf, &s->tf), PVR_OK);
    pvr_volume_dims(s->v, d);
    hi[0] = d[0] - 1; hi[1] = d[1] - 1; hi[2] = d[2] - 1;
    cr_assert_eq(pvr_brick_create(s->v, lo, hi, NULL, &s->b, &e), PVR_OK);
    pvr_brick_volume_box(s->b, wl, wh);
    cr_assert_eq(pvr_camera_orbit(&s->cam, wl, wh, az, el, 1, 30, 0, w, w), PVR_OK);
}

static void bscene_close(bscene *s)
{
    pvr_brick_destroy(s->b);
    pvr_tf_destroy(s->tf);
    pvr_volume_destroy(s->v);
}

/* The achieved RMSE of the chosen setting over the whole frame, against a
 * converged reference of its own (another seed, tol a tenth of E). */
static double achieved(bscene *s, const pvr_render_params *rp, double E, double *ref_est)
{
    pvr_image *img, *ref;
    pvr_converge_params cp;
    pvr_reference_report rr;
    pvr_err e;
    double r;
    pvr_image_create(s->cam.width, s->cam.height, &img);
    pvr_image_create(s->cam.width, s->cam.height, &ref);
    cr_assert_eq(pvr_render_brick(s->b, s->tf, &s->cam, rp, img, NULL, &e), PVR_OK, "%s", e.msg);
    pvr_converge_params_default(&cp, 0.1 * E);
    cp.seed = 1234;
    cr_assert_eq(pvr_render_reference_converged(s->v, s->tf, &s->cam, rp, &cp, ref, &rr, &e), PVR_OK, "%s", e.msg);
    r = img_rmse(img, ref);
    *ref_est = rr.estimate;
    pvr_image_destroy(img);
    pvr_image_destroy(ref);
    return r;
}

/* The reduced make-test form of `pvr-bench budget` (the full sweep: every
 * volume in data/ and the built-ins, two TFs, three views, 128^2 and 384^2,
 * E = 0.02, 0.005, 0.002): whenever the calibration says the budget is
 * met, the frame's RMSE against an independent converged reference is
 * within it; whenever it says not, its best is truly above it. */
static void budget_case(const char *vol, const char *tf, int w, double az, double el, double E)
{
    bscene s;
    pvr_render_params rp;
    pvr_calib_result cr;
    pvr_err e;
    double a, re;
    bscene_open(&s, vol, tf, w, az, el);
    pvr_render_params_default(&rp);
    cr_assert_eq(pvr_calibrate(s.v, s.tf, &s.cam, &rp, E, NULL, &cr, &e), PVR_OK, "%s", e.msg);
    a = achieved(&s, &cr.rp, E, &re);
    cr_log_info("%s %s %dpx az %g E %g: %s rate %g pi %d ss %d ert %g, estimated %.5f achieved %.5f (ref %.1e, calib ref %.1e)",
                vol, tf, w, az, E, cr.met ? "met" : "UNMET", cr.rp.rate, cr.rp.preintegrate, cr.rp.supersample,
                cr.rp.ert, cr.rmse, a, re, cr.ref.estimate);
    if (cr.met) cr_expect(a <= E, "%s %s %dpx E %g: said met (estimate %g), achieved %g", vol, tf, w, E, cr.rmse, a);
    else cr_expect(a > E, "%s %s %dpx E %g: said unmet, achieved %g", vol, tf, w, E, a);
    cr_expect(cr.ref.estimate <= 0.1 * E || !cr.ref.converged, "reference estimate %g for E %g", cr.ref.estimate, E);
    bscene_close(&s);
}

Test(budget, met_means_met_on_the_whole_frame_ct_opaque, .timeout = 300)
{
    budget_case("builtin:head", "opaque", 48, 30, 10, 0.02);
    budget_case("builtin:head", "opaque", 48, 30, 10, 0.005);
}

Test(budget, met_means_met_on_the_whole_frame_mri_translucent, .timeout = 300)
{
    budget_case(PVR_SOURCE_DIR "/data/brainsmall_128x128x84_uint8.nhdr", "transparent", 48, 90, 20, 0.02);
}

/* Tiles: a frame larger than full_max is calibrated on tiles; the choice
 * still holds on the whole frame. */
Test(budget, tiles_hold_on_the_whole_frame, .timeout = 300)
{
    bscene s;
    pvr_render_params rp;
    pvr_calib_params cp;
    pvr_calib_result cr;
    pvr_err e;
    double a, re, E = 0.02;
    bscene_open(&s, "builtin:head", "opaque", 80, 30, 10);
    pvr_render_params_default(&rp);
    pvr_calib_params_default(&cp);
    cp.full_max = 32 * 32; /* 80^2 is tiled: 16x16 tiles */
    cr_assert_eq(pvr_calibrate(s.v, s.tf, &s.cam, &rp, E, &cp, &cr, &e), PVR_OK, "%s", e.msg);
    cr_expect(cr.ntiles == 8 && cr.tile == 16, "%d tiles of %d", cr.ntiles, cr.tile);
    cr_expect(cr.coverage > 0.2 && cr.coverage < 1, "coverage %g", cr.coverage);
    a = achieved(&s, &cr.rp, E, &re);
    cr_log_info("tiled 80px E %g: %s rate %g pi %d ss %d ert %g estimated %.5f achieved %.5f", E, cr.met ? "met" : "UNMET",
                cr.rp.rate, cr.rp.preintegrate, cr.rp.supersample, cr.rp.ert, cr.rmse, a);
    cr_expect(cr.met && a <= E, "met %d, estimated %g, achieved %g", cr.met, cr.rmse, a);
    bscene_close(&s);
}

/* Same inputs, same choice (counted samples, not timings); an unmeetable
 * budget is said to be so, with the best achieved. */
Test(budget, deterministic_and_honest_when_unmet, .timeout = 300)
{
    bscene s;
    pvr_render_params rp, first;
    pvr_calib_params cp;
    pvr_calib_result cr;
    pvr_err e;
    double cost;
    bscene_open(&s, "builtin:head", "opaque", 32, 30, 10);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_GOURAUD;
    cr_assert_eq(pvr_calibrate(s.v, s.tf, &s.cam, &rp, 0.02, NULL, &cr, &e), PVR_OK, "%s", e.msg);
    first = cr.rp;
    cost = cr.cost;
    cr_expect_eq(cr.rp.shading, PVR_SHADE_GOURAUD); /* the look is not traded away */
    cr_assert_eq(pvr_calibrate(s.v, s.tf, &s.cam, &rp, 0.02, NULL, &cr, &e), PVR_OK);
    cr_expect(cr.rp.rate == first.rate && cr.rp.supersample == first.supersample &&
                  cr.rp.preintegrate == first.preintegrate && cr.rp.ert == first.ert && cr.cost == cost,
              "two runs chose differently");
    pvr_calib_params_default(&cp);
    cp.max_ss = 1;
    cr_assert_eq(pvr_calibrate(s.v, s.tf, &s.cam, &rp, 4e-3, &cp, &cr, &e), PVR_OK, "%s", e.msg);
    cr_expect(!cr.met, "4e-3 with one ray a pixel at 32 px cannot be met (estimate %g)", cr.rmse);
    cr_expect(cr.rmse > 4e-3 && cr.rp.supersample == 1, "best achieved %g at %d rays a side", cr.rmse, cr.rp.supersample);
    cr_expect_eq(pvr_calibrate(s.v, s.tf, &s.cam, &rp, 0, NULL, &cr, &e), PVR_EINVAL);
    bscene_close(&s);
}

/* pvr-render --error-budget E --verify: prints the achieved RMSE, max
 * error and SSIM; exit 0 when met, 3 when missed. */
Test(budget, cli_verify_reports_and_fails_when_missed, .timeout = 300)
{
    char cmd[1024], line[2048];
    FILE *f;
    int st, seen = 0;
    snprintf(cmd, sizeof cmd,
             "%s/bin/pvr-render builtin:head -s 24x24 -o /tmp/pvr-acc-verify-%d.png --error-budget 0.02 --verify 2>&1",
             PVR_BUILD_DIR, (int)getpid());
    f = popen(cmd, "r");
    cr_assert(f != NULL);
    while (fgets(line, sizeof line, f))
        if (strstr(line, "verify: RMSE") && strstr(line, "max error") && strstr(line, "SSIM")) seen = 1;
    st = pclose(f);
    cr_expect(seen, "no verify line");
    cr_expect(WIFEXITED(st) && WEXITSTATUS(st) == 0, "exit %d", WEXITSTATUS(st));
    /* a forced cheap setting cannot be checked: --verify needs a budget */
    snprintf(cmd, sizeof cmd, "%s/bin/pvr-render builtin:head -s 24x24 -o /tmp/pvr-acc-verify-%d.png --verify 2>&1",
             PVR_BUILD_DIR, (int)getpid());
    st = system(cmd);
    cr_expect(WIFEXITED(st) && WEXITSTATUS(st) == 2, "--verify alone: exit %d", WEXITSTATUS(st));
    /* a budget no setting can meet at this size: missed, exit 3 */
    snprintf(cmd, sizeof cmd,
             "%s/bin/pvr-render builtin:head -s 16x16 -o /tmp/pvr-acc-verify-%d.png --error-budget 0.003 --verify 2>&1",
             PVR_BUILD_DIR, (int)getpid());
    f = popen(cmd, "r");
    cr_assert(f != NULL);
    seen = 0;
    while (fgets(line, sizeof line, f)) {
        if (strstr(line, "MISSED")) seen |= 1;
        if (strstr(line, "nothing tried meets it")) seen |= 2;
    }
    st = pclose(f);
    cr_expect(seen == 3, "missed budget not reported (%d)", seen);
    cr_expect(WIFEXITED(st) && WEXITSTATUS(st) == 3, "exit %d", WEXITSTATUS(st));
    snprintf(cmd, sizeof cmd, "rm -f /tmp/pvr-acc-verify-%d.png", (int)getpid());
    if (system(cmd) != 0) cr_log_warn("cleanup failed");
}
