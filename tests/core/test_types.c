/*
 * test_types.c - bricks keep voxels in the volume's type: every type
 * against a float32 copy of the same volume (same values, same range), the
 * typed and row-by-row creation paths against the volume path, gradients
 * exact on a linear field of every type (one-sided on the faces, where the
 * storage replicates a layer), and the bytes a brick holds per voxel.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

static const pvr_voxel_type types[] = {PVR_UINT8, PVR_INT16, PVR_UINT16};

/* A smooth field with features at every scale of a 40^3 volume, mapped to
 * the type's span (so quantisation is the type's, not the test's). */
static double field(pvr_voxel_type t, int i, int j, int k)
{
    double x = i / 39.0 - 0.45, y = j / 37.0 - 0.5, z = k / 41.0 - 0.55, r = sqrt(x * x + y * y + z * z);
    double f = 0.5 + 0.45 * cos(9.0 * r) * cos(3.0 * x + 2.0 * y); /* in [0.05, 0.95] */
    switch (t) {
    case PVR_UINT8: return floor(255 * f);
    case PVR_INT16: return floor(-20000 + 40000 * f);
    case PVR_UINT16: return floor(65535 * f);
    default: return f;
    }
}

static void set_voxel(pvr_volume *v, size_t idx, double x)
{
    void *d = pvr_volume_data(v);
    switch (pvr_volume_type(v)) {
    case PVR_UINT8: ((uint8_t *)d)[idx] = (uint8_t)x; break;
    case PVR_INT16: ((int16_t *)d)[idx] = (int16_t)x; break;
    case PVR_UINT16: ((uint16_t *)d)[idx] = (uint16_t)x; break;
    default: ((float *)d)[idx] = (float)x; break;
    }
}

/* The volume of type t and its float32 copy, from g(t, i, j, k). */
static void make_pair(pvr_voxel_type t, const int dims[3], const double sp[3], double (*g)(pvr_voxel_type, int, int, int),
                      pvr_volume **vt, pvr_volume **vf)
{
    pvr_err e;
    int i, j, k;
    cr_assert_eq(pvr_volume_create(t, dims, sp, NULL, vt, &e), PVR_OK);
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, sp, NULL, vf, &e), PVR_OK);
    for (k = 0; k < dims[2]; k++)
        for (j = 0; j < dims[1]; j++)
            for (i = 0; i < dims[0]; i++) {
                size_t idx = (size_t)i + (size_t)dims[0] * ((size_t)j + (size_t)dims[1] * (size_t)k);
                double x = g(t, i, j, k);
                set_voxel(*vt, idx, x);
                set_voxel(*vf, idx, x);
            }
    pvr_volume_touch(*vt);
    pvr_volume_touch(*vf);
}

static pvr_brick *brick_of(const pvr_volume *v, const int lo[3], const int hi[3], const double range[2])
{
    pvr_brick *b = NULL;
    pvr_err e;
    cr_assert_eq(pvr_brick_create(v, lo, hi, range, &b, &e), PVR_OK, "%s", e.msg);
    return b;
}

/* Sample values and gradients of each type equal the float32 copy's within
 * 1e-6 of the range (values) and of the range per voxel (gradients). */
Test(types, samples_equal_the_float32_copy)
{
    const int dims[3] = {40, 38, 42}, lo[3] = {0, 0, 0}, hi[3] = {39, 37, 41};
    const double sp[3] = {1.0, 0.8, 1.3};
    size_t it;
    for (it = 0; it < sizeof types / sizeof types[0]; it++) {
        pvr_volume *vt, *vf;
        pvr_brick *bt, *bf;
        double range[2], worst_v = 0, worst_g = 0;
        int n, a;
        make_pair(types[it], dims, sp, field, &vt, &vf);
        pvr_volume_range(vt, range);
        bt = brick_of(vt, lo, hi, range);
        bf = brick_of(vf, lo, hi, range);
        cr_expect_eq(pvr_brick_type(bt), types[it]);
        cr_expect_eq(pvr_brick_type(bf), PVR_FLOAT32);
        srand(11);
        for (n = 0; n < 4000; n++) {
            double p[3], v1, v2, g1[3], g2[3];
            for (a = 0; a < 3; a++) p[a] = (dims[a] - 1) * (double)rand() / RAND_MAX;
            if (n < 8) /* the corners, on the faces */
                for (a = 0; a < 3; a++) p[a] = (n >> a) & 1 ? dims[a] - 1 : 0;
            cr_assert_eq(pvr_brick_sample(bt, p, &v1, g1), PVR_OK);
            cr_assert_eq(pvr_brick_sample(bf, p, &v2, g2), PVR_OK);
            if (fabs(v1 - v2) > worst_v) worst_v = fabs(v1 - v2);
            for (a = 0; a < 3; a++)
                if (fabs(g1[a] - g2[a]) * sp[a] > worst_g) worst_g = fabs(g1[a] - g2[a]) * sp[a];
        }
        worst_v /= range[1] - range[0];
        worst_g /= range[1] - range[0];
        cr_expect(worst_v <= 1e-6, "%s: values differ from the float32 copy by %g of the range",
                  pvr_voxel_type_name(types[it]), worst_v);
        cr_expect(worst_g <= 1e-6, "%s: gradients differ from the float32 copy by %g of the range per voxel",
                  pvr_voxel_type_name(types[it]), worst_g);
        pvr_brick_destroy(bt);
        pvr_brick_destroy(bf);
        pvr_volume_destroy(vt);
        pvr_volume_destroy(vf);
    }
}

