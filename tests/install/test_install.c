/*
 * test_install.c - `make install` gives a library a host application can
 * build against with pkg-config alone.
 *
 * Installs the current build (PVR_BUILD_DIR, without rebuilding: NOBUILD=1)
 * into a fresh temporary prefix, then builds apps/examples/host-app.c with
 * `cc $(pkg-config --cflags --libs pvr)` (PKG_CONFIG_PATH pointing at the
 * prefix only), runs it without LD_LIBRARY_PATH (pvr.pc's Libs carry an
 * rpath to the prefix: the loader must find the installed libpvr.so.0 by
 * itself, ldd says which file) and checks the PNG it writes: signature, IHDR size, and that it shows something. Also:
 * the SONAME and symlinks, the headers (transport_plugin.h included), a
 * static link through Libs.private, and that `make uninstall` removes
 * everything it put there. Each step runs under a time bound; the prefix
 * is removed at the end.
 *
 * When the build under test is sanitized (libpvr.so needs libasan), the
 * host app is compiled with the same sanitizers, as a real user would.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "pvr/pvr.h"
#include "support/launch.h"

#define STEP_MS 120000

static char prefix[128];

static void inst_setup(void)
{
    snprintf(prefix, sizeof prefix, "/tmp/pvr-install-XXXXXX");
    cr_assert_not_null(mkdtemp(prefix));
}

static void inst_teardown(void)
{
    char cmd[512];
    if (!prefix[0]) return;
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", prefix);
    if (system(cmd) != 0) cr_log_warn("could not remove %s", prefix);
}

/* Runs a shell command line under the bound; asserts it exits 0. */
static void inst_sh(const char *script, pvrt_result *r)
{
    char *argv[] = {"sh", "-c", (char *)script, NULL};
    cr_assert_eq(pvrt_run(argv, NULL, STEP_MS, r), 0, "could not start: %s", script);
    cr_assert(!r->timed_out, "timed out after %d ms: %s\n%s", STEP_MS, script, r->out);
    cr_assert_eq(r->exit_code, 0, "exit %d: %s\n%s", r->exit_code, script, r->out);
}

static void inst_install(void)
{
    char cmd[1024];
    pvrt_result r;
    /* The child make must not inherit a parent make's jobserver. */
    snprintf(cmd, sizeof cmd,
             "env -u MAKEFLAGS -u MFLAGS -u MAKELEVEL make --no-print-directory -C '%s' install NOBUILD=1 "
             "BUILD='%s' PREFIX='%s' 2>&1",
             PVR_SOURCE_DIR, PVR_BUILD_DIR, prefix);
    inst_sh(cmd, &r);
    pvrt_result_free(&r);
}

static int inst_exists(const char *rel)
{
    char p[1024];
    struct stat st;
    snprintf(p, sizeof p, "%s/%s", prefix, rel);
    return lstat(p, &st) == 0;
}

/* Big-endian u32. */
static unsigned inst_be32(const unsigned char *b)
{
    return (unsigned)b[0] << 24 | (unsigned)b[1] << 16 | (unsigned)b[2] << 8 | (unsigned)b[3];
}

/* Checks the PNG at path is w x h by its own bytes, and that pvr can read
 * it back with some non-black pixels (the head is in view). */
static void inst_check_png(const char *path, int w, int h)
{
    static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    unsigned char b[33];
    FILE *f = fopen(path, "rb");
    pvr_image *img = NULL;
    pvr_err err;
    size_t i, n, lit = 0;
    const float *px;
    cr_assert_not_null(f, "no image at %s", path);
    n = fread(b, 1, sizeof b, f);
    fclose(f);
    cr_assert_eq(n, sizeof b, "%s: only %zu bytes", path, n);
    cr_assert(memcmp(b, sig, 8) == 0, "%s: not a PNG signature", path);
    cr_assert(memcmp(b + 12, "IHDR", 4) == 0, "%s: first chunk is not IHDR", path);
    cr_assert_eq(inst_be32(b + 16), (unsigned)w);
    cr_assert_eq(inst_be32(b + 20), (unsigned)h);
    memset(&err, 0, sizeof err);
    cr_assert_eq(pvr_image_read(path, &img, &err), PVR_OK, "%s: %s", path, err.msg);
    cr_assert_eq(pvr_image_width(img), w);
    cr_assert_eq(pvr_image_height(img), h);
    px = pvr_image_cpixels(img);
    n = (size_t)w * (size_t)h;
    for (i = 0; i < n; i++)
        if (px[4 * i] + px[4 * i + 1] + px[4 * i + 2] > 0.05f) lit++;
    pvr_image_destroy(img);
    /* builtin:head at zoom 1 covers a good part of the frame */
    cr_assert(lit > n / 20, "%s: only %zu of %zu pixels lit", path, lit, n);
    cr_assert(lit < n, "%s: every pixel lit", path);
}

