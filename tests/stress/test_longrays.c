/*
 * test_longrays.c - stress case (e): very long rays and very short steps.
 *
 * A procedural volume of 4096^3 VIRTUAL voxels (spacing 1, origin 0): only
 * small bricks near the far corner exist, made with pvr_brick_create_from
 * from analytically generated stored boxes. Cameras sit outside the 4096^3
 * box near the origin corner and look along the long diagonal (ray length
 * to the bricks ~7,100 voxels), with 16 and 100 samples per voxel, i.e.
 * sample indices k up to ~7e5.
 *
 * The lattice (render.h): a ray entering the volume box at t_entry takes
 * sample k at t = t_entry + (k + 1/2) dt, dt = 1/rate; a brick takes the
 * samples whose index-space position p satisfies lo <= p < hi per axis
 * (p <= hi on the volume's last plane, 4095). For each pixel ray (from
 * pvr_camera_ray) the test counts those k itself in long double: per axis
 * the t-interval of the owned slab, intersected, turned into
 * k_min = ceil((t_lo - t_entry)/dt - 1/2), k_max likewise. The library
 * computes positions in double from the index: the absolute position error
 * is ~ulp(7100) = 1e-12, so the counts must agree exactly whenever no
 * face crossing lies within 1e-7 steps of a lattice point (>= 1e-9 voxels,
 * 1000x the position error); the test checks
 * that margin for its geometry (so it tests the library, not luck). A
 * renderer that accumulated t += dt instead would carry one rounding per
 * step: up to k * ulp(t)/2 = 7e5 * 4.5e-13 = 3e-7 voxels at the bricks, and
 * for dt = 0.01 (not a binary fraction) the error of dt itself times k; the
 * exact per-brick counts and the exact split
 * count(A) + count(B) = count(A u B) catch a lost or doubled sample.
 *
 * A second, exact geometry puts samples ON the faces: an orthographic
 * camera inside the volume looking along +x from x = 4070 - 1/32 at rate
 * 16 samples x = 4070 + k/16 exactly (all dyadic), so sample k = 144 lies
 * on the split plane x = 4079 (owned by the high brick only) and k = 400 on
 * the volume's last plane x = 4095 (closed: taken): counts 144 + 257 = 401.
 *
 * Images: the two-brick composite (near brick over far brick) equals the
 * union brick within 1e-5 (same samples; only the one extra "over" of the
 * composite rounds, ~2u per channel).
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "stress.h"

#define N 4096
static const int gd[3] = {N, N, N};

static double field(int x, int y, int z) { return 0.5 + 0.3 * sin(0.37 * x + 0.23 * y + 0.11 * z); }

static pvr_brick *virtual_brick(const int lo[3], const int hi[3])
{
    int slo[3], shi[3], x, y, z;
    const double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, range[2] = {0, 1};
    float *data;
    size_t q = 0;
    pvr_brick *b = NULL;
    pvr_err e = {{0}};
    pvr_brick_stored_box(lo, hi, gd, slo, shi);
    data = malloc(sizeof(float) * (size_t)(shi[0] - slo[0] + 1) * (size_t)(shi[1] - slo[1] + 1) *
                  (size_t)(shi[2] - slo[2] + 1));
    cr_assert(data);
    for (z = slo[2]; z <= shi[2]; z++)
        for (y = slo[1]; y <= shi[1]; y++)
            for (x = slo[0]; x <= shi[0]; x++) data[q++] = (float)field(x, y, z);
    cr_assert_eq(pvr_brick_create_from(gd, sp, org, range, lo, hi, data, &b, &e), PVR_OK, "%s", e.msg);
    free(data);
    return b;
}

/* Samples of the ray (org, dir) owned by [lo, hi], counted in long double;
 * *margin gets the smallest distance (in units of k) of a face crossing
 * from a lattice point. */
static long count_samples(const double org[3], const double dir[3], double dt_d, const int lo[3], const int hi[3],
                          long double *margin)
{
    long double t0 = -INFINITY, t1 = INFINITY, a0 = -INFINITY, a1 = INFINITY, te, dt = dt_d, fk;
    long kmin, kmax;
    int a, closed_hi[3];
    for (a = 0; a < 3; a++) {
        long double po = org[a], pd = dir[a], ta, tb;
        cr_assert(pd != 0, "count_samples assumes no axis-parallel ray");
        ta = (0 - po) / pd;
        tb = ((long double)(N - 1) - po) / pd;
        if (ta > tb) { long double t = ta; ta = tb; tb = t; }
        if (ta > t0) t0 = ta;
        if (tb < t1) t1 = tb;
    }
    if (!(t0 <= t1)) return 0;
    te = t0 > 0 ? t0 : 0;
    for (a = 0; a < 3; a++) {
        long double po = org[a], pd = dir[a];
        cr_assert(pd > 0, "count_samples assumes rays toward +x, +y, +z");
        closed_hi[a] = hi[a] == N - 1;
        if ((lo[a] - po) / pd > a0) a0 = (lo[a] - po) / pd;
        if ((hi[a] - po) / pd < a1) a1 = (hi[a] - po) / pd;
    }
    /* which face bounds a1 decides open/closed: closed only if every axis
     * attaining the minimum is closed */
    {
        int closed = 1;
        for (a = 0; a < 3; a++)
            if ((hi[a] - (long double)org[a]) / (long double)dir[a] == a1 && !closed_hi[a]) closed = 0;
        fk = (a0 - te) / dt - 0.5L;
        kmin = (long)ceill(fk);
        if (fabsl(fk - roundl(fk)) < *margin) *margin = fabsl(fk - roundl(fk));
        fk = (a1 - te) / dt - 0.5L;
        if (fabsl(fk - roundl(fk)) < *margin) *margin = fabsl(fk - roundl(fk));
        kmax = (long)floorl(fk);
        if (!closed && (long double)kmax == fk) kmax--; /* p < hi */
    }
    if (kmin < 0) kmin = 0;
    return kmax >= kmin ? kmax - kmin + 1 : 0;
}

