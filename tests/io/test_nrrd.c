/*
 * test_nrrd.c - pvr_volume_read_nrrd: every accepted type and encoding in
 * attached and detached form, both byte orders, geometry fields, the
 * embedded dataset against its raw bytes, and each bad-input status.
 * Fixtures are written at test time into a private temp folder; the truth
 * is the analytic signal tio_value (tio.h), never the reader's output.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "tio.h"

TestSuite(nrrd, .init = tio_setup, .fini = tio_teardown, .timeout = 60);

static const char *nrrd_type_name(pvr_voxel_type t, int alias)
{
    static const char *const std_names[] = {"uint8", "int16", "uint16", "float"};
    static const char *const aliases[] = {"uchar", "short", "ushort", "float"};
    return alias ? aliases[t] : std_names[t];
}

/* Writes an NRRD with the analytic voxels. encoding "raw" or "gzip";
 * detached: header in name, data in name + ".data". extra: more header
 * lines (may be ""). */
static void nrrd_write(const char *name, pvr_voxel_type t, const int d[3], int big, const char *encoding,
                       int detached, int alias, const char *extra, char *path_out)
{
    char hdr[2048], dpath[TIO_PATH_MAX], dname[256];
    size_t len;
    void *vox = tio_voxels(t, d, big, &len);
    int n;
    tio_path(path_out, name);
    snprintf(dname, sizeof dname, "%s.data", name);
    n = snprintf(hdr, sizeof hdr,
                 "NRRD0004\n# test fixture\ntype: %s\ndimension: 3\nsizes: %d %d %d\n%s%sencoding: %s\n%s%s%s",
                 nrrd_type_name(t, alias), d[0], d[1], d[2], extra,
                 pvr_voxel_size(t) > 1 ? (big ? "endian: big\n" : "endian: little\n") : "", encoding,
                 detached ? "data file: " : "", detached ? dname : "", detached ? "\n" : "\n");
    cr_assert(n > 0 && (size_t)n < sizeof hdr);
    tio_write_file(path_out, hdr, strlen(hdr), "wb");
    if (detached) tio_path(dpath, dname);
    else strcpy(dpath, path_out);
    if (detached) tio_write_file(dpath, "", 0, "wb");
    if (strncmp(encoding, "gz", 2) == 0) tio_append_gz(dpath, vox, len);
    else tio_write_file(dpath, vox, len, "ab");
    free(vox);
}

static void expect_ok(const char *path, pvr_voxel_type t, const int d[3])
{
    pvr_volume *v = NULL;
    pvr_err err = {""};
    pvr_status s = pvr_volume_read_nrrd(path, &v, &err);
    cr_assert_eq(s, PVR_OK, "%s: %s (%s)", path, pvr_status_name(s), err.msg);
    cr_assert(tio_check_volume(v, t, d), "%s: voxels differ from the analytic signal", path);
    pvr_volume_destroy(v);
}

static pvr_status expect_fail(const char *path, pvr_status want, const char *needle)
{
    pvr_volume *v = (pvr_volume *)1;
    pvr_err err = {""};
    pvr_status s = pvr_volume_read_nrrd(path, &v, &err);
    cr_expect_eq(s, want, "%s: got %s, want %s (%s)", path, pvr_status_name(s), pvr_status_name(want), err.msg);
    cr_expect_null(v, "output not cleared on failure");
    cr_expect(err.msg[0] != '\0', "no error message");
    if (needle) cr_expect(strstr(err.msg, needle) != NULL, "message '%s' lacks '%s'", err.msg, needle);
    return s;
}

static const int D[3] = {5, 4, 3};

Test(nrrd, attached_raw_each_type_little)
{
    char p[TIO_PATH_MAX];
    int t;
    for (t = PVR_UINT8; t <= PVR_FLOAT32; t++) {
        nrrd_write("a.nrrd", (pvr_voxel_type)t, D, 0, "raw", 0, 0, "", p);
        expect_ok(p, (pvr_voxel_type)t, D);
    }
}

Test(nrrd, attached_raw_each_type_big_endian_and_aliases)
{
    char p[TIO_PATH_MAX];
    int t;
    for (t = PVR_UINT8; t <= PVR_FLOAT32; t++) {
        nrrd_write("b.nrrd", (pvr_voxel_type)t, D, 1, "raw", 0, 1, "", p);
        expect_ok(p, (pvr_voxel_type)t, D);
    }
}

