/*
 * bench_paper.c - `pvr-bench paper`: the binary-swap paper's Tables 2 and 3
 * on this machine: the 128^3 Marschner-Lobb volume (builtin:ml:128) rendered
 * into 256x256 and 512x512 with the opaque and the transparent transfer
 * function, phong and gouraud shading, p = 2 .. 32 (up to 128 with --procs),
 * over shm with binary-swap, reporting the per-frame phases update, render,
 * composite and gather.
 *
 * Every (size, tf, shading, p) is one job:
 *   DIR/pvr-run -n P -t shm -- DIR/pvr-render --transport shm
 *       --compositor binary-swap --threads 1 --json --frames N ... VOLUME
 * (DIR = the directory of pvr-bench). pvr-render prints one JSON object
 * {"phases": {"update", "render", "composite", "gather"} (seconds, medians
 * over the frames, each the max over ranks), "counters": {...}}, parsed here
 * with cJSON. One thread per rank, as in the paper (one node per rank); the
 * image goes to a temporary folder that is removed afterwards.
 *
 * Output: per (size, tf, shading) a table in the paper's layout (rows =
 * phases, columns = p), and per (size, tf) the Phong / Gouraud ratio of the
 * render time (Table 3's last row); optionally CSV and a markdown file with
 * the tables beside the paper's figures (--md FILE).
 *
 * Caveat (printed too): with many ranks on 2 cores the ranks take turns, so
 * the columns measure work and traffic per rank, not speed-up.
 */
#define _DEFAULT_SOURCE
#include <cjson/cJSON.h>
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "bench_util.h"
#include "pvr/transport.h"

#ifndef PVR_VERSION
#define PVR_VERSION "unknown"
#endif

#define BP_MAX 16
#define BP_CSV_HEADER                                                                                      \
    "volume,width,height,tf,shading,p,backend,compositor,frames,update_s,render_s,composite_s,gather_s," \
    "total_s,bytes_sent_max_rank,bytes_sent_total,samples,status,bytes_in_place_total"
#define BP_CAVEAT                                                                                           \
    "With many ranks on 2 cores the ranks take turns on the cores: a column measures the work and traffic " \
    "of the busiest rank (and waiting), not speed-up."

/* The paper's figures (seconds; p = 2, 4, 8, 16, 32, 64, 128). */
static const int bp_paper_p[7] = {2, 4, 8, 16, 32, 64, 128};
static const double bp_t2_256_render[7] = {2.8678, 1.4657, 0.8556, 0.4929, 0.2490, 0.1343, 0.0747};
static const double bp_t2_256_comp[7] = {0.0463, 0.0520, 0.0607, 0.0649, 0.0673, 0.0689, 0.0705};
static const double bp_t2_512_render[7] = {11.4777, 5.8508, 3.4155, 1.9905, 1.0121, 0.5293, 0.2903};
static const double bp_t2_512_comp[7] = {0.1821, 0.2213, 0.2296, 0.2546, 0.2498, 0.2500, 0.2565};
static const double bp_t3_phong[7] = {59.0891, 29.5250, 16.4777, 11.0566, 7.0924, 4.0365, 1.9779};
static const double bp_t3_gouraud[7] = {33.2535, 16.5976, 8.6021, 4.5614, 2.3388, 1.2653, 0.6935};

typedef struct bp_opts {
    const char *volume, *csv, *md, *backend, *compositor;
    int procs[BP_MAX], nprocs;
    int w[BP_MAX], h[BP_MAX], nsize;
    const char *tf[BP_MAX];
    int ntf;
    const char *shade[BP_MAX];
    int nshade;
    int frames;
    double timeout_s;
    char tfbuf[256], shbuf[256];
} bp_opts;

typedef struct bp_res {
    int ok;
    double ph[4]; /* update, render, composite, gather */
    double bytes_max, bytes_total, samples, in_place;
} bp_res;

static const char *const bp_phase[4] = {"update", "render", "composite", "gather"};

