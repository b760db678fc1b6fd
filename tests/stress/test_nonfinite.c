/*
 * test_nonfinite.c - stress case (d): volumes with NaN, +-Inf and denormal
 * voxels. The documented policy (volume.h, raycast.c): non-finite voxels
 * render fully transparent and the value range ignores them. So:
 *   - pvr_volume_range = [min, max] of the finite voxels;
 *   - a sample whose trilinear cell touches a non-finite voxel contributes
 *     nothing: along an axis-aligned ray through a constant volume with one
 *     NaN plane x = 10, the samples with 9 <= p_x < 11 drop out and the
 *     opacity is exactly Beer-Lambert over the others,
 *     A = 1 - (1 - a')^(n - n_dropped) (float accumulation: <= n * 2u =
 *     1e-5 relative for n <= 100 steps, asserted 1e-5 absolute);
 *   - no NaN/Inf pixel ever, for every shading mode, with non-finite voxels
 *     in the interior and on the brick boundary plane, and a 2-brick split
 *     still equals the whole (<= 1e-5: both bricks hold the boundary plane
 *     and the same ghosts, so the samples are the same and only the
 *     composite's float rounding differs, ~2u per pixel);
 *   - denormal voxels behave like tiny normal numbers: a volume of integers
 *     m scaled by 2^-149 (every value a denormal float, exactly) renders
 *     bit for bit like the unscaled one, because the renderer normalises by
 *     the value range in double, where scaling by 2^-149 is exact; and
 *     denormals sprinkled into a volume change the image by <= 1e-6 (a value
 *     change of 1e-38 in data units moves nothing visible).
 */
#include <criterion/criterion.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "stress.h"

static const pvr_shading modes[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};

static double f_one(double x, double y, double z) { (void)x; (void)y; (void)z; return 1.0; }

static float *vox(pvr_volume *v, int i, int j, int k)
{
    int d[3];
    pvr_volume_dims(v, d);
    return (float *)pvr_volume_data(v) + (size_t)i + (size_t)d[0] * ((size_t)j + (size_t)d[1] * (size_t)k);
}

Test(nonfinite, range_ignores_non_finite_voxels)
{
    const int dims[3] = {4, 3, 2};
    pvr_volume *v = stress_volume(dims, NULL, NULL, f_one);
    double r[2];
    int i, j, k;
    *vox(v, 0, 0, 0) = NAN;
    *vox(v, 1, 0, 0) = INFINITY;
    *vox(v, 2, 0, 0) = -INFINITY;
    *vox(v, 3, 0, 0) = -2.5f;
    *vox(v, 0, 1, 0) = 7.0f;
    pvr_volume_touch(v);
    pvr_volume_range(v, r);
    cr_expect(r[0] == -2.5 && r[1] == 7.0, "range [%g, %g], want [-2.5, 7] (finite voxels only)", r[0], r[1]);
    /* every voxel non-finite: a non-empty default range, and a transparent render */
    for (k = 0; k < 2; k++)
        for (j = 0; j < 3; j++)
            for (i = 0; i < 4; i++) *vox(v, i, j, k) = (i + j + k) % 3 == 0 ? NAN : (i + j + k) % 3 == 1 ? INFINITY : -INFINITY;
    pvr_volume_touch(v);
    pvr_volume_range(v, r);
    cr_expect(isfinite(r[0]) && isfinite(r[1]) && r[0] < r[1], "all non-finite: range [%g, %g]", r[0], r[1]);
    {
        pvr_brick *b = stress_whole(v);
        pvr_tf *tf = stress_tf_ramp(1, 1, 1, 1, 1, 1);
        pvr_camera cam;
        double lo[3], hi[3];
        size_t m;
        pvr_brick_volume_box(b, lo, hi);
        cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 20, 10, 1, 30, 0, 16, 12), PVR_OK);
        for (m = 0; m < 3; m++) {
            pvr_render_params rp;
            pvr_image *img;
            stress_params(&rp, modes[m], 2, m != 1);
            img = stress_render(b, tf, &cam, &rp, NULL);
            cr_expect_eq(stress_bad_channels(img, 0, 0, NULL, NULL), 0, "%s: an all-NaN/Inf volume drew something",
                         pvr_shading_name(modes[m]));
            pvr_image_destroy(img);
        }
        pvr_tf_destroy(tf);
        pvr_brick_destroy(b);
    }
    pvr_volume_destroy(v);
}

/* Expected opacity of an axis-aligned ray along +x entering at p_x = 0 at
 * rate `rate` through N voxels, NaN plane at x = 10: samples at
 * (k + 1/2)/rate <= N - 1, minus those with 9 <= p_x < 11. */
