/*
 * test_skip.c - skipping never changes the image (ARCHITECTURE.md
 * invariant 5), and it does skip on scenes built to need it.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <string.h>
#include "pvr/pvr.h"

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

/* Renders b twice, skipping on and off, and returns the max difference;
 * counters of each run go to on/off. */
static double on_off(pvr_brick *b, const pvr_tf *tf, const pvr_camera *cam, pvr_render_params rp, pvr_counters *on,
                     pvr_counters *off, pvr_image **keep)
{
    pvr_image *a, *c;
    pvr_err e;
    double d;
    pvr_image_create(cam->width, cam->height, &a);
    pvr_image_create(cam->width, cam->height, &c);
    memset(on, 0, sizeof *on);
    memset(off, 0, sizeof *off);
    rp.skip_empty = 1;
    cr_assert_eq(pvr_render_brick(b, tf, cam, &rp, a, on, &e), PVR_OK, "%s", e.msg);
    rp.skip_empty = 0;
    cr_assert_eq(pvr_render_brick(b, tf, cam, &rp, c, off, &e), PVR_OK, "%s", e.msg);
    d = pvr_image_max_abs_diff(a, c);
    {
        /* the active rectangle holds every non-zero pixel */
        pvr_rect r = pvr_image_active(a);
        const float *px = pvr_image_cpixels(a);
        int x, y, bad = 0;
        for (y = 0; y < cam->height; y++)
            for (x = 0; x < cam->width; x++) {
                const float *q = px + 4 * (y * cam->width + x);
                int nz = q[0] != 0 || q[1] != 0 || q[2] != 0 || q[3] != 0;
                if (nz && !(x >= r.x0 && x < r.x1 && y >= r.y0 && y < r.y1)) bad++;
            }
        cr_expect_eq(bad, 0, "%d non-zero pixels outside the active rectangle", bad);
    }
    if (keep) *keep = a;
    else pvr_image_destroy(a);
    pvr_image_destroy(c);
    return d;
}

Test(skip, head_on_off_bitwise_every_mode)
{
    pvr_volume *v;
    pvr_brick *b;
    pvr_err e;
    double lo[3], hi[3];
    const char *tfs[] = {"opaque", "transparent"};
    const pvr_shading sh[] = {PVR_SHADE_PHONG, PVR_SHADE_GOURAUD, PVR_SHADE_NONE};
    const double views[][4] = {{0, 0, 1, 0}, {130, 25, 1.3, 1}, {40, -10, 4, 0}}; /* az, el, zoom, ortho */
    int it, is, iv;
    cr_assert_eq(pvr_volume_builtin_head(&v, &e), PVR_OK);
    b = whole(v);
    pvr_brick_volume_box(b, lo, hi);
    for (it = 0; it < 2; it++)
        for (is = 0; is < 3; is++)
            for (iv = 0; iv < 3; iv++) {
                pvr_tf *tf;
                pvr_camera cam;
                pvr_render_params rp;
                pvr_counters on, off;
                double d;
                pvr_tf_preset(tfs[it], &tf);
                pvr_camera_orbit(&cam, lo, hi, views[iv][0], views[iv][1], views[iv][2], 30, (int)views[iv][3], 80, 72);
                pvr_render_params_default(&rp);
                rp.shading = sh[is];
                rp.rate = 1.5;
                d = on_off(b, tf, &cam, rp, &on, &off, NULL);
                cr_expect(d == 0, "%s %s view %d: skipping changed the image by %g", tfs[it], pvr_shading_name(sh[is]), iv, d);
                cr_expect(on.samples < off.samples, "%s %s view %d: no sample was saved (%llu vs %llu)", tfs[it],
                          pvr_shading_name(sh[is]), iv, (unsigned long long)on.samples, (unsigned long long)off.samples);
                if (sh[is] == PVR_SHADE_GOURAUD)
                    cr_expect(on.voxels_shaded <= off.voxels_shaded, "preshading only what can be visible");
                pvr_tf_destroy(tf);
            }
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* A slab 5 voxels thick inside one macrocell layer of a 64^3 volume (92%
 * transparent; macrocell ranges reach one voxel beyond the cell), so under
 * 20% of the samples remain. */
Test(skip, mostly_empty_volume_takes_few_samples)
{
    int dims[3] = {64, 64, 64}, i, j, k;
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_counters on, off;
    pvr_err e;
    float *d;
    double lo[3], hi[3], dd;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, NULL, NULL, &v, &e), PVR_OK);
    d = pvr_volume_data(v);
    for (k = 0; k < 64; k++)
        for (j = 0; j < 64; j++)
            for (i = 0; i < 64; i++)
                d[i + 64 * (j + 64 * k)] = (k >= 26 && k <= 30) ? (float)(0.6 + 0.4 * sin(0.3 * i) * cos(0.2 * j)) : 0.0f;
    pvr_volume_touch(v);
    b = whole(v);
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0.0, 0.0);
    pvr_tf_add_alpha(tf, 0.1, 0.0);
    pvr_tf_add_alpha(tf, 1.0, 0.3);
    pvr_brick_volume_box(b, lo, hi);
    pvr_camera_orbit(&cam, lo, hi, 20, 50, 1, 30, 0, 64, 64); /* oblique through the slab */
    pvr_render_params_default(&rp);
    rp.ert = 1;
    dd = on_off(b, tf, &cam, rp, &on, &off, NULL);
    cr_expect(dd == 0, "image changed by %g", dd);
    cr_expect(on.samples < 0.2 * off.samples, "samples %llu with skipping vs %llu without",
              (unsigned long long)on.samples, (unsigned long long)off.samples);
    cr_expect(on.cells_skipped > 0);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* A brick that the TF makes transparent renders nothing: no ray, an empty
 * active rectangle, all pixels zero. */