/* Images of each type equal the float32 copy's, every shading mode, point
 * sampled and pre-integrated, a brick of the interior and the whole. */
Test(types, images_equal_the_float32_copy)
{
    const int dims[3] = {40, 38, 42};
    const int boxes[2][2][3] = {{{0, 0, 0}, {39, 37, 41}}, {{9, 0, 17}, {30, 37, 41}}};
    const double sp[3] = {1.0, 0.8, 1.3};
    const pvr_shading sh[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};
    size_t it;
    for (it = 0; it < sizeof types / sizeof types[0]; it++) {
        pvr_volume *vt, *vf;
        double range[2], wlo[3], whi[3];
        int ib, is, pre;
        make_pair(types[it], dims, sp, field, &vt, &vf);
        pvr_volume_range(vt, range);
        for (ib = 0; ib < 2; ib++) {
            pvr_brick *bt = brick_of(vt, boxes[ib][0], boxes[ib][1], range);
            pvr_brick *bf = brick_of(vf, boxes[ib][0], boxes[ib][1], range);
            pvr_brick_volume_box(bt, wlo, whi);
            for (is = 0; is < 3; is++)
                for (pre = 0; pre < 2; pre++) {
                    pvr_tf *tf;
                    pvr_camera cam;
                    pvr_render_params rp;
                    pvr_image *i1, *i2;
                    pvr_err e;
                    double d;
                    pvr_tf_preset(pre ? "opaque" : "transparent", &tf);
                    pvr_camera_orbit(&cam, wlo, whi, 30 + 50 * is, 20 - 15 * pre, 1.2, 30, 0, 48, 40);
                    pvr_render_params_default(&rp);
                    rp.shading = sh[is];
                    rp.preintegrate = pre;
                    rp.rate = 1.5;
                    pvr_image_create(48, 40, &i1);
                    pvr_image_create(48, 40, &i2);
                    cr_assert_eq(pvr_render_brick(bt, tf, &cam, &rp, i1, NULL, &e), PVR_OK, "%s", e.msg);
                    cr_assert_eq(pvr_render_brick(bf, tf, &cam, &rp, i2, NULL, &e), PVR_OK, "%s", e.msg);
                    d = pvr_image_max_abs_diff(i1, i2);
                    cr_expect(d <= 1e-5, "%s box %d %s preint %d: image differs from the float32 copy by %g",
                              pvr_voxel_type_name(types[it]), ib, pvr_shading_name(sh[is]), pre, d);
                    pvr_image_destroy(i1);
                    pvr_image_destroy(i2);
                    pvr_tf_destroy(tf);
                }
            pvr_brick_destroy(bt);
            pvr_brick_destroy(bf);
        }
        pvr_volume_destroy(vt);
        pvr_volume_destroy(vf);
    }
}

/* The stored box of an owned box, copied out of a volume in its type. */
static void *stored_box(const pvr_volume *v, const int lo[3], const int hi[3])
{
    int d[3], slo[3], shi[3], i, j, k;
    size_t es = pvr_voxel_size(pvr_volume_type(v)), m = 0;
    char *out;
    const char *src = pvr_volume_cdata(v);
    pvr_volume_dims(v, d);
    pvr_brick_stored_box(lo, hi, d, slo, shi);
    out = malloc(es * (size_t)(shi[0] - slo[0] + 1) * (size_t)(shi[1] - slo[1] + 1) * (size_t)(shi[2] - slo[2] + 1));
    cr_assert(out);
    for (k = slo[2]; k <= shi[2]; k++)
        for (j = slo[1]; j <= shi[1]; j++)
            for (i = slo[0]; i <= shi[0]; i++, m += es)
                memcpy(out + m, src + es * ((size_t)i + (size_t)d[0] * ((size_t)j + (size_t)d[1] * (size_t)k)), es);
    return out;
}

typedef struct rows {
    const char *data;
    size_t row, ny;
    int slo[3], calls, fail_at;
} rows;

