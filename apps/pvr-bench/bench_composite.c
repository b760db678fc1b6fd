/*
 * bench_composite.c - `pvr-bench composite`: every compositing strategy on
 * every backend over a sweep of process counts, image sizes and fractions of
 * empty pixels, each frame checked against a one-process composite.
 *
 * One command launches its own ranks. For every (backend, p) the parent
 * re-executes itself (/proc/self/exe) as ONE job that runs every
 * (size, empty, strategy, mode) configuration, so a job start (mpirun takes
 * a second or more) is paid 12 times, not 600:
 *   mpi:      mpirun --oversubscribe -np P SELF composite --worker --backend mpi ...
 *   shm, zmq: DIR/pvr-run -n P -t NAME -- SELF composite --worker --backend NAME ...
 * (DIR = the directory of pvr-bench, where pvr-run is built). Rank 0 of the
 * job prints one "row,..." line per configuration; the parent collects them,
 * prints a table, writes CSV and (--plot DIR) draws PNGs with
 * scripts/plot.py.
 *
 * Input of rank r (deterministic, so rank 0 can rebuild every rank's image):
 * premultiplied float RGBA with alpha in [0.4, 0.6]; "X% empty" means each
 * row holds one contiguous run of round(W (100 - X) / 100) non-empty pixels,
 * starting at a column that varies with the row and is shifted by a
 * different amount on each rank; the active rectangle is the bounding box of
 * the non-empty pixels. The visibility order comes from a k-d decomposition
 * of a 65^3 volume over p ranks and an orbit camera, as in a real frame.
 *
 * A frame: the input is restored (untimed), barrier, pvr_composite,
 * pvr_gather_image to rank 0. Each rank times composite and composite +
 * gather; per frame the time is the maximum over ranks (the arrays go to
 * rank 0 with pvr_gatherv after the timed frames); a row reports the median
 * of --frames frames (20) after --warmup warm-ups (3). The full default
 * sweep holds ~600 configurations, some of them 0.5 s a frame on 2 cores,
 * so --budget (1 s) ends a configuration early once its timed frames took
 * that long and at least BC_MIN_FRAMES ran (rank 0 decides and broadcasts,
 * untimed); the row says how many frames it has. The modes of one strategy
 * (sparse, dense) are interleaved frame by frame, in alternating order, so a
 * drifting machine load hits both alike. Rank 0 compares every frame's
 * result (warm-ups too, untimed) with the serial reference (rank 0
 * composites all p inputs front to back with pvr_image_over) and the row
 * says FAIL when the largest difference exceeds 1e-5; the job then exits 1
 * and the parent reports it loudly. --perturb checks the check.
 *
 * bound_ms, the memory-bandwidth bound. Model: every blend of a pixel that
 * arrives from a peer into a local accumulator reads the incoming pixel
 * (16 B), reads the accumulator (16 B) and writes it back (16 B): 48 B; the
 * data need not be touched by its sender (on one node a receiver could read
 * it in place). The gather makes rank 0 read every final pixel once from
 * where the composite left it and write it into the output image: 32 B.
 * Per rank, counting only non-empty pixels (Nin per input image, Nout in
 * the final image; the max rank is rank 0, which also gathers):
 *   serial        rank 0 blends p - 1 images:       48 Nin (p - 1)
 *   direct-send   p - 1 strips of N / p each:        48 Nin (p - 1) / p
 *   binary-swap   log2 q halvings (q = the largest power of two <= p), the
 *                 rank keeps half and blends the half it receives:
 *                                                    48 Nin (1 - 1/q)
 *                 plus one whole image folded in first when p != q: 48 Nin
 *   every one     + 32 Nout for the gather.
 * E.g. binary-swap at p = 2, 0% empty: N * 16 * (3/2 + 2) bytes. The bound
 * is those bytes over the memcpy bandwidth counted the same way (a memcpy of
 * n bytes reads n and writes n: 2n / t), measured by the parent process on
 * a buffer of one image's size before the jobs start (alone on the machine,
 * so no rank's polling disturbs it). It ignores the network, the transport's
 * own copies, latency and load imbalance: a floor, not a forecast.
 *
 * Modes: "sparse" lets the compositor send run-length pieces (job flags 0),
 * "dense" sets PVR_COMPOSITE_DENSE, "copy" sets PVR_COMPOSITE_COPY (all in
 * bc_mode_flags, the one place that maps a mode to flags). On shm each
 * rank's input image is a shared one (pvr_image_create_shared), so "sparse"
 * and "dense" let peers read dense pieces in place and "copy" sends them
 * through the transport rings as every other backend does. --modes auto
 * (the default) runs sparse everywhere and dense (and copy on shm) as well
 * on 0%-empty images, where they are compared (the sparse path should cost
 * no more than the dense one there). The bound is the same for every mode:
 * it already assumes a receiver reads its input in place.
 */
#define _DEFAULT_SOURCE
#include <errno.h>
#include <math.h>
#include <getopt.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include "bench_util.h"
#include "pvr/pvr.h"

#ifndef PVR_VERSION
#define PVR_VERSION "unknown"
#endif
#ifndef PVR_SOURCE_DIR
#define PVR_SOURCE_DIR "."
#endif

#define BC_DEFAULT_PROCS "2,4,8,16"
#define BC_DEFAULT_STRATEGIES "serial,direct-send,binary-swap,radix-k"
#define BC_DEFAULT_SIZES "256x256,512x512,1024x1024,1280x1024"
#define BC_DEFAULT_EMPTY "0,50,75,90"
#define BC_CSV_HEADER                                                                                      \
    "strategy,backend,p,width,height,empty_pct,mode,frames,composite_ms,composite_phase_ms,bytes_sent_max_rank," \
    "bytes_sent_total,sparse_pieces,bound_ms,memcpy_GBps,nonempty_in,nonempty_out,max_abs_err,check,"    \
    "bytes_in_place_max_rank,wire,rms_err"
#define BC_TOL 1e-5
#define BC_MIN_FRAMES 5
#define BC_MAX_LIST 64
#define BC_MAX_DIM 16384
#define BC_MAX_PIXELS ((size_t)64 << 20)

typedef struct bc_opts {
    const char *strategies, *backends, *procs, *sizes, *empty, *modes, *csv, *plot, *peer, *wire;
    int frames, warmup;
    double budget_s, timeout_s;
    int worker, perturb;
    const char *backend;
} bc_opts;

typedef struct bc_lists {
    const char *strat[BC_MAX_LIST];
    int nstrat;
    int w[BC_MAX_LIST], h[BC_MAX_LIST];
    int nsize;
    int empty[BC_MAX_LIST];
    int nempty;
    int procs[BC_MAX_LIST];
    int nprocs;
    int auto_modes;       /* sparse, plus dense and copy at 0% empty */
    int mode_on[3];       /* [0] sparse, [1] dense, [2] copy (when not auto) */
    int wire_on[3];       /* [0] f32, [1] f16, [2] u8 */
    char strat_buf[512];
} bc_lists;

static const char *const bc_mode_names[3] = {"sparse", "dense", "copy"};
static const char *const bc_wire_names[3] = {"f32", "f16", "u8"};
/* What a wire format may cost against float32, per value: (log2 p + 2)
 * roundings at most (the stages, a fold, the gather) of at most half a
 * step each (f16: 2^-12 below 1, u8: 1/510), with room; f32 is the usual
 * 1e-5. */
static const double bc_wire_tol[3] = {BC_TOL, 4e-3, 3e-2};

