/*
 * brick.c - brick storage: a brick's voxels in the volume's own type over
 * its storage box (renderi.h says what that is and why), created from a
 * volume, from float32 or typed voxels received from elsewhere, or row by
 * row from a caller's reader; the gouraud preshade; pvr_brick_sample.
 *
 * Memory per voxel of the storage box: the voxel itself (1, 2 or 4 bytes)
 * and, for gouraud only, a 2-byte preshaded value. There is no float copy
 * of an integer volume and no per-voxel gradient: gradients are computed
 * from the voxels when a sample needs them (raycast.c).
 */
#define _DEFAULT_SOURCE /* madvise */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#include "raycast.h"

/* Large voxel arrays are 2 MiB aligned and asked to live on huge pages (the
 * whole huge pages they hold; the tail keeps small pages, so a brick costs
 * what it stores): a ray steps through z-slices megabytes apart, and with
 * 4 KiB pages nearly every sample missed the TLB. */
void *pvri_brick_malloc(size_t bytes)
{
    void *p = NULL;
    const size_t huge = (size_t)2 << 20;
    if (bytes < huge) return malloc(bytes ? bytes : 1);
    if (posix_memalign(&p, huge, bytes)) return NULL;
#ifdef MADV_HUGEPAGE
    madvise(p, bytes / huge * huge, MADV_HUGEPAGE);
#endif
    return p;
}

void pvr_brick_stored_box(const int lo[3], const int hi[3], const int gdims[3], int slo[3], int shi[3])
{
    int a;
    if (!lo || !hi || !gdims || !slo || !shi) return;
    for (a = 0; a < 3; a++) {
        slo[a] = lo[a] > 1 ? lo[a] - 2 : 0;
        shi[a] = hi[a] < gdims[a] - 2 ? hi[a] + 2 : gdims[a] - 1;
    }
}

static float brick_norm(double v, double r0, double inv)
{
    if (!isfinite(v)) return NAN; /* policy: non-finite voxels are transparent */
    return (float)((v - r0) * inv);
}

static pvr_status brick_check_box(const int gdims[3], const int lo[3], const int hi[3], pvr_err *err)
{
    int a;
    for (a = 0; a < 3; a++)
        if (gdims[a] < 2 || lo[a] < 0 || hi[a] > gdims[a] - 1 || lo[a] >= hi[a])
            return pvr_err_set(err, PVR_EINVAL, "brick: owned box %c [%d, %d] not inside 0..%d or empty",
                               "xyz"[a], lo[a], hi[a], gdims[a] - 1);
    return PVR_OK;
}

static pvr_status brick_alloc(const int gdims[3], const double spacing[3], const double origin[3],
                              const double range[2], const int lo[3], const int hi[3], pvr_voxel_type type,
                              pvr_brick **out, pvr_err *err)
{
    pvr_brick *b;
    size_t n = 1, es = pvr_voxel_size(type), bytes;
    double inv;
    int a;
    *out = NULL;
    if (!es) return pvr_err_set(err, PVR_EINVAL, "brick: unknown voxel type %d", (int)type);
    if (!isfinite(range[0]) || !isfinite(range[1]) || !(range[0] < range[1]))
        return pvr_err_set(err, PVR_EINVAL, "brick: value range [%g, %g] is empty or not finite", range[0],
                           range[1]);
    pvr_status s;
    if ((s = brick_check_box(gdims, lo, hi, err))) return s;
    for (a = 0; a < 3; a++) {
        if (!(spacing[a] > 0) || !isfinite(spacing[a]) || !isfinite(origin[a]))
            return pvr_err_set(err, PVR_EINVAL, "brick: bad spacing or origin on axis %c", "xyz"[a]);
    }
    b = calloc(1, sizeof *b);
    if (!b) return pvr_err_set(err, PVR_ENOMEM, "brick: out of memory");
    memcpy(b->gdims, gdims, sizeof b->gdims);
    memcpy(b->spacing, spacing, sizeof b->spacing);
    memcpy(b->origin, origin, sizeof b->origin);
    memcpy(b->lo, lo, sizeof b->lo);
    memcpy(b->hi, hi, sizeof b->hi);
    b->range[0] = range[0];
    b->range[1] = range[1];
    b->type = type;
    b->esize = es;
    pvr_brick_stored_box(lo, hi, gdims, b->slo, b->shi);
    for (a = 0; a < 3; a++) {
        b->plo[a] = b->slo[a] == 0 ? -1 : b->slo[a];
        b->phi[a] = b->shi[a] == gdims[a] - 1 ? gdims[a] : b->shi[a];
        b->pd[a] = b->phi[a] - b->plo[a] + 1;
        if (!pvri_mul_size(n, (size_t)b->pd[a], &n)) {
            free(b);
            return pvr_err_set(err, PVR_EOVERFLOW, "brick: size overflows");
        }
    }
    b->sy = b->pd[0];
    b->sz = (ptrdiff_t)b->pd[0] * b->pd[1];
    b->nvox = n;
    if (!pvri_mul_size(n, es, &bytes) || bytes > (size_t)-1 / 2 - PVRI_VOX_PAD ||
        !(b->vox = pvri_brick_malloc(bytes + PVRI_VOX_PAD))) {
        free(b);
        return pvr_err_set(err, PVR_ENOMEM, "brick: cannot allocate %zu voxels", n);
    }
    memset((char *)b->vox + bytes, 0, PVRI_VOX_PAD);
    inv = 1.0 / (range[1] - range[0]);
    if (type == PVR_FLOAT32) {
        b->vscale = 1.0f;
        b->voff = 0.0f;
    } else {
        b->vscale = (float)inv;
        b->voff = (float)(-range[0] * inv);
    }
    for (a = 0; a < 3; a++) {
        b->gsc[a] = (float)((double)b->vscale / (2.0 * spacing[a]));
        b->gsf[a] = (float)((double)b->vscale / spacing[a]);
    }
    *out = b;
    return PVR_OK;
}

