/*
 * bench_accuracy.c - `pvr-bench accuracy`: run time against error.
 *
 * Scenes: Marschner-Lobb 41^3 with an iso band at 0.5 (reference: the
 * analytic field sampled along each ray, so the grid's reconstruction
 * error shows), the embedded head with the opaque and with the transparent
 * preset (reference: the volume model). Each reference is the double
 * renderer at 16 samples per voxel with 4 x 4 rays per pixel, per shading
 * mode (each mode against its own lighting model).
 * Sweep: rate 0.25 .. 8, pre-integration off/on (rate >= 0.5), shading
 * phong/gouraud/none, supersampling 1/2/3, early termination off/0.99/0.9.
 * Time: median of 3 renders after a warm-up (caches built), one process,
 * all threads. Each point is (time, RMSE); the Pareto front (no other point
 * of the same scene and shading mode is both faster and more accurate) is
 * marked.
 * Wire formats (pvr-bench composite --wire): every setting also as a point
 * per format, its pixels rounded through float16 and 8-bit once, its time
 * the render's plus that rounding's (encode + decode of the image, median
 * of 3). Once is the least a format costs: a composite over p ranks rounds
 * a pixel up to log2 p + 2 times, with blending between; pvr-bench
 * composite --wire measures that.
 */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "bench_util.h"
#include "pvr/pvr.h"
#include "composite/composite.h" /* pvri_wire_round_trip */

typedef struct acc_row {
    int scene, shading, ss, preint, wire; /* wire: 0 f32, 1 f16, 2 u8 */
    double rate, ert, t, rmse, maxabs, psnr;
    int pareto;
} acc_row;

static void acc_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench accuracy [--size WxH] [--csv FILE] [--plot FILE.png] [--quick]\n\n"
            "Time against error (RMSE vs a double-precision reference) over sampling rate,\n"
            "pre-integration, shading, supersampling and early termination, on Marschner-Lobb\n"
            "and on the embedded head (opaque, transparent); marks the Pareto front.\n"
            "--quick sweeps fewer settings. --plot draws the front (python3 + matplotlib).\n\n"
            "example:\n  pvr-bench accuracy --csv acc.csv --plot docs/accuracy.png\n");
}

static int acc_cmp(const void *a, const void *b)
{
    const acc_row *x = a, *y = b;
    if (x->scene != y->scene) return x->scene - y->scene;
    if (x->shading != y->shading) return y->shading - x->shading;
    return x->t < y->t ? -1 : x->t > y->t;
}

