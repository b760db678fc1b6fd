/*
 * bench_model.c - `pvr-bench model`: compositing past one machine, on paper.
 *
 * Fits the cost model of lib/composite/model.c to this machine: alpha (a
 * message) from the 8-byte ping-pong of a `pvr-bench transport` CSV,
 * beta (a byte) from the least-squares slope of its sendrecv rows of 64 KiB
 * and more, for one backend; gamma (a blended pixel) from pvr_image_over on
 * two 1024x1024 images in this process. Then predicts every strategy's
 * composite + gather time for p up to 65536 and images up to 4096^2, says
 * which strategy is fastest where (the rule --compositor auto follows,
 * with the model's default cluster network), and, given a `pvr-bench
 * composite` CSV, puts the measured points (same backend, float32, 0%
 * empty: the model's full-footprint case) beside their predictions with
 * the model's error. --plot draws both (scripts/plot_model.py).
 */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "bench_util.h"
#include "pvr/pvr.h"
#include "composite/composite.h" /* the model */

#define BM_MAX 64

static const char *const bm_strats[] = {"serial", "direct-send", "binary-swap", "radix-k", "radix-k:2", "radix-k:4",
                                        "radix-k:16", NULL};

static void bm_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench model --transport FILE [--backend NAME] [--composite FILE]\n"
            "                       [--procs LIST] [--sizes LIST] [--csv FILE] [--plot DIR]\n\n"
            "Fits lib/composite/model.c's cost model (alpha a message, beta a byte, gamma a\n"
            "blended pixel) to a pvr-bench transport CSV (one backend) and a blend timed\n"
            "here, predicts each strategy's composite + gather time for every p and image\n"
            "size, names the fastest, and checks the model against measured points from a\n"
            "pvr-bench composite CSV (same backend, f32, 0%% empty).\n\n"
            "options:\n"
            "  --transport FILE  pvr-bench transport --csv output (needed)\n"
            "  --backend NAME    which backend's rows to fit (default mpi)\n"
            "  --composite FILE  pvr-bench composite --csv output: measured points\n"
            "  --procs LIST      default 2,4,8,16,64,256,1024,4096,16384,65536\n"
            "  --sizes LIST      default 512x512,1024x1024,2048x2048,4096x4096\n"
            "  --csv FILE        predictions: kind,strategy,p,width,height,model_ms,measured_ms\n"
            "  --plot DIR        PNGs by scripts/plot_model.py (python3 + matplotlib)\n"
            "  --cores N         cores of the host the measured points ran on (default:\n"
            "                    this one's); their predictions are scaled by p / N\n"
            "  -h, --help        this text\n");
}

static int bm_list(const char *s, int *a, int *b, int two)
{
    char buf[1024], *save = NULL, *tok;
    int n = 0;
    snprintf(buf, sizeof buf, "%s", s);
    for (tok = strtok_r(buf, ",", &save); tok && n < BM_MAX; tok = strtok_r(NULL, ",", &save)) {
        if (two ? sscanf(tok, "%dx%d", &a[n], &b[n]) != 2 : sscanf(tok, "%d", &a[n]) != 1) return -1;
        if (a[n] < 1 || (two && b[n] < 1)) return -1;
        n++;
    }
    return n;
}

/* alpha and beta from the transport CSV's rows of `backend`. */
static int bm_fit(const char *path, const char *backend, double *alpha, double *beta)
{
    FILE *f = fopen(path, "r");
    char line[512];
    double sx = 0, sy = 0, sxx = 0, sxy = 0, n = 0;
    *alpha = -1;
    if (!f) return -1;
    while (fgets(line, sizeof line, f)) {
        char be[32], op[32];
        int p;
        double bytes, lat, bw;
        if (sscanf(line, "%31[^,],%31[^,],%d,%lf,%lf,%lf", be, op, &p, &bytes, &lat, &bw) != 6) continue;
        if (strcmp(be, backend)) continue;
        if (!strcmp(op, "pingpong")) *alpha = lat * 1e-6;
        if (!strcmp(op, "sendrecv") && bytes >= 65536) {
            double t = lat * 1e-6;
            sx += bytes; sy += t; sxx += bytes * bytes; sxy += bytes * t; n++;
        }
    }
    fclose(f);
    if (n < 2 || *alpha < 0) return -1;
    *beta = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    if (!(*beta > 0)) *beta = sy / sx;
    return 0;
}

