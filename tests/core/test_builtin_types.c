/* test_builtin_types.c - builtin:ml:N:TYPE and builtin:shells:N:TYPE: every
 * voxel equals the analytic function quantized as include/pvr/volume.h
 * documents it, recomputed here from pvr_marschner_lobb / pvr_shells and
 * the documented geometry (origin -1, spacing 2/(N-1)); bad types are
 * refused by name; the float32 default is unchanged. */
#include <criterion/criterion.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "pvr/pvr.h"

typedef double (*field_fn)(double, double, double);

/* The documented quantization of v (analytic range [0,1]) for each type. */
static double expect_q(pvr_voxel_type t, double v)
{
    if (t == PVR_FLOAT32) return (double)(float)v;
    if (v < 0) v = 0;
    if (v > 1) v = 1;
    if (t == PVR_UINT8) return round(v * 255.0);
    if (t == PVR_UINT16) return round(v * 65535.0);
    return round(v * 65535.0) - 32768.0; /* int16: [0,1] -> [-32768, 32767] */
}

/* Opens NAME:N:TYPE and compares every voxel; returns the volume's [min, max]. */
static void check_all(const char *name, field_fn f, int n, pvr_voxel_type t, double mm[2])
{
    char spec[64];
    pvr_volume *v = NULL;
    pvr_err e;
    int d[3], i, j, k, bad = 0;
    double sp[3], org[3], h = 2.0 / (n - 1);
    snprintf(spec, sizeof spec, "%s:%d:%s", name, n, pvr_voxel_type_name(t));
    cr_assert_eq(pvr_volume_open(spec, &v, &e), PVR_OK, "%s: %s", spec, e.msg);
    cr_assert_eq(pvr_volume_type(v), t, "%s", spec);
    pvr_volume_dims(v, d);
    pvr_volume_spacing(v, sp);
    pvr_volume_origin(v, org);
    cr_assert(d[0] == n && d[1] == n && d[2] == n, "%s", spec);
    cr_assert_eq(pvr_volume_bytes(v), (size_t)n * n * n * pvr_voxel_size(t), "%s", spec);
    for (i = 0; i < 3; i++) {
        cr_expect(sp[i] == h, "%s: spacing %g", spec, sp[i]);
        cr_expect(org[i] == -1.0, "%s: origin %g", spec, org[i]);
    }
    mm[0] = INFINITY;
    mm[1] = -INFINITY;
    for (k = 0; k < n; k++)
        for (j = 0; j < n; j++)
            for (i = 0; i < n; i++) {
                double got = pvr_volume_get(v, i, j, k);
                double want = expect_q(t, f(-1 + i * h, -1 + j * h, -1 + k * h));
                if (got != want && bad++ < 5)
                    cr_expect(0, "%s voxel (%d,%d,%d): %.9g, want %.9g", spec, i, j, k, got, want);
                if (got < mm[0]) mm[0] = got;
                if (got > mm[1]) mm[1] = got;
            }
    cr_expect_eq(bad, 0, "%s: %d voxels differ", spec, bad);
    pvr_volume_destroy(v);
}

Test(builtin_types, every_voxel_is_the_quantized_function)
{
    static const pvr_voxel_type types[] = {PVR_UINT8, PVR_INT16, PVR_UINT16, PVR_FLOAT32};
    static const int sizes[] = {2, 32, 33};
    double mm[2];
    size_t t, s;
    for (t = 0; t < 4; t++)
        for (s = 0; s < 3; s++) {
            check_all("builtin:ml", pvr_marschner_lobb, sizes[s], types[t], mm);
            check_all("builtin:shells", pvr_shells, sizes[s], types[t], mm);
        }
}

/* Hand values: ML(0,0,0) = 0.6 exactly (test_basics checks the closed
 * form), voxel (20,20,20) of N = 41; shells are 1 at the centre (voxel 16
 * of N = 33) and 0 outside the unit sphere (the corners). */
