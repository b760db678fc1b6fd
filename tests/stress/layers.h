/*
 * layers.h - the synthetic layer stack of stress case (a), shared by
 * test_layers.c and tests/progs/stress_layers.c (which includes this file
 * by relative path): layer k = 0 is the front one; every layer has opacity
 * (float)1e-4 and a colour that varies with k, the pixel and the channel,
 * so that compositing in a wrong order shows.
 */
#ifndef PVR_STRESS_LAYERS_H
#define PVR_STRESS_LAYERS_H

#include <math.h>

#define STRESS_LAYERS 10000
#define STRESS_LAYER_ALPHA 1e-4

/* Premultiplied RGBA of layer k at pixel q, as float (the input). */
static inline void stress_layer(long k, int q, float out[4])
{
    const float a = (float)STRESS_LAYER_ALPHA;
    int ch;
    for (ch = 0; ch < 3; ch++) {
        double c = 0.5 + 0.45 * sin(0.0007 * (double)(k + 1) * (ch + 1) + 0.9 * q + ch);
        out[ch] = (float)c * a;
    }
    out[3] = a;
}

/* The reference: the layers k0 .. k1-1 of pixel q composited front to back
 * in long double from the same float inputs: C = sum_k c_k prod_{j<k} (1 - a_j). */
static inline void stress_layers_ref(long k0, long k1, int q, long double ref[4])
{
    long double T = 1, C[4] = {0, 0, 0, 0};
    long k;
    int ch;
    for (k = k0; k < k1; k++) {
        float l[4];
        stress_layer(k, q, l);
        for (ch = 0; ch < 4; ch++) C[ch] += T * (long double)l[ch];
        T *= 1.0L - (long double)l[3];
    }
    for (ch = 0; ch < 4; ch++) ref[ch] = C[ch];
}

#endif