static int nan_plane_samples(int N, double rate)
{
    int k, n = 0;
    for (k = 0;; k++) {
        long double p = ((long double)k + 0.5L) / (long double)rate;
        if (p > N - 1) break;
        if (p >= 9 && p < 11) continue;
        n++;
    }
    return n;
}

Test(nonfinite, nan_plane_is_transparent_exactly_and_on_the_brick_boundary)
{
    const int dims[3] = {33, 9, 9};
    static const float bad[] = {NAN, INFINITY, -INFINITY};
    static const double rates[] = {1, 3};
    const double a = 0.05, c = 0.8;
    size_t bi, ri, m;
    for (bi = 0; bi < 3; bi++) {
        pvr_volume *v = stress_volume(dims, NULL, NULL, f_one);
        pvr_tf *tf = stress_tf_ramp(a, a, c, c, c, c);
        pvr_camera cam;
        double eye[3] = {-5, 4.1, 3.9}, foc[3] = {10, 4.1, 3.9}, up[3] = {0, 0, 1};
        int j, k;
        for (k = 0; k < dims[2]; k++)
            for (j = 0; j < dims[1]; j++) *vox(v, 10, j, k) = bad[bi];
        pvr_volume_touch(v);
        /* 7 x 5 pixels, view height 2 * 15 tan(11.3 deg) = 6: all rays inside y, z in [0, 8] */
        cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, 22.6, 1, 7, 5), PVR_OK);
        for (ri = 0; ri < 2; ri++)
            for (m = 0; m < 3; m++) {
                pvr_render_params rp;
                pvr_image *whole = NULL, *split = NULL;
                double d, shade, want_a, want_c;
                const float *px;
                int n, q, nq = cam.width * cam.height;
                stress_params(&rp, modes[m], rates[ri], 1);
                /* the low brick [0,10] and the high one [10,32] share the bad plane */
                d = stress_split_diff(v, 0, 10, -1, tf, &cam, &rp, &whole, &split);
                n = nan_plane_samples(dims[0], rates[ri]);
                /* a constant volume has zero gradient: unshaded, a + d (no specular) */
                shade = modes[m] == PVR_SHADE_NONE ? 1.0 : rp.ambient + rp.diffuse;
                want_a = 1 - pow(1 - pvr_opacity_correct(a, 1 / rates[ri]), n);
                want_c = c * shade * want_a;
                px = pvr_image_cpixels(whole);
                for (q = 0; q < nq; q++) {
                    cr_expect(fabs(px[4 * q + 3] - want_a) <= 1e-5 && fabs(px[4 * q] - want_c) <= 1e-5,
                              "%s plane, %s rate %g pixel %d: (%.7g, %.7g), want (%.7g, %.7g) from %d samples",
                              bi == 0 ? "NaN" : bi == 1 ? "+Inf" : "-Inf", pvr_shading_name(modes[m]), rates[ri], q,
                              px[4 * q], px[4 * q + 3], want_c, want_a, n);
                }
                cr_expect_eq(stress_bad_channels(split, 0, 1, NULL, NULL), 0);
                cr_expect(d <= 1e-5, "%s rate %g: split at the bad plane differs from the whole by %.3g",
                          pvr_shading_name(modes[m]), rates[ri], d);
                pvr_image_destroy(whole);
                pvr_image_destroy(split);
            }
        pvr_tf_destroy(tf);
        pvr_volume_destroy(v);
    }
}

static double f_shells(double x, double y, double z)
{
    double cx = (x - 15) / 15, cy = (y - 14) / 14, cz = (z - 16) / 16, r = sqrt(cx * cx + cy * cy + cz * cz);
    return r <= 1 ? 0.5 + 0.5 * cos(2 * 3.14159265358979 * 3 * r) : 0;
}

