/*
 * test_render.c - the local ray caster against analytic truth and against
 * itself cut into bricks.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

static pvr_volume *make_volume(pvr_voxel_type ty, int nx, int ny, int nz, const double sp[3],
                               double (*f)(double, double, double))
{
    int dims[3] = {nx, ny, nz}, i, j, k;
    pvr_volume *v;
    pvr_err e;
    cr_assert_eq(pvr_volume_create(ty, dims, sp, NULL, &v, &e), PVR_OK);
    for (k = 0; k < nz; k++)
        for (j = 0; j < ny; j++)
            for (i = 0; i < nx; i++) {
                size_t idx = (size_t)i + (size_t)nx * ((size_t)j + (size_t)ny * (size_t)k);
                double x = f(i, j, k);
                if (ty == PVR_FLOAT32) ((float *)pvr_volume_data(v))[idx] = (float)x;
                else ((int16_t *)pvr_volume_data(v))[idx] = (int16_t)x;
            }
    pvr_volume_touch(v);
    return v;
}

static double f_const(double x, double y, double z) { (void)x; (void)y; (void)z; return 5.0; }
static double f_lin(double x, double y, double z) { return 3.0 + 2.0 * x - 1.0 * y + 0.5 * z; }

static pvr_brick *whole(const pvr_volume *v)
{
    int d[3], lo[3] = {0, 0, 0}, hi[3];
    pvr_brick *b;
    pvr_err e;
    pvr_volume_dims(v, d);
    hi[0] = d[0] - 1; hi[1] = d[1] - 1; hi[2] = d[2] - 1;
    cr_assert_eq(pvr_brick_create(v, lo, hi, NULL, &b, &e), PVR_OK, "%s", e.msg);
    return b;
}

/* A constant-density slab seen along z: transmittance must be exp(-sigma L)
 * for every step size, sigma = -ln(1 - a) per reference step (1 voxel). */
Test(render, slab_transmittance_matches_beer_lambert)
{
    const double sp[3] = {1, 1, 1}, rates[] = {10, 4, 2, 1, 0.5}, alphas[] = {0.002, 0.01, 0.05};
    const double L = 100.0;
    pvr_volume *v = make_volume(PVR_FLOAT32, 4, 4, 101, sp, f_const);
    pvr_brick *b = whole(v);
    pvr_image *img;
    pvr_camera cam;
    double eye[3] = {1.5, 1.5, -10}, focus[3] = {1.5, 1.5, 50}, up[3] = {0, 1, 0};
    size_t ia, ir;
    cr_assert_eq(pvr_camera_lookat(&cam, eye, focus, up, 10, 1, 1, 1), PVR_OK);
    cr_assert_eq(pvr_image_create(1, 1, &img), PVR_OK);
    for (ia = 0; ia < sizeof alphas / sizeof alphas[0]; ia++)
        for (ir = 0; ir < sizeof rates / sizeof rates[0]; ir++) {
            pvr_tf *tf;
            pvr_render_params rp;
            pvr_err e;
            double T, want;
            cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
            pvr_tf_add_alpha(tf, 0, alphas[ia]);
            pvr_tf_add_rgb(tf, 0, 1, 1, 1);
            pvr_render_params_default(&rp);
            rp.shading = PVR_SHADE_NONE;
            rp.ert = 1;
            rp.rate = rates[ir];
            cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e), PVR_OK, "%s", e.msg);
            T = 1.0 - pvr_image_cpixels(img)[3];
            want = exp(log1p(-alphas[ia]) * L);
            cr_expect(fabs(T - want) <= 1e-4, "alpha %g rate %g: T = %.7f, exp(-sigma L) = %.7f", alphas[ia],
                      rates[ir], T, want);
            /* white emission: colour equals opacity */
            cr_expect(fabs(pvr_image_cpixels(img)[0] - pvr_image_cpixels(img)[3]) < 1e-6);
            pvr_tf_destroy(tf);
        }
    pvr_image_destroy(img);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

