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
#include <sys/stat.h>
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

/* --- hostile and careless input (issue 15) -------------------------------- */

static const char *nrrd_tname(pvr_voxel_type t) { return nrrd_type_name(t, 0); }

/* The analytic voxels as ASCII text: separators cycle through blanks,
 * newlines and commas (all accepted between values). */
static char *ascii_text(pvr_voxel_type t, const int d[3], size_t *len)
{
    size_t cap = (size_t)d[0] * d[1] * d[2] * 24 + 16, o = 0;
    char *b = malloc(cap);
    static const char *const seps[] = {" ", "\n", ", ", "\t", " ,\r\n"};
    int i, j, k, n = 0;
    cr_assert(b);
    for (k = 0; k < d[2]; k++)
        for (j = 0; j < d[1]; j++)
            for (i = 0; i < d[0]; i++)
                o += (size_t)snprintf(b + o, cap - o, "%.9g%s", tio_value(t, i, j, k), seps[n++ % 5]);
    *len = o;
    return b;
}

Test(nrrd, ascii_each_type_read_exactly)
{
    char p[TIO_PATH_MAX], h[256];
    int t;
    for (t = PVR_UINT8; t <= PVR_FLOAT32; t++) {
        size_t len;
        char *txt = ascii_text((pvr_voxel_type)t, D, &len);
        snprintf(h, sizeof h, "NRRD0004\ntype: %s\ndimension: 3\nsizes: %d %d %d\nencoding: ascii\n\n",
                 nrrd_tname((pvr_voxel_type)t), D[0], D[1], D[2]);
        write_header_only("asc.nrrd", h, p);
        tio_write_file(p, txt, len, "ab");
        expect_ok(p, (pvr_voxel_type)t, D);
        free(txt);
    }
}

/* The reported crash: Teem's fscanf("%s") into a 1 KiB stack buffer; an
 * 1100-character token smashed the stack. Now a bounded token. */