/* Storage address of voxel (i, j, k) (global indices). */
static char *brick_at(const pvr_brick *b, int i, int j, int k)
{
    return (char *)b->vox + (size_t)pvri_vidx(b, i, j, k) * b->esize;
}

/*
 * After the stored box is filled (raw values; float32 in data units):
 * float32 is normalised in place, the replicated face layers are written
 * (x, then y over whole rows, then z over whole planes, so edges and
 * corners replicate too), and the macrocells are built.
 */
static pvr_status brick_finish(pvr_brick *b, int normalise)
{
    const size_t es = b->esize;
    const size_t row = (size_t)b->pd[0] * es;
    int j, k;
    if (normalise && b->type == PVR_FLOAT32) {
        const double r0 = b->range[0], inv = 1.0 / (b->range[1] - b->range[0]);
#pragma omp parallel for schedule(static) private(j)
        for (k = b->slo[2]; k <= b->shi[2]; k++)
            for (j = b->slo[1]; j <= b->shi[1]; j++) {
                float *p = (float *)(void *)brick_at(b, b->slo[0], j, k);
                int i, n = b->shi[0] - b->slo[0] + 1;
                for (i = 0; i < n; i++) p[i] = brick_norm((double)p[i], r0, inv);
            }
    }
    for (k = b->slo[2]; k <= b->shi[2]; k++)
        for (j = b->slo[1]; j <= b->shi[1]; j++) {
            if (b->plo[0] < b->slo[0]) memcpy(brick_at(b, b->plo[0], j, k), brick_at(b, b->slo[0], j, k), es);
            if (b->phi[0] > b->shi[0]) memcpy(brick_at(b, b->phi[0], j, k), brick_at(b, b->shi[0], j, k), es);
        }
    for (k = b->slo[2]; k <= b->shi[2]; k++) {
        if (b->plo[1] < b->slo[1])
            memcpy(brick_at(b, b->plo[0], b->plo[1], k), brick_at(b, b->plo[0], b->slo[1], k), row);
        if (b->phi[1] > b->shi[1])
            memcpy(brick_at(b, b->plo[0], b->phi[1], k), brick_at(b, b->plo[0], b->shi[1], k), row);
    }
    if (b->plo[2] < b->slo[2])
        memcpy(brick_at(b, b->plo[0], b->plo[1], b->plo[2]), brick_at(b, b->plo[0], b->plo[1], b->slo[2]),
               row * (size_t)b->pd[1]);
    if (b->phi[2] > b->shi[2])
        memcpy(brick_at(b, b->plo[0], b->plo[1], b->phi[2]), brick_at(b, b->plo[0], b->plo[1], b->shi[2]),
               row * (size_t)b->pd[1]);
    return pvri_brick_build_macrocells(b);
}