Test(nonfinite, scattered_nan_inf_never_give_a_nan_pixel_and_split_equals_whole)
{
    const int dims[3] = {31, 29, 33};
    pvr_volume *v = stress_volume(dims, NULL, NULL, f_shells);
    pvr_tf *tf;
    unsigned long long s = 99;
    int n, i, j, k, ax, skip;
    size_t m;
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    /* 3% of the voxels NaN / +Inf / -Inf, plus a patch of each on the
     * split planes x = 15 and y = 14 */
    for (n = 0; n < dims[0] * dims[1] * dims[2] * 3 / 100; n++) {
        float bad;
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        i = (int)((s >> 33) % (unsigned)dims[0]);
        j = (int)((s >> 20) % (unsigned)dims[1]);
        k = (int)((s >> 45) % (unsigned)dims[2]);
        bad = n % 3 == 0 ? NAN : n % 3 == 1 ? INFINITY : -INFINITY;
        *vox(v, i, j, k) = bad;
    }
    for (j = 10; j < 18; j++)
        for (k = 12; k < 20; k++) {
            *vox(v, 15, j, k) = (j + k) % 3 == 0 ? NAN : (j + k) % 3 == 1 ? INFINITY : -INFINITY;
            *vox(v, j, 14, k) = (j + k) % 2 ? NAN : -INFINITY;
        }
    pvr_volume_touch(v);
    for (m = 0; m < 3; m++)
        for (ax = 0; ax < 2; ax++)
            for (skip = 0; skip < 2; skip++) {
                pvr_render_params rp;
                pvr_camera cam;
                pvr_image *whole = NULL, *split = NULL;
                double lo[3] = {0, 0, 0}, hi[3] = {30, 28, 32}, d, what = 0;
                size_t where = 0, bw, bs;
                stress_params(&rp, modes[m], 1.5, skip);
                cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 35 + 50 * ax, 25, 1.1, 30, 0, 40, 36), PVR_OK);
                d = stress_split_diff(v, ax, ax == 0 ? 15 : 14, -1, tf, &cam, &rp, &whole, &split);
                bw = stress_bad_channels(whole, 0, 1, &where, &what);
                cr_expect_eq(bw, 0, "%s skip %d: whole image has %zu bad channels (pixel %zu ch %zu = %g)",
                             pvr_shading_name(modes[m]), skip, bw, where / 4, where % 4, what);
                bs = stress_bad_channels(split, 0, 1, &where, &what);
                cr_expect_eq(bs, 0, "%s skip %d: split image has %zu bad channels", pvr_shading_name(modes[m]), skip,
                             bs);
                cr_expect(d <= 1e-5, "%s axis %d skip %d: split differs from whole by %.3g", pvr_shading_name(modes[m]),
                          ax, skip, d);
                cr_expect(stress_max_channel(whole, 3) > 0.05, "the scene shows nothing");
                pvr_image_destroy(whole);
                pvr_image_destroy(split);
            }
    /* the distributed path builds bricks from received voxels: same policy */
    {
        int lo[3] = {0, 0, 0}, hi[3] = {15, 28, 32}, slo[3], shi[3], gd[3] = {31, 29, 33}, x, y, z;
        double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, range[2], wl[3] = {0, 0, 0}, wh[3] = {30, 28, 32};
        pvr_brick *a = stress_brick(v, lo, hi), *b = NULL;
        pvr_render_params rp;
        pvr_camera cam;
        pvr_image *ia, *ib;
        pvr_err e = {{0}};
        float *data;
        size_t q = 0;
        pvr_volume_range(v, range);
        pvr_brick_stored_box(lo, hi, gd, slo, shi);
        data = malloc(sizeof(float) * (size_t)(shi[0] - slo[0] + 1) * (size_t)(shi[1] - slo[1] + 1) *
                      (size_t)(shi[2] - slo[2] + 1));
        for (z = slo[2]; z <= shi[2]; z++)
            for (y = slo[1]; y <= shi[1]; y++)
                for (x = slo[0]; x <= shi[0]; x++) data[q++] = *vox(v, x, y, z);
        cr_assert_eq(pvr_brick_create_from(gd, sp, org, range, lo, hi, data, &b, &e), PVR_OK, "%s", e.msg);
        stress_params(&rp, PVR_SHADE_PHONG, 1.5, 1);
        cr_assert_eq(pvr_camera_orbit(&cam, wl, wh, 200, -15, 1, 30, 0, 40, 36), PVR_OK);
        ia = stress_render(a, tf, &cam, &rp, NULL);
        ib = stress_render(b, tf, &cam, &rp, NULL);
        cr_expect(pvr_image_max_abs_diff(ia, ib) == 0, "brick from received voxels differs by %g",
                  pvr_image_max_abs_diff(ia, ib));
        cr_expect_eq(stress_bad_channels(ib, 0, 1, NULL, NULL), 0);
        free(data);
        pvr_image_destroy(ia);
        pvr_image_destroy(ib);
        pvr_brick_destroy(a);
        pvr_brick_destroy(b);
    }
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}

static double f_int(double x, double y, double z) { return floor(1000 * f_shells(x, y, z) + 0.5); }

