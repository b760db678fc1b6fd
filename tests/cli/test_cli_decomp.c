/*
 * test_cli_decomp.c - pvr-render --decomp kd|slabs|blocks:AxBxC: every rank
 * loads only its block (pvr_ctx_set_block) instead of rank 0 scattering
 * the whole volume.
 *
 * Truth: the one-process image of the same volume (pvr-render without a
 * transport), compared in 32-bit EXR within 1e-5 with early termination
 * off; bad layouts fail with a message.
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include "pvr/pvr.h"

#define RENDER PVR_BUILD_DIR "/bin/pvr-render"
#define RUN PVR_BUILD_DIR "/bin/pvr-run"

static char dir[256];

static void setup(void)
{
    snprintf(dir, sizeof dir, "/tmp/pvr-cli-decomp-XXXXXX");
    cr_assert(mkdtemp(dir) != NULL);
}

static void teardown(void)
{
    char cmd[512];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0) cr_log_warn("cleanup of %s failed", dir);
}

/* Runs a shell command in dir with a time bound; exit status, output in out. */
static int sh(const char *cmd, char *out, size_t cap)
{
    char full[4096], log[300];
    FILE *f;
    size_t n;
    int st;
    snprintf(log, sizeof log, "%s/log.txt", dir);
    snprintf(full, sizeof full, "cd '%s' && timeout 120 %s >'%s' 2>&1", dir, cmd, log);
    st = system(full);
    f = fopen(log, "r");
    n = f ? fread(out, 1, cap - 1, f) : 0;
    out[n] = 0;
    if (f) fclose(f);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

static pvr_image *load(const char *name)
{
    char p[512];
    pvr_image *img = NULL;
    pvr_err err = {{0}};
    snprintf(p, sizeof p, "%s/%s", dir, name);
    cr_assert_eq(pvr_image_read(p, &img, &err), PVR_OK, "%s: %s", name, err.msg);
    return img;
}

TestSuite(cli_decomp, .init = setup, .fini = teardown, .timeout = 240);

typedef struct dcase {
    char volume[96];
    char layout[32];
    int p;
    char strategy[24];
    char backend[8];
} dcase;

ParameterizedTestParameters(cli_decomp, matches_one_process)
{
    static dcase c[] = {
        {"builtin:ml:33", "kd", 3, "binary-swap", "shm"},
        {"builtin:ml:33:uint8", "slabs", 5, "direct-send", "shm"},
        {"builtin:shells:30", "blocks:2x2x2", 8, "radix-k", "shm"},
        {"builtin:head", "blocks:3x1x2", 6, "binary-swap", "shm"}, /* read whole on each rank */
        {"RAW", "blocks:1x2x2", 4, "serial", "shm"},               /* pread of the block's rows */
        {"RAW", "slabs", 3, "binary-swap", "shm"},
        {"builtin:ml:33:uint16", "blocks:1x3x1", 3, "binary-swap", "zmq"},
        {"builtin:shells:30", "slabs", 4, "radix-k", "zmq"},
    };
    return cr_make_param_array(dcase, c, sizeof c / sizeof c[0]);
}

ParameterizedTest(dcase *c, cli_decomp, matches_one_process)
{
    char cmd[2048], out[16384], vol[256];
    const char *common = "--ert 1 --size 64x48 --tf transparent --azimuth 35 --elevation 25 -j 1 -q";
    pvr_image *ref, *img;
    double d;
    if (!strcmp(c->volume, "RAW")) { /* a raw int16 file with unequal sides */
        int dims[3] = {30, 26, 22};
        size_t n = (size_t)dims[0] * dims[1] * dims[2];
        short *v = malloc(n * sizeof *v);
        char p[512];
        FILE *f;
        for (size_t i = 0; i < n; i++) {
            int x = (int)(i % 30), y = (int)(i / 30 % 26), z = (int)(i / (30 * 26));
            v[i] = (short)(((x - 15) * (x - 15) + (y - 13) * (y - 13) + (z - 11) * (z - 11)) * 40 - 6000);
        }
        snprintf(p, sizeof p, "%s/v.raw", dir);
        f = fopen(p, "wb");
        cr_assert(f && fwrite(v, sizeof *v, n, f) == n);
        fclose(f);
        free(v);
        snprintf(vol, sizeof vol, "v.raw --raw 30x26x22:int16:1,1.5,2");
    } else {
        snprintf(vol, sizeof vol, "%s", c->volume);
    }
    snprintf(cmd, sizeof cmd, "%s %s %s -o ref.exr", RENDER, vol, common);
    cr_assert_eq(sh(cmd, out, sizeof out), 0, "%s: %s", cmd, out);
    snprintf(cmd, sizeof cmd, "%s -n %d -t %s --timeout 60000 -- %s --transport %s --decomp %s -c %s %s %s -o d.exr",
             RUN, c->p, c->backend, RENDER, c->backend, c->layout, c->strategy, vol, common);
    cr_assert_eq(sh(cmd, out, sizeof out), 0, "%s: %s", cmd, out);
    ref = load("ref.exr");
    img = load("d.exr");
    {
        const float *px = pvr_image_cpixels(ref);
        double amax = 0;
        for (size_t i = 3; i < (size_t)64 * 48 * 4; i += 4)
            if (px[i] > amax) amax = px[i];
        cr_assert_gt(amax, 0.05, "the reference image is (nearly) empty: the comparison would prove nothing");
    }
    d = pvr_image_max_abs_diff(ref, img);
    cr_assert_leq(d, 1e-5, "%s --decomp %s at p = %d (%s, %s) differs from the one-process image by %g", c->volume,
                  c->layout, c->p, c->strategy, c->backend, d);
    pvr_image_destroy(ref);
    pvr_image_destroy(img);
}

Test(cli_decomp, bad_layouts_are_named)
{
    char cmd[1024], out[8192];
    int rc;
    snprintf(cmd, sizeof cmd, "%s --decomp blocks:2x2 builtin:ml:20 -o x.png", RENDER);
    rc = sh(cmd, out, sizeof out);
    cr_expect(rc != 0 && rc < 128 && strstr(out, "--decomp 'blocks:2x2'"), "rc %d: %s", rc, out);
    snprintf(cmd, sizeof cmd, "%s -n 3 -t shm -- %s --transport shm --decomp blocks:2x2x1 builtin:ml:20 -o x.png",
             RUN, RENDER);
    rc = sh(cmd, out, sizeof out);
    cr_expect(rc != 0 && strstr(out, "4 blocks for 3 ranks"), "rc %d: %s", rc, out);
    snprintf(cmd, sizeof cmd, "%s --decomp kd --error-budget 0.01 builtin:ml:20 -o x.png", RENDER);
    rc = sh(cmd, out, sizeof out);
    cr_expect(rc != 0 && rc < 128 && strstr(out, "not with --decomp"), "rc %d: %s", rc, out);
}

/* apps/examples/insitu.c: the host's z slabs without ghosts, 5 time steps;
 * every step's image at p = 3 and 4 must equal the one-process run's. */
Test(cli_decomp, insitu_example_matches_one_process)
{
    char cmd[2048], out[16384];
    const char *ex = PVR_BUILD_DIR "/examples/insitu";
    snprintf(cmd, sizeof cmd, "%s -n 40 -s 64x64 -o one.exr", ex);
    cr_assert_eq(sh(cmd, out, sizeof out), 0, "%s: %s", cmd, out);
    cr_assert(strstr(out, "5 steps of a 40^3 grid on 1 rank(s)"), "%s", out);
    for (int p = 3; p <= 4; p++) {
        snprintf(cmd, sizeof cmd, "%s -n %d -t shm --timeout 60000 -- %s -n 40 -s 64x64 -o p%d.exr", RUN, p, ex, p);
        cr_assert_eq(sh(cmd, out, sizeof out), 0, "%s: %s", cmd, out);
        for (int s = 0; s < 5; s++) {
            char a[64], b[64];
            pvr_image *ia, *ib;
            const float *px;
            double amax = 0, d;
            snprintf(a, sizeof a, "one-%d.exr", s);
            snprintf(b, sizeof b, "p%d-%d.exr", p, s);
            ia = load(a);
            ib = load(b);
            px = pvr_image_cpixels(ia);
            for (size_t i = 3; i < (size_t)64 * 64 * 4; i += 4)
                if (px[i] > amax) amax = px[i];
            cr_assert_gt(amax, 0.05, "step %d's image is (nearly) empty", s);
            d = pvr_image_max_abs_diff(ia, ib);
            cr_assert_leq(d, 1e-5, "insitu example at p = %d, step %d, differs from p = 1 by %g", p, s, d);
            pvr_image_destroy(ia);
            pvr_image_destroy(ib);
        }
    }
    /* consecutive steps differ: the field does move */
    {
        pvr_image *s0 = load("one-0.exr"), *s1 = load("one-1.exr");
        cr_assert_gt(pvr_image_max_abs_diff(s0, s1), 1e-3, "steps 0 and 1 give the same image");
        pvr_image_destroy(s0);
        pvr_image_destroy(s1);
    }
}

/* The mpi backend: mpirun starts the ranks, pvr-render joins the job. */
Test(cli_decomp, mpi_blocks_match_one_process)
{
    char cmd[2048], out[16384];
    const char *common = "--ert 1 --size 64x48 --tf transparent --azimuth 35 --elevation 25 -j 1 -q";
    pvr_image *ref, *img;
    double d;
    if (!pvr_transport_available("mpi") || system("command -v mpirun >/dev/null 2>&1") != 0)
        cr_skip_test("no mpi transport or no mpirun");
    snprintf(cmd, sizeof cmd, "%s builtin:ml:33 %s -o ref.exr", RENDER, common);
    cr_assert_eq(sh(cmd, out, sizeof out), 0, "%s: %s", cmd, out);
    snprintf(cmd, sizeof cmd,
             "env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 mpirun --oversubscribe -np 4 %s "
             "--decomp blocks:2x1x2 -c binary-swap builtin:ml:33 %s -o d.exr",
             RENDER, common);
    cr_assert_eq(sh(cmd, out, sizeof out), 0, "%s: %s", cmd, out);
    ref = load("ref.exr");
    img = load("d.exr");
    d = pvr_image_max_abs_diff(ref, img);
    cr_assert_leq(d, 1e-5, "mpi --decomp blocks:2x1x2 at p = 4 differs from the one-process image by %g", d);
    pvr_image_destroy(ref);
    pvr_image_destroy(img);
}
