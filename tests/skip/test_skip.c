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

/*
 * Cells whose values end right at the transfer function's zero/non-zero
 * edge, where the classification's slack decides. Rising TF: zero up to
 * table entry K + 1 and opaque from entry K + 2 on (its edge lies between
 * them). Blocks of 16^3 voxels hold a checkerboard of two values:
 *   Z: (K + 1.2) / 4095 and (K + 1.5) / 4095: the cell's maximum maps below
 *      entry K + 2, but a lookup interpolates between entries K + 1 and
 *      K + 2, so its samples take up to half of K + 2's opacity: the cell
 *      is not empty (a classification that counts only the entries the
 *      values fall in, not the next one, calls it empty);
 *   O: (K + 0.6) / 4095 and the largest float below (K + 1) / 4095: every
 *      lookup stays within entries K and K + 1, both zero, so the cell may
 *      be skipped, and must then give the same image;
 *   and a low value elsewhere, which is empty.
 * Falling TF, the mirror image at the low end of a cell's range: opaque up
 * to entry K, zero from K + 1 on; Z holds (K + 0.3) / 4095 and
 * (K + 0.8) / 4095, whose lookups start at entry K (a classification that
 * starts at the entry above the cell's minimum calls it empty); O holds
 * (K + 1) / 4095 and (K + 1.7) / 4095, empty; the rest a high value.
 * Skipping on and off must agree bitwise in every view.
 */
Test(skip, cells_at_the_tf_edge)
{
    enum { N = 48, K = 2000 };
    int dims[3] = {N, N, N}, i, j, k, iv, ie, fall;
    const double views[][3] = {{0, 0, 1}, {37, 23, 1.4}, {121, -31, 2.2}, {250, 67, 1.1}};
    const double range[2] = {0.0, 1.0};
    double lo[3], hi[3];
    float *d;
    int lo3[3] = {0, 0, 0}, hi3[3] = {N - 1, N - 1, N - 1};
    pvr_volume *v;
    pvr_err e;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, NULL, NULL, &v, &e), PVR_OK);
    for (fall = 0; fall < 2; fall++) {
        /* values of the empty blocks, then Z's and O's pairs */
        float val[5];
        pvr_brick *b;
        pvr_tf *tf;
        if (!fall) {
            float bo = (float)((K + 1.0) / 4095.0);
            while (bo * 4095.0f >= (float)(K + 1)) bo = nextafterf(bo, 0.0f);
            cr_assert(bo * 4095.0f > (float)K);
            val[0] = 0.1f;
            val[1] = (float)((K + 1.2) / 4095.0);
            val[2] = (float)((K + 1.5) / 4095.0);
            val[3] = (float)((K + 0.6) / 4095.0);
            val[4] = bo;
        } else {
            val[0] = 0.9f;
            val[1] = (float)((K + 0.3) / 4095.0);
            val[2] = (float)((K + 0.8) / 4095.0);
            val[3] = (float)((K + 1.0) / 4095.0);
            val[4] = (float)((K + 1.7) / 4095.0);
        }
        d = pvr_volume_data(v);
        for (k = 0; k < N; k++)
            for (j = 0; j < N; j++)
                for (i = 0; i < N; i++) {
                    int type = (i / 16 + j / 16 + k / 16) % 3, odd = (i + j + k) & 1;
                    d[i + N * (j + N * k)] = type == 0 ? val[0] : val[2 * type - 1 + odd];
                }
        pvr_volume_touch(v);
        cr_assert_eq(pvr_brick_create(v, lo3, hi3, range, &b, &e), PVR_OK, "%s", e.msg);
        pvr_tf_create(0, &tf);
        if (!fall) {
            pvr_tf_add_alpha(tf, 0.0, 0.0);
            pvr_tf_add_alpha(tf, (K + 1.5) / 4095.0, 0.0);
            pvr_tf_add_alpha(tf, (K + 1.75) / 4095.0, 1.0);
            pvr_tf_add_alpha(tf, 1.0, 1.0);
        } else {
            pvr_tf_add_alpha(tf, 0.0, 1.0);
            pvr_tf_add_alpha(tf, (K + 0.25) / 4095.0, 1.0);
            pvr_tf_add_alpha(tf, (K + 0.5) / 4095.0, 0.0);
            pvr_tf_add_alpha(tf, 1.0, 0.0);
        }
        pvr_brick_volume_box(b, lo, hi);
        for (iv = 0; iv < 4; iv++)
            for (ie = 0; ie < 2; ie++) {
                pvr_camera cam;
                pvr_render_params rp;
                pvr_counters on, off;
                pvr_image *img;
                double dd;
                pvr_camera_orbit(&cam, lo, hi, views[iv][0], views[iv][1], views[iv][2], 30, 0, 96, 96);
                pvr_render_params_default(&rp);
                rp.rate = 1.7;
                rp.supersample = 2;
                rp.shading = ie ? PVR_SHADE_NONE : PVR_SHADE_PHONG;
                rp.ert = ie ? 1.0 : rp.ert;
                dd = on_off(b, tf, &cam, rp, &on, &off, &img);
                cr_expect(dd == 0, "%s TF, view %d %s: skipping changed the image by %g", fall ? "falling" : "rising",
                          iv, pvr_shading_name(rp.shading), dd);
                cr_expect(on.cells_skipped > 0, "view %d: the empty blocks should be skipped", iv);
                cr_expect(!pvr_rect_empty(pvr_image_active(img)), "view %d: the Z blocks should be visible", iv);
                pvr_image_destroy(img);
            }
        pvr_tf_destroy(tf);
        pvr_brick_destroy(b);
    }
    pvr_volume_destroy(v);
}

