/*
 * test_inputs.c - pvr-render against hostile and careless input files:
 * FIFOs and devices wherever a file is read (volume, detached data file,
 * --raw, --tf), malformed NRRDs (a long ASCII token, a format-bearing data
 * file template), a small gzip claiming a huge volume, data files outside
 * --data-root, and a TF with more points than a frame carries.
 *
 * Each case asserts what a user must get: exit 1..127 (no signal, no
 * hang: every run is bounded, and the FIFO cases hung forever before), a
 * message naming the problem, and no output or temporary file left in the
 * scratch folder.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>
#include "hostile.h"

TestSuite(hostile_inputs, .init = hst_setup, .fini = hst_teardown, .timeout = 240);

/* Generous: these fail in milliseconds when right; the bound only turns a
 * hang into a failure on a loaded machine. */
#define BOUND_MS 60000

static const char HDR8[] = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\n";

/* pvr-render ARGS... -s 16x16 -q -o out.png in the scratch folder, expected
 * to fail naming needle, leaving only the files in keep. */
static void expect_render_fails(const char *const *args, const char *needle, const char *const *keep,
                                const char *what)
{
    char *argv[32], dir_out[512], first[256];
    pvrt_result r;
    int n = 0, i;
    argv[n++] = (char *)HST_RENDER;
    for (i = 0; args[i]; i++) argv[n++] = (char *)args[i];
    argv[n++] = (char *)"-s";
    argv[n++] = (char *)"16x16";
    argv[n++] = (char *)"-q";
    argv[n++] = (char *)"-o";
    argv[n++] = (char *)hst_path(dir_out, sizeof dir_out, "out.png");
    argv[n] = NULL;
    cr_assert(chdir(hst_dir) == 0);
    hst_run(argv, NULL, BOUND_MS, &r);
    hst_expect_fail(&r, needle, what);
    cr_expect(!hst_exists("out.png"), "%s: out.png was written", what);
    cr_expect_eq(hst_extra_files(keep, first, sizeof first), 0, "%s: left '%s' behind", what, first);
    pvrt_result_free(&r);
}

static void write_text(const char *name, const char *s) { hst_write(name, s, strlen(s)); }

static void make_fifo(const char *name)
{
    char p[512];
    cr_assert_eq(mkfifo(hst_path(p, sizeof p, name), 0600), 0, "mkfifo %s", p);
}

/* Before: each of these blocked in open() forever (no writer). */
Test(hostile_inputs, fifo_as_any_input_is_refused_not_waited_on)
{
    static const char *const keep1[] = {"vol.nrrd", NULL};
    static const char *const keep2[] = {"d.nhdr", "fifo", NULL};
    static const char *const keep3[] = {"vol.raw", NULL};
    static const char *const keep4[] = {"tf.json", NULL};
    static const char *const keep5[] = {"g.nhdr", "fifo", NULL};
    make_fifo("vol.nrrd");
    {
        const char *a[] = {"vol.nrrd", NULL};
        expect_render_fails(a, "vol.nrrd: is a FIFO", keep1, "FIFO as the volume");
    }
    cr_assert_eq(unlink("vol.nrrd"), 0);
    make_fifo("fifo");
    {
        char h[256];
        const char *a[] = {"d.nhdr", NULL};
        snprintf(h, sizeof h, "%sencoding: raw\ndata file: fifo\n", HDR8);
        write_text("d.nhdr", h);
        expect_render_fails(a, "data file 'fifo': is a FIFO", keep2, "FIFO as the detached data file");
        cr_assert_eq(unlink("d.nhdr"), 0);
        snprintf(h, sizeof h, "%sencoding: gzip\ndata file: fifo\n", HDR8);
        write_text("g.nhdr", h);
        a[0] = "g.nhdr";
        expect_render_fails(a, "FIFO", keep5, "FIFO as a gzip data file");
        cr_assert_eq(unlink("g.nhdr"), 0);
    }
    cr_assert_eq(unlink("fifo"), 0);
    make_fifo("vol.raw");
    {
        const char *a[] = {"vol.raw", "--raw", "4x4x4:uint8", NULL};
        expect_render_fails(a, "vol.raw: is a FIFO", keep3, "FIFO as --raw input");
    }
    cr_assert_eq(unlink("vol.raw"), 0);
    make_fifo("tf.json");
    {
        const char *a[] = {"builtin:ml:8", "--tf", "tf.json", NULL};
        expect_render_fails(a, "tf.json: is a FIFO", keep4, "FIFO as --tf");
    }
}

/* Before: /dev/zero was read (as --raw: 'longer than'; as --tf: 64 MiB,
 * then 'larger than'; as an ascii data file: SIGSEGV in Teem's fscanf). */