/* A configuration's mode index m is mode + 3 * wire. The one place that
 * maps it to pvr_composite_job flags. "copy" is "sparse" without reading
 * pixels in place (shm): every piece through the transport, the path of
 * the other backends. */
static unsigned bc_mode_flags(int m)
{
    int mode = m % 3, wire = m / 3;
    return (mode == 1 ? PVR_COMPOSITE_DENSE : mode == 2 ? PVR_COMPOSITE_COPY : 0u) |
           (wire == 1 ? PVR_COMPOSITE_WIRE_F16 : wire == 2 ? PVR_COMPOSITE_WIRE_U8 : 0u);
}

static void bc_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench composite [--strategies LIST] [--backends LIST] [--procs LIST]\n"
            "                           [--sizes WxH,...] [--empty PCT,...] [--modes LIST]\n"
            "                           [--frames N] [--warmup N] [--budget SECONDS]\n"
            "                           [--csv FILE] [--plot DIR] [--timeout SECONDS]\n"
            "                           [--peer icet] [--wire f32,f16,u8]\n\n"
            "Times every compositing strategy (composite + gather to rank 0, the max over\n"
            "ranks, median of N frames after warm-ups) on ranks it launches itself per\n"
            "backend and process count (mpirun for mpi, pvr-run for shm and zmq; one job per\n"
            "(backend, p) runs every configuration), checks every result against a\n"
            "one-process composite (FAIL when off by more than 1e-5), and compares each time\n"
            "with a memory-bandwidth bound (bytes the busiest rank must touch over a memcpy\n"
            "bandwidth measured in the same run).\n\n"
            "options:\n"
            "  --strategies LIST  serial,direct-send,binary-swap,radix-k (default: all);\n"
            "                     radix-k:K aims at groups of K, radix-k:AxB.. gives them\n"
            "  --backends LIST    shm,zmq,mpi (default: all built in)\n"
            "  --procs LIST       process counts (default %s)\n"
            "  --sizes LIST       image sizes WxH (default %s)\n"
            "  --empty LIST       percent of empty pixels per row, 0..100 (default %s)\n"
            "  --modes LIST       sparse,dense,copy, or auto (default: sparse everywhere,\n"
            "                     dense, and on shm copy, too on 0%%-empty images); copy\n"
            "                     sends shm pieces through the rings instead of in place\n"
            "  --frames N         timed frames per configuration (default 20)\n"
            "  --warmup N         untimed frames before them (default 3)\n"
            "  --budget S         stop a configuration early, after at least %d timed frames,\n"
            "                     once its timed frames took S seconds (default 1; 0 = always\n"
            "                     all N); the CSV's frames column says how many ran\n"
            "  --csv FILE         write the rows to FILE with the header\n"
            "                     %s\n"
            "  --plot DIR         draw PNGs into DIR with scripts/plot.py (needs python3 with\n"
            "                     matplotlib; the CSV goes to DIR/composite.csv without --csv)\n"
            "  --timeout S        bound on each launched job in seconds (default 3600)\n"
            "  --wire LIST        pixel formats on the wire, f32,f16,u8 (default f32): each\n"
            "                     a configuration of its own (interleaved frame by frame\n"
            "                     with the modes), blended in float; max_abs_err and rms_err\n"
            "                     against the float32 serial composite, checked against\n"
            "                     1e-5 (f32), 4e-3 (f16), 3e-2 (u8)\n"
            "  --peer icet        after each mpi job, the same configurations through IceT's\n"
            "                     icetCompositeImage (every single-image strategy, ordered\n"
            "                     float RGBA blend), rows named icet-NAME; needs the peer\n"
            "                     program that make bench-peers-icet builds (BUILD/peers/\n"
            "                     icet_peer, or PVR_ICET_PEER)\n"
            "  --perturb          test the check: change one input pixel after the reference\n"
            "                     is made, so every non-empty configuration must FAIL\n"
            "  -h, --help         this text\n"
            "  -V, --version      the version\n\n"
            "examples:\n"
            "  pvr-bench composite --csv composite.csv --plot plots\n"
            "  pvr-bench composite --backends shm --procs 2,4 --sizes 512x512 --empty 0,90\n"
            "  pvr-bench composite --strategies binary-swap --modes sparse,dense --frames 50\n",
            BC_DEFAULT_PROCS, BC_DEFAULT_SIZES, BC_DEFAULT_EMPTY, BC_MIN_FRAMES, BC_CSV_HEADER);
}

/* ---------------------------------------------------------------- parsing */

static int bc_parse_int(const char *s, long lo, long hi, int *out)
{
    char *end;
    long v;
    errno = 0;
    v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi) return -1;
    *out = (int)v;
    return 0;
}

static int bc_parse_lists(const bc_opts *o, bc_lists *L)
{
    char buf[1024], *tok, *save = NULL;
    memset(L, 0, sizeof *L);
    /* strategies */
    if (o->strategies) {
        snprintf(L->strat_buf, sizeof L->strat_buf, "%s", o->strategies);
        for (tok = strtok_r(L->strat_buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
            if (!pvr_compositor_available(tok)) {
                fprintf(stderr, "pvr-bench composite: --strategies: unknown strategy '%s' (have", tok);
                for (const char *const *n = pvr_compositor_names(); *n; n++) fprintf(stderr, " %s", *n);
                fprintf(stderr, ")\n");
                return -1;
            }
            if (L->nstrat == BC_MAX_LIST) goto toolong;
            L->strat[L->nstrat++] = tok;
        }
    } else {
        for (const char *const *n = pvr_compositor_names(); *n && L->nstrat < BC_MAX_LIST; n++)
            L->strat[L->nstrat++] = *n;
    }
    if (L->nstrat == 0) {
        fprintf(stderr, "pvr-bench composite: --strategies: empty list\n");
        return -1;
    }
    /* sizes */
    snprintf(buf, sizeof buf, "%s", o->sizes);
    save = NULL;
    for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        int w, h, n = 0;
        if (sscanf(tok, "%dx%d%n", &w, &h, &n) != 2 || tok[n] || w < 1 || h < 1 || w > BC_MAX_DIM ||
            h > BC_MAX_DIM || (size_t)w * (size_t)h > BC_MAX_PIXELS) {
            fprintf(stderr, "pvr-bench composite: --sizes: '%s' is not WxH with 1 <= W, H <= %d and W*H <= %zu\n",
                    tok, BC_MAX_DIM, BC_MAX_PIXELS);
            return -1;
        }
        if (L->nsize == BC_MAX_LIST) goto toolong;
        L->w[L->nsize] = w;
        L->h[L->nsize++] = h;
    }
    /* empty percentages */
    snprintf(buf, sizeof buf, "%s", o->empty);
    save = NULL;
    for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        int v;
        if (bc_parse_int(tok, 0, 100, &v)) {
            fprintf(stderr, "pvr-bench composite: --empty: '%s' is not a percentage 0..100\n", tok);
            return -1;
        }
        if (L->nempty == BC_MAX_LIST) goto toolong;
        L->empty[L->nempty++] = v;
    }
    /* process counts */
    snprintf(buf, sizeof buf, "%s", o->procs);
    save = NULL;
    for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        int v;
        if (bc_parse_int(tok, 1, 1024, &v)) {
            fprintf(stderr, "pvr-bench composite: --procs: '%s' is not a process count 1..1024\n", tok);
            return -1;
        }
        if (L->nprocs == BC_MAX_LIST) goto toolong;
        L->procs[L->nprocs++] = v;
    }
    /* modes */
    if (strcmp(o->modes, "auto") == 0) {
        L->auto_modes = 1;
    } else {
        snprintf(buf, sizeof buf, "%s", o->modes);
        save = NULL;
        for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
            if (strcmp(tok, "sparse") == 0) L->mode_on[0] = 1;
            else if (strcmp(tok, "dense") == 0) L->mode_on[1] = 1;
            else if (strcmp(tok, "copy") == 0) L->mode_on[2] = 1;
            else {
                fprintf(stderr, "pvr-bench composite: --modes: '%s' is not sparse, dense, copy or auto\n", tok);
                return -1;
            }
        }
        if (!L->mode_on[0] && !L->mode_on[1] && !L->mode_on[2]) {
            fprintf(stderr, "pvr-bench composite: --modes: empty list\n");
            return -1;
        }
    }
    snprintf(buf, sizeof buf, "%s", o->wire ? o->wire : "f32");
    save = NULL;
    for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        int k;
        for (k = 0; k < 3 && strcmp(tok, bc_wire_names[k]); k++) continue;
        if (k == 3) {
            fprintf(stderr, "pvr-bench composite: --wire: '%s' is not f32, f16 or u8\n", tok);
            return -1;
        }
        L->wire_on[k] = 1;
    }
    if (L->nsize == 0 || L->nempty == 0 || L->nprocs == 0) {
        fprintf(stderr, "pvr-bench composite: --sizes, --empty and --procs need at least one value each\n");
        return -1;
    }
    return 0;