static void bp_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench paper [--procs LIST] [--sizes WxH,...] [--tfs LIST] [--shadings LIST]\n"
            "                       [--frames N] [--volume SPEC] [--backend NAME] [--compositor NAME]\n"
            "                       [--csv FILE] [--md FILE] [--timeout SECONDS]\n\n"
            "The binary-swap paper's Tables 2 and 3 here: the 128^3 volume rendered by pvr-render\n"
            "on p ranks (pvr-run, one thread each), phases update / render / composite / gather\n"
            "(medians over the frames, max over ranks), one table per size, TF and shading\n"
            "(rows = phases, columns = p) and the Phong / Gouraud ratio row.\n"
            "%s\n\n"
            "options:\n"
            "  --procs LIST       process counts (default 2,4,8,16,32; the paper: up to 128)\n"
            "  --sizes LIST       image sizes (default 256x256,512x512)\n"
            "  --tfs LIST         transfer functions (default opaque,transparent)\n"
            "  --shadings LIST    phong,gouraud,none (default phong,gouraud)\n"
            "  --frames N         frames per run (default 3)\n"
            "  --volume SPEC      the volume (default builtin:ml:128)\n"
            "  --backend NAME     shm or zmq (default shm)\n"
            "  --compositor NAME  default binary-swap\n"
            "  --csv FILE         write one row per run with the header\n"
            "                     %s\n"
            "  --md FILE          write the tables beside the paper's as markdown\n"
            "  --timeout S        bound on each run in seconds (default 600)\n"
            "  -h, --help         this text\n\n"
            "examples:\n"
            "  pvr-bench paper\n"
            "  pvr-bench paper --procs 2,4,8,16,32,64,128 --md docs/bench/paper.md --csv paper.csv\n",
            BP_CAVEAT, BP_CSV_HEADER);
}

static int bp_parse_ints(const char *s, int *out, int *n, int lo, int hi, const char *opt)
{
    char buf[512], *tok, *save = NULL;
    *n = 0;
    snprintf(buf, sizeof buf, "%s", s);
    for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        char *end;
        long v;
        errno = 0;
        v = strtol(tok, &end, 10);
        if (errno || end == tok || *end || v < lo || v > hi || *n == BP_MAX) {
            fprintf(stderr, "pvr-bench paper: %s: '%s' is not an integer %d..%d (at most %d values)\n", opt, tok, lo,
                    hi, BP_MAX);
            return -1;
        }
        out[(*n)++] = (int)v;
    }
    if (*n == 0) {
        fprintf(stderr, "pvr-bench paper: %s: empty list\n", opt);
        return -1;
    }
    return 0;
}

static int bp_parse_words(char *buf, const char **out, int *n, const char *const *allowed, const char *opt)
{
    char *tok, *save = NULL;
    *n = 0;
    for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        int ok = allowed == NULL;
        for (int i = 0; allowed && allowed[i]; i++) ok |= strcmp(tok, allowed[i]) == 0;
        if (!ok || *n == BP_MAX) {
            fprintf(stderr, "pvr-bench paper: %s: '%s' is not allowed here\n", opt, tok);
            return -1;
        }
        out[(*n)++] = tok;
    }
    if (*n == 0) {
        fprintf(stderr, "pvr-bench paper: %s: empty list\n", opt);
        return -1;
    }
    return 0;
}

/* ---------------------------------------------------------------- runs */

typedef struct bp_capture {
    char *json;
    const char *tag;
} bp_capture;

static void bp_on_line(const char *line, void *ctx)
{
    bp_capture *c = ctx;
    if (line[0] == '{' && !c->json) {
        c->json = strdup(line);
        return;
    }
    if (*line) fprintf(stderr, "  [%s] %s\n", c->tag, line);
}

static double bp_num(const cJSON *obj, const char *key, int *bad)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!cJSON_IsNumber(v)) {
        *bad = 1;
        return 0;
    }
    return v->valuedouble;
}