static long long expected(const pvr_camera *cam, double rate, const int lo[3], const int hi[3], long double *margin,
                          long *rays_hit, long *kmax_seen)
{
    long long total = 0;
    int x, y;
    for (y = 0; y < cam->height; y++)
        for (x = 0; x < cam->width; x++) {
            double org[3], dir[3];
            long c;
            pvr_camera_ray(cam, x + 0.5, y + 0.5, org, dir);
            c = count_samples(org, dir, 1.0 / rate, lo, hi, margin);
            if (c) (*rays_hit)++;
            total += c;
            {
                /* largest sample index on this ray: distance to the far face / dt */
                double tfar = ((N - 1) - org[0]) / dir[0];
                long k = (long)(tfar * rate);
                if (k > *kmax_seen) *kmax_seen = k;
            }
        }
    return total;
}

Test(longrays, lattice_counts_and_exact_split_on_a_4096_cubed_virtual_volume, .timeout = 120)
{
    const int loA[3] = {4063, 4079, 4079}, hiA[3] = {4079, N - 1, N - 1};
    const int loB[3] = {4079, 4079, 4079}, hiB[3] = {N - 1, N - 1, N - 1};
    const int loU[3] = {4063, 4079, 4079}, hiU[3] = {N - 1, N - 1, N - 1};
    static const pvr_shading modes[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};
    static const double rates[] = {16, 100};
    pvr_brick *A = virtual_brick(loA, hiA), *B = virtual_brick(loB, hiB), *U = virtual_brick(loU, hiU);
    pvr_tf *tf = stress_tf_ramp(0.01, 0.05, 0.2, 1, 0.6, 0.3);
    double eye[3] = {-37.3, -21.9, -55.1}, foc[3] = {4079.2, 4087.1, 4086.7}, up[3] = {0, 0, 1};
    int ortho, ri;
    size_t m;
    for (ortho = 0; ortho < 2; ortho++)
        for (ri = 0; ri < 2; ri++)
            for (m = 0; m < 3; m++) {
                pvr_camera cam;
                pvr_render_params rp;
                pvr_counters cA, cB, cU;
                pvr_image *iA, *iB, *iU;
                long double margin = 1;
                long hits = 0, kmax = 0;
                long long wA, wB, wU;
                double d;
                /* perspective: 0.3 deg across 11 x 9 pixels; ortho: ~40 voxels */
                cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, ortho ? 0.32 : 0.3, ortho, 11, 9), PVR_OK);
                stress_params(&rp, modes[m], rates[ri], m == 1);
                memset(&cA, 0, sizeof cA); memset(&cB, 0, sizeof cB); memset(&cU, 0, sizeof cU);
                iA = stress_render(A, tf, &cam, &rp, &cA);
                iB = stress_render(B, tf, &cam, &rp, &cB);
                iU = stress_render(U, tf, &cam, &rp, &cU);
                wA = expected(&cam, rates[ri], loA, hiA, &margin, &hits, &kmax);
                wB = expected(&cam, rates[ri], loB, hiB, &margin, &hits, &kmax);
                wU = expected(&cam, rates[ri], loU, hiU, &margin, &hits, &kmax);
                if (m == 0)
                    printf("longrays: %s rate %g: samples A %llu B %llu union %llu (analytic %lld %lld %lld), "
                           "largest k ~%ld, margin %.2Lg\n",
                           ortho ? "ortho" : "persp", rates[ri], (unsigned long long)cA.samples,
                           (unsigned long long)cB.samples, (unsigned long long)cU.samples, wA, wB, wU, kmax, margin);
                cr_assert(margin > 1e-7L, "geometry too close to a lattice point (margin %Lg): move the camera", margin);
                cr_expect(hits > 20 && wA > 0 && wB > 0, "the rays miss the bricks (hits %ld)", hits);
                cr_expect_eq((long long)cA.samples, wA, "%s rate %g %s: brick A took %llu samples, lattice has %lld",
                             ortho ? "ortho" : "persp", rates[ri], pvr_shading_name(modes[m]),
                             (unsigned long long)cA.samples, wA);
                cr_expect_eq((long long)cB.samples, wB, "brick B took %llu samples, lattice has %lld",
                             (unsigned long long)cB.samples, wB);
                cr_expect_eq((long long)cU.samples, wU, "union took %llu samples, lattice has %lld",
                             (unsigned long long)cU.samples, wU);
                cr_expect_eq(cA.samples + cB.samples, cU.samples, "split lost or doubled samples");
                cr_assert_eq(pvr_image_over(iB, iA), PVR_OK); /* A is nearer the eye */
                d = pvr_image_max_abs_diff(iB, iU);
                cr_expect(d <= 1e-5, "A over B differs from the union brick by %.3g", d);
                cr_expect_eq(stress_bad_channels(iU, 0, 1, NULL, NULL), 0);
                cr_expect(stress_max_channel(iU, 3) > 0.05, "nothing rendered");
                pvr_image_destroy(iA); pvr_image_destroy(iB); pvr_image_destroy(iU);
            }
    pvr_brick_destroy(A);
    pvr_brick_destroy(B);
    pvr_brick_destroy(U);
    pvr_tf_destroy(tf);
}

