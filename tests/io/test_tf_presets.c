/*
 * test_tf_presets.c - the anatomy presets and opacity per unit distance.
 * Truth: synthetic volumes whose histograms are known (so the air and
 * tissue levels and the percentiles are known by construction), the
 * invariance of the presets under an affine change of the data's units
 * (12-bit CT with an offset vs int16 HU), and Beer-Lambert: a slab of
 * thickness L with opacity a per unit distance d has opacity
 * 1 - (1 - a)^(L / d) whatever its voxel spacing.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "tio.h"

TestSuite(presets, .timeout = 60);

/* 10000 int16 voxels: 40% air (a), 45% tissue (t), 15% bone (b). */
static pvr_volume *ct_volume(int a, int t, int b)
{
    int dims[3] = {100, 10, 10}, i;
    pvr_volume *v;
    int16_t *d;
    cr_assert_eq(pvr_volume_create(PVR_INT16, dims, NULL, NULL, &v, NULL), PVR_OK);
    d = pvr_volume_data(v);
    for (i = 0; i < 10000; i++) d[i] = (int16_t)(i % 100 < 40 ? a : i % 100 < 85 ? t : b);
    pvr_volume_touch(v);
    return v;
}

static double alpha_at(const pvr_tf *tf, const pvr_volume *v, double x)
{
    double r[2], c[4];
    pvr_volume_range(v, r);
    pvr_tf_eval(tf, x, r, c);
    return c[3];
}

Test(presets, every_name_builds_for_a_volume)
{
    const char *const *n = pvr_tf_preset_names();
    pvr_volume *v = ct_volume(0, 1000, 2000);
    int k = 0;
    for (; *n; n++, k++) {
        pvr_tf *tf = NULL;
        pvr_err err = {""};
        cr_expect_eq(pvr_tf_preset_for(*n, v, &tf, &err), PVR_OK, "%s: %s", *n, err.msg);
        cr_expect(tf && pvr_tf_rgb_count(tf) > 0 && pvr_tf_alpha_count(tf) > 0, "%s", *n);
        pvr_tf_destroy(tf);
    }
    cr_expect_eq(k, 10);
    pvr_volume_destroy(v);
}

Test(presets, anatomy_needs_the_volume_and_names_are_checked)
{
    pvr_tf *tf = NULL;
    pvr_err err = {""};
    cr_expect_eq(pvr_tf_preset("ct-bone", &tf), PVR_EINVAL);
    cr_expect_eq(pvr_tf_preset_for("ct-bone", NULL, &tf, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "needs the volume"), "%s", err.msg);
    cr_expect_eq(pvr_tf_preset_for("ct-nose", NULL, &tf, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "ct-nose") && strstr(err.msg, "ct-skin-bone"), "%s", err.msg);
    cr_expect_null(tf);
    /* the colour maps are relative to the range and need none */
    cr_assert_eq(pvr_tf_preset("viridis", &tf), PVR_OK);
    {
        double c[4], r[2] = {-5, 5};
        pvr_tf_eval(tf, 5, r, c);
        cr_expect_float_eq(c[0], 0.993248, 1e-9);
        cr_expect_float_eq(c[2], 0.143936, 1e-9);
        pvr_tf_eval(tf, -4.5, r, c); /* below 10% of the range: clear */
        cr_expect_float_eq(c[3], 0.0, 1e-12);
    }
    pvr_tf_destroy(tf);
    cr_expect_eq(pvr_tf_open("ct-skin", &tf, &err), PVR_EINVAL);
}

/* Air 0, tissue 1000 (the histogram peak: bin 256 of 512 over 0..2000,
 * centre 1001.95), bone 2000: skin is opaque at the tissue level, bone
 * clear there and opaque at 2000. */