/* Parses pvr-render's --json line; 0 ok. */
static int bp_parse_json(const char *text, bp_res *r, char *why, size_t whylen)
{
    cJSON *root = cJSON_Parse(text);
    const cJSON *ph, *ct;
    int bad = 0, k;
    if (!root) {
        snprintf(why, whylen, "pvr-render's output is not JSON");
        return -1;
    }
    ph = cJSON_GetObjectItemCaseSensitive(root, "phases");
    ct = cJSON_GetObjectItemCaseSensitive(root, "counters");
    if (!cJSON_IsObject(ph) || !cJSON_IsObject(ct)) {
        snprintf(why, whylen, "pvr-render's JSON has no \"phases\" / \"counters\" object");
        cJSON_Delete(root);
        return -1;
    }
    for (k = 0; k < 4; k++) r->ph[k] = bp_num(ph, bp_phase[k], &bad);
    r->bytes_max = bp_num(ct, "bytes_sent_max_rank", &bad);
    r->bytes_total = bp_num(ct, "bytes_sent_total", &bad);
    r->samples = bp_num(ct, "samples", &bad);
    r->in_place = bp_num(ct, "bytes_in_place_total", &bad);
    cJSON_Delete(root);
    if (bad) {
        snprintf(why, whylen, "pvr-render's JSON lacks a phase or counter");
        return -1;
    }
    for (k = 0; k < 4; k++)
        if (!(r->ph[k] >= 0) || r->ph[k] > 1e6) {
            snprintf(why, whylen, "phase %s = %g is not a time", bp_phase[k], r->ph[k]);
            return -1;
        }
    return 0;
}

static int bp_run(const bp_opts *o, const char *runner, const char *render, const char *outpng, int w, int h,
                  const char *tf, const char *shade, int p, bp_res *r, char *why, size_t whylen)
{
    char np[16], size[32], frames[16], tag[96], *argv[40];
    bp_capture cap;
    int a = 0, rc;
    snprintf(np, sizeof np, "%d", p);
    snprintf(size, sizeof size, "%dx%d", w, h);
    snprintf(frames, sizeof frames, "%d", o->frames);
    snprintf(tag, sizeof tag, "%s %s %s p=%d", size, tf, shade, p);
    argv[a++] = (char *)runner;
    argv[a++] = "-n";
    argv[a++] = np;
    argv[a++] = "-t";
    argv[a++] = (char *)o->backend;
    argv[a++] = "--";
    argv[a++] = (char *)render;
    argv[a++] = "--transport";
    argv[a++] = (char *)o->backend;
    argv[a++] = "--compositor";
    argv[a++] = (char *)o->compositor;
    argv[a++] = "--threads";
    argv[a++] = "1";
    argv[a++] = "--json";
    /* One view, as the paper timed it: the median frame is the steady state
     * (the first frame also builds per-brick caches, and a moving headlight
     * would make gouraud preshade every frame, which the paper's fixed-light
     * Gouraud never paid). */
    argv[a++] = "--orbit";
    argv[a++] = "0";
    argv[a++] = "--frames";
    argv[a++] = frames;
    argv[a++] = "--size";
    argv[a++] = size;
    argv[a++] = "--tf";
    argv[a++] = (char *)tf;
    argv[a++] = "--shading";
    argv[a++] = (char *)shade;
    argv[a++] = "--output";
    argv[a++] = (char *)outpng;
    argv[a++] = (char *)o->volume;
    argv[a] = NULL;
    memset(r, 0, sizeof *r);
    cap.json = NULL;
    cap.tag = tag;
    fprintf(stderr, "pvr-bench paper: %s ...\n", tag);
    rc = bench_run_child(argv, o->timeout_s, bp_on_line, &cap);
    if (rc != 0) {
        if (rc == -2) snprintf(why, whylen, "timed out after %.0f s", o->timeout_s);
        else snprintf(why, whylen, "exit status %d", rc);
        free(cap.json);
        return -1;
    }
    if (!cap.json) {
        snprintf(why, whylen, "pvr-render printed no JSON");
        return -1;
    }
    rc = bp_parse_json(cap.json, r, why, whylen);
    free(cap.json);
    if (rc == 0) r->ok = 1;
    return rc;
}

/* ---------------------------------------------------------------- output */

static void bp_fmt(char *buf, size_t len, double v) { snprintf(buf, len, "%.4f", v); }

