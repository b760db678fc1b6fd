/*
 * test_api_err.c - the orbit camera about a chosen up axis (against look-at
 * cameras computed here by hand, and the classic -z orbit unchanged), and
 * the pvr_err detail of the camera, TF and image calls: each refusal says
 * what was wrong, the old entry points keep their codes.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "pvr/pvr.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* Expects status want and a message holding needle. */
#define EXPECT_ERR(call, want, needle)                                                                       \
    do {                                                                                                     \
        pvr_err e_;                                                                                          \
        pvr_status s_;                                                                                       \
        memset(&e_, 0, sizeof e_);                                                                           \
        s_ = (call(&e_));                                                                                    \
        cr_expect_eq(s_, want, "%s gave %s, want %s", #call, pvr_status_name(s_), pvr_status_name(want));   \
        cr_expect(strstr(e_.msg, needle) != NULL, "%s: message '%s' should hold '%s'", #call, e_.msg, needle); \
    } while (0)

/* ---------------------------------------------------------------- orbit */

static const double box_lo[3] = {-1.5, 2.0, 0.5}, box_hi[3] = {4.5, 5.0, 9.5};

static void expect_same_camera(const pvr_camera *a, const pvr_camera *b, double tol, const char *what)
{
    int k;
    for (k = 0; k < 3; k++) {
        cr_expect(fabs(a->eye[k] - b->eye[k]) <= tol, "%s: eye[%d] %.17g vs %.17g", what, k, a->eye[k], b->eye[k]);
        cr_expect(fabs(a->fwd[k] - b->fwd[k]) <= tol, "%s: fwd[%d] %.17g vs %.17g", what, k, a->fwd[k], b->fwd[k]);
        cr_expect(fabs(a->right[k] - b->right[k]) <= tol, "%s: right[%d] %.17g vs %.17g", what, k, a->right[k],
                  b->right[k]);
        cr_expect(fabs(a->upv[k] - b->upv[k]) <= tol, "%s: upv[%d] %.17g vs %.17g", what, k, a->upv[k], b->upv[k]);
    }
    cr_expect(fabs(a->half_w - b->half_w) <= tol && fabs(a->half_h - b->half_h) <= tol, "%s: half extents", what);
}

/* The documented orbit about +y, written out: the eye at distance
 * r / sin(fov/2) / zoom (fov the narrower angle) from the box centre, in
 * direction cos(el) (cos(az) z + sin(az) x) + sin(el) y, looking at the
 * centre with +y up. */
static pvr_status hand_orbit_y(pvr_camera *cam, double az, double el, double zoom, double fov, int ortho, int w,
                               int h)
{
    double ctr[3], eye[3], r = 0, half = fov * M_PI / 360.0, d, a = az * M_PI / 180.0, e = el * M_PI / 180.0;
    const double up[3] = {0, 1, 0};
    int k;
    for (k = 0; k < 3; k++) {
        ctr[k] = 0.5 * (box_lo[k] + box_hi[k]);
        r += 0.25 * (box_hi[k] - box_lo[k]) * (box_hi[k] - box_lo[k]);
    }
    r = sqrt(r);
    if (w < h) half = atan(tan(half) * w / h);
    d = r / sin(half) / zoom;
    eye[0] = ctr[0] + d * cos(e) * sin(a);
    eye[1] = ctr[1] + d * sin(e);
    eye[2] = ctr[2] + d * cos(e) * cos(a);
    if (fabs(cos(e)) < 1e-9) { /* straight along the axis: +z (azimuth 0) is up on screen */
        const double z[3] = {0, 0, 1};
        return pvr_camera_lookat(cam, eye, ctr, z, fov, ortho, w, h);
    }
    return pvr_camera_lookat(cam, eye, ctr, up, fov, ortho, w, h);
}

/* pvr_camera_orbit as it always was (before orbit_up existed), the same
 * arithmetic: eye direction (cos el sin az, cos el cos az, -sin el), up
 * -z, or +y looking straight down the axis. */
static pvr_status hand_orbit_classic(pvr_camera *cam, const double lo[3], const double hi[3], double az, double el,
                                     double zoom, double fov, int ortho, int w, int h)
{
    double ctr[3], eye[3], up[3] = {0, 0, -1}, r = 0, d, dir[3], half;
    int k;
    for (k = 0; k < 3; k++) {
        ctr[k] = 0.5 * (lo[k] + hi[k]);
        r += 0.25 * (hi[k] - lo[k]) * (hi[k] - lo[k]);
    }
    r = sqrt(r);
    half = fov * M_PI / 360.0;
    if ((double)w / (double)h < 1) half = atan(tan(half) * ((double)w / (double)h));
    d = r / sin(half) / zoom;
    az *= M_PI / 180.0;
    el *= M_PI / 180.0;
    dir[0] = cos(el) * sin(az);
    dir[1] = cos(el) * cos(az);
    dir[2] = -sin(el);
    for (k = 0; k < 3; k++) eye[k] = ctr[k] + d * dir[k];
    if (fabs(cos(el)) < 1e-9) {
        up[0] = 0;
        up[1] = 1;
        up[2] = 0;
    }
    return pvr_camera_lookat(cam, eye, ctr, up, fov, ortho, w, h);
}

static double f_blob(double x, double y, double z)
{
    /* no symmetry: an off-centre blob and a ramp */
    double dx = x - 9, dy = y - 5, dz = z - 12;
    return 100.0 * exp(-(dx * dx + dy * dy + dz * dz) / 18.0) + 2.0 * x + 0.5 * y * y - z;
}

static pvr_volume *blob_volume(void)
{
    const int dims[3] = {17, 12, 20};
    const double sp[3] = {6.0 / 16, 3.0 / 11, 9.0 / 19}, org[3] = {box_lo[0], box_lo[1], box_lo[2]};
    pvr_volume *v;
    pvr_err e;
    int i, j, k;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, sp, org, &v, &e), PVR_OK, "%s", e.msg);
    for (k = 0; k < dims[2]; k++)
        for (j = 0; j < dims[1]; j++)
            for (i = 0; i < dims[0]; i++)
                ((float *)pvr_volume_data(v))[i + dims[0] * (j + dims[1] * k)] = (float)f_blob(i, j, k);
    pvr_volume_touch(v);
    return v;
}

