/*
 * test_raw.c - pvr_volume_read_raw and pvr_raw_spec_parse: each type in
 * both byte orders against the analytic signal, exact-size rules, and
 * every malformed spec field.
 */
#include <criterion/criterion.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include "tio.h"

TestSuite(raw, .init = tio_setup, .fini = tio_teardown, .timeout = 60);

static const int D[3] = {6, 5, 4};

static void raw_write(const char *name, pvr_voxel_type t, int big, long delta, char *p)
{
    size_t len;
    unsigned char *v = tio_voxels(t, D, big, &len);
    tio_path(p, name);
    if (delta > 0) {
        unsigned char *w = realloc(v, len + (size_t)delta);
        cr_assert(w);
        v = w;
        memset(v + len, 0xab, (size_t)delta);
    }
    tio_write_file(p, v, (size_t)((long)len + delta), "wb");
    free(v);
}

Test(raw, each_type_both_orders)
{
    char p[TIO_PATH_MAX];
    const double sp[3] = {0.5, 1.0, 2.0};
    int t, big;
    for (big = 0; big < 2; big++)
        for (t = PVR_UINT8; t <= PVR_FLOAT32; t++) {
            pvr_volume *v = NULL;
            pvr_err err = {""};
            double got[3];
            raw_write("v.raw", (pvr_voxel_type)t, big, 0, p);
            cr_assert_eq(pvr_volume_read_raw(p, D, (pvr_voxel_type)t, big ? PVR_BIG_ENDIAN : PVR_LITTLE_ENDIAN, sp,
                                             &v, &err),
                         PVR_OK, "%s", err.msg);
            cr_expect(tio_check_volume(v, (pvr_voxel_type)t, D), "type %d big %d", t, big);
            pvr_volume_spacing(v, got);
            cr_expect(got[0] == 0.5 && got[1] == 1.0 && got[2] == 2.0);
            pvr_volume_destroy(v);
        }
}

Test(raw, default_spacing)
{
    char p[TIO_PATH_MAX];
    pvr_volume *v = NULL;
    double s[3], o[3];
    raw_write("d.raw", PVR_UINT8, 0, 0, p);
    cr_assert_eq(pvr_volume_read_raw(p, D, PVR_UINT8, PVR_LITTLE_ENDIAN, NULL, &v, NULL), PVR_OK);
    pvr_volume_spacing(v, s);
    pvr_volume_origin(v, o);
    cr_expect(s[0] == 1 && s[1] == 1 && s[2] == 1 && o[0] == 0 && o[1] == 0 && o[2] == 0);
    pvr_volume_destroy(v);
}

static void raw_fail(const char *p, const int *d, pvr_voxel_type t, const double *sp, pvr_status want,
                     const char *needle)
{
    pvr_volume *v = (pvr_volume *)1;
    pvr_err err = {""};
    pvr_status s = pvr_volume_read_raw(p, d, t, PVR_LITTLE_ENDIAN, sp, &v, &err);
    cr_expect_eq(s, want, "got %s want %s (%s)", pvr_status_name(s), pvr_status_name(want), err.msg);
    cr_expect_null(v);
    cr_expect(err.msg[0]);
    if (needle) cr_expect(strstr(err.msg, needle), "'%s' lacks '%s'", err.msg, needle);
}

Test(raw, size_must_match)
{
    char p[TIO_PATH_MAX];
    raw_write("short.raw", PVR_INT16, 0, -1, p);
    raw_fail(p, D, PVR_INT16, NULL, PVR_ETRUNCATED, "short.raw");
    raw_write("long.raw", PVR_INT16, 0, 1, p);
    raw_fail(p, D, PVR_INT16, NULL, PVR_EFORMAT, "long.raw");
    raw_write("empty.raw", PVR_UINT8, 0, -(6 * 5 * 4), p);
    raw_fail(p, D, PVR_UINT8, NULL, PVR_ETRUNCATED, NULL);
}