/* One table: rows = phases + total (+ MB sent, MB read in place), columns = p. */
static void bp_print_table(const bp_opts *o, const bp_res *res, FILE *md)
{
    static const char *const rows[] = {"update", "render",         "composite",
                                       "gather", "total",          "MB sent (max rank)",
                                       "MB read in place (all ranks)"};
    char cell[BP_MAX + 1][32];
    for (int r = 0; r < 7; r++) {
        printf("  %-20s", rows[r]);
        if (md) fprintf(md, "| %s |", rows[r]);
        for (int i = 0; i < o->nprocs; i++) {
            const bp_res *x = &res[i];
            if (!x->ok) snprintf(cell[i], sizeof cell[i], "-");
            else if (r < 4) bp_fmt(cell[i], sizeof cell[i], x->ph[r]);
            else if (r == 4) bp_fmt(cell[i], sizeof cell[i], x->ph[0] + x->ph[1] + x->ph[2] + x->ph[3]);
            else if (r == 5) snprintf(cell[i], sizeof cell[i], "%.2f", x->bytes_max / 1e6);
            else snprintf(cell[i], sizeof cell[i], "%.2f", x->in_place / 1e6);
            printf(" %10s", cell[i]);
            if (md) fprintf(md, " %s |", cell[i]);
        }
        printf("\n");
        if (md) fprintf(md, "\n");
    }
}

static void bp_md_head(const bp_opts *o, FILE *md, const char *first)
{
    fprintf(md, "| %s |", first);
    for (int i = 0; i < o->nprocs; i++) fprintf(md, " p = %d |", o->procs[i]);
    fprintf(md, "\n|---|");
    for (int i = 0; i < o->nprocs; i++) fprintf(md, "---:|");
    fprintf(md, "\n");
}

/* The paper's row for our p columns ("-" where the paper has no such p). */
static void bp_md_paper_row(const bp_opts *o, FILE *md, const char *name, const double *vals)
{
    fprintf(md, "| %s |", name);
    for (int i = 0; i < o->nprocs; i++) {
        int k, found = -1;
        for (k = 0; k < 7; k++)
            if (bp_paper_p[k] == o->procs[i]) found = k;
        if (found >= 0) fprintf(md, " %.4f |", vals[found]);
        else fprintf(md, " - |");
    }
    fprintf(md, "\n");
}

/* The 1-minute load average (a busy machine makes every column slower). */
static double bp_loadavg(void)
{
    FILE *f = fopen("/proc/loadavg", "r");
    double l = -1;
    if (f) {
        if (fscanf(f, "%lf", &l) != 1) l = -1;
        fclose(f);
    }
    return l;
}

static int bp_index(const char *const *list, int n, const char *name)
{
    for (int i = 0; i < n; i++)
        if (strcmp(list[i], name) == 0) return i;
    return -1;
}