Test(nonfinite, denormal_voxels_behave_like_tiny_normal_numbers)
{
    const int dims[3] = {31, 29, 33};
    pvr_volume *vi = stress_volume(dims, NULL, NULL, f_int), *vd = stress_volume(dims, NULL, NULL, f_int);
    pvr_volume *vs = stress_volume(dims, NULL, NULL, f_shells), *vz = stress_volume(dims, NULL, NULL, f_shells);
    pvr_tf *tf;
    double lo[3] = {0, 0, 0}, hi[3] = {30, 28, 32}, rd[2];
    size_t n = (size_t)dims[0] * dims[1] * dims[2], q, m, ndenorm = 0;
    float *d = pvr_volume_data(vd), *ds = pvr_volume_data(vs), *dz = pvr_volume_data(vz);
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    /* vd = vi * 2^-149: integers 0..1000 as denormals, exactly */
    for (q = 0; q < n; q++) {
        d[q] = d[q] * 0x1p-149f;
        if (d[q] != 0) {
            cr_assert(fpclassify(d[q]) == FP_SUBNORMAL);
            ndenorm++;
        }
    }
    cr_assert(ndenorm > n / 10);
    pvr_volume_touch(vd);
    pvr_volume_range(vd, rd);
    cr_expect(rd[0] == 0 && rd[1] == 1000 * 0x1p-149, "denormal range [%a, %a]", rd[0], rd[1]);
    /* vs: every 7th voxel a +-denormal in place of its value; vz: 0 there */
    for (q = 0; q < n; q += 7) {
        ds[q] = (q / 7) % 2 ? 0x1p-140f : -0x1p-149f;
        dz[q] = 0;
    }
    pvr_volume_touch(vs);
    pvr_volume_touch(vz);
    for (m = 0; m < 3; m++) {
        pvr_render_params rp;
        pvr_camera cam;
        pvr_brick *bi = stress_whole(vi), *bd = stress_whole(vd), *bs = stress_whole(vs), *bz = stress_whole(vz);
        pvr_image *ii, *id, *is, *iz;
        double dd, dsz;
        stress_params(&rp, modes[m], 1.5, 1);
        cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 40, 30, 1.1, 30, 0, 40, 36), PVR_OK);
        ii = stress_render(bi, tf, &cam, &rp, NULL);
        id = stress_render(bd, tf, &cam, &rp, NULL);
        is = stress_render(bs, tf, &cam, &rp, NULL);
        iz = stress_render(bz, tf, &cam, &rp, NULL);
        dd = pvr_image_max_abs_diff(ii, id);
        dsz = pvr_image_max_abs_diff(is, iz);
        cr_expect(dd == 0, "%s: the 2^-149-scaled (denormal) volume differs from the integer one by %g",
                  pvr_shading_name(modes[m]), dd);
        cr_expect(dsz <= 1e-6, "%s: denormals instead of zeros change the image by %g", pvr_shading_name(modes[m]),
                  dsz);
        cr_expect_eq(stress_bad_channels(id, 0, 1, NULL, NULL), 0);
        cr_expect_eq(stress_bad_channels(is, 0, 1, NULL, NULL), 0);
        cr_expect(stress_max_channel(id, 3) > 0.05, "the denormal volume shows nothing");
        pvr_image_destroy(ii); pvr_image_destroy(id); pvr_image_destroy(is); pvr_image_destroy(iz);
        pvr_brick_destroy(bi); pvr_brick_destroy(bd); pvr_brick_destroy(bs); pvr_brick_destroy(bz);
    }
    pvr_tf_destroy(tf);
    pvr_volume_destroy(vi);
    pvr_volume_destroy(vd);
    pvr_volume_destroy(vs);
    pvr_volume_destroy(vz);
}

Test(nonfinite, extreme_finite_values_stay_finite)
{
    /* +-FLT_MAX voxels: range width 6.8e38 overflows float but not the
     * double normalisation; the image must stay finite */
    const int dims[3] = {17, 17, 17};
    pvr_volume *v = stress_volume(dims, NULL, NULL, f_shells);
    pvr_tf *tf = stress_tf_ramp(0.2, 0.6, 0, 1, 0.5, 0.5);
    double lo[3] = {0, 0, 0}, hi[3] = {16, 16, 16};
    size_t m;
    *vox(v, 8, 8, 8) = FLT_MAX;
    *vox(v, 3, 8, 9) = -FLT_MAX;
    *vox(v, 8, 4, 9) = NAN;
    pvr_volume_touch(v);
    for (m = 0; m < 3; m++) {
        pvr_render_params rp;
        pvr_camera cam;
        pvr_image *img;
        pvr_brick *b = stress_whole(v);
        stress_params(&rp, modes[m], 2, 1);
        cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 10, 10, 1, 30, 0, 24, 24), PVR_OK);
        img = stress_render(b, tf, &cam, &rp, NULL);
        cr_expect_eq(stress_bad_channels(img, 0, 1, NULL, NULL), 0, "%s: non-finite or out-of-range pixel",
                     pvr_shading_name(modes[m]));
        pvr_image_destroy(img);
        pvr_brick_destroy(b);
    }
    pvr_tf_destroy(tf);
    pvr_volume_destroy(v);
}