/* "-fsanitize=..." when the installed libpvr.so was built with ASan. */
static const char *inst_san_flags(void)
{
    char cmd[512];
    pvrt_result r;
    const char *flags = "";
    snprintf(cmd, sizeof cmd, "readelf -d '%s/lib/libpvr.so.0'", prefix);
    inst_sh(cmd, &r);
    if (strstr(r.out, "libasan")) flags = "-fsanitize=address,undefined";
    else if (strstr(r.out, "libtsan")) flags = "-fsanitize=thread";
    pvrt_result_free(&r);
    return flags;
}

TestSuite(install, .init = inst_setup, .fini = inst_teardown, .timeout = 300);

Test(install, layout_soname_and_headers)
{
    static const char *files[] = {"include/pvr/pvr.h", "include/pvr/status.h", "include/pvr/transport_plugin.h",
                                  "include/pvr/frame.h", "lib/libpvr.a", "lib/libpvr.so", "lib/libpvr.so.0",
                                  "lib/libpvr.so.0.1.0", "lib/pkgconfig/pvr.pc", "bin/pvr-render", "bin/pvr-run",
                                  NULL};
    char cmd[1024], link[256], p[512];
    pvrt_result r;
    DIR *d;
    struct dirent *e;
    int nsrc = 0, ndst = 0;
    ssize_t n;
    inst_install();
    for (int i = 0; files[i]; i++) cr_expect(inst_exists(files[i]), "missing %s/%s", prefix, files[i]);

    /* every public header is installed */
    cr_assert_not_null(d = opendir(PVR_SOURCE_DIR "/include/pvr"));
    while ((e = readdir(d))) {
        size_t l = strlen(e->d_name);
        if (l > 2 && !strcmp(e->d_name + l - 2, ".h")) {
            nsrc++;
            snprintf(p, sizeof p, "include/pvr/%s", e->d_name);
            if (inst_exists(p)) ndst++;
            else cr_expect(0, "header %s not installed", e->d_name);
        }
    }
    closedir(d);
    cr_expect_eq(nsrc, ndst);

    /* versioned SONAME and the symlink chain */
    snprintf(cmd, sizeof cmd, "readelf -d '%s/lib/libpvr.so.0.1.0'", prefix);
    inst_sh(cmd, &r);
    cr_expect(strstr(r.out, "Library soname: [libpvr.so.0]") != NULL, "SONAME is not libpvr.so.0:\n%s", r.out);
    pvrt_result_free(&r);
    snprintf(p, sizeof p, "%s/lib/libpvr.so", prefix);
    n = readlink(p, link, sizeof link - 1);
    cr_assert(n > 0);
    link[n] = 0;
    cr_expect_str_eq(link, "libpvr.so.0");
    snprintf(p, sizeof p, "%s/lib/libpvr.so.0", prefix);
    n = readlink(p, link, sizeof link - 1);
    cr_assert(n > 0);
    link[n] = 0;
    cr_expect_str_eq(link, "libpvr.so.0.1.0");

    /* pkg-config sees the version */
    snprintf(cmd, sizeof cmd, "PKG_CONFIG_PATH='%s/lib/pkgconfig' PKG_CONFIG_LIBDIR=/nonexistent pkg-config --modversion pvr",
             prefix);
    inst_sh(cmd, &r);
    cr_expect(strncmp(r.out, PVR_VERSION, strlen(PVR_VERSION)) == 0, "pkg-config --modversion: %s", r.out);
    pvrt_result_free(&r);
}

