/*
 * model.c - what each strategy costs, on paper, and the choice of
 * "auto" (the strategy the model says is fastest for this p and image).
 *
 * The busiest rank's critical path for a full-image footprint (every
 * input covers the whole image, every piece dense: the worst case; sparse
 * pieces scale the byte and blend terms alike), one rank per node, no
 * contention between pairs:
 *   a message of n bytes:  alpha * chunks(n) + beta * n, where a piece of n
 *                          bytes travels in chunks(n) = ceil(n / C)
 *                          messages, C = pvri_chunk_bytes of the image
 *                          (composite.h, "Streams");
 *   a blend of n pixels:   gamma * n;
 *   serial:       (p - 1) (msg(N b) + gamma N) at rank 0;
 *   direct-send:  p - 1 rounds of msg(N b / p) + gamma N / p;
 *   binary-swap:  a fold msg(N b) + gamma N when p is no power of two, then
 *                 for s = 1 .. log2 q: msg(N b / 2^s) + gamma N / 2^s;
 *   radix-k:      per round i, k_i - 1 rounds of msg(R_i b / k_i) + gamma
 *                 R_i / k_i, R_1 = N, R_{i+1} = R_i / k_i (radixk.c's groups);
 *   the gather:   rank 0 takes p - 1 pieces of N / p straight from their
 *                 owners: (p - 1) chunks(N b / p) alpha + beta N b (1 - 1/p),
 *                 plus the announcements and the two one-byte broadcasts up
 *                 and down the binomial tree (3 log2 p alpha); serial's
 *                 pieces are empty but rank 0's.
 * N pixels, b bytes a pixel on the wire. pvr-bench model fits alpha and
 * beta to pvr-bench transport's rows and gamma to a blend in the same
 * process, and checks the model against measured composites.
 */
#include <math.h>
#include <string.h>
#include "composite.h"

void pvri_model_default(pvri_model *m)
{
    /* A cluster network as the default "auto" assumes: 2 us a message,
     * 10 GB/s a link, a blend of 1 ns a pixel (one core, float RGBA). */
    m->alpha = 2e-6;
    m->beta = 1.0 / 10e9;
    m->gamma = 1e-9;
}

/* Messages a piece of `bytes` takes in an image of n pixels. */
static double chunks(double n, double bytes)
{
    double c = ceil(bytes / (double)pvri_chunk_bytes_px(n));
    return c < 1 ? 1 : c;
}

static double msg(const pvri_model *m, double n, double bytes)
{
    return m->alpha * chunks(n, bytes) + m->beta * bytes;
}

static double log2i(int p)
{
    double l = 0;
    while ((1LL << (long long)l) < p) l++;
    return l;
}

static double gather(const pvri_model *m, int p, double n, double b, int serial)
{
    double t = 3 * log2i(p) * m->alpha;
    if (!serial) t += (p - 1) * chunks(n, n * b / p) * m->alpha + m->beta * n * b * (1.0 - 1.0 / p);
    return t;
}

double pvri_model_time(const pvri_model *m, const char *name, int p, double n, double b)
{
    double t = 0;
    if (p <= 1) return 0;
    if (!strcmp(name, "serial")) return (p - 1) * (msg(m, n, n * b) + m->gamma * n) + gather(m, p, n, b, 1);
    if (!strcmp(name, "direct-send")) return (p - 1) * (msg(m, n, n * b / p) + m->gamma * n / p) + gather(m, p, n, b, 0);
    if (!strcmp(name, "binary-swap")) {
        int q = 1;
        double r = n;
        while (2 * q <= p) q *= 2;
        if (q != p) t += msg(m, n, n * b) + m->gamma * n;
        for (; q > 1; q /= 2) {
            r /= 2;
            t += msg(m, n, r * b) + m->gamma * r;
        }
        return t + gather(m, p, n, b, 0);
    }
    if (!strncmp(name, "radix-k", 7)) {
        int k[32], km = 0, target, i;
        double r = n;
        const char *param = name[7] == ':' ? name + 8 : NULL;
        if (pvri_radixk_parse(param, &target, k, &km)) return INFINITY;
        if (km == 0) km = pvri_radixk_factor(p, target, k);
        for (i = 0; i < km; i++) {
            t += (k[i] - 1) * (msg(m, n, r * b / k[i]) + m->gamma * r / k[i]);
            r /= k[i];
        }
        return t + gather(m, p, n, b, 0);
    }
    return INFINITY;
}

/* The candidates "auto" chooses from, in the order ties go. */
static const char *const model_candidates[] = {"radix-k", "binary-swap", "direct-send", "radix-k:4", "radix-k:16",
                                               "serial", NULL};

const char *pvri_model_best(const pvri_model *m, int p, double n, double b)
{
    const char *best = "radix-k";
    double bt = INFINITY;
    for (int i = 0; model_candidates[i]; i++) {
        double t = pvri_model_time(m, model_candidates[i], p, n, b);
        if (t < bt) {
            bt = t;
            best = model_candidates[i];
        }
    }
    return best;
}
