/* test_basics.c - status codes, volumes, transfer functions, cameras, images. */
#include <criterion/criterion.h>
#include <math.h>
#include <string.h>
#include "pvr/pvr.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

Test(status, strerror_never_null)
{
    int s;
    for (s = -3; s < PVR_STATUS_COUNT_ + 3; s++) {
        cr_expect(pvr_strerror((pvr_status)s) != NULL);
        cr_expect(strlen(pvr_strerror((pvr_status)s)) > 0);
    }
    cr_expect_str_eq(pvr_status_name(PVR_EINVAL), "PVR_EINVAL");
}

Test(volume, create_rejects_bad_geometry)
{
    int d[3] = {4, 4, 4}, big[3] = {3000000, 3000000, 3000000}, one[3] = {4, 1, 4};
    double bad_sp[3] = {1, 0, 1}, nan_sp[3] = {1, NAN, 1};
    pvr_volume *v = (pvr_volume *)1;
    pvr_err e;
    cr_expect_eq(pvr_volume_create(PVR_UINT8, one, NULL, NULL, &v, &e), PVR_EINVAL);
    cr_expect_null(v);
    cr_expect(strstr(e.msg, "dimension y") != NULL, "%s", e.msg);
    cr_expect_eq(pvr_volume_create(PVR_UINT8, big, NULL, NULL, &v, &e), PVR_EOVERFLOW, "%s", e.msg);
    cr_expect_eq(pvr_volume_create(PVR_UINT8, d, bad_sp, NULL, &v, &e), PVR_EINVAL);
    cr_expect_eq(pvr_volume_create(PVR_UINT8, d, nan_sp, NULL, &v, &e), PVR_EINVAL);
    cr_expect_eq(pvr_volume_create((pvr_voxel_type)9, d, NULL, NULL, &v, &e), PVR_EINVAL);
    pvr_volume_destroy(NULL);
}

Test(volume, range_ignores_non_finite_and_never_empty)
{
    int d[3] = {2, 2, 2};
    pvr_volume *v;
    float *f;
    double r[2];
    pvr_err e;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, d, NULL, NULL, &v, &e), PVR_OK);
    f = pvr_volume_data(v);
    f[0] = NAN; f[1] = INFINITY; f[2] = -INFINITY; f[3] = 2; f[4] = -1; f[5] = 0; f[6] = 1e-40f; f[7] = 3;
    pvr_volume_range(v, r);
    cr_expect(r[0] == -1 && r[1] == 3);
    memset(f, 0, 8 * sizeof(float));
    pvr_volume_touch(v);
    pvr_volume_range(v, r);
    cr_expect(r[0] == 0 && r[1] == 1);
    pvr_volume_destroy(v);
}

Test(volume, builtins_have_their_closed_forms)
{
    pvr_volume *v;
    pvr_err e;
    int d[3];
    double sp[3];
    cr_assert_eq(pvr_volume_open("builtin:ml:41", &v, &e), PVR_OK);
    pvr_volume_dims(v, d);
    pvr_volume_spacing(v, sp);
    cr_expect(d[0] == 41 && d[2] == 41 && fabs(sp[0] - 0.05) < 1e-12);
    /* voxel (20, 20, 20) is the origin; (40, 20, 0) is (1, 0, -1) */
    cr_expect(fabs(pvr_volume_get(v, 20, 20, 20) - pvr_marschner_lobb(0, 0, 0)) < 1e-6);
    cr_expect(fabs(pvr_volume_get(v, 40, 20, 0) - pvr_marschner_lobb(1, 0, -1)) < 1e-6);
    /* ML at the origin: (1 - 0 + 0.25 (1 + cos(12 pi))) / 2.5 = 0.6 */
    cr_expect(fabs(pvr_marschner_lobb(0, 0, 0) - 0.6) < 1e-12);
    pvr_volume_destroy(v);
    cr_assert_eq(pvr_volume_open("builtin:shells:21", &v, &e), PVR_OK);
    cr_expect(fabs(pvr_volume_get(v, 10, 10, 10) - 1.0) < 1e-6);  /* r = 0 */
    cr_expect(fabs(pvr_volume_get(v, 0, 0, 0)) < 1e-6);           /* outside the unit ball */
    pvr_volume_destroy(v);
    cr_assert_eq(pvr_volume_open("builtin:head", &v, &e), PVR_OK);
    pvr_volume_dims(v, d);
    cr_expect(d[0] == 64 && d[1] == 64 && d[2] == 93);
    cr_expect_eq(pvr_volume_type(v), PVR_INT16);
    pvr_volume_destroy(v);
    cr_expect_eq(pvr_volume_open("builtin:ml:1", &v, &e), PVR_EINVAL);
    cr_expect_eq(pvr_volume_open("builtin:ml:abc", &v, &e), PVR_EINVAL);
    cr_expect_eq(pvr_volume_open("builtin:cow", &v, &e), PVR_EINVAL);
    cr_expect_eq(pvr_volume_open("file.txt", &v, &e), PVR_EFORMAT);
}