Test(nrrd, attached_gzip_each_type_both_orders)
{
    char p[TIO_PATH_MAX];
    int t, big;
    for (big = 0; big < 2; big++)
        for (t = PVR_UINT8; t <= PVR_FLOAT32; t++) {
            nrrd_write("g.nrrd", (pvr_voxel_type)t, D, big, "gzip", 0, big, "", p);
            expect_ok(p, (pvr_voxel_type)t, D);
        }
}

Test(nrrd, detached_raw_and_gzip)
{
    char p[TIO_PATH_MAX];
    nrrd_write("d.nhdr", PVR_INT16, D, 1, "raw", 1, 0, "", p);
    expect_ok(p, PVR_INT16, D);
    nrrd_write("dg.nhdr", PVR_FLOAT32, D, 0, "gzip", 1, 0, "", p);
    expect_ok(p, PVR_FLOAT32, D);
    nrrd_write("dg2.nhdr", PVR_UINT16, D, 1, "gz", 1, 1, "", p); /* Teem's short name */
    expect_ok(p, PVR_UINT16, D);
}

Test(nrrd, detached_in_other_folder_relative_to_header)
{
    /* "data file" is relative to the header's folder, not the cwd. */
    char p[TIO_PATH_MAX];
    nrrd_write("rel.nhdr", PVR_UINT8, D, 0, "raw", 1, 0, "", p);
    cr_assert_eq(chdir("/"), 0);
    expect_ok(p, PVR_UINT8, D);
}

Test(nrrd, geometry_defaults)
{
    char p[TIO_PATH_MAX];
    pvr_volume *v;
    double sp[3], org[3];
    int a;
    nrrd_write("geo0.nrrd", PVR_UINT8, D, 0, "raw", 0, 0, "", p);
    cr_assert_eq(pvr_volume_read_nrrd(p, &v, NULL), PVR_OK);
    pvr_volume_spacing(v, sp);
    pvr_volume_origin(v, org);
    for (a = 0; a < 3; a++) {
        cr_expect_eq(sp[a], 1.0);
        cr_expect_eq(org[a], 0.0);
    }
    pvr_volume_destroy(v);
}

Test(nrrd, geometry_spacings_field)
{
    char p[TIO_PATH_MAX];
    pvr_volume *v;
    double sp[3], org[3];
    nrrd_write("geo1.nrrd", PVR_INT16, D, 0, "raw", 0, 0, "spacings: 0.5 2.25 nan\n", p);
    cr_assert_eq(pvr_volume_read_nrrd(p, &v, NULL), PVR_OK);
    pvr_volume_spacing(v, sp);
    pvr_volume_origin(v, org);
    cr_expect_eq(sp[0], 0.5);
    cr_expect_eq(sp[1], 2.25);
    cr_expect_eq(sp[2], 1.0, "nan spacing means unknown: 1");
    cr_expect_eq(org[0], 0.0);
    pvr_volume_destroy(v);
}

Test(nrrd, geometry_space_directions_and_origin)
{
    char p[TIO_PATH_MAX];
    pvr_volume *v;
    double sp[3], org[3];
    nrrd_write("geo2.nrrd", PVR_FLOAT32, D, 1, "gzip", 0, 0,
               "space: left-posterior-superior\nspace directions: (0.75,0,0) (0,1.5,0) (0,0,3)\n"
               "space origin: (-10.5,20,0.25)\n",
               p);
    cr_assert_eq(pvr_volume_read_nrrd(p, &v, NULL), PVR_OK);
    pvr_volume_spacing(v, sp);
    pvr_volume_origin(v, org);
    cr_expect_float_eq(sp[0], 0.75, 1e-12);
    cr_expect_float_eq(sp[1], 1.5, 1e-12);
    cr_expect_float_eq(sp[2], 3.0, 1e-12);
    cr_expect_eq(org[0], -10.5);
    cr_expect_eq(org[1], 20.0);
    cr_expect_eq(org[2], 0.25);
    cr_expect(tio_check_volume(v, PVR_FLOAT32, D));
    pvr_volume_destroy(v);
}