Test(presets, ct_levels_come_from_the_histogram)
{
    pvr_volume *v = ct_volume(0, 1000, 2000);
    pvr_tf *skin, *bone, *sb;
    cr_assert_eq(pvr_tf_preset_for("ct-skin", v, &skin, NULL), PVR_OK);
    cr_assert_eq(pvr_tf_preset_for("ct-bone", v, &bone, NULL), PVR_OK);
    cr_assert_eq(pvr_tf_preset_for("ct-skin-bone", v, &sb, NULL), PVR_OK);
    cr_expect_eq(pvr_tf_relative(skin), 0, "anatomy presets are in data units");
    cr_expect_float_eq(alpha_at(skin, v, 0), 0.0, 1e-12);
    cr_expect_float_eq(alpha_at(skin, v, 1000), 1.0, 0.02);
    /* skin ramp: 0 at w = 0.45, 0.9 at w = 0.62, w = x / 1001.95 */
    cr_expect_float_eq(alpha_at(skin, v, 0.45 * 1001.95 - 1), 0.0, 1e-9);
    cr_expect_float_eq(alpha_at(skin, v, 0.62 * 1001.95), 0.9, 0.01);
    cr_expect_float_eq(alpha_at(bone, v, 1000), 0.0, 1e-12);
    cr_expect_float_eq(alpha_at(bone, v, 2000), 1.0, 0.01); /* w = 1.996 */
    cr_expect_float_eq(alpha_at(bone, v, 1.45 * 1001.95), 0.85, 0.01);
    /* skin-bone: tissue translucent, bone opaque */
    cr_expect(alpha_at(sb, v, 1000) > 0 && alpha_at(sb, v, 1000) < 0.2, "%g", alpha_at(sb, v, 1000));
    cr_expect_float_eq(alpha_at(sb, v, 2000), 1.0, 0.01);
    pvr_tf_destroy(skin);
    pvr_tf_destroy(bone);
    pvr_tf_destroy(sb);
    pvr_volume_destroy(v);
}

/* The same scan in other units (x' = 2x - 1024: int16 with an offset, as
 * HU data are): the presets move with the data, value for value. */
Test(presets, ct_presets_follow_the_units)
{
    pvr_volume *v1 = ct_volume(0, 1000, 2000), *v2 = ct_volume(-1024, 976, 2976);
    const char *names[] = {"ct-skin", "ct-bone", "ct-skin-bone"};
    int k, i;
    for (k = 0; k < 3; k++) {
        pvr_tf *a, *b;
        cr_assert_eq(pvr_tf_preset_for(names[k], v1, &a, NULL), PVR_OK);
        cr_assert_eq(pvr_tf_preset_for(names[k], v2, &b, NULL), PVR_OK);
        for (i = 0; i <= 200; i++) {
            double x = 10.0 * i, c1[4], c2[4], r1[2], r2[2];
            int c;
            pvr_volume_range(v1, r1);
            pvr_volume_range(v2, r2);
            pvr_tf_eval(a, x, r1, c1);
            pvr_tf_eval(b, 2 * x - 1024, r2, c2);
            for (c = 0; c < 4; c++)
                cr_expect_float_eq(c1[c], c2[c], 1e-9, "%s at %g channel %d: %g vs %g", names[k], x, c, c1[c], c2[c]);
        }
        pvr_tf_destroy(a);
        pvr_tf_destroy(b);
    }
    pvr_volume_destroy(v1);
    pvr_volume_destroy(v2);
}

/* MRI: 60% background, 40% spread evenly over 20..219 (foreground
 * percentile q at 20 + 200 q). mri-head: clear below q = 0.06 (32),
 * opaque from q = 0.2 (60); the background is clear. */
Test(presets, mri_percentiles_of_the_foreground)
{
    int dims[3] = {100, 10, 10}, i;
    pvr_volume *v;
    pvr_tf *tf;
    uint8_t *d;
    cr_assert_eq(pvr_volume_create(PVR_UINT8, dims, NULL, NULL, &v, NULL), PVR_OK);
    d = pvr_volume_data(v);
    for (i = 0; i < 10000; i++) d[i] = (uint8_t)(i < 6000 ? 0 : 20 + (i - 6000) % 200);
    pvr_volume_touch(v);
    cr_assert_eq(pvr_tf_preset_for("mri-head", v, &tf, NULL), PVR_OK);
    cr_expect_float_eq(alpha_at(tf, v, 0), 0.0, 1e-12);
    cr_expect_float_eq(alpha_at(tf, v, 31), 0.0, 1e-12);
    cr_expect_float_eq(alpha_at(tf, v, 61), 1.0, 1e-12);
    cr_expect_float_eq(alpha_at(tf, v, 46), 0.5, 0.05); /* halfway up the ramp: q = 0.13 */
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}