toolong:
    fprintf(stderr, "pvr-bench composite: a list holds more than %d values\n", BC_MAX_LIST);
    return -1;
}

static int bc_mode_used(const bc_lists *L, int empty, int mode)
{
    if (L->auto_modes) return mode == 0 || empty == 0;
    return L->mode_on[mode];
}

/* ---------------------------------------------------------------- inputs */

static unsigned long long bc_lcg(unsigned long long *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return *s >> 33;
}

static int bc_run_len(int w, int empty) { return (int)(((long long)w * (100 - empty) + 50) / 100); }

/*
 * Rank r's input for a w x h image, `empty` percent empty per row. Row y's
 * run starts at ((97 y + 13) + r * shift) mod (room + 1), room = w - len:
 * it moves from row to row and every rank's run sits elsewhere.
 */
static void bc_make_input(pvr_image *img, int r, int p, int empty)
{
    int w = pvr_image_width(img), h = pvr_image_height(img), len = bc_run_len(w, empty), room = w - len, x, y;
    long long shift = room / (p + 1) + 7;
    unsigned long long s = 0x9e3779b97f4a7c15ULL ^ ((unsigned long long)r * 7919ULL + (unsigned long long)w * 131ULL +
                                                    (unsigned long long)h * 17ULL + (unsigned long long)empty);
    float *px = pvr_image_pixels(img);
    pvr_rect bb = {0, 0, 0, 0};
    pvr_image_clear(img);
    if (len <= 0) return;
    for (y = 0; y < h; y++) {
        int x0 = (int)(((long long)y * 97 + 13 + (long long)r * shift) % (room + 1));
        pvr_rect row;
        for (x = x0; x < x0 + len; x++) {
            float *q = px + 4 * ((size_t)y * (size_t)w + (size_t)x);
            float a = 0.4f + 0.2f * (float)(bc_lcg(&s) % 1001) / 1000.0f;
            q[0] = a * (float)(bc_lcg(&s) % 1001) / 1000.0f;
            q[1] = a * (float)(bc_lcg(&s) % 1001) / 1000.0f;
            q[2] = a * (float)(bc_lcg(&s) % 1001) / 1000.0f;
            q[3] = a;
        }
        row.x0 = x0; row.x1 = x0 + len; row.y0 = y; row.y1 = y + 1;
        bb = pvr_rect_union(bb, row);
    }
    pvr_image_set_active(img, bb);
}

static void bc_copy_image(pvr_image *dst, const pvr_image *src)
{
    memcpy(pvr_image_pixels(dst), pvr_image_cpixels(src),
           (size_t)pvr_image_width(src) * (size_t)pvr_image_height(src) * 4 * sizeof(float));
    pvr_image_set_active(dst, pvr_image_active(src));
}

static unsigned long long bc_count_nonempty(const pvr_image *img)
{
    size_t n = (size_t)pvr_image_width(img) * (size_t)pvr_image_height(img), i;
    const float *px = pvr_image_cpixels(img);
    unsigned long long c = 0;
    for (i = 0; i < n; i++)
        if (px[4 * i] != 0 || px[4 * i + 1] != 0 || px[4 * i + 2] != 0 || px[4 * i + 3] != 0) c++;
    return c;
}

/* --perturb (a test of the check itself): the front-most rank changes the
 * red channel of its first non-empty pixel by 0.05 after the reference was
 * made; nothing lies in front of it, so the final image differs by 0.05 and
 * every check of a non-empty image must FAIL. */
static void bc_perturb(pvr_image *img)
{
    size_t n = (size_t)pvr_image_width(img) * (size_t)pvr_image_height(img), i;
    float *px = pvr_image_pixels(img);
    for (i = 0; i < n; i++)
        if (px[4 * i + 3] > 0) {
            px[4 * i] += px[4 * i] + 0.05f <= px[4 * i + 3] ? 0.05f : -0.05f;
            return;
        }
}

/* ---------------------------------------------------------------- worker */

typedef struct bc_worker {
    pvr_transport *t;
    const char *name;
    int rank, p;
    pvr_decomp *d;
} bc_worker;

static int bc_tfail(const bc_worker *w, const char *what, pvr_status s, const pvr_err *e)
{
    fprintf(stderr, "pvr-bench composite[%s rank %d]: %s: %s%s%s\n", w->name, w->rank, what, pvr_strerror(s),
            e && e->msg[0] ? ": " : "", e && e->msg[0] ? e->msg : "");
    return 1;
}

/* Gathers n doubles of every rank to rank 0 (all: p * n, rank order). */
static int bc_gather_doubles(const bc_worker *w, const double *mine, size_t n, double *all)
{
    void *buf = NULL;
    size_t *lens = NULL;
    pvr_status s;
    int q;
    if (w->rank == 0 && !(lens = calloc((size_t)w->p, sizeof *lens))) return bc_tfail(w, "gather", PVR_ENOMEM, NULL);
    s = pvr_gatherv(w->t, 0, mine, n * sizeof(double), w->rank == 0 ? &buf : NULL, lens);
    if (s) {
        free(lens);
        return bc_tfail(w, "gather of the timings", s, NULL);
    }
    if (w->rank == 0) {
        for (q = 0; q < w->p; q++)
            if (lens[q] != n * sizeof(double)) {
                fprintf(stderr, "pvr-bench composite: rank %d sent %zu timing bytes, expected %zu\n", q, lens[q],
                        n * sizeof(double));
                free(buf);
                free(lens);
                return 1;
            }
        memcpy(all, buf, (size_t)w->p * n * sizeof(double));
    }
    free(buf);
    free(lens);
    return 0;
}

/* Per-rank record of one (strategy, mode): frames composite times, frames
 * frame times, then 4 counters (bytes sent composite + gather, of which
 * sparse pieces, composite bytes, bytes read in place). */
#define BC_NCOUNT 4