int bench_paper_main(int argc, char **argv)
{
    static const struct option lo[] = {
        {"procs", required_argument, 0, 'p'},    {"sizes", required_argument, 0, 's'},
        {"tfs", required_argument, 0, 't'},      {"shadings", required_argument, 0, 'S'},
        {"frames", required_argument, 0, 'n'},   {"volume", required_argument, 0, 'v'},
        {"backend", required_argument, 0, 'b'},  {"compositor", required_argument, 0, 'c'},
        {"csv", required_argument, 0, 'C'},      {"md", required_argument, 0, 'M'},
        {"timeout", required_argument, 0, 'T'},  {"help", no_argument, 0, 'h'},
        {"version", no_argument, 0, 'V'},        {0, 0, 0, 0}};
    static const char *const shadings[] = {"phong", "gouraud", "none", NULL};
    static const char *const backends[] = {"shm", "zmq", NULL};
    bp_opts o;
    const char *procs = "2,4,8,16,32", *sizes = "256x256,512x512", *tfs = "opaque,transparent",
               *shades = "phong,gouraud";
    char dir[4096], runner[4200], render[4200], tmpdir[] = "/tmp/pvr-paper-XXXXXX", outpng[64];
    bp_res *res = NULL;
    FILE *csv = NULL, *md = NULL;
    int c, failures = 0, total, rc = 1;
    double load0, load1;

    memset(&o, 0, sizeof o);
    o.volume = "builtin:ml:128";
    o.backend = "shm";
    o.compositor = "binary-swap";
    o.frames = 3;
    o.timeout_s = 600;
    optind = 1;
    while ((c = getopt_long(argc, argv, "hV", lo, NULL)) != -1) {
        char *end;
        switch (c) {
        case 'p': procs = optarg; break;
        case 's': sizes = optarg; break;
        case 't': tfs = optarg; break;
        case 'S': shades = optarg; break;
        case 'v': o.volume = optarg; break;
        case 'b': o.backend = optarg; break;
        case 'c': o.compositor = optarg; break;
        case 'C': o.csv = optarg; break;
        case 'M': o.md = optarg; break;
        case 'n': {
            long v = strtol(optarg, &end, 10);
            if (*end || end == optarg || v < 1 || v > 1000) {
                fprintf(stderr, "pvr-bench paper: --frames must be 1..1000, got '%s'\n", optarg);
                return 2;
            }
            o.frames = (int)v;
            break;
        }
        case 'T': {
            double v = strtod(optarg, &end);
            if (*end || end == optarg || !(v > 0) || v > 86400) {
                fprintf(stderr, "pvr-bench paper: --timeout must be in (0, 86400] seconds, got '%s'\n", optarg);
                return 2;
            }
            o.timeout_s = v;
            break;
        }
        case 'h': bp_usage(stdout); return 0;
        case 'V': printf("pvr-bench %s\n", PVR_VERSION); return 0;
        default: bp_usage(stderr); return 2;
        }
    }
    if (optind < argc) {
        fprintf(stderr, "pvr-bench paper: unexpected argument '%s'\n", argv[optind]);
        return 2;
    }
    if (bp_parse_ints(procs, o.procs, &o.nprocs, 1, 1024, "--procs")) return 2;
    {
        char buf[512], *tok, *save = NULL;
        snprintf(buf, sizeof buf, "%s", sizes);
        for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
            int w, h, n = 0;
            if (sscanf(tok, "%dx%d%n", &w, &h, &n) != 2 || tok[n] || w < 1 || h < 1 || w > 16384 || h > 16384 ||
                o.nsize == BP_MAX) {
                fprintf(stderr, "pvr-bench paper: --sizes: '%s' is not WxH with 1 <= W, H <= 16384\n", tok);
                return 2;
            }
            o.w[o.nsize] = w;
            o.h[o.nsize++] = h;
        }
        if (o.nsize == 0) {
            fprintf(stderr, "pvr-bench paper: --sizes: empty list\n");
            return 2;
        }
    }
    snprintf(o.tfbuf, sizeof o.tfbuf, "%s", tfs);
    snprintf(o.shbuf, sizeof o.shbuf, "%s", shades);
    if (bp_parse_words(o.tfbuf, o.tf, &o.ntf, NULL, "--tfs") ||
        bp_parse_words(o.shbuf, o.shade, &o.nshade, shadings, "--shadings"))
        return 2;
    if (bp_index(backends, 2, o.backend) < 0) {
        fprintf(stderr, "pvr-bench paper: --backend: '%s' is not shm or zmq (pvr-run launches those)\n", o.backend);
        return 2;
    }
    if (!pvr_transport_available(o.backend)) {
        fprintf(stderr, "pvr-bench paper: the %s backend is not built in\n", o.backend);
        return 1;
    }
    if (bench_self_dir(dir, sizeof dir) != 0) {
        fprintf(stderr, "pvr-bench paper: cannot resolve /proc/self/exe\n");
        return 1;
    }
    snprintf(runner, sizeof runner, "%s/pvr-run", dir);
    snprintf(render, sizeof render, "%s/pvr-render", dir);
    if (access(runner, X_OK) != 0 || access(render, X_OK) != 0) {
        fprintf(stderr, "pvr-bench paper: needs %s and %s beside pvr-bench\n", runner, render);
        return 1;
    }
    if (!mkdtemp(tmpdir)) {
        fprintf(stderr, "pvr-bench paper: mkdtemp: %s\n", strerror(errno));
        return 1;
    }
    snprintf(outpng, sizeof outpng, "%s/frame.png", tmpdir);
    total = o.nsize * o.ntf * o.nshade * o.nprocs;
    if (!(res = calloc((size_t)total, sizeof *res))) {
        fprintf(stderr, "pvr-bench paper: out of memory\n");
        goto out;
    }
    if (o.csv && !(csv = bench_csv_open(o.csv, BP_CSV_HEADER))) {
        fprintf(stderr, "pvr-bench paper: --csv %s: %s\n", o.csv, strerror(errno));
        goto out;
    }
    if (o.md && !(md = fopen(o.md, "w"))) {
        fprintf(stderr, "pvr-bench paper: --md %s: %s\n", o.md, strerror(errno));
        goto out;
    }

    load0 = bp_loadavg();
    /* the runs: index ((size * ntf + tf) * nshade + shade) * nprocs + p */
    for (int si = 0; si < o.nsize; si++)
        for (int ti = 0; ti < o.ntf; ti++)
            for (int hi = 0; hi < o.nshade; hi++)
                for (int pi = 0; pi < o.nprocs; pi++) {
                    bp_res *r = &res[((si * o.ntf + ti) * o.nshade + hi) * o.nprocs + pi];
                    char why[256] = "";
                    if (bp_run(&o, runner, render, outpng, o.w[si], o.h[si], o.tf[ti], o.shade[hi], o.procs[pi], r,
                               why, sizeof why)) {
                        failures++;
                        fprintf(stderr, "pvr-bench paper: FAILED: %dx%d %s %s p=%d: %s\n", o.w[si], o.h[si],
                                o.tf[ti], o.shade[hi], o.procs[pi], why);
                    }
                    unlink(outpng);
                    if (csv)
                        fprintf(csv, "%s,%d,%d,%s,%s,%d,%s,%s,%d,%.6f,%.6f,%.6f,%.6f,%.6f,%.0f,%.0f,%.0f,%s,%.0f\n",
                                o.volume, o.w[si], o.h[si], o.tf[ti], o.shade[hi], o.procs[pi], o.backend,
                                o.compositor, o.frames, r->ph[0], r->ph[1], r->ph[2], r->ph[3],
                                r->ph[0] + r->ph[1] + r->ph[2] + r->ph[3], r->bytes_max, r->bytes_total, r->samples,
                                r->ok ? "ok" : "FAILED", r->in_place);
                }

    load1 = bp_loadavg();
    printf("\nload average (1 min) before / after the runs: %.1f / %.1f on %ld cores\n", load0, load1,
           sysconf(_SC_NPROCESSORS_ONLN));
    if (md) {
        fprintf(md,
                "# The paper's Tables 2 and 3 on this machine\n\n"
                "Generated by `pvr-bench paper` (%s, %s, %s over %s, one thread per rank, %d frames per run; "
                "seconds per frame, medians over the frames, each phase the maximum over ranks).\n\n"
                "**Caveat.** %s The paper ran one rank per node, so its columns show speed-up; ours show how the "
                "work of the busiest rank and the compositing traffic scale with p.\n\n",
                o.volume, o.compositor, "pvr-render", o.backend, o.frames, BP_CAVEAT);
        fprintf(md,
                "Load average (1 min) before / after the runs: %.1f / %.1f on %ld cores%s\n\n", load0, load1,
                sysconf(_SC_NPROCESSORS_ONLN),
                load0 > 4 || load1 > 4 ? " - other work shared the machine, so the times are inflated and noisy; "
                                         "rerun on a quiet machine for cleaner columns." : ".");
    }
    printf("\n%s\n", BP_CAVEAT);
    for (int si = 0; si < o.nsize; si++)
        for (int ti = 0; ti < o.ntf; ti++) {
            for (int hi = 0; hi < o.nshade; hi++) {
                const bp_res *row = &res[((si * o.ntf + ti) * o.nshade + hi) * o.nprocs];
                printf("\n%s into %dx%d, %s TF, %s shading, %s over %s (seconds per frame)\n  %-20s", o.volume,
                       o.w[si], o.h[si], o.tf[ti], o.shade[hi], o.compositor, o.backend, "phase \\ p");
                for (int i = 0; i < o.nprocs; i++) printf(" %10d", o.procs[i]);
                printf("\n");
                if (md) {
                    fprintf(md, "## %dx%d, %s TF, %s shading\n\n", o.w[si], o.h[si], o.tf[ti], o.shade[hi]);
                    bp_md_head(&o, md, "phase");
                }
                bp_print_table(&o, row, md);
                if (md && strcmp(o.tf[ti], "opaque") == 0 && strcmp(o.shade[hi], "phong") == 0) {
                    int is256 = o.w[si] == 256 && o.h[si] == 256, is512 = o.w[si] == 512 && o.h[si] == 512;
                    if (is256 || is512) {
                        bp_md_paper_row(&o, md, "paper Table 2: render", is256 ? bp_t2_256_render : bp_t2_512_render);
                        bp_md_paper_row(&o, md, "paper Table 2: composite", is256 ? bp_t2_256_comp : bp_t2_512_comp);
                    }
                }
                if (md && strcmp(o.tf[ti], "transparent") == 0 && o.w[si] == 512 && o.h[si] == 512) {
                    if (strcmp(o.shade[hi], "phong") == 0)
                        bp_md_paper_row(&o, md, "paper Table 3: Phong", bp_t3_phong);
                    if (strcmp(o.shade[hi], "gouraud") == 0)
                        bp_md_paper_row(&o, md, "paper Table 3: Gouraud", bp_t3_gouraud);
                }
                if (md) fprintf(md, "\n");
            }
            {
                int ip = bp_index(o.shade, o.nshade, "phong"), ig = bp_index(o.shade, o.nshade, "gouraud");
                if (ip >= 0 && ig >= 0) {
                    const bp_res *rp = &res[((si * o.ntf + ti) * o.nshade + ip) * o.nprocs];
                    const bp_res *rg = &res[((si * o.ntf + ti) * o.nshade + ig) * o.nprocs];
                    int t3 = md && strcmp(o.tf[ti], "transparent") == 0 && o.w[si] == 512 && o.h[si] == 512;
                    printf("\n%dx%d, %s TF: Phong / Gouraud (render time; total time)\n  %-20s", o.w[si], o.h[si],
                           o.tf[ti], "ratio \\ p");
                    for (int i = 0; i < o.nprocs; i++) printf(" %10d", o.procs[i]);
                    printf("\n  %-20s", "render");
                    if (md) {
                        fprintf(md, "## %dx%d, %s TF: Phong / Gouraud\n\n", o.w[si], o.h[si], o.tf[ti]);
                        bp_md_head(&o, md, "ratio");
                        fprintf(md, "| render |");
                    }
                    for (int i = 0; i < o.nprocs; i++) {
                        char cell[32] = "-";
                        if (rp[i].ok && rg[i].ok && rg[i].ph[1] > 0)
                            snprintf(cell, sizeof cell, "%.2f", rp[i].ph[1] / rg[i].ph[1]);
                        printf(" %10s", cell);
                        if (md) fprintf(md, " %s |", cell);
                    }
                    printf("\n  %-20s", "total");
                    if (md) fprintf(md, "\n| total |");
                    for (int i = 0; i < o.nprocs; i++) {
                        char cell[32] = "-";
                        double tp = rp[i].ph[0] + rp[i].ph[1] + rp[i].ph[2] + rp[i].ph[3];
                        double tg = rg[i].ph[0] + rg[i].ph[1] + rg[i].ph[2] + rg[i].ph[3];
                        if (rp[i].ok && rg[i].ok && tg > 0) snprintf(cell, sizeof cell, "%.2f", tp / tg);
                        printf(" %10s", cell);
                        if (md) fprintf(md, " %s |", cell);
                    }
                    printf("\n");
                    if (md) fprintf(md, "\n");
                    if (t3) {
                        double ratio[7];
                        for (int k = 0; k < 7; k++) ratio[k] = bp_t3_phong[k] / bp_t3_gouraud[k];
                        bp_md_paper_row(&o, md, "paper Table 3: Phong / Gouraud", ratio);
                    }
                    if (md) fprintf(md, "\n");
                }
            }
        }
    if (md) {
        fprintf(md,
                "Paper rows: Table 2 (128^3, render and composite, compared with our opaque phong runs) and "
                "Table 3 (transparent, 512x512, Phong and Gouraud, compared with our render row), seconds, for "
                "p = 2, 4, 8, 16, 32, 64, 128; a dash where this run has no such p or the paper no such row.\n");
        if (fclose(md) != 0) {
            fprintf(stderr, "pvr-bench paper: --md %s: write failed\n", o.md);
            failures++;
        } else {
            printf("\nmarkdown: %s\n", o.md);
        }
        md = NULL;
    }
    if (failures) printf("\nFAILED: %d of %d runs\n", failures, total);
    rc = failures ? 1 : 0;
out:
    if (md) fclose(md);
    if (csv && fclose(csv) != 0) {
        fprintf(stderr, "pvr-bench paper: --csv %s: write failed\n", o.csv);
        rc = 1;
    } else if (csv && rc == 0) {
        printf("csv: %s\n", o.csv);
    }
    free(res);
    rmdir(tmpdir);
    return rc;
}