Test(raw, bad_arguments)
{
    char p[TIO_PATH_MAX];
    const int d1[3] = {6, 1, 4}, d0[3] = {0, 5, 4}, dn[3] = {6, 5, -3};
    const double sp0[3] = {1, 0, 1}, spn[3] = {1, 1, -1};
    const int huge[3] = {100000, 100000, 100000};
    pvr_volume *v;
    raw_write("a.raw", PVR_UINT8, 0, 0, p);
    raw_fail(tio_path(p, "missing.raw"), D, PVR_UINT8, NULL, PVR_ENOENT, "missing.raw");
    tio_path(p, "a.raw");
    raw_fail(p, d1, PVR_UINT8, NULL, PVR_EINVAL, "axis y");
    raw_fail(p, d0, PVR_UINT8, NULL, PVR_EINVAL, "axis x");
    raw_fail(p, dn, PVR_UINT8, NULL, PVR_EINVAL, "axis z");
    raw_fail(p, D, PVR_UINT8, sp0, PVR_EINVAL, "spacing y");
    raw_fail(p, D, PVR_UINT8, spn, PVR_EINVAL, "spacing z");
    raw_fail(p, D, (pvr_voxel_type)17, NULL, PVR_EINVAL, "type");
    /* Checked before the file is even opened, so nothing is allocated. */
    raw_fail(p, huge, PVR_FLOAT32, NULL, PVR_EOVERFLOW, NULL);
    raw_fail(tio_dir(), D, PVR_UINT8, NULL, PVR_EIO, "directory");
    cr_expect_eq(pvr_volume_read_raw(NULL, D, PVR_UINT8, PVR_LITTLE_ENDIAN, NULL, &v, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_read_raw(p, NULL, PVR_UINT8, PVR_LITTLE_ENDIAN, NULL, &v, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_read_raw(p, D, PVR_UINT8, PVR_LITTLE_ENDIAN, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_read_raw(p, D, PVR_UINT8, (pvr_endian)7, NULL, &v, NULL), PVR_EINVAL);
}

/* --- spec parsing --------------------------------------------------------- */

struct good_spec {
    const char *s;
    int d[3];
    pvr_voxel_type t;
    double sp[3];
    pvr_endian e;
};

Test(raw, spec_good)
{
    static const struct good_spec g[] = {
        {"64x64x93:int16:3.2,3.2,1.5", {64, 64, 93}, PVR_INT16, {3.2, 3.2, 1.5}, PVR_LITTLE_ENDIAN},
        {"256x256x256:uint8", {256, 256, 256}, PVR_UINT8, {1, 1, 1}, PVR_LITTLE_ENDIAN},
        {"2x3x4:float:0.25", {2, 3, 4}, PVR_FLOAT32, {0.25, 0.25, 0.25}, PVR_LITTLE_ENDIAN},
        {"2x3x4:u16:be", {2, 3, 4}, PVR_UINT16, {1, 1, 1}, PVR_BIG_ENDIAN},
        {"10x20x30:ushort:1,2e-1,3:le", {10, 20, 30}, PVR_UINT16, {1, 0.2, 3}, PVR_LITTLE_ENDIAN},
        {"10x20x30:float32:5:be", {10, 20, 30}, PVR_FLOAT32, {5, 5, 5}, PVR_BIG_ENDIAN},
        {"2048x2048x2048:uint8", {2048, 2048, 2048}, PVR_UINT8, {1, 1, 1}, PVR_LITTLE_ENDIAN},
    };
    size_t i;
    for (i = 0; i < sizeof g / sizeof g[0]; i++) {
        int d[3] = {0, 0, 0}, a;
        pvr_voxel_type t = (pvr_voxel_type)99;
        double sp[3] = {0, 0, 0};
        pvr_endian e = (pvr_endian)99;
        pvr_err err = {""};
        cr_assert_eq(pvr_raw_spec_parse(g[i].s, d, &t, sp, &e, &err), PVR_OK, "%s: %s", g[i].s, err.msg);
        for (a = 0; a < 3; a++) {
            cr_expect_eq(d[a], g[i].d[a], "%s", g[i].s);
            cr_expect_float_eq(sp[a], g[i].sp[a], 1e-15, "%s", g[i].s);
        }
        cr_expect_eq(t, g[i].t, "%s", g[i].s);
        cr_expect_eq(e, g[i].e, "%s", g[i].s);
    }
}

Test(raw, spec_then_read)
{
    char p[TIO_PATH_MAX];
    int d[3];
    pvr_voxel_type t;
    double sp[3];
    pvr_endian e;
    pvr_volume *v;
    cr_assert_eq(pvr_raw_spec_parse("6x5x4:int16:2:be", d, &t, sp, &e, NULL), PVR_OK);
    raw_write("s.raw", PVR_INT16, 1, 0, p);
    cr_assert_eq(pvr_volume_read_raw(p, d, t, e, sp, &v, NULL), PVR_OK);
    cr_expect(tio_check_volume(v, PVR_INT16, D));
    pvr_volume_destroy(v);
}

struct bad_spec {
    const char *s;
    pvr_status want;
    const char *needle;
};

Test(raw, spec_bad)
{
    static const struct bad_spec b[] = {
        {"", PVR_EINVAL, NULL},
        {"64x64x93", PVR_EINVAL, NULL},
        {"64x64:int16", PVR_EINVAL, "XxYxZ"},
        {"64x64x93x2:int16", PVR_EINVAL, "XxYxZ"},
        {"64x64x0:int16", PVR_EINVAL, "axis z"},
        {"1x64x64:int16", PVR_EINVAL, "axis x"},
        {"4x-4x4:uint8", PVR_EINVAL, "axis y"},
        {"4x+4x4:uint8", PVR_EINVAL, "axis y"},
        {"4x 4x4:uint8", PVR_EINVAL, "axis y"},
        {"4xx4:uint8", PVR_EINVAL, "axis y"},
        {"4x4.5x4:uint8", PVR_EINVAL, "axis y"},
        {"ax4x4:uint8", PVR_EINVAL, "axis x"},
        {"4x4x4:double", PVR_EINVAL, "type 'double'"},
        {"4x4x4:", PVR_EINVAL, "empty"},
        {"4x4x4:int32", PVR_EINVAL, "type"},
        {"4x4x4:int16:0", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:-1", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:nan", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:inf", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:1e999", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:abc", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:1,2", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:1,2,3,4", PVR_EINVAL, "spacing"},
        {"4x4x4:int16:1,,3", PVR_EINVAL, "spacing y"},
        {"4x4x4:int16:1,2,0", PVR_EINVAL, "spacing z"},
        {"4x4x4:int16:1:2", PVR_EINVAL, NULL},
        {"4x4x4:int16:be:1", PVR_EINVAL, "last"},
        {"4x4x4:int16:le:be", PVR_EINVAL, "last"},
        {"4x4x4:int16:1:xe", PVR_EINVAL, NULL},
        {"4x4x4:int16:1:le:", PVR_EINVAL, NULL},
        {"100000x100000x100000:uint8", PVR_EOVERFLOW, NULL},
        {"99999999999x2x2:uint8", PVR_EOVERFLOW, "axis x"},
        {"2x2x99999999999999999999999999:uint8", PVR_EOVERFLOW, "axis z"},
    };
    size_t i;
    for (i = 0; i < sizeof b / sizeof b[0]; i++) {
        int d[3] = {-7, -7, -7};
        pvr_voxel_type t = (pvr_voxel_type)99;
        double sp[3];
        pvr_endian e;
        pvr_err err = {""};
        pvr_status s = pvr_raw_spec_parse(b[i].s, d, &t, sp, &e, &err);
        cr_expect_eq(s, b[i].want, "'%s': got %s want %s (%s)", b[i].s, pvr_status_name(s),
                     pvr_status_name(b[i].want), err.msg);
        cr_expect(err.msg[0], "'%s': no message", b[i].s);
        if (b[i].needle) cr_expect(strstr(err.msg, b[i].needle), "'%s': '%s' lacks '%s'", b[i].s, err.msg, b[i].needle);
        cr_expect(d[0] == -7 && t == (pvr_voxel_type)99, "'%s': outputs changed on failure", b[i].s);
    }
    cr_expect_eq(pvr_raw_spec_parse(NULL, (int[3]){0}, &(pvr_voxel_type){0}, NULL, NULL, NULL), PVR_EINVAL);
}

/* A FIFO or a character device as the raw file: refused at once, naming
 * what it is, never read from (before, a FIFO blocked the reader forever
 * and /dev/zero was read). The suite's timeout bounds a regression. */
Test(raw, fifo_and_devices_refused_unread)
{
    char p[TIO_PATH_MAX];
    const int d[3] = {2, 2, 2};
    pvr_volume *v = (pvr_volume *)1;
    pvr_err err = {""};
    tio_path(p, "pipe.raw");
    cr_assert_eq(mkfifo(p, 0600), 0);
    cr_expect_eq(pvr_volume_read_raw(p, d, PVR_UINT8, PVR_LITTLE_ENDIAN, NULL, &v, &err), PVR_EIO);
    cr_expect_null(v);
    cr_expect(strstr(err.msg, "FIFO") && strstr(err.msg, "pipe.raw"), "%s", err.msg);
    v = (pvr_volume *)1;
    cr_expect_eq(pvr_volume_read_raw("/dev/zero", d, PVR_UINT8, PVR_LITTLE_ENDIAN, NULL, &v, &err), PVR_EIO);
    cr_expect_null(v);
    cr_expect(strstr(err.msg, "character device") && strstr(err.msg, "/dev/zero"), "%s", err.msg);
    cr_expect_eq(pvr_volume_read_raw(tio_dir(), d, PVR_UINT8, PVR_LITTLE_ENDIAN, NULL, &v, &err), PVR_EIO);
    cr_expect(strstr(err.msg, "directory") != NULL, "%s", err.msg);
}
