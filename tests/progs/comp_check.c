/*
 * comp_check - one rank of a compositor check on synthetic images.
 *
 *   comp_check --transport NAME [--size WxH] [--full] [--empty] [--seed S]
 *              [--strategies a,b,c]
 *
 * Every rank makes the same p random partial images (premultiplied RGBA,
 * alpha 0.1..0.9, each inside a random active rectangle, or the full image
 * with --full; with --empty every third rank has nothing), keeps its own,
 * and runs each strategy + the tree gather. Rank 0 compares the result with
 * the images composited in visibility order in one process. With --full and
 * p a power of two, each rank checks that binary-swap sent exactly
 * N (1 - 1/p) pixels plus one header per stage. Exit 0 when all hold.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

static unsigned long long lcg(unsigned long long *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return *s >> 33;
}

static void make_image(pvr_image *img, int r, int full, int empty, unsigned seed)
{
    unsigned long long s = (unsigned long long)seed * 1000003ULL + (unsigned long long)r * 7919ULL + 1;
    int w = pvr_image_width(img), h = pvr_image_height(img), x, y;
    pvr_rect a = {0, 0, w, h};
    float *px = pvr_image_pixels(img);
    pvr_image_clear(img);
    if (empty && r % 3 == 2) return;
    if (!full) {
        a.x0 = (int)(lcg(&s) % (unsigned)w); a.x1 = a.x0 + 1 + (int)(lcg(&s) % (unsigned)(w - a.x0));
        a.y0 = (int)(lcg(&s) % (unsigned)h); a.y1 = a.y0 + 1 + (int)(lcg(&s) % (unsigned)(h - a.y0));
    }
    for (y = a.y0; y < a.y1; y++)
        for (x = a.x0; x < a.x1; x++) {
            float *p = px + 4 * ((size_t)y * (size_t)w + (size_t)x);
            float al = 0.1f + 0.8f * (float)(lcg(&s) % 1000) / 999.0f;
            p[0] = al * (float)(lcg(&s) % 1000) / 999.0f;
            p[1] = al * (float)(lcg(&s) % 1000) / 999.0f;
            p[2] = al * (float)(lcg(&s) % 1000) / 999.0f;
            p[3] = al;
        }
    pvr_image_set_active(img, a);
}

int main(int argc, char **argv)
{
    const char *tname = getenv("PVR_TRANSPORT"), *strategies = "serial,direct-send,binary-swap";
    int w = 67, h = 45, full = 0, empty = 0, i, rank, p, fails = 0, dims[3] = {65, 65, 65};
    unsigned seed = 1;
    pvr_transport *t;
    pvr_decomp *d;
    pvr_camera cam;
    pvr_image *img, *ref = NULL, *out = NULL, *tmp = NULL;
    pvr_err e = {{0}};
    double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, lo[3] = {0, 0, 0}, hi[3] = {64, 64, 64};
    char list[256], *tok, *save;
    int *order;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--full")) { full = 1; continue; }
        if (!strcmp(a, "--empty")) { empty = 1; continue; }
        if (!v) return 2;
        i++;
        if (!strcmp(a, "--transport")) tname = v;
        else if (!strcmp(a, "--size")) { if (sscanf(v, "%dx%d", &w, &h) != 2) return 2; }
        else if (!strcmp(a, "--seed")) seed = (unsigned)atoi(v);
        else if (!strcmp(a, "--strategies")) strategies = v;
        else return 2;
    }
    if (!tname || pvr_transport_open(tname, NULL, &t, &e)) {
        fprintf(stderr, "comp_check: cannot open transport: %s\n", e.msg);
        return 2;
    }
    rank = pvr_transport_rank(t);
    if (rank == 0 && getenv("PVR_JOB")) printf("job %s\n", getenv("PVR_JOB"));
    p = pvr_transport_size(t);
    if (pvr_decomp_create(dims, p, &d, &e)) { fprintf(stderr, "%s\n", e.msg); return 2; }
    pvr_camera_orbit(&cam, lo, hi, 37 + seed, 23, 1, 30, 0, w, h);
    pvr_image_create(w, h, &img);
    order = malloc((size_t)p * sizeof *order);
    pvr_decomp_order(d, &cam, sp, org, order);
    if (rank == 0) { /* the reference, front to back in one process */
        pvr_image_create(w, h, &ref);
        pvr_image_create(w, h, &out);
        pvr_image_create(w, h, &tmp);
        make_image(ref, order[p - 1], full, empty, seed);
        for (i = p - 2; i >= 0; i--) {
            make_image(tmp, order[i], full, empty, seed);
            pvr_image_over(ref, tmp);
        }
    }
    snprintf(list, sizeof list, "%s", strategies);
    for (tok = strtok_r(list, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        pvr_composite_job job;
        pvr_composite_stats st;
        pvr_rect piece;
        memset(&job, 0, sizeof job);
        memset(&st, 0, sizeof st);
        job.t = t; job.decomp = d; job.cam = &cam;
        for (i = 0; i < 3; i++) { job.spacing[i] = 1; job.origin[i] = 0; }
        make_image(img, rank, full, empty, seed);
        if (pvr_composite(tok, &job, img, &piece, &st, &e) || pvr_gather_image(t, img, piece, out, NULL, &e)) {
            fprintf(stderr, "comp_check[%d] %s: %s\n", rank, tok, e.msg);
            return 1;
        }
        if (!strcmp(tok, "binary-swap") && full && (p & (p - 1)) == 0) {
            unsigned long long n = (unsigned long long)w * h, stages = 0, want, q;
            for (q = 1; q < (unsigned long long)p; q <<= 1) stages++;
            /* N (1 - 1/p) pixels when halves split evenly; odd sizes round per stage */
            want = 0;
            {
                pvr_rect reg = {0, 0, w, h};
                int k, e2 = 0; /* follow this rank's own halving to count exactly */
                int nn = pvr_decomp_nodes(d);
                (void)nn; (void)e2;
                for (k = 0; k < (int)stages; k++) {
                    int bit = (rank >> k) & 1; /* power-of-two p: effective index = rank */
                    pvr_rect give = reg, keep = reg;
                    if (reg.x1 - reg.x0 >= reg.y1 - reg.y0) {
                        int mid = reg.x0 + (reg.x1 - reg.x0) / 2;
                        if (!bit) { keep.x1 = mid; give.x0 = mid; } else { keep.x0 = mid; give.x1 = mid; }
                    } else {
                        int mid = reg.y0 + (reg.y1 - reg.y0) / 2;
                        if (!bit) { keep.y1 = mid; give.y0 = mid; } else { keep.y0 = mid; give.y1 = mid; }
                    }
                    want += (unsigned long long)(give.x1 - give.x0) * (unsigned long long)(give.y1 - give.y0);
                    reg = keep;
                }
            }
            if (st.bytes_sent != want * 16 + stages * 16) {
                fprintf(stderr, "comp_check[%d]: binary-swap sent %llu bytes, expected %llu\n", rank,
                        (unsigned long long)st.bytes_sent, want * 16 + stages * 16);
                fails++;
            }
            if (w % p == 0 && h % p == 0 && want != n - n / (unsigned long long)p) {
                fprintf(stderr, "comp_check[%d]: %llu pixels is not N(1 - 1/p) = %llu\n", rank, want, n - n / p);
                fails++;
            }
        }
        if (rank == 0) {
            double diff = pvr_image_max_abs_diff(ref, out);
            printf("comp: %s p %d maxdiff %.3g bytes %llu\n", tok, p, diff, (unsigned long long)st.bytes_sent);
            if (!(diff <= 1e-5)) fails++;
        }
    }
    pvr_image_destroy(img); pvr_image_destroy(ref); pvr_image_destroy(out); pvr_image_destroy(tmp);
    free(order);
    pvr_decomp_destroy(d);
    pvr_transport_close(t);
    return fails ? 1 : 0;
}