static pvr_image *render(const pvr_volume *v, const pvr_camera *cam)
{
    int d[3], lo[3] = {0, 0, 0}, hi[3];
    pvr_brick *b;
    pvr_tf *tf;
    pvr_image *img;
    pvr_render_params rp;
    pvr_err e;
    pvr_volume_dims(v, d);
    hi[0] = d[0] - 1;
    hi[1] = d[1] - 1;
    hi[2] = d[2] - 1;
    cr_assert_eq(pvr_brick_create(v, lo, hi, NULL, &b, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    cr_assert_eq(pvr_image_create(cam->width, cam->height, &img), PVR_OK);
    pvr_render_params_default(&rp);
    rp.ert = 1;
    cr_assert_eq(pvr_render_brick(b, tf, cam, &rp, img, NULL, &e), PVR_OK, "%s", e.msg);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    return img;
}

Test(camera_up, orbit_about_y_is_the_hand_made_lookat)
{
    static const double views[][5] = {/* az, el, zoom, ortho, w/h */
                                      {0, 0, 1, 0, 1},   {30, 20, 1, 0, 1},   {90, -40, 1.5, 1, 0},
                                      {200, 60, 1, 0, 0}, {-75, 10, 2, 1, 1}, {135, -85, 1, 0, 1},
                                      {40, 90, 1, 0, 1},  {0, -90, 1, 1, 0}};
    const double up[3] = {0, 1, 0};
    pvr_volume *v = blob_volume();
    size_t i;
    for (i = 0; i < sizeof views / sizeof views[0]; i++) {
        pvr_camera a, b, z;
        pvr_image *ia, *ib, *iz;
        pvr_err e;
        int w = views[i][4] > 0 ? 48 : 40, h = views[i][4] > 0 ? 40 : 52;
        char what[64];
        double d;
        snprintf(what, sizeof what, "az %g el %g", views[i][0], views[i][1]);
        cr_assert_eq(pvr_camera_orbit_up(&a, box_lo, box_hi, views[i][0], views[i][1], views[i][2], 30,
                                         (int)views[i][3], w, h, up, &e),
                     PVR_OK, "%s: %s", what, e.msg);
        cr_assert_eq(hand_orbit_y(&b, views[i][0], views[i][1], views[i][2], 30, (int)views[i][3], w, h), PVR_OK);
        expect_same_camera(&a, &b, 1e-12, what);
        ia = render(v, &a);
        ib = render(v, &b);
        d = pvr_image_max_abs_diff(ia, ib);
        cr_expect(d <= 1e-6, "%s: orbit about +y and the hand-made look-at differ by %g", what, d);
        /* and it is a different view than the classic -z orbit */
        cr_assert_eq(pvr_camera_orbit(&z, box_lo, box_hi, views[i][0], views[i][1], views[i][2], 30,
                                      (int)views[i][3], w, h),
                     PVR_OK);
        iz = render(v, &z);
        cr_expect(pvr_image_max_abs_diff(ia, iz) > 1e-3, "%s: the +y orbit rendered the -z orbit's image", what);
        pvr_image_destroy(ia);
        pvr_image_destroy(ib);
        pvr_image_destroy(iz);
    }
    pvr_volume_destroy(v);
}

/* pvr_camera_orbit is what it always was, and orbit_up about -z is the
 * same, bit for bit, poles included; a scaled up vector is the same axis. */
Test(camera_up, classic_orbit_is_orbit_about_minus_z)
{
    static const double az[] = {0, 30, 90, -120, 359};
    static const double el[] = {0, 20, -45, 90, -90};
    const double mz[3] = {0, 0, -1}, mz5[3] = {0, 0, -5};
    size_t i, j;
    for (i = 0; i < sizeof az / sizeof az[0]; i++)
        for (j = 0; j < sizeof el / sizeof el[0]; j++) {
            pvr_camera a, b, c, h;
            char what[64];
            snprintf(what, sizeof what, "az %g el %g", az[i], el[j]);
            cr_assert_eq(hand_orbit_classic(&h, box_lo, box_hi, az[i], el[j], 1.3, 35, 0, 64, 48), PVR_OK, "%s", what);
            cr_assert_eq(pvr_camera_orbit(&a, box_lo, box_hi, az[i], el[j], 1.3, 35, 0, 64, 48), PVR_OK, "%s", what);
            cr_assert_eq(pvr_camera_orbit_up(&b, box_lo, box_hi, az[i], el[j], 1.3, 35, 0, 64, 48, mz, NULL), PVR_OK);
            cr_expect(memcmp(&a, &h, sizeof a) == 0, "%s: pvr_camera_orbit changed", what);
            cr_expect(memcmp(&b, &h, sizeof b) == 0, "%s: orbit_up(-z) is not the classic orbit", what);
            cr_assert_eq(pvr_camera_orbit_up(&c, box_lo, box_hi, az[i], el[j], 1.3, 35, 0, 64, 48, mz5, NULL), PVR_OK);
            expect_same_camera(&a, &c, 1e-12, what);
        }
}

/* Elevation tilts toward up and azimuth turns about it, for an oblique up. */
Test(camera_up, oblique_up_axis)
{
    const double up[3] = {1, 2, -2}; /* |up| = 3 */
    double ctr[3], h0 = 0, prev[3] = {0, 0, 0};
    int k, a;
    for (k = 0; k < 3; k++) ctr[k] = 0.5 * (box_lo[k] + box_hi[k]);
    for (a = 0; a < 360; a += 45) {
        pvr_camera c;
        double hgt = 0, dist = 0;
        cr_assert_eq(pvr_camera_orbit_up(&c, box_lo, box_hi, a, 25, 1, 30, 0, 32, 32, up, NULL), PVR_OK);
        for (k = 0; k < 3; k++) {
            hgt += (c.eye[k] - ctr[k]) * up[k] / 3;
            dist += (c.eye[k] - ctr[k]) * (c.eye[k] - ctr[k]);
        }
        dist = sqrt(dist);
        /* the eye's height along up is dist * sin(25 deg) at every azimuth */
        cr_expect(fabs(hgt - dist * sin(25 * M_PI / 180)) < 1e-9 * dist, "az %d: height %g", a, hgt);
        if (a == 0) h0 = hgt;
        cr_expect(fabs(hgt - h0) < 1e-9 * dist, "az %d: the azimuth changed the height", a);
        if (a > 0) cr_expect(fabs(c.eye[0] - prev[0]) + fabs(c.eye[1] - prev[1]) + fabs(c.eye[2] - prev[2]) > 1e-3);
        /* the screen's up leans toward the axis */
        cr_expect(c.upv[0] * up[0] + c.upv[1] * up[1] + c.upv[2] * up[2] > 0, "az %d: upside down", a);
        memcpy(prev, c.eye, sizeof prev);
    }
}

/* ------------------------------------------------------- camera errors */

static const double E0[3] = {0, 0, 5}, F0[3] = {0, 0, 0}, U0[3] = {0, 1, 0};

static pvr_camera cam;

static pvr_status look_same(pvr_err *e) { return pvr_camera_lookat_err(&cam, E0, E0, U0, 30, 0, 8, 8, e); }
static pvr_status look_parallel(pvr_err *e)
{
    const double up[3] = {0, 0, 2};
    return pvr_camera_lookat_err(&cam, E0, F0, up, 30, 0, 8, 8, e);
}
static pvr_status look_zero_up(pvr_err *e)
{
    const double up[3] = {0, 0, 0};
    return pvr_camera_lookat_err(&cam, E0, F0, up, 30, 0, 8, 8, e);
}
static pvr_status look_fov(pvr_err *e) { return pvr_camera_lookat_err(&cam, E0, F0, U0, 200, 0, 8, 8, e); }
static pvr_status look_fov0(pvr_err *e) { return pvr_camera_lookat_err(&cam, E0, F0, U0, 0, 0, 8, 8, e); }
static pvr_status look_size(pvr_err *e) { return pvr_camera_lookat_err(&cam, E0, F0, U0, 30, 0, 0, 5, e); }
static pvr_status look_big(pvr_err *e) { return pvr_camera_lookat_err(&cam, E0, F0, U0, 30, 0, 70000, 5, e); }
static pvr_status look_nan(pvr_err *e)
{
    const double eye[3] = {0, NAN, 5};
    return pvr_camera_lookat_err(&cam, eye, F0, U0, 30, 0, 8, 8, e);
}
static pvr_status look_null(pvr_err *e) { return pvr_camera_lookat_err(&cam, E0, NULL, U0, 30, 0, 8, 8, e); }

Test(camera_err, lookat_says_what_is_wrong)
{
    EXPECT_ERR(look_same, PVR_EINVAL, "eye equals focus");
    EXPECT_ERR(look_parallel, PVR_EINVAL, "is parallel to the view direction");
    EXPECT_ERR(look_zero_up, PVR_EINVAL, "up is the zero vector");
    EXPECT_ERR(look_fov, PVR_EINVAL, "fov 200 out of (0, 180)");
    EXPECT_ERR(look_fov0, PVR_EINVAL, "fov 0 out of (0, 180)");
    EXPECT_ERR(look_size, PVR_EINVAL, "image 0x5: sides must be 1..65536");
    EXPECT_ERR(look_big, PVR_EINVAL, "image 70000x5: sides must be 1..65536");
    EXPECT_ERR(look_nan, PVR_EINVAL, "is not finite");
    EXPECT_ERR(look_null, PVR_EINVAL, "NULL focus");
}

/* The old forms: the same codes, nothing else; success leaves err alone. */
Test(camera_err, old_forms_keep_their_codes_and_success_leaves_err)
{
    const double up[3] = {0, 0, 2};
    pvr_err e;
    cr_expect_eq(pvr_camera_lookat(&cam, E0, E0, U0, 30, 0, 8, 8), PVR_EINVAL);
    cr_expect_eq(pvr_camera_lookat(&cam, E0, F0, up, 30, 0, 8, 8), PVR_EINVAL);
    cr_expect_eq(pvr_camera_lookat(&cam, E0, F0, U0, 200, 0, 8, 8), PVR_EINVAL);
    cr_expect_eq(pvr_camera_orbit(&cam, box_lo, box_hi, 0, 0, 0, 30, 0, 8, 8), PVR_EINVAL);
    strcpy(e.msg, "untouched");
    cr_expect_eq(pvr_camera_lookat_err(&cam, E0, F0, U0, 30, 0, 8, 8, &e), PVR_OK);
    cr_expect_str_eq(e.msg, "untouched");
    cr_expect_eq(pvr_camera_orbit_up(&cam, box_lo, box_hi, 10, 10, 1, 30, 0, 8, 8, U0, &e), PVR_OK);
    cr_expect_str_eq(e.msg, "untouched");
    cam.fov_deg = 180;
    cr_expect_eq(pvr_camera_update(&cam), PVR_EINVAL);
    cr_expect_eq(pvr_camera_update_err(&cam, &e), PVR_EINVAL);
    cr_expect(strstr(e.msg, "fov 180 out of (0, 180)"), "update: '%s'", e.msg);
    cr_expect_eq(pvr_camera_update_err(NULL, &e), PVR_EINVAL);
    cr_expect(strstr(e.msg, "NULL camera"), "'%s'", e.msg);
}

static pvr_status orbit_zoom(pvr_err *e) { return pvr_camera_orbit_up(&cam, box_lo, box_hi, 0, 0, 0, 30, 0, 8, 8, U0, e); }
static pvr_status orbit_zero_up(pvr_err *e)
{
    const double up[3] = {0, 0, 0};
    return pvr_camera_orbit_up(&cam, box_lo, box_hi, 0, 0, 1, 30, 0, 8, 8, up, e);
}
static pvr_status orbit_inf_up(pvr_err *e)
{
    const double up[3] = {0, INFINITY, 0};
    return pvr_camera_orbit_up(&cam, box_lo, box_hi, 0, 0, 1, 30, 0, 8, 8, up, e);
}
static pvr_status orbit_box(pvr_err *e) { return pvr_camera_orbit_up(&cam, box_lo, box_lo, 0, 0, 1, 30, 0, 8, 8, U0, e); }
static pvr_status orbit_fov(pvr_err *e) { return pvr_camera_orbit_up(&cam, box_lo, box_hi, 0, 0, 1, 180, 0, 8, 8, U0, e); }
static pvr_status orbit_size(pvr_err *e) { return pvr_camera_orbit_up(&cam, box_lo, box_hi, 0, 0, 1, 30, 0, 0, 5, U0, e); }
static pvr_status orbit_az(pvr_err *e) { return pvr_camera_orbit_up(&cam, box_lo, box_hi, NAN, 0, 1, 30, 0, 8, 8, U0, e); }
static pvr_status orbit_el(pvr_err *e) { return pvr_camera_orbit_up(&cam, box_lo, box_hi, 0, INFINITY, 1, 30, 0, 8, 8, U0, e); }

Test(camera_err, orbit_says_what_is_wrong)
{
    EXPECT_ERR(orbit_zoom, PVR_EINVAL, "zoom 0 must be finite and > 0");
    EXPECT_ERR(orbit_zero_up, PVR_EINVAL, "up is the zero vector");
    EXPECT_ERR(orbit_inf_up, PVR_EINVAL, "up (0, inf, 0) is not finite");
    EXPECT_ERR(orbit_box, PVR_EINVAL, "is empty");
    EXPECT_ERR(orbit_fov, PVR_EINVAL, "fov 180 out of (0, 180)");
    EXPECT_ERR(orbit_size, PVR_EINVAL, "image 0x5: sides must be 1..65536");
    EXPECT_ERR(orbit_az, PVR_EINVAL, "azimuth");
    EXPECT_ERR(orbit_el, PVR_EINVAL, "elevation inf is not finite");
}

/* ----------------------------------------------------------- TF errors */

static pvr_tf *g_tf;

static pvr_status tf_rgb_g(pvr_err *e) { return pvr_tf_add_rgb_err(g_tf, 0.5, 0.1, 1.2, 0.3, e); }
static pvr_status tf_rgb_x(pvr_err *e) { return pvr_tf_add_rgb_err(g_tf, NAN, 0.1, 0.2, 0.3, e); }
static pvr_status tf_alpha_a(pvr_err *e) { return pvr_tf_add_alpha_err(g_tf, 0.25, -1, e); }
static pvr_status tf_null(pvr_err *e) { return pvr_tf_add_alpha_err(NULL, 0.25, 0.5, e); }
static pvr_status tf_bulk_rgb(pvr_err *e)
{
    const double pts[] = {0, 0, 0, 0, 0.5, 0.2, 0.3, 7, 1, 1, 1, 1};
    int bad = -2;
    pvr_status s = pvr_tf_add_rgb_points_err(g_tf, pts, 3, &bad, e);
    cr_expect_eq(bad, 1, "bad index %d", bad);
    return s;
}
static pvr_status tf_bulk_alpha(pvr_err *e)
{
    const double pts[] = {0, 0, 0.3, 0.5, INFINITY, 1};
    return pvr_tf_add_alpha_points_err(g_tf, pts, 3, NULL, e);
}
static pvr_status tf_bulk_neg(pvr_err *e) { return pvr_tf_add_alpha_points_err(g_tf, NULL, -3, NULL, e); }
static pvr_status tf_preset_bad(pvr_err *e)
{
    pvr_tf *t = NULL;
    return pvr_tf_preset_err("glowing", &t, e);
}

Test(tf_err, each_refusal_names_the_point_and_the_value)
{
    cr_assert_eq(pvr_tf_create(1, &g_tf), PVR_OK);
    EXPECT_ERR(tf_rgb_g, PVR_EINVAL, "colour point at x 0.5: g 1.2 out of [0, 1]");
    EXPECT_ERR(tf_rgb_x, PVR_EINVAL, "x nan is not finite");
    EXPECT_ERR(tf_alpha_a, PVR_EINVAL, "opacity point at x 0.25: a -1 out of [0, 1]");
    EXPECT_ERR(tf_null, PVR_EINVAL, "NULL transfer function");
    EXPECT_ERR(tf_bulk_rgb, PVR_EINVAL, "colour point 1 at x 0.5: b 7 out of [0, 1]");
    EXPECT_ERR(tf_bulk_alpha, PVR_EINVAL, "opacity point 2: x inf is not finite");
    EXPECT_ERR(tf_bulk_neg, PVR_EINVAL, "count is negative");
    EXPECT_ERR(tf_preset_bad, PVR_EINVAL, "no preset 'glowing' (have opaque, transparent, ct-skin");
    cr_expect_eq(pvr_tf_rgb_count(g_tf), 0, "a refused point was added");
    cr_expect_eq(pvr_tf_alpha_count(g_tf), 0, "a refused point was added");
    /* the old forms: same codes */
    cr_expect_eq(pvr_tf_add_rgb(g_tf, 0.5, 0.1, 1.2, 0.3), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_alpha(g_tf, 0.5, 2), PVR_EINVAL);
    cr_expect_eq(pvr_tf_preset("glowing", &(pvr_tf *){NULL}), PVR_EINVAL);
    pvr_tf_destroy(g_tf);
    g_tf = NULL;
}

static pvr_status tf_full_one(pvr_err *e) { return pvr_tf_add_alpha_err(g_tf, 2.0, 0.5, e); }
static pvr_status tf_full_bulk(pvr_err *e)
{
    const double pts[] = {0, 0, 1, 1};
    return pvr_tf_add_alpha_points_err(g_tf, pts, 2, NULL, e);
}

Test(tf_err, a_full_curve_names_the_limit)
{
    static double pts[2 * PVR_TF_MAX_POINTS];
    int i;
    for (i = 0; i < PVR_TF_MAX_POINTS; i++) {
        pts[2 * i] = i;
        pts[2 * i + 1] = 0.5;
    }
    cr_assert_eq(pvr_tf_create(0, &g_tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha_points_err(g_tf, pts, PVR_TF_MAX_POINTS - 1, NULL, NULL), PVR_OK);
    EXPECT_ERR(tf_full_bulk, PVR_ERANGE, "2 more opacity points would exceed PVR_TF_MAX_POINTS (65536; the curve holds 65535)");
    cr_assert_eq(pvr_tf_add_alpha_err(g_tf, 1e9, 0.5, NULL), PVR_OK);
    EXPECT_ERR(tf_full_one, PVR_ERANGE, "1 more opacity points would exceed PVR_TF_MAX_POINTS (65536; the curve holds 65536)");
    pvr_tf_destroy(g_tf);
    g_tf = NULL;
}

/* -------------------------------------------------------- image errors */

static pvr_status img_0x5(pvr_err *e)
{
    pvr_image *img = (pvr_image *)(uintptr_t)1;
    pvr_status s = pvr_image_create_err(0, 5, &img, e);
    cr_expect(img == NULL, "out not cleared");
    return s;
}
static pvr_status img_wide(pvr_err *e)
{
    pvr_image *img = NULL;
    return pvr_image_create_err(65537, 2, &img, e);
}
static pvr_status img_noout(pvr_err *e) { return pvr_image_create_err(4, 4, NULL, e); }
static pvr_image *g_a, *g_b;
static pvr_status img_over(pvr_err *e) { return pvr_image_over_err(g_a, g_b, e); }

Test(image_err, create_and_over_say_what_is_wrong)
{
    pvr_err e;
    EXPECT_ERR(img_0x5, PVR_EINVAL, "image 0x5: sides must be 1..65536");
    EXPECT_ERR(img_wide, PVR_EINVAL, "image 65537x2: sides must be 1..65536");
    EXPECT_ERR(img_noout, PVR_EINVAL, "no output pointer");
    cr_assert_eq(pvr_image_create(8, 8, &g_a), PVR_OK);
    cr_assert_eq(pvr_image_create(4, 4, &g_b), PVR_OK);
    EXPECT_ERR(img_over, PVR_EINVAL, "sizes differ (front 4x4, back 8x8)");
    cr_expect_eq(pvr_image_over(g_a, g_b), PVR_EINVAL);
    pvr_image_destroy(g_b);
    cr_expect_eq(pvr_image_create(0, 5, &g_b), PVR_EINVAL);
    cr_expect(g_b == NULL);
    strcpy(e.msg, "untouched");
    cr_expect_eq(pvr_image_create_err(3, 2, &g_b, &e), PVR_OK);
    cr_expect_str_eq(e.msg, "untouched");
    pvr_image_destroy(g_a);
    pvr_image_destroy(g_b);
}