Test(nrrd, ascii_long_token_refused_not_overflowed)
{
    char p[TIO_PATH_MAX], tok[1101];
    memset(tok, '1', 1100);
    tok[1100] = '\0';
    write_header_only("long.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: ascii\n\n", p);
    tio_write_file(p, tok, 1100, "ab");
    tio_write_file(p, " 2\n", 3, "ab");
    expect_fail(p, PVR_EFORMAT, "longer than");
    /* detached, and the data file /dev/zero: was a SIGSEGV in fscanf */
    write_header_only("zero.nhdr",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: ascii\ndata file: /dev/zero\n", p);
    expect_fail(p, PVR_EIO, "character device");
}

Test(nrrd, ascii_bad_values_named)
{
    static const struct {
        const char *type, *data, *needle;
        pvr_status st;
    } cases[] = {
        {"uint8", "1 2 3 4 5 6 7 300", "('300') is not a uint8 number", PVR_EFORMAT},
        {"uint8", "1 2 3 4 5 6 7 -1", "'-1'", PVR_EFORMAT},
        {"short", "1 2 3 4 5 6 7 32768", "int16", PVR_EFORMAT},
        {"short", "1 2 3 4 5 6 7 1.5", "'1.5'", PVR_EFORMAT},
        {"ushort", "1 2 3 4 5 6 7 12abc", "'12abc'", PVR_EFORMAT},
        {"float", "1 2 3 4 5 6 7 1e39", "float32", PVR_EFORMAT},
        {"float", "1 2 3 4 5 6 7 x", "value 8 of 8", PVR_EFORMAT},
        {"uint8", "1 2 3 4 5 6 7", "7 of 8 values", PVR_ETRUNCATED},
        {"uint8", "1 2 3 4 5 6 7 8 9", "more than the 8 values", PVR_EFORMAT},
        {"uint8", "1,2,3,4,5,6,7,8,9", "more than the 8 values", PVR_EFORMAT}, /* Teem read "1,2" as 1 */
    };
    char p[TIO_PATH_MAX], h[256];
    size_t i;
    for (i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        snprintf(h, sizeof h, "NRRD0004\ntype: %s\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: ascii\n\n%s\n",
                 cases[i].type, cases[i].data);
        write_header_only("bad.nrrd", h, p);
        expect_fail(p, cases[i].st, cases[i].needle);
    }
    /* comma-separated values are values (Teem silently dropped them) */
    {
        pvr_volume *v;
        write_header_only("comma.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: ascii\n\n"
                                        "1,2,3,4\n5,6,7,8\n",
                          p);
        cr_assert_eq(pvr_volume_read_nrrd(p, &v, NULL), PVR_OK);
        cr_expect_eq(pvr_volume_get(v, 1, 0, 0), 2.0);
        cr_expect_eq(pvr_volume_get(v, 1, 1, 1), 8.0);
        pvr_volume_destroy(v);
    }
}

/* The analytic voxels' bytes as hex, 16 digits a line. */
static char *hex_text(pvr_voxel_type t, const int d[3], int big, size_t *len)
{
    size_t n, o = 0, i;
    unsigned char *b = tio_voxels(t, d, big, &n);
    char *s = malloc(3 * n + 8);
    cr_assert(s);
    for (i = 0; i < n; i++) {
        o += (size_t)sprintf(s + o, "%02x", b[i]);
        if (i % 8 == 7) s[o++] = '\n';
    }
    s[o++] = '\n';
    free(b);
    *len = o;
    return s;
}

Test(nrrd, hex_each_type_both_orders)
{
    char p[TIO_PATH_MAX], h[256];
    int t, big;
    for (big = 0; big < 2; big++)
        for (t = PVR_UINT8; t <= PVR_FLOAT32; t++) {
            size_t len;
            char *txt = hex_text((pvr_voxel_type)t, D, big, &len);
            snprintf(h, sizeof h, "NRRD0004\ntype: %s\ndimension: 3\nsizes: %d %d %d\nendian: %s\nencoding: hex\n\n",
                     nrrd_tname((pvr_voxel_type)t), D[0], D[1], D[2], big ? "big" : "little");
            write_header_only("hex.nrrd", h, p);
            tio_write_file(p, txt, len, "ab");
            expect_ok(p, (pvr_voxel_type)t, D);
            free(txt);
        }
    write_header_only("hx.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: hex\n\n00 01 02 0g 04 05 06 07\n", p);
    expect_fail(p, PVR_EFORMAT, "not a hex digit");
    write_header_only("hy.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: hex\n\n0001020304050607\n",
                      p);
    tio_write_file(p, "08\n", 3, "ab");
    expect_fail(p, PVR_EFORMAT, "more than");
    write_header_only("hz.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: hex\n\n00010203 0405   \n",
                      p);
    expect_fail(p, PVR_ETRUNCATED, NULL);
}

/* Every file the reader touches must be a regular file: a FIFO as the
 * header or as a data file blocked forever; a device was read. */
Test(nrrd, fifo_devices_and_folders_refused_unread)
{
    char p[TIO_PATH_MAX];
    cr_assert_eq(mkfifo(tio_path(p, "pipe.raw"), 0600), 0);
    write_header_only("f.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: pipe.raw\n",
                      p);
    expect_fail(p, PVR_EIO, "'pipe.raw': is a FIFO");
    write_header_only("g.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\ndata file: pipe.raw\n",
                      p);
    expect_fail(p, PVR_EIO, "FIFO");
    write_header_only("z.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: /dev/zero\n",
                      p);
    expect_fail(p, PVR_EIO, "character device");
    write_header_only("u.nhdr",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\ndata file: /dev/urandom\n", p);
    expect_fail(p, PVR_EIO, "character device");
    write_header_only("d.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: .\n", p);
    expect_fail(p, PVR_EIO, "directory");
    write_header_only("s.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: -\n", p);
    expect_fail(p, PVR_EINVAL, "standard input");
    /* the header itself */
    cr_assert_eq(mkfifo(tio_path(p, "pipe.nrrd"), 0600), 0);
    expect_fail(p, PVR_EIO, "FIFO");
    {
        pvr_volume *v;
        pvr_err err;
        cr_expect_eq(pvr_volume_open("/dev/null.nrrd", &v, &err), PVR_ENOENT);
    }
}

static void write_raw_slab(const char *name, const unsigned char *b, size_t n)
{
    char p[TIO_PATH_MAX];
    tio_write_file(tio_path(p, name), b, n, "wb");
}

/* One volume in three z slices, by LIST and by template, and the piece
 * count rules. */
Test(nrrd, several_data_files_list_and_template)
{
    char p[TIO_PATH_MAX];
    size_t len, slice;
    unsigned char *b = tio_voxels(PVR_INT16, D, 1, &len);
    slice = len / (size_t)D[2];
    write_raw_slab("s0.raw", b, slice);
    write_raw_slab("s1.raw", b + slice, slice);
    write_raw_slab("s2.raw", b + 2 * slice, slice);
    write_raw_slab("s007.raw", b, slice);
    write_raw_slab("s008.raw", b + slice, slice);
    write_raw_slab("s009.raw", b + 2 * slice, slice);
    write_raw_slab("all.raw", b, len);
    write_header_only("l.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: LIST\ns0.raw\ns1.raw\ns2.raw\n",
                      p);
    expect_ok(p, PVR_INT16, D);
    write_header_only("t.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: s%d.raw 0 2 1\n",
                      p);
    expect_ok(p, PVR_INT16, D);
    write_header_only("t3.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: s%03d.raw 9 7 -1 2\n",
                      p);
    {
        /* 9, 8, 7: the slices in reverse order, as asked */
        pvr_volume *v;
        pvr_err err;
        cr_assert_eq(pvr_volume_read_nrrd(p, &v, &err), PVR_OK, "%s", err.msg);
        cr_expect_eq(pvr_volume_get(v, 1, 2, 0), tio_value(PVR_INT16, 1, 2, 2));
        cr_expect_eq(pvr_volume_get(v, 1, 2, 2), tio_value(PVR_INT16, 1, 2, 0));
        pvr_volume_destroy(v);
    }
    write_header_only("t4.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: s%03d.raw 7 9 1\n",
                      p);
    expect_ok(p, PVR_INT16, D);
    write_header_only("l3.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: LIST 3\nall.raw\n",
                      p);
    expect_ok(p, PVR_INT16, D);
    write_header_only("lc.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: LIST\ns0.raw\ns1.raw\n",
                      p);
    expect_fail(p, PVR_EFORMAT, "ask for 3 data files");
    write_header_only("le.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\ndata file: LIST\n",
                      p);
    expect_fail(p, PVR_EFORMAT, "no file names");
    /* a template is never a format string: Teem passed it to sprintf */
    write_header_only("tf.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: %s%n%d.raw 0 2 1\n",
                      p);
    expect_fail(p, PVR_EFORMAT, "one %d");
    write_header_only("tn.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: s%d.raw 0 2 0\n",
                      p);
    expect_fail(p, PVR_EFORMAT, "step");
    write_header_only("tm.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: s%d.raw 0 2000000 1\n",
                      p);
    expect_fail(p, PVR_EFORMAT, "at most");
    write_header_only("dd.nhdr",
                      "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "data file: all.raw\ndata file: all.raw\n",
                      p);
    expect_fail(p, PVR_EFORMAT, "second \"data file\"");
    free(b);
}

/* data_root: names relative to the header that resolve (realpath) inside
 * the root are read; absolute names, ".." escapes and symbolic links out
 * are refused, naming the file and where it leads. Without a root the old
 * behaviour stays (any file). */
Test(nrrd, data_root_confines_detached_data)
{
    char root[TIO_PATH_MAX], sub[TIO_PATH_MAX], p[TIO_PATH_MAX], q[TIO_PATH_MAX], h[2 * TIO_PATH_MAX];
    size_t len;
    unsigned char *b = tio_voxels(PVR_UINT8, D, 0, &len);
    pvr_read_opts o;
    pvr_volume *v;
    pvr_err err;
    memset(&o, 0, sizeof o);
    tio_path(root, "root");
    cr_assert_eq(mkdir(root, 0700), 0);
    snprintf(sub, sizeof sub, "%.900s/sub", root);
    cr_assert_eq(mkdir(sub, 0700), 0);
    snprintf(p, sizeof p, "%.900s/in.raw", sub);
    tio_write_file(p, b, len, "wb");
    snprintf(p, sizeof p, "%.900s/up.raw", root);
    tio_write_file(p, b, len, "wb");
    tio_write_file(tio_path(p, "outside.raw"), b, len, "wb");
    snprintf(q, sizeof q, "%.900s/out-link.raw", sub);
    cr_assert_eq(symlink(p, q), 0);
    snprintf(q, sizeof q, "%.900s/in-link.raw", sub);
    cr_assert_eq(symlink("in.raw", q), 0);
    o.data_root = root;

#define HDR(name, df)                                                                                             \
    do {                                                                                                          \
        snprintf(h, sizeof h, "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: raw\ndata file: %s\n", \
                 df);                                                                                             \
        snprintf(p, sizeof p, "%.900s/%.60s", sub, name);                                                                \
        tio_write_file(p, h, strlen(h), "wb");                                                                    \
    } while (0)
#define READ_OK()                                                                                   \
    do {                                                                                            \
        v = NULL;                                                                                   \
        cr_expect_eq(pvr_volume_read_nrrd_opts(p, &o, &v, &err), PVR_OK, "%s: %s", p, err.msg);     \
        cr_expect(tio_check_volume(v, PVR_UINT8, D));                                               \
        pvr_volume_destroy(v);                                                                      \
    } while (0)
#define READ_FAIL(st, needle)                                                                                \
    do {                                                                                                     \
        v = (pvr_volume *)1;                                                                                 \
        err.msg[0] = 0;                                                                                      \
        cr_expect_eq(pvr_volume_read_nrrd_opts(p, &o, &v, &err), st, "%s: %s", p, err.msg);                 \
        cr_expect_null(v);                                                                                   \
        cr_expect(strstr(err.msg, needle) != NULL, "message '%s' lacks '%s'", err.msg, needle);              \
    } while (0)

    HDR("a.nhdr", "in.raw");
    READ_OK();
    HDR("b.nhdr", "../up.raw"); /* up, but still inside the root */
    READ_OK();
    HDR("c.nhdr", "in-link.raw");
    READ_OK();
    HDR("d.nhdr", "../../outside.raw");
    READ_FAIL(PVR_EINVAL, "outside the data root");
    HDR("e.nhdr", "out-link.raw");
    READ_FAIL(PVR_EINVAL, "outside the data root");
    /* a sibling whose name starts with the root's: still outside */
    tio_path(q, "rootx");
    cr_assert_eq(mkdir(q, 0700), 0);
    snprintf(q + strlen(q), sizeof q - strlen(q), "/evil.raw");
    tio_write_file(q, b, len, "wb");
    HDR("s.nhdr", "../../rootx/evil.raw");
    READ_FAIL(PVR_EINVAL, "outside the data root");
    snprintf(q, sizeof q, "%.900s/in.raw", sub);
    HDR("f.nhdr", q); /* absolute, even inside the root */
    READ_FAIL(PVR_EINVAL, "absolute name");
    HDR("g.nhdr", "/etc/passwd");
    READ_FAIL(PVR_EINVAL, "absolute name");
    HDR("h.nhdr", "../../../../../../../../etc/passwd");
    READ_FAIL(PVR_EINVAL, "/etc/passwd, outside");
    HDR("i.nhdr", "nothere.raw");
    READ_FAIL(PVR_ENOENT, "nothere.raw");
    /* a LIST with one name out */
    snprintf(h, sizeof h,
             "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: raw\ndata file: LIST 3\n../../outside.raw\n");
    snprintf(p, sizeof p, "%.900s/j.nhdr", sub);
    tio_write_file(p, h, strlen(h), "wb");
    READ_FAIL(PVR_EINVAL, "outside the data root");
    /* the root itself must exist */
    o.data_root = "/nonexistent-pvr-root";
    HDR("a.nhdr", "in.raw");
    READ_FAIL(PVR_ENOENT, "data root");
    o.data_root = "";
    READ_FAIL(PVR_EINVAL, "data root");
    /* no root: compatibility, an escape reads */
    o.data_root = NULL;
    HDR("d.nhdr", "../../outside.raw");
    READ_OK();
    /* through pvr_volume_open_opts as well */
    o.data_root = root;
    v = (pvr_volume *)1;
    cr_expect_eq(pvr_volume_open_opts(p, &o, &v, &err), PVR_EINVAL);
    cr_expect_null(v);
#undef HDR
#undef READ_OK
#undef READ_FAIL
    free(b);
}

/* Raw data must fill the file exactly; before, Teem printed a warning to
 * stderr and read the leading bytes. Line skip and byte skip (also -1:
 * the data at the end) are honoured. */
Test(nrrd, raw_exact_size_and_skips)
{
    char p[TIO_PATH_MAX];
    size_t len;
    unsigned char *b = tio_voxels(PVR_UINT16, D, 0, &len);
    nrrd_write("x.nrrd", PVR_UINT16, D, 0, "raw", 0, 0, "", p);
    tio_write_file(p, "\n", 1, "ab");
    expect_fail(p, PVR_EFORMAT, "1 bytes follow the 120 bytes");
    nrrd_write("x.nhdr", PVR_UINT16, D, 0, "raw", 1, 0, "", p);
    {
        char dp[TIO_PATH_MAX];
        snprintf(dp, sizeof dp, "%.1000s.data", p);
        tio_write_file(dp, "xx", 2, "ab");
    }
    expect_fail(p, PVR_EFORMAT, "follow");
    /* line skip 2, byte skip 3 */
    write_header_only("ls.nrrd",
                      "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: little\nencoding: raw\n"
                      "line skip: 2\nbyte skip: 3\n\n",
                      p);
    tio_write_file(p, "junk line\r\nmore\nabc", 19, "ab");
    tio_write_file(p, b, len, "ab");
    expect_ok(p, PVR_UINT16, D);
    /* byte skip -1: whatever precedes, the data are the last bytes */
    write_header_only("bs.nrrd",
                      "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: little\nencoding: raw\n"
                      "byte skip: -1\n\n",
                      p);
    tio_write_file(p, "some other header", 17, "ab");
    tio_write_file(p, b, len, "ab");
    expect_ok(p, PVR_UINT16, D);
    tio_truncate(p, tio_file_size(p) - (long)len + 1 - 17 - 1);
    expect_fail(p, PVR_ETRUNCATED, "byte skip -1");
    write_header_only("bsg.nrrd",
                      "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: little\nencoding: gzip\n"
                      "byte skip: -1\n\n",
                      p);
    tio_append_gz(p, b, len);
    expect_fail(p, PVR_EFORMAT, "only valid with raw");
    /* gzip with byte skip: skipped inside the stream */
    write_header_only("gs.nrrd",
                      "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: little\nencoding: gzip\n"
                      "byte skip: 4\n\n",
                      p);
    {
        unsigned char *c = malloc(len + 4);
        cr_assert(c);
        memcpy(c, "skip", 4);
        memcpy(c + 4, b, len);
        tio_append_gz(p, c, len + 4);
        free(c);
    }
    expect_ok(p, PVR_UINT16, D);
    /* a gzip stream longer than the header says */
    write_header_only("gl.nrrd", "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: little\nencoding: gzip\n\n",
                      p);
    {
        unsigned char *c = calloc(1, len + 1);
        cr_assert(c);
        memcpy(c, b, len);
        tio_append_gz(p, c, len + 1);
        free(c);
    }
    expect_fail(p, PVR_EFORMAT, "gzip data holds 121 bytes; the header describes 120");
    free(b);
}

Test(nrrd, unsupported_encodings_named_with_a_way_out)
{
    char p[TIO_PATH_MAX];
    write_header_only("bz.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2\n\nBZh", p);
    expect_fail(p, PVR_EFORMAT, "encoding 'bzip2' is not supported");
    expect_fail(p, PVR_EFORMAT, "unu save");
}

Test(nrrd, malformed_header_lines)
{
    char p[TIO_PATH_MAX];
    static const char nul[] = "NRRD0004\ntype: uint8\ndimension: 3\0\nsizes: 2 2 2\nencoding: raw\n\n12345678";
    write_header_only("one.nrrd", "NRRD0004\ntype: uint8\nx\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n12345678", p);
    expect_fail(p, PVR_EFORMAT, "line 3");
    tio_write_file(tio_path(p, "nul.nrrd"), nul, sizeof nul - 1, "wb");
    expect_fail(p, PVR_EFORMAT, "NUL");
    write_header_only("nod.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n", p);
    expect_fail(p, PVR_EFORMAT, "no \"data file\"");
    write_header_only("noenc.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n\n12345678", p);
    expect_fail(p, PVR_EFORMAT, "encoding");
    write_header_only("notype.nrrd", "NRRD0004\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n12345678", p);
    expect_fail(p, PVR_EFORMAT, "type");
    /* a header of 5 MiB of comments: bounded */
    {
        FILE *f = fopen(tio_path(p, "huge.nrrd"), "wb");
        int i;
        cr_assert(f);
        fputs("NRRD0004\n", f);
        for (i = 0; i < (5 << 20) / 64; i++) fputs("# 6789012345678901234567890123456789012345678901234567890123456\n", f);
        fclose(f);
        expect_fail(p, PVR_EFORMAT, "longer than");
    }
    /* CR LF line ends and comments between fields are fine */
    write_header_only("crlf.nrrd",
                      "NRRD0004\r\n# made on Windows\r\ntype: uint8\r\ndimension: 3\r\nsizes: 2 2 2\r\nencoding: raw\r\n\r\n"
                      "12345678",
                      p);
    {
        pvr_volume *v;
        pvr_err err;
        cr_expect_eq(pvr_volume_read_nrrd(p, &v, &err), PVR_OK, "%s", err.msg);
        if (v) cr_expect_eq(pvr_volume_get(v, 1, 1, 1), (double)'8');
        pvr_volume_destroy(v);
    }
}

/* The claimed size against the caller's limit and the memory available,
 * before any allocation or decompression. */
Test(nrrd, claimed_size_checked_against_limit_and_memory)
{
    char p[TIO_PATH_MAX];
    pvr_read_opts o;
    pvr_volume *v = (pvr_volume *)1;
    pvr_err err = {""};
    unsigned long long avail_kb = 0;
    unsigned char z[64] = {0};
    memset(&o, 0, sizeof o);
    nrrd_write("m.nrrd", PVR_FLOAT32, D, 0, "gzip", 0, 0, "", p);
    o.max_bytes = 5 * 4 * 3 * 4 - 1;
    cr_expect_eq(pvr_volume_read_nrrd_opts(p, &o, &v, &err), PVR_EOVERFLOW);
    cr_expect_null(v);
    cr_expect(strstr(err.msg, "max_bytes") && strstr(err.msg, "240 bytes"), "%s", err.msg);
    o.max_bytes = 240;
    cr_assert_eq(pvr_volume_read_nrrd_opts(p, &o, &v, &err), PVR_OK, "%s", err.msg);
    pvr_volume_destroy(v);
    cr_expect_eq(pvr_volume_open_opts("builtin:ml:8", &o, &v, &err), PVR_EOVERFLOW);
    cr_expect(strstr(err.msg, "builtin:ml:8") != NULL, "%s", err.msg);

    /* 2048 x 2048 x 4096 float32 = 64 GiB in a few bytes of gzip: more
     * than this machine has (else skipped), refused by the memory check
     * before the stream is even looked at. Independent truth: meminfo. */
    {
        FILE *f = fopen("/proc/meminfo", "r");
        char line[256];
        while (f && fgets(line, sizeof line, f))
            if (sscanf(line, "MemAvailable: %llu kB", &avail_kb) == 1) break;
        if (f) fclose(f);
    }
    if (!avail_kb || avail_kb >= (64ull << 20)) cr_skip_test("MemAvailable unknown or >= 64 GiB");
    write_header_only("huge.nrrd",
                      "NRRD0004\ntype: float\ndimension: 3\nsizes: 2048 2048 4096\nendian: little\nencoding: gzip\n\n",
                      p);
    tio_append_gz(p, z, sizeof z);
    expect_fail(p, PVR_ENOMEM, "available");
}

/* Teem printed to stderr on its own ("WARNING: finished reading raw data,
 * but file not at EOF", "PANIC memory corruption detected"); now Teem only
 * parses a header string and everything is in the message. */
Test(nrrd, silent_on_hostile_input)
{
    char p[TIO_PATH_MAX];
    pvr_volume *v;
    pvr_err err;
    long n;
    size_t len;
    unsigned char *b = tio_voxels(PVR_UINT8, D, 0, &len);
    write_raw_slab("s0.raw", b, len / 3 + 4);
    write_raw_slab("s1.raw", b, len / 3);
    write_raw_slab("s2.raw", b, len / 3);
    tio_stderr_begin();
    write_header_only("l.nhdr",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: raw\ndata file: LIST\ns0.raw\ns1.raw\n"
                      "s2.raw\n",
                      p);
    cr_expect_eq(pvr_volume_read_nrrd(p, &v, &err), PVR_EFORMAT);
    nrrd_write("x.nrrd", PVR_UINT8, D, 0, "raw", 0, 0, "", p);
    tio_write_file(p, "1234", 4, "ab");
    cr_expect_eq(pvr_volume_read_nrrd(p, &v, &err), PVR_EFORMAT);
    write_header_only("a.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: ascii\n\n1 2 x 4 5 6 7 8", p);
    cr_expect_eq(pvr_volume_read_nrrd(p, &v, &err), PVR_EFORMAT);
    write_header_only("k.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nbogus: 1\n\n12345678",
                      p);
    cr_expect_eq(pvr_volume_read_nrrd(p, &v, &err), PVR_EFORMAT);
    n = tio_stderr_end();
    cr_expect_eq(n, 0, "the reader printed %ld bytes to stderr", n);
    free(b);
}

/* --- pvr_volume_read_nrrd_box: a sub-box by pread, against the whole read -- */

/* Reads box [lo, hi] of path dense and into a padded strided buffer, and
 * checks every voxel against the same box cut from pvr_volume_read_nrrd
 * (the whole-file path: one fread, one bulk byte swap) and against the
 * analytic signal; the padding must be untouched. */
static void box_matches(const char *path, pvr_voxel_type t, const int lo[3], const int hi[3])
{
    pvr_volume *v = NULL;
    pvr_err err = {""};
    pvr_nrrd_info in;
    int d[3], n[3], a, i, j, k;
    size_t es = pvr_voxel_size(t), cnt;
    unsigned char *dense, *pad;
    ptrdiff_t st[3];
    cr_assert_eq(pvr_volume_read_nrrd(path, &v, &err), PVR_OK, "%s: %s", path, err.msg);
    pvr_volume_dims(v, d);
    for (a = 0; a < 3; a++) n[a] = hi[a] - lo[a] + 1;
    cnt = (size_t)n[0] * n[1] * n[2];
    dense = malloc(cnt * es);
    /* Strided: 2 voxels between x neighbours, a 1-voxel margin on each row,
     * one spare row per slice. */
    st[0] = (ptrdiff_t)(2 * es);
    st[1] = st[0] * (n[0] + 1);
    st[2] = st[1] * (n[1] + 1);
    pad = malloc((size_t)st[2] * (size_t)n[2]);
    cr_assert(dense && pad);
    memset(pad, 0xA5, (size_t)st[2] * (size_t)n[2]);
    cr_assert_eq(pvr_volume_read_nrrd_box(path, NULL, lo, hi, dense, NULL, &in, &err), PVR_OK, "%s: %s", path,
                 err.msg);
    cr_assert_eq(in.type, t);
    cr_assert(in.boxable);
    for (a = 0; a < 3; a++) cr_assert_eq(in.dims[a], d[a]);
    cr_assert_eq(pvr_volume_read_nrrd_box(path, NULL, lo, hi, pad, st, NULL, &err), PVR_OK, "%s: %s", path, err.msg);
    for (k = 0; k < n[2]; k++)
        for (j = 0; j < n[1]; j++)
            for (i = 0; i < n[0]; i++) {
                int x = lo[0] + i, y = lo[1] + j, z = lo[2] + k;
                const unsigned char *w = (const unsigned char *)pvr_volume_cdata(v) +
                                         (((size_t)z * d[1] + y) * d[0] + x) * es;
                const unsigned char *b = dense + (((size_t)k * n[1] + j) * n[0] + i) * es;
                const unsigned char *s = pad + k * st[2] + j * st[1] + i * st[0];
                size_t q;
                cr_assert(!memcmp(w, b, es), "%s box (%d,%d,%d)-(%d,%d,%d): voxel (%d,%d,%d) differs from the whole read",
                          path, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], x, y, z);
                cr_assert(!memcmp(w, s, es), "%s: strided voxel (%d,%d,%d) differs", path, x, y, z);
                cr_assert_eq(pvr_volume_get(v, x, y, z), tio_value(t, x, y, z));
                for (q = 0; q < es; q++) cr_assert_eq(s[es + q], 0xA5, "%s: the gap after (%d,%d,%d) was written", path, x, y, z);
            }
    pvr_volume_destroy(v);
    free(dense);
    free(pad);
}

/* Corners, edges, faces, 1-voxel boxes, the whole volume. */
static void boxes_match(const char *path, pvr_voxel_type t, const int d[3])
{
    const int X = d[0] - 1, Y = d[1] - 1, Z = d[2] - 1;
    const int box[][6] = {
        {0, 0, 0, X, Y, Z}, {0, 0, 0, 0, 0, 0}, {X, Y, Z, X, Y, Z}, {X, 0, Z, X, 0, Z}, {0, Y, 0, 0, Y, 0},
        {0, Y, 0, X, Y, Z}, {1, 1, 1, X - 1, Y - 1, Z - 1}, {0, 2, 1, X, 2, 1}, {2, 0, 0, 2, Y, Z},
        {1, 0, Z, X, Y, Z}, {0, 0, 0, 1, 1, 1},
    };
    size_t b;
    for (b = 0; b < sizeof box / sizeof box[0]; b++) box_matches(path, t, box[b], box[b] + 3);
}

Test(nrrd, box_each_type_order_attached_detached)
{
    char p[TIO_PATH_MAX], name[64];
    const int d[3] = {6, 5, 4};
    int t, big, det;
    for (t = 0; t < 4; t++)
        for (big = 0; big < 2; big++)
            for (det = 0; det < 2; det++) {
                snprintf(name, sizeof name, "b%d%d%d.%s", t, big, det, det ? "nhdr" : "nrrd");
                nrrd_write(name, (pvr_voxel_type)t, d, big, "raw", det, 0, "spacings: 1 2 3\n", p);
                boxes_match(p, (pvr_voxel_type)t, d);
            }
}

Test(nrrd, box_honours_line_and_byte_skip)
{
    char p[TIO_PATH_MAX];
    size_t len;
    unsigned char *b = tio_voxels(PVR_UINT16, D, 1, &len);
    write_header_only("ls.nrrd",
                      "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "line skip: 2\nbyte skip: 3\n\n",
                      p);
    tio_write_file(p, "junk line\r\nmore\nabc", 19, "ab");
    tio_write_file(p, b, len, "ab");
    boxes_match(p, PVR_UINT16, D);
    write_header_only("bs.nrrd",
                      "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: big\nencoding: raw\n"
                      "byte skip: -1\n\n",
                      p);
    tio_write_file(p, "some other header", 17, "ab");
    tio_write_file(p, b, len, "ab");
    boxes_match(p, PVR_UINT16, D);
    free(b);
}

static void box_fail(const char *path, const pvr_read_opts *o, const int lo[3], const int hi[3], pvr_status want,
                     const char *needle)
{
    unsigned char buf[4096];
    pvr_err err = {""};
    pvr_status s = pvr_volume_read_nrrd_box(path, o, lo, hi, buf, NULL, NULL, &err);
    cr_expect_eq(s, want, "%s: got %s, want %s (%s)", path, pvr_status_name(s), pvr_status_name(want), err.msg);
    cr_expect(err.msg[0] != '\0', "no error message");
    if (needle) cr_expect(strstr(err.msg, needle) != NULL, "message '%s' lacks '%s'", err.msg, needle);
}

Test(nrrd, box_refusals)
{
    char p[TIO_PATH_MAX], q[TIO_PATH_MAX], root[TIO_PATH_MAX];
    const int lo[3] = {0, 0, 0}, hi[3] = {4, 3, 2};
    pvr_nrrd_info in;
    pvr_err err = {""};
    pvr_read_opts ro = {NULL, 0};
    unsigned char buf[256];
    size_t len;
    unsigned char *b = tio_voxels(PVR_UINT8, D, 0, &len);

    nrrd_write("g.nrrd", PVR_INT16, D, 0, "gzip", 0, 0, "", p);
    box_fail(p, NULL, lo, hi, PVR_ENOTSUP, "gzip");
    cr_assert_eq(pvr_volume_nrrd_info(p, NULL, &in, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(in.boxable, 0);
    cr_expect(in.dims[0] == 5 && in.dims[1] == 4 && in.dims[2] == 3 && in.type == PVR_INT16);
    write_header_only("a.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: ascii\n\n1 2 3 4 5 6 7 8",
                      p);
    box_fail(p, NULL, lo, lo, PVR_ENOTSUP, "ascii");
    /* Several data files: read whole. */
    write_raw_slab("s0.raw", b, len / 3);
    write_raw_slab("s1.raw", b, len / 3);
    write_raw_slab("s2.raw", b, len / 3);
    write_header_only("l.nhdr",
                      "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: raw\ndata file: LIST\ns0.raw\ns1.raw\n"
                      "s2.raw\n",
                      p);
    box_fail(p, NULL, lo, hi, PVR_ENOTSUP, "multi-file");

    nrrd_write("x.nrrd", PVR_UINT8, D, 0, "raw", 0, 0, "", p);
    cr_assert_eq(pvr_volume_nrrd_info(p, NULL, &in, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(in.boxable, 1);
    {
        const int out_hi[3] = {5, 3, 2}, neg[3] = {-1, 0, 0}, zhi[3] = {4, 3, 3}, rev_lo[3] = {3, 0, 0},
                  rev_hi[3] = {2, 3, 2};
        box_fail(p, NULL, lo, out_hi, PVR_ERANGE, "along x");
        box_fail(p, NULL, neg, hi, PVR_ERANGE, "outside");
        box_fail(p, NULL, lo, zhi, PVR_ERANGE, "along z");
        box_fail(p, NULL, rev_lo, rev_hi, PVR_ERANGE, "lo > hi");
    }
    cr_expect_eq(pvr_volume_read_nrrd_box(p, NULL, NULL, hi, buf, NULL, NULL, &err), PVR_EINVAL);
    cr_expect_eq(pvr_volume_read_nrrd_box(p, NULL, lo, hi, NULL, NULL, NULL, &err), PVR_EINVAL);
    /* One byte short / long: the whole file is checked even for a small box. */
    tio_truncate(p, tio_file_size(p) - 1);
    box_fail(p, NULL, lo, lo, PVR_ETRUNCATED, NULL);
    nrrd_write("y.nrrd", PVR_UINT8, D, 0, "raw", 0, 0, "", p);
    tio_write_file(p, "x", 1, "ab");
    box_fail(p, NULL, lo, lo, PVR_EFORMAT, "follow");
    nrrd_write("z.nhdr", PVR_FLOAT32, D, 1, "raw", 1, 0, "", p);
    snprintf(q, sizeof q, "%.1000s.data", p);
    tio_truncate(q, tio_file_size(q) - 4);
    box_fail(p, NULL, lo, lo, PVR_ETRUNCATED, "data file");

    /* The data root confines detached data; a FIFO is never read. */
    {
        tio_path(root, "root");
        cr_assert_eq(mkdir(root, 0700), 0);
        tio_write_file(tio_path(q, "e.raw"), b, len, "wb");
        write_header_only("root/esc.nhdr",
                          "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: raw\ndata file: ../e.raw\n", p);
        ro.data_root = NULL;
        boxes_match(p, PVR_UINT8, D); /* readable without a root */
        ro.data_root = root;
        box_fail(p, &ro, lo, lo, PVR_EINVAL, "outside the data root");
    }
    write_header_only("abs.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: raw\ndata file: /etc/passwd\n",
                      p);
    box_fail(p, &ro, lo, lo, PVR_EINVAL, "absolute");
    tio_path(q, "fifo.raw");
    cr_assert_eq(mkfifo(q, 0600), 0);
    write_header_only("f.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: raw\ndata file: fifo.raw\n",
                      p);
    box_fail(p, NULL, lo, lo, PVR_EIO, "FIFO");
    tio_path(q, "nope.nrrd");
    box_fail(q, NULL, lo, lo, PVR_ENOENT, NULL);
    free(b);
}