/* Runs every mode of one strategy on one input; rank 0 prints the rows. */
static int bc_run_strategy(bc_worker *w, const bc_opts *o, const char *strat, const int *modes, int nmodes,
                           const pvr_composite_job *base, pvr_image *img, const pvr_image *orig, pvr_image *out,
                           const pvr_image *ref, int empty, unsigned long long nin, unsigned long long nout,
                           int *fails)
{
    const size_t nf = (size_t)o->frames, per = 2 * nf + BC_NCOUNT;
    double *mine = calloc((size_t)nmodes * per, sizeof *mine), *all = NULL, maxerr[9] = {0}, rmserr[9] = {0};
    int width = pvr_image_width(img), height = pvr_image_height(img), f, k, rc = 1, nrun = o->frames;
    double tstart = 0;
    pvr_err e = {{0}};
    pvr_status s;
    if (!mine) return bc_tfail(w, "timing arrays", PVR_ENOMEM, NULL);
    if (w->rank == 0 && !(all = malloc((size_t)w->p * (size_t)nmodes * per * sizeof *all))) {
        free(mine);
        return bc_tfail(w, "timing arrays", PVR_ENOMEM, NULL);
    }
    for (f = -o->warmup; f < nrun; f++) {
        if (f == 0) tstart = bench_now();
        for (k = 0; k < nmodes; k++) {
            int m = (f & 1) ? nmodes - 1 - k : k; /* alternate which mode goes first */
            pvr_composite_job job = *base;
            pvr_composite_stats cst, gst;
            pvr_rect piece;
            double t0, t1, t2, *rec = mine + (size_t)m * per;
            job.flags = bc_mode_flags(modes[m]);
            memset(&cst, 0, sizeof cst);
            memset(&gst, 0, sizeof gst);
            bc_copy_image(img, orig);
            if (out) pvr_image_clear(out);
            if ((s = pvr_barrier(w->t))) { bc_tfail(w, "barrier", s, NULL); goto done; }
            t0 = bench_now();
            if ((s = pvr_composite(strat, &job, img, &piece, &cst, &e))) { bc_tfail(w, strat, s, &e); goto done; }
            t1 = bench_now();
            if ((s = pvr_gather_image_job(&job, img, piece, out, &gst, &e))) {
                bc_tfail(w, "gather", s, &e);
                goto done;
            }
            t2 = bench_now();
            if (f >= 0) {
                rec[f] = (t1 - t0) * 1e3;
                rec[nf + (size_t)f] = (t2 - t0) * 1e3;
            }
            /* counters of the last frame run */
            rec[2 * nf] = (double)(cst.bytes_sent + gst.bytes_sent);
            rec[2 * nf + 1] = (double)(cst.sparse_pieces + gst.sparse_pieces);
            rec[2 * nf + 2] = (double)cst.bytes_sent;
            rec[2 * nf + 3] = (double)(cst.bytes_in_place + gst.bytes_in_place);
            if (w->rank == 0) { /* every frame, warm-ups too, untimed */
                double d = pvr_image_max_abs_diff(ref, out), ss = 0, rms;
                const float *a = pvr_image_cpixels(ref), *b = pvr_image_cpixels(out);
                size_t nv = (size_t)width * (size_t)height * 4, j;
                for (j = 0; j < nv; j++) ss += ((double)a[j] - (double)b[j]) * ((double)a[j] - (double)b[j]);
                rms = sqrt(ss / (double)nv);
                if (!(d <= maxerr[m])) maxerr[m] = d; /* NaN sticks */
                if (!(rms <= rmserr[m])) rmserr[m] = rms;
            }
        }
        /* --budget: stop after at least BC_MIN_FRAMES timed frames once the
         * timed frames took budget seconds; rank 0 decides for everyone */
        if (f >= 0 && o->budget_s > 0 && f + 1 < nrun) {
            int stop = 0;
            if (w->rank == 0) stop = f + 1 >= BC_MIN_FRAMES && bench_now() - tstart >= o->budget_s;
            if ((s = pvr_bcast(w->t, 0, &stop, sizeof stop))) { bc_tfail(w, "broadcast", s, NULL); goto done; }
            if (stop) nrun = f + 1;
        }
    }
    if (bc_gather_doubles(w, mine, (size_t)nmodes * per, all)) goto done;
    if (w->rank == 0) {
        double *mx = malloc(2 * nf * sizeof *mx);
        if (!mx) { bc_tfail(w, "timing arrays", PVR_ENOMEM, NULL); goto done; }
        for (k = 0; k < nmodes; k++) {
            double bmax = 0, btot = 0, sp = 0, ipmax = 0;
            int q, ok = maxerr[k] <= bc_wire_tol[modes[k] / 3];
            for (f = 0; f < 2 * o->frames; f++) {
                mx[f] = 0;
                for (q = 0; q < w->p; q++) {
                    double v = all[((size_t)q * (size_t)nmodes + (size_t)k) * per + (size_t)f];
                    if (v > mx[f]) mx[f] = v;
                }
            }
            /* frames nrun.. were not run: mx[0..nrun) composite, mx[nf..nf+nrun) frame */
            for (q = 0; q < w->p; q++) {
                const double *c = all + ((size_t)q * (size_t)nmodes + (size_t)k) * per + 2 * nf;
                if (c[0] > bmax) bmax = c[0];
                if (c[3] > ipmax) ipmax = c[3];
                btot += c[0];
                sp += c[1];
            }
            if (!ok) {
                (*fails)++;
                fprintf(stderr,
                        "pvr-bench composite: FAIL: %s %s p %d %dx%d %d%% empty %s: max abs difference %.3g from "
                        "the serial composite (tolerance %g)\n",
                        strat, w->name, w->p, width, height, empty, bc_mode_names[modes[k] % 3], maxerr[k],
                        bc_wire_tol[modes[k] / 3]);
            }
            /* row,strategy,backend,p,w,h,empty,mode,frames,frame_ms,composite_ms,bytes_max,bytes_total,sparse,
             * nin,nout,maxerr,check */
            printf("row,%s,%s,%d,%d,%d,%d,%s,%d,%.4f,%.4f,%.0f,%.0f,%.0f,%llu,%llu,%.3g,%s,%.0f,%s,%.3g\n", strat,
                   w->name, w->p, width, height, empty, bc_mode_names[modes[k] % 3], nrun,
                   bench_median(mx + nf, (size_t)nrun), bench_median(mx, (size_t)nrun), bmax, btot, sp, nin, nout,
                   maxerr[k], ok ? "pass" : "FAIL", ipmax, bc_wire_names[modes[k] / 3], rmserr[k]);
        }
        fflush(stdout);
        free(mx);
    }
    rc = 0;
done:
    free(mine);
    free(all);
    return rc;
}