Test(nrrd, embedded_head_matches_raw)
{
    static const int hd[3] = {64, 64, 93};
    const double hs[3] = {3.2, 3.2, 1.5};
    pvr_volume *a = NULL, *b = NULL;
    pvr_err err = {""};
    double sp[3];
    int d[3], i;
    pvr_status s = pvr_volume_read_nrrd(PVR_SOURCE_DIR "/data/headsq_64x64x93_int16.nhdr", &a, &err);
    cr_assert_eq(s, PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_volume_type(a), PVR_INT16);
    pvr_volume_dims(a, d);
    cr_assert(d[0] == 64 && d[1] == 64 && d[2] == 93);
    pvr_volume_spacing(a, sp);
    for (i = 0; i < 3; i++) cr_expect_float_eq(sp[i], hs[i], 1e-12);
    s = pvr_volume_read_raw(PVR_SOURCE_DIR "/data/headsq_64x64x93_int16.raw", hd, PVR_INT16, PVR_LITTLE_ENDIAN,
                            hs, &b, &err);
    cr_assert_eq(s, PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_volume_bytes(a), (size_t)64 * 64 * 93 * 2);
    cr_assert_eq(pvr_volume_bytes(a), pvr_volume_bytes(b));
    cr_expect_eq(memcmp(pvr_volume_cdata(a), pvr_volume_cdata(b), pvr_volume_bytes(a)), 0);
    pvr_volume_destroy(a);
    pvr_volume_destroy(b);
}

Test(nrrd, embedded_brainsmall)
{
    pvr_volume *v = NULL;
    pvr_err err = {""};
    int d[3];
    cr_assert_eq(pvr_volume_read_nrrd(PVR_SOURCE_DIR "/data/brainsmall_128x128x84_uint8.nhdr", &v, &err), PVR_OK,
                 "%s", err.msg);
    pvr_volume_dims(v, d);
    cr_expect(d[0] == 128 && d[1] == 128 && d[2] == 84);
    cr_expect_eq(pvr_volume_type(v), PVR_UINT8);
    pvr_volume_destroy(v);
}

/* --- bad input ------------------------------------------------------------ */

static void write_header_only(const char *name, const char *body, char *p)
{
    tio_path(p, name);
    tio_write_file(p, body, strlen(body), "wb");
}

Test(nrrd, missing_file)
{
    char p[TIO_PATH_MAX];
    expect_fail(tio_path(p, "nope.nrrd"), PVR_ENOENT, "nope.nrrd");
    expect_fail(tio_path(p, "nodir/nope.nhdr"), PVR_ENOENT, NULL);
}

