/*
 * comp_check - one rank of a compositor check on synthetic images or on
 * real renders.
 *
 *   comp_check --transport NAME [--size WxH] [--seed S] [--strategies a,b,c]
 *              [--full | --empty | --empty-pct X | --scene SPEC [--tf T]]
 *              [--dense | --compare-dense [--max-ratio R] [--min-ratio R]]
 *              [--frames N [--warmup W]]
 *
 * Images: every rank can make every rank's partial image, so rank 0 builds
 * the reference by compositing them in visibility order in one process.
 *   default        random premultiplied RGBA (alpha 0.1..0.9) inside a random
 *                  active rectangle; --full: the whole image; --empty: every
 *                  third rank has nothing;
 *   --empty-pct X  each row holds one contiguous run of non-empty pixels
 *                  covering (100 - X)% of the row, at a position that varies
 *                  from row to row and is shifted a little differently on
 *                  each rank; the active rectangle is their bounding box;
 *   --scene SPEC   rank r ray casts its own brick of the volume (the k-d
 *                  decomposition of pvr_ctx) with TF T (default transparent).
 *
 * Each strategy composites and gathers; rank 0 compares the result with the
 * reference (max abs <= 1e-5). --dense sets PVR_COMPOSITE_DENSE.
 * --compare-dense runs each strategy dense and then sparse on the same
 * images: the two final images must be bitwise identical (memcmp), and the
 * strategy's sparse / dense ratio of composite bytes sent (summed over the
 * ranks) must lie within --max-ratio / --min-ratio; --verbose prints each
 * rank's ratio too.
 * With --full and p a power of two each rank checks that binary-swap sent
 * exactly N (1 - 1/p) pixels plus one header per stage (a full image is dense,
 * so this holds with sparse pieces allowed as well); and for any p that
 * radix-k sent exactly its regions less its kept parts (N (1 - 1/p) when
 * the cuts are even) plus one header per piece.
 * --frames N: after W warm-up frames (default 3), times N composites per
 * strategy and mode, modes interleaved (barrier, then pvr_composite; max over ranks per frame)
 * and prints the median as "time: STRATEGY MODE p P median_ms M bytes B
 * pixels X" (B, X: totals over ranks per frame).
 * --shared: the partial image is a shared one where the transport can
 * (pvr_image_create_shared, shm): pieces are read in place; with --full the
 * binary-swap count becomes headers sent and the kept halves read in place.
 * --mixed (with --shared): ranks 1, 4, ... send through the transport
 * (PVR_COMPOSITE_COPY), ranks 2, 5, ... keep a private image, the rest read
 * in place: every strategy must take every mix.
 * Exit 0 when all checks hold, 1 when one fails, 2 on a setup error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "pvr/pvr.h"
#include "composite/composite.h" /* PVRI_PIECE_HDR, for the exact byte count */

typedef struct cc_opts {
    int full, empty, empty_pct;
    unsigned seed;
    const char *scene, *tf;
} cc_opts;

typedef struct cc_scene {
    const pvr_camera *cam;
    pvr_volume *vol;
    pvr_tf *tf;
    pvr_render_params rp;
    const pvr_decomp *d;
} cc_scene;

static unsigned long long lcg(unsigned long long *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return *s >> 33;
}

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

static void put_px(float *p, unsigned long long *s)
{
    float al = 0.1f + 0.8f * (float)(lcg(s) % 1000) / 999.0f;
    p[0] = al * (float)(lcg(s) % 1000) / 999.0f;
    p[1] = al * (float)(lcg(s) % 1000) / 999.0f;
    p[2] = al * (float)(lcg(s) % 1000) / 999.0f;
    p[3] = al;
}

