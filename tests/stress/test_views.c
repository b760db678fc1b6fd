/*
 * test_views.c - stress case (f): degenerate views. The eye inside the
 * volume, the eye exactly on a brick boundary plane, rays exactly parallel
 * to faces (axis-aligned orthographic views whose central ray lies on the
 * split plane, on a face, on the last plane, on an edge), and images of
 * 1x1 and 4097x3 pixels.
 *
 * Bounds: a split into two bricks takes the same lattice samples as the
 * whole (render.h), so the composite differs from the whole only by the
 * float rounding of one "over" per pixel (~2u = 1.2e-7 of a value <= 1):
 * asserted <= 1e-5, and every channel finite and in [0, 1].
 * With the eye exactly on the split plane no ray crosses it (a ray in the
 * plane has all its samples on it, owned by the high brick only), so both
 * composite orders must give the whole. The central pixel of an image with
 * odd width and height has image-plane offset exactly 0, so its ray is
 * (eye, fwd) for any size: the 1x1, 33x31 and 4097x3 images must agree
 * bit for bit in that pixel.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "stress.h"

#define SPLIT_BOUND 1e-5

static const pvr_shading modes[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};

/* smooth, non-zero on every face, with some empty space for the skipper */
static double f_wave(double x, double y, double z)
{
    double v = 0.5 + 0.35 * sin(0.31 * x + 0.2 * y + 0.27 * z) * cos(0.17 * x - 0.23 * z);
    double r = sqrt((x - 16) * (x - 16) + (y - 16) * (y - 16) + (z - 16) * (z - 16));
    return r < 6 ? 0.02 : v;
}

static const int D3[3] = {33, 33, 33};

/* skips: 2 = with and without empty-space skipping, 1 = with only */
static void check_split_n(const pvr_volume *v, int axis, int plane, int low_first, const pvr_camera *cam,
                          const char *what, int skips)
{
    pvr_tf *tf;
    size_t m;
    int skip;
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    for (m = 0; m < 3; m++)
        for (skip = 2 - skips; skip < 2; skip++) {
            pvr_render_params rp;
            pvr_image *w = NULL, *s = NULL;
            size_t where = 0, bw, bs;
            double d, what_v = 0;
            stress_params(&rp, modes[m], 1.3, skip);
            d = stress_split_diff(v, axis, plane, low_first, tf, cam, &rp, &w, &s);
            bw = stress_bad_channels(w, 0, 1, &where, &what_v);
            bs = stress_bad_channels(s, 0, 1, NULL, NULL);
            cr_expect(d <= SPLIT_BOUND, "%s, %s, skip %d, split axis %d plane %d order %d: differs from whole by %.3g",
                      what, pvr_shading_name(modes[m]), skip, axis, plane, low_first, d);
            cr_expect(bw == 0 && bs == 0, "%s, %s: %zu / %zu bad channels (first %zu = %g)", what,
                      pvr_shading_name(modes[m]), bw, bs, where, what_v);
            cr_expect(stress_max_channel(w, 3) > 0.01, "%s: nothing rendered", what);
            pvr_image_destroy(w);
            pvr_image_destroy(s);
        }
    pvr_tf_destroy(tf);
}

static void check_split(const pvr_volume *v, int axis, int plane, int low_first, const pvr_camera *cam,
                        const char *what)
{
    check_split_n(v, axis, plane, low_first, cam, what, 2);
}

Test(views, eye_inside_the_volume)
{
    pvr_volume *v = stress_volume(D3, NULL, NULL, f_wave);
    double lo[3] = {0, 0, 0}, hi[3] = {32, 32, 32};
    pvr_camera cam;
    int ax, ortho;
    for (ortho = 0; ortho < 2; ortho++) {
        /* zoom 4: the eye sits at d/4 from the centre, well inside */
        cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 33, 21, 4, 60, ortho, 40, 30), PVR_OK);
        cr_assert(cam.eye[0] > 0 && cam.eye[0] < 32 && cam.eye[1] > 0 && cam.eye[1] < 32 && cam.eye[2] > 0 &&
                  cam.eye[2] < 32);
        for (ax = 0; ax < 3; ax++) check_split(v, ax, 11 + 4 * ax, -1, &cam, ortho ? "ortho eye inside" : "eye inside");
    }
    pvr_volume_destroy(v);
}

