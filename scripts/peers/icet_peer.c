/*
 * icet_peer.c - IceT's icetCompositeImage on pvr-bench composite's inputs,
 * for `pvr-bench composite --peer icet` (built only by `make
 * bench-peers-icet`, against Debian's paraview-dev IceT 2.2: headers under
 * vtkicet/, libvtkIceTCore and libvtkIceTMPI; neither the build nor `make
 * test` needs it).
 *
 * Run as mpirun -np P icet_peer --sizes WxH,... --empty PCT,... --frames N
 * --warmup N [--strategies LIST] [--pvr LIST]. Every rank builds the same
 * input as pvr-bench composite's worker (bc_make_input, copied here
 * verbatim: premultiplied float RGBA, alpha 0.4..0.6, one run of non-empty
 * pixels per row whose start moves with the row and the rank) and the same
 * visibility order (a k-d decomposition of a 65^3 volume over P ranks, the
 * orbit camera 37/23 degrees), and rank 0 the same serial reference (every
 * input front to back with pvr_image_over). IceT then composites: one tile
 * covering the image, displayed by rank 0, ICET_IMAGE_COLOR_RGBA_FLOAT, no
 * depth, ICET_COMPOSITE_MODE_BLEND with ICET_ORDERED_COMPOSITE and
 * icetCompositeOrder = the visibility order (front first), the valid
 * pixels viewport = the input's active rectangle, background 0; each of
 * its single-image strategies under ICET_STRATEGY_SEQUENTIAL (one tile: the
 * single-image strategy does the whole composite), with IceT's defaults
 * otherwise (image interlacing, collection to the display rank, run-length
 * compression of background pixels).
 *
 * A frame: MPI_Barrier, icetCompositeImage (composite and collection to
 * rank 0), the time of the slowest rank; rank 0 compares every frame's
 * image (warm-ups too, untimed) with the reference. One line per
 * (size, empty, strategy) in pvr-bench composite's row format, strategy
 * "icet-NAME", backend "mpi", mode "sparse" (IceT always compresses),
 * bytes from ICET_BYTES_SENT, check pass/FAIL at the same 1e-5.
 *
 * --pvr LIST interleaves pvr's strategies with IceT's in the same job,
 * frame by frame in alternating order (pvr_composite + pvr_gather_image_job
 * over pvr's mpi transport on the same communicator; PVR_MPI_NO_SHARED=1
 * for the copy path): on a loaded machine only such interleaved times make
 * ratios worth reading. Their rows carry the strategy's own name.
 */
#define _POSIX_C_SOURCE 200809L
#include <mpi.h>
#include <IceT.h>
#include <IceTMPI.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "pvr/pvr.h"

#define IP_TOL 1e-5
#define IP_MAX 32

static double ip_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* --- the input: pvr-bench composite's bc_make_input, verbatim ------------ */

static unsigned long long bc_lcg(unsigned long long *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return *s >> 33;
}

static int bc_run_len(int w, int empty) { return (int)(((long long)w * (100 - empty) + 50) / 100); }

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

static unsigned long long count_nonempty(const pvr_image *img)
{
    const float *p = pvr_image_cpixels(img);
    size_t n = (size_t)pvr_image_width(img) * (size_t)pvr_image_height(img), i;
    unsigned long long c = 0;
    for (i = 0; i < n; i++, p += 4) c += (p[0] != 0 || p[1] != 0 || p[2] != 0 || p[3] != 0);
    return c;
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_d);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static const struct {
    const char *name;
    IceTEnum e;
} strategies[] = {{"bswap", ICET_SINGLE_IMAGE_STRATEGY_BSWAP},
                  {"radixk", ICET_SINGLE_IMAGE_STRATEGY_RADIXK},
                  {"radixkr", ICET_SINGLE_IMAGE_STRATEGY_RADIXKR},
                  {"tree", ICET_SINGLE_IMAGE_STRATEGY_TREE},
                  {"bswap-folding", ICET_SINGLE_IMAGE_STRATEGY_BSWAP_FOLDING},
                  {"automatic", ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC}};