/* Rank r's partial image (the same on every rank that makes it). */
static int make_image(pvr_image *img, int r, int p, const cc_opts *o, const cc_scene *sc)
{
    unsigned long long s = (unsigned long long)o->seed * 1000003ULL + (unsigned long long)r * 7919ULL + 1;
    int w = pvr_image_width(img), h = pvr_image_height(img), x, y;
    pvr_rect a = {0, 0, w, h};
    float *px = pvr_image_pixels(img);
    pvr_image_clear(img);
    if (o->scene) {
        int lo[3], hi[3];
        pvr_brick *b;
        pvr_err e = {{0}};
        pvr_decomp_brick(sc->d, r, lo, hi);
        if (pvr_brick_create(sc->vol, lo, hi, NULL, &b, &e)) {
            fprintf(stderr, "comp_check: brick %d: %s\n", r, e.msg);
            return -1;
        }
        if (pvr_render_brick(b, sc->tf, sc->cam, &sc->rp, img, NULL, &e)) {
            fprintf(stderr, "comp_check: render %d: %s\n", r, e.msg);
            pvr_brick_destroy(b);
            return -1;
        }
        pvr_brick_destroy(b);
        return 0;
    }
    if (o->empty && r % 3 == 2) return 0;
    if (o->empty_pct >= 0) {
        int len = (int)((long long)w * (100 - o->empty_pct) / 100), room = w - len, k = 0, range;
        pvr_rect bb = {0, 0, 0, 0};
        if (p > 1 && room >= p - 1) k = 1; /* rank r's runs sit r pixels to the right */
        range = room - (p - 1) * k + 1;
        for (y = 0; y < h && len > 0; y++) {
            int x0 = (int)(((long long)y * 97 + 13) % range) + r * k;
            pvr_rect rr;
            for (x = x0; x < x0 + len; x++) put_px(px + 4 * ((size_t)y * (size_t)w + (size_t)x), &s);
            rr.x0 = x0; rr.x1 = x0 + len; rr.y0 = y; rr.y1 = y + 1;
            bb = pvr_rect_union(bb, rr);
        }
        pvr_image_set_active(img, bb);
        return 0;
    }
    if (!o->full) {
        a.x0 = (int)(lcg(&s) % (unsigned)w); a.x1 = a.x0 + 1 + (int)(lcg(&s) % (unsigned)(w - a.x0));
        a.y0 = (int)(lcg(&s) % (unsigned)h); a.y1 = a.y0 + 1 + (int)(lcg(&s) % (unsigned)(h - a.y0));
    }
    for (y = a.y0; y < a.y1; y++)
        for (x = a.x0; x < a.x1; x++) put_px(px + 4 * ((size_t)y * (size_t)w + (size_t)x), &s);
    pvr_image_set_active(img, a);
    return 0;
}

static void copy_image(pvr_image *dst, const pvr_image *src)
{
    memcpy(pvr_image_pixels(dst), pvr_image_cpixels(src),
           (size_t)pvr_image_width(src) * (size_t)pvr_image_height(src) * 4 * sizeof(float));
    pvr_image_set_active(dst, pvr_image_active(src));
}