Test(views, eye_exactly_on_the_brick_boundary_plane)
{
    pvr_volume *v = stress_volume(D3, NULL, NULL, f_wave);
    static const double eyes[][3] = {{16, 10.3, 12.7}, {16, -20, 14.2}, {16, 16, 16}};
    static const double focs[][3] = {{20.1, 25, 14}, {16.5, 16, 16}, {3, 30, 5}};
    double up[3] = {0, 0, 1};
    pvr_camera cam;
    size_t e;
    for (e = 0; e < 3; e++) {
        char what[64];
        cr_assert_eq(pvr_camera_lookat(&cam, eyes[e], focs[e], up, 70, 0, 37, 29), PVR_OK);
        snprintf(what, sizeof what, "eye %zu on plane x = 16", e);
        check_split(v, 0, 16, 1, &cam, what); /* low brick first */
        check_split(v, 0, 16, 0, &cam, what); /* high brick first */
    }
    /* and through the library's own order: the 2-rank decomposition of 33^3
     * splits x at 16; pvr_decomp_order must give a valid order */
    {
        pvr_decomp *d;
        pvr_err err = {{0}};
        int lo[3], hi[3], order[2], r;
        const double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0};
        pvr_tf *tf;
        pvr_render_params rp;
        pvr_image *img[2], *whole;
        pvr_brick *b;
        cr_assert_eq(pvr_decomp_create(D3, 2, &d, &err), PVR_OK, "%s", err.msg);
        pvr_decomp_brick(d, 0, lo, hi);
        cr_assert(hi[0] == 16, "the 2-rank split is at x = %d, expected 16", hi[0]);
        cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
        stress_params(&rp, PVR_SHADE_PHONG, 1.3, 1);
        for (e = 0; e < 3; e++) {
            double diff;
            cr_assert_eq(pvr_camera_lookat(&cam, eyes[e], focs[e], up, 70, 0, 37, 29), PVR_OK);
            pvr_decomp_order(d, &cam, sp, org, order);
            for (r = 0; r < 2; r++) {
                pvr_decomp_brick(d, r, lo, hi);
                b = stress_brick(v, lo, hi);
                img[r] = stress_render(b, tf, &cam, &rp, NULL);
                pvr_brick_destroy(b);
            }
            b = stress_whole(v);
            whole = stress_render(b, tf, &cam, &rp, NULL);
            pvr_brick_destroy(b);
            cr_assert_eq(pvr_image_over(img[order[1]], img[order[0]]), PVR_OK);
            diff = pvr_image_max_abs_diff(img[order[1]], whole);
            cr_expect(diff <= SPLIT_BOUND, "eye %zu on the plane, decomposition order (%d, %d): differs by %.3g", e,
                      order[0], order[1], diff);
            pvr_image_destroy(img[0]);
            pvr_image_destroy(img[1]);
            pvr_image_destroy(whole);
        }
        pvr_tf_destroy(tf);
        pvr_decomp_destroy(d);
    }
    pvr_volume_destroy(v);
}

Test(views, rays_exactly_parallel_to_faces)
{
    pvr_volume *v = stress_volume(D3, NULL, NULL, f_wave);
    /* central ray (odd image) along each axis, both directions, through
     * (c0, c1) in the other two coordinates: the split plane 16, the first
     * face 0, the last plane 32, and the edges */
    static const double cs[][2] = {{16, 16}, {16, 0}, {32, 16}, {0, 0}, {32, 32}, {0, 32}};
    pvr_tf *tf;
    int ax, sgn, split;
    size_t c;
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    for (ax = 0; ax < 3; ax++)
        for (sgn = -1; sgn <= 1; sgn += 2)
            for (c = 0; c < sizeof cs / sizeof cs[0]; c++) {
                double eye[3], foc[3], up[3] = {0, 0, 0};
                int a1 = (ax + 1) % 3, a2 = (ax + 2) % 3;
                pvr_camera cam;
                char what[96];
                eye[ax] = sgn > 0 ? -7 : 40;
                foc[ax] = sgn > 0 ? 40 : -7;
                eye[a1] = foc[a1] = cs[c][0];
                eye[a2] = foc[a2] = cs[c][1];
                up[a2] = 1;
                cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, 40, 1, 17, 15), PVR_OK);
                {
                    double o[3], d[3];
                    pvr_camera_ray(&cam, 8.5, 7.5, o, d);
                    cr_assert(o[a1] == cs[c][0] && o[a2] == cs[c][1] && d[ax] == sgn && d[a1] == 0 && d[a2] == 0,
                              "central ray not exactly on the line");
                }
                for (split = 0; split < 2; split++) {
                    int sa = split ? a1 : a2;
                    snprintf(what, sizeof what, "ortho along %c%c through (%g, %g), split %c", sgn > 0 ? '+' : '-',
                             "xyz"[ax], cs[c][0], cs[c][1], "xyz"[sa]);
                    check_split_n(v, sa, 16, -1, &cam, what, 1);
                }
                {
                    /* the central ray lies in the closed volume box: it must
                     * be rendered, not dropped */
                    pvr_brick *b = stress_whole(v);
                    pvr_render_params rp;
                    pvr_image *img;
                    stress_params(&rp, PVR_SHADE_NONE, 1, 1);
                    img = stress_render(b, tf, &cam, &rp, NULL);
                    cr_expect(pvr_image_cpixels(img)[4 * (7 * 17 + 8) + 3] > 0,
                              "ortho along %c%c: the ray on (%g, %g) in the closed box rendered nothing",
                              sgn > 0 ? '+' : '-', "xyz"[ax], cs[c][0], cs[c][1]);
                    pvr_image_destroy(img);
                    pvr_brick_destroy(b);
                }
            }
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}