static int bc_worker_main(const bc_opts *o, const bc_lists *L)
{
    bc_worker w;
    pvr_err e = {{0}};
    pvr_status s;
    int dims[3] = {65, 65, 65}, rc = 1, fails = 0, si, ei, k, i;
    int *order = NULL;
    pvr_scratch scratch;
    double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, lo[3] = {0, 0, 0}, hi[3] = {64, 64, 64};

    memset(&scratch, 0, sizeof scratch);
    memset(&w, 0, sizeof w);
    w.name = o->backend;
    if ((s = pvr_transport_open(o->backend, NULL, &w.t, &e))) {
        fprintf(stderr, "pvr-bench composite[%s]: open: %s: %s\n", o->backend, pvr_strerror(s), e.msg);
        return 1;
    }
    w.rank = pvr_transport_rank(w.t);
    w.p = pvr_transport_size(w.t);
    if (w.rank == 0 && getenv("PVR_JOB")) { /* pvr-run's job id: names the shm segments (tests look for them) */
        printf("job %s\n", getenv("PVR_JOB"));
        fflush(stdout);
    }
    if ((s = pvr_decomp_create(dims, w.p, &w.d, &e))) {
        bc_tfail(&w, "decomposition", s, &e);
        goto out;
    }
    if (!(order = malloc((size_t)w.p * sizeof *order))) {
        bc_tfail(&w, "order", PVR_ENOMEM, NULL);
        goto out;
    }
    for (si = 0; si < L->nsize; si++) {
        int width = L->w[si], height = L->h[si];
        pvr_camera cam;
        pvr_image *img = NULL, *orig = NULL, *ref = NULL, *out = NULL, *tmp = NULL;
        pvr_composite_job job;
        int bad = 0;
        if ((s = pvr_camera_orbit(&cam, lo, hi, 37, 23, 1, 30, 0, width, height))) {
            bc_tfail(&w, "camera", s, NULL);
            goto out;
        }
        pvr_decomp_order(w.d, &cam, sp, org, order);
        memset(&job, 0, sizeof job);
        job.t = w.t;
        job.decomp = w.d;
        job.cam = &cam;
        job.scratch = &scratch; /* buffers kept across frames, as pvr_ctx does */
        for (i = 0; i < 3; i++) { job.spacing[i] = sp[i]; job.origin[i] = org[i]; }
        /* the input image is a shared one where the transport can (shm), as
         * pvr_ctx makes it: peers then read its pixels in place */
        if ((pvr_transport_caps(w.t) & PVR_CAP_LOADSTORE) ? pvr_image_create_shared(w.t, width, height, &img)
                                                           : pvr_image_create(width, height, &img))
            bad = 1;
        if (pvr_image_create(width, height, &orig)) bad = 1;
        if (w.rank == 0 && (pvr_image_create(width, height, &ref) || pvr_image_create(width, height, &out) ||
                            pvr_image_create(width, height, &tmp)))
            bad = 1;
        if (bad) {
            fprintf(stderr, "pvr-bench composite[%s rank %d]: out of memory for %dx%d images\n", w.name, w.rank,
                    width, height);
            pvr_image_destroy(img); pvr_image_destroy(orig); pvr_image_destroy(ref);
            pvr_image_destroy(out); pvr_image_destroy(tmp);
            goto out;
        }
        for (ei = 0; ei < L->nempty && !bad; ei++) {
            int empty = L->empty[ei], modes[9], nmodes = 0, wi;
            unsigned long long nin = (unsigned long long)bc_run_len(width, empty) * (unsigned long long)height,
                               nout = 0;
            for (wi = 0; wi < 3; wi++)
                for (k = 0; k < 3; k++) /* auto: "copy" only where it differs from "sparse" */
                    if (L->wire_on[wi] && bc_mode_used(L, empty, k) &&
                        !(k == 2 && L->auto_modes && !(pvr_transport_caps(w.t) & PVR_CAP_LOADSTORE)))
                        modes[nmodes++] = k + 3 * wi;
            bc_make_input(orig, w.rank, w.p, empty);
            if (w.rank == 0) { /* the reference: every rank's input, front to back, in one process */
                bc_make_input(ref, order[w.p - 1], w.p, empty);
                for (i = w.p - 2; i >= 0; i--) {
                    bc_make_input(tmp, order[i], w.p, empty);
                    if ((s = pvr_image_over(ref, tmp))) {
                        bc_tfail(&w, "reference composite", s, NULL);
                        bad = 1;
                        break;
                    }
                }
                nout = bc_count_nonempty(ref);
            }
            if (o->perturb && w.rank == order[0]) bc_perturb(orig);
            for (k = 0; k < L->nstrat && !bad; k++)
                if (bc_run_strategy(&w, o, L->strat[k], modes, nmodes, &job, img, orig, out, ref, empty, nin, nout,
                                    &fails))
                    bad = 1;
        }
        pvr_image_destroy(img); pvr_image_destroy(orig); pvr_image_destroy(ref);
        pvr_image_destroy(out); pvr_image_destroy(tmp);
        if (bad) goto out;
        if (pvr_transport_window_len(w.t) && (s = pvr_transport_unexpose(w.t))) { /* collective, every size */
            bc_tfail(&w, "unexpose", s, NULL);
            goto out;
        }
    }
    if ((s = pvr_barrier(w.t))) {
        bc_tfail(&w, "final barrier", s, NULL);
        goto out;
    }
    rc = fails ? 1 : 0;
out:
    pvr_scratch_free(&scratch);
    free(order);
    pvr_decomp_destroy(w.d);
    pvr_transport_close(w.t);
    return rc;
}

/* ---------------------------------------------------------------- parent */

typedef struct bc_row {
    char strategy[24], backend[8], mode[8], check[8], wire[8];
    int p, w, h, empty, frames;
    double frame_ms, comp_ms, bytes_max, bytes_total, sparse, max_err, in_place_max, rms_err;
    unsigned long long nin, nout;
    double bound_ms, memcpy_gbps;
} bc_row;

typedef struct bc_collect {
    const char *job;
    bc_row *rows;
    size_t n, cap;
    int oom;
} bc_collect;

static void bc_on_line(const char *line, void *ctx)
{
    bc_collect *c = ctx;
    bc_row r;
    int got;
    memset(&r, 0, sizeof r);
    strcpy(r.wire, "f32");
    if (strncmp(line, "row,", 4) == 0 &&
        (got = sscanf(line + 4, "%23[^,],%7[^,],%d,%d,%d,%d,%7[^,],%d,%lf,%lf,%lf,%lf,%lf,%llu,%llu,%lf,%7[^,],%lf,%7[^,],%lf",
                      r.strategy, r.backend, &r.p, &r.w, &r.h, &r.empty, r.mode, &r.frames, &r.frame_ms, &r.comp_ms,
                      &r.bytes_max, &r.bytes_total, &r.sparse, &r.nin, &r.nout, &r.max_err, r.check,
                      &r.in_place_max, r.wire, &r.rms_err)) >= 18) {
        if (got < 20) r.rms_err = r.max_err; /* a peer without the two last fields */
        if (c->n == c->cap) {
            size_t nc = c->cap ? 2 * c->cap : 64;
            bc_row *nr = realloc(c->rows, nc * sizeof *nr);
            if (!nr) {
                c->oom = 1;
                return;
            }
            c->rows = nr;
            c->cap = nc;
        }
        c->rows[c->n++] = r;
        fprintf(stderr, "  %-12s %-4s p %-3d %5dx%-5d %3d%% %-6s %-3s %9.3f ms  %s\n", r.strategy, r.backend, r.p, r.w,
                r.h, r.empty, r.mode, r.wire, r.frame_ms, r.check);
        return;
    }
    if (*line) fprintf(stderr, "  [%s] %s\n", c->job, line);
}

/* memcpy bandwidth, counted as traffic (2n / t), for n-byte buffers. */
static double bc_memcpy_gbps(size_t n)
{
    unsigned char *a = malloc(n), *b = malloc(n);
    double *t, g = 0;
    size_t it = ((size_t)256 << 20) / n, i;
    if (it < 5) it = 5;
    if (it > 200) it = 200;
    t = malloc(it * sizeof *t);
    if (a && b && t) {
        memset(a, 1, n);
        memset(b, 0, n);
        for (i = 0; i <= it; i++) {
            double t0 = bench_now();
            memcpy(b, a, n);
            __asm__ __volatile__("" : : "r"(b) : "memory");
            if (i > 0) t[i - 1] = bench_now() - t0;
        }
        {
            double m = bench_median(t, it);
            g = m > 0 ? 2.0 * (double)n / m / 1e9 : 0;
        }
    }
    free(a);
    free(b);
    free(t);
    return g;
}