/* Gathers n doubles from every rank to rank 0 (all: p * n, rank order). */
static int gather_doubles(pvr_transport *t, const double *mine, int n, double *all)
{
    void *buf = NULL;
    size_t *lens = NULL;
    int p = pvr_transport_size(t), rank = pvr_transport_rank(t), i;
    if (rank == 0 && !(lens = calloc((size_t)p, sizeof *lens))) return -1;
    if (pvr_gatherv(t, 0, mine, (size_t)n * sizeof(double), rank == 0 ? &buf : NULL, lens)) {
        free(lens);
        return -1;
    }
    if (rank == 0) {
        for (i = 0; i < p; i++)
            if (lens[i] != (size_t)n * sizeof(double)) { free(buf); free(lens); return -1; }
        memcpy(all, buf, (size_t)p * (size_t)n * sizeof(double));
    }
    free(buf);
    free(lens);
    return 0;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/*
 * Times `frames` composites of strategy tok per mode after `warmup` ones,
 * the modes interleaved frame by frame (their order alternating) so that a
 * drifting machine load hits them alike. Per frame the time is the maximum
 * over ranks (barrier, then pvr_composite); rank 0 prints the median.
 */
static int time_strategy(pvr_transport *t, const char *tok, const pvr_composite_job *jobs, const char *const *names,
                         int nmodes, pvr_image *img, const pvr_image *orig, int frames, int warmup)
{
    int p = pvr_transport_size(t), rank = pvr_transport_rank(t), f, m, k, q;
    size_t nf = (size_t)frames;
    double *ms = malloc((size_t)nmodes * nf * sizeof *ms), *all = NULL, bytes[4] = {0, 0, 0, 0}, *ball = NULL;
    pvr_err e = {{0}};
    if (rank == 0) {
        all = malloc((size_t)p * (size_t)nmodes * nf * sizeof *all);
        ball = malloc((size_t)p * 4 * sizeof *ball);
    }
    for (f = -warmup; f < frames; f++)
        for (k = 0; k < nmodes; k++) {
            pvr_composite_stats fst;
            pvr_rect piece;
            double t0;
            m = (f & 1) ? nmodes - 1 - k : k;
            memset(&fst, 0, sizeof fst);
            copy_image(img, orig);
            pvr_barrier(t);
            t0 = now_ms();
            if (pvr_composite(tok, &jobs[m], img, &piece, &fst, &e)) {
                fprintf(stderr, "comp_check[%d] %s: %s\n", rank, tok, e.msg);
                return 1;
            }
            if (f >= 0) ms[(size_t)m * nf + (size_t)f] = now_ms() - t0;
            bytes[2 * m] = (double)fst.bytes_sent;
            bytes[2 * m + 1] = (double)fst.pixels_sent;
        }
    if (gather_doubles(t, ms, nmodes * frames, all) || gather_doubles(t, bytes, 4, ball)) {
        fprintf(stderr, "comp_check[%d]: timing gather failed\n", rank);
        return 1;
    }
    if (rank == 0) {
        double *mx = malloc(nf * sizeof *mx);
        for (m = 0; m < nmodes; m++) {
            double tb = 0, tp = 0;
            for (f = 0; f < frames; f++) {
                mx[f] = 0;
                for (q = 0; q < p; q++) {
                    double v = all[((size_t)q * (size_t)nmodes + (size_t)m) * nf + (size_t)f];
                    if (v > mx[f]) mx[f] = v;
                }
            }
            for (q = 0; q < p; q++) { tb += ball[4 * q + 2 * m]; tp += ball[4 * q + 2 * m + 1]; }
            qsort(mx, nf, sizeof *mx, cmp_double);
            printf("time: %s %s p %d median_ms %.3f bytes %.0f pixels %.0f\n", tok, names[m], p,
                   frames % 2 ? mx[frames / 2] : 0.5 * (mx[frames / 2 - 1] + mx[frames / 2]), tb, tp);
        }
        free(mx);
    }
    free(ms);
    free(all);
    free(ball);
    return 0;
}

/* Exact binary-swap byte count for a full-image footprint and p = 2^k.
 * shared: every piece went in place, as a header, and the partner's half of
 * our kept region was read from its image instead. */
static int check_bswap_bytes(int rank, int p, int w, int h, int shared, const pvr_composite_stats *st)
{
    unsigned long long n = (unsigned long long)w * (unsigned long long)h, stages = 0, want = 0, kept = 0, q;
    pvr_rect reg = {0, 0, w, h};
    int k, fails = 0;
    for (q = 1; q < (unsigned long long)p; q <<= 1) stages++;
    for (k = 0; k < (int)stages; k++) { /* follow this rank's own halving */
        int bit = (rank >> k) & 1;      /* power-of-two p: effective index = rank */
        pvr_rect give = reg, keep = reg;
        if (reg.x1 - reg.x0 >= reg.y1 - reg.y0) {
            int mid = reg.x0 + (reg.x1 - reg.x0) / 2;
            if (!bit) { keep.x1 = mid; give.x0 = mid; } else { keep.x0 = mid; give.x1 = mid; }
        } else {
            int mid = reg.y0 + (reg.y1 - reg.y0) / 2;
            if (!bit) { keep.y1 = mid; give.y0 = mid; } else { keep.y0 = mid; give.y1 = mid; }
        }
        want += (unsigned long long)(give.x1 - give.x0) * (unsigned long long)(give.y1 - give.y0);
        kept += (unsigned long long)(keep.x1 - keep.x0) * (unsigned long long)(keep.y1 - keep.y0);
        reg = keep;
    }
    if (st->bytes_sent != (shared ? 0 : want * 16) + stages * PVRI_PIECE_HDR) {
        fprintf(stderr, "comp_check[%d]: binary-swap sent %llu bytes, expected %llu\n", rank,
                (unsigned long long)st->bytes_sent, (shared ? 0 : want * 16) + stages * PVRI_PIECE_HDR);
        fails++;
    }
    if (st->bytes_in_place != (shared ? kept * 16 : 0)) {
        fprintf(stderr, "comp_check[%d]: binary-swap read %llu bytes in place, expected %llu\n", rank,
                (unsigned long long)st->bytes_in_place, shared ? kept * 16 : 0);
        fails++;
    }
    if (st->pixels_sent != want) {
        fprintf(stderr, "comp_check[%d]: binary-swap sent %llu pixels, expected %llu\n", rank,
                (unsigned long long)st->pixels_sent, want);
        fails++;
    }
    if (w % p == 0 && h % p == 0 && want != n - n / (unsigned long long)p) {
        fprintf(stderr, "comp_check[%d]: %llu pixels is not N(1 - 1/p) = %llu\n", rank, want, n - n / p);
        fails++;
    }
    return fails;
}

/* Exact radix-k byte count for a full-image footprint (any p): in round i
 * the rank's region is cut into k_i parts (row bands, or columns when the
 * region has fewer rows than k_i), it keeps part d_i (its position's digit)
 * and sends the other k_i - 1 parts, one piece each (the test images are
 * small enough for one chunk a piece). So it sends exactly its region's
 * pixels less the part it keeps, per round: N (1 - 1/p) in all when the
 * cuts are even. shared: headers only, and the k_i - 1 copies of the kept
 * part are read in place. */
static int check_radixk_bytes(const char *name, int rank, int pos, int p, int w, int h, int shared,
                              const pvr_composite_stats *st)
{
    const char *param = strchr(name, ':');
    unsigned long long n = (unsigned long long)w * (unsigned long long)h, want = 0, readin = 0, pieces = 0, unit = 1;
    int k[32], m = 0, target, i, fails = 0;
    pvr_rect reg = {0, 0, w, h};
    if (pvri_radixk_parse(param ? param + 1 : NULL, &target, k, &m)) return 1;
    if (m == 0) m = pvri_radixk_factor(p, target, k);
    for (i = 0; i < m; i++) {
        int d = (int)((unsigned long long)pos / unit % (unsigned long long)k[i]);
        unsigned long long regpx = (unsigned long long)(reg.x1 - reg.x0) * (unsigned long long)(reg.y1 - reg.y0), keep;
        pvr_rect part = reg;
        /* part d, as documented in radixk.c */
        if (reg.y1 - reg.y0 >= k[i] || reg.x1 - reg.x0 < k[i]) {
            part.y0 = reg.y0 + (int)((long long)(reg.y1 - reg.y0) * d / k[i]);
            part.y1 = reg.y0 + (int)((long long)(reg.y1 - reg.y0) * (d + 1) / k[i]);
        } else {
            part.x0 = reg.x0 + (int)((long long)(reg.x1 - reg.x0) * d / k[i]);
            part.x1 = reg.x0 + (int)((long long)(reg.x1 - reg.x0) * (d + 1) / k[i]);
        }
        keep = (unsigned long long)(part.x1 - part.x0) * (unsigned long long)(part.y1 - part.y0);
        want += regpx - keep;
        readin += keep * (unsigned long long)(k[i] - 1);
        pieces += (unsigned long long)(k[i] - 1);
        reg = part;
        unit *= (unsigned long long)k[i];
    }
    if (st->bytes_sent != (shared ? 0 : want * 16) + pieces * PVRI_PIECE_HDR) {
        fprintf(stderr, "comp_check[%d]: %s sent %llu bytes, expected %llu\n", rank, name,
                (unsigned long long)st->bytes_sent, (shared ? 0 : want * 16) + pieces * PVRI_PIECE_HDR);
        fails++;
    }
    if (st->bytes_in_place != (shared ? readin * 16 : 0)) {
        fprintf(stderr, "comp_check[%d]: %s read %llu bytes in place, expected %llu\n", rank, name,
                (unsigned long long)st->bytes_in_place, shared ? readin * 16 : 0);
        fails++;
    }
    if (st->pixels_sent != want) {
        fprintf(stderr, "comp_check[%d]: %s sent %llu pixels, expected %llu\n", rank, name,
                (unsigned long long)st->pixels_sent, want);
        fails++;
    }
    if (h % p == 0 && want != n - n / (unsigned long long)p) {
        fprintf(stderr, "comp_check[%d]: %s: %llu pixels is not N(1 - 1/p) = %llu\n", rank, name, want, n - n / p);
        fails++;
    }
    return fails;
}

/*
 * The visibility order checked against geometry, not taken on trust: rays
 * through a grid of pixels are intersected with every rank's owned box
 * (slab test, in world units); wherever a ray passes through two boxes,
 * the one it enters first must come first in `order`. Returns the number of
 * violations (the first is printed), so a wrong order from pvr_decomp_order
 * fails the check instead of building a reference that agrees with it.
 */
static int cc_check_order(const pvr_decomp *d, const pvr_camera *cam, const double sp[3], const double org[3],
                          const int *order, int p, int w, int h)
{
    int *pos = malloc((size_t)p * sizeof *pos), *hit = malloc((size_t)p * sizeof *hit), bad = 0, gx, gy, r, a;
    double *tin = malloc((size_t)p * sizeof *tin);
    if (!pos || !hit || !tin) {
        free(pos);
        free(hit);
        free(tin);
        return 1;
    }
    for (r = 0; r < p; r++) pos[r] = -1;
    for (r = 0; r < p; r++)
        if (order[r] >= 0 && order[r] < p) pos[order[r]] = r;
    for (r = 0; r < p; r++)
        if (pos[r] < 0) {
            fprintf(stderr, "comp_check: rank %d is missing from the visibility order\n", r);
            bad++;
        }
    for (gy = 0; gy < 24 && !bad; gy++)
        for (gx = 0; gx < 24 && !bad; gx++) {
            double o[3], dir[3];
            int nh = 0, i, j;
            pvr_camera_ray(cam, (gx + 0.5) * w / 24.0, (gy + 0.5) * h / 24.0, o, dir);
            for (r = 0; r < p; r++) {
                int blo[3], bhi[3];
                double t0 = -1e300, t1 = 1e300;
                pvr_decomp_brick(d, r, blo, bhi);
                for (a = 0; a < 3; a++) {
                    double l = org[a] + blo[a] * sp[a], u = org[a] + bhi[a] * sp[a], ta, tb;
                    if (dir[a] == 0) {
                        if (o[a] < l || o[a] > u) t1 = -1e300;
                        continue;
                    }
                    ta = (l - o[a]) / dir[a];
                    tb = (u - o[a]) / dir[a];
                    if (ta > tb) { double x = ta; ta = tb; tb = x; }
                    if (ta > t0) t0 = ta;
                    if (tb < t1) t1 = tb;
                }
                if (t0 < 0) t0 = 0; /* an eye inside a box enters it at once */
                if (t1 - t0 > 1e-6 * (1 + fabs(t1))) { /* through it, not along a face or corner */
                    tin[nh] = t0;
                    hit[nh++] = r;
                }
            }
            for (i = 0; i < nh && !bad; i++)
                for (j = 0; j < nh && !bad; j++)
                    if (tin[i] < tin[j] - 1e-9 * (1 + fabs(tin[j])) && pos[hit[i]] > pos[hit[j]]) {
                        fprintf(stderr,
                                "comp_check: visibility order puts rank %d (entered at t=%g) behind rank %d (t=%g) "
                                "on the ray through pixel (%.1f, %.1f)\n",
                                hit[i], tin[i], hit[j], tin[j], (gx + 0.5) * w / 24.0, (gy + 0.5) * h / 24.0);
                        bad++;
                    }
        }
    free(pos);
    free(hit);
    free(tin);
    return bad;
}

int main(int argc, char **argv)
{
    const char *tname = getenv("PVR_TRANSPORT"), *strategies = "serial,direct-send,binary-swap,radix-k,radix-k:2";
    int w = 67, h = 45, i, rank, p, fails = 0, dims[3] = {65, 65, 65}, dense = 0, compare = 0, frames = 0, warmup = 3,
        verbose = 0, shared = 0, mixed = 0;
    double max_ratio = -1, min_ratio = -1;
    cc_opts o = {0, 0, -1, 1, NULL, "transparent"};
    cc_scene sc;
    pvr_transport *t;
    pvr_decomp *d;
    pvr_camera cam;
    pvr_image *img, *orig, *ref = NULL, *out = NULL, *tmp = NULL, *out_dense = NULL, *simg = NULL;
    unsigned extra_flags = 0;
    pvr_err e = {{0}};
    double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, lo[3] = {0, 0, 0}, hi[3] = {64, 64, 64};
    char list[256], *tok, *save;
    int *order;
    memset(&sc, 0, sizeof sc);
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--full")) { o.full = 1; continue; }
        if (!strcmp(a, "--empty")) { o.empty = 1; continue; }
        if (!strcmp(a, "--dense")) { dense = 1; continue; }
        if (!strcmp(a, "--compare-dense")) { compare = 1; continue; }
        if (!strcmp(a, "--verbose")) { verbose = 1; continue; }
        if (!strcmp(a, "--shared")) { shared = 1; continue; }
        if (!strcmp(a, "--mixed")) { mixed = 1; continue; }
        if (!v) { fprintf(stderr, "comp_check: %s needs a value\n", a); return 2; }
        i++;
        if (!strcmp(a, "--transport")) tname = v;
        else if (!strcmp(a, "--size")) { if (sscanf(v, "%dx%d", &w, &h) != 2 || w < 1 || h < 1) return 2; }
        else if (!strcmp(a, "--seed")) o.seed = (unsigned)atoi(v);
        else if (!strcmp(a, "--strategies")) strategies = v;
        else if (!strcmp(a, "--empty-pct")) { o.empty_pct = atoi(v); if (o.empty_pct < 0 || o.empty_pct > 100) return 2; }
        else if (!strcmp(a, "--scene")) o.scene = v;
        else if (!strcmp(a, "--tf")) o.tf = v;
        else if (!strcmp(a, "--max-ratio")) max_ratio = atof(v);
        else if (!strcmp(a, "--min-ratio")) min_ratio = atof(v);
        else if (!strcmp(a, "--frames")) frames = atoi(v);
        else if (!strcmp(a, "--warmup")) warmup = atoi(v);
        else { fprintf(stderr, "comp_check: unknown option %s\n", a); return 2; }
    }
    if (!tname || pvr_transport_open(tname, NULL, &t, &e)) {
        fprintf(stderr, "comp_check: cannot open transport: %s\n", e.msg);
        return 2;
    }
    rank = pvr_transport_rank(t);
    if (rank == 0 && getenv("PVR_JOB")) printf("job %s\n", getenv("PVR_JOB"));
    p = pvr_transport_size(t);
    if (o.scene) {
        if (pvr_volume_open(o.scene, &sc.vol, &e) || pvr_tf_open(o.tf, &sc.tf, &e)) {
            fprintf(stderr, "comp_check: scene: %s\n", e.msg);
            return 2;
        }
        pvr_volume_dims(sc.vol, dims);
        pvr_volume_spacing(sc.vol, sp);
        pvr_volume_origin(sc.vol, org);
        pvr_render_params_default(&sc.rp);
    }
    if (pvr_decomp_create(dims, p, &d, &e)) { fprintf(stderr, "%s\n", e.msg); return 2; }
    sc.d = d;
    if (o.scene) { /* the whole volume's world box, from a brick of it */
        int l0[3], h0[3];
        pvr_brick *b;
        pvr_decomp_brick(d, 0, l0, h0);
        if (pvr_brick_create(sc.vol, l0, h0, NULL, &b, &e)) { fprintf(stderr, "%s\n", e.msg); return 2; }
        pvr_brick_volume_box(b, lo, hi);
        pvr_brick_destroy(b);
    }
    pvr_camera_orbit(&cam, lo, hi, 37 + o.seed, 23, 1, 30, 0, w, h);
    sc.cam = &cam;
    /* --shared: the partial image lives in the transport window (shm), so
     * peers read it in place; --mixed: rank % 3 == 1 still sends its pieces
     * through the transport (PVR_COMPOSITE_COPY), rank % 3 == 2 keeps a
     * private image (its window unused), rank % 3 == 0 goes in place. */
    if (shared && (pvr_transport_caps(t) & PVR_CAP_LOADSTORE)) {
        pvr_status ss = pvr_image_create_shared(t, w, h, &simg);
        if (ss) {
            fprintf(stderr, "comp_check[%d]: shared image: %s\n", rank, pvr_strerror(ss));
            return 2;
        }
    } else {
        shared = 0;
    }
    if (mixed && rank % 3 == 1) extra_flags = PVR_COMPOSITE_COPY;
    if (simg && !(mixed && rank % 3 == 2)) img = simg;
    else pvr_image_create(w, h, &img);
    pvr_image_create(w, h, &orig);
    order = malloc((size_t)p * sizeof *order);
    pvr_decomp_order(d, &cam, sp, org, order);
    if (rank == 0 && cc_check_order(d, &cam, sp, org, order, p, w, h)) fails++;
    if (make_image(orig, rank, p, &o, &sc)) return 2;
    if (rank == 0) { /* the reference, front to back in one process */
        pvr_image_create(w, h, &ref);
        pvr_image_create(w, h, &out);
        pvr_image_create(w, h, &out_dense);
        pvr_image_create(w, h, &tmp);
        if (make_image(ref, order[p - 1], p, &o, &sc)) return 2;
        for (i = p - 2; i >= 0; i--) {
            if (make_image(tmp, order[i], p, &o, &sc)) return 2;
            pvr_image_over(ref, tmp);
        }
    }
    snprintf(list, sizeof list, "%s", strategies);
    for (tok = strtok_r(list, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        /* mode 0: dense (with --compare-dense), mode 1: as asked */
        pvr_composite_stats st[2];
        pvr_composite_job jobs[2];
        const char *modes[2] = {"dense", dense ? "dense" : "sparse"};
        int mode;
        memset(st, 0, sizeof st);
        for (mode = compare ? 0 : 1; mode < 2; mode++) {
            pvr_composite_job job;
            pvr_composite_stats gst;
            pvr_rect piece;
            pvr_image *dst = mode == 0 ? out_dense : out;
            const char *mname = mode == 0 || dense ? "dense" : "sparse";
            memset(&job, 0, sizeof job);
            memset(&gst, 0, sizeof gst);
            job.t = t; job.decomp = d; job.cam = &cam;
            job.flags = (mode == 0 || dense ? PVR_COMPOSITE_DENSE : 0) | extra_flags;
            for (i = 0; i < 3; i++) { job.spacing[i] = sp[i]; job.origin[i] = org[i]; }
            copy_image(img, orig);
            if (pvr_composite(tok, &job, img, &piece, &st[mode], &e) ||
                pvr_gather_image_ex(t, img, piece, job.flags, dst, &gst, &e)) {
                fprintf(stderr, "comp_check[%d] %s %s: %s\n", rank, tok, mname, e.msg);
                return 1;
            }
            if (!strcmp(tok, "binary-swap") && o.full && (p & (p - 1)) == 0)
                if (!mixed) fails += check_bswap_bytes(rank, p, w, h, shared, &st[mode]);
            if (!strcmp(tok, "direct-send") && o.full && !mixed) {
                /* N less its own strip, in p - 1 pieces: what radix-k:P (one
                 * group of p, checked below) sends too */
                pvr_composite_stats one = st[mode];
                {
                    unsigned long long n = (unsigned long long)w * (unsigned long long)h;
                    unsigned long long mine = (unsigned long long)w *
                                              (unsigned long long)((long long)h * (rank + 1) / p - (long long)h * rank / p);
                    if (one.pixels_sent != n - mine ||
                        one.bytes_sent != (shared ? 0 : (n - mine) * 16) + (unsigned long long)(p - 1) * PVRI_PIECE_HDR) {
                        fprintf(stderr, "comp_check[%d]: direct-send sent %llu pixels / %llu bytes, expected %llu / %llu\n",
                                rank, (unsigned long long)one.pixels_sent, (unsigned long long)one.bytes_sent, n - mine,
                                (shared ? 0 : (n - mine) * 16) + (unsigned long long)(p - 1) * PVRI_PIECE_HDR);
                        fails++;
                    }
                }
            }
            if (!strncmp(tok, "radix-k", 7) && o.full && !mixed) {
                int pos = 0;
                for (i = 0; i < p; i++)
                    if (order[i] == rank) pos = i;
                fails += check_radixk_bytes(tok, rank, pos, p, w, h, shared, &st[mode]);
            }
            if (rank == 0) {
                double diff = pvr_image_max_abs_diff(ref, dst);
                printf("comp: %s %s p %d maxdiff %.3g bytes %llu pixels %llu sparse_pieces %llu gather_bytes %llu\n",
                       tok, mname, p, diff, (unsigned long long)st[mode].bytes_sent,
                       (unsigned long long)st[mode].pixels_sent, (unsigned long long)st[mode].sparse_pieces,
                       (unsigned long long)gst.bytes_sent);
                if (!(diff <= 1e-5)) fails++;
            }
            jobs[mode] = job;
        }
        if (frames > 0) {
            int m0 = compare ? 0 : 1;
            if (time_strategy(t, tok, jobs + m0, modes + m0, 2 - m0, img, orig, frames, warmup)) return 1;
        }
        if (compare) {
            int hdr_only = st[0].bytes_sent <= st[0].messages_sent * PVRI_PIECE_HDR;
            double ratio = st[0].bytes_sent ? (double)st[1].bytes_sent / (double)st[0].bytes_sent : 1.0;
            double mine[3], *all = rank == 0 ? malloc((size_t)p * 3 * sizeof *all) : NULL;
            mine[0] = (double)st[0].bytes_sent; mine[1] = (double)st[1].bytes_sent; mine[2] = (double)st[1].sparse_pieces;
            if (gather_doubles(t, mine, 3, all)) {
                fprintf(stderr, "comp_check[%d]: stats gather failed\n", rank);
                return 1;
            }
            if (rank == 0) { /* the bounds apply to the strategy's total over ranks */
                double db = 0, sb = 0, np = 0, tr;
                int q;
                for (q = 0; q < p; q++) { db += all[3 * q]; sb += all[3 * q + 1]; np += all[3 * q + 2]; }
                tr = db > 0 ? sb / db : 1.0;
                printf("total: %s p %d sparse/dense bytes %.4f (%.0f / %.0f) sparse_pieces %.0f\n", tok, p, tr, sb, db, np);
                if (db > 0 && max_ratio >= 0 && tr > max_ratio) {
                    fprintf(stderr, "comp_check: %s sent %.4f of the dense bytes, more than %.4f\n", tok, tr, max_ratio);
                    fails++;
                }
                if (db > 0 && min_ratio >= 0 && tr < min_ratio) {
                    fprintf(stderr, "comp_check: %s sent %.4f of the dense bytes, less than %.4f\n", tok, tr, min_ratio);
                    fails++;
                }
            }
            free(all);
            if (rank == 0) {
                int same = memcmp(pvr_image_cpixels(out), pvr_image_cpixels(out_dense),
                                  (size_t)w * (size_t)h * 4 * sizeof(float)) == 0;
                pvr_rect a1 = pvr_image_active(out), a0 = pvr_image_active(out_dense);
                if (a1.x0 != a0.x0 || a1.y0 != a0.y0 || a1.x1 != a0.x1 || a1.y1 != a0.y1) same = 0;
                printf("compare: %s p %d identical %s\n", tok, p, same ? "yes" : "NO");
                if (!same) fails++;
            }
            if (!hdr_only && verbose)
                printf("ratio[%d]: %s p %d sparse/dense bytes %.4f (%llu / %llu)\n", rank, tok, p, ratio,
                       (unsigned long long)st[1].bytes_sent, (unsigned long long)st[0].bytes_sent);
        }
    }
    if (img != simg) pvr_image_destroy(img);
    pvr_image_destroy(simg);
    pvr_image_destroy(orig); pvr_image_destroy(ref); pvr_image_destroy(out);
    pvr_image_destroy(out_dense); pvr_image_destroy(tmp);
    free(order);
    pvr_decomp_destroy(d);
    pvr_tf_destroy(sc.tf);
    pvr_volume_destroy(sc.vol);
    pvr_transport_close(t);
    return fails ? 1 : 0;
}
