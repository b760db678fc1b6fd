/*
 * stress_layers - one rank of stress case (a) on the real compositors.
 *
 *   stress_layers --transport NAME [--size WxH] [--layers N] [--strategies a,b,c] [--tol T]
 *
 * The N layers of tests/stress/layers.h (default 10,000, opacity 1e-4 each,
 * colour varying per layer and pixel; layer 0 in front) are dealt to the p
 * ranks in visibility order: the rank at place i of the front-to-back
 * order (pvr_decomp_order for the k-d tree of a 65^3 volume and an orbit
 * camera, as comp_check uses) holds layers [i N / p, (i + 1) N / p),
 * composited front to back in float into its partial image, as its ray
 * caster would. Each strategy composites and gathers; rank 0 compares the
 * final image with the long-double composite of all N layers. Bound (see
 * tests/stress/test_layers.c): relative error <= 1e-4 per channel, and the
 * strategies within 1e-4 relative of each other. Prints
 * "layers: STRATEGY p P rel_err E vs_first D". Exit 0 when all hold, 1 when
 * one fails, 2 on a setup error.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "stress/layers.h"

int main(int argc, char **argv)
{
    const char *tname = getenv("PVR_TRANSPORT"), *strategies = "serial,direct-send,binary-swap";
    int w = 6, h = 4, i, rank, p, fails = 0, me = -1, q, ch;
    long n = STRESS_LAYERS, k0, k1, k;
    double tol = 1e-4;
    const int dims[3] = {65, 65, 65};
    const double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, lo[3] = {0, 0, 0}, hi[3] = {64, 64, 64};
    pvr_transport *t = NULL;
    pvr_decomp *d = NULL;
    pvr_camera cam;
    pvr_image *orig = NULL, *img = NULL, *out = NULL, *first = NULL;
    pvr_err e = {{0}};
    long double (*ref)[4] = NULL;
    int *order;
    char list[256], *tok, *save;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) { fprintf(stderr, "stress_layers: %s needs a value\n", a); return 2; }
        i++;
        if (!strcmp(a, "--transport")) tname = v;
        else if (!strcmp(a, "--size")) { if (sscanf(v, "%dx%d", &w, &h) != 2 || w < 1 || h < 1 || w * h > 4096) return 2; }
        else if (!strcmp(a, "--layers")) { n = atol(v); if (n < 1 || n > 10000000) return 2; }
        else if (!strcmp(a, "--strategies")) strategies = v;
        else if (!strcmp(a, "--tol")) tol = atof(v);
        else { fprintf(stderr, "stress_layers: unknown option %s\n", a); return 2; }
    }
    if (!tname || pvr_transport_open(tname, NULL, &t, &e)) {
        fprintf(stderr, "stress_layers: cannot open transport: %s\n", e.msg);
        return 2;
    }
    rank = pvr_transport_rank(t);
    p = pvr_transport_size(t);
    if (rank == 0 && getenv("PVR_JOB")) printf("job %s\n", getenv("PVR_JOB"));
    if (pvr_decomp_create(dims, p, &d, &e)) { fprintf(stderr, "stress_layers: %s\n", e.msg); return 2; }
    if (pvr_camera_orbit(&cam, lo, hi, 37, 23, 1, 30, 0, w, h)) return 2;
    order = malloc((size_t)p * sizeof *order);
    if (!order || pvr_image_create(w, h, &orig) || pvr_image_create(w, h, &img) || pvr_image_create(w, h, &out) ||
        pvr_image_create(w, h, &first))
        return 2;
    pvr_decomp_order(d, &cam, sp, org, order);
    for (i = 0; i < p; i++)
        if (order[i] == rank) me = i;
    if (me < 0) return 2;
    /* my stack, front to back: acc = acc + (1 - acc_a) layer, in float */
    k0 = (long)((long long)me * n / p);
    k1 = (long)((long long)(me + 1) * n / p);
    {
        float *px = pvr_image_pixels(orig);
        pvr_rect full = {0, 0, w, h};
        for (q = 0; q < w * h; q++)
            for (k = k0; k < k1; k++) {
                float l[4], tr = 1.0f - px[4 * q + 3];
                stress_layer(k, q, l);
                for (ch = 0; ch < 4; ch++) px[4 * q + ch] = px[4 * q + ch] + tr * l[ch];
            }
        pvr_image_set_active(orig, full);
    }
    if (rank == 0) {
        ref = malloc(sizeof *ref * (size_t)(w * h));
        if (!ref) return 2;
        for (q = 0; q < w * h; q++) stress_layers_ref(0, n, q, ref[q]);
    }
    snprintf(list, sizeof list, "%s", strategies);
    for (tok = strtok_r(list, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        pvr_composite_job job;
        pvr_rect piece;
        memset(&job, 0, sizeof job);
        job.t = t;
        job.decomp = d;
        job.cam = &cam;
        for (i = 0; i < 3; i++) { job.spacing[i] = sp[i]; job.origin[i] = org[i]; }
        memcpy(pvr_image_pixels(img), pvr_image_cpixels(orig), sizeof(float) * 4 * (size_t)(w * h));
        pvr_image_set_active(img, pvr_image_active(orig));
        if (pvr_composite(tok, &job, img, &piece, NULL, &e) || pvr_gather_image(t, img, piece, out, NULL, &e)) {
            fprintf(stderr, "stress_layers[%d] %s: %s\n", rank, tok, e.msg);
            return 1;
        }
        if (rank == 0) {
            const float *o = pvr_image_cpixels(out), *f = pvr_image_cpixels(first);
            double err = 0, dv = 0;
            for (q = 0; q < w * h; q++)
                for (ch = 0; ch < 4; ch++) {
                    long double r = ref[q][ch];
                    double x = (double)(fabsl((long double)o[4 * q + ch] - r) / r);
                    if (!(x <= err)) err = x;
                    if (tok != list) {
                        x = (double)(fabsl((long double)o[4 * q + ch] - (long double)f[4 * q + ch]) / r);
                        if (!(x <= dv)) dv = x;
                    }
                }
            if (tok == list) memcpy(pvr_image_pixels(first), o, sizeof(float) * 4 * (size_t)(w * h));
            printf("layers: %s p %d rel_err %.3g vs_first %.3g\n", tok, p, err, dv);
            if (!(err <= tol) || !(dv <= tol)) fails++;
        }
    }
    free(ref);
    free(order);
    pvr_image_destroy(orig); pvr_image_destroy(img); pvr_image_destroy(out); pvr_image_destroy(first);
    pvr_decomp_destroy(d);
    pvr_transport_close(t);
    return fails ? 1 : 0;
}