pvr_status pvr_brick_create_from_rows(const int gdims[3], const double spacing[3], const double origin[3],
                                      const double range[2], const int lo[3], const int hi[3], pvr_voxel_type type,
                                      pvr_brick_row_fn fill, void *user, pvr_brick **out, pvr_err *err)
{
    pvr_brick *b;
    pvr_status s;
    int j, k;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "brick: no output pointer");
    *out = NULL;
    if (!gdims || !spacing || !origin || !range || !lo || !hi || !fill)
        return pvr_err_set(err, PVR_EINVAL, "brick: missing argument");
    if ((s = brick_alloc(gdims, spacing, origin, range, lo, hi, type, &b, err))) return s;
    for (k = b->slo[2]; k <= b->shi[2]; k++)
        for (j = b->slo[1]; j <= b->shi[1]; j++)
            if ((s = fill(user, j, k, brick_at(b, b->slo[0], j, k)))) {
                pvr_brick_destroy(b);
                return pvr_err_set(err, s, "brick: reading row y %d z %d failed: %s", j, k, pvr_strerror(s));
            }
    if (brick_finish(b, 1)) {
        pvr_brick_destroy(b);
        return pvr_err_set(err, PVR_ENOMEM, "brick: cannot allocate macrocells");
    }
    *out = b;
    return PVR_OK;
}

/* Rows out of a dense box of voxels (x fastest) starting at voxel lo. */
typedef struct dense_rows {
    const char *data;
    size_t row, ny; /* bytes per row, rows per plane */
    int lo[3];      /* global index of the first voxel */
} dense_rows;

static pvr_status dense_row(void *user, int j, int k, void *dst)
{
    const dense_rows *d = user;
    memcpy(dst, d->data + ((size_t)(j - d->lo[1]) + d->ny * (size_t)(k - d->lo[2])) * d->row, d->row);
    return PVR_OK;
}

pvr_status pvr_brick_create_from_typed(const int gdims[3], const double spacing[3], const double origin[3],
                                       const double range[2], const int lo[3], const int hi[3], pvr_voxel_type type,
                                       const void *data, pvr_brick **out, pvr_err *err)
{
    dense_rows d;
    int slo[3], shi[3];
    if (!out) return pvr_err_set(err, PVR_EINVAL, "brick: no output pointer");
    *out = NULL;
    if (!gdims || !lo || !hi || !data) return pvr_err_set(err, PVR_EINVAL, "brick: missing argument");
    pvr_brick_stored_box(lo, hi, gdims, slo, shi);
    d.data = data;
    d.row = (size_t)(shi[0] - slo[0] + 1) * pvr_voxel_size(type);
    d.ny = (size_t)(shi[1] - slo[1] + 1);
    memcpy(d.lo, slo, sizeof d.lo);
    return pvr_brick_create_from_rows(gdims, spacing, origin, range, lo, hi, type, dense_row, &d, out, err);
}

pvr_status pvr_brick_create_from(const int gdims[3], const double spacing[3], const double origin[3],
                                 const double range[2], const int lo[3], const int hi[3], const float *data,
                                 pvr_brick **out, pvr_err *err)
{
    return pvr_brick_create_from_typed(gdims, spacing, origin, range, lo, hi, PVR_FLOAT32, data, out, err);
}

/* Rows of a volume's stored box: the row's part of the volume's row. */
typedef struct volume_rows {
    const char *data;
    size_t es, nx, ny, x0, n;
} volume_rows;

static pvr_status volume_row(void *user, int j, int k, void *dst)
{
    const volume_rows *d = user;
    memcpy(dst, d->data + (d->x0 + d->nx * ((size_t)j + d->ny * (size_t)k)) * d->es, d->n * d->es);
    return PVR_OK;
}