Test(render, opacity_correction_is_accurate_and_bounded)
{
    const double as[] = {0, 1e-12, 1e-6, 0.01, 0.5, 0.999999, 1};
    const double rs[] = {1e-6, 1e-3, 0.1, 1, 2, 100};
    size_t i, j;
    for (i = 0; i < sizeof as / sizeof as[0]; i++)
        for (j = 0; j < sizeof rs / sizeof rs[0]; j++) {
            long double want = -expm1l((long double)rs[j] * log1pl(-(long double)as[i]));
            double got = pvr_opacity_correct(as[i], rs[j]);
            cr_expect(isfinite(got) && got >= 0 && got <= 1);
            if (want > 0) cr_expect(fabsl((got - want) / want) <= 1e-6L, "a %g r %g: %g vs %Lg", as[i], rs[j], got, want);
            else cr_expect(got == 0);
        }
}

/* Trilinear interpolation of a linear field is exact, and so is the
 * interpolated central-difference gradient (one-sided at the faces). */
Test(render, trilinear_and_gradient_exact_on_linear_field)
{
    const double sp[3] = {0.5, 1.0, 2.0};
    pvr_volume *v = make_volume(PVR_FLOAT32, 9, 7, 8, sp, f_lin);
    pvr_brick *b = whole(v);
    int n;
    srand(7);
    for (n = 0; n < 2000; n++) {
        double p[3], val, g[3];
        p[0] = 8.0 * rand() / RAND_MAX;
        p[1] = 6.0 * rand() / RAND_MAX;
        p[2] = 7.0 * rand() / RAND_MAX;
        if (n == 0) { p[0] = 8; p[1] = 6; p[2] = 7; } /* the far corner is sampled too */
        cr_assert_eq(pvr_brick_sample(b, p, &val, g), PVR_OK);
        cr_expect(fabs(val - f_lin(p[0], p[1], p[2])) <= 1e-5 * 30, "value at %g %g %g", p[0], p[1], p[2]);
        cr_expect(fabs(g[0] - 2.0 / sp[0]) <= 1e-4, "gx %g", g[0]);
        cr_expect(fabs(g[1] + 1.0 / sp[1]) <= 1e-4, "gy %g", g[1]);
        cr_expect(fabs(g[2] - 0.5 / sp[2]) <= 1e-4, "gz %g", g[2]);
    }
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

Test(render, sample_outside_owned_box_is_refused)
{
    const double sp[3] = {1, 1, 1};
    pvr_volume *v = make_volume(PVR_FLOAT32, 5, 5, 5, sp, f_lin);
    int lo[3] = {0, 0, 0}, hi[3] = {2, 4, 4};
    pvr_brick *b;
    double val, p[3] = {2.0, 1, 1};
    pvr_err e;
    cr_assert_eq(pvr_brick_create(v, lo, hi, NULL, &b, &e), PVR_OK);
    cr_expect_eq(pvr_brick_sample(b, p, &val, NULL), PVR_ERANGE); /* x = 2 belongs to the next brick */
    p[0] = 1.999;
    cr_expect_eq(pvr_brick_sample(b, p, &val, NULL), PVR_OK);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* --- footprints ----------------------------------------------------------- */

static int ray_hits_box(const double o[3], const double d[3], const double lo[3], const double hi[3])
{
    double t0 = 0, t1 = INFINITY;
    int a;
    for (a = 0; a < 3; a++) {
        if (d[a] == 0) {
            if (o[a] < lo[a] || o[a] > hi[a]) return 0;
        } else {
            double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
            if (ta > tb) { double t = ta; ta = tb; tb = t; }
            if (ta > t0) t0 = ta;
            if (tb < t1) t1 = tb;
        }
    }
    return t0 <= t1;
}

Test(render, footprint_holds_every_pixel_whose_ray_hits_the_brick)
{
    const double sp[3] = {1, 1.5, 0.75};
    pvr_volume *v = make_volume(PVR_FLOAT32, 20, 16, 24, sp, f_lin);
    int lo[3] = {5, 0, 8}, hi[3] = {12, 9, 23};
    pvr_brick *b;
    pvr_err e;
    double vlo[3], vhi[3], blo[3], bhi[3];
    const double views[][4] = {{0, 0, 1, 0}, {37, 20, 1, 0}, {120, -40, 2.5, 0}, {200, 60, 1, 1}, {10, 5, 6, 0}};
    size_t iv;
    cr_assert_eq(pvr_brick_create(v, lo, hi, NULL, &b, &e), PVR_OK);
    pvr_brick_volume_box(b, vlo, vhi);
    pvr_brick_world_box(b, blo, bhi);
    for (iv = 0; iv < sizeof views / sizeof views[0]; iv++) {
        pvr_camera cam;
        pvr_rect fp;
        int x, y, hits = 0;
        cr_assert_eq(pvr_camera_orbit(&cam, vlo, vhi, views[iv][0], views[iv][1], views[iv][2], 30, (int)views[iv][3],
                                      96, 80), PVR_OK);
        fp = pvr_brick_footprint(b, &cam);
        for (y = 0; y < cam.height; y++)
            for (x = 0; x < cam.width; x++) {
                int sx, sy;
                for (sy = 0; sy < 3; sy++)
                    for (sx = 0; sx < 3; sx++) {
                        double o[3], d[3];
                        pvr_camera_ray(&cam, x + (sx + 0.5) / 3, y + (sy + 0.5) / 3, o, d);
                        if (!ray_hits_box(o, d, blo, bhi)) continue;
                        hits++;
                        cr_expect(x >= fp.x0 && x < fp.x1 && y >= fp.y0 && y < fp.y1,
                                  "view %zu: pixel %d,%d hits the brick but lies outside [%d,%d)x[%d,%d)", iv, x, y,
                                  fp.x0, fp.x1, fp.y0, fp.y1);
                    }
            }
        cr_expect(hits > 0, "view %zu: the brick should be visible", iv);
        /* and the rectangle is not the whole image for a far, small brick */
        if (iv == 0) cr_expect((fp.x1 - fp.x0) * (fp.y1 - fp.y0) < cam.width * cam.height);
    }
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* --- bricks composite to the whole ---------------------------------------- */

static double f_shells(double i, double j, double k)
{
    /* spherical shells centred off-centre so features cross every split */
    double x = (i - 13.3) / 12.0, y = (j - 11.1) / 12.0, z = (k - 14.2) / 12.0;
    return 100.0 * (0.5 + 0.5 * cos(2 * 3.14159265358979 * 2.5 * sqrt(x * x + y * y + z * z)));
}

static void render_split(pvr_shading sh, int ortho, int axis, int split, double az, double el, double zoom,
                         const char *tfname)
{
    const double sp[3] = {1.0, 0.9, 1.2};
    pvr_volume *v = make_volume(PVR_FLOAT32, 27, 25, 29, sp, f_shells);
    int d[3] = {27, 25, 29}, lo0[3] = {0, 0, 0}, hi0[3] = {26, 24, 28}, lo1[3], hi1[3], lo2[3], hi2[3];
    pvr_brick *b0, *b1, *b2;
    pvr_image *i0, *i1, *i2;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_err e;
    double vlo[3], vhi[3], diff, plane;
    int a;
    (void)d;
    memcpy(lo1, lo0, sizeof lo1); memcpy(hi1, hi0, sizeof hi1);
    memcpy(lo2, lo0, sizeof lo2); memcpy(hi2, hi0, sizeof hi2);
    hi1[axis] = split;
    lo2[axis] = split;
    cr_assert_eq(pvr_brick_create(v, lo0, hi0, NULL, &b0, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(v, lo1, hi1, NULL, &b1, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(v, lo2, hi2, NULL, &b2, &e), PVR_OK);
    cr_assert_eq(pvr_tf_preset(tfname, &tf), PVR_OK);
    pvr_brick_volume_box(b0, vlo, vhi);
    cr_assert_eq(pvr_camera_orbit(&cam, vlo, vhi, az, el, zoom, 30, ortho, 64, 56), PVR_OK);
    pvr_render_params_default(&rp);
    rp.shading = sh;
    rp.ert = 1;
    rp.rate = 1.7;
    pvr_image_create(64, 56, &i0);
    pvr_image_create(64, 56, &i1);
    pvr_image_create(64, 56, &i2);
    cr_assert_eq(pvr_render_brick(b0, tf, &cam, &rp, i0, NULL, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(b1, tf, &cam, &rp, i1, NULL, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(b2, tf, &cam, &rp, i2, NULL, &e), PVR_OK);
    /* visibility: the brick on the eye's side of the split plane is in front
     * (orthographic: the side the view direction comes from) */
    plane = vlo[axis] + split * sp[axis];
    a = ortho ? (cam.fwd[axis] > 0) : (cam.eye[axis] < plane);
    if (a) { /* b1 (low side) in front: back = b2, result = b1 over b2 */
        pvr_image_over(i2, i1);
        diff = pvr_image_max_abs_diff(i0, i2);
    } else {
        pvr_image_over(i1, i2);
        diff = pvr_image_max_abs_diff(i0, i1);
    }
    {
        const float *px = pvr_image_cpixels(i0);
        double amax = 0;
        int n;
        for (n = 0; n < 64 * 56; n++) if (px[4 * n + 3] > amax) amax = px[4 * n + 3];
        cr_assert(amax > 0.05, "the scene must show something (max alpha %g)", amax);
    }
    cr_expect(diff <= 1e-5, "%s %s axis %d split %d az %g el %g zoom %g: max abs diff %g",
              pvr_shading_name(sh), ortho ? "ortho" : "persp", axis, split, az, el, zoom, diff);
    pvr_image_destroy(i0); pvr_image_destroy(i1); pvr_image_destroy(i2);
    pvr_brick_destroy(b0); pvr_brick_destroy(b1); pvr_brick_destroy(b2);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}

Test(render, two_bricks_equal_one_none) {
    render_split(PVR_SHADE_NONE, 0, 0, 13, 30, 20, 1, "transparent");
    render_split(PVR_SHADE_NONE, 1, 1, 9, 100, -30, 1, "transparent");
}
Test(render, two_bricks_equal_one_gouraud) {
    render_split(PVR_SHADE_GOURAUD, 0, 2, 14, 70, 35, 1, "transparent");
    render_split(PVR_SHADE_GOURAUD, 1, 0, 5, 200, 10, 1, "opaque");
}
Test(render, two_bricks_equal_one_phong) {
    render_split(PVR_SHADE_PHONG, 0, 1, 12, 250, -15, 1, "opaque");
    render_split(PVR_SHADE_PHONG, 1, 2, 20, 15, 60, 1, "transparent");
}
Test(render, two_bricks_equal_one_axis_aligned_views) {
    /* rays parallel to the split plane and to faces */
    render_split(PVR_SHADE_PHONG, 1, 0, 13, 0, 0, 1, "transparent");
    render_split(PVR_SHADE_GOURAUD, 1, 2, 14, 90, 0, 1, "transparent");
    render_split(PVR_SHADE_NONE, 0, 1, 12, 0, 0, 1, "transparent");
}
Test(render, two_bricks_equal_one_eye_inside) {
    render_split(PVR_SHADE_PHONG, 0, 0, 13, 30, 20, 6, "transparent");
    render_split(PVR_SHADE_NONE, 0, 2, 14, 120, -20, 8, "transparent");
}

/* Early termination at threshold A stops a ray whose opacity reached A; what
 * it skips is attenuated by 1 - A, so no channel moves by more than 1 - A. */
Test(render, early_termination_within_threshold)
{
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_image *ref, *img;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_counters c0, c1;
    pvr_err e;
    double lo[3], hi[3], thr[] = {0.9, 0.95, 0.99};
    size_t i;
    cr_assert_eq(pvr_volume_builtin_head(&v, &e), PVR_OK);
    b = whole(v);
    cr_assert_eq(pvr_tf_preset("opaque", &tf), PVR_OK);
    pvr_brick_volume_box(b, lo, hi);
    pvr_camera_orbit(&cam, lo, hi, 20, 10, 1, 30, 0, 96, 96);
    pvr_render_params_default(&rp);
    pvr_image_create(96, 96, &ref);
    pvr_image_create(96, 96, &img);
    rp.ert = 1;
    memset(&c0, 0, sizeof c0);
    cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, ref, &c0, &e), PVR_OK);
    cr_expect_eq(c0.rays_terminated, 0);
    for (i = 0; i < 3; i++) {
        double d;
        rp.ert = thr[i];
        memset(&c1, 0, sizeof c1);
        cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, &c1, &e), PVR_OK);
        d = pvr_image_max_abs_diff(ref, img);
        cr_expect(d <= 1 - thr[i] + 1e-6, "ert %g: max diff %g", thr[i], d);
        cr_expect(c1.samples < c0.samples, "ert %g must save samples on the opaque head", thr[i]);
        cr_expect(c1.rays_terminated > 0);
    }
    pvr_image_destroy(ref);
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/*
 * The exact point of termination: a constant 32^3 volume, a TF of opacity
 * 1/2 per sample (rate 1: no correction) and pure blue colour, seen
 * orthographically along y with every ray crossing the whole depth. The
 * accumulated opacity after n samples is 1 - 2^-n, so with ert 0.9 every
 * ray stops after exactly 4 samples (0.875 < 0.9 <= 0.9375), whatever the
 * colour (a test on a colour channel would never stop: red stays 0), in
 * every shading mode, with and without pre-integration.
 */
Test(render, early_termination_exact_sample_count)
{
    double sp[3] = {1, 1, 1}, eye[3] = {15.5, 100, 15.5}, foc[3] = {15.5, 15.5, 15.5}, up[3] = {0, 0, -1};
    pvr_volume *v = make_volume(PVR_FLOAT32, 32, 32, 32, sp, f_const);
    pvr_brick *b;
    pvr_tf *tf;
    pvr_image *img;
    pvr_camera cam;
    int sh, pre;
    pvr_err e;
    const double range[2] = {0, 10};
    int lo[3] = {0, 0, 0}, hi[3] = {31, 31, 31};
    cr_assert_eq(pvr_brick_create(v, lo, hi, range, &b, &e), PVR_OK, "%s", e.msg);
    pvr_tf_create(0, &tf);
    pvr_tf_add_rgb(tf, 0, 0, 0, 1);
    pvr_tf_add_rgb(tf, 10, 0, 0, 1);
    pvr_tf_add_alpha(tf, 0, 0.5);
    pvr_tf_add_alpha(tf, 10, 0.5);
    /* the view is 2 * 84.5 * tan(6.5 deg) = 19.3 voxels wide: inside the face */
    cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, 13, 1, 16, 16), PVR_OK);
    pvr_image_create(16, 16, &img);
    for (sh = 0; sh < 3; sh++)
        for (pre = 0; pre < 2; pre++) {
            pvr_render_params rp;
            pvr_counters c;
            const float *px;
            pvr_render_params_default(&rp);
            rp.shading = sh == 0 ? PVR_SHADE_NONE : sh == 1 ? PVR_SHADE_GOURAUD : PVR_SHADE_PHONG;
            rp.preintegrate = pre;
            rp.rate = 1;
            rp.ert = 0.9;
            memset(&c, 0, sizeof c);
            cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, &c, &e), PVR_OK, "%s", e.msg);
            cr_expect_eq(c.rays, 256u, "%s preint %d: rays %llu", pvr_shading_name(rp.shading), pre,
                         (unsigned long long)c.rays);
            cr_expect_eq(c.rays_terminated, c.rays, "%s preint %d: %llu of %llu rays stopped",
                         pvr_shading_name(rp.shading), pre, (unsigned long long)c.rays_terminated,
                         (unsigned long long)c.rays);
            cr_expect_eq(c.samples, 4 * c.rays, "%s preint %d: %llu samples for %llu rays, want 4 each",
                         pvr_shading_name(rp.shading), pre, (unsigned long long)c.samples,
                         (unsigned long long)c.rays);
            px = pvr_image_cpixels(img);
            cr_expect(fabsf(px[3] - 0.9375f) < 1e-5f && px[0] == 0 && px[2] > 0, "%s preint %d: pixel (%g %g %g %g)",
                      pvr_shading_name(rp.shading), pre, px[0], px[1], px[2], px[3]);
        }
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* k x k supersampling averages k^2 rays: a constant scene is unchanged and
 * the ray count is k^2 per footprint pixel. */
Test(render, supersampling_counts_and_preserves_constant)
{
    const double sp[3] = {1, 1, 1};
    pvr_volume *v = make_volume(PVR_FLOAT32, 6, 6, 6, sp, f_const);
    pvr_brick *b = whole(v);
    pvr_tf *tf;
    pvr_image *img;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_counters c;
    pvr_err e;
    double eye[3] = {2.5, 2.5, -20}, focus[3] = {2.5, 2.5, 2.5}, up[3] = {0, 1, 0};
    int k;
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0, 0.1);
    pvr_tf_add_rgb(tf, 0, 0.5, 0.5, 0.5);
    pvr_camera_lookat(&cam, eye, focus, up, 5, 1, 8, 8); /* the box fills the view */
    pvr_image_create(8, 8, &img);
    for (k = 1; k <= 3; k++) {
        pvr_rect fp;
        pvr_render_params_default(&rp);
        rp.shading = PVR_SHADE_NONE;
        rp.supersample = k;
        memset(&c, 0, sizeof c);
        cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, &c, &e), PVR_OK);
        fp = pvr_image_active(img);
        cr_expect_eq(c.rays, (uint64_t)(k * k) * (uint64_t)((fp.x1 - fp.x0) * (fp.y1 - fp.y0)));
        cr_expect(fabs(pvr_image_cpixels(img)[4 * (4 * 8 + 4) + 3] - (1 - pow(0.9, 5))) < 1e-4);
    }
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* A light fixed in the world: gouraud preshades once, not per view, and
 * bricks still composite to the whole. */