Test(hostile_inputs, devices_as_any_input_are_refused_by_name)
{
    static const char *const none[] = {NULL};
    static const char *const keep[] = {"z.nhdr", NULL};
    char h[256];
    {
        const char *a[] = {"/dev/zero", "--raw", "4x4x4:uint8", NULL};
        expect_render_fails(a, "/dev/zero: is a character device", none, "/dev/zero as --raw input");
    }
    {
        const char *a[] = {"builtin:ml:8", "--tf", "/dev/urandom", NULL};
        expect_render_fails(a, "/dev/urandom: is a character device", none, "/dev/urandom as --tf");
    }
    {
        const char *a[] = {"z.nhdr", NULL};
        snprintf(h, sizeof h, "%sencoding: ascii\ndata file: /dev/zero\n", HDR8);
        write_text("z.nhdr", h);
        expect_render_fails(a, "data file '/dev/zero': is a character device", keep, "/dev/zero as ascii data");
        snprintf(h, sizeof h, "%sencoding: gzip\ndata file: /dev/urandom\n", HDR8);
        write_text("z.nhdr", h);
        expect_render_fails(a, "character device", keep, "/dev/urandom as gzip data");
        snprintf(h, sizeof h, "%sencoding: raw\ndata file: /tmp\n", HDR8);
        write_text("z.nhdr", h);
        expect_render_fails(a, "is a directory", keep, "a folder as the data file");
    }
}

/* The reported 1.2 KB file: "stack smashing detected" (signal 6). */
Test(hostile_inputs, ascii_nrrd_with_a_long_token_fails_cleanly)
{
    static const char *const keep[] = {"long.nrrd", NULL};
    const char *a[] = {"long.nrrd", NULL};
    char buf[1400];
    int n = snprintf(buf, sizeof buf, "%sencoding: ascii\n\n", HDR8);
    memset(buf + n, '7', 1100);
    memcpy(buf + n + 1100, " 1 2\n", 6);
    hst_write("long.nrrd", buf, strlen(buf));
    expect_render_fails(a, "ascii value 1 of 64 is longer than 128 characters", keep, "1100-character ascii token");
}

/* Teem passed the template to sprintf: '%s%n' read and wrote memory. */
Test(hostile_inputs, data_file_template_is_no_format_string)
{
    static const char *const keep[] = {"t.nhdr", NULL};
    const char *a[] = {"t.nhdr", NULL};
    char h[256];
    snprintf(h, sizeof h, "%sencoding: raw\ndata file: %%s%%n%%x%%d.raw 0 3 1\n", HDR8);
    write_text("t.nhdr", h);
    expect_render_fails(a, "may hold one %d", keep, "format-bearing data file template");
}

/* A few hundred bytes of gzip claiming 2048 x 2048 x 4096 float32 (64
 * GiB): refused before decompression or allocation, by the memory check
 * or (on a machine with that much memory) by the stream check. The
 * renderer's peak memory stays small. */
Test(hostile_inputs, small_gzip_claiming_a_huge_volume_fails_fast_and_small)
{
    static const char *const keep[] = {"huge.nrrd", NULL};
    const char *a[] = {"huge.nrrd", NULL};
    char path[512], *argv[8], out[512];
    unsigned char zeros[4096];
    struct rusage ru;
    pvrt_result r;
    gzFile g;
    write_text("huge.nrrd",
               "NRRD0004\ntype: float\ndimension: 3\nsizes: 2048 2048 4096\nendian: little\nencoding: gzip\n\n");
    memset(zeros, 0, sizeof zeros);
    g = gzopen(hst_path(path, sizeof path, "huge.nrrd"), "ab");
    cr_assert(g);
    cr_assert_eq(gzwrite(g, zeros, sizeof zeros), (int)sizeof zeros);
    cr_assert_eq(gzclose(g), Z_OK);
    argv[0] = (char *)HST_RENDER;
    argv[1] = path;
    argv[2] = (char *)"-q";
    argv[3] = (char *)"-o";
    argv[4] = (char *)hst_path(out, sizeof out, "out.png");
    argv[5] = NULL;
    hst_run(argv, NULL, BOUND_MS, &r);
    {
        /* Independent truth: more than MemAvailable must be refused as
         * memory (the old reader only found the short stream). */
        unsigned long long kb = 0;
        char line[256];
        FILE *mi = fopen("/proc/meminfo", "r");
        while (mi && fgets(line, sizeof line, mi))
            if (sscanf(line, "MemAvailable: %llu kB", &kb) == 1) break;
        if (mi) fclose(mi);
        hst_expect_fail(&r, kb && kb < (64ull << 20) ? "GiB) are available" : "gzip data", "huge claimed gzip");
        cr_expect(strstr(r.out, "huge.nrrd") != NULL, "%s", r.out);
    }
    pvrt_result_free(&r);
    /* ru_maxrss of the waited-for children (this test's process only ran
     * the renderer): KiB on Linux */
    cr_assert_eq(getrusage(RUSAGE_CHILDREN, &ru), 0);
    cr_expect_lt(ru.ru_maxrss, 256L * 1024, "peak RSS %ld KiB", ru.ru_maxrss);
    (void)a;
    {
        char first[256];
        cr_expect_eq(hst_extra_files(keep, first, sizeof first), 0, "left '%s' behind", first);
    }
}