pvr_status pvr_brick_create(const pvr_volume *v, const int lo[3], const int hi[3], const double range_in[2],
                            pvr_brick **out, pvr_err *err)
{
    double range[2];
    volume_rows d;
    pvr_status s;
    int slo[3], shi[3];
    if (!out) return pvr_err_set(err, PVR_EINVAL, "brick: no output pointer");
    *out = NULL;
    if (!v || !lo || !hi) return pvr_err_set(err, PVR_EINVAL, "brick: no volume or box");
    if (range_in) { range[0] = range_in[0]; range[1] = range_in[1]; }
    else pvr_volume_range(v, range);
    if ((s = brick_check_box(v->dims, lo, hi, err))) return s;
    pvr_brick_stored_box(lo, hi, v->dims, slo, shi);
    d.data = v->data;
    d.es = pvr_voxel_size(v->type);
    d.nx = (size_t)v->dims[0];
    d.ny = (size_t)v->dims[1];
    d.x0 = (size_t)slo[0];
    d.n = (size_t)(shi[0] - slo[0] + 1);
    return pvr_brick_create_from_rows(v->dims, v->spacing, v->origin, range, lo, hi, v->type, volume_row, &d, out,
                                      err);
}

void pvr_brick_destroy(pvr_brick *b)
{
    if (!b) return;
    free(b->vox);
    free(b->shade);
    free(b->pit);
    free(b->pit_key);
    free(b->mc_min);
    free(b->mc_max);
    free(b->mc_empty);
    free(b->class_key);
    free(b);
}

size_t pvr_brick_bytes(const pvr_brick *b)
{
    size_t n, m;
    if (!b) return 0;
    m = (size_t)b->mcd[0] * (size_t)b->mcd[1] * (size_t)b->mcd[2];
    n = sizeof *b + b->nvox * b->esize + PVRI_VOX_PAD;
    if (b->shade) n += b->nvox * sizeof(uint16_t);
    if (b->pit) n += (size_t)b->pit_n * (size_t)b->pit_n * 4 * sizeof(float) + (size_t)b->pit_keyn * sizeof(float);
    if (b->mc_min) n += m * (2 * sizeof(float) + 1) + PVRI_VOX_PAD;
    if (b->class_key) n += (size_t)b->class_n * sizeof(float);
    return n;
}

pvr_voxel_type pvr_brick_type(const pvr_brick *b) { return b ? b->type : PVR_FLOAT32; }

/* NULL bricks: boxes come back zeroed, the footprint empty. */
void pvr_brick_owned(const pvr_brick *b, int lo[3], int hi[3])
{
    if (!lo || !hi) return;
    if (!b) {
        memset(lo, 0, 3 * sizeof(int));
        memset(hi, 0, 3 * sizeof(int));
        return;
    }
    memcpy(lo, b->lo, sizeof b->lo);
    memcpy(hi, b->hi, sizeof b->hi);
}

void pvr_brick_world_box(const pvr_brick *b, double lo[3], double hi[3])
{
    int a;
    if (!lo || !hi) return;
    for (a = 0; a < 3; a++) {
        if (!b) {
            lo[a] = hi[a] = 0;
            continue;
        }
        lo[a] = b->origin[a] + b->lo[a] * b->spacing[a];
        hi[a] = b->origin[a] + b->hi[a] * b->spacing[a];
    }
}

void pvr_brick_volume_box(const pvr_brick *b, double lo[3], double hi[3])
{
    int a;
    if (!lo || !hi) return;
    for (a = 0; a < 3; a++) {
        if (!b) {
            lo[a] = hi[a] = 0;
            continue;
        }
        lo[a] = b->origin[a];
        hi[a] = b->origin[a] + (b->gdims[a] - 1) * b->spacing[a];
    }
}

/* --- gouraud: the preshade ------------------------------------------------ */

/* Preshades the voxels i0 .. i1 of row (j, k): the x faces (one-sided
 * factor) one by one, the rest as one run. */
static void shade_span(pvr_brick *b, int path, int i0, int i1, int j, int k, const float s2[2], const float L[3],
                       float ka, float kd, float qs)
{
    float s[3];
    s[1] = s2[0];
    s[2] = s2[1];
    while (i0 <= i1 && (i0 == 0 || i0 == b->gdims[0] - 1)) {
        ptrdiff_t idx = pvri_vidx(b, i0, j, k);
        s[0] = b->gsf[0];
        b->shade[idx] = pvri_shade_voxel(b->vox, (int)b->type, idx, b->sy, b->sz, s, L, ka, kd, qs);
        i0++;
    }
    while (i1 >= i0 && i1 == b->gdims[0] - 1) {
        ptrdiff_t idx = pvri_vidx(b, i1, j, k);
        s[0] = b->gsf[0];
        b->shade[idx] = pvri_shade_voxel(b->vox, (int)b->type, idx, b->sy, b->sz, s, L, ka, kd, qs);
        i1--;
    }
    s[0] = b->gsc[0];
    if (i1 >= i0)
        pvri_shade_run(path, b->vox, (int)b->type, pvri_vidx(b, i0, j, k), i1 - i0 + 1, b->sy, b->sz, s, L, ka, kd, qs,
                       b->shade);
}