Test(skip, empty_brick_renders_nothing)
{
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_counters c;
    pvr_image *img;
    pvr_err e;
    double lo[3], hi[3];
    int lo_i[3] = {0, 0, 0}, hi_i[3] = {63, 63, 8}; /* the top slices of the head: air above the cut */
    cr_assert_eq(pvr_volume_builtin_head(&v, &e), PVR_OK);
    cr_assert_eq(pvr_brick_create(v, lo_i, hi_i, NULL, &b, &e), PVR_OK);
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0.0, 0.0);
    pvr_tf_add_alpha(tf, 0.9, 0.0); /* only the densest voxels (none up here) */
    pvr_tf_add_alpha(tf, 1.0, 1.0);
    pvr_brick_volume_box(b, lo, hi);
    pvr_camera_orbit(&cam, lo, hi, 0, 0, 1, 30, 0, 64, 64);
    pvr_render_params_default(&rp);
    pvr_image_create(64, 64, &img);
    memset(&c, 0, sizeof c);
    cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, &c, &e), PVR_OK);
    cr_expect_eq(c.rays, 0);
    cr_expect_eq(c.samples, 0);
    cr_expect(pvr_rect_empty(pvr_image_active(img)));
    {
        pvr_image *z;
        pvr_image_create(64, 64, &z);
        cr_expect(pvr_image_max_abs_diff(img, z) == 0);
        pvr_image_destroy(z);
    }
    /* the plain path agrees */
    rp.skip_empty = 0;
    memset(&c, 0, sizeof c);
    cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, &c, &e), PVR_OK);
    cr_expect(c.rays > 0);
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* The active rectangle shrinks to the lit pixels: a small object far
 * from the brick's edges leaves most of the brick's projection out. */
Test(skip, tight_active_rectangle)
{
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_counters on, off;
    pvr_image *img;
    pvr_err e;
    double lo[3], hi[3];
    pvr_rect fp, act;
    cr_assert_eq(pvr_volume_shells(48, &v, &e), PVR_OK);
    b = whole(v);
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0.0, 0.0);
    pvr_tf_add_alpha(tf, 0.97, 0.0); /* only the central peak (r < ~0.03) and ring maxima */
    pvr_tf_add_alpha(tf, 1.0, 0.5);
    pvr_brick_volume_box(b, lo, hi);
    pvr_camera_orbit(&cam, lo, hi, 10, 10, 1, 30, 0, 96, 96);
    pvr_render_params_default(&rp);
    cr_expect(on_off(b, tf, &cam, rp, &on, &off, &img) == 0);
    fp = pvr_brick_footprint(b, &cam);
    act = pvr_image_active(img);
    cr_expect((act.x1 - act.x0) * (act.y1 - act.y0) < (fp.x1 - fp.x0) * (fp.y1 - fp.y0),
              "active %dx%d vs footprint %dx%d", act.x1 - act.x0, act.y1 - act.y0, fp.x1 - fp.x0, fp.y1 - fp.y0);
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* Classification is cached: a view change alone reclassifies nothing (the
 * result, and the image, do not depend on the previous frame). */
Test(skip, view_change_keeps_classification_and_image)
{
    pvr_volume *v;
    pvr_brick *b, *b2;
    pvr_tf *tf;
    pvr_camera c1, c2;
    pvr_render_params rp;
    pvr_image *i1, *i2;
    pvr_err e;
    double lo[3], hi[3];
    cr_assert_eq(pvr_volume_builtin_head(&v, &e), PVR_OK);
    b = whole(v);
    b2 = whole(v);
    pvr_tf_preset("opaque", &tf);
    pvr_brick_volume_box(b, lo, hi);
    pvr_camera_orbit(&c1, lo, hi, 0, 0, 1, 30, 0, 48, 48);
    pvr_camera_orbit(&c2, lo, hi, 77, 12, 1, 30, 0, 48, 48);
    pvr_render_params_default(&rp);
    pvr_image_create(48, 48, &i1);
    pvr_image_create(48, 48, &i2);
    cr_assert_eq(pvr_render_brick(b, tf, &c1, &rp, i1, NULL, &e), PVR_OK);
    cr_assert_eq(pvr_render_brick(b, tf, &c2, &rp, i1, NULL, &e), PVR_OK); /* second view, cached classes */
    cr_assert_eq(pvr_render_brick(b2, tf, &c2, &rp, i2, NULL, &e), PVR_OK); /* fresh brick */
    cr_expect(pvr_image_max_abs_diff(i1, i2) == 0);
    pvr_image_destroy(i1);
    pvr_image_destroy(i2);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_brick_destroy(b2);
    pvr_volume_destroy(v);
}