static pvr_status row_fn(void *user, int y, int z, void *dst)
{
    rows *r = user;
    if (r->calls++ == r->fail_at) return PVR_EIO;
    memcpy(dst, r->data + ((size_t)(y - r->slo[1]) + r->ny * (size_t)(z - r->slo[2])) * r->row, r->row);
    return PVR_OK;
}

/* pvr_brick_create_from_typed and _from_rows give the volume path's image
 * bitwise; a failing row callback fails the creation with its status. */
Test(types, typed_and_row_paths_equal_the_volume_path)
{
    const int dims[3] = {40, 38, 42}, lo[3] = {5, 0, 12}, hi[3] = {26, 37, 33};
    const double sp[3] = {1.0, 0.8, 1.3}, org[3] = {0, 0, 0};
    size_t it;
    for (it = 0; it < 4; it++) {
        pvr_voxel_type t = it < 3 ? types[it] : PVR_FLOAT32;
        pvr_volume *vt, *vf;
        pvr_brick *b0, *b1, *b2, *b3 = NULL;
        double range[2], wlo[3], whi[3];
        void *box;
        rows r;
        int slo[3], shi[3], is;
        pvr_err e;
        make_pair(t == PVR_FLOAT32 ? PVR_UINT8 : t, dims, sp, field, &vt, &vf);
        if (t == PVR_FLOAT32) {
            pvr_volume_destroy(vt);
            vt = vf;
            vf = NULL;
        }
        pvr_volume_range(vt, range);
        b0 = brick_of(vt, lo, hi, range);
        box = stored_box(vt, lo, hi);
        cr_assert_eq(pvr_brick_create_from_typed(dims, sp, org, range, lo, hi, t, box, &b1, &e), PVR_OK, "%s", e.msg);
        pvr_brick_stored_box(lo, hi, dims, slo, shi);
        r.data = box;
        r.row = pvr_voxel_size(t) * (size_t)(shi[0] - slo[0] + 1);
        r.ny = (size_t)(shi[1] - slo[1] + 1);
        memcpy(r.slo, slo, sizeof slo);
        r.calls = 0;
        r.fail_at = -1;
        cr_assert_eq(pvr_brick_create_from_rows(dims, sp, org, range, lo, hi, t, row_fn, &r, &b2, &e), PVR_OK, "%s",
                     e.msg);
        cr_expect_eq(r.calls, (shi[1] - slo[1] + 1) * (shi[2] - slo[2] + 1), "every row exactly once");
        r.calls = 0;
        r.fail_at = 17;
        cr_expect_eq(pvr_brick_create_from_rows(dims, sp, org, range, lo, hi, t, row_fn, &r, &b3, &e), PVR_EIO);
        cr_expect(b3 == NULL);
        pvr_brick_volume_box(b0, wlo, whi);
        for (is = 0; is < 3; is++) {
            pvr_tf *tf;
            pvr_camera cam;
            pvr_render_params rp;
            pvr_image *i0, *i1, *i2;
            pvr_tf_preset("transparent", &tf);
            pvr_camera_orbit(&cam, wlo, whi, 70, 25, 1, 30, 0, 40, 40);
            pvr_render_params_default(&rp);
            rp.shading = (pvr_shading)is;
            pvr_image_create(40, 40, &i0);
            pvr_image_create(40, 40, &i1);
            pvr_image_create(40, 40, &i2);
            cr_assert_eq(pvr_render_brick(b0, tf, &cam, &rp, i0, NULL, &e), PVR_OK);
            cr_assert_eq(pvr_render_brick(b1, tf, &cam, &rp, i1, NULL, &e), PVR_OK);
            cr_assert_eq(pvr_render_brick(b2, tf, &cam, &rp, i2, NULL, &e), PVR_OK);
            cr_expect(pvr_image_max_abs_diff(i0, i1) == 0 && pvr_image_max_abs_diff(i0, i2) == 0,
                      "%s %s: typed %g, rows %g", pvr_voxel_type_name(t), pvr_shading_name(rp.shading),
                      pvr_image_max_abs_diff(i0, i1), pvr_image_max_abs_diff(i0, i2));
            pvr_image_destroy(i0);
            pvr_image_destroy(i1);
            pvr_image_destroy(i2);
            pvr_tf_destroy(tf);
        }
        free(box);
        pvr_brick_destroy(b0);
        pvr_brick_destroy(b1);
        pvr_brick_destroy(b2);
        pvr_volume_destroy(vt);
        pvr_volume_destroy(vf);
    }
}

static double f_lin(pvr_voxel_type t, int i, int j, int k)
{
    double base = t == PVR_INT16 ? -60 : 20; /* the field spans base - 16 .. base + 42 */
    return base + 3.0 * i - 2.0 * j + 1.0 * k;
}