/*
 * Preshades (ambient + diffuse) the voxels a sample can read: the owned box
 * and one voxel around it (pre-integrated segment ends reach half a step
 * past the box), within the volume; with skipping only those a non-empty
 * macrocell reads. Stored in 16 bits over [0, ka + kd] (a step of at most
 * 2 / 65535, below float rounding of the colour it scales). Rebuilt when
 * the light, the lighting or the classification changes. Voxels not
 * preshaded are never read: a sample reads the voxels of its cell, all
 * preshaded when the cell's macrocell is non-empty.
 */
pvr_status pvri_brick_build_shade(pvr_brick *b, const float L[3], double ka, double kd, int only_visible,
                                  uint64_t *shaded)
{
    double key[7] = {L[0], L[1], L[2], ka, kd, only_visible, only_visible ? (double)b->class_gen : 0};
    const float fka = (float)ka, fkd = (float)kd;
    float smax = (float)(ka + kd), qs;
    int v0[3], v1[3], a, k, nmc = b->mcd[0], *mx = NULL, path = pvri_simd_path();
    unsigned char *vis = NULL;
    uint64_t n = 0;
    if (b->shade && b->shade_valid && memcmp(key, b->shade_key, sizeof key) == 0) return PVR_OK;
    for (a = 0; a < 3; a++) {
        v0[a] = b->lo[a] > 0 ? b->lo[a] - 1 : 0;
        v1[a] = b->hi[a] < b->gdims[a] - 1 ? b->hi[a] + 1 : b->gdims[a] - 1;
    }
    if (only_visible) {
        /* per macrocell column, the voxels of a row it reads */
        vis = malloc((size_t)nmc * (size_t)(v1[2] - v0[2] + 1));
        mx = malloc(2 * sizeof(int) * (size_t)nmc);
        if (!vis || !mx) {
            free(vis);
            free(mx);
            return PVR_ENOMEM;
        }
        for (a = 0; a < nmc; a++) pvri_macrocell_voxels(b, 0, a, &mx[2 * a], &mx[2 * a + 1]);
    }
    if (!b->shade) {
        if (!(b->shade = pvri_brick_malloc(b->nvox * sizeof(uint16_t)))) {
            free(vis);
            free(mx);
            return PVR_ENOMEM;
        }
        memset(b->shade, 0, b->nvox * sizeof(uint16_t));
    }
    if (!(smax > 0)) smax = 1;
    b->shade_unit = smax / 65535.0f;
    qs = 65535.0f / smax;
#pragma omp parallel for schedule(static) reduction(+ : n)
    for (k = v0[2]; k <= v1[2]; k++) {
        unsigned char *rowvis = vis ? vis + (size_t)nmc * (size_t)(k - v0[2]) : NULL;
        float sk = k == 0 || k == b->gdims[2] - 1 ? b->gsf[2] : b->gsc[2];
        int j, m;
        for (j = v0[1]; j <= v1[1]; j++) {
            float s2[2];
            s2[0] = j == 0 || j == b->gdims[1] - 1 ? b->gsf[1] : b->gsc[1];
            s2[1] = sk;
            if (!rowvis) {
                shade_span(b, path, v0[0], v1[0], j, k, s2, L, fka, fkd, qs);
                n += (uint64_t)(v1[0] - v0[0] + 1);
                continue;
            }
            /* the union of the visible columns' voxel ranges, run by run
             * (adjacent ranges overlap, so runs merge) */
            pvri_visible_row(b, j, k, rowvis);
            for (m = 0; m < nmc; m++) {
                int r0, r1;
                if (!rowvis[m]) continue;
                r0 = mx[2 * m];
                r1 = mx[2 * m + 1];
                while (m + 1 < nmc && rowvis[m + 1] && mx[2 * (m + 1)] <= r1 + 1) r1 = mx[2 * ++m + 1];
                if (r0 < v0[0]) r0 = v0[0];
                if (r1 > v1[0]) r1 = v1[0];
                if (r0 > r1) continue;
                shade_span(b, path, r0, r1, j, k, s2, L, fka, fkd, qs);
                n += (uint64_t)(r1 - r0 + 1);
            }
        }
    }
    free(vis);
    free(mx);
    memcpy(b->shade_key, key, sizeof key);
    b->shade_valid = 1;
    *shaded += n;
    return PVR_OK;
}

