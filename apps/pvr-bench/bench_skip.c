/*
 * bench_skip.c - `pvr-bench skip`: what each kind of skipping saves.
 *
 * For each scene (the embedded head with the opaque and the transparent
 * preset, Marschner-Lobb 128^3 with the transparent preset) and each rank
 * count (1, and 8 through pvr-run -t shm), runs pvr-render --json with all
 * skips on, then with each one turned off (--no-empty-skip; --ert 1;
 * --no-sparse when pvr-render has it), then all off (--no-skip), and
 * reports the median render time (the maximum over ranks), the samples
 * and the bytes sent, with the ratios against all-off measured in the same
 * run.
 */
#include <cjson/cJSON.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "bench_util.h"

typedef struct skip_out {
    char buf[65536];
    size_t n;
} skip_out;

static void skip_line(const char *line, void *ctx)
{
    skip_out *o = ctx;
    size_t l = strlen(line);
    if (line[0] == '{' && o->n + l + 2 < sizeof o->buf) {
        memcpy(o->buf + o->n, line, l);
        o->n += l;
        o->buf[o->n++] = '\n';
        o->buf[o->n] = 0;
    }
}

static int skip_run(const char *dir, int p, const char *scene, const char *tf, const char *flags, int size,
                    int frames, double *render, double *samples, double *bytes)
{
    char self[1024], run[1100], render_bin[1100], sz[32], fr[16], np[16], *argv[48];
    char fl[256], *tok, *save;
    skip_out o;
    cJSON *j, *ph, *cn;
    int n = 0, rc;
    snprintf(render_bin, sizeof render_bin, "%s/pvr-render", dir);
    snprintf(run, sizeof run, "%s/pvr-run", dir);
    snprintf(sz, sizeof sz, "%dx%d", size, size);
    snprintf(fr, sizeof fr, "%d", frames);
    snprintf(np, sizeof np, "%d", p);
    (void)self;
    if (p > 1) {
        argv[n++] = run; argv[n++] = "-n"; argv[n++] = np; argv[n++] = "-t"; argv[n++] = "shm"; argv[n++] = "--";
    }
    argv[n++] = render_bin;
    if (p > 1) { argv[n++] = "--transport"; argv[n++] = "shm"; }
    argv[n++] = (char *)scene; argv[n++] = "--tf"; argv[n++] = (char *)tf; argv[n++] = "--size"; argv[n++] = sz;
    argv[n++] = "--frames"; argv[n++] = fr; argv[n++] = "--orbit"; argv[n++] = "0"; argv[n++] = "--json";
    argv[n++] = "-o"; argv[n++] = "/dev/null.exr";
    snprintf(fl, sizeof fl, "%s", flags);
    for (tok = strtok_r(fl, " ", &save); tok && n < 46; tok = strtok_r(NULL, " ", &save)) argv[n++] = tok;
    argv[n] = NULL;
    memset(&o, 0, sizeof o);
    rc = bench_run_child(argv, 600, skip_line, &o);
    if (rc != 0 && o.n == 0) return -1;
    j = cJSON_Parse(o.buf);
    if (!j) return -1;
    ph = cJSON_GetObjectItem(j, "phases");
    cn = cJSON_GetObjectItem(j, "counters");
    *render = cJSON_GetNumberValue(cJSON_GetObjectItem(ph, "render"));
    *samples = cJSON_GetNumberValue(cJSON_GetObjectItem(cn, "samples"));
    *bytes = cJSON_GetNumberValue(cJSON_GetObjectItem(cn, "bytes_sent_total"));
    cJSON_Delete(j);
    return 0;
}

