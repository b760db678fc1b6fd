/*
 * bench_accuracy.c - `pvr-bench accuracy`: run time against error.
 *
 * Scenes: Marschner-Lobb 41^3 with an iso band at 0.5 (reference: the
 * analytic field sampled along each ray, so the grid's reconstruction
 * error shows), the embedded head with the opaque and with the transparent
 * preset (reference: the volume model). Each reference is the double
 * renderer at 16 samples per voxel with 4 x 4 rays per pixel, per shading
 * mode (each mode against its own lighting model) -- now a converged
 * reference (pvr_render_reference_converged) refined until two successive
 * refinements differ by less than a tenth of the smallest error it judges
 * (floor 1e-4); its own error estimate is written per scene (ref_est).
 *
 * --budget-sweep / --measure: the error budget (pvr_calibrate) on scenes x
 * TFs x views x sizes x budgets; for each the setting chosen, its estimated
 * RMSE, the achieved RMSE against an independent converged reference of
 * the whole frame (frames up to --full-max pixels; larger ones on sampled
 * tiles, pvr_verify_frame), and times (calibration, frame: median of 3).
 * Sweep: rate 0.25 .. 8, pre-integration off/on (rate >= 0.5), jitter off/on, shading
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
    int jitter;
    double rate, ert, t, rmse, maxabs, psnr, ref_est;
    int pareto, ref_conv;
} acc_row;

static int budget_main(int argc, char **argv, int measure);

static void acc_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench accuracy [--size WxH] [--csv FILE] [--plot FILE.png] [--quick]\n\n"
            "Time against error (RMSE vs a double-precision reference) over sampling rate,\n"
            "pre-integration, shading, supersampling and early termination, on Marschner-Lobb\n"
            "and on the embedded head (opaque, transparent); marks the Pareto front.\n"
            "--quick sweeps fewer settings. --plot draws the front (python3 + matplotlib).\n"
            "The references are converged (to a tenth of the smallest error they judge); their\n"
            "own error estimate is the ref_est column.\n\n"
            "  pvr-bench accuracy --budget-sweep [--quick] [--csv FILE] [--volumes A,B] [--sizes 128,384]\n"
            "      [--budgets 0.02,0.005,0.002] [--full-max PIXELS]\n"
            "    --error-budget over every volume in data/ and the built-ins, TFs opaque and\n"
            "    transparent, three views: the setting chosen, its estimate, the RMSE achieved\n"
            "    against an independent converged reference; exit 1 when a met budget is missed.\n"
            "  pvr-bench accuracy --measure [--csv FILE] [--volumes A,B] [--sizes 256,1024]\n"
            "    CT and MRI heads, opaque, phong, a side view: setting, achieved RMSE, frame\n"
            "    time, calibration time in frames.\n\n"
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
    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--budget-sweep") == 0) return budget_main(argc, argv, 0);
        if (strcmp(argv[i], "--measure") == 0) return budget_main(argc, argv, 1);
    }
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
            pvr_converge_params cp;
            pvr_reference_report rr;
            int ir, ip, is, ie, ij, pass, first = nrow;
            double t0 = bench_now(), tol = 1e-3, minerr;
            pvr_render_params_default(&rp);
            rp.shading = sh[ish];
            /* pass 0 with tol 1e-3 finds the smallest error the reference
             * judges; pass 1 (when needed) converges to a tenth of it */
            for (pass = 0; pass < 2; pass++) {
            nrow = first;
            minerr = INFINITY;
            pvr_converge_params_default(&cp, tol);
            cp.field = sc == 0 ? pvr_marschner_lobb : NULL;
            if (pvr_render_reference_converged(v, tf, &cam, &rp, &cp, ref, &rr, &e)) {
                fprintf(stderr, "pvr-bench accuracy: %s\n", e.msg);
                return 1;
            }
            fprintf(stderr, "accuracy: %s %s reference tol %.2g: estimate %.2g%s (rate %d, %.0f rays a pixel), %.1f s\n",
                    scene_name[sc], pvr_shading_name(sh[ish]), tol, rr.estimate, rr.converged ? "" : " NOT converged",
                    rr.rate, rr.mean_rays, bench_now() - t0);
            for (ir = 0; ir < nrate; ir++)
                for (ip = 0; ip < 2; ip++)
                    for (is = 0; is < nss; is++)
                        for (ie = 0; ie < nert; ie++)
                        for (ij = 0; ij < 2; ij++) { /* jitter off, on */
                            double t[3];
                            pvr_image_error er;
                            int k;
                            if (ip && rates[ir] < 0.5) continue;
                            rp.rate = rates[ir];
                            rp.preintegrate = ip;
                            rp.supersample = sss[is];
                            rp.ert = erts[ie];
                            rp.jitter = ij;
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
                                rows[nrow].jitter = ij;
                                rows[nrow].wire = wire;
                                rows[nrow].t = bench_median(t, 3) + (wire ? bench_median(tw, 3) : 0);
                                rows[nrow].rmse = er.rmse;
                                rows[nrow].maxabs = er.max_abs;
                                rows[nrow].psnr = er.psnr;
                                rows[nrow].pareto = 0;
                                rows[nrow].ref_est = rr.estimate;
                                rows[nrow].ref_conv = rr.converged;
                                if (!wire && er.rmse < minerr) minerr = er.rmse;
                                nrow++;
                            }
                        }
            if (pass == 0 && 0.1 * minerr < tol) tol = 0.1 * minerr > 1e-4 ? 0.1 * minerr : 1e-4;
            else break;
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
    if (csv && !(cf = bench_csv_open(csv, "scene,shading,rate,preint,supersample,ert,time_s,rmse,max_abs,psnr,pareto,ref_est,ref_converged,wire,jitter"))) {
        perror(csv);
        return 1;
    }
    printf("pvr-bench accuracy: %dx%d, %d settings; the Pareto fronts per scene and shading (time against RMSE):\n", w, h, nrow);
    printf("%-17s %-8s %5s %7s %3s %5s %4s %3s %10s %9s %8s\n", "scene", "shading", "rate", "preint", "ss", "ert", "wire",
           "jit", "time_ms", "rmse", "psnr_dB");
    for (i = 0; i < nrow; i++) {
        acc_row *r = &rows[i];
        if (cf)
            fprintf(cf, "%s,%s,%g,%d,%d,%g,%.6f,%.6g,%.6g,%.3f,%d,%.3g,%d,%s,%d\n", scene_name[r->scene],
                    pvr_shading_name((pvr_shading)r->shading), r->rate, r->preint, r->ss, r->ert, r->t, r->rmse,
                    r->maxabs, r->psnr, r->pareto, r->ref_est, r->ref_conv, wname[r->wire], r->jitter);
        if (r->pareto)
            printf("%-17s %-8s %5g %7s %3d %5g %4s %3s %10.3f %9.5f %8.2f\n", scene_name[r->scene],
                   pvr_shading_name((pvr_shading)r->shading), r->rate, r->preint ? "yes" : "no", r->ss, r->ert,
                   wname[r->wire], r->jitter ? "yes" : "no", r->t * 1e3, r->rmse, r->psnr);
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

/* --- the error budget: sweep and measurement ----------------------------- */

static int split_list(char *s, char **out, int max)
{
    int n = 0;
    char *tok = strtok(s, ",");
    while (tok && n < max) {
        out[n++] = tok;
        tok = strtok(NULL, ",");
    }
    return n;
}

static int budget_main(int argc, char **argv, int measure)
{
    static const struct option lo[] = {{"budget-sweep", no_argument, 0, 'B'}, {"measure", no_argument, 0, 'M'},
                                       {"csv", required_argument, 0, 'c'},    {"volumes", required_argument, 0, 'v'},
                                       {"sizes", required_argument, 0, 's'},  {"budgets", required_argument, 0, 'b'},
                                       {"tfs", required_argument, 0, 't'},    {"full-max", required_argument, 0, 'f'},
                                       {"views", required_argument, 0, 'w'},  {"quick", no_argument, 0, 'q'},
                                       {"help", no_argument, 0, 'h'},         {0, 0, 0, 0}};
    char vbuf[2048], sbuf[256], bbuf[256], tbuf[256], wbuf[256];
    char *vols[16], *sizes_s[8], *budg_s[8], *tfs[4], *views_s[8];
    int nv, ns, nb, nt, nw, c, iv, is, ib, it, iw, bad = 0, total = 0, metn = 0;
    long full_max = 400L * 400;
    const char *csv = NULL;
    FILE *cf = NULL;
    if (measure) {
        snprintf(vbuf, sizeof vbuf, "builtin:head,%s/data/brainsmall_128x128x84_uint8.nhdr", PVR_SOURCE_DIR);
        snprintf(sbuf, sizeof sbuf, "256,1024");
        snprintf(tbuf, sizeof tbuf, "opaque");
        snprintf(wbuf, sizeof wbuf, "90:0");
        full_max = 256L * 256;
    } else {
        snprintf(vbuf, sizeof vbuf, "builtin:head,%s/data/brainsmall_128x128x84_uint8.nhdr,%s/data/headsq_64x64x93_int16.nhdr,builtin:ml:64,builtin:shells:64",
                 PVR_SOURCE_DIR, PVR_SOURCE_DIR);
        snprintf(sbuf, sizeof sbuf, "128,384");
        snprintf(tbuf, sizeof tbuf, "opaque,transparent");
        snprintf(wbuf, sizeof wbuf, "30:10,120:35,250:-20");
    }
    snprintf(bbuf, sizeof bbuf, "0.02,0.005,0.002");
    optind = 1;
    while ((c = getopt_long(argc, argv, "c:v:s:b:t:f:w:qh", lo, NULL)) != -1) {
        switch (c) {
        case 'B': case 'M': break;
        case 'c': csv = optarg; break;
        case 'v': snprintf(vbuf, sizeof vbuf, "%s", optarg); break;
        case 's': snprintf(sbuf, sizeof sbuf, "%s", optarg); break;
        case 'b': snprintf(bbuf, sizeof bbuf, "%s", optarg); break;
        case 't': snprintf(tbuf, sizeof tbuf, "%s", optarg); break;
        case 'w': snprintf(wbuf, sizeof wbuf, "%s", optarg); break;
        case 'f': full_max = atol(optarg); break;
        case 'q':
            snprintf(vbuf, sizeof vbuf, "builtin:head,%s/data/brainsmall_128x128x84_uint8.nhdr", PVR_SOURCE_DIR);
            snprintf(sbuf, sizeof sbuf, "128");
            snprintf(wbuf, sizeof wbuf, "30:10");
            break;
        case 'h': acc_usage(stdout); return 0;
        default: acc_usage(stderr); return 2;
        }
    }
    nv = split_list(vbuf, vols, 16);
    ns = split_list(sbuf, sizes_s, 8);
    nb = split_list(bbuf, budg_s, 8);
    nt = split_list(tbuf, tfs, 4);
    nw = split_list(wbuf, views_s, 8);
    if (csv && !(cf = bench_csv_open(csv, "volume,tf,azimuth,elevation,size,budget,met,rate,preint,supersample,ert,"
                                          "est_rmse,achieved_rmse,achieved_on,achieved_max,ssim,ref_est,calib_ref_est,"
                                          "calib_s,calib_ref_s,frame_s,calib_in_frames,tried,samples"))) {
        perror(csv);
        return 1;
    }
    printf("%-28s %-11s %8s %5s %6s %4s %5s %3s %2s %5s %8s %8s %6s %8s %8s %7s\n", "volume", "tf", "view", "size",
           "budget", "met", "rate", "pi", "ss", "ert", "est", "achieved", "on", "frame_s", "calib_s", "frames");
    for (iv = 0; iv < nv; iv++)
        for (it = 0; it < nt; it++)
            for (iw = 0; iw < nw; iw++)
                for (is = 0; is < ns; is++) {
                    pvr_volume *v = NULL;
                    pvr_tf *tf = NULL;
                    pvr_brick *b = NULL;
                    pvr_camera cam;
                    pvr_image *img = NULL, *ref = NULL;
                    pvr_err e = {{0}};
                    double wl[3], wh[3], az = 0, el = 0, ref_tol = INFINITY;
                    int d[3], l0[3] = {0, 0, 0}, h0[3], W = atoi(sizes_s[is]), have_ref = 0;
                    pvr_reference_report rr;
                    memset(&rr, 0, sizeof rr);
                    if (sscanf(views_s[iw], "%lf:%lf", &az, &el) != 2 || W < 8) {
                        fprintf(stderr, "pvr-bench accuracy: bad view '%s' or size '%s'\n", views_s[iw], sizes_s[is]);
                        return 2;
                    }
                    if (pvr_volume_open(vols[iv], &v, &e) || pvr_tf_preset(tfs[it], &tf)) {
                        fprintf(stderr, "pvr-bench accuracy: %s: %s\n", vols[iv], e.msg);
                        return 1;
                    }
                    pvr_volume_dims(v, d);
                    h0[0] = d[0] - 1; h0[1] = d[1] - 1; h0[2] = d[2] - 1;
                    pvr_brick_create(v, l0, h0, NULL, &b, &e);
                    pvr_brick_volume_box(b, wl, wh);
                    pvr_camera_orbit(&cam, wl, wh, az, el, 1, 30, 0, W, W);
                    pvr_image_create(W, W, &img);
                    pvr_image_create(W, W, &ref);
                    for (ib = 0; ib < nb; ib++) {
                        double E = atof(budg_s[ib]), t0, tc, tfr[3], ach, amax, ssim = NAN, ref_est;
                        pvr_render_params rp;
                        pvr_calib_result cr;
                        int k;
                        const char *on;
                        pvr_render_params_default(&rp);
                        t0 = bench_now();
                        if (pvr_calibrate(v, tf, &cam, &rp, E, NULL, &cr, &e)) {
                            fprintf(stderr, "pvr-bench accuracy: calibrate: %s\n", e.msg);
                            return 1;
                        }
                        tc = bench_now() - t0;
                        for (k = 0; k < 3; k++) {
                            t0 = bench_now();
                            pvr_render_brick(b, tf, &cam, &cr.rp, img, NULL, &e);
                            tfr[k] = bench_now() - t0;
                        }
                        if ((long)W * W <= full_max) {
                            pvr_image_error er;
                            /* one converged reference (another seed) serves every budget
                             * of this scene: converged to the tightest tolerance asked */
                            if (!have_ref || 0.1 * E < ref_tol) {
                                pvr_converge_params cp;
                                double tmin = E;
                                int j;
                                for (j = 0; j < nb; j++)
                                    if (atof(budg_s[j]) < tmin) tmin = atof(budg_s[j]);
                                pvr_converge_params_default(&cp, 0.1 * tmin);
                                cp.seed = 4242;
                                if (pvr_render_reference_converged(v, tf, &cam, &cr.rp, &cp, ref, &rr, &e)) {
                                    fprintf(stderr, "pvr-bench accuracy: reference: %s\n", e.msg);
                                    return 1;
                                }
                                ref_tol = 0.1 * tmin;
                                have_ref = 1;
                            }
                            pvr_image_compare(img, ref, &er);
                            ach = er.rmse;
                            amax = er.max_abs;
                            ssim = pvr_image_ssim(img, ref, (pvr_rect){0, 0, 0, 0});
                            ref_est = rr.estimate;
                            on = "frame";
                        } else {
                            pvr_verify_result vr;
                            if (pvr_verify_frame(v, tf, &cam, &cr.rp, img, E, NULL, &vr, &e)) {
                                fprintf(stderr, "pvr-bench accuracy: verify: %s\n", e.msg);
                                return 1;
                            }
                            ach = vr.rmse;
                            amax = vr.max_abs;
                            ssim = vr.ssim;
                            ref_est = vr.ref.estimate;
                            on = "tiles";
                        }
                        total++;
                        metn += cr.met;
                        if (cr.met && ach > E) bad++;
                        printf("%-28.28s %-11s %4g:%-3g %5d %6g %4s %5g %3d %2d %5g %8.5f %8.5f %6s %8.3f %8.2f %7.2f%s\n",
                               strrchr(vols[iv], '/') ? strrchr(vols[iv], '/') + 1 : vols[iv], tfs[it], az, el, W, E,
                               cr.met ? "yes" : "no", cr.rp.rate, cr.rp.preintegrate, cr.rp.supersample, cr.rp.ert,
                               cr.rmse, ach, on, bench_median(tfr, 3), tc, tc / bench_median(tfr, 3),
                               cr.met && ach > E ? "  MISSED" : "");
                        fflush(stdout);
                        if (cf)
                            fprintf(cf, "%s,%s,%g,%g,%d,%g,%d,%g,%d,%d,%g,%.6g,%.6g,%s,%.6g,%.6g,%.3g,%.3g,%.4f,%.4f,%.6f,%.3f,%d,%.4g\n",
                                    vols[iv], tfs[it], az, el, W, E, cr.met, cr.rp.rate, cr.rp.preintegrate,
                                    cr.rp.supersample, cr.rp.ert, cr.rmse, ach, on, amax, ssim, ref_est,
                                    cr.ref.estimate, tc, cr.ref_seconds, bench_median(tfr, 3),
                                    tc / bench_median(tfr, 3), cr.tried, cr.cost);
                        if (cf) fflush(cf);
                    }
                    pvr_image_destroy(img);
                    pvr_image_destroy(ref);
                    pvr_brick_destroy(b);
                    pvr_tf_destroy(tf);
                    pvr_volume_destroy(v);
                }
    if (cf) fclose(cf);
    printf("%d cases: %d said met, %d of those missed on the frame\n", total, metn, bad);
    return bad ? 1 : 0;
}