/* --- sampling ------------------------------------------------------------- */

pvr_status pvr_brick_sample(pvr_brick *b, const double p[3], double *value, double grad[3])
{
    int c[3], a;
    float f[3], u, s[3][2], g[3];
    ptrdiff_t base;
    if (!b || !p || !value) return PVR_EINVAL;
    for (a = 0; a < 3; a++) {
        int closed = b->hi[a] == b->gdims[a] - 1;
        if (!(p[a] >= b->lo[a]) || (closed ? !(p[a] <= b->hi[a]) : !(p[a] < b->hi[a]))) return PVR_ERANGE;
        c[a] = (int)p[a];
        if (c[a] > b->gdims[a] - 2) c[a] = b->gdims[a] - 2;
        f[a] = (float)(p[a] - c[a]);
        pvri_grad_factors(b, a, c[a], s[a]);
    }
    base = pvri_vidx(b, c[0], c[1], c[2]);
    u = pvri_value(b->vox, b->type, base, b->sy, b->sz, b->vscale, b->voff, f[0], f[1], f[2]);
    *value = b->range[0] + (double)u * (b->range[1] - b->range[0]);
    if (grad) {
        pvri_gradient(b->vox, b->type, base, b->sy, b->sz, f[0], f[1], f[2], (const float(*)[2])s, g);
        for (a = 0; a < 3; a++) grad[a] = (double)g[a] * (b->range[1] - b->range[0]);
    }
    return PVR_OK;
}

/* --- storage-format boxes (the re-balancing exchange, lib/balance.c) ----- */

pvr_status pvri_brick_new(const pvr_brick *like, const int lo[3], const int hi[3], pvr_brick **out, pvr_err *err)
{
    return brick_alloc(like->gdims, like->spacing, like->origin, like->range, lo, hi, like->type, out,
                       err);
}

size_t pvri_box_voxels(const int lo[3], const int hi[3])
{
    return (size_t)(hi[0] - lo[0] + 1) * (size_t)(hi[1] - lo[1] + 1) * (size_t)(hi[2] - lo[2] + 1);
}

void pvri_brick_get_box(const pvr_brick *b, const int lo[3], const int hi[3], void *buf)
{
    size_t row = (size_t)(hi[0] - lo[0] + 1) * b->esize, m = 0;
    int j, k;
    for (k = lo[2]; k <= hi[2]; k++)
        for (j = lo[1]; j <= hi[1]; j++, m += row) memcpy((char *)buf + m, brick_at(b, lo[0], j, k), row);
}

void pvri_brick_put_box(pvr_brick *b, const int lo[3], const int hi[3], const void *buf)
{
    size_t row = (size_t)(hi[0] - lo[0] + 1) * b->esize, m = 0;
    int j, k;
    for (k = lo[2]; k <= hi[2]; k++)
        for (j = lo[1]; j <= hi[1]; j++, m += row) memcpy(brick_at(b, lo[0], j, k), (const char *)buf + m, row);
}

void pvri_brick_copy_box(const pvr_brick *src, pvr_brick *dst, const int lo[3], const int hi[3])
{
    size_t row = (size_t)(hi[0] - lo[0] + 1) * src->esize;
    int j, k;
    for (k = lo[2]; k <= hi[2]; k++)
        for (j = lo[1]; j <= hi[1]; j++) memcpy(brick_at(dst, lo[0], j, k), brick_at(src, lo[0], j, k), row);
}

pvr_status pvri_brick_finish_stored(pvr_brick *b, pvr_err *err)
{
    if (brick_finish(b, 0)) return pvr_err_set(err, PVR_ENOMEM, "brick: cannot allocate macrocells");
    return PVR_OK;
}