Test(nrrd, missing_detached_data_file)
{
    char p[TIO_PATH_MAX];
    write_header_only("m.nhdr",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: m.raw\n", p);
    expect_fail(p, PVR_ENOENT, "m.raw");
}

Test(nrrd, bad_arguments)
{
    pvr_volume *v;
    cr_expect_eq(pvr_volume_read_nrrd(NULL, &v, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_read_nrrd("x.nrrd", NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_read_nrrd("-", &v, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_read_nrrd(tio_dir(), &v, NULL), PVR_EIO);
}

Test(nrrd, truncated_raw)
{
    char p[TIO_PATH_MAX];
    nrrd_write("t.nrrd", PVR_INT16, D, 0, "raw", 0, 0, "", p);
    tio_truncate(p, tio_file_size(p) - 3);
    expect_fail(p, PVR_ETRUNCATED, NULL);
    nrrd_write("t.nhdr", PVR_FLOAT32, D, 0, "raw", 1, 0, "", p);
    tio_truncate(strcat(p, ".data"), 4 * 5 * 4 * 3 - 1);
    p[strlen(p) - 5] = '\0';
    expect_fail(p, PVR_ETRUNCATED, NULL);
}

Test(nrrd, truncated_gzip_mid_stream)
{
    char p[TIO_PATH_MAX];
    int big[3] = {40, 30, 20};
    nrrd_write("tg.nrrd", PVR_FLOAT32, big, 0, "gzip", 0, 0, "", p);
    tio_truncate(p, tio_file_size(p) / 2);
    expect_fail(p, PVR_ETRUNCATED, NULL);
}

Test(nrrd, truncated_gzip_trailer_only)
{
    /* All deflate data present, only the CRC/size trailer cut: Teem alone
     * would accept this silently. */
    char p[TIO_PATH_MAX];
    int cut;
    for (cut = 1; cut <= 8; cut++) {
        nrrd_write("tt.nrrd", PVR_UINT16, D, 0, "gzip", 0, 0, "", p);
        tio_truncate(p, tio_file_size(p) - cut);
        expect_fail(p, PVR_ETRUNCATED, "gzip");
    }
}

Test(nrrd, gzip_holds_fewer_voxels_than_header)
{
    char p[TIO_PATH_MAX];
    unsigned char data[7] = {1, 2, 3, 4, 5, 6, 7};
    write_header_only("few.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n\n", p);
    tio_append_gz(p, data, sizeof data);
    expect_fail(p, PVR_ETRUNCATED, NULL);
}

Test(nrrd, corrupt_gzip)
{
    char p[TIO_PATH_MAX];
    FILE *f;
    long sz;
    nrrd_write("cg.nrrd", PVR_INT16, D, 0, "gzip", 0, 0, "", p);
    sz = tio_file_size(p);
    {
        /* Flip one byte of the CRC32 in the gzip trailer. */
        unsigned char b;
        f = fopen(p, "r+b");
        cr_assert(f);
        fseek(f, sz - 6, SEEK_SET);
        cr_assert_eq(fread(&b, 1, 1, f), 1);
        fseek(f, sz - 6, SEEK_SET);
        b ^= 0x5a;
        cr_assert_eq(fwrite(&b, 1, 1, f), 1);
        fclose(f);
    }
    expect_fail(p, PVR_EFORMAT, "gzip");
}

Test(nrrd, malformed_headers)
{
    char p[TIO_PATH_MAX];
    write_header_only("h1.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4\nencoding: raw\n\n", p);
    expect_fail(p, PVR_EFORMAT, "sizes");
    write_header_only("h2.nrrd", "this is not a nrrd file\n", p);
    expect_fail(p, PVR_EFORMAT, NULL);
    write_header_only("h3.nrrd", "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n", p);
    expect_fail(p, PVR_EFORMAT, "endian");
    write_header_only("h4.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: zip-zap\n\n", p);
    expect_fail(p, PVR_EFORMAT, NULL);
    write_header_only("h5.nrrd", "", p);
    expect_fail(p, PVR_EFORMAT, NULL);
    write_header_only("h6.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 -4 4\nencoding: raw\n\n", p);
    expect_fail(p, PVR_EFORMAT, NULL);
}

Test(nrrd, unsupported_types)
{
    static const char *const types[] = {"double", "int32", "int", "signed char", "uint32", "int64"};
    char p[TIO_PATH_MAX], h[512];
    size_t i;
    for (i = 0; i < sizeof types / sizeof types[0]; i++) {
        snprintf(h, sizeof h, "NRRD0004\ntype: %s\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\n\n",
                 types[i]);
        write_header_only("ty.nrrd", h, p);
        /* Header-only: the data is never needed to reject the type. */
        expect_fail(p, PVR_EFORMAT, "type");
    }
    write_header_only("ty2.nrrd", "NRRD0004\ntype: double\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\n\n", p);
    expect_fail(p, PVR_EFORMAT, "double");
}

Test(nrrd, overflowing_sizes)
{
    char p[TIO_PATH_MAX];
    /* No data at all: the size check must come before any allocation. */
    write_header_only("big.nrrd",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 100000 100000 100000\nendian: little\nencoding: raw\n\n",
                      p);
    expect_fail(p, PVR_EOVERFLOW, NULL);
    write_header_only("big2.nrrd",
                      "NRRD0004\ntype: float\ndimension: 3\nsizes: 4294967296 4294967296 4294967296\nendian: little\n"
                      "encoding: gzip\n\n",
                      p);
    expect_fail(p, PVR_EOVERFLOW, NULL);
    write_header_only("big3.nrrd",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 3000000000 2 2\nencoding: raw\n\n", p);
    expect_fail(p, PVR_EOVERFLOW, NULL);
}

Test(nrrd, wrong_dimension)
{
    char p[TIO_PATH_MAX];
    unsigned char z[64] = {0};
    write_header_only("2d.nrrd", "NRRD0004\ntype: uint8\ndimension: 2\nsizes: 8 8\nencoding: raw\n\n", p);
    tio_write_file(p, z, sizeof z, "ab");
    expect_fail(p, PVR_EFORMAT, "dimension");
    write_header_only("4d.nrrd", "NRRD0004\ntype: uint8\ndimension: 4\nsizes: 2 2 2 2\nencoding: raw\n\n", p);
    tio_write_file(p, z, 16, "ab");
    expect_fail(p, PVR_EFORMAT, "dimension");
    write_header_only("1d.nrrd", "NRRD0004\ntype: uint8\ndimension: 1\nsizes: 8\nencoding: raw\n\n", p);
    tio_write_file(p, z, 8, "ab");
    expect_fail(p, PVR_EFORMAT, "dimension");
}

Test(nrrd, size_one_axis)
{
    char p[TIO_PATH_MAX];
    unsigned char z[16] = {0};
    write_header_only("s1.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 1\nencoding: raw\n\n", p);
    tio_write_file(p, z, 16, "ab");
    expect_fail(p, PVR_EFORMAT, "axis 2");
    write_header_only("s0.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 1 4 4\nencoding: raw\n\n", p);
    tio_write_file(p, z, 16, "ab");
    expect_fail(p, PVR_EFORMAT, "axis 0");
}

Test(nrrd, vector_kind_rejected)
{
    char p[TIO_PATH_MAX];
    unsigned char z[48] = {0};
    write_header_only("rgb.nrrd",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 3 4 4\nkinds: RGB-color domain domain\n"
                      "encoding: raw\n\n",
                      p);
    tio_write_file(p, z, 48, "ab");
    expect_fail(p, PVR_EFORMAT, "kind");
}

Test(nrrd, bad_space_directions)
{
    char p[TIO_PATH_MAX];
    unsigned char z[8] = {0};
    write_header_only("rot.nrrd",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\n"
                      "space directions: (0.7,0.7,0) (-0.7,0.7,0) (0,0,1)\nencoding: raw\n\n",
                      p);
    tio_write_file(p, z, 8, "ab");
    expect_fail(p, PVR_EFORMAT, "axis-aligned");
    write_header_only("perm.nrrd",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\n"
                      "space directions: (0,1,0) (1,0,0) (0,0,1)\nencoding: raw\n\n",
                      p);
    tio_write_file(p, z, 8, "ab");
    expect_fail(p, PVR_EFORMAT, "axis-aligned");
    write_header_only("neg.nrrd",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\n"
                      "space directions: (-1,0,0) (0,1,0) (0,0,1)\nencoding: raw\n\n",
                      p);
    tio_write_file(p, z, 8, "ab");
    expect_fail(p, PVR_EFORMAT, "> 0");
}

Test(nrrd, bad_spacings)
{
    char p[TIO_PATH_MAX];
    unsigned char z[8] = {0};
    write_header_only("sp0.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 1 0 1\nencoding: raw\n\n",
                      p);
    tio_write_file(p, z, 8, "ab");
    expect_fail(p, PVR_EFORMAT, NULL);
    write_header_only("spn.nrrd",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 1 1 -2\nencoding: raw\n\n", p);
    tio_write_file(p, z, 8, "ab");
    expect_fail(p, PVR_EFORMAT, NULL);
}

Test(nrrd, silent_on_bad_input)
{
    char p[TIO_PATH_MAX];
    pvr_volume *v;
    long n;
    nrrd_write("q.nrrd", PVR_INT16, D, 0, "gzip", 0, 0, "", p);
    tio_truncate(p, tio_file_size(p) - 20);
    tio_stderr_begin();
    (void)pvr_volume_read_nrrd(p, &v, NULL);
    write_header_only("q2.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4\nencoding: raw\n\n", p);
    (void)pvr_volume_read_nrrd(p, &v, NULL);
    write_header_only("q3.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: q3.raw\n", p);
    (void)pvr_volume_read_nrrd(p, &v, NULL);
    n = tio_stderr_end();
    cr_expect_eq(n, 0, "the reader printed %ld bytes to stderr", n);
}

Test(nrrd, many_failures_leave_no_biff_state)
{
    /* Alternate failing and succeeding reads: a pending Teem error must
     * never leak into a later call's message or result. */
    char good[TIO_PATH_MAX], bad[TIO_PATH_MAX];
    int i;
    nrrd_write("good.nrrd", PVR_UINT8, D, 0, "raw", 0, 0, "", good);
    write_header_only("bad.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4\nencoding: raw\n\n", bad);
    for (i = 0; i < 20; i++) {
        expect_fail(bad, PVR_EFORMAT, "sizes");
        expect_ok(good, PVR_UINT8, D);
    }
}