Test(tf, piecewise_linear_evaluation)
{
    pvr_tf *tf;
    double rgba[4], range[2] = {100, 200};
    cr_assert_eq(pvr_tf_create(0, &tf), PVR_OK);
    /* added out of order on purpose */
    cr_expect_eq(pvr_tf_add_rgb(tf, 150, 1, 0, 0.5), PVR_OK);
    cr_expect_eq(pvr_tf_add_rgb(tf, 100, 0, 1, 0), PVR_OK);
    cr_expect_eq(pvr_tf_add_alpha(tf, 120, 0.0), PVR_OK);
    cr_expect_eq(pvr_tf_add_alpha(tf, 180, 0.6), PVR_OK);
    pvr_tf_eval(tf, 125, range, rgba);
    cr_expect(fabs(rgba[0] - 0.5) < 1e-12 && fabs(rgba[1] - 0.5) < 1e-12 && fabs(rgba[2] - 0.25) < 1e-12);
    cr_expect(fabs(rgba[3] - 0.05) < 1e-12);
    pvr_tf_eval(tf, 50, range, rgba); /* clamped below */
    cr_expect(rgba[1] == 1 && rgba[3] == 0);
    pvr_tf_eval(tf, 500, range, rgba); /* clamped above */
    cr_expect(rgba[0] == 1 && fabs(rgba[3] - 0.6) < 1e-12);
    cr_expect(fabs(pvr_tf_max_alpha(tf, 0, 150, range) - 0.3) < 1e-12);
    cr_expect(fabs(pvr_tf_max_alpha(tf, 170, 400, range) - 0.6) < 1e-12);
    cr_expect(pvr_tf_max_alpha(tf, 0, 119, range) == 0);
    cr_expect_eq(pvr_tf_add_rgb(tf, 1, 2, 0, 0), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_alpha(tf, NAN, 0.5), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_alpha(tf, 1, -0.1), PVR_EINVAL);
    pvr_tf_destroy(tf);
}

Test(tf, relative_points_follow_the_range)
{
    pvr_tf *tf;
    double a[4], b[4], r1[2] = {0, 1}, r2[2] = {-100, 300};
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0.25, 0);
    pvr_tf_add_alpha(tf, 0.75, 1);
    pvr_tf_eval(tf, 0.5, r1, a);
    pvr_tf_eval(tf, 100, r2, b);
    cr_expect(fabs(a[3] - 0.5) < 1e-12 && fabs(b[3] - 0.5) < 1e-12);
    cr_expect(a[0] == 1 && a[1] == 1 && a[2] == 1); /* no colour points: white */
    pvr_tf_destroy(tf);
    cr_expect_eq(pvr_tf_preset("opaque", &tf), PVR_OK);
    pvr_tf_destroy(tf);
    cr_expect_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    /* transparent: even the 443-voxel diagonal of a 256^3 cube stays below ERT 0.99 */
    cr_expect(-443 * log1p(-pvr_tf_max_alpha(tf, 0, 1, r1)) < -log(0.01));
    pvr_tf_destroy(tf);
    cr_expect_eq(pvr_tf_preset("nope", &tf), PVR_EINVAL);
}

Test(camera, perspective_centre_and_corner_rays)
{
    pvr_camera c;
    double eye[3] = {1, 2, 3}, focus[3] = {1, 2, -7}, up[3] = {0, 1, 0}, o[3], d[3], px, py;
    cr_assert_eq(pvr_camera_lookat(&c, eye, focus, up, 90, 0, 200, 100), PVR_OK);
    pvr_camera_ray(&c, 100, 50, o, d); /* image centre */
    cr_expect(fabs(d[0]) < 1e-12 && fabs(d[1]) < 1e-12 && fabs(d[2] + 1) < 1e-12);
    cr_expect(o[0] == 1 && o[1] == 2 && o[2] == 3);
    pvr_camera_ray(&c, 0, 0, o, d); /* top-left corner: x = -2 (aspect 2), y = +1 at distance 1 */
    {
        double n = sqrt(4 + 1 + 1);
        cr_expect(fabs(d[0] + 2 / n) < 1e-12 && fabs(d[1] - 1 / n) < 1e-12 && fabs(d[2] + 1 / n) < 1e-12);
    }
    /* projecting a point on that ray gives the corner back */
    {
        double p[3] = {eye[0] + 5 * d[0], eye[1] + 5 * d[1], eye[2] + 5 * d[2]};
        cr_expect(pvr_camera_project(&c, p, &px, &py));
        cr_expect(fabs(px) < 1e-9 && fabs(py) < 1e-9);
    }
    {
        double behind[3] = {1, 2, 10};
        cr_expect(!pvr_camera_project(&c, behind, &px, &py));
    }
    cr_expect_eq(pvr_camera_lookat(&c, eye, eye, up, 90, 0, 10, 10), PVR_EINVAL);
    {
        double upbad[3] = {0, 0, 1};
        cr_expect_eq(pvr_camera_lookat(&c, eye, focus, upbad, 90, 0, 10, 10), PVR_EINVAL);
    }
    cr_expect_eq(pvr_camera_lookat(&c, eye, focus, up, 180, 0, 10, 10), PVR_EINVAL);
}