/* Bytes the busiest rank must touch (see the model at the top). */
static double bc_bound_bytes(const char *strategy, int p, double nin, double nout)
{
    double blends = 0;
    if (strcmp(strategy, "serial") == 0) {
        blends = nin * (p - 1);
    } else if (strcmp(strategy, "direct-send") == 0 || strncmp(strategy, "radix-k", 7) == 0 ||
               strncmp(strategy, "icet-", 5) == 0) {
        blends = nin * (p - 1) / p; /* each rank blends 1/p of every other image (IceT's best case too) */
    } else if (strcmp(strategy, "binary-swap") == 0) {
        int q = 1;
        while (q * 2 <= p) q *= 2;
        blends = nin * (1.0 - 1.0 / q) + (q != p ? nin : 0.0);
    } else {
        blends = nin * (p - 1); /* an unknown strategy: no better than serial */
    }
    return 48.0 * blends + 32.0 * nout;
}

static const char *bc_python(void)
{
    const char *e = getenv("PVR_PYTHON");
    if (e && *e) return e;
    /* the distribution's python has python3-matplotlib (scripts/deps.sh);
     * a python3 earlier in PATH (pyenv, venv) may not */
    if (access("/usr/bin/python3", X_OK) == 0) return "/usr/bin/python3";
    return "python3";
}

static void bc_echo_line(const char *line, void *ctx)
{
    (void)ctx;
    if (*line) printf("  %s\n", line);
}

static int bc_plot(const char *csv, const char *dir)
{
    char script[4096];
    const char *py = bc_python(), *env = getenv("PVR_PLOT_SCRIPT");
    char *argv[8];
    int rc;
    if (env && *env) snprintf(script, sizeof script, "%s", env);
    else snprintf(script, sizeof script, "%s/scripts/plot.py", PVR_SOURCE_DIR);
    if (access(script, R_OK) != 0) {
        fprintf(stderr, "pvr-bench composite: --plot: %s not found (set PVR_PLOT_SCRIPT)\n", script);
        return 1;
    }
    argv[0] = (char *)py;
    argv[1] = script;
    argv[2] = "composite";
    argv[3] = (char *)csv;
    argv[4] = (char *)dir;
    argv[5] = NULL;
    printf("\nplots:\n");
    rc = bench_run_child(argv, 300, bc_echo_line, NULL);
    if (rc != 0) fprintf(stderr, "pvr-bench composite: --plot: %s %s exited with status %d\n", py, script, rc);
    return rc != 0;
}

static const bc_row *bc_find(const bc_collect *c, const bc_row *r, const char *mode)
{
    for (size_t i = 0; i < c->n; i++) {
        const bc_row *q = &c->rows[i];
        if (q->p == r->p && q->w == r->w && q->h == r->h && q->empty == r->empty &&
            strcmp(q->strategy, r->strategy) == 0 && strcmp(q->backend, r->backend) == 0 && strcmp(q->mode, mode) == 0 &&
            strcmp(q->wire, r->wire) == 0)
            return q;
    }
    return NULL;
}

static void bc_print_table(const bc_collect *col)
{
    static const char *const head[] = {"strategy", "backend", "p",        "size",      "empty", "mode",
                                       "frame_ms", "comp_ms", "bound_ms", "x bound",   "MB max rank", "MB in place",
                                       "check",    "wire",    "max err",  "rms err"};
    bench_table tb;
    bench_table_init(&tb, 16, head);
    for (size_t i = 0; i < col->n; i++) {
        const bc_row *r = &col->rows[i];
        char p[16], sz[32], em[16], fm[32], cm[32], bm[32], xb[32], mb[32], ip[32], me[32], re[32];
        const char *cells[16];
        snprintf(p, sizeof p, "%d", r->p);
        snprintf(sz, sizeof sz, "%dx%d", r->w, r->h);
        snprintf(em, sizeof em, "%d%%", r->empty);
        snprintf(fm, sizeof fm, "%.3f", r->frame_ms);
        snprintf(cm, sizeof cm, "%.3f", r->comp_ms);
        snprintf(bm, sizeof bm, "%.3f", r->bound_ms);
        if (r->bound_ms > 0) snprintf(xb, sizeof xb, "%.1f", r->frame_ms / r->bound_ms);
        else snprintf(xb, sizeof xb, "-");
        snprintf(mb, sizeof mb, "%.2f", r->bytes_max / 1e6);
        snprintf(ip, sizeof ip, "%.2f", r->in_place_max / 1e6);
        cells[0] = r->strategy; cells[1] = r->backend; cells[2] = p; cells[3] = sz; cells[4] = em; cells[5] = r->mode;
        cells[6] = fm; cells[7] = cm; cells[8] = bm; cells[9] = xb; cells[10] = mb; cells[11] = ip; cells[12] = r->check;
        snprintf(me, sizeof me, "%.3g", r->max_err);
        snprintf(re, sizeof re, "%.3g", r->rms_err);
        cells[13] = r->wire; cells[14] = me; cells[15] = re;
        bench_table_row(&tb, cells);
    }
    bench_table_print(&tb, stdout);
    bench_table_free(&tb);
}

/* The two aims, reported (not asserted). */
static void bc_print_aims(const bc_collect *col)
{
    int any = 0;
    double worst = 0;
    const bc_row *wr = NULL;
    printf("\naim 1: binary-swap over shm at p = 2 within 2x of its bandwidth bound\n");
    for (size_t i = 0; i < col->n; i++) {
        const bc_row *r = &col->rows[i];
        if (r->p != 2 || strcmp(r->strategy, "binary-swap") || strcmp(r->backend, "shm") || r->bound_ms <= 0) continue;
        printf("  %5dx%-5d %3d%% %-6s %8.3f ms / bound %7.3f ms = %5.2fx  %s\n", r->w, r->h, r->empty, r->mode,
               r->frame_ms, r->bound_ms, r->frame_ms / r->bound_ms, r->frame_ms <= 2 * r->bound_ms ? "met" : "missed");
        any = 1;
    }
    if (!any) printf("  (no binary-swap shm p = 2 rows in this run)\n");
    any = 0;
    printf("\naim 2: sparse path no slower than dense by more than 10%% on 0%%-empty images\n");
    for (size_t i = 0; i < col->n; i++) {
        const bc_row *r = &col->rows[i], *d;
        double ratio;
        if (r->empty != 0 || strcmp(r->mode, "sparse") || !(d = bc_find(col, r, "dense")) || d->frame_ms <= 0) continue;
        ratio = r->frame_ms / d->frame_ms;
        any++;
        if (ratio > worst) { worst = ratio; wr = r; }
        if (ratio > 1.10)
            printf("  missed: %s %s p %d %dx%d: sparse %.3f ms vs dense %.3f ms (%.2fx)\n", r->strategy, r->backend,
                   r->p, r->w, r->h, r->frame_ms, d->frame_ms, ratio);
    }
    if (!any) printf("  (no sparse/dense pairs on 0%%-empty images in this run)\n");
    else
        printf("  %d pairs; worst sparse/dense ratio %.3f (%s %s p %d %dx%d)%s\n", any, worst, wr->strategy,
               wr->backend, wr->p, wr->w, wr->h, worst <= 1.10 ? ": met" : "");
}

