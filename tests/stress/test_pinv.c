/*
 * test_pinv.c - stress case (g): p-invariance up to p = 64 for every
 * strategy, on the shm backend, and case (a) on the real compositors.
 *
 * dist_check renders the scene on p ranks with serial, direct-send and
 * binary-swap and compares each final image with the one-process render of
 * the whole volume (and the strategies with each other): max abs <= 1e-5.
 * Bound: the bricks take exactly the whole volume's lattice samples
 * (render.h), so only the compositing order of the float "over"s differs:
 * at most ceil(log2 p) + p extra roundings of ~2u on values <= 1, i.e.
 * (6 + 64) * 1.2e-7 = 8.4e-6 < 1e-5 at p = 64 in the worst case (a chain
 * of 64 partials in serial/direct-send; the tree's 6 levels for
 * binary-swap).
 * comp_check composites random partial images (p = 64) and checks the
 * result against a one-process composite within 1e-5, with --full also the
 * exact binary-swap byte count. stress_layers deals the 10,000 layers of
 * case (a) to the ranks in visibility order and checks every strategy
 * against the long-double reference (1e-4 relative, the bound of
 * test_layers.c).
 *
 * Every job runs under pvr-run with a time bound; none may leave a
 * /dev/shm segment behind. Under the sanitizers (PVR_SANITIZE set, as
 * tests/run.sh's sanitize runs have it) each p = 64 program runs once
 * instead of with every variant: 64 ASan processes on 2 cores take ~30 s
 * per job.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "stress.h"

#define BOUND_MS 120000

static int sanitized(void) { return getenv("PVR_SANITIZE") != NULL; }

static void skip_without_shm(void)
{
    if (!pvr_transport_available("shm")) cr_skip_test("the shm backend is not built in");
}

static void expect_lines(const char *out, const char *prefix, int p)
{
    static const char *const strat[] = {"serial", "direct-send", "binary-swap"};
    size_t i;
    for (i = 0; i < 3; i++) {
        char want[96];
        snprintf(want, sizeof want, "%s %s p %d ", prefix, strat[i], p);
        cr_expect(strstr(out, want) != NULL, "no '%s' line in the output:\n%s", want, out);
    }
}

static void dist(int p, const char *scene, const char *const *more)
{
    const char *args[24];
    char *out;
    int n = 0, i;
    args[n++] = "--scene";
    args[n++] = scene;
    args[n++] = "--size";
    args[n++] = "48x40";
    for (i = 0; more && more[i] && n < 22; i++) args[n++] = more[i];
    args[n] = NULL;
    out = stress_run_shm(p, "tests/progs/dist_check", args, BOUND_MS);
    expect_lines(out, "dist:", p);
    printf("%s", out);
    free(out);
}

Test(pinv, dist_check_p16_p32_shells48, .timeout = 300)
{
    skip_without_shm();
    dist(16, "builtin:shells:48", NULL);
    dist(32, "builtin:shells:48", NULL);
}

/* p = 64 needs 64 cells along the first split axis with the current
 * decomposition (see decomposition_of_48_cubed_over_64_ranks below), so
 * this runs on 65^3 shells. */
Test(pinv, dist_check_p64, .timeout = 300)
{
    static const char *const g[] = {"--shading", "gouraud", "--tf", "opaque", "--ortho", "--az", "200", NULL};
    skip_without_shm();
    dist(64, "builtin:shells:65", NULL);
    if (!sanitized()) dist(64, "builtin:shells:65", g);
}

Test(pinv, comp_check_p64, .timeout = 300)
{
    static const char *const a[] = {"--size", "67x45", NULL};
    static const char *const b[] = {"--full", "--size", "64x48", NULL};
    static const char *const c[] = {"--empty", "--size", "61x43", "--seed", "5", NULL};
    const char *const *all[] = {a, b, c};
    size_t i;
    skip_without_shm();
    for (i = sanitized() ? 1 : 0; i < (sanitized() ? 2u : 3u); i++) {
        char *out = stress_run_shm(64, "tests/progs/comp_check", all[i], BOUND_MS);
        printf("%s", out);
        free(out);
    }
}

Test(pinv, ten_thousand_layers_on_the_real_compositors, .timeout = 300)
{
    static const int ps[] = {2, 5, 16, 64};
    size_t i;
    skip_without_shm();
    for (i = 0; i < sizeof ps / sizeof ps[0]; i++) {
        char *out = stress_run_shm(ps[i], "tests/progs/stress_layers", NULL, BOUND_MS);
        expect_lines(out, "layers:", ps[i]);
        printf("%s", out);
        free(out);
    }
}

/*
 * decomp.h: "PVR_EINVAL when ... the volume has too few cells to give every
 * rank at least one cell along each split". 48^3 voxels (47 cells per axis)
 * over 64 ranks split 4 x 4 x 4 gives every rank >= 11 cells along every
 * axis, so the decomposition exists and must be made; the p = 64
 * run (dist_check --scene builtin:shells:48) needs it.
 */
Test(pinv, decomposition_of_48_cubed_over_64_ranks)
{
    const int dims[3] = {48, 48, 48};
    pvr_decomp *d = NULL;
    pvr_err e = {{0}};
    pvr_status s = pvr_decomp_create(dims, 64, &d, &e);
    cr_expect_eq(s, PVR_OK, "pvr_decomp_create(48^3, 64) failed: %s", e.msg);
    if (!s) {
        int r, a, lo[3], hi[3];
        for (r = 0; r < 64; r++) {
            pvr_decomp_brick(d, r, lo, hi);
            for (a = 0; a < 3; a++) cr_expect(hi[a] > lo[a], "rank %d has an empty box on axis %d", r, a);
        }
    }
    pvr_decomp_destroy(d);
}