int bench_accuracy_main(int argc, char **argv)
{
    static const struct option lo[] = {{"size", required_argument, 0, 's'}, {"csv", required_argument, 0, 'c'},
                                       {"plot", required_argument, 0, 'p'}, {"quick", no_argument, 0, 'q'},
                                       {"help", no_argument, 0, 'h'},       {0, 0, 0, 0}};
    static const char *const scene_name[] = {"ml41-iso", "head-opaque", "head-transparent"};
    static const char *const wname[] = {"f32", "f16", "u8"};
    static const double rates_full[] = {0.25, 0.5, 1, 2, 4, 8}, rates_quick[] = {0.5, 1, 4};
    static const int ss_full[] = {1, 2, 3}, ss_quick[] = {1, 2};
    static const double ert_full[] = {1, 0.99, 0.9}, ert_quick[] = {1, 0.99};
    const double *rates = rates_full, *erts = ert_full;
    const int *sss = ss_full;
    int nrate = 6, nss = 3, nert = 3;
    const char *csv = NULL, *plot = NULL;
    int w = 96, h = 96, c, sc, nrow = 0, cap = 1024, i;
    acc_row *rows = malloc((size_t)cap * sizeof *rows);
    FILE *cf = NULL;
    optind = 1;
    while ((c = getopt_long(argc, argv, "s:c:p:qh", lo, NULL)) != -1) {
        switch (c) {
        case 's': if (sscanf(optarg, "%dx%d", &w, &h) != 2 || w < 8 || h < 8) { acc_usage(stderr); return 2; } break;
        case 'c': csv = optarg; break;
        case 'p': plot = optarg; break;
        case 'q': rates = rates_quick; nrate = 3; sss = ss_quick; nss = 2; erts = ert_quick; nert = 2; break;
        case 'h': acc_usage(stdout); return 0;
        default: acc_usage(stderr); return 2;
        }
    }
    for (sc = 0; sc < 3; sc++) {
        pvr_volume *v;
        pvr_tf *tf;
        pvr_brick *b;
        pvr_camera cam;
        pvr_image *ref, *img, *wimg;
        pvr_err e = {{0}};
        double wl[3], wh[3];
        int d[3], l0[3] = {0, 0, 0}, h0[3], ish;
        if (sc == 0) {
            pvr_volume_marschner_lobb(41, &v, &e);
            pvr_tf_create(1, &tf);
            pvr_tf_add_alpha(tf, 0.0, 0.0);
            pvr_tf_add_alpha(tf, 0.45, 0.0);
            pvr_tf_add_alpha(tf, 0.5, 0.6);
            pvr_tf_add_alpha(tf, 0.55, 0.0);
            pvr_tf_add_rgb(tf, 0.0, 1, 0.8, 0.6);
            pvr_tf_add_rgb(tf, 1.0, 0.6, 0.8, 1);
        } else {
            pvr_volume_builtin_head(&v, &e);
            pvr_tf_preset(sc == 1 ? "opaque" : "transparent", &tf);
        }
        pvr_volume_dims(v, d);
        h0[0] = d[0] - 1; h0[1] = d[1] - 1; h0[2] = d[2] - 1;
        pvr_brick_create(v, l0, h0, NULL, &b, &e);
        pvr_brick_volume_box(b, wl, wh);
        pvr_camera_orbit(&cam, wl, wh, sc == 0 ? 20 : 30, sc == 0 ? 30 : 10, 1, 30, 0, w, h);
        pvr_image_create(w, h, &ref);
        pvr_image_create(w, h, &img);
        pvr_image_create(w, h, &wimg);
        for (ish = 0; ish < 3; ish++) {
            const pvr_shading sh[] = {PVR_SHADE_PHONG, PVR_SHADE_GOURAUD, PVR_SHADE_NONE};
            pvr_render_params rp;
            pvr_reference_params rf;
            int ir, ip, is, ie;
            double t0 = bench_now();
            pvr_render_params_default(&rp);
            rp.shading = sh[ish];
            pvr_reference_params_default(&rf);
            rf.rate = 16;
            rf.supersample = 4;
            rf.field = sc == 0 ? pvr_marschner_lobb : NULL;
            if (pvr_render_reference(v, tf, &cam, &rp, &rf, ref, &e)) {
                fprintf(stderr, "pvr-bench accuracy: %s\n", e.msg);
                return 1;
            }
            fprintf(stderr, "accuracy: %s %s reference %.1f s\n", scene_name[sc], pvr_shading_name(sh[ish]),
                    bench_now() - t0);
            for (ir = 0; ir < nrate; ir++)
                for (ip = 0; ip < 2; ip++)
                    for (is = 0; is < nss; is++)
                        for (ie = 0; ie < nert; ie++) {
                            double t[3];
                            pvr_image_error er;
                            int k;
                            if (ip && rates[ir] < 0.5) continue;
                            rp.rate = rates[ir];
                            rp.preintegrate = ip;
                            rp.supersample = sss[is];
                            rp.ert = erts[ie];
                            pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e);
                            for (k = 0; k < 3; k++) {
                                double s0 = bench_now();
                                pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e);
                                t[k] = bench_now() - s0;
                            }
                            for (int wire = 0; wire < 3; wire++) {
                                static const unsigned wf[3] = {0, PVRI_PIECE_F16, PVRI_PIECE_U8};
                                double tw[3] = {0, 0, 0};
                                if (wire) {
                                    for (k = 0; k < 3; k++) {
                                        double s0;
                                        memcpy(pvr_image_pixels(wimg), pvr_image_cpixels(img), (size_t)w * (size_t)h * 16);
                                        s0 = bench_now();
                                        pvri_wire_round_trip(pvr_image_pixels(wimg), (size_t)w * (size_t)h, wf[wire]);
                                        tw[k] = bench_now() - s0;
                                    }
                                    pvr_image_set_active(wimg, pvr_image_active(img));
                                }
                                pvr_image_compare(wire ? wimg : img, ref, &er);
                                if (nrow == cap) rows = realloc(rows, (size_t)(cap *= 2) * sizeof *rows);
                                rows[nrow].scene = sc;
                                rows[nrow].shading = (int)sh[ish];
                                rows[nrow].ss = sss[is];
                                rows[nrow].preint = ip;
                                rows[nrow].rate = rates[ir];
                                rows[nrow].ert = erts[ie];
                                rows[nrow].wire = wire;
                                rows[nrow].t = bench_median(t, 3) + (wire ? bench_median(tw, 3) : 0);
                                rows[nrow].rmse = er.rmse;
                                rows[nrow].maxabs = er.max_abs;
                                rows[nrow].psnr = er.psnr;
                                rows[nrow].pareto = 0;
                                nrow++;
                            }
                        }
        }
        pvr_image_destroy(ref);
        pvr_image_destroy(img);
        pvr_image_destroy(wimg);
        pvr_brick_destroy(b);
        pvr_tf_destroy(tf);
        pvr_volume_destroy(v);
    }
    /* Pareto front per scene and shading mode (each mode has its own
     * reference): sorted by time, a point is on it when it is more accurate
     * than every faster point of its group. */
    qsort(rows, (size_t)nrow, sizeof *rows, acc_cmp);
    {
        double best = INFINITY;
        int cur = -1;
        for (i = 0; i < nrow; i++) {
            if (rows[i].scene * 8 + rows[i].shading != cur) {
                cur = rows[i].scene * 8 + rows[i].shading;
                best = INFINITY;
            }
            if (rows[i].rmse < best) {
                rows[i].pareto = 1;
                best = rows[i].rmse;
            }
        }
    }
    if (csv && !(cf = bench_csv_open(csv, "scene,shading,rate,preint,supersample,ert,time_s,rmse,max_abs,psnr,pareto,wire"))) {
        perror(csv);
        return 1;
    }
    printf("pvr-bench accuracy: %dx%d, %d settings; the Pareto fronts per scene and shading (time against RMSE):\n", w, h, nrow);
    printf("%-17s %-8s %5s %7s %3s %5s %4s %10s %9s %8s\n", "scene", "shading", "rate", "preint", "ss", "ert", "wire",
           "time_ms", "rmse", "psnr_dB");
    for (i = 0; i < nrow; i++) {
        acc_row *r = &rows[i];
        if (cf)
            fprintf(cf, "%s,%s,%g,%d,%d,%g,%.6f,%.6g,%.6g,%.3f,%d,%s\n", scene_name[r->scene],
                    pvr_shading_name((pvr_shading)r->shading), r->rate, r->preint, r->ss, r->ert, r->t, r->rmse,
                    r->maxabs, r->psnr, r->pareto, wname[r->wire]);
        if (r->pareto)
            printf("%-17s %-8s %5g %7s %3d %5g %4s %10.3f %9.5f %8.2f\n", scene_name[r->scene],
                   pvr_shading_name((pvr_shading)r->shading), r->rate, r->preint ? "yes" : "no", r->ss, r->ert,
                   wname[r->wire], r->t * 1e3, r->rmse, r->psnr);
    }
    if (cf) fclose(cf);
    if (plot && csv) {
        char cmd[2048];
        char dir[1024];
        if (bench_self_dir(dir, sizeof dir) == 0) {
            /* Debian's python3 carries matplotlib (make deps installs it);
             * a python3 earlier in PATH may not */
            snprintf(cmd, sizeof cmd, "%s '%s/../../scripts/plot_accuracy.py' '%s' '%s'",
                     access("/usr/bin/python3", X_OK) == 0 ? "/usr/bin/python3" : "python3", dir, csv, plot);
            if (system(cmd) != 0) fprintf(stderr, "pvr-bench accuracy: plotting failed (python3 + matplotlib needed)\n");
            else printf("plot: %s\n", plot);
        }
    } else if (plot) {
        fprintf(stderr, "pvr-bench accuracy: --plot needs --csv\n");
    }
    free(rows);
    return 0;
}