Test(views, one_by_one_and_4097_by_3_images)
{
    pvr_volume *v = stress_volume(D3, NULL, NULL, f_wave);
    double lo[3] = {0, 0, 0}, hi[3] = {32, 32, 32};
    static const int sizes[][2] = {{1, 1}, {33, 31}, {4097, 3}};
    pvr_tf *tf;
    int ortho, fovi;
    size_t m;
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    for (ortho = 0; ortho < 2; ortho++)
        for (fovi = 0; fovi < 2; fovi++) {
            double fov = fovi ? 30 : 0.5;
            size_t si;
            for (si = 0; si < 3; si += 2) { /* 1x1 and 4097x3 against the whole */
                pvr_camera cam;
                char what[64];
                cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 27, 14, fovi ? 1 : 30, fov, ortho, sizes[si][0],
                                              sizes[si][1]),
                             PVR_OK);
                snprintf(what, sizeof what, "%dx%d %s fov %g", sizes[si][0], sizes[si][1],
                         ortho ? "ortho" : "persp", fov);
                check_split(v, 0, 13, -1, &cam, what);
                check_split(v, 2, 19, -1, &cam, what);
            }
            /* the central ray is the same in every odd-sized image */
            for (m = 0; m < 3; m++) {
                float px[3][4];
                pvr_brick *b = stress_whole(v);
                pvr_render_params rp;
                stress_params(&rp, modes[m], 1.3, 1);
                for (si = 0; si < 3; si++) {
                    pvr_camera cam;
                    pvr_image *img;
                    int w = sizes[si][0], h = sizes[si][1];
                    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 27, 14, fovi ? 1 : 30, fov, ortho, w, h), PVR_OK);
                    /* orbit fits the narrower angle: same eye only if the
                     * fit is the same; use look-at with the first camera's eye */
                    if (si) {
                        pvr_camera c0;
                        cr_assert_eq(pvr_camera_orbit(&c0, lo, hi, 27, 14, fovi ? 1 : 30, fov, ortho, 1, 1), PVR_OK);
                        cr_assert_eq(pvr_camera_lookat(&cam, c0.eye, c0.focus, c0.up, fov, ortho, w, h), PVR_OK);
                    }
                    img = stress_render(b, tf, &cam, &rp, NULL);
                    memcpy(px[si], pvr_image_cpixels(img) + 4 * ((size_t)(h / 2) * (size_t)w + (size_t)(w / 2)),
                           sizeof px[si]);
                    pvr_image_destroy(img);
                }
                cr_expect(memcmp(px[0], px[1], sizeof px[0]) == 0 && memcmp(px[0], px[2], sizeof px[0]) == 0,
                          "%s %s fov %g: central pixel differs between 1x1 (%g %g), 33x31 (%g %g), 4097x3 (%g %g)",
                          pvr_shading_name(modes[m]), ortho ? "ortho" : "persp", fov, px[0][0], px[0][3], px[1][0],
                          px[1][3], px[2][0], px[2][3]);
                cr_expect(px[0][3] > 0, "the central ray sees nothing");
                pvr_brick_destroy(b);
            }
        }
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}
