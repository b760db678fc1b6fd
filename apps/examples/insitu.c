/*
 * insitu.c - a simulation rendering its own data in situ with pvr.
 *
 * Every rank owns a z slab of an N^3 grid (cell ownership: slabs are
 * disjoint, as most simulation codes keep them), holds its voxels as
 * doubles without any ghost layer, and advances a time-varying analytic
 * field; after each step pvr renders the whole grid from the slabs where
 * they are (pvr_ctx_set_block once, pvr_ctx_update_block every step; pvr
 * fetches the ghost voxels it needs from the neighbours itself) and rank 0
 * writes the image. Nothing is gathered to rank 0 but the image.
 *
 *     cc insitu.c $(pkg-config --cflags --libs pvr) -lm -o insitu
 *     pvr-run -n 4 -t shm -- ./insitu -o step        (step-0.png .. step-4.png)
 *
 * --compare also renders every step the classic way (rank 0 builds the
 * whole volume and pvr_ctx_distribute scatters it) and prints both times
 * (pvr's calls only: update + frame against distribute + frame; neither
 * the simulation nor the gather of the slabs a real host would need on
 * rank 0 is timed) and the largest pixel difference between the images.
 */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <pvr/pvr.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The simulation: two blobs orbiting each other, with ripples. */
static double field(int n, int i, int j, int k, int step)
{
    double x = (double)i / (n - 1), y = (double)j / (n - 1), z = (double)k / (n - 1), t = 0.6 * step, v = 0;
    for (int b = 0; b < 2; b++) {
        double cx = 0.5 + 0.25 * cos(t + b * 3.14159265358979), cy = 0.5 + 0.25 * sin(t + b * 3.14159265358979), cz = 0.5;
        double r2 = (x - cx) * (x - cx) + (y - cy) * (y - cy) + (z - cz) * (z - cz);
        v += exp(-18.0 * r2) * (0.75 + 0.25 * cos(40.0 * r2 - 2 * t));
    }
    return v > 1 ? 1 : v;
}

static void simulate(double *u, int n, int z0, int z1, int step)
{
    for (int k = z0; k <= z1; k++)
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) u[((size_t)(k - z0) * n + j) * n + i] = field(n, i, j, k, step);
}

static int usage(void)
{
    fprintf(stderr, "usage: insitu [-n GRID] [-t STEPS] [-s WxH] [-o PREFIX] [--compare]\n"
                    "  GRID voxels per axis (default 64), STEPS time steps (default 5), image size\n"
                    "  (default 256x256); rank 0 writes PREFIX-STEP.png (PREFIX ending in .exr: EXR)\n");
    return 2;
}