static double bm_gamma(void)
{
    pvr_image *a, *b;
    double t[5];
    const int w = 1024, h = 1024;
    pvr_rect all = {0, 0, w, h};
    if (pvr_image_create(w, h, &a) || pvr_image_create(w, h, &b)) return 1e-9;
    for (size_t i = 0; i < (size_t)w * h * 4; i++) {
        pvr_image_pixels(a)[i] = 0.25f;
        pvr_image_pixels(b)[i] = 0.5f;
    }
    pvr_image_set_active(a, all);
    pvr_image_set_active(b, all);
    for (int k = 0; k < 5; k++) {
        double t0 = bench_now();
        pvr_image_over(a, b);
        t[k] = bench_now() - t0;
    }
    pvr_image_destroy(a);
    pvr_image_destroy(b);
    return bench_median(t, 5) / ((double)w * h);
}

int bench_model_main(int argc, char **argv)
{
    static const struct option lo[] = {{"transport", required_argument, 0, 't'}, {"backend", required_argument, 0, 'b'},
                                       {"composite", required_argument, 0, 'm'}, {"procs", required_argument, 0, 'p'},
                                       {"sizes", required_argument, 0, 's'},     {"csv", required_argument, 0, 'c'},
                                       {"plot", required_argument, 0, 'P'},      {"help", no_argument, 0, 'h'},
                                       {"cores", required_argument, 0, 'C'},
                                       {0, 0, 0, 0}};
    const char *tpath = NULL, *backend = "mpi", *cpath = NULL, *procs = "2,4,8,16,64,256,1024,4096,16384,65536",
               *sizes = "512x512,1024x1024,2048x2048,4096x4096", *csv = NULL, *plot = NULL;
    int ps[BM_MAX], ws[BM_MAX], hs[BM_MAX], dummy[BM_MAX], np, ns, c, cores = (int)sysconf(_SC_NPROCESSORS_ONLN);
    pvri_model m, def;
    FILE *cf = NULL;
    char csvbuf[1100];
    optind = 1;
    while ((c = getopt_long(argc, argv, "h", lo, NULL)) != -1) {
        switch (c) {
        case 't': tpath = optarg; break;
        case 'b': backend = optarg; break;
        case 'm': cpath = optarg; break;
        case 'p': procs = optarg; break;
        case 's': sizes = optarg; break;
        case 'c': csv = optarg; break;
        case 'P': plot = optarg; break;
        case 'C': cores = atoi(optarg); break;
        case 'h': bm_usage(stdout); return 0;
        default: bm_usage(stderr); return 2;
        }
    }
    if (cores < 1) cores = 1;
    np = bm_list(procs, ps, dummy, 0);
    ns = bm_list(sizes, ws, hs, 1);
    if (!tpath || np < 1 || ns < 1) {
        bm_usage(stderr);
        return 2;
    }
    if (bm_fit(tpath, backend, &m.alpha, &m.beta)) {
        fprintf(stderr, "pvr-bench model: %s: no %s pingpong and sendrecv rows >= 64 KiB to fit\n", tpath, backend);
        return 1;
    }
    m.gamma = bm_gamma();
    pvri_model_default(&def);
    printf("model fitted to %s (%s): alpha %.3g us a message, beta %.3g GB/s, gamma %.3g ns a pixel\n", tpath,
           backend, m.alpha * 1e6, 1e-9 / m.beta, m.gamma * 1e9);
    printf("auto's default network: alpha %.3g us, %.3g GB/s, gamma %.3g ns\n\n", def.alpha * 1e6, 1e-9 / def.beta,
           def.gamma * 1e9);
    if (plot && !csv) {
        snprintf(csvbuf, sizeof csvbuf, "%s/model.csv", plot);
        csv = csvbuf;
    }
    if (csv && !(cf = bench_csv_open(csv, "kind,strategy,p,width,height,model_ms,measured_ms"))) {
        perror(csv);
        return 1;
    }
    for (int si = 0; si < ns; si++) {
        double n = (double)ws[si] * hs[si];
        printf("%dx%d, float32: predicted composite + gather (ms) on this machine's %s; best; auto's pick\n", ws[si],
               hs[si], backend);
        printf("%7s", "p");
        for (int k = 0; bm_strats[k]; k++) printf(" %12s", bm_strats[k]);
        printf("  %-12s %-12s %s\n", "best", "auto", "radix-k/bswap");
        for (int pi = 0; pi < np; pi++) {
            double best = INFINITY;
            const char *bn = "";
            printf("%7d", ps[pi]);
            for (int k = 0; bm_strats[k]; k++) {
                double t = pvri_model_time(&m, bm_strats[k], ps[pi], n, 16) * 1e3;
                printf(" %12.3f", t);
                if (t < best) {
                    best = t;
                    bn = bm_strats[k];
                }
                if (cf) fprintf(cf, "model,%s,%d,%d,%d,%.6g,\n", bm_strats[k], ps[pi], ws[si], hs[si], t);
            }
            printf("  %-12s %-12s %.3f\n", bn, pvri_model_best(&def, ps[pi], n, 16),
                   pvri_model_time(&m, "radix-k", ps[pi], n, 16) / pvri_model_time(&m, "binary-swap", ps[pi], n, 16));
        }
        printf("\n");
    }
    if (cpath) { /* measured points against the model */
        FILE *f = fopen(cpath, "r");
        char line[1024];
        double se = 0;
        int cnt = 0;
        if (!f) {
            perror(cpath);
            return 1;
        }
        printf("measured (%s, %s, f32, 0%% empty, mode sparse) against the model (times p / %d cores when p > %d: "
               "one host):\n",
               cpath, backend, cores, cores);
        printf("%-14s %4s %11s %11s %11s %8s\n", "strategy", "p", "size", "measured", "model", "error");
        while (fgets(line, sizeof line, f)) {
            char st[32], be[16], mode[16], check[16], wire[16] = "f32";
            int p, w, h, e, fr;
            double ms, cms, t;
            char *q = line;
            if (sscanf(line, "%31[^,],%15[^,],%d,%d,%d,%d,%15[^,],%d,%lf,%lf", st, be, &p, &w, &h, &e, mode, &fr, &ms,
                       &cms) != 10)
                continue;
            for (int k = 0; k < 18 && q; k++) { /* the check, then in place, wire */
                q = strchr(q, ',');
                if (q) q++;
            }
            if (q) sscanf(q, "%15[^,],%*[^,],%15[^,\n]", check, wire);
            if (strcmp(be, backend) || e != 0 || strcmp(mode, "sparse") || strcmp(wire, "f32") ||
                !strncmp(st, "icet-", 5))
                continue;
            /* measured on one host: p ranks share its cores, so the ranks'
             * work (the model's critical path on each) runs p / cores at
             * a time at best */
            t = pvri_model_time(&m, st, p, (double)w * h, 16) * 1e3 * (p > cores ? (double)p / cores : 1.0);
            if (!isfinite(t)) continue;
            printf("%-14s %4d %5dx%-5d %11.3f %11.3f %+7.0f%%\n", st, p, w, h, ms, t, 100 * (t - ms) / ms);
            se += log(t / ms) * log(t / ms);
            cnt++;
            if (cf) fprintf(cf, "measured,%s,%d,%d,%d,%.6g,%.6g\n", st, p, w, h, t, ms);
        }
        fclose(f);
        if (cnt) printf("%d points; the model's error, geometric RMS: x%.2f\n", cnt, exp(sqrt(se / cnt)));
    }
    if (cf) fclose(cf);
    if (plot) {
        char cmd[4096], dir[1024];
        if (bench_self_dir(dir, sizeof dir) == 0) {
            snprintf(cmd, sizeof cmd, "%s '%s/../../scripts/plot_model.py' '%s' '%s'",
                     access("/usr/bin/python3", X_OK) == 0 ? "/usr/bin/python3" : "python3", dir, csv, plot);
            if (system(cmd) != 0) fprintf(stderr, "pvr-bench model: plotting failed (python3 + matplotlib needed)\n");
        }
    }
    return 0;
}