int bench_skip_main(int argc, char **argv)
{
    static const struct option lo[] = {{"size", required_argument, 0, 's'}, {"frames", required_argument, 0, 'n'},
                                       {"procs", required_argument, 0, 'p'}, {"csv", required_argument, 0, 'c'},
                                       {"help", no_argument, 0, 'h'}, {0, 0, 0, 0}};
    static const char *const scenes[][2] = {{"builtin:head", "opaque"}, {"builtin:head", "transparent"},
                                            {"builtin:ml:128", "transparent"}};
    const char *variants[][2] = {{"all on", ""},           {"no empty-space", "--no-empty-skip"},
                                 {"no ERT", "--ert 1"},    {"no sparse", "--no-sparse"},
                                 {"all off", "--no-skip --no-sparse"}};
    int size = 512, frames = 3, procs[4] = {1, 8}, np = 2, c, is, ip, iv, nv = 5, has_sparse;
    const char *csv = NULL;
    char dir[1024], cmd[1200];
    FILE *cf = NULL;
    optind = 1;
    while ((c = getopt_long(argc, argv, "s:n:p:c:h", lo, NULL)) != -1) {
        switch (c) {
        case 's': size = atoi(optarg); break;
        case 'n': frames = atoi(optarg); break;
        case 'p': np = sscanf(optarg, "%d,%d,%d,%d", &procs[0], &procs[1], &procs[2], &procs[3]); break;
        case 'c': csv = optarg; break;
        case 'h':
            printf("usage: pvr-bench skip [--size N] [--frames N] [--procs 1,8] [--csv FILE]\n\n"
                   "Render time, samples and bytes with each skip on and off (pvr-render --json).\n\n"
                   "example:\n  pvr-bench skip --size 512 --procs 1,8 --csv skip.csv\n");
            return 0;
        default: return 2;
        }
    }
    if (size < 8 || frames < 1 || np < 1) return 2;
    if (bench_self_dir(dir, sizeof dir)) return 1;
    snprintf(cmd, sizeof cmd, "'%s/pvr-render' --help | grep -q -- --no-sparse", dir);
    has_sparse = system(cmd) == 0;
    if (!has_sparse) {
        variants[4][1] = "--no-skip";
        nv = 5;
    }
    if (csv && !(cf = bench_csv_open(csv, "scene,tf,p,variant,render_s,samples,bytes_sent,time_vs_off,samples_vs_off"))) {
        perror(csv);
        return 1;
    }
    printf("pvr-bench skip: %dx%d, median of %d frames, render phase = max over ranks\n", size, size, frames);
    printf("%-15s %-12s %3s %-15s %10s %12s %12s %9s %10s\n", "scene", "tf", "p", "variant", "render_s", "samples",
           "bytes_sent", "speedup", "samples/x");
    for (is = 0; is < 3; is++)
        for (ip = 0; ip < np; ip++) {
            double r[5], sm[5], by[5];
            for (iv = 0; iv < nv; iv++) {
                if (iv == 3 && !has_sparse) { r[iv] = -1; continue; }
                if (skip_run(dir, procs[ip], scenes[is][0], scenes[is][1], variants[iv][1], size, frames, &r[iv], &sm[iv],
                             &by[iv])) {
                    fprintf(stderr, "pvr-bench skip: %s %s p=%d %s failed\n", scenes[is][0], scenes[is][1], procs[ip],
                            variants[iv][0]);
                    r[iv] = -1;
                }
            }
            for (iv = 0; iv < nv; iv++) {
                if (r[iv] < 0) continue;
                printf("%-15s %-12s %3d %-15s %10.4f %12.0f %12.0f %8.2fx %9.2fx\n", scenes[is][0], scenes[is][1],
                       procs[ip], variants[iv][0], r[iv], sm[iv], by[iv], r[4] / r[iv], sm[4] / (sm[iv] > 0 ? sm[iv] : 1));
                if (cf)
                    fprintf(cf, "%s,%s,%d,%s,%.6f,%.0f,%.0f,%.4f,%.4f\n", scenes[is][0], scenes[is][1], procs[ip],
                            variants[iv][0], r[iv], sm[iv], by[iv], r[4] / r[iv], sm[4] / (sm[iv] > 0 ? sm[iv] : 1));
            }
        }
    if (cf) fclose(cf);
    return 0;
}
