/*
 * bench_compositor.c - `pvr-bench compositor`: what the compositor-only API
 * (pvr/compositor.h) costs over the low-level path on the same images.
 *
 *   pvr-bench compositor [--backend loop|shm|mpi|zmq] [--procs 2,4] [--sizes 512,1024]
 *                        [--strategies binary-swap,radix-k,direct-send] [--frames N] [--warmup W]
 *                        [--csv FILE]
 *
 * Every rank holds a dense float premultiplied image (alpha 0.4 .. 0.6, the
 * whole image active), the same on every mode. Modes, interleaved frame by
 * frame (composite and api-f32 back to back, which first alternating, then
 * api-u8 and check, so the pair always follows the same work):
 *   composite   pvr_composite (k-d order of a 65^3 volume, an orbit camera)
 *               + pvr_gather_image_job to rank 0, a job scratch kept across
 *               frames (as pvr_ctx does);
 *   api-f32     pvr_compositor_run with the same order given explicitly,
 *               the same float image in, a float image out on rank 0: the
 *               argument check (one allgather of 128 bytes a rank) is the
 *               difference;
 *   api-u8      the same layer as 8-bit straight RGBA in and out (converted
 *               once in, once out, over a background);
 *   check       the argument check's exchange alone, as the API makes it
 *               (up to p = 8: 128 bytes from every rank to every other one in
 *               p - 1 sendrecv rounds): the part of api-f32 that composite
 *               lacks.
 * A frame: restore the float input (untimed), barrier, the call(s); its
 * time is the maximum over ranks. A row: the median of --frames frames
 * after --warmup; "overhead" is api-f32 / composite - 1 of the medians,
 * "paired" the median over frames of the same ratio frame by frame (the
 * two ran back to back, so it is less sensitive to load). Rank 0 also
 * checks that api-f32's image equals composite's (max abs difference).
 * "check us" is that exchange's own cost without the frame around it: 200
 * exchanges back to back after a barrier, rank 0's time over 200 (a frame's
 * "check" also waits for the slowest rank to leave the barrier, which on a
 * loaded machine is most of it, and which the composite waits for too).
 *
 * loop runs the ranks as threads of this process; shm, zmq and mpi
 * re-execute this program under pvr-run (or mpirun) as one job per p.
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pvr/pvr.h"
#include "bench_util.h"

#define BCO_MAXP 64
#define BCO_MAXL 8
#define BCO_MODES 4

static const char *const bco_mode_names[BCO_MODES] = {"composite", "api-f32", "api-u8", "check"};

typedef struct bco_opts {
    const char *backend;
    int procs[BCO_MAXL], nprocs;
    int sizes[BCO_MAXL], nsizes;
    char strat_buf[256];
    const char *strats[BCO_MAXL];
    int nstrats;
    int frames, warmup;
    const char *csv;
    int worker;
} bco_opts;

static int parse_ints(const char *s, int *v, int max)
{
    int n = 0;
    while (*s && n < max) {
        char *end;
        long x = strtol(s, &end, 10);
        if (end == s || x < 1 || x > 65536) return -1;
        v[n++] = (int)x;
        s = *end == ',' ? end + 1 : end;
        if (*end && *end != ',') return -1;
    }
    return n;
}

static int parse_opts(int argc, char **argv, bco_opts *o)
{
    memset(o, 0, sizeof *o);
    o->backend = "loop";
    o->procs[0] = 2;
    o->procs[1] = 4;
    o->nprocs = 2;
    o->sizes[0] = 512;
    o->sizes[1] = 1024;
    o->nsizes = 2;
    snprintf(o->strat_buf, sizeof o->strat_buf, "binary-swap,radix-k,direct-send");
    o->frames = 30;
    o->warmup = 3;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--worker")) { o->worker = 1; continue; }
        if (!v) return -1;
        if (!strcmp(a, "--backend")) o->backend = v;
        else if (!strcmp(a, "--procs")) { if ((o->nprocs = parse_ints(v, o->procs, BCO_MAXL)) < 1) return -1; }
        else if (!strcmp(a, "--sizes")) { if ((o->nsizes = parse_ints(v, o->sizes, BCO_MAXL)) < 1) return -1; }
        else if (!strcmp(a, "--strategies")) snprintf(o->strat_buf, sizeof o->strat_buf, "%s", v);
        else if (!strcmp(a, "--frames")) { if ((o->frames = atoi(v)) < 1) return -1; }
        else if (!strcmp(a, "--warmup")) { if ((o->warmup = atoi(v)) < 0) return -1; }
        else if (!strcmp(a, "--csv")) o->csv = v;
        else return -1;
        i++;
    }
    for (char *tok = strtok(o->strat_buf, ","); tok && o->nstrats < BCO_MAXL; tok = strtok(NULL, ",")) {
        if (!pvr_compositor_available(tok)) return -1;
        o->strats[o->nstrats++] = tok;
    }
    return o->nstrats ? 0 : -1;
}

static void fill_layer(pvr_image *img, unsigned char *u8, int rank)
{
    int w = pvr_image_width(img), h = pvr_image_height(img);
    float *px = pvr_image_pixels(img);
    uint32_t s = 2654435761u * (uint32_t)(rank + 1);
    for (size_t i = 0; i < (size_t)w * (size_t)h; i++) {
        float a, c[3];
        s = s * 1664525u + 1013904223u;
        a = 0.4f + 0.2f * (float)(s >> 8) / 16777216.0f;
        for (int k = 0; k < 3; k++) {
            s = s * 1664525u + 1013904223u;
            c[k] = (float)(s >> 8) / 16777216.0f;
            px[4 * i + k] = a * c[k];
            u8[4 * i + k] = (unsigned char)(c[k] * 255.0f + 0.5f);
        }
        px[4 * i + 3] = a;
        u8[4 * i + 3] = (unsigned char)(a * 255.0f + 0.5f);
    }
    pvr_image_set_active(img, (pvr_rect){0, 0, w, h});
}

/* One rank's whole run over t; rank 0 prints "row,..." lines. 0 ok. */
static int bco_rank(pvr_transport *t, const bco_opts *o, FILE *rows)
{
    const int p = pvr_transport_size(t), rank = pvr_transport_rank(t);
    int dims[3] = {65, 65, 65}, rc = 0;
    double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, lo[3] = {0, 0, 0}, hi[3] = {64, 64, 64};
    pvr_decomp *d = NULL;
    pvr_err e = {{0}};
    int *order = malloc((size_t)p * sizeof *order);
    if (!order || pvr_decomp_create(dims, p, &d, &e)) {
        fprintf(stderr, "compositor bench: setup: %s\n", e.msg);
        free(order);
        return 1;
    }
    for (int si = 0; si < o->nsizes && !rc; si++) {
        const int W = o->sizes[si], H = o->sizes[si], n = o->warmup + o->frames;
        const size_t np = (size_t)W * (size_t)H;
        pvr_camera cam;
        pvr_image *img = NULL, *orig = NULL, *out = NULL, *out2 = NULL;
        unsigned char *u8 = malloc(4 * np), *o8 = malloc(4 * np);
        double *tm = malloc((size_t)BCO_MODES * (size_t)n * sizeof *tm);
        pvr_scratch scratch;
        memset(&scratch, 0, sizeof scratch);
        if (!u8 || !o8 || !tm || pvr_camera_orbit(&cam, lo, hi, 37, 23, 1, 30, 0, W, H) || pvr_image_create(W, H, &img) ||
            pvr_image_create(W, H, &orig) || pvr_image_create(W, H, &out) || pvr_image_create(W, H, &out2)) {
            rc = 1;
            goto next;
        }
        fill_layer(orig, u8, rank);
        pvr_decomp_order(d, &cam, sp, org, order);
        for (int k = 0; k < o->nstrats && !rc; k++) {
            pvr_compositor *pc = NULL;
            pvr_composite_job job;
            const float bg[4] = {0, 0, 0, 1};
            double diff = 0;
            memset(&job, 0, sizeof job);
            job.t = t;
            job.decomp = d;
            job.cam = &cam;
            job.scratch = &scratch;
            for (int i = 0; i < 3; i++) { job.spacing[i] = sp[i]; job.origin[i] = org[i]; }
            if (pvr_compositor_create(t, W, H, o->strats[k], &pc, &e)) { rc = 1; break; }
            for (int f = 0; f < n && !rc; f++)
                for (int mi = 0; mi < BCO_MODES && !rc; mi++) {
                    int m = mi < 2 && f % 2 ? 1 - mi : mi; /* 0 1 2 3, 1 0 2 3: the pair adjacent */
                    pvr_rect piece;
                    double t0;
                    pvr_status s;
                    memcpy(pvr_image_pixels(img), pvr_image_cpixels(orig), 16 * np);
                    pvr_image_set_active(img, pvr_image_active(orig));
                    pvr_barrier(t);
                    t0 = bench_now();
                    if (m == 0) {
                        s = pvr_composite(o->strats[k], &job, img, &piece, NULL, &e);
                        if (!s) s = pvr_gather_image_job(&job, img, piece, rank == 0 ? out : NULL, NULL, &e);
                    } else if (m == 1) {
                        pvr_layer in = {PVR_PIXELS_F32, img, NULL, NULL, 0, NULL, NULL};
                        pvr_output ou = {0, PVR_PIXELS_F32, out2, NULL, NULL};
                        s = pvr_compositor_run(pc, &in, order, &ou, NULL, &e);
                    } else if (m == 3) {
                        /* as lib/compositor.c does it up to p = 8 (user tag 7 here) */
                        unsigned char rec[128] = {0}, table[128];
                        s = PVR_OK;
                        for (int q = 1; q < p && !s; q++) {
                            size_t len = 0;
                            s = pvr_sendrecv(t, (rank + q) % p, 7, rec, sizeof rec, (rank - q + p) % p, 7, table,
                                             sizeof table, &len);
                        }
                    } else {
                        pvr_layer in = {PVR_PIXELS_RGBA8_STRAIGHT, NULL, u8, NULL, 0, NULL, NULL};
                        pvr_output ou = {0, PVR_PIXELS_RGBA8_STRAIGHT, NULL, o8, bg};
                        s = pvr_compositor_run(pc, &in, order, &ou, NULL, &e);
                    }
                    tm[(size_t)m * (size_t)n + (size_t)f] = bench_now() - t0;
                    if (s) {
                        fprintf(stderr, "compositor bench: rank %d %s %s: %s\n", rank, o->strats[k], bco_mode_names[m],
                                e.msg);
                        rc = 1;
                    }
                }
            if (!rc && rank == 0) diff = pvr_image_max_abs_diff(out, out2);
            double check_us = 0;
            if (!rc) {
                unsigned char rec[128] = {0}, table[128];
                double t0;
                pvr_barrier(t);
                t0 = bench_now();
                for (int it = 0; it < 200 && !rc; it++)
                    for (int q = 1; q < p && !rc; q++) {
                        size_t len = 0;
                        if (pvr_sendrecv(t, (rank + q) % p, 7, rec, sizeof rec, (rank - q + p) % p, 7, table,
                                         sizeof table, &len))
                            rc = 1;
                    }
                check_us = (bench_now() - t0) / 200 * 1e6;
            }
            /* the max over ranks per frame, on rank 0 */
            {
                void *all = NULL;
                size_t lens[BCO_MAXP];
                if (!rc && pvr_gatherv(t, 0, tm, (size_t)BCO_MODES * (size_t)n * sizeof *tm, rank == 0 ? &all : NULL,
                                       rank == 0 ? lens : NULL))
                    rc = 1;
                if (!rc && rank == 0) {
                    const double *a = all;
                    double med[BCO_MODES], v[4096], mx2[2][4096], paired;
                    for (int m = 0; m < BCO_MODES; m++) {
                        for (int f = 0; f < o->frames && f < 4096; f++) {
                            double mx = 0;
                            for (int r = 0; r < p; r++) {
                                double x = a[(size_t)r * BCO_MODES * (size_t)n + (size_t)m * (size_t)n +
                                             (size_t)(o->warmup + f)];
                                if (x > mx) mx = x;
                            }
                            v[f] = mx;
                            if (m < 2) mx2[m][f] = mx;
                        }
                        med[m] = bench_median(v, (size_t)(o->frames < 4096 ? o->frames : 4096));
                    }
                    for (int f = 0; f < o->frames && f < 4096; f++) v[f] = mx2[1][f] / mx2[0][f] - 1.0;
                    paired = bench_median(v, (size_t)(o->frames < 4096 ? o->frames : 4096));
                    fprintf(rows, "row,%s,%d,%d,%s,%.4f,%.4f,%.4f,%.4f,%.2f,%.2f,%.2g,%.1f\n", o->backend, p, W,
                            o->strats[k], 1e3 * med[0], 1e3 * med[1], 1e3 * med[2], 1e3 * med[3],
                            100.0 * (med[1] / med[0] - 1.0), 100.0 * paired, diff, check_us);
                    fflush(rows);
                }
                free(all);
            }
            pvr_compositor_destroy(pc);
        }
    next:
        pvr_scratch_free(&scratch);
        pvr_image_destroy(img);
        pvr_image_destroy(orig);
        pvr_image_destroy(out);
        pvr_image_destroy(out2);
        free(u8);
        free(o8);
        free(tm);
    }
    pvr_decomp_destroy(d);
    free(order);
    return rc;
}