static int bc_parent(const bc_opts *o, const bc_lists *L)
{
    char self[4096], dir[4096], runner[4200], frames[16], warm[16], budget[32], csvbuf[4200];
    const char *names[8];
    char status[8 * BC_MAX_LIST][200];
    size_t nb = 0, njob = 0;
    bc_collect col;
    FILE *csv = NULL;
    const char *csvpath = o->csv;
    double gbps[BC_MAX_LIST];
    int failed_jobs = 0, check_fails = 0, rc;
    char blist[256];

    memset(&col, 0, sizeof col);
    if (bench_self_exe(self, sizeof self) != 0 || bench_self_dir(dir, sizeof dir) != 0) {
        fprintf(stderr, "pvr-bench composite: cannot resolve /proc/self/exe\n");
        return 1;
    }
    snprintf(runner, sizeof runner, "%s/pvr-run", dir);
    snprintf(frames, sizeof frames, "%d", o->frames);
    snprintf(warm, sizeof warm, "%d", o->warmup);
    snprintf(budget, sizeof budget, "%g", o->budget_s);
    if (o->backends) {
        char *save = NULL, *tok;
        snprintf(blist, sizeof blist, "%s", o->backends);
        for (tok = strtok_r(blist, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
            if (strcmp(tok, "mpi") && strcmp(tok, "shm") && strcmp(tok, "zmq")) {
                fprintf(stderr, "pvr-bench composite: --backends: unknown backend '%s' (shm, zmq, mpi)\n", tok);
                return 2;
            }
            if (nb == 8) {
                fprintf(stderr, "pvr-bench composite: --backends: too many\n");
                return 2;
            }
            names[nb++] = tok;
        }
    } else {
        static const char *const order[] = {"shm", "zmq", "mpi"};
        for (size_t i = 0; i < 3; i++)
            if (pvr_transport_available(order[i])) names[nb++] = order[i];
    }
    if (nb == 0) {
        fprintf(stderr, "pvr-bench composite: no backends to measure\n");
        return 1;
    }
    if (o->plot) {
        if (mkdir(o->plot, 0777) != 0 && errno != EEXIST) {
            fprintf(stderr, "pvr-bench composite: --plot: cannot create %s: %s\n", o->plot, strerror(errno));
            return 1;
        }
        if (!csvpath) {
            snprintf(csvbuf, sizeof csvbuf, "%s/composite.csv", o->plot);
            csvpath = csvbuf;
        }
    }
    if (csvpath && !(csv = bench_csv_open(csvpath, BC_CSV_HEADER))) {
        fprintf(stderr, "pvr-bench composite: --csv %s: %s\n", csvpath, strerror(errno));
        return 1;
    }
    /* the yardstick, per image size, before any rank runs */
    for (int si = 0; si < L->nsize; si++) {
        gbps[si] = bc_memcpy_gbps((size_t)L->w[si] * (size_t)L->h[si] * 16);
        fprintf(stderr, "pvr-bench composite: memcpy of a %dx%d image: %.2f GB/s (reads + writes)\n", L->w[si],
                L->h[si], gbps[si]);
    }
    setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
    setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);

    for (size_t b = 0; b < nb; b++)
        for (int pi = 0; pi < L->nprocs; pi++, njob++) {
            const char *be = names[b];
            char np[16], jobname[32], *argv[40];
            int a = 0, p = L->procs[pi];
            size_t before = col.n;
            double t0;
            snprintf(np, sizeof np, "%d", p);
            snprintf(jobname, sizeof jobname, "%s p=%d", be, p);
            col.job = jobname;
            snprintf(status[njob], sizeof status[njob], "%-4s p %-4d ", be, p);
            if (!pvr_transport_available(be)) {
                snprintf(status[njob] + strlen(status[njob]), sizeof status[njob] - strlen(status[njob]),
                         "skipped: not built in");
                continue;
            }
            if ((a = bench_launcher_argv(argv, be, np, runner)) < 0) {
                snprintf(status[njob] + strlen(status[njob]), sizeof status[njob] - strlen(status[njob]),
                         "skipped: %.100s not found", runner);
                continue;
            }
            argv[a++] = self;
            argv[a++] = "composite";
            argv[a++] = "--worker";
            argv[a++] = "--backend";
            argv[a++] = (char *)be;
            argv[a++] = "--strategies";
            argv[a++] = (char *)(o->strategies ? o->strategies : BC_DEFAULT_STRATEGIES);
            argv[a++] = "--sizes";
            argv[a++] = (char *)o->sizes;
            argv[a++] = "--empty";
            argv[a++] = (char *)o->empty;
            argv[a++] = "--modes";
            argv[a++] = (char *)o->modes;
            argv[a++] = "--frames";
            argv[a++] = frames;
            argv[a++] = "--warmup";
            argv[a++] = warm;
            argv[a++] = "--budget";
            argv[a++] = budget;
            argv[a++] = "--wire";
            argv[a++] = (char *)(o->wire ? o->wire : "f32");
            if (o->perturb) argv[a++] = "--perturb";
            argv[a] = NULL;
            fprintf(stderr, "pvr-bench composite: %s ...\n", jobname);
            t0 = bench_now();
            rc = bench_run_child(argv, o->timeout_s, bc_on_line, &col);
            {
                char *st = status[njob] + strlen(status[njob]);
                size_t left = sizeof status[njob] - strlen(status[njob]);
                size_t got = col.n - before, bad = 0;
                for (size_t i = before; i < col.n; i++) bad += strcmp(col.rows[i].check, "pass") != 0;
                if (rc == 0 && got > 0)
                    snprintf(st, left, "ok (%zu rows, %.0f s)", got, bench_now() - t0);
                else {
                    failed_jobs++;
                    if (rc == -2) snprintf(st, left, "FAILED: timed out after %.0f s (%zu rows)", o->timeout_s, got);
                    else if (rc == -1) snprintf(st, left, "FAILED: could not start %s", argv[0]);
                    else if (bad) snprintf(st, left, "FAILED: %zu of %zu results did not match", bad, got);
                    else snprintf(st, left, "FAILED: exit status %d (%zu rows)", rc, got);
                }
            }
            if (o->peer && strcmp(be, "mpi") == 0 && njob + 1 < 8 * BC_MAX_LIST) {
                /* the same configurations through IceT, right after pvr's */
                char peer[4200];
                const char *env = getenv("PVR_ICET_PEER");
                int pa;
                njob++;
                snprintf(peer, sizeof peer, "%s", env && *env ? env : dir);
                if (!(env && *env)) snprintf(peer + strlen(peer), sizeof peer - strlen(peer), "/../peers/icet_peer");
                snprintf(status[njob], sizeof status[njob], "icet p %-4d ", p);
                if (access(peer, X_OK) != 0) {
                    failed_jobs++;
                    snprintf(status[njob] + strlen(status[njob]), sizeof status[njob] - strlen(status[njob]),
                             "FAILED: %.120s not found (make bench-peers-icet builds it)", peer);
                    continue;
                }
                pa = bench_launcher_argv(argv, "mpi", np, runner);
                argv[pa++] = peer;
                argv[pa++] = "--sizes";
                argv[pa++] = (char *)o->sizes;
                argv[pa++] = "--empty";
                argv[pa++] = (char *)o->empty;
                argv[pa++] = "--frames";
                argv[pa++] = frames;
                argv[pa++] = "--warmup";
                argv[pa++] = warm;
                argv[pa++] = "--budget";
                argv[pa++] = budget;
                argv[pa] = NULL;
                snprintf(jobname, sizeof jobname, "icet p=%d", p);
                fprintf(stderr, "pvr-bench composite: %s ...\n", jobname);
                before = col.n;
                t0 = bench_now();
                rc = bench_run_child(argv, o->timeout_s, bc_on_line, &col);
                {
                    char *st = status[njob] + strlen(status[njob]);
                    size_t left = sizeof status[njob] - strlen(status[njob]), got = col.n - before;
                    if (rc == 0 && got > 0) snprintf(st, left, "ok (%zu rows, %.0f s)", got, bench_now() - t0);
                    else {
                        failed_jobs++;
                        snprintf(st, left, "FAILED: exit status %d (%zu rows)", rc, got);
                    }
                }
            }
        }

    for (size_t i = 0; i < col.n; i++) {
        bc_row *r = &col.rows[i];
        for (int si = 0; si < L->nsize; si++)
            if (L->w[si] == r->w && L->h[si] == r->h) r->memcpy_gbps = gbps[si];
        r->bound_ms = r->memcpy_gbps > 0
                          ? bc_bound_bytes(r->strategy, r->p, (double)r->nin, (double)r->nout) / (r->memcpy_gbps * 1e9) * 1e3
                          : 0;
        if (strcmp(r->check, "pass") != 0) check_fails++;
        if (csv)
            fprintf(csv, "%s,%s,%d,%d,%d,%d,%s,%d,%.4f,%.4f,%.0f,%.0f,%.0f,%.4f,%.3f,%llu,%llu,%.3g,%s,%.0f,%s,%.3g\n",
                    r->strategy, r->backend, r->p, r->w, r->h, r->empty, r->mode, r->frames, r->frame_ms, r->comp_ms, r->bytes_max,
                    r->bytes_total, r->sparse, r->bound_ms, r->memcpy_gbps, r->nin, r->nout, r->max_err, r->check,
                    r->in_place_max, r->wire, r->rms_err);
    }
    if (col.n) {
        printf("composite + gather per frame (frame_ms; comp_ms = pvr_composite alone), max over ranks, median of %d "
               "frames:\n",
               o->frames);
        bc_print_table(&col);
        bc_print_aims(&col);
    }
    printf("\njobs:\n");
    for (size_t j = 0; j < njob; j++) printf("  %s\n", status[j]);
    if (col.oom) printf("  (some rows were dropped: out of memory)\n");
    rc = 0;
    if (csv) {
        if (fclose(csv) != 0) {
            fprintf(stderr, "pvr-bench composite: --csv %s: %s\n", csvpath, strerror(errno));
            rc = 1;
        } else {
            printf("csv: %s\n", csvpath);
        }
    }
    if (rc == 0 && o->plot && col.n) rc = bc_plot(csvpath, o->plot);
    if (check_fails) {
        printf("\nFAILED: %d configuration(s) did not match the serial composite within %g\n", check_fails, BC_TOL);
        rc = 1;
    }
    if (failed_jobs) {
        printf("\nFAILED: %d job(s) did not finish cleanly\n", failed_jobs);
        rc = 1;
    }
    if (!col.n) rc = 1;
    free(col.rows);
    return rc;
}