/* --data-root: data files must resolve inside it. */
Test(hostile_inputs, data_files_outside_the_data_root_are_refused)
{
    static const char *const keep[] = {"root", "secret.raw", NULL};
    char root[512], p[600], h[512];
    unsigned char vox[64];
    memset(vox, 7, sizeof vox);
    hst_path(root, sizeof root, "root");
    cr_assert_eq(mkdir(root, 0700), 0);
    hst_write("secret.raw", vox, sizeof vox);
    snprintf(p, sizeof p, "%s/in.raw", root);
    {
        FILE *f = fopen(p, "wb");
        cr_assert(f);
        cr_assert_eq(fwrite(vox, 1, sizeof vox, f), sizeof vox);
        fclose(f);
    }
#define HDR_IN_ROOT(df)                                                          \
    do {                                                                         \
        FILE *f;                                                                 \
        snprintf(h, sizeof h, "%sencoding: raw\ndata file: %s\n", HDR8, df);     \
        snprintf(p, sizeof p, "%s/h.nhdr", root);                                \
        f = fopen(p, "wb");                                                      \
        cr_assert(f);                                                            \
        fputs(h, f);                                                             \
        fclose(f);                                                               \
    } while (0)
    HDR_IN_ROOT("../secret.raw");
    {
        const char *a[] = {p, "--data-root", root, NULL};
        expect_render_fails(a, "outside the data root", keep, "'..' out of the data root");
    }
    HDR_IN_ROOT("/etc/passwd");
    {
        const char *a[] = {p, "--data-root", root, NULL};
        expect_render_fails(a, "absolute name", keep, "absolute data file name under --data-root");
    }
    {
        char link[600];
        snprintf(link, sizeof link, "%s/link.raw", root);
        cr_assert_eq(symlink("/etc/passwd", link), 0);
        HDR_IN_ROOT("link.raw");
        {
            const char *a[] = {p, "--data-root", root, NULL};
            expect_render_fails(a, "/etc/passwd, outside the data root", keep, "a link out of the data root");
        }
    }
    {
        const char *a[] = {p, "--data-root", "/nonexistent-root", NULL};
        expect_render_fails(a, "data root '/nonexistent-root'", keep, "a missing data root");
    }
    /* inside the root it renders */
    HDR_IN_ROOT("in.raw");
    {
        char *argv[10], out[512];
        pvrt_result r;
        argv[0] = (char *)HST_RENDER;
        argv[1] = p;
        argv[2] = (char *)"--data-root";
        argv[3] = root;
        argv[4] = (char *)"-s";
        argv[5] = (char *)"8x8";
        argv[6] = (char *)"-q";
        argv[7] = (char *)"-o";
        argv[8] = (char *)hst_path(out, sizeof out, "ok.png");
        argv[9] = NULL;
        hst_run(argv, NULL, BOUND_MS, &r);
        cr_expect_eq(r.exit_code, 0, "inside the root: %s", r.out);
        pvrt_result_free(&r);
    }
#undef HDR_IN_ROOT
}

/* A TF of 10^5 points in descending order: before, an O(n^2) insertion of
 * seconds, then every frame failed with "update: bad header from rank 0".
 * Now refused while parsing, naming the limit. */
Test(hostile_inputs, tf_with_more_points_than_a_frame_carries)
{
    static const char *const keep[] = {"big.json", NULL};
    const char *a[] = {"builtin:ml:8", "--tf", "big.json", NULL};
    const int n = 100000;
    char path[512];
    FILE *f = fopen(hst_path(path, sizeof path, "big.json"), "wb");
    int i;
    cr_assert(f);
    fputs("{\"RGBPoints\": [", f);
    for (i = 0; i < n; i++) fprintf(f, "%s%d,0,1,0", i ? "," : "", n - i);
    fputs("]}", f);
    cr_assert_eq(fclose(f), 0);
    expect_render_fails(a, "at most 65536 (PVR_TF_MAX_POINTS)", keep, "a 10^5-point TF");
}