/*
 * Gouraud with pre-integration at the edge between a non-empty macrocell
 * and an empty one. x <= 14 holds 1 (opaque), x >= 15 holds 0 (below the
 * TF's zero threshold), so macrocell column 1 (cells 8..15, values of
 * voxels 7..17) is non-empty and column 2 (voxels 15..25) empty. A segment
 * whose midpoint lies in cell 15 ends up to one voxel further, in cell 16,
 * and reads voxel 17's preshade: voxel 17 is read by a non-empty macrocell
 * although the cells next to it (16, 17) are empty, so it must be
 * preshaded with skipping too (a preshade that keeps only the voxels next
 * to non-empty cells leaves it 0 and darkens the edge). Rays along x at
 * rates whose segment ends fall inside cell 16, and oblique views.
 */
Test(skip, gouraud_preint_reads_past_the_macrocell_edge)
{
    int dims[3] = {32, 16, 16}, i, j, k, ir, iv;
    const double rates[] = {0.5, 0.55, 0.6, 0.7};
    const double views[][3] = {{-90, 0, 1}, {-70, 15, 1.2}, {-110, -20, 1.5}};
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_err e;
    double lo[3], hi[3];
    float *d;
    int shaded_more = 0;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, NULL, NULL, &v, &e), PVR_OK);
    d = pvr_volume_data(v);
    for (k = 0; k < dims[2]; k++)
        for (j = 0; j < dims[1]; j++)
            for (i = 0; i < dims[0]; i++) d[i + dims[0] * (j + dims[1] * k)] = i <= 14 ? 1.0f : 0.0f;
    pvr_volume_touch(v);
    b = whole(v);
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0.0, 0.0);
    pvr_tf_add_alpha(tf, 0.3, 0.0);
    pvr_tf_add_alpha(tf, 1.0, 0.9);
    pvr_brick_volume_box(b, lo, hi);
    for (ir = 0; ir < 4; ir++)
        for (iv = 0; iv < 3; iv++) {
            pvr_camera cam;
            pvr_render_params rp;
            pvr_counters on, off;
            double dd;
            pvr_camera_orbit(&cam, lo, hi, views[iv][0], views[iv][1], views[iv][2], 30, 1, 40, 40);
            pvr_render_params_default(&rp);
            rp.shading = PVR_SHADE_GOURAUD;
            rp.preintegrate = 1;
            rp.rate = rates[ir];
            rp.ert = 1;
            dd = on_off(b, tf, &cam, rp, &on, &off, NULL);
            cr_expect(dd == 0, "rate %g view %d: skipping changed the image by %g", rates[ir], iv, dd);
            cr_expect(on.cells_skipped > 0, "rate %g view %d: the empty half should be skipped", rates[ir], iv);
            if (on.voxels_shaded < off.voxels_shaded) shaded_more = 1;
        }
    cr_expect(shaded_more, "with skipping, fewer voxels are preshaded than without");
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* The per-macrocell cost query against a brute-force count: for each
 * macrocell of the slab volume (values > 0 only in z 26..30, TF zero up to
 * 0.1), it is non-empty exactly when its voxels, grown by one (mc_voxels),
 * reach a value the TF makes visible. A whole brick and two halves (the
 * seam's macrocells belong to both: each counts its own part). */
Test(skip, nonempty_cells_match_a_brute_force_count)
{
    int dims[3] = {64, 64, 64}, i, j, k, ib;
    const int boxes[3][2][3] = {{{0, 0, 0}, {63, 63, 63}}, {{0, 0, 0}, {63, 63, 28}}, {{0, 0, 28}, {63, 63, 63}}};
    pvr_volume *v;
    pvr_tf *tf;
    pvr_render_params rp;
    pvr_err e;
    float *d;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, NULL, NULL, &v, &e), PVR_OK);
    d = pvr_volume_data(v);
    for (k = 0; k < 64; k++)
        for (j = 0; j < 64; j++)
            for (i = 0; i < 64; i++)
                d[i + 64 * (j + 64 * k)] = (k >= 26 && k <= 30) ? (float)(0.6 + 0.4 * sin(0.3 * i) * cos(0.2 * j)) : 0.0f;
    pvr_volume_touch(v);
    pvr_tf_create(1, &tf);
    pvr_tf_add_alpha(tf, 0.0, 0.0);
    pvr_tf_add_alpha(tf, 0.1, 0.0);
    pvr_tf_add_alpha(tf, 1.0, 0.3);
    pvr_render_params_default(&rp);
    for (ib = 0; ib < 3; ib++) {
        pvr_brick *b;
        int mlo[3], mcd[3], m[3], want = 0, mism = 0;
        uint64_t count = 0;
        unsigned char *ne;
        cr_assert_eq(pvr_brick_create(v, boxes[ib][0], boxes[ib][1], NULL, &b, &e), PVR_OK);
        pvr_brick_macrocell_grid(b, mlo, mcd);
        ne = malloc((size_t)(mcd[0] * mcd[1] * mcd[2]));
        cr_assert_eq(pvr_brick_nonempty_cells(b, tf, &rp, ne, &count, &e), PVR_OK, "%s", e.msg);
        for (m[2] = 0; m[2] < mcd[2]; m[2]++)
            for (m[1] = 0; m[1] < mcd[1]; m[1]++)
                for (m[0] = 0; m[0] < mcd[0]; m[0]++) {
                    /* the cell's voxels, clamped to the owned box's cells, grown by one */
                    int z0 = (mlo[2] + m[2]) * 8, z1 = z0 + 8, vis;
                    if (z0 < boxes[ib][0][2]) z0 = boxes[ib][0][2];
                    if (z1 > boxes[ib][1][2]) z1 = boxes[ib][1][2];
                    vis = z1 + 1 >= 26 && z0 - 1 <= 30;
                    want += vis;
                    mism += vis != ne[m[0] + mcd[0] * (m[1] + mcd[1] * m[2])];
                }
        cr_expect_eq(mism, 0, "box %d: %d macrocells classified unlike the brute force", ib, mism);
        cr_expect_eq(count, (uint64_t)want, "box %d: %llu non-empty, brute force %d", ib, (unsigned long long)count,
                     want);
        cr_expect(count > 0 && count < (uint64_t)(mcd[0] * mcd[1] * mcd[2]), "box %d: some but not all", ib);
        free(ne);
        pvr_brick_destroy(b);
    }
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}