Test(builtin_types, hand_computed_voxels_and_full_range)
{
    pvr_volume *v;
    pvr_err e;
    cr_assert_eq(pvr_volume_open("builtin:ml:41:uint8", &v, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(((const uint8_t *)pvr_volume_cdata(v))[20 + 41 * (20 + 41 * 20)], 153); /* 0.6 * 255 */
    pvr_volume_destroy(v);
    cr_assert_eq(pvr_volume_open("builtin:ml:41:uint16", &v, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(((const uint16_t *)pvr_volume_cdata(v))[20 + 41 * (20 + 41 * 20)], 39321); /* 0.6 * 65535 */
    pvr_volume_destroy(v);
    cr_assert_eq(pvr_volume_open("builtin:ml:41:int16", &v, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(((const int16_t *)pvr_volume_cdata(v))[20 + 41 * (20 + 41 * 20)], 39321 - 32768);
    pvr_volume_destroy(v);

    cr_assert_eq(pvr_volume_open("builtin:shells:33:uint8", &v, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(pvr_volume_get(v, 16, 16, 16), 255.0);
    cr_expect_eq(pvr_volume_get(v, 0, 0, 0), 0.0);
    pvr_volume_destroy(v);
    cr_assert_eq(pvr_volume_open("builtin:shells:33:uint16", &v, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(pvr_volume_get(v, 16, 16, 16), 65535.0);
    cr_expect_eq(pvr_volume_get(v, 32, 0, 32), 0.0);
    pvr_volume_destroy(v);
    cr_assert_eq(pvr_volume_open("builtin:shells:33:int16", &v, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(pvr_volume_get(v, 16, 16, 16), 32767.0);
    cr_expect_eq(pvr_volume_get(v, 0, 32, 0), -32768.0);
    pvr_volume_destroy(v);
}

Test(builtin_types, float32_default_is_unchanged)
{
    static const char *const specs[] = {"builtin:ml:33", "builtin:ml:33:float32", "builtin:ml:33:float"};
    pvr_volume *ref, *v;
    pvr_err e;
    size_t s, i, nv = 33u * 33u * 33u;
    const float *rd;
    double h = 2.0 / 32;
    cr_assert_eq(pvr_volume_marschner_lobb(33, &ref, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_volume_type(ref), PVR_FLOAT32);
    rd = pvr_volume_cdata(ref);
    for (i = 0; i < nv; i++) { /* the float of the function, unquantized */
        size_t x = i % 33, y = i / 33 % 33, z = i / (33 * 33);
        if (rd[i] != (float)pvr_marschner_lobb(-1 + x * h, -1 + y * h, -1 + z * h)) {
            cr_expect(0, "voxel %zu: %.9g", i, rd[i]);
            break;
        }
    }
    for (s = 0; s < 3; s++) {
        cr_assert_eq(pvr_volume_open(specs[s], &v, &e), PVR_OK, "%s: %s", specs[s], e.msg);
        cr_expect_eq(pvr_volume_type(v), PVR_FLOAT32, "%s", specs[s]);
        cr_assert_eq(pvr_volume_bytes(v), pvr_volume_bytes(ref));
        cr_expect(memcmp(pvr_volume_cdata(v), rd, pvr_volume_bytes(ref)) == 0, "%s differs", specs[s]);
        pvr_volume_destroy(v);
    }
    pvr_volume_destroy(ref);
    cr_assert_eq(pvr_volume_shells(17, &ref, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_volume_open("builtin:shells:17", &v, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(pvr_volume_type(v), PVR_FLOAT32);
    cr_expect(memcmp(pvr_volume_cdata(v), pvr_volume_cdata(ref), pvr_volume_bytes(ref)) == 0);
    pvr_volume_destroy(v);
    pvr_volume_destroy(ref);
}

Test(builtin_types, bad_type_is_refused_by_name)
{
    static const struct { const char *spec, *needle; } bad[] = {
        {"builtin:ml:16:uint32", "'uint32'"},     {"builtin:ml:16:", "''"},
        {"builtin:shells:16:int8", "'int8'"},     {"builtin:ml:16:uint8:x", "'uint8:x'"},
        {"builtin:ml:16:UINT8", "'UINT8'"},       {"builtin:shells:8:double", "'double'"},
    };
    pvr_volume *v;
    pvr_err e;
    size_t i;
    for (i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        v = (pvr_volume *)1;
        memset(&e, 0, sizeof e);
        cr_expect_eq(pvr_volume_open(bad[i].spec, &v, &e), PVR_EINVAL, "%s", bad[i].spec);
        cr_expect_null(v, "%s", bad[i].spec);
        cr_expect(strstr(e.msg, bad[i].needle) != NULL, "%s: message '%s' does not name %s", bad[i].spec, e.msg,
                  bad[i].needle);
        cr_expect(strstr(e.msg, "voxel type") != NULL, "%s: '%s'", bad[i].spec, e.msg);
    }
    /* the size is still checked first, and named alone */
    cr_expect_eq(pvr_volume_open("builtin:ml:1:uint8", &v, &e), PVR_EINVAL);
    cr_expect(strstr(e.msg, "size '1'") != NULL, "%s", e.msg);
    cr_expect_eq(pvr_volume_open("builtin:ml:x:uint8", &v, &e), PVR_EINVAL);
    cr_expect(strstr(e.msg, "size 'x'") != NULL, "%s", e.msg);
}