/* --- loop: ranks as threads ------------------------------------------------------ */

typedef struct bco_thread {
    pthread_t th;
    int rank, p, rc;
    pvr_loop_job *job;
    const bco_opts *o;
    FILE *rows;
} bco_thread;

static void *bco_thread_main(void *arg)
{
    bco_thread *b = arg;
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err e = {{0}};
    pvr_transport_config_default(&cfg);
    cfg.rank = b->rank;
    cfg.size = b->p;
    cfg.loop_job = b->job;
    cfg.timeout_ms = 120000;
    if (pvr_transport_open("loop", &cfg, &t, &e)) {
        fprintf(stderr, "compositor bench: loop rank %d: %s\n", b->rank, e.msg);
        b->rc = 1;
        return NULL;
    }
    b->rc = bco_rank(t, b->o, b->rows);
    pvr_transport_close(t);
    return NULL;
}

typedef struct bco_rows {
    FILE *csv;
    int n;
} bco_rows;

static void bco_row(const char *line, void *ctx)
{
    bco_rows *rows = ctx;
    char b[32], strat[64];
    int p, w;
    double a, f32, u8, chk, ov, pd, diff, cus;
    if (strncmp(line, "row,", 4) != 0) return;
    if (sscanf(line + 4, "%31[^,],%d,%d,%63[^,],%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", b, &p, &w, strat, &a, &f32, &u8,
               &chk, &ov, &pd, &diff, &cus) != 12)
        return;
    printf("%-5s p=%-2d %4d^2 %-12s composite %8.3f ms  api-f32 %8.3f ms  api-u8 %8.3f ms  check %6.3f ms  "
           "overhead %+6.2f%% (paired %+6.2f%%)  check %.0f us = %.2f%%  diff %.2g\n",
           b, p, w, strat, a, f32, u8, chk, ov, pd, cus, cus / 10.0 / a, diff);
    if (rows->csv) fprintf(rows->csv, "%s\n", line + 4);
    rows->n++;
}