Test(camera, ortho_rays_are_parallel_and_keep_the_framing)
{
    pvr_camera c;
    double eye[3] = {0, 0, 10}, focus[3] = {0, 0, 0}, up[3] = {0, 1, 0}, o[3], d[3];
    cr_assert_eq(pvr_camera_lookat(&c, eye, focus, up, 90, 1, 100, 100), PVR_OK);
    pvr_camera_ray(&c, 0, 0, o, d);
    cr_expect(d[0] == 0 && d[1] == 0 && fabs(d[2] + 1) < 1e-12);
    /* half height at the focal distance 10 with fov 90 is 10 */
    cr_expect(fabs(o[0] + 10) < 1e-9 && fabs(o[1] - 10) < 1e-9 && fabs(o[2] - 10) < 1e-9);
    pvr_camera_ray(&c, 50, 50, o, d);
    cr_expect(fabs(o[0]) < 1e-12 && fabs(o[1]) < 1e-12);
}

Test(camera, orbit_fits_and_zooms)
{
    pvr_camera c;
    double lo[3] = {0, 0, 0}, hi[3] = {2, 2, 2}, dist, r = sqrt(3.0);
    cr_assert_eq(pvr_camera_orbit(&c, lo, hi, 0, 0, 1, 60, 0, 64, 64), PVR_OK);
    dist = sqrt(pow(c.eye[0] - 1, 2) + pow(c.eye[1] - 1, 2) + pow(c.eye[2] - 1, 2));
    cr_expect(fabs(dist - r / sin(M_PI / 6)) < 1e-9, "distance %g", dist);
    cr_expect(c.eye[1] > 1 && fabs(c.eye[0] - 1) < 1e-9); /* azimuth 0: on the +y side */
    cr_assert_eq(pvr_camera_orbit(&c, lo, hi, 90, 0, 4, 60, 0, 64, 64), PVR_OK);
    dist = sqrt(pow(c.eye[0] - 1, 2) + pow(c.eye[1] - 1, 2) + pow(c.eye[2] - 1, 2));
    cr_expect(fabs(dist - r / sin(M_PI / 6) / 4) < 1e-9);
    cr_assert_eq(pvr_camera_orbit(&c, lo, hi, 0, 90, 1, 60, 0, 64, 64), PVR_OK); /* straight down */
    cr_expect_eq(pvr_camera_orbit(&c, lo, hi, 0, 0, 0, 60, 0, 64, 64), PVR_EINVAL);
}

Test(image, over_is_front_to_back_and_associative)
{
    pvr_image *a, *b, *c, *ab, *bc;
    pvr_rect full = {0, 0, 2, 1};
    float va[8] = {0.2f, 0.1f, 0.0f, 0.3f, 0, 0, 0, 0}, vb[8] = {0.1f, 0.4f, 0.2f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f};
    float vc[8] = {0.6f, 0.0f, 0.3f, 0.9f, 0.2f, 0.2f, 0.2f, 0.25f};
    pvr_image_create(2, 1, &a); pvr_image_create(2, 1, &b); pvr_image_create(2, 1, &c);
    pvr_image_create(2, 1, &ab); pvr_image_create(2, 1, &bc);
    memcpy(pvr_image_pixels(a), va, sizeof va); pvr_image_set_active(a, full);
    memcpy(pvr_image_pixels(b), vb, sizeof vb); pvr_image_set_active(b, full);
    memcpy(pvr_image_pixels(c), vc, sizeof vc); pvr_image_set_active(c, full);
    /* (a over b) over c  vs  a over (b over c) */
    memcpy(pvr_image_pixels(ab), vb, sizeof vb); pvr_image_set_active(ab, full);
    pvr_image_over(ab, a);
    pvr_image_over(c, ab);
    memcpy(pvr_image_pixels(bc), vc, sizeof vc); pvr_image_set_active(bc, full);
    pvr_image_over(bc, b);
    pvr_image_over(bc, a);
    cr_expect(pvr_image_max_abs_diff(c, bc) < 1e-6);
    /* pixel 0 by hand: a over b = 0.2 + 0.7 * 0.1 */
    cr_expect(fabs(pvr_image_cpixels(ab)[0] - (0.2f + 0.7f * 0.1f)) < 1e-7);
    pvr_image_destroy(a); pvr_image_destroy(b); pvr_image_destroy(c);
    pvr_image_destroy(ab); pvr_image_destroy(bc);
    pvr_image_destroy(NULL);
}
