/*
 * insitu_util.c - helpers of the in-situ suite (insitu_util.h).
 */
#include "insitu_util.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

int is_layout_size(const is_layout *L) { return L->n[0] < 0 ? L->n[1] : L->n[0] * L->n[1] * L->n[2]; }

/* Cut points of d voxels into n parts: points convention planes 0 = P_0 <
 * ... < P_n = d - 1. */
static int cut(int d, int n, int uneven, int i)
{
    long long wsum = 0, w = 0;
    int k;
    if (!uneven) return (int)((long long)(d - 1) * i / n);
    for (k = 0; k < n; k++) wsum += 1 + (k % 3);
    for (k = 0; k < i; k++) w += 1 + (k % 3);
    return (int)((long long)(d - 1) * w / wsum);
}

static void perm_of(const is_layout *L, int p, int *perm)
{
    unsigned x = L->shuffle;
    int i;
    for (i = 0; i < p; i++) perm[i] = i;
    if (!L->shuffle) return;
    for (i = p - 1; i > 0; i--) {
        int j, t;
        x = x * 1103515245u + 12345u;
        j = (int)((x >> 8) % (unsigned)(i + 1));
        t = perm[i];
        perm[i] = perm[j];
        perm[j] = t;
    }
}

void is_layout_box(const is_layout *L, const int dims[3], int r, int lo[3], int hi[3])
{
    int p = is_layout_size(L), perm[IS_MAXP], g, idx[3], a;
    perm_of(L, p, perm);
    g = perm[r];
    if (L->n[0] < 0) { /* pvr's own k-d tree over n[1] ranks, not a grid */
        pvr_decomp *d = NULL;
        pvr_decomp_create(dims, p, &d, NULL);
        pvr_decomp_brick(d, g, lo, hi);
        pvr_decomp_destroy(d);
        for (a = 0; a < 3; a++)
            if (L->own == PVR_OWN_CELLS && hi[a] < dims[a] - 1) hi[a]--;
        return;
    }
    idx[0] = g % L->n[0];
    idx[1] = (g / L->n[0]) % L->n[1];
    idx[2] = g / (L->n[0] * L->n[1]);
    for (a = 0; a < 3; a++) {
        lo[a] = cut(dims[a], L->n[a], L->uneven, idx[a]);
        hi[a] = cut(dims[a], L->n[a], L->uneven, idx[a] + 1);
        if (L->own == PVR_OWN_CELLS && idx[a] + 1 < L->n[a]) hi[a]--;
    }
}

double is_field(const int dims[3], int i, int j, int k, int t)
{
    double x = (double)i / (dims[0] - 1), y = (double)j / (dims[1] - 1), z = (double)k / (dims[2] - 1);
    double cx = 0.5 + 0.2 * cos(0.9 * t), cy = 0.5 + 0.2 * sin(0.9 * t), cz = 0.45;
    double r2 = (x - cx) * (x - cx) + (y - cy) * (y - cy) + (z - cz) * (z - cz);
    double v = exp(-6.0 * r2) * (0.6 + 0.4 * sin(9.0 * x + 5.0 * y - 7.0 * z + 0.7 * t));
    return v < 0 ? 0 : v > 1 ? 1 : v;
}

double is_quantize(int type, double v)
{
    switch (type) {
    case PVR_UINT8: return floor(v * 255 + 0.5);
    case PVR_UINT16: return floor(v * 65535 + 0.5);
    case PVR_INT16: return floor(v * 65535 + 0.5) - 32768;
    case PVR_FLOAT32: return (double)(float)v;
    default: return v;
    }
}

static size_t tsize(int type) { return type == PVR_BLOCK_FLOAT64 ? 8 : pvr_voxel_size((pvr_voxel_type)type); }

static void put(int type, char *p, double v)
{
    switch (type) {
    case PVR_UINT8: *(unsigned char *)p = (unsigned char)v; break;
    case PVR_UINT16: { uint16_t x = (uint16_t)v; memcpy(p, &x, 2); break; }
    case PVR_INT16: { int16_t x = (int16_t)v; memcpy(p, &x, 2); break; }
    case PVR_FLOAT32: { float x = (float)v; memcpy(p, &x, 4); break; }
    default: memcpy(p, &v, 8); break;
    }
}

pvr_volume *is_volume(int type, const int dims[3], int t)
{
    pvr_volume *v = NULL;
    int vt = type == PVR_BLOCK_FLOAT64 ? PVR_FLOAT32 : type, i, j, k;
    char *d;
    size_t es;
    if (pvr_volume_create((pvr_voxel_type)vt, dims, NULL, NULL, &v, NULL) != PVR_OK) return NULL;
    d = pvr_volume_data(v);
    es = pvr_voxel_size((pvr_voxel_type)vt);
    for (k = 0; k < dims[2]; k++)
        for (j = 0; j < dims[1]; j++)
            for (i = 0; i < dims[0]; i++)
                put(vt, d + (((size_t)k * (size_t)dims[1] + (size_t)j) * (size_t)dims[0] + (size_t)i) * es,
                    is_quantize(vt, is_field(dims, i, j, k, t)));
    return v;
}