/* A linear field is interpolated exactly, and so is its gradient, for every
 * type and at every point including the faces (one-sided differences: the
 * storage's replicated face layer and the face factor). */
Test(types, gradient_exact_on_a_linear_field_every_type)
{
    const int dims[3] = {11, 9, 13}, lo[3] = {0, 0, 0}, hi[3] = {10, 8, 12};
    const double sp[3] = {0.5, 1.0, 2.0};
    size_t it;
    for (it = 0; it < 4; it++) {
        pvr_voxel_type t = it < 3 ? types[it] : PVR_FLOAT32;
        pvr_volume *vt, *vf;
        pvr_brick *b;
        double range[2];
        int n;
        make_pair(t, dims, sp, f_lin, &vt, &vf);
        pvr_volume_range(vt, range);
        b = brick_of(vt, lo, hi, range);
        srand(3);
        for (n = 0; n < 3000; n++) {
            double p[3], v, g[3], tol = 1e-5 * (range[1] - range[0]);
            int a;
            for (a = 0; a < 3; a++) p[a] = (dims[a] - 1) * (double)rand() / RAND_MAX;
            if (n < 8)
                for (a = 0; a < 3; a++) p[a] = (n >> a) & 1 ? dims[a] - 1 : 0;
            if (n >= 8 && n < 20) p[n % 3] = n & 1 ? dims[n % 3] - 1 : 0; /* on one face */
            cr_assert_eq(pvr_brick_sample(b, p, &v, g), PVR_OK);
            cr_expect(fabs(v - (f_lin(t, 0, 0, 0) + 3 * p[0] - 2 * p[1] + p[2])) <= tol, "%s: value at %g %g %g: %g",
                      pvr_voxel_type_name(t), p[0], p[1], p[2], v);
            cr_expect(fabs(g[0] - 3.0 / sp[0]) <= tol && fabs(g[1] + 2.0 / sp[1]) <= tol && fabs(g[2] - 1.0 / sp[2]) <= tol,
                      "%s: gradient at %g %g %g: %g %g %g", pvr_voxel_type_name(t), p[0], p[1], p[2], g[0], g[1], g[2]);
        }
        pvr_brick_destroy(b);
        pvr_volume_destroy(vt);
        pvr_volume_destroy(vf);
    }
}

/* A brick holds its voxels in their own size plus little: no float copy,
 * no per-voxel gradient; gouraud adds 2 bytes per voxel. (The bounds are
 * the issue's: 3.5 B/voxel for uint8, 5 for 16 bits, 7 for float32, with
 * either shading; a 128^3 volume, where ghosts and padding cost ~5%.) */
Test(types, bytes_per_voxel)
{
    const int dims[3] = {128, 128, 128}, lo[3] = {0, 0, 0}, hi[3] = {127, 127, 127};
    const pvr_voxel_type all[] = {PVR_UINT8, PVR_INT16, PVR_UINT16, PVR_FLOAT32};
    const double bound[] = {3.5, 5, 5, 7};
    size_t it;
    for (it = 0; it < 4; it++) {
        pvr_volume *v;
        pvr_brick *b;
        pvr_tf *tf;
        pvr_camera cam;
        pvr_render_params rp;
        pvr_image *img;
        pvr_err e;
        double wlo[3], whi[3], nv = 128.0 * 128 * 128, phong, gouraud;
        cr_assert_eq(pvr_volume_create(all[it], dims, NULL, NULL, &v, &e), PVR_OK);
        memset(pvr_volume_data(v), 1, pvr_volume_bytes(v) / 2); /* two values: a non-empty range */
        pvr_volume_touch(v);
        b = brick_of(v, lo, hi, NULL);
        pvr_tf_preset("transparent", &tf);
        pvr_brick_volume_box(b, wlo, whi);
        pvr_camera_orbit(&cam, wlo, whi, 10, 10, 1, 30, 0, 16, 16);
        pvr_render_params_default(&rp);
        pvr_image_create(16, 16, &img);
        cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e), PVR_OK);
        phong = pvr_brick_bytes(b) / nv;
        rp.shading = PVR_SHADE_GOURAUD;
        cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e), PVR_OK);
        gouraud = pvr_brick_bytes(b) / nv;
        cr_expect(phong >= pvr_voxel_size(all[it]) && phong <= pvr_voxel_size(all[it]) * 1.1,
                  "%s phong: %g bytes per voxel", pvr_voxel_type_name(all[it]), phong);
        cr_expect(gouraud <= bound[it] && gouraud >= phong + 2, "%s gouraud: %g bytes per voxel",
                  pvr_voxel_type_name(all[it]), gouraud);
        cr_expect_eq(pvr_brick_bytes(NULL), 0);
        pvr_image_destroy(img);
        pvr_tf_destroy(tf);
        pvr_brick_destroy(b);
        pvr_volume_destroy(v);
    }
}