Test(presets, unit_distance_converts_when_bound)
{
    pvr_tf *tf, *cp;
    const int dims[3] = {11, 11, 11};
    const double sp1[3] = {1, 1, 1}, sp2[3] = {0.5, 2, 3};
    double c[4], r[2] = {0, 1};
    int diag;
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0, 0.5), PVR_OK);
    cr_expect_eq(pvr_tf_set_unit_distance(tf, -1, 0), PVR_EINVAL);
    cr_expect_eq(pvr_tf_set_unit_distance(tf, NAN, 0), PVR_EINVAL);
    cr_assert_eq(pvr_tf_set_unit_distance(tf, 2, 0), PVR_OK);
    pvr_tf_eval(tf, 0.5, r, c);
    cr_expect_float_eq(c[3], 0.5, 1e-12, "unbound: as given");
    cr_assert_eq(pvr_tf_bind_volume(tf, dims, sp1), PVR_OK);
    pvr_tf_eval(tf, 0.5, r, c);
    cr_expect_float_eq(c[3], 1 - pow(0.5, 1.0 / 2.0), 1e-12); /* step 1 of 2 units */
    cr_expect_float_eq(pvr_tf_max_alpha(tf, 0, 1, r), 1 - pow(0.5, 0.5), 1e-12);
    cr_assert_eq(pvr_tf_bind_volume(tf, dims, sp2), PVR_OK);
    pvr_tf_eval(tf, 0.5, r, c);
    cr_expect_float_eq(c[3], 1 - pow(0.5, 0.5 / 2.0), 1e-12); /* the smallest spacing */
    /* a fraction of the diagonal: (10, 10, 10) long, diagonal sqrt(300) */
    cr_assert_eq(pvr_tf_set_unit_distance(tf, 0.1, 1), PVR_OK);
    cr_assert_eq(pvr_tf_bind_volume(tf, dims, sp1), PVR_OK);
    pvr_tf_eval(tf, 0.5, r, c);
    cr_expect_float_eq(c[3], 1 - pow(0.5, 1.0 / (0.1 * sqrt(300.0))), 1e-12);
    cr_assert_eq(pvr_tf_copy(tf, &cp), PVR_OK);
    cr_expect_float_eq(pvr_tf_unit_distance(cp, &diag), 0.1, 1e-15);
    cr_expect_eq(diag, 1);
    pvr_tf_eval(cp, 0.5, r, c);
    cr_expect_float_eq(c[3], 1 - pow(0.5, 1.0 / (0.1 * sqrt(300.0))), 1e-12);
    pvr_tf_destroy(cp);
    pvr_tf_destroy(tf);
}

/* Beer-Lambert through pvr_ctx_frame: a constant slab 8 units thick, at
 * spacing 1 (9 voxels) and 0.5 (17 voxels), opacity 0.2 per unit
 * distance: 1 - 0.8^8 both times. Per reference step (no unit distance)
 * the fine slab would be far denser (1 - 0.8^16). */
static double slab_alpha(int n, double sp, int per_unit)
{
    int dims[3] = {n, n, n}, i;
    double spacing[3] = {sp, sp, sp}, lo[3], hi[3];
    pvr_volume *v;
    pvr_tf *tf;
    pvr_ctx *ctx;
    pvr_image *img;
    pvr_camera cam;
    pvr_render_params rp;
    float *d;
    double a;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, spacing, NULL, &v, NULL), PVR_OK);
    d = pvr_volume_data(v);
    for (i = 0; i < n * n * n; i++) d[i] = 1.0f;
    pvr_volume_touch(v);
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    pvr_tf_add_alpha(tf, 0, 0.2);
    pvr_tf_add_rgb(tf, 0, 1, 1, 1);
    if (per_unit) pvr_tf_set_unit_distance(tf, 1.0, 0);
    cr_assert_eq(pvr_ctx_create(NULL, NULL, &ctx, NULL), PVR_OK);
    cr_assert_eq(pvr_ctx_distribute(ctx, v, NULL, NULL), PVR_OK);
    pvr_ctx_volume_box(ctx, lo, hi);
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 0, 0, 1, 30, 1, 9, 9), PVR_OK);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    rp.ert = 1;
    cr_assert_eq(pvr_image_create(9, 9, &img), PVR_OK);
    cr_assert_eq(pvr_ctx_frame(ctx, &cam, tf, &rp, img, NULL, NULL), PVR_OK);
    a = pvr_image_cpixels(img)[4 * (4 * 9 + 4) + 3];
    pvr_image_destroy(img);
    pvr_ctx_destroy(ctx);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
    return a;
}

Test(presets, opacity_per_unit_distance_is_the_same_at_any_spacing)
{
    double want = 1 - pow(0.8, 8), a1 = slab_alpha(9, 1.0, 1), a2 = slab_alpha(17, 0.5, 1);
    cr_expect_float_eq(a1, want, 0.01, "spacing 1: %g, want %g", a1, want);
    cr_expect_float_eq(a2, want, 0.01, "spacing 0.5: %g, want %g", a2, want);
    a2 = slab_alpha(17, 0.5, 0);
    cr_expect_float_eq(a2, 1 - pow(0.8, 16), 0.01, "per step: %g", a2);
}