int bench_compositor_main(int argc, char **argv)
{
    bco_opts o;
    bco_rows rows = {NULL, 0};
    int rc = 0;
    if (argc > 1 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
        printf("usage: pvr-bench compositor [--backend loop|shm|mpi|zmq] [--procs 2,4] [--sizes 512,1024]\n"
               "                            [--strategies a,b,...] [--frames N] [--warmup W] [--csv FILE]\n"
               "The compositor-only API (pvr_compositor_run) against pvr_composite + pvr_gather_image_job\n"
               "on the same dense images and order: medians of the max over ranks per frame.\n");
        return 0;
    }
    if (parse_opts(argc, argv, &o)) {
        fprintf(stderr, "pvr-bench compositor: bad arguments (see --help)\n");
        return 2;
    }
    if (o.worker) { /* one rank of a launched job */
        pvr_transport *t = NULL;
        pvr_err e = {{0}};
        if (pvr_transport_open(o.backend, NULL, &t, &e)) {
            fprintf(stderr, "pvr-bench compositor: %s: %s\n", o.backend, e.msg);
            return 1;
        }
        rc = bco_rank(t, &o, stdout);
        pvr_transport_close(t);
        return rc;
    }
    if (o.csv && !(rows.csv = bench_csv_open(o.csv, "backend,p,size,strategy,composite_ms,api_f32_ms,api_u8_ms,"
                                                     "check_ms,overhead_pct,paired_overhead_pct,max_abs_diff,check_us"))) {
        fprintf(stderr, "pvr-bench compositor: cannot write %s\n", o.csv);
        return 1;
    }
    for (int pi = 0; pi < o.nprocs && !rc; pi++) {
        int p = o.procs[pi];
        if (p > BCO_MAXP) { rc = 2; break; }
        if (!strcmp(o.backend, "loop")) {
            /* rank 0's rows into memory, then parsed as a child's would be */
            bco_thread th[BCO_MAXP];
            pvr_loop_job *job;
            char *buf = NULL;
            size_t len = 0;
            FILE *mem = open_memstream(&buf, &len);
            if (!mem || pvr_loop_job_create(p, 0, &job)) { rc = 1; break; }
            for (int r = 0; r < p; r++) {
                th[r] = (bco_thread){.rank = r, .p = p, .job = job, .o = &o, .rows = mem};
                pthread_create(&th[r].th, NULL, bco_thread_main, &th[r]);
            }
            for (int r = 0; r < p; r++) {
                pthread_join(th[r].th, NULL);
                rc |= th[r].rc;
            }
            pvr_loop_job_release(job);
            fclose(mem);
            for (char *line = strtok(buf, "\n"); line; line = strtok(NULL, "\n")) bco_row(line, &rows);
            free(buf);
        } else {
            char runner[4096], self[4096], np[16], fr[16], wu[16], sz[128], *av[64];
            int k, na;
            if (bench_self_dir(runner, sizeof runner) || bench_self_exe(self, sizeof self)) { rc = 1; break; }
            strncat(runner, "/pvr-run", sizeof runner - strlen(runner) - 1);
            snprintf(np, sizeof np, "%d", p);
            snprintf(fr, sizeof fr, "%d", o.frames);
            snprintf(wu, sizeof wu, "%d", o.warmup);
            sz[0] = 0;
            for (k = 0; k < o.nsizes; k++)
                snprintf(sz + strlen(sz), sizeof sz - strlen(sz), "%s%d", k ? "," : "", o.sizes[k]);
            if ((na = bench_launcher_argv(av, o.backend, np, runner)) < 0) { rc = 1; break; }
            char strats[256] = "";
            for (k = 0; k < o.nstrats; k++)
                snprintf(strats + strlen(strats), sizeof strats - strlen(strats), "%s%s", k ? "," : "", o.strats[k]);
            const char *rest[] = {self, "compositor", "--worker", "--backend", o.backend, "--sizes", sz, "--strategies",
                                  strats, "--frames", fr, "--warmup", wu, NULL};
            for (k = 0; rest[k]; k++) av[na++] = (char *)rest[k];
            av[na] = NULL;
            if (bench_run_child(av, 1800, bco_row, &rows) != 0) rc = 1;
        }
    }
    if (rows.csv) fclose(rows.csv);
    if (!rc && rows.n == 0) rc = 1;
    return rc;
}