int main(int argc, char **argv)
{
    int n = 64, steps = 5, w = 256, h = 256, compare = 0, rank = 0, p = 1, rc = 1;
    const char *prefix = NULL, *tname = getenv("PVR_TRANSPORT");
    for (int a = 1; a < argc; a++) {
        if (!strcmp(argv[a], "-n") && a + 1 < argc) n = atoi(argv[++a]);
        else if (!strcmp(argv[a], "-t") && a + 1 < argc) steps = atoi(argv[++a]);
        else if (!strcmp(argv[a], "-s") && a + 1 < argc && sscanf(argv[a + 1], "%dx%d", &w, &h) == 2) a++;
        else if (!strcmp(argv[a], "-o") && a + 1 < argc) prefix = argv[++a];
        else if (!strcmp(argv[a], "--compare")) compare = 1;
        else return usage();
    }
    if (n < 2 || n > 1024 || steps < 1 || w < 1 || h < 1) return usage();

    /* --- pvr: transport, context, the rank's block ---------------------- */
    pvr_err err = {{0}};
    pvr_transport *t = NULL;
    pvr_ctx *ctx = NULL, *ref = NULL;
    pvr_tf *tf = NULL;
    pvr_image *img = NULL, *img2 = NULL;
    pvr_render_params rp;
    pvr_camera cam;
    pvr_block b;
    double *u = NULL, t_insitu = 0, t_classic = 0, d_insitu = 0, d_classic = 0, maxdiff = 0;
    if (tname && *tname && pvr_transport_open(tname, NULL, &t, &err)) goto fail;
    if (t) rank = pvr_transport_rank(t), p = pvr_transport_size(t);
    if (pvr_ctx_create(t, NULL, &ctx, &err)) goto fail;
    if (compare && pvr_ctx_create(t, NULL, &ref, &err)) goto fail;

    int z0 = n * rank / p, z1 = n * (rank + 1) / p - 1; /* my slab, disjoint voxels */
    u = malloc((size_t)n * n * (size_t)(z1 - z0 + 1) * sizeof *u);
    if (!u) goto fail;
    simulate(u, n, z0, z1, 0);
    pvr_block_init(&b);
    b.gdims[0] = b.gdims[1] = b.gdims[2] = n;
    b.lo[2] = z0, b.hi[0] = b.hi[1] = n - 1, b.hi[2] = z1;
    b.own = PVR_OWN_CELLS;         /* slabs share no voxel plane */
    b.type = PVR_BLOCK_FLOAT64;    /* the simulation's doubles, no ghosts */
    b.data = u;
    b.fixed_range = 1, b.range[1] = 1; /* [0, 1] at every step: stable colours */
    if (pvr_ctx_set_block(ctx, &b, &err)) goto fail;

    if (rank == 0) { /* what rank 0 decides: TF, camera, settings, the image */
        double lo[3], hi[3];
        if (pvr_tf_preset("viridis", &tf) || pvr_image_create(w, h, &img)) goto fail;
        if (compare && pvr_image_create(w, h, &img2)) goto fail;
        pvr_ctx_volume_box(ctx, lo, hi);
        if (pvr_camera_orbit(&cam, lo, hi, 30, 25, 1.0, 30, 0, w, h)) goto fail;
        pvr_render_params_default(&rp);
        rp.ert = 1; /* no early termination: the images of any p are equal */
    }
    for (int step = 0; step < steps; step++) {
        if (step > 0) simulate(u, n, z0, z1, step); /* the simulation advances in place */
        if (compare && t && pvr_barrier(t)) goto fail; /* time pvr, not the slowest rank's step */
        double t0 = now();                            /* pvr's time: re-read the slabs, render */
        if (step > 0 && pvr_ctx_update_block(ctx, NULL, NULL, &err)) goto fail;
        d_insitu += now() - t0;
        if (pvr_ctx_frame(ctx, rank ? NULL : &cam, tf, rank ? NULL : &rp, img, NULL, &err)) goto fail;
        t_insitu += now() - t0;
        if (rank == 0 && prefix) {
            char name[512];
            size_t L = strlen(prefix);
            int exr = L > 4 && !strcmp(prefix + L - 4, ".exr");
            snprintf(name, sizeof name, "%.*s-%d.%s", (int)(exr ? L - 4 : L), prefix, step, exr ? "exr" : "png");
            if (pvr_image_write(img, name, NULL, &err)) goto fail;
        }
        if (compare) { /* the classic path: the whole volume on rank 0, scattered */
            pvr_volume *vol = NULL;
            if (rank == 0) { /* (a real host would first gather its slabs here; not timed) */
                int dims[3] = {n, n, n};
                if (pvr_volume_create(PVR_FLOAT32, dims, NULL, NULL, &vol, &err)) goto fail;
                float *v = pvr_volume_data(vol);
                for (int k = 0; k < n; k++)
                    for (int j = 0; j < n; j++)
                        for (int i = 0; i < n; i++) v[((size_t)k * n + j) * n + i] = (float)field(n, i, j, k, step);
            }
            double range[2] = {0, 1};
            t0 = now();
            if (pvr_ctx_distribute(ref, vol, range, &err)) goto fail;
            d_classic += now() - t0;
            pvr_volume_destroy(vol);
            if (pvr_ctx_frame(ref, rank ? NULL : &cam, tf, rank ? NULL : &rp, img2, NULL, &err)) goto fail;
            t_classic += now() - t0;
            if (rank == 0) {
                double d = pvr_image_max_abs_diff(img, img2);
                if (d > maxdiff) maxdiff = d;
            }
        }
    }
    if (rank == 0) {
        printf("insitu: %d steps of a %d^3 grid on %d rank(s): %.2f ms a step in situ (data %.2f ms)", steps, n, p,
               1e3 * t_insitu / steps, 1e3 * d_insitu / steps);
        if (compare)
            printf(", %.2f ms through pvr_ctx_distribute of the whole volume from rank 0 (data %.2f ms);"
                   " max difference %.3g", 1e3 * t_classic / steps, 1e3 * d_classic / steps, maxdiff);
        printf("\n");
    }
    rc = 0;
fail:
    if (rc) fprintf(stderr, "insitu[%d]: %s\n", rank, err.msg[0] ? err.msg : "failed");
    pvr_image_destroy(img);
    pvr_image_destroy(img2);
    pvr_tf_destroy(tf);
    pvr_ctx_destroy(ref);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(t);
    free(u);
    return rc;
}