/* array extents and strides */
static void geom(const pvr_block *b, int stride_mode, int n[3], ptrdiff_t st[3], size_t *bytes)
{
    size_t es = tsize(b->type);
    int a;
    for (a = 0; a < 3; a++) n[a] = b->hi[a] - b->lo[a] + 1 + 2 * b->ghost;
    if (stride_mode == STRIDE_PADDED) {
        st[0] = (ptrdiff_t)es;
        st[1] = st[0] * (n[0] + 3);
        st[2] = st[1] * (n[1] + 1);
        *bytes = (size_t)st[2] * (size_t)n[2];
    } else if (stride_mode == STRIDE_ZFAST) {
        st[2] = (ptrdiff_t)es;
        st[1] = st[2] * n[2];
        st[0] = st[1] * n[1];
        *bytes = (size_t)st[0] * (size_t)n[0];
    } else {
        st[0] = (ptrdiff_t)es;
        st[1] = st[0] * n[0];
        st[2] = st[1] * n[1];
        *bytes = (size_t)st[2] * (size_t)n[2];
    }
}

void is_block_fill(const pvr_block *b, void *mem, int stride_mode, int t)
{
    int n[3], i, j, k;
    ptrdiff_t st[3];
    size_t bytes;
    geom(b, stride_mode, n, st, &bytes);
    for (k = 0; k < n[2]; k++)
        for (j = 0; j < n[1]; j++)
            for (i = 0; i < n[0]; i++) {
                int gi = b->lo[0] - b->ghost + i, gj = b->lo[1] - b->ghost + j, gk = b->lo[2] - b->ghost + k;
                char *p = (char *)mem + i * st[0] + j * st[1] + k * st[2];
                int in = gi >= 0 && gj >= 0 && gk >= 0 && gi < b->gdims[0] && gj < b->gdims[1] && gk < b->gdims[2];
                double v = in ? is_quantize(b->type, is_field(b->gdims, gi, gj, gk, t))
                              : (b->type == PVR_FLOAT32 || b->type == PVR_BLOCK_FLOAT64 ? NAN
                                 : b->type == PVR_UINT8                                 ? 255
                                 : b->type == PVR_UINT16                                ? 65535
                                                                                        : 32767);
                put(b->type, p, v);
            }
}

void is_block_make(pvr_block *b, void **mem, int type, const int dims[3], const int lo[3], const int hi[3], int g,
                   int own, int stride_mode, int t)
{
    int n[3], a;
    ptrdiff_t st[3];
    size_t bytes;
    pvr_block_init(b);
    for (a = 0; a < 3; a++) {
        b->gdims[a] = dims[a];
        b->lo[a] = lo[a];
        b->hi[a] = hi[a];
    }
    b->own = (pvr_ownership)own;
    b->type = type;
    b->ghost = g;
    geom(b, stride_mode, n, st, &bytes);
    *mem = malloc(bytes);
    /* bytes between the strides (padding) hold garbage too */
    memset(*mem, 0xff, bytes);
    b->data = *mem;
    if (stride_mode != STRIDE_DENSE)
        for (a = 0; a < 3; a++) b->stride[a] = st[a];
    is_block_fill(b, *mem, stride_mode, t);
}

typedef struct is_thread {
    int rank;
    pvr_loop_job *job;
    is_rank_fn fn;
    void *arg;
    int opened;
    pthread_t th;
} is_thread;

static void *is_body(void *a)
{
    is_thread *me = a;
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_transport_config_default(&cfg);
    cfg.rank = me->rank;
    cfg.size = 0;
    cfg.loop_job = me->job;
    cfg.timeout_ms = 30000;
    if (pvr_transport_open("loop", &cfg, &t, NULL) != PVR_OK) return NULL;
    me->opened = 1;
    me->fn(me->rank, t, me->arg);
    pvr_transport_close(t);
    return NULL;
}

int is_run(int p, unsigned loop_flags, is_rank_fn fn, void *arg)
{
    is_thread th[IS_MAXP];
    pvr_loop_job *job;
    int r, ok = 1;
    if (p > IS_MAXP || pvr_loop_job_create(p, loop_flags, &job) != PVR_OK) return 0;
    for (r = 0; r < p; r++) {
        th[r].rank = r;
        th[r].job = job;
        th[r].fn = fn;
        th[r].arg = arg;
        th[r].opened = 0;
        pthread_create(&th[r].th, NULL, is_body, &th[r]);
    }
    for (r = 0; r < p; r++) {
        pthread_join(th[r].th, NULL);
        ok &= th[r].opened;
    }
    pvr_loop_job_release(job);
    return ok;
}

double is_diff(const float *a, const float *b, size_t n)
{
    double m = 0;
    size_t i;
    for (i = 0; i < n; i++) {
        double d = fabs((double)a[i] - (double)b[i]);
        if (!(d <= 1e30)) return 1e30;
        if (d > m) m = d;
    }
    return m;
}