#define NSTRATEGIES ((int)(sizeof strategies / sizeof strategies[0]))

static int parse_list(const char *s, int *a, int *b, int two)
{
    int n = 0;
    char *dup = strdup(s), *tok, *save = NULL;
    for (tok = strtok_r(dup, ",", &save); tok && n < IP_MAX; tok = strtok_r(NULL, ",", &save)) {
        if (two) {
            if (sscanf(tok, "%dx%d", &a[n], &b[n]) != 2 || a[n] < 1 || b[n] < 1) { free(dup); return -1; }
        } else if (sscanf(tok, "%d", &a[n]) != 1 || a[n] < 0 || a[n] > 100) {
            free(dup);
            return -1;
        }
        n++;
    }
    free(dup);
    return n;
}

int main(int argc, char **argv)
{
    const char *sizes = "512x512", *empties = "0", *strats = NULL, *pvr_list = NULL;
    pvr_transport *pt = NULL;
    pvr_scratch scratch;
    MPI_Comm world = MPI_COMM_WORLD;
    int frames = 20, warmup = 3, rank, p, i, nsize, nempty, w[IP_MAX], h[IP_MAX], em[IP_MAX], dummy[IP_MAX], fails = 0;
    double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, lo[3] = {0, 0, 0}, hi[3] = {64, 64, 64};
    int dims[3] = {65, 65, 65};
    IceTCommunicator icomm;
    IceTContext ctx;
    pvr_decomp *d = NULL;
    int *order;
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &p);
    for (i = 1; i < argc; i++) {
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) break;
        if (!strcmp(argv[i], "--sizes")) sizes = v;
        else if (!strcmp(argv[i], "--empty")) empties = v;
        else if (!strcmp(argv[i], "--frames")) frames = atoi(v);
        else if (!strcmp(argv[i], "--warmup")) warmup = atoi(v);
        else if (!strcmp(argv[i], "--strategies")) strats = v;
        else if (!strcmp(argv[i], "--budget")) (void)0; /* every frame runs: the methods interleave */
        else if (!strcmp(argv[i], "--pvr")) pvr_list = v;
        else continue;
        i++;
    }
    nsize = parse_list(sizes, w, h, 1);
    nempty = parse_list(empties, em, dummy, 0);
    if (nsize < 1 || nempty < 1 || frames < 1 || frames > 100000 || warmup < 0) {
        if (rank == 0) fprintf(stderr, "icet_peer: bad arguments\n");
        MPI_Abort(MPI_COMM_WORLD, 2);
    }
    order = malloc((size_t)p * sizeof *order);
    if (!order || pvr_decomp_create(dims, p, &d, NULL)) MPI_Abort(MPI_COMM_WORLD, 1);
    memset(&scratch, 0, sizeof scratch);
    if (pvr_list) { /* pvr's own mpi transport on a dup of the same communicator */
        pvr_transport_config cfg;
        pvr_err e = {{0}};
        pvr_transport_config_default(&cfg);
        cfg.mpi_comm = &world;
        if (pvr_transport_open("mpi", &cfg, &pt, &e)) {
            fprintf(stderr, "icet_peer[%d]: pvr mpi transport: %s\n", rank, e.msg);
            MPI_Abort(MPI_COMM_WORLD, 1);
        }
    }
    icomm = icetCreateMPICommunicator(MPI_COMM_WORLD);
    ctx = icetCreateContext(icomm);
    icetDiagnostics(ICET_DIAG_ERRORS);
    for (int si = 0; si < nsize; si++) {
        pvr_camera cam;
        pvr_image *img = NULL, *ref = NULL, *tmp = NULL, *work = NULL, *out = NULL;
        IceTDouble ident[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
        IceTFloat bg[4] = {0, 0, 0, 0};
        IceTInt icet_order[4096];
        if (p > 4096 || pvr_camera_orbit(&cam, lo, hi, 37, 23, 1, 30, 0, w[si], h[si])) MPI_Abort(MPI_COMM_WORLD, 1);
        pvr_decomp_order(d, &cam, sp, org, order);
        for (i = 0; i < p; i++) icet_order[i] = order[i];
        if (pvr_image_create(w[si], h[si], &img) || pvr_image_create(w[si], h[si], &ref) ||
            pvr_image_create(w[si], h[si], &tmp) || pvr_image_create(w[si], h[si], &work) ||
            pvr_image_create(w[si], h[si], &out))
            MPI_Abort(MPI_COMM_WORLD, 1);
        icetResetTiles();
        icetAddTile(0, 0, w[si], h[si], 0);
        icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_FLOAT);
        icetSetDepthFormat(ICET_IMAGE_DEPTH_NONE);
        icetCompositeMode(ICET_COMPOSITE_MODE_BLEND);
        icetEnable(ICET_ORDERED_COMPOSITE);
        icetCompositeOrder(icet_order);
        icetStrategy(ICET_STRATEGY_SEQUENTIAL);
        for (int ei = 0; ei < nempty; ei++) {
            unsigned long long nin = (unsigned long long)bc_run_len(w[si], em[ei]) * (unsigned long long)h[si], nout = 0;
            pvr_rect act;
            IceTInt vp[4];
            bc_make_input(img, rank, p, em[ei]);
            act = pvr_image_active(img);
            vp[0] = act.x0; vp[1] = act.y0; vp[2] = act.x1 - act.x0; vp[3] = act.y1 - act.y0;
            if (vp[2] <= 0 || vp[3] <= 0) vp[0] = vp[1] = vp[2] = vp[3] = 0;
            if (rank == 0) {
                bc_make_input(ref, order[p - 1], p, em[ei]);
                for (i = p - 2; i >= 0; i--) {
                    bc_make_input(tmp, order[i], p, em[ei]);
                    pvr_image_over(ref, tmp);
                }
                nout = count_nonempty(ref);
            }
            /* the methods of this configuration: pvr's strategies (--pvr),
             * then IceT's; frame by frame each runs once, in an order that
             * alternates, so a drifting machine load hits all alike */
            {
                int nm = 0, mk[64], f, m;
                const char *mname[64];
                double *ms, maxerr[64], bytes[64];
                char pbuf[512], *save = NULL, *tok;
                if (pvr_list) {
                    snprintf(pbuf, sizeof pbuf, "%s", pvr_list);
                    for (tok = strtok_r(pbuf, ",", &save); tok && nm < 32; tok = strtok_r(NULL, ",", &save)) {
                        mk[nm] = -1;
                        mname[nm++] = tok;
                    }
                }
                for (int k = 0; k < NSTRATEGIES && nm < 64; k++) {
                    if (strats) { /* whole names only */
                        const char *q = strstr(strats, strategies[k].name);
                        size_t n = strlen(strategies[k].name);
                        if (!q || (q != strats && q[-1] != ',') || (q[n] && q[n] != ',')) continue;
                    }
                    mk[nm] = k;
                    mname[nm++] = strategies[k].name;
                }
                ms = malloc((size_t)frames * (size_t)(nm ? nm : 1) * sizeof *ms);
                if (!ms) MPI_Abort(MPI_COMM_WORLD, 1);
                for (m = 0; m < nm; m++) maxerr[m] = bytes[m] = 0;
                for (f = -warmup; f < frames; f++)
                    for (int j = 0; j < nm; j++) {
                        double t0, t1, dt, dmax, e = 0;
                        const float *c = NULL;
                        m = (f & 1) ? nm - 1 - j : j;
                        if (mk[m] < 0) { /* pvr: composite + gather to rank 0 */
                            pvr_composite_job job;
                            pvr_composite_stats cst, gst;
                            pvr_rect piece;
                            pvr_err e2 = {{0}};
                            memset(&job, 0, sizeof job);
                            memset(&cst, 0, sizeof cst);
                            memset(&gst, 0, sizeof gst);
                            job.t = pt;
                            job.decomp = d;
                            job.cam = &cam;
                            job.scratch = &scratch;
                            for (i = 0; i < 3; i++) { job.spacing[i] = sp[i]; job.origin[i] = org[i]; }
                            memcpy(pvr_image_pixels(work), pvr_image_cpixels(img),
                                   (size_t)w[si] * (size_t)h[si] * 16);
                            pvr_image_set_active(work, pvr_image_active(img));
                            MPI_Barrier(MPI_COMM_WORLD);
                            t0 = ip_now();
                            if (pvr_composite(mname[m], &job, work, &piece, &cst, &e2) ||
                                pvr_gather_image_job(&job, work, piece, rank == 0 ? out : NULL, &gst, &e2)) {
                                fprintf(stderr, "icet_peer[%d]: pvr %s: %s\n", rank, mname[m], e2.msg);
                                MPI_Abort(MPI_COMM_WORLD, 1);
                            }
                            t1 = ip_now();
                            bytes[m] = (double)(cst.bytes_sent + gst.bytes_sent);
                            if (rank == 0) c = pvr_image_cpixels(out);
                        } else {
                            IceTImage res;
                            IceTInt b = 0;
                            icetSingleImageStrategy(strategies[mk[m]].e);
                            MPI_Barrier(MPI_COMM_WORLD);
                            t0 = ip_now();
                            res = icetCompositeImage(pvr_image_cpixels(img), NULL, vp, ident, ident, bg);
                            t1 = ip_now();
                            icetGetIntegerv(ICET_BYTES_SENT, &b);
                            bytes[m] = (double)b;
                            if (rank == 0) c = icetImageGetColorcf(res);
                        }
                        dt = (t1 - t0) * 1e3;
                        MPI_Reduce(&dt, &dmax, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
                        if (rank == 0) {
                            const float *rp = pvr_image_cpixels(ref);
                            size_t n = (size_t)w[si] * (size_t)h[si] * 4, q;
                            for (q = 0; q < n; q++) {
                                double x = (double)c[q] - (double)rp[q];
                                if (x < 0) x = -x;
                                if (!(x <= e)) e = x;
                            }
                            if (!(e <= maxerr[m])) maxerr[m] = e;
                            if (f >= 0) ms[(size_t)m * (size_t)frames + (size_t)f] = dmax;
                        }
                    }
                for (m = 0; m < nm; m++) {
                    double bmax = 0, btot = 0;
                    MPI_Reduce(&bytes[m], &bmax, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
                    MPI_Reduce(&bytes[m], &btot, 1, MPI_DOUBLE, MPI_SUM, 0, MPI_COMM_WORLD);
                    if (rank == 0) {
                        double med = median(ms + (size_t)m * (size_t)frames, frames);
                        int ok = maxerr[m] <= IP_TOL;
                        if (!ok) {
                            fails++;
                            fprintf(stderr, "icet_peer: FAIL: %s%s p %d %dx%d %d%% empty: max abs difference %.3g\n",
                                    mk[m] < 0 ? "" : "icet-", mname[m], p, w[si], h[si], em[ei], maxerr[m]);
                        }
                        printf("row,%s%s,mpi,%d,%d,%d,%d,sparse,%d,%.4f,%.4f,%.0f,%.0f,0,%llu,%llu,%.3g,%s,0,f32,0\n",
                               mk[m] < 0 ? "" : "icet-", mname[m], p, w[si], h[si], em[ei], frames, med, med, bmax,
                               btot, nin, nout, maxerr[m], ok ? "pass" : "FAIL");
                        fflush(stdout);
                    }
                }
                free(ms);
            }
        }
        pvr_image_destroy(img);
        pvr_image_destroy(ref);
        pvr_image_destroy(tmp);
        pvr_image_destroy(work);
        pvr_image_destroy(out);
    }
    icetDestroyContext(ctx);
    icetDestroyMPICommunicator(icomm);
    pvr_scratch_free(&scratch);
    pvr_transport_close(pt);
    pvr_decomp_destroy(d);
    free(order);
    MPI_Finalize();
    return fails ? 1 : 0;
}