Test(render, fixed_light_preshades_once_and_splits_exactly)
{
    pvr_volume *v;
    pvr_brick *b, *b1, *b2;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_counters c1, c2;
    pvr_image *i0, *i1, *i2;
    pvr_err e;
    double lo[3], hi[3];
    int l0[3] = {0, 0, 0}, h0[3] = {63, 63, 92}, h1[3] = {31, 63, 92}, l2[3] = {31, 0, 0};
    cr_assert_eq(pvr_volume_builtin_head(&v, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(v, l0, h0, NULL, &b, &e), PVR_OK);
    pvr_tf_preset("opaque", &tf);
    pvr_brick_volume_box(b, lo, hi);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_GOURAUD;
    rp.light[0] = 1; rp.light[1] = 0.5; rp.light[2] = -1;
    rp.ert = 1;
    pvr_image_create(48, 48, &i0);
    memset(&c1, 0, sizeof c1);
    memset(&c2, 0, sizeof c2);
    pvr_camera_orbit(&cam, lo, hi, 10, 0, 1, 30, 0, 48, 48);
    cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, i0, &c1, &e), PVR_OK);
    pvr_camera_orbit(&cam, lo, hi, 40, 15, 1, 30, 0, 48, 48);
    cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, i0, &c2, &e), PVR_OK);
    cr_expect(c1.voxels_shaded > 0 && c2.voxels_shaded == 0, "preshaded %llu then %llu voxels",
              (unsigned long long)c1.voxels_shaded, (unsigned long long)c2.voxels_shaded);
    cr_assert_eq(pvr_brick_create(v, l0, h1, NULL, &b1, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(v, l2, h0, NULL, &b2, &e), PVR_OK);
    pvr_image_create(48, 48, &i1);
    pvr_image_create(48, 48, &i2);
    rp.shading = PVR_SHADE_PHONG;
    cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, i0, NULL, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(b1, tf, &cam, &rp, i1, NULL, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(b2, tf, &cam, &rp, i2, NULL, &e), PVR_OK);
    if (cam.eye[0] < lo[0] + 31 * 3.2) { pvr_image_over(i2, i1); cr_expect(pvr_image_max_abs_diff(i0, i2) <= 1e-5); }
    else { pvr_image_over(i1, i2); cr_expect(pvr_image_max_abs_diff(i0, i1) <= 1e-5); }
    rp.light[0] = NAN;
    cr_expect_eq(pvr_render_params_check(&rp, &e), PVR_EINVAL);
    pvr_image_destroy(i0); pvr_image_destroy(i1); pvr_image_destroy(i2);
    pvr_brick_destroy(b); pvr_brick_destroy(b1); pvr_brick_destroy(b2);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}