Test(longrays, samples_exactly_on_the_split_plane_and_the_last_plane)
{
    const int loA[3] = {4063, 4079, 4079}, hiA[3] = {4079, N - 1, N - 1};
    const int loB[3] = {4079, 4079, 4079}, hiB[3] = {N - 1, N - 1, N - 1};
    const int loU[3] = {4063, 4079, 4079}, hiU[3] = {N - 1, N - 1, N - 1};
    pvr_brick *A = virtual_brick(loA, hiA), *B = virtual_brick(loB, hiB), *U = virtual_brick(loU, hiU);
    pvr_tf *tf = stress_tf_ramp(0.01, 0.05, 0.2, 1, 0.6, 0.3);
    double eye[3] = {4070 - 1.0 / 32, 4087.3, 4086.2}, foc[3] = {4100, 4087.3, 4086.2}, up[3] = {0, 0, 1};
    pvr_camera cam;
    pvr_render_params rp;
    pvr_counters cA, cB, cU;
    pvr_image *iA, *iB, *iU;
    long long inside = 0;
    int x, y;
    size_t m;
    static const pvr_shading modes[] = {PVR_SHADE_NONE, PVR_SHADE_GOURAUD, PVR_SHADE_PHONG};
    /* 5 x 5 pixels, view height 2 * 30.03 * tan(9.45 deg) = 10 voxels */
    cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, 18.9, 1, 5, 5), PVR_OK);
    for (y = 0; y < 5; y++)
        for (x = 0; x < 5; x++) {
            double org[3], dir[3];
            pvr_camera_ray(&cam, x + 0.5, y + 0.5, org, dir);
            cr_assert(dir[0] == 1 && dir[1] == 0 && dir[2] == 0 && org[0] == eye[0], "ray not exactly along +x");
            if (org[1] >= 4079 && org[1] <= N - 1 && org[2] >= 4079 && org[2] <= N - 1) inside++;
        }
    cr_assert(inside == 25, "every ray should pass through the bricks' y-z face (%lld)", inside);
    for (m = 0; m < 3; m++) {
        double d;
        stress_params(&rp, modes[m], 16, 1);
        memset(&cA, 0, sizeof cA); memset(&cB, 0, sizeof cB); memset(&cU, 0, sizeof cU);
        iA = stress_render(A, tf, &cam, &rp, &cA);
        iB = stress_render(B, tf, &cam, &rp, &cB);
        iU = stress_render(U, tf, &cam, &rp, &cU);
        /* x = 4070 + k/16: A owns 4063 <= x < 4079 -> k = 0..143 (144);
         * B owns 4079 <= x <= 4095 -> k = 144..400 (257) */
        cr_expect_eq(cA.samples, (uint64_t)(144 * inside), "%s: A took %llu, want 144 per ray",
                     pvr_shading_name(modes[m]), (unsigned long long)cA.samples);
        cr_expect_eq(cB.samples, (uint64_t)(257 * inside), "%s: B took %llu, want 257 per ray (incl. x = 4079, 4095)",
                     pvr_shading_name(modes[m]), (unsigned long long)cB.samples);
        cr_expect_eq(cU.samples, (uint64_t)(401 * inside), "%s: union took %llu, want 401 per ray",
                     pvr_shading_name(modes[m]), (unsigned long long)cU.samples);
        cr_assert_eq(pvr_image_over(iB, iA), PVR_OK);
        d = pvr_image_max_abs_diff(iB, iU);
        cr_expect(d <= 1e-5, "%s: A over B differs from the union by %.3g", pvr_shading_name(modes[m]), d);
        cr_expect_eq(stress_bad_channels(iU, 0, 1, NULL, NULL), 0);
        pvr_image_destroy(iA); pvr_image_destroy(iB); pvr_image_destroy(iU);
    }
    pvr_brick_destroy(A);
    pvr_brick_destroy(B);
    pvr_brick_destroy(U);
    pvr_tf_destroy(tf);
}