/* ---------------------------------------------------------------- entry */

int bench_composite_main(int argc, char **argv)
{
    static const struct option longopts[] = {
        {"strategies", required_argument, NULL, 's'}, {"backends", required_argument, NULL, 'b'},
        {"procs", required_argument, NULL, 'p'},      {"sizes", required_argument, NULL, 'z'},
        {"empty", required_argument, NULL, 'e'},      {"modes", required_argument, NULL, 'm'},
        {"frames", required_argument, NULL, 'n'},     {"warmup", required_argument, NULL, 'w'},
        {"csv", required_argument, NULL, 'c'},        {"plot", required_argument, NULL, 'P'},
        {"timeout", required_argument, NULL, 'T'},    {"worker", no_argument, NULL, 'W'},
        {"budget", required_argument, NULL, 'G'},     {"perturb", no_argument, NULL, 'X'},
        {"backend", required_argument, NULL, 'B'},    {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},          {"peer", required_argument, NULL, 'R'},
        {"wire", required_argument, NULL, 'F'},
        {NULL, 0, NULL, 0},
    };
    bc_opts o;
    bc_lists L;
    int c;

    memset(&o, 0, sizeof o);
    o.procs = BC_DEFAULT_PROCS;
    o.sizes = BC_DEFAULT_SIZES;
    o.empty = BC_DEFAULT_EMPTY;
    o.modes = "auto";
    o.frames = 20;
    o.warmup = 3;
    o.timeout_s = 3600;
    o.budget_s = 1.0;
    optind = 1;
    while ((c = getopt_long(argc, argv, "hV", longopts, NULL)) != -1) {
        char *end;
        switch (c) {
        case 's': o.strategies = optarg; break;
        case 'b': o.backends = optarg; break;
        case 'p': o.procs = optarg; break;
        case 'z': o.sizes = optarg; break;
        case 'e': o.empty = optarg; break;
        case 'm': o.modes = optarg; break;
        case 'c': o.csv = optarg; break;
        case 'P': o.plot = optarg; break;
        case 'W': o.worker = 1; break;
        case 'X': o.perturb = 1; break;
        case 'B': o.backend = optarg; break;
        case 'F': o.wire = optarg; break;
        case 'R':
            if (strcmp(optarg, "icet") != 0) {
                fprintf(stderr, "pvr-bench composite: --peer: unknown peer '%s' (icet)\n", optarg);
                return 2;
            }
            o.peer = optarg;
            break;
        case 'n':
            if (bc_parse_int(optarg, 1, 100000, &o.frames)) {
                fprintf(stderr, "pvr-bench composite: --frames must be 1..100000, got '%s'\n", optarg);
                return 2;
            }
            break;
        case 'w':
            if (bc_parse_int(optarg, 0, 100000, &o.warmup)) {
                fprintf(stderr, "pvr-bench composite: --warmup must be 0..100000, got '%s'\n", optarg);
                return 2;
            }
            break;
        case 'G': {
            double v;
            errno = 0;
            v = strtod(optarg, &end);
            if (errno || end == optarg || *end || !(v >= 0) || v > 86400) {
                fprintf(stderr, "pvr-bench composite: --budget must be in [0, 86400] seconds, got '%s'\n", optarg);
                return 2;
            }
            o.budget_s = v;
            break;
        }
        case 'T': {
            double v;
            errno = 0;
            v = strtod(optarg, &end);
            if (errno || end == optarg || *end || !(v > 0) || v > 86400) {
                fprintf(stderr, "pvr-bench composite: --timeout must be in (0, 86400] seconds, got '%s'\n", optarg);
                return 2;
            }
            o.timeout_s = v;
            break;
        }
        case 'h': bc_usage(stdout); return 0;
        case 'V': printf("pvr-bench %s\n", PVR_VERSION); return 0;
        default: bc_usage(stderr); return 2;
        }
    }
    if (optind < argc) {
        fprintf(stderr, "pvr-bench composite: unexpected argument '%s'\n", argv[optind]);
        return 2;
    }
    if (bc_parse_lists(&o, &L) != 0) return 2;
    if (o.worker) {
        if (!o.backend) {
            fprintf(stderr, "pvr-bench composite: --worker needs --backend\n");
            return 2;
        }
        return bc_worker_main(&o, &L);
    }
    return bc_parent(&o, &L);
}