Test(install, host_app_builds_with_pkg_config_and_renders)
{
    char cmd[2048], png[512], lib[512];
    pvrt_result r;
    inst_install();
    /* only the installed copy: no -I/-L into the source or build tree */
    snprintf(cmd, sizeof cmd,
             "cd '%s' && export PKG_CONFIG_PATH='%s/lib/pkgconfig' && "
             "cc -std=c99 -pedantic -Wall -Wextra -Werror %s '%s/apps/examples/host-app.c' -o host-app "
             "$(pkg-config --cflags --libs pvr) 2>&1",
             prefix, prefix, inst_san_flags(), PVR_SOURCE_DIR);
    inst_sh(cmd, &r);
    pvrt_result_free(&r);

    /* the binary needs libpvr.so.0 and carries the prefix's lib as its
     * run path (from pvr.pc's Libs) */
    snprintf(cmd, sizeof cmd, "readelf -d '%s/host-app'", prefix);
    inst_sh(cmd, &r);
    cr_expect(strstr(r.out, "Shared library: [libpvr.so.0]") != NULL, "host-app does not need libpvr.so.0:\n%s",
              r.out);
    snprintf(lib, sizeof lib, "path: [%s/lib]", prefix);
    cr_expect(strstr(r.out, lib) != NULL, "host-app has no rpath/runpath %s/lib:\n%s", prefix, r.out);
    pvrt_result_free(&r);

    /* with no LD_LIBRARY_PATH the loader picks the installed copy */
    snprintf(cmd, sizeof cmd, "cd '%s' && env -u LD_LIBRARY_PATH ldd ./host-app", prefix);
    inst_sh(cmd, &r);
    snprintf(lib, sizeof lib, "libpvr.so.0 => %s/lib/libpvr.so.0", prefix);
    cr_expect(strstr(r.out, lib) != NULL, "libpvr.so.0 is not resolved from %s/lib:\n%s", prefix, r.out);
    pvrt_result_free(&r);

    snprintf(cmd, sizeof cmd, "cd '%s' && env -u LD_LIBRARY_PATH ./host-app --help", prefix);
    inst_sh(cmd, &r);
    cr_expect(strstr(r.out, "usage: host-app") != NULL, "%s", r.out);
    pvrt_result_free(&r);

    snprintf(cmd, sizeof cmd, "cd '%s' && env -u PVR_TRANSPORT -u LD_LIBRARY_PATH ./host-app -s 96x80 -o '%s/head.png'",
             prefix, prefix);
    inst_sh(cmd, &r);
    pvrt_result_free(&r);
    snprintf(png, sizeof png, "%s/head.png", prefix);
    inst_check_png(png, 96, 80);

    /* a bad volume is an error with a message, not a crash */
    snprintf(cmd, sizeof cmd, "cd '%s' && env -u LD_LIBRARY_PATH ./host-app -o x.png /nonexistent.nrrd; echo rc=$?",
             prefix);
    inst_sh(cmd, &r);
    cr_expect(strstr(r.out, "rc=1") != NULL, "%s", r.out);
    cr_expect(strstr(r.out, "nonexistent") != NULL, "message does not name the file: %s", r.out);
    pvrt_result_free(&r);
}

/* apps/examples/insitu.c against the installed copy only: one process,
 * two time steps, one image each */
Test(install, insitu_example_builds_and_renders)
{
    char cmd[2048], png[512];
    pvrt_result r;
    inst_install();
    snprintf(cmd, sizeof cmd,
             "cd '%s' && export PKG_CONFIG_PATH='%s/lib/pkgconfig' && "
             "cc -std=c99 -pedantic -Wall -Wextra -Werror %s '%s/apps/examples/insitu.c' -o insitu "
             "$(pkg-config --cflags --libs pvr) -lm 2>&1",
             prefix, prefix, inst_san_flags(), PVR_SOURCE_DIR);
    inst_sh(cmd, &r);
    pvrt_result_free(&r);
    snprintf(cmd, sizeof cmd, "cd '%s' && env -u PVR_TRANSPORT LD_LIBRARY_PATH='%s/lib' ./insitu -n 24 -t 2 -s 64x48 -o '%s/step'",
             prefix, prefix, prefix);
    inst_sh(cmd, &r);
    cr_expect(strstr(r.out, "2 steps of a 24^3 grid on 1 rank(s)") != NULL, "%s", r.out);
    pvrt_result_free(&r);
    for (int k = 0; k < 2; k++) {
        snprintf(png, sizeof png, "%s/step-%d.png", prefix, k);
        inst_check_png(png, 64, 48);
    }
}

/* The compositor-only example, built from the installed copy alone and run
 * in one process (tests/compositor runs it over shm and mpi and checks its
 * image). */
Test(install, composite_only_example_builds_and_runs)
{
    char cmd[2048];
    pvrt_result r;
    inst_install();
    snprintf(cmd, sizeof cmd,
             "cd '%s' && export PKG_CONFIG_PATH='%s/lib/pkgconfig' && "
             "cc -std=c99 -pedantic -Wall -Wextra -Werror %s '%s/apps/examples/composite-only.c' -o composite-only "
             "$(pkg-config --cflags --libs pvr) 2>&1",
             prefix, prefix, inst_san_flags(), PVR_SOURCE_DIR);
    inst_sh(cmd, &r);
    pvrt_result_free(&r);
    snprintf(cmd, sizeof cmd,
             "cd '%s' && env -u PVR_TRANSPORT ./composite-only -s 64x48 -n 2 -o '%s/layers.pam'", prefix, prefix);
    inst_sh(cmd, &r);
    cr_expect(strstr(r.out, "2 frames of 1 layers") != NULL, "%s", r.out);
    pvrt_result_free(&r);
}

Test(install, static_link_through_libs_private)
{
    char cmd[2048], png[512];
    pvrt_result r;
    inst_install();
    /* libpvr.a plus the static deps pvr.pc lists in Libs.private */
    snprintf(cmd, sizeof cmd,
             "cd '%s' && export PKG_CONFIG_PATH='%s/lib/pkgconfig' && "
             "cc -std=c99 %s '%s/apps/examples/host-app.c' -o host-app-static $(pkg-config --cflags pvr) "
             "%s/lib/libpvr.a $(pkg-config --static --libs pvr | sed 's/-lpvr//') 2>&1 && "
             "readelf -d host-app-static",
             prefix, prefix, inst_san_flags(), PVR_SOURCE_DIR, prefix);
    inst_sh(cmd, &r);
    cr_expect(strstr(r.out, "libpvr.so") == NULL, "static build still needs libpvr.so:\n%s", r.out);
    pvrt_result_free(&r);
    snprintf(cmd, sizeof cmd, "cd '%s' && ./host-app-static -s 64x64 -o '%s/static.png'", prefix, prefix);
    inst_sh(cmd, &r);
    pvrt_result_free(&r);
    snprintf(png, sizeof png, "%s/static.png", prefix);
    inst_check_png(png, 64, 64);
}

Test(install, uninstall_removes_what_install_put)
{
    char cmd[1024];
    pvrt_result r;
    inst_install();
    cr_assert(inst_exists("lib/libpvr.so.0"));
    snprintf(cmd, sizeof cmd,
             "env -u MAKEFLAGS -u MFLAGS -u MAKELEVEL make --no-print-directory -C '%s' uninstall NOBUILD=1 "
             "BUILD='%s' PREFIX='%s' >/dev/null 2>&1 && find '%s' -type f -o -type l",
             PVR_SOURCE_DIR, PVR_BUILD_DIR, prefix, prefix);
    inst_sh(cmd, &r);
    cr_expect(r.out_len == 0, "left after uninstall:\n%s", r.out);
    pvrt_result_free(&r);
}

Test(install, destdir_is_honoured)
{
    char cmd[1024];
    pvrt_result r;
    snprintf(cmd, sizeof cmd,
             "env -u MAKEFLAGS -u MFLAGS -u MAKELEVEL make --no-print-directory -C '%s' install NOBUILD=1 "
             "BUILD='%s' PREFIX=/opt/pvrtest DESTDIR='%s/stage' 2>&1 && "
             "grep '^prefix=' '%s/stage/opt/pvrtest/lib/pkgconfig/pvr.pc'",
             PVR_SOURCE_DIR, PVR_BUILD_DIR, prefix, prefix);
    inst_sh(cmd, &r);
    /* files under DESTDIR, but the .pc names the final prefix */
    cr_expect(strstr(r.out, "prefix=/opt/pvrtest") != NULL, "%s", r.out);
    pvrt_result_free(&r);
    cr_expect(inst_exists("stage/opt/pvrtest/lib/libpvr.so.0.1.0"));
    cr_expect(inst_exists("stage/opt/pvrtest/include/pvr/transport_plugin.h"));
}
